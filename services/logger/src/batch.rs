//! Columnar batches: what the receive loop hands to a sink's writer thread. Per-tick values
//! are gathered per entity as columns (tick, sim_time, value) and sent with one
//! `send_columns` call per entity and batch, so full-rate data costs one Rerun chunk per
//! entity every flush instead of one log call per sample. The robot in 3D rides along as
//! rows of poses, torques and pushes, turned into its columns by [`crate::robot`] on the
//! writer thread.

use std::sync::Arc;

use balance_dashboards::paths;
use balance_types::{RobotModel, StateVec};
use rerun::{RecordingStream, RecordingStreamResult, Scalars, TextDocument, TextLog, TimeColumn};

use crate::robot::{self, PushArrow, Stamp};

/// The samples of one scalar entity gathered since the last flush.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Column {
    pub ticks: Vec<i64>,
    pub sim_nanos: Vec<i64>,
    pub values: Vec<f64>,
}

impl Column {
    pub fn push(&mut self, tick: u64, sim_nanos: u64, value: f64) {
        self.ticks.push(tick as i64);
        self.sim_nanos.push(sim_nanos as i64);
        self.values.push(value);
    }

    pub fn len(&self) -> usize {
        self.values.len()
    }

    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    fn time_columns(ticks: Vec<i64>, sim_nanos: Vec<i64>) -> [TimeColumn; 2] {
        [
            TimeColumn::new_sequence(paths::TICK, ticks),
            TimeColumn::new_duration_nanos(paths::SIM_TIME, sim_nanos),
        ]
    }
}

/// How a text entry is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TextKind {
    /// A line of a text log, with a level (`INFO`, `WARN`, `ERROR`).
    Log(&'static str),
    /// A text document (the latest one at the time cursor is what the view shows).
    Document,
}

/// One text entry on an entity.
#[derive(Debug, Clone, PartialEq)]
pub struct Text {
    pub path: &'static str,
    pub tick: u64,
    pub sim_nanos: u64,
    pub kind: TextKind,
    pub text: String,
}

/// The robot's rows gathered since the last flush (drawn at [`paths::ROBOT3D`]).
#[derive(Debug, Default, Clone, PartialEq)]
pub struct RobotRows {
    /// The plant's state `[x, v, pitch, pitch rate]` at each tick.
    pub poses: Vec<(Stamp, StateVec)>,
    /// The torque applied over each tick [N·m].
    pub torques: Vec<(Stamp, f64)>,
    pub pushes: Vec<PushArrow>,
}

impl RobotRows {
    fn rows(&self) -> u64 {
        (self.poses.len() + self.torques.len() + self.pushes.len()) as u64
    }

    fn is_empty(&self) -> bool {
        self.rows() == 0
    }

    fn write(self, rec: &RecordingStream, model: &RobotModel) -> RecordingStreamResult<()> {
        let root = paths::ROBOT3D;
        robot::send_pose_columns(rec, root, model, &self.poses)?;
        robot::send_torque_columns(rec, root, &self.torques)?;
        robot::send_push_columns(rec, root, model, &self.pushes)
    }
}

/// Everything one sink gets at one flush.
#[derive(Debug, Default)]
pub struct Batch {
    pub scalars: Vec<(Arc<str>, Column)>,
    pub texts: Vec<Text>,
    pub robot: RobotRows,
}

impl Batch {
    /// Rows in the batch (scalar rows, text entries and the robot's rows).
    pub fn rows(&self) -> u64 {
        self.scalars
            .iter()
            .map(|(_, c)| c.len() as u64)
            .sum::<u64>()
            + self.texts.len() as u64
            + self.robot.rows()
    }

    pub fn is_empty(&self) -> bool {
        self.scalars.is_empty() && self.texts.is_empty() && self.robot.is_empty()
    }

    /// Sends the batch to `rec`: one `send_columns` per scalar entity, per text entity and per
    /// part of the robot (`model` gives its dimensions).
    pub fn write(self, rec: &RecordingStream, model: &RobotModel) -> RecordingStreamResult<()> {
        self.robot.write(rec, model)?;
        for (path, column) in self.scalars {
            let Column {
                ticks,
                sim_nanos,
                values,
            } = column;
            rec.send_columns(
                &*path,
                Column::time_columns(ticks, sim_nanos),
                Scalars::new(values).columns_of_unit_batches()?,
            )?;
        }
        // Texts are rare (events, swaps, gap reports): group them per entity and kind, in
        // the order they came.
        let mut groups: Vec<(&'static str, bool, Vec<Text>)> = Vec::new();
        for t in self.texts {
            let document = t.kind == TextKind::Document;
            match groups
                .iter_mut()
                .find(|(p, d, _)| *p == t.path && *d == document)
            {
                Some((_, _, list)) => list.push(t),
                None => groups.push((t.path, document, vec![t])),
            }
        }
        for (path, document, list) in groups {
            let ticks = list.iter().map(|t| t.tick as i64).collect();
            let nanos = list.iter().map(|t| t.sim_nanos as i64).collect();
            let times = Column::time_columns(ticks, nanos);
            if document {
                let texts: Vec<String> = list.into_iter().map(|t| t.text).collect();
                rec.send_columns(
                    path,
                    times,
                    TextDocument::update_fields()
                        .with_many_text(texts)
                        .columns_of_unit_batches()?,
                )?;
            } else {
                let levels: Vec<&'static str> = list
                    .iter()
                    .map(|t| match t.kind {
                        TextKind::Log(level) => level,
                        TextKind::Document => "INFO",
                    })
                    .collect();
                let texts: Vec<String> = list.into_iter().map(|t| t.text).collect();
                rec.send_columns(
                    path,
                    times,
                    TextLog::update_fields()
                        .with_many_text(texts)
                        .with_many_level(levels)
                        .columns_of_unit_batches()?,
                )?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_count_scalars_texts_and_the_robot() {
        let mut c = Column::default();
        for k in 0..3 {
            c.push(k, k * 100, k as f64);
        }
        let at = |k: u64| Stamp::new(k, k * 100);
        let batch = Batch {
            scalars: vec![
                (Arc::from(paths::PITCH_TRUE), c.clone()),
                (Arc::from(paths::X_TRUE), c),
            ],
            texts: vec![Text {
                path: paths::EVENTS,
                tick: 1,
                sim_nanos: 100,
                kind: TextKind::Log("INFO"),
                text: "push".into(),
            }],
            robot: RobotRows {
                poses: (0..3).map(|k| (at(k), [0.0, 0.0, 0.1, 0.0])).collect(),
                torques: (0..2).map(|k| (at(k), 0.2)).collect(),
                pushes: vec![PushArrow::new(at(1), 0.05, 100)],
            },
        };
        assert_eq!(batch.rows(), 7 + 3 + 2 + 1);
        let (rec, storage) = rerun::RecordingStreamBuilder::new("balance-test")
            .memory()
            .unwrap();
        batch.write(&rec, &RobotModel::default()).unwrap();
        rec.flush_blocking().unwrap();
        assert!(!storage.take().is_empty());
    }
}
