//! Helpers shared by the end-to-end tests: running `balance` with a watchdog, unique
//! domains, and reading the summary line.

use std::io::Read;
use std::path::PathBuf;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

pub const BALANCE: &str = env!("CARGO_BIN_EXE_balance");

/// A domain name no other test (or concurrent test run) uses.
pub fn domain(test: &str) -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos()
        % 1_000_000_000;
    format!("t-{test}-{}-{nanos}", std::process::id())
}

/// A scratch folder for one test.
pub fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("balance-e2e-{}", domain(test)));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn balance(args: &[&str]) -> Command {
    let mut cmd = Command::new(BALANCE);
    cmd.args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    cmd
}

/// Waits for `child` with a watchdog: past `limit` the child is killed and the test fails.
pub fn wait_with_watchdog(mut child: Child, limit: Duration) -> Output {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut stdout = Vec::new();
            let mut stderr = Vec::new();
            child.stdout.take().map(|mut s| s.read_to_end(&mut stdout));
            child.stderr.take().map(|mut s| s.read_to_end(&mut stderr));
            return Output {
                status,
                stdout,
                stderr,
            };
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("watchdog: balance did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Runs `balance args…` to completion (at most `limit`).
pub fn run(args: &[&str], limit: Duration) -> Output {
    wait_with_watchdog(balance(args).spawn().expect("cannot start balance"), limit)
}

/// The JSON summary line `balance launch` prints last on stdout.
pub fn summary(out: &Output) -> Value {
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().last().unwrap_or_else(|| {
        panic!(
            "no summary; stderr:\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    serde_json::from_str(line).unwrap_or_else(|e| panic!("summary is not JSON ({e}): {line}"))
}

/// The entries of a launch summary's `processes` that ran as `role`, in start order.
pub fn processes_of<'a>(summary: &'a Value, role: &str) -> Vec<&'a Value> {
    summary["processes"]
        .as_array()
        .map(|ps| ps.iter().filter(|p| p["role"] == role).collect())
        .unwrap_or_default()
}

/// Files of `domain` left under iceoryx2's roots.
pub fn leftovers(domain: &str) -> Vec<String> {
    let prefix = format!("balance_{domain}_");
    let mut found = Vec::new();
    fn walk(dir: &std::path::Path, prefix: &str, found: &mut Vec<String>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if name.starts_with(prefix) {
                found.push(e.path().display().to_string());
            } else if e.file_type().map(|t| t.is_dir()).unwrap_or(false) {
                walk(&e.path(), prefix, found);
            }
        }
    }
    for root in ["/dev/shm", "/tmp/iceoryx2"] {
        walk(std::path::Path::new(root), &prefix, &mut found);
    }
    found
}

/// Whether a process with this pid still exists (and is not a zombie).
pub fn alive(pid: u64) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => !stat
            .split(')')
            .nth(1)
            .map(|r| r.trim_start().starts_with('Z'))
            .unwrap_or(false),
        Err(_) => false,
    }
}

/// The processes whose parent is `parent`, each with its first argument (the role a
/// launcher started it as: `plant`, `logger`, …).
pub fn children(parent: u32) -> Vec<(u32, String)> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
        let ppid = stat
            .rsplit(')')
            .next()
            .and_then(|rest| rest.split_whitespace().nth(1))
            .and_then(|p| p.parse::<u32>().ok());
        if ppid != Some(parent) {
            continue;
        }
        let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
        let role = cmdline
            .split(|b| *b == 0)
            .nth(1)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .unwrap_or_default();
        found.push((pid, role));
    }
    found
}

/// `balance status --json` of a running graph, or `None` while it is not up (yet).
pub fn status(domain: &str) -> Option<Value> {
    let out = run(
        &["status", "--domain", domain, "--json"],
        Duration::from_secs(20),
    );
    out.status
        .success()
        .then(|| serde_json::from_slice(&out.stdout).unwrap())
}

/// The events of a running graph, read by this test process as a node of its own in the
/// domain. Drop it before the graph ends: the launcher removes a domain's files only once
/// no node of it lives.
pub struct EventWatch {
    events: balance_ipc::Subscriber<balance_types::Event>,
    control: balance_ipc::Client<
        balance_types::control::ControlRequest,
        balance_types::control::ControlReply,
    >,
    graph: balance_ipc::Graph,
}

impl EventWatch {
    pub fn join(domain: &str) -> Self {
        let domain = balance_types::Domain::new(domain).unwrap();
        let graph = balance_ipc::Graph::join(&domain, "test-events").unwrap();
        let events = graph
            .subscriber(balance_types::services::EVENTS, None)
            .unwrap();
        let control = graph.client(balance_types::services::CONTROL).unwrap();
        Self {
            events,
            control,
            graph,
        }
    }

    /// The plant's status, asked from this process: answered at the next tick boundary,
    /// without the start-up time of a `balance status` process (long on a loaded machine).
    pub fn status(&self) -> Value {
        let request = balance_types::control::ControlRequest::new(
            balance_types::control::RequestKind::Status,
        );
        let reply = self
            .control
            .call(request, self.graph.domain(), Duration::from_secs(5))
            .expect("the plant answers a status request");
        serde_json::from_str(reply.text()).expect("the status is JSON")
    }

    /// Appends every event received since the last call.
    pub fn poll(&self, into: &mut Vec<balance_types::Event>) {
        while let Some(e) = self.events.try_recv().unwrap() {
            into.push(e);
        }
    }
}
