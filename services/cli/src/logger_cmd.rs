//! `balance logger` (the Rerun logger as a role) and the sink options `balance launch` shares
//! with it: `--viewer`, `--save`, `--decimate`. The launcher uses [`child_args`] to start the
//! logger and [`wait_ready`] to let it subscribe before the plant's first tick; the logger is
//! an observer, so a logger that fails to start or dies is reported and the run goes on (a
//! dead one is restarted under `logger.restart`, recording to a [`numbered`] file).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Result;
use balance_ipc::signal;
use balance_logger::{LoggerOptions, Viewer};
use balance_types::Domain;
use clap::Args;

use crate::launch::{reap, Proc};
use crate::Overrides;

/// How long the launcher waits for the logger to subscribe before starting the graph anyway.
const READY_TIMEOUT: Duration = Duration::from_secs(15);

/// Where the recording goes (shared by `launch` and `logger`).
#[derive(Args, Debug, Clone)]
pub struct SinkArgs {
    /// Live view: `web` (the viewer served from this binary on 127.0.0.1; its URL is
    /// printed), `spawn` (the native `rerun` on PATH), `connect=URL`, or `none`.
    #[arg(long, default_value = "web")]
    pub viewer: Viewer,
    /// Also write every sample to this .rrd file (alongside any viewer).
    #[arg(long, value_name = "FILE.rrd")]
    pub save: Option<PathBuf>,
    /// Live view only: keep one tick in N (default: as many as keep it near 1000 ticks/s).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    pub decimate: Option<u32>,
}

impl SinkArgs {
    /// Whether a logger has anything to do: a live view or a file.
    pub fn wanted(&self) -> bool {
        self.viewer != Viewer::None || self.save.is_some()
    }
}

#[derive(Args, Debug)]
pub struct LoggerArgs {
    #[arg(long)]
    pub domain: Domain,
    #[command(flatten)]
    pub overrides: Overrides,
    #[command(flatten)]
    pub sinks: SinkArgs,
    /// Write the logger's counts (samples, sequence gaps, dropped rows, CPU) here as JSON.
    #[arg(long)]
    pub stats_out: Option<PathBuf>,
    /// Create this file once subscribed (used by `balance launch`).
    #[arg(long, hide = true)]
    pub ready_file: Option<PathBuf>,
}

pub fn logger(args: LoggerArgs) -> Result<ExitCode> {
    signal::install();
    let config = args.overrides.load()?;
    // Beside the loop with `run.loop_cpu`, before Rerun starts its threads (they inherit it).
    crate::roles::process_options(&config, None, crate::roles::Place::Beside)?;
    let opts = LoggerOptions {
        viewer: args.sinks.viewer,
        save: args.sinks.save,
        decimate: args.sinks.decimate,
        stats_out: args.stats_out,
        ready_file: args.ready_file,
    };
    balance_logger::run(&config, &args.domain, &opts)?;
    Ok(ExitCode::SUCCESS)
}

/// The logger's extra arguments for `balance launch`, or `None` if no sink is wanted.
pub fn child_args(sinks: &SinkArgs, ready: &Path, stats: &Path) -> Option<Vec<String>> {
    if !sinks.wanted() {
        return None;
    }
    let mut extra = vec![
        "--viewer".to_owned(),
        sinks.viewer.to_string(),
        "--ready-file".to_owned(),
        ready.display().to_string(),
        "--stats-out".to_owned(),
        stats.display().to_string(),
    ];
    if let Some(path) = &sinks.save {
        extra.push("--save".into());
        extra.push(path.display().to_string());
    }
    if let Some(n) = sinks.decimate {
        extra.push("--decimate".into());
        extra.push(n.to_string());
    }
    Some(extra)
}

/// The file a restarted logger records to: `run.rrd` becomes `run.1.rrd`, `run.2.rrd`, …
/// A new file rather than appending: a killed logger may have left half a message at the end
/// of its file. Both carry the run's recording id, so Rerun shows them as one recording.
pub fn numbered(path: &Path, n: u32) -> PathBuf {
    let stem = path.file_stem().unwrap_or_default().to_string_lossy();
    let name = match path.extension() {
        Some(ext) => format!("{stem}.{n}.{}", ext.to_string_lossy()),
        None => format!("{stem}.{n}"),
    };
    path.with_file_name(name)
}

/// Waits until the logger has subscribed (it creates `ready`), has exited, or
/// [`READY_TIMEOUT`] passed; the run starts in every case, since nothing needs the logger.
pub(crate) fn wait_ready(logger: &mut Proc, ready: &Path) {
    let start = Instant::now();
    while !ready.exists() {
        if signal::stop_requested() {
            return;
        }
        if reap(logger) {
            let status = logger.status.map(|s| s.to_string()).unwrap_or_default();
            balance_ipc::note!(
                "balance: the logger exited ({status}) before it was ready; running without it"
            );
            return;
        }
        if start.elapsed() >= READY_TIMEOUT {
            balance_ipc::note!(
                "balance: the logger is not ready after {READY_TIMEOUT:?}; starting the run anyway"
            );
            return;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn restarted_loggers_record_to_numbered_files() {
        for (path, n, expect) in [
            ("run.rrd", 1, "run.1.rrd"),
            ("/tmp/x/run.rrd", 2, "/tmp/x/run.2.rrd"),
            ("out/run", 1, "out/run.1"),
            ("a.b.rrd", 3, "a.b.3.rrd"),
        ] {
            assert_eq!(numbered(Path::new(path), n), PathBuf::from(expect));
        }
    }

    #[test]
    fn child_args_pass_every_sink_option() {
        let (ready, stats) = (Path::new("/r"), Path::new("/s"));
        /// viewer, --save, --decimate, and the arguments expected (None: no logger).
        type Case<'a> = (Viewer, Option<&'a str>, Option<u32>, Option<&'a str>);
        let cases: &[Case] = &[
            (Viewer::None, None, None, None),
            (
                Viewer::None,
                Some("a.rrd"),
                None,
                Some("--viewer none --ready-file /r --stats-out /s --save a.rrd"),
            ),
            (
                Viewer::Web,
                None,
                Some(10),
                Some("--viewer web --ready-file /r --stats-out /s --decimate 10"),
            ),
            (
                Viewer::Connect("rerun+http://h:1/proxy".into()),
                None,
                None,
                Some("--viewer connect=rerun+http://h:1/proxy --ready-file /r --stats-out /s"),
            ),
        ];
        for (viewer, save, decimate, expect) in cases {
            let sinks = SinkArgs {
                viewer: viewer.clone(),
                save: save.map(PathBuf::from),
                decimate: *decimate,
            };
            let got = child_args(&sinks, ready, stats).map(|a| a.join(" "));
            assert_eq!(got.as_deref(), *expect);
        }
    }
}
