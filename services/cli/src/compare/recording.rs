//! `compare.rrd`: every run of a comparison in one Rerun recording, on the comparison-of-runs
//! dashboard (`balance_dashboards::compare::runs`), at the entity paths
//! `/compare/<controller>/<pitch|torque|x|cost>` on the `tick` and `sim_time` timelines.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{anyhow, Result};
use balance_dashboards::paths;
use balance_logger::batch::{Batch, Column};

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
    for run in runs {
        let batch = Batch {
            scalars: columns(plan, run),
            texts: Vec::new(),
        };
        batch.write(&rec).map_err(|e| err(&e))?;
    }
    rec.flush_blocking().map_err(|e| err(&e))?;
    Ok(path.to_path_buf())
}
