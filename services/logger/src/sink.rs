//! Where the recording goes: the live view (embedded web viewer, a spawned native viewer, a
//! viewer at a URL, or none) and the `.rrd` file, each a Rerun recording stream of its own
//! fed by a writer thread of its own.
//!
//! Why two streams and two threads: Rerun applies backpressure (a gRPC sink to a slow viewer
//! blocks the caller), and the live view is decimated while the file gets every sample. The
//! receive loop only ever `try_send`s a batch to a bounded queue; if a writer is so far
//! behind that its queue is full, that batch is dropped *for that sink only* and its rows
//! are counted, so a slow viewer can cost the live view samples but never the loop, and
//! never the file.

use std::net::TcpListener;
use std::path::PathBuf;
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use balance_dashboards::paths;
use balance_types::RobotModel;
use rerun::{RecordingStream, RecordingStreamBuilder};

use crate::batch::Batch;
use crate::robot::{self, RobotStyle};
use crate::LoggerError;

/// Bytes of live data the embedded gRPC server keeps for viewers that connect late; beyond
/// it the oldest data is dropped from that buffer (never from the file).
const LIVE_HISTORY_BYTES: u64 = 512 * 1024 * 1024;
/// How long the end of the run waits for a viewer to take what was sent.
const LIVE_FLUSH_TIMEOUT: Duration = Duration::from_secs(3);

/// The live view.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Viewer {
    /// Serve the web viewer from this binary on 127.0.0.1 (nothing to install).
    Web,
    /// Spawn the native viewer (`rerun` on PATH) and stream to it.
    Spawn,
    /// Stream to a viewer (or Rerun server) at this URL, e.g.
    /// `rerun+http://127.0.0.1:9876/proxy`.
    Connect(String),
    /// No live view.
    None,
}

impl FromStr for Viewer {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "web" => Ok(Viewer::Web),
            "spawn" => Ok(Viewer::Spawn),
            "none" => Ok(Viewer::None),
            "connect" => Ok(Viewer::Connect(rerun::DEFAULT_CONNECT_URL.to_owned())),
            _ => match s.strip_prefix("connect=") {
                Some(url) if !url.is_empty() => Ok(Viewer::Connect(url.to_owned())),
                _ => Err(format!(
                    "unknown viewer {s:?}; use web, spawn, none, or connect=URL \
                     (e.g. connect=rerun+http://127.0.0.1:9876/proxy)"
                )),
            },
        }
    }
}

impl std::fmt::Display for Viewer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Viewer::Web => f.write_str("web"),
            Viewer::Spawn => f.write_str("spawn"),
            Viewer::Connect(url) => write!(f, "connect={url}"),
            Viewer::None => f.write_str("none"),
        }
    }
}

/// What a writer did, shared with the receive loop (which counts what it dropped itself).
#[derive(Debug, Default)]
pub struct WriterCounts {
    /// Rows handed to Rerun.
    pub written: AtomicU64,
    /// Rows Rerun refused (an error from `send_columns`).
    pub failed: AtomicU64,
    /// Whether the final flush confirmed that the sink took everything.
    pub flushed: AtomicBool,
}

/// One sink: a bounded queue in front of a thread that owns a recording stream.
pub struct Writer {
    name: &'static str,
    queue: Option<SyncSender<Batch>>,
    thread: Option<JoinHandle<()>>,
    pub counts: Arc<WriterCounts>,
    /// Rows dropped because the queue was full.
    pub dropped: u64,
}

impl Writer {
    /// Starts the writer of `rec`, first logging the robot's static geometry (its
    /// dimensions from `model`) to it.
    fn start(
        name: &'static str,
        rec: RecordingStream,
        capacity: usize,
        flush_timeout: Duration,
        model: RobotModel,
    ) -> Result<Self, LoggerError> {
        robot::log_robot_static(&rec, paths::ROBOT3D, &model, &RobotStyle::default())
            .map_err(|e| LoggerError::Sink(format!("the {name} sink refused the robot: {e}")))?;
        let (queue, rx) = sync_channel::<Batch>(capacity);
        let counts = Arc::new(WriterCounts::default());
        let c = counts.clone();
        let thread = std::thread::Builder::new()
            .name(format!("logger-{name}"))
            .spawn(move || write_loop(name, rec, rx, &c, flush_timeout, &model))
            .map_err(|e| LoggerError::Sink(format!("cannot start the {name} writer: {e}")))?;
        Ok(Self {
            name,
            queue: Some(queue),
            thread: Some(thread),
            counts,
            dropped: 0,
        })
    }

