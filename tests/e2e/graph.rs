//! The process graph (issue 2): a lockstep run balances through three processes, runs are
//! reproducible bit for bit, Ctrl-C leaves nothing behind, bad configs start nothing.

use std::collections::BTreeSet;
use std::time::Duration;

use crate::common::*;

const LIMIT: Duration = Duration::from_secs(60);

#[test]
fn lockstep_pid_balances_through_three_processes() {
    let d = domain("pid");
    let out = run(
        &[
            "launch",
            "--mode",
            "lockstep",
            "--duration",
            "5",
            "--rate-hz",
            "1000",
            "--initial-pitch",
            "0.1",
            "--controller",
            "pid",
            "--domain",
            &d,
            "--quiet",
        ],
        LIMIT,
    );
    assert!(
        out.status.success(),
        "stderr:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&out);
    assert_eq!(s["fell"], false, "{s}");
    assert_eq!(s["ticks"], 5000);
    assert_eq!(s["sim_time_s"], 5.0);
    assert_eq!(s["mode"], "lockstep");
    assert_eq!(s["deadline_misses"], 0);
    assert_eq!(s["max_abs_pitch_rad"], 0.1);
    assert!(s["final_pitch_rad"].as_f64().unwrap().abs() < 0.02, "{s}");
    for key in [
        "wall_time_s",
        "rms_pitch_rad",
        "rate_hz",
        "active_controller",
    ] {
        assert!(s.get(key).is_some(), "summary lacks {key}: {s}");
    }
    let procs = s["processes"].as_array().unwrap();
    let roles: BTreeSet<&str> = procs.iter().map(|p| p["role"].as_str().unwrap()).collect();
    // The Rerun logger comes by default (web viewer); it is an observer of the three.
    assert_eq!(
        roles,
        BTreeSet::from(["controller", "logger", "plant", "sensor-noise"])
    );
    let pids: BTreeSet<u64> = procs.iter().map(|p| p["pid"].as_u64().unwrap()).collect();
    assert_eq!(pids.len(), procs.len(), "one process per role: {procs:?}");
    assert!(procs
        .iter()
        .any(|p| p["role"] == "controller" && p["name"] == "pid"));
    assert!(procs.iter().all(|p| p["exit"]["code"] == 0), "{procs:?}");
    assert!(leftovers(&d).is_empty(), "{:?}", leftovers(&d));
}

#[test]
fn same_config_and_seed_give_identical_runs() {
    let dir = scratch("repro");
    let mut runs = Vec::new();
    for i in 0..2 {
        let traj = dir.join(format!("traj{i}.csv"));
        let d = domain(&format!("repro{i}"));
        let out = run(
            &[
                "launch",
                "--mode",
                "lockstep",
                "--duration",
                "2",
                "--seed",
                "7",
                "--domain",
                &d,
                "--quiet",
                "--trajectory",
                traj.to_str().unwrap(),
            ],
            LIMIT,
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        runs.push((summary(&out), std::fs::read(&traj).unwrap()));
    }
    let (a, b) = (&runs[0], &runs[1]);
    assert_eq!(a.1, b.1, "trajectories differ");
    assert!(
        a.1.len() > 2000 * 40,
        "trajectory too short: {} bytes",
        a.1.len()
    );
    for key in [
        "ticks",
        "fell",
        "max_abs_pitch_rad",
        "final_pitch_rad",
        "rms_pitch_rad",
        "final_x_m",
        "deadline_misses",
    ] {
        assert_eq!(a.0[key], b.0[key], "{key}");
    }
    // A different seed is a different run.
    let traj = dir.join("other.csv");
    let d = domain("repro-other");
    let out = run(
        &[
            "launch",
            "--mode",
            "lockstep",
            "--duration",
            "2",
            "--seed",
            "8",
            "--domain",
            &d,
            "--quiet",
            "--trajectory",
            traj.to_str().unwrap(),
        ],
        LIMIT,
    );
    assert!(out.status.success());
    assert_ne!(std::fs::read(&traj).unwrap(), a.1);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn ctrl_c_stops_every_child_and_leaves_no_shared_memory() {
    let d = domain("ctrlc");
    let child = balance(&[
        "launch",
        "--mode",
        "realtime",
        "--duration",
        "0",
        "--domain",
        &d,
        "--quiet",
    ])
    .spawn()
    .unwrap();
    let launcher = child.id();
    // Wait until the graph is up: the domain has shared memory.
    let start = std::time::Instant::now();
    while leftovers(&d).len() < 3 {
        assert!(start.elapsed() < LIMIT, "graph did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));
    // SAFETY: signalling our own child.
    unsafe { libc::kill(launcher as i32, libc::SIGINT) };
    let out = wait_with_watchdog(child, LIMIT);
    assert!(
        out.status.success(),
        "stderr:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&out);
    assert!(s["ticks"].as_u64().unwrap() > 100, "{s}");
    for p in s["processes"].as_array().unwrap() {
        let pid = p["pid"].as_u64().unwrap();
        assert!(!alive(pid), "{} (pid {pid}) is still running", p["role"]);
    }
    assert!(leftovers(&d).is_empty(), "left behind: {:?}", leftovers(&d));
}

#[test]
fn bad_configs_fail_naming_field_and_value_and_start_nothing() {
    let dir = scratch("badcfg");
    let default = String::from_utf8(run(&["config", "default"], LIMIT).stdout).unwrap();
    let write = |name: &str, text: String| {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        path.display().to_string()
    };
    let nan_gain = write(
        "nan.toml",
        default.replacen(
            "preset = \"paper-50\"",
            "params = { kp = nan }\npreset = \"paper-50\"",
            1,
        ),
    );
    let unknown_field = write(
        "unknown.toml",
        default.replacen("[plant]", "[plant]\nmass = 3", 1),
    );
    let unknown_algo = write(
        "algo.toml",
        default.replacen("algo = \"pid\"", "algo = \"pdi\"", 1),
    );
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["--controller", "lqrr"],
            "plant.active_controller = \"lqrr\"",
        ),
        (vec!["--rate-hz", "0"], "run.rate_hz = 0"),
        (vec!["--config", &nan_gain], "kp = NaN"),
        (vec!["--config", &unknown_field], "unknown field `mass`"),
        (vec!["--config", &unknown_algo], "unknown algo \"pdi\""),
        (vec!["--initial-pitch", "3"], "plant.initial.pitch_rad = 3"),
    ];
    for (extra, expect) in cases {
        let d = domain("bad");
        let mut args = vec![
            "launch",
            "--mode",
            "lockstep",
            "--duration",
            "1",
            "--domain",
            &d,
        ];
        args.extend(extra.iter().copied());
        let out = run(&args, LIMIT);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{extra:?} was accepted");
        assert!(
            stderr.contains(expect),
            "{extra:?}: expected {expect:?} in:\n{stderr}"
        );
        assert!(
            !stderr.contains("started"),
            "{extra:?} started processes:\n{stderr}"
        );
        assert!(leftovers(&d).is_empty());
    }
    let _ = std::fs::remove_dir_all(dir);
}
