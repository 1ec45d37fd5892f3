//! Graphs of one user are not readable or writable by another: every shared-memory segment,
//! socket and record iceoryx2 creates for a domain has no group or other permission bits
//! (see SECURITY.md for the threat model). Within the user, forged commands — another
//! controller's name, ticks from the far future, replays of the past — are refused or
//! ignored, counted, and never applied.

use std::os::unix::fs::PermissionsExt;
use std::time::{Duration, Instant};

use balance_ipc::Graph;
use balance_types::{services, Command, ControllerName, Domain, PlantState};

use crate::common::*;

#[test]
fn domain_files_are_private_to_their_user() {
    let d = domain("perm");
    let child = balance(&[
        "launch",
        "--mode",
        "realtime",
        "--duration",
        "3",
        "--domain",
        &d,
        "--quiet",
        "--viewer",
        "none",
    ])
    .spawn()
    .unwrap();
    let start = Instant::now();
    let mut files = Vec::new();
    while files.len() < 10 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the graph did not start"
        );
        std::thread::sleep(Duration::from_millis(50));
        files = leftovers(&d);
    }
    for f in &files {
        let Ok(meta) = std::fs::metadata(f) else {
            continue;
        };
        let mode = meta.permissions().mode() & 0o777;
        assert_eq!(
            mode & 0o077,
            0,
            "{f} has mode {mode:o}: group or others may access it"
        );
    }
    let out = wait_with_watchdog(child, Duration::from_secs(60));
    assert!(out.status.success());
}

#[test]
fn forged_commands_are_counted_and_never_applied() {
    let dir = scratch("forge");
    let traj = dir.join("traj.csv");
    let d = domain("forge");
    let child = balance(&[
        "launch",
        "--mode",
        "realtime",
        "--duration",
        "3",
        "--domain",
        &d,
        "--quiet",
        "--viewer",
        "none",
        "--trajectory",
        traj.to_str().unwrap(),
    ])
    .spawn()
    .unwrap();
    let start = Instant::now();
    let s = loop {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the graph did not start"
        );
        std::thread::sleep(Duration::from_millis(50));
        match status(&d) {
            Some(s) if s["ticks"].as_u64().unwrap_or(0) >= 500 => break s,
            _ => {}
        }
    };
    let pid_of = |name: &str| {
        s["controllers"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["name"] == name)
            .unwrap()["pid"]
            .as_u64()
            .unwrap() as u32
    };
    let (lqr, pid) = (
        ControllerName::new("lqr").unwrap(),
        ControllerName::new("pid").unwrap(),
    );
    let (lqr_pid, pid_pid, own) = (pid_of("lqr"), pid_of("pid"), std::process::id());
    // Torques no controller here commands, so the trajectory shows whether one was applied.
    const FORGED: [f64; 3] = [0.9, 0.55, 0.8];
    let forge = |seq, torque_nm, controller, pid| Command {
        seq,
        torque_nm,
        controller,
        pid,
        _reserved: 0,
    };
    let mut sent = 0u64;
    {
        let graph = Graph::join(&Domain::new(&d).unwrap(), "test-forger").unwrap();
        let states = graph
            .subscriber::<PlantState>(services::STATE, None)
            .unwrap();
        let commands = graph
            .publisher::<Command>(services::COMMAND, services::COMMAND_READY)
            .unwrap();
        let mut last = 0;
        let until = Instant::now() + Duration::from_millis(800);
        while Instant::now() < until {
            while let Some(state) = states.try_recv().unwrap() {
                if state.seq <= last {
                    continue;
                }
                last = state.seq;
                let k = state.seq;
                for c in [
                    // The active controller's name, this process's pid: an impostor.
                    forge(k, FORGED[0], lqr, own),
                    // The same, as garbage: it must not make the watchdog drop lqr.
                    forge(k + 1_000_000, FORGED[1], lqr, own),
                    // A shadow controller's name and pid, for a tick far in the future.
                    forge(k + 1_000_000, FORGED[1], pid, pid_pid),
                    // A replay of the past under the real lqr: late, so never applied.
                    forge(k.saturating_sub(5), FORGED[2], lqr, lqr_pid),
                ] {
                    commands.send(c).unwrap();
                }
                sent += 1;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }
    assert!(sent > 100, "forged for {sent} ticks only");
    let out = wait_with_watchdog(child, Duration::from_secs(60));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&out);
    assert_eq!(s["ticks"], 3000, "{s}");
    assert_eq!(s["fell"], false, "{s}");
    assert_eq!(s["impostor_commands"], 2 * sent, "{s}");
    assert_eq!(
        s["rejected_commands"],
        3 * sent,
        "impostors and future ticks: {s}"
    );
    assert_eq!(s["active_controller"], "lqr", "{s}");
    assert_eq!(s["watchdog_events"], 0, "{s}");
    let applied: Vec<f64> = std::fs::read_to_string(&traj)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(applied.len(), 3001);
    assert!(
        applied.iter().all(|t| !FORGED.contains(t)),
        "a forged torque was applied"
    );
    assert!(leftovers(&d).is_empty(), "{:?}", leftovers(&d));
    let _ = std::fs::remove_dir_all(dir);
}