    /// Hands `batch` over without ever blocking; a full queue drops it (and counts it).
    pub fn offer(&mut self, batch: Batch) {
        if batch.is_empty() {
            return;
        }
        let Some(queue) = &self.queue else { return };
        let rows = batch.rows();
        match queue.try_send(batch) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => {
                if self.dropped == 0 {
                    balance_ipc::note!(
                        "logger: the {} sink is behind; dropping its batches (counted) so the loop never waits",
                        self.name
                    );
                }
                self.dropped += rows;
            }
            Err(TrySendError::Disconnected(_)) => self.dropped += rows,
        }
    }

    /// Closes the queue and waits until everything queued is written and flushed.
    pub fn finish(&mut self) {
        self.queue = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn write_loop(
    name: &str,
    rec: RecordingStream,
    rx: Receiver<Batch>,
    counts: &WriterCounts,
    flush_timeout: Duration,
    model: &RobotModel,
) {
    for batch in rx {
        let rows = batch.rows();
        match batch.write(&rec, model) {
            Ok(()) => counts.written.fetch_add(rows, Ordering::Relaxed),
            Err(e) => {
                balance_ipc::note!("logger: the {name} sink refused a batch of {rows} rows: {e}");
                counts.failed.fetch_add(rows, Ordering::Relaxed)
            }
        };
    }
    match rec.flush_with_timeout(flush_timeout) {
        Ok(()) => counts.flushed.store(true, Ordering::Relaxed),
        Err(e) => {
            balance_ipc::note!(
                "logger: the {name} sink did not flush within {flush_timeout:?}: {e}"
            );
            // Dropping the stream would wait for that sink without a limit (a viewer that never
            // answers); the process is about to exit, which ends the stream's threads anyway.
            std::mem::forget(rec);
        }
    }
}

/// Identity shared by the file and the live recording, so a viewer that opens both sees one.
pub struct RecordingId {
    pub application: &'static str,
    pub id: String,
    pub name: String,
}

fn builder(id: &RecordingId, controllers: &[&str]) -> RecordingStreamBuilder {
    RecordingStreamBuilder::new(id.application)
        .recording_id(id.id.clone())
        .recording_name(id.name.clone())
        .with_blueprint(balance_dashboards::blueprint(controllers))
}

/// A free TCP port on 127.0.0.1, for the embedded gRPC server.
fn free_port() -> Result<u16, LoggerError> {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(|e| LoggerError::Sink(format!("no free TCP port on 127.0.0.1: {e}")))
}

/// Waits until something listens on `port` (the gRPC server binds on its own thread).
fn wait_listening(port: u16, limit: Duration) -> bool {
    let start = Instant::now();
    while start.elapsed() < limit {
        if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    false
}

/// The open sinks, and what a user needs to reach the live view.
pub struct Sinks {
    pub file: Option<Writer>,
    pub live: Option<Writer>,
    /// Printed for the user: the web viewer's address.
    pub web_url: Option<String>,
    /// Keeps the web viewer's HTTP server alive; dropped after the writers finish.
    web_server: Option<Box<dyn std::any::Any>>,
}

impl Sinks {
    /// Opens the sinks of a run with `controllers` (for the dashboards) whose robot is `model`.
    pub fn open(
        viewer: &Viewer,
        save: Option<&PathBuf>,
        id: &RecordingId,
        controllers: &[&str],
        model: &RobotModel,
    ) -> Result<Self, LoggerError> {
        let sink_err = |what: String| {
            move |e: &dyn std::fmt::Display| LoggerError::Sink(format!("{what}: {e}"))
        };
        let file = match save {
            Some(path) => {
                let cannot = || {
                    sink_err(format!(
                        "cannot write {}; check the folder exists and is writable",
                        path.display()
                    ))
                };
                // Without Rerun's footer: to write it at the end, the encoder keeps metadata
                // of every chunk in memory (about 70 kB per second of run here), so a long run
                // would grow the logger without bound. `rerun rrd optimize` adds it later.
                let sink = rerun::sink::FileSink::with_options(
                    path,
                    rerun::sink::FileSinkOptions {
                        write_footer: false,
                    },
                )
                .map_err(|e| cannot()(&e))?;
                let rec = builder(id, controllers)
                    .set_sinks(vec![Box::new(sink) as Box<dyn rerun::sink::LogSink>])
                    .map_err(|e| cannot()(&e))?;
                Some(Writer::start("file", rec, 256, Duration::MAX, *model)?)
            }
            None => None,
        };
        let mut web_url = None;
        let mut web_server: Option<Box<dyn std::any::Any>> = None;
        let live = match viewer {
            Viewer::None => None,
            Viewer::Web => {
                let port = free_port()?;
                let options = rerun::ServerOptions {
                    memory_limit: rerun::MemoryLimit::from_bytes(LIVE_HISTORY_BYTES),
                    ..Default::default()
                };
                let grpc = rerun::grpc_server::GrpcServerSink::new("127.0.0.1", port, options)
                    .map_err(|e| sink_err(format!("cannot serve gRPC on 127.0.0.1:{port}"))(&e))?;
                if !wait_listening(port, Duration::from_secs(5)) {
                    return Err(LoggerError::Sink(format!(
                        "the web viewer's gRPC server did not start on 127.0.0.1:{port}; \
                         retry, or use --viewer spawn / --viewer none"
                    )));
                }
                let server = rerun::web_viewer::WebViewerConfig {
                    bind_ip: "127.0.0.1".into(),
                    open_browser: false,
                    ..Default::default()
                }
                .host_web_viewer()
                .map_err(|e| sink_err("cannot serve the web viewer on 127.0.0.1".into())(&e))?;
                web_url = Some(format!(
                    "{}/?url=rerun%2Bhttp://127.0.0.1:{port}/proxy",
                    server.server_url()
                ));
                web_server = Some(Box::new(server));
                let rec = builder(id, controllers)
                    .set_sinks(vec![Box::new(grpc) as Box<dyn rerun::sink::LogSink>])
                    .map_err(|e| sink_err("cannot open the live recording".into())(&e))?;
                Some(Writer::start("live", rec, 32, LIVE_FLUSH_TIMEOUT, *model)?)
            }
            Viewer::Spawn => {
                let rec = builder(id, controllers).spawn().map_err(|e| {
                    sink_err(
                        "cannot spawn the native viewer; put `rerun` 0.36 on PATH \
                         (pip install rerun-sdk==0.36.3) or use --viewer web"
                            .into(),
                    )(&e)
                })?;
                Some(Writer::start("live", rec, 32, LIVE_FLUSH_TIMEOUT, *model)?)
            }
            Viewer::Connect(url) => {
                let rec = builder(id, controllers)
                    .connect_grpc_opts(url.clone())
                    .map_err(|e| {
                        sink_err(format!(
                            "cannot connect to {url:?}; give a URL such as rerun+http://127.0.0.1:9876/proxy"
                        ))(&e)
                    })?;
                Some(Writer::start("live", rec, 32, LIVE_FLUSH_TIMEOUT, *model)?)
            }
        };
        Ok(Self {
            file,
            live,
            web_url,
            web_server,
        })
    }

    /// Writes and flushes everything queued, then stops the web viewer.
    pub fn finish(&mut self) {
        for w in [&mut self.file, &mut self.live].into_iter().flatten() {
            w.finish();
        }
        self.web_server = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::Column;

    fn batch(rows: u64) -> Batch {
        let mut c = Column::default();
        for k in 0..rows {
            c.push(k, k, 0.0);
        }
        Batch {
            scalars: vec![(Arc::from("/x"), c)],
            ..Batch::default()
        }
    }

    #[test]
    fn a_full_queue_drops_and_counts_instead_of_waiting() {
        // A writer whose thread never takes anything: the queue holds `capacity` batches.
        let (queue, rx) = sync_channel::<Batch>(2);
        let mut w = Writer {
            name: "test",
            queue: Some(queue),
            thread: None,
            counts: Arc::default(),
            dropped: 0,
        };
        let start = Instant::now();
        for rows in [10, 20, 30, 40, 0] {
            w.offer(batch(rows));
        }
        assert!(
            start.elapsed() < Duration::from_secs(1),
            "offer must never block"
        );
        assert_eq!(
            w.dropped,
            30 + 40,
            "the two batches beyond the queue are counted"
        );
        assert_eq!(
            rx.try_iter().map(|b| b.rows()).collect::<Vec<_>>(),
            [10, 20]
        );
        drop(rx);
        w.offer(batch(5));
        assert_eq!(
            w.dropped, 75,
            "a writer that is gone loses (and counts) the rest"
        );
    }

    #[test]
    fn viewer_option_parses() {
        let cases: &[(&str, Result<Viewer, &str>)] = &[
            ("web", Ok(Viewer::Web)),
            ("spawn", Ok(Viewer::Spawn)),
            ("none", Ok(Viewer::None)),
            (
                "connect=rerun+http://10.0.0.2:9876/proxy",
                Ok(Viewer::Connect("rerun+http://10.0.0.2:9876/proxy".into())),
            ),
            (
                "connect",
                Ok(Viewer::Connect(rerun::DEFAULT_CONNECT_URL.into())),
            ),
            ("connect=", Err("unknown viewer \"connect=\"")),
            ("browser", Err("unknown viewer \"browser\"; use web")),
        ];
        for (text, expect) in cases {
            match (text.parse::<Viewer>(), expect) {
                (Ok(v), Ok(e)) => {
                    assert_eq!(&v, e);
                    assert_eq!(v.to_string().parse::<Viewer>().unwrap(), v);
                }
                (Err(msg), Err(e)) => assert!(msg.starts_with(e), "{text}: {msg}"),
                (got, _) => panic!("{text}: {got:?}"),
            }
        }
    }
}
