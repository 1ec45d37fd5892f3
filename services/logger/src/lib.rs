//! The logger process: subscribes to a graph's state, measurements, commands and events and
//! streams them to Rerun — the live view (decimated if asked) and an `.rrd` file (every
//! sample) — on the `tick` and `sim_time` timelines, at the entity paths of
//! [`balance_dashboards::paths`], with the dashboards as the recording's blueprint.
//!
//! It is an observer: nothing waits for it. It polls its subscribers (no wake-ups), so a
//! slow, stuck or dead logger costs the loop nothing; the subscriber buffers (4096 samples
//! per publisher) give it several hundred milliseconds at 10 kHz to come back. Rerun's own
//! backpressure stays on the writer threads ([`sink`]). Every sequence gap is counted
//! ([`gaps`]) and reported, on stderr, on the `/logger` entity and in `--stats-out`.
//!
//! The robot in 3D ([`robot`]) is drawn at [`balance_dashboards::paths::ROBOT3D`] from the
//! plant's states, pushes and applied torques, by the same functions another recording (the
//! comparison's) uses.
//!
//! The loop lives in `node.rs`; [`run`] is its entry point.

pub mod batch;
pub mod cost;
pub mod gaps;
mod node;
pub mod robot;
pub mod sink;

use std::collections::BTreeMap;
use std::path::PathBuf;

use balance_ipc::IpcError;
use serde::Serialize;

pub use node::run;
pub use sink::Viewer;

use crate::gaps::SeqTracker;

/// What `balance logger` was asked to do.
#[derive(Debug, Clone)]
pub struct LoggerOptions {
    pub viewer: Viewer,
    /// Also write every sample to this `.rrd` file.
    pub save: Option<PathBuf>,
    /// Live view: keep one tick in this many (`None`: as many as keep it near 1000 per
    /// second). The file always gets every tick.
    pub decimate: Option<u32>,
    /// Write the final counts here as JSON.
    pub stats_out: Option<PathBuf>,
    /// Create this file once subscribed and the sinks are open (the launcher waits for it,
    /// so that the logger sees the run from its first tick).
    pub ready_file: Option<PathBuf>,
}

/// Why the logger stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum LoggerError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("{0}")]
    Sink(String),
    #[error("cannot write {path}: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
}

/// Rows a sink got, and the rows it did not.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct SinkStats {
    /// Rows handed to Rerun.
    pub written: u64,
    /// Rows dropped because the sink's queue was full (the sink was too slow).
    pub dropped: u64,
    /// Rows Rerun refused.
    pub failed: u64,
    /// Whether the sink confirmed at the end that it took every row (false: a viewer that
    /// never connected or stopped reading).
    pub flushed: bool,
}

/// The logger's counts at the end (the `--stats-out` JSON).
#[derive(Debug, Clone, Default, Serialize)]
pub struct LoggerStats {
    pub state: SeqTracker,
    pub measurement: SeqTracker,
    /// Commands per controller, by name.
    pub command: BTreeMap<String, SeqTracker>,
    /// Events received (events carry no sequence of their own).
    pub events: u64,
    /// Messages refused as malformed (an invalid controller name, a bad event kind).
    pub rejected: u64,
    /// Ticks missing from any stream: the samples the recording lacks.
    pub lost_samples: u64,
    /// Distinct samples received (state + measurement + commands + events).
    pub samples: u64,
    pub file: Option<SinkStats>,
    pub live: Option<SinkStats>,
    /// Live view: one tick in this many.
    pub decimate: u32,
    pub web_url: Option<String>,
    pub wall_time_s: f64,
    /// CPU time of the logger process (all its threads, Rerun's included) [s].
    pub cpu_s: f64,
    /// cpu_s / wall_time_s.
    pub cpu_share: f64,
    pub samples_per_s: f64,
}
