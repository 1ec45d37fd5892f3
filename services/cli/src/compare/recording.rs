//! `compare.rrd`: every run of a comparison in one Rerun recording, on the comparison-of-runs
//! dashboard (`balance_dashboards::compare::runs`), at the entity paths
//! `/compare/<controller>/<pitch|torque|x|cost>` on the `tick` and `sim_time` timelines, and
//! every run's robot in 3D at `/robots/<controller>`, side by side across the track.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{anyhow, Result};
use balance_dashboards::paths;
use balance_logger::batch::{Batch, Column};
use balance_logger::robot::{self, PushArrow, RobotStyle, Stamp};

use super::{Plan, Run};

/// The columns of one run: pitch and x per row; torque and running cost per tick, stamped at
/// the tick's start, as the live logger stamps them.
pub fn columns(plan: &Plan, run: &Run) -> Vec<(Arc<str>, Column)> {
    let Ok((t, _)) = &run.outcome else {
        return Vec::new();
    };
    let setup = plan.setup();
    let tick_nanos = (1e9 / plan.rate_hz).round() as u64;
    let name = run.contender.slug();
    let mut pitch = Column::default();
    let mut x = Column::default();
    let mut torque = Column::default();
    let mut cost = Column::default();
    let mut j = 0.0;
    for k in 0..t.seq.len() {
        let (seq, nanos) = (t.seq[k], t.seq[k] * tick_nanos);
        pitch.push(seq, nanos, t.pitch(k));
        x.push(seq, nanos, t.state[k][0]);
        cost.push(seq, nanos, j);
        if k + 1 < t.seq.len() {
            torque.push(seq, nanos, t.applied_nm[k + 1]);
            j += super::metrics::tick_cost(t, &setup, k);
        }
    }
    [
        ("pitch", pitch),
        ("torque", torque),
        ("x", x),
        ("cost", cost),
    ]
    .into_iter()
    .map(|(q, c)| (Arc::from(paths::compare_run(name, q)), c))
    .collect()
}

/// Distance between neighbouring robots across the track [m].
const ROBOT_SPACING_M: f64 = 0.4;

/// Poses per second of simulated time the robots get at most (every tick at 1 kHz); the
/// scalars keep every tick.
const ROBOT_POSES_PER_S: f64 = 1000.0;

/// Run `index` of `count`'s robot: its place across the track, centred, in its colour.
pub fn robot_style(index: usize, count: usize) -> RobotStyle {
    RobotStyle {
        offset_y_m: (index as f64 - (count as f64 - 1.0) / 2.0) * ROBOT_SPACING_M,
        color: balance_dashboards::controller_color(index),
    }
}

/// Run `index`'s robot under `/robots/<name>`: geometry once, then its pose and torque
/// arrow per (decimated) tick, and the scenario's pushes.
fn send_robot(
    rec: &rerun::RecordingStream,
    plan: &Plan,
    run: &Run,
    index: usize,
    count: usize,
) -> rerun::RecordingStreamResult<()> {
    let Ok((t, _)) = &run.outcome else {
        return Ok(());
    };
    let model = &plan.base.model;
    let root = paths::compare_robot(run.contender.slug());
    robot::log_robot_static(rec, &root, model, &robot_style(index, count))?;
    let tick_nanos = (1e9 / plan.rate_hz).round() as u64;
    let every = ((plan.rate_hz / ROBOT_POSES_PER_S).round() as usize).max(1);
    let rows: Vec<_> = (0..t.seq.len())
        .step_by(every)
        .map(|k| {
            let torque = t.applied_nm.get(k + 1).copied().unwrap_or(0.0);
            (
                Stamp::new(t.seq[k], t.seq[k] * tick_nanos),
                t.state[k],
                torque,
            )
        })
        .collect();
    robot::send_robot_columns(rec, &root, model, &rows)?;
    let pushes: Vec<PushArrow> = plan
        .scenario
        .pushes
        .iter()
        .map(|p| {
            let k = (p.at_s * plan.rate_hz).ceil() as u64;
            PushArrow::new(Stamp::new(k, k * tick_nanos), p.impulse_ns, tick_nanos)
        })
        .collect();
    robot::send_push_columns(rec, &root, model, &pushes)
}

/// Writes the recording to `path`.
pub fn write(plan: &Plan, runs: &[Run], path: &Path) -> Result<PathBuf> {
    let err = |e: &dyn std::fmt::Display| anyhow!("cannot write {}: {e}", path.display());
    let names: Vec<(&str, &str)> = runs
        .iter()
        .map(|r| (r.contender.slug(), r.contender.label.as_str()))
        .collect();
    let rec = rerun::RecordingStreamBuilder::new("balance-compare")
        .recording_name(format!(
            "compare {} @ {} Hz",
            plan.scenario.name, plan.rate_hz
        ))
        .with_blueprint(balance_dashboards::compare::runs(&names))
        .save(path)
        .map_err(|e| err(&e))?;
    rec.log_static(
        paths::COMPARE_ROBOTS,
        &rerun::ViewCoordinates::RIGHT_HAND_Z_UP(),
    )
    .map_err(|e| err(&e))?;
    for (i, run) in runs.iter().enumerate() {
        let batch = Batch {
            scalars: columns(plan, run),
            ..Batch::default()
        };
        batch.write(&rec, &plan.base.model).map_err(|e| err(&e))?;
        send_robot(&rec, plan, run, i, runs.len()).map_err(|e| err(&e))?;
    }
    rec.flush_blocking().map_err(|e| err(&e))?;
    Ok(path.to_path_buf())
}
