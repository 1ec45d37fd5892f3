//! The Rerun logger (issue 5): a lockstep run with `--save` gives a `.rrd` that holds every
//! tick of every documented entity with the run's values; a logger started by hand records
//! events and reports sequence gaps; killing the logger mid-run leaves the plant's ticks
//! untouched, and the launcher's restarted logger records the rest of the run to
//! `run.1.rrd`. The `.rrd` files are read back with Rerun's own query API ([`crate::rrd`]).

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use balance_ipc::Graph;
use balance_types::msg::flags;
use balance_types::{
    services, Command, ControllerName, Domain, Event, EventKind, Measurement, PlantState,
};

use crate::common::*;
use crate::rrd::Recording;

const LIMIT: Duration = Duration::from_secs(120);

/// The default configuration's controllers, in order.
const CONTROLLERS: [&str; 3] = ["lqr", "pid", "fuzzy"];

/// One row of `--trajectory`: seq, sim_time_s, x, v, pitch, pitch rate, applied torque.
struct Row {
    seq: i64,
    x: f64,
    v: f64,
    pitch: f64,
    rate: f64,
    applied: f64,
}

fn trajectory(path: &Path) -> Vec<Row> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .skip(1)
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            let n = |i: usize| f[i].parse::<f64>().unwrap();
            Row {
                seq: f[0].parse().unwrap(),
                x: n(2),
                v: n(3),
                pitch: n(4),
                rate: n(5),
                applied: n(6),
            }
        })
        .collect()
}

fn ticks(series: &BTreeMap<i64, (i64, f64)>) -> Vec<i64> {
    series.keys().copied().collect()
}

#[test]
fn saved_recording_holds_every_tick_at_the_documented_paths() {
    let dir = scratch("rrd");
    let (rrd, traj) = (dir.join("run.rrd"), dir.join("traj.csv"));
    let d = domain("rrd");
    let out = run(
        &[
            "launch",
            "--mode",
            "lockstep",
            "--duration",
            "5",
            "--initial-pitch",
            "0.1",
            "--domain",
            &d,
            "--quiet",
            "--viewer",
            "none",
            "--save",
            rrd.to_str().unwrap(),
            "--trajectory",
            traj.to_str().unwrap(),
        ],
        LIMIT,
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "stderr:\n{stderr}");
    let s = summary(&out);
    let logger = &s["logger"];
    assert_eq!(logger["lost_samples"], 0, "{logger}");
    assert_eq!(logger["file"]["dropped"], 0, "{logger}");
    assert_eq!(logger["file"]["failed"], 0, "{logger}");
    assert_eq!(logger["file"]["flushed"], true, "{logger}");
    assert!(s["processes"]
        .as_array()
        .unwrap()
        .iter()
        .any(|p| p["role"] == "logger" && p["exit"]["code"] == 0));

    let rows = trajectory(&traj);
    let last = rows.last().unwrap().seq;
    assert_eq!(last, 5000);
    let rec = Recording::open(&rrd);
    assert_eq!(rec.recording_id, d);
    assert_eq!(rec.application_id, "balance");
    assert!(
        rec.has_blueprint,
        "the dashboards travel with the recording"
    );

    // The documented paths (README, "Rerun entity paths"); /events has entries only when
    // something happens, so the hand-fed test below checks it.
    let mut documented: Vec<String> = [
        "/robot/pitch/true",
        "/robot/pitch/measured",
        "/robot/pitch_rate/true",
        "/robot/pitch_rate/measured",
        "/robot/x/true",
        "/robot/x/measured",
        "/robot/v/true",
        "/robot/v/measured",
        "/torque/applied",
        "/cost/applied",
        "/active_controller",
        "/logger",
    ]
    .map(String::from)
    .to_vec();
    for c in CONTROLLERS {
        documented.push(format!("/torque/controller/{c}"));
        documented.push(format!("/cost/controller/{c}"));
    }
    let entities = rec.entities();
    for p in &documented {
        assert!(
            entities.contains(p),
            "{p} missing; the recording has {entities:?}"
        );
    }

    let every: Vec<i64> = (0..=last).collect();
    let tick_nanos = 1_000_000;
    // Truth: every tick, bit for bit the plant's trajectory, stamped with its sim_time.
    for (path, field) in [
        ("/robot/pitch/true", (|r: &Row| r.pitch) as fn(&Row) -> f64),
        ("/robot/pitch_rate/true", |r| r.rate),
        ("/robot/x/true", |r| r.x),
        ("/robot/v/true", |r| r.v),
    ] {
        let series = rec.scalars(path);
        assert_eq!(ticks(&series), every, "{path}");
        for r in &rows {
            let (nanos, v) = series[&r.seq];
            assert_eq!(v, field(r), "{path} at tick {}", r.seq);
            assert_eq!(
                nanos,
                r.seq * tick_nanos,
                "{path} sim_time at tick {}",
                r.seq
            );
        }
    }
    for path in ["/robot/pitch/measured", "/cost/applied"] {
        assert_eq!(ticks(&rec.scalars(path)), every, "{path}");
    }
    // State k reports the torque applied over tick k − 1; it is logged at k − 1.
    let applied = rec.scalars("/torque/applied");
    assert_eq!(ticks(&applied), (0..last).collect::<Vec<_>>());
    for k in 0..last as usize {
        assert_eq!(applied[&(k as i64)].1, rows[k + 1].applied, "tick {k}");
    }
    for c in CONTROLLERS {
        let path = format!("/torque/controller/{c}");
        assert_eq!(ticks(&rec.scalars(&path)), every, "{path}");
    }
    // The running cost with the default weights, recomputed from the trajectory.
    let (dt, r) = (1e-3, 0.0316);
    let cost = rec.scalars("/cost/applied");
    let mut j = 0.0;
    for k in 0..=last as usize {
        if k > 0 {
            let (p, w) = (rows[k - 1].pitch, rows[k - 1].rate);
            let u = rows[k].applied / r;
            j += (10.0 * p * p + 100.0 * w * w) * dt + 0.001 * u * u * dt;
        }
        let logged = cost[&(k as i64)].1;
        assert!(
            (logged - j).abs() <= 1e-9 * j.max(1e-12),
            "J at tick {k}: {logged} vs {j}"
        );
    }
    assert!(j > 0.0);
    assert_eq!(rec.texts("/active_controller"), vec![(0, "lqr".to_owned())]);
    let logger_texts = rec.texts("/logger");
    assert!(
        logger_texts.iter().any(|(_, t)| t.contains("lost 0")),
        "{logger_texts:?}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// Publishes a hand-made run into `domain`: ticks 0..=`last` with states 50..=52 missing,
/// measurements for every tick, commands from `lqr` for every tick and from `pid` for every
/// tick but 10, and one swap event at tick 20. States are re-sent once (as the lockstep plant
/// does) to show repeats are not logged twice.
fn publish_run(domain: &Domain, last: u64) {
    let graph = Graph::join(domain, "test-feed").unwrap();
    let states = graph
        .publisher::<PlantState>(services::STATE, services::STATE_READY)
        .unwrap();
    let measurements = graph
        .publisher::<Measurement>(services::MEASUREMENT, services::MEASUREMENT_READY)
        .unwrap();
    let commands = graph
        .publisher::<Command>(services::COMMAND, services::COMMAND_READY)
        .unwrap();
    let events = graph
        .publisher::<Event>(services::EVENTS, "balance/events/ready")
        .unwrap();
    let lqr = ControllerName::new("lqr").unwrap();
    let pid = ControllerName::new("pid").unwrap();
    let tick_nanos = 1_000_000;
    for k in 0..=last {
        let state = PlantState {
            seq: k,
            sim_time_nanos: k * tick_nanos,
            tick_nanos,
            x_m: k as f64 * 1e-3,
            v_mps: 0.5,
            pitch_rad: 0.1 - k as f64 * 1e-4,
            pitch_rate_radps: -0.1,
            applied_torque_nm: 0.01 * k as f64,
            active: if k < 20 { lqr } else { pid },
            flags: if k == last { flags::FINAL } else { 0 },
            _reserved: 0,
        };
        if !(50..=52).contains(&k) {
            states.send(state).unwrap();
            states.send(state).unwrap();
        }
        let m = Measurement {
            seq: state.seq,
            sim_time_nanos: state.sim_time_nanos,
            tick_nanos,
            x_m: state.x_m,
            v_mps: state.v_mps,
            pitch_rad: state.pitch_rad + 1e-3,
            pitch_rate_radps: state.pitch_rate_radps,
            applied_torque_nm: state.applied_torque_nm,
            active: state.active,
            flags: state.flags,
            _reserved: 0,
        };
        measurements.send(m).unwrap();
        for (name, torque) in [(lqr, -0.2), (pid, 0.3)] {
            if name == pid && k == 10 {
                continue;
            }
            commands
                .send(Command {
                    seq: k,
                    torque_nm: torque,
                    controller: name,
                    pid: std::process::id(),
                    _reserved: 0,
                })
                .unwrap();
        }
        if k == 20 {
            let mut e = Event::new(
                EventKind::Swap,
                k,
                k * tick_nanos,
                "swap lqr -> pid (bumpless)",
            );
            e.controller = pid;
            e.previous = lqr;
            events.send(e).unwrap();
        }
        std::thread::sleep(Duration::from_micros(200));
    }
}

#[test]
fn logger_started_by_hand_records_events_and_reports_gaps() {
    let dir = scratch("byhand");
    let (rrd, stats, ready) = (
        dir.join("feed.rrd"),
        dir.join("stats.json"),
        dir.join("ready"),
    );
    let d = domain("byhand");
    let child = balance(&[
        "logger",
        "--domain",
        &d,
        "--viewer",
        "none",
        "--save",
        rrd.to_str().unwrap(),
        "--stats-out",
        stats.to_str().unwrap(),
        "--ready-file",
        ready.to_str().unwrap(),
    ])
    .spawn()
    .unwrap();
    let start = Instant::now();
    while !ready.exists() {
        assert!(start.elapsed() < LIMIT, "the logger never got ready");
        std::thread::sleep(Duration::from_millis(10));
    }
    let domain: Domain = d.parse().unwrap();
    let last = 199;
    publish_run(&domain, last);
    let out = wait_with_watchdog(child, LIMIT);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "stderr:\n{stderr}");
    assert!(
        stderr.contains("lost 3 sample(s) of state: ticks 50..=52")
            && stderr.contains("lost 1 sample(s) of command/pid: ticks 10..=10"),
        "the gaps are reported on stderr:\n{stderr}"
    );

    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    for (key, expect) in [
        ("/lost_samples", 4),
        ("/events", 1),
        ("/state/received", last - 2),
        ("/state/repeats", last - 2),
        ("/state/missing", 3),
        ("/state/gaps", 1),
        ("/measurement/missing", 0),
        ("/command/lqr/received", last + 1),
        ("/command/pid/missing", 1),
        ("/command/fuzzy/received", 0),
        ("/file/dropped", 0),
    ] {
        assert_eq!(
            s.pointer(key).and_then(|v| v.as_u64()),
            Some(expect),
            "{key}: {s}"
        );
    }

    let rec = Recording::open(&rrd);
    let pitch = rec.scalars("/robot/pitch/true");
    let expect: Vec<i64> = (0..=last as i64)
        .filter(|k| !(50..=52).contains(k))
        .collect();
    assert_eq!(pitch.keys().copied().collect::<Vec<_>>(), expect);
    assert_eq!(pitch[&7].1, 0.1 - 7.0 * 1e-4);
    assert_eq!(
        rec.scalars("/robot/pitch/measured")[&7].1,
        0.1 - 7.0 * 1e-4 + 1e-3
    );
    assert_eq!(rec.scalars("/torque/controller/pid")[&11].1, 0.3);
    assert!(!rec.scalars("/torque/controller/pid").contains_key(&10));
    assert_eq!(
        rec.texts("/events"),
        vec![(20, "swap: swap lqr -> pid (bumpless)".to_owned())]
    );
    assert_eq!(
        rec.texts("/active_controller"),
        vec![(0, "lqr".to_owned()), (20, "pid".to_owned())]
    );
    let reports = rec.texts("/logger");
    assert!(
        reports
            .iter()
            .any(|(tick, t)| *tick == 53 && t.contains("lost 3 sample(s) of state")),
        "{reports:?}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// The pid of the launcher's child started as `balance logger`.
fn logger_pid(launcher: u32) -> Option<u32> {
    children(launcher)
        .into_iter()
        .find(|(_, role)| role == "logger")
        .map(|(pid, _)| pid)
}

/// Forwards `child`'s stderr line by line (the launcher prints the web viewer's URL and the
/// plant's progress there while it runs).
pub fn stderr_lines(child: &mut std::process::Child) -> std::sync::mpsc::Receiver<String> {
    use std::io::BufRead;
    let (tx, rx) = std::sync::mpsc::channel();
    let stderr = child.stderr.take().expect("stderr is piped");
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// Reads `lines` until one satisfies `pred` (within `limit`); returns it and all lines read.
pub fn wait_for_line(
    lines: &std::sync::mpsc::Receiver<String>,
    limit: Duration,
    pred: impl Fn(&str) -> bool,
) -> (String, Vec<String>) {
    let start = Instant::now();
    let mut seen = Vec::new();
    loop {
        let left = limit.saturating_sub(start.elapsed());
        match lines.recv_timeout(left) {
            Ok(line) => {
                seen.push(line.clone());
                if pred(&line) {
                    return (line, seen);
                }
            }
            Err(_) => panic!(
                "no such line within {limit:?}; stderr so far:\n{}",
                seen.join("\n")
            ),
        }
    }
}

#[test]
fn a_killed_logger_leaves_the_plant_ticking_and_its_successor_records_on() {
    let dir = scratch("killlogger");
    let (rrd, traj) = (dir.join("run.rrd"), dir.join("traj.csv"));
    let d = domain("killlogger");
    let mut child = balance(&[
        "launch",
        "--mode",
        "realtime",
        "--duration",
        "3",
        "--domain",
        &d,
        "--viewer",
        "none",
        "--save",
        rrd.to_str().unwrap(),
        "--trajectory",
        traj.to_str().unwrap(),
    ])
    .spawn()
    .unwrap();
    let lines = stderr_lines(&mut child);
    // The plant reports progress about once a second of the run: kill the logger then.
    let (_, mut stderr) = wait_for_line(&lines, LIMIT, |l| l.starts_with("plant: t = "));
    let logger = logger_pid(child.id()).expect("the launcher started a logger");
    // SAFETY: signalling a process of this test's own launcher.
    unsafe { libc::kill(logger as i32, libc::SIGKILL) };

    let out = wait_with_watchdog(child, LIMIT);
    stderr.extend(lines.try_iter());
    let stderr = stderr.join("\n");
    assert!(
        out.status.success(),
        "a dead logger must not fail the run:\n{stderr}"
    );
    let s = summary(&out);
    assert_eq!(s["ticks"], 3000, "{s}");
    let loggers = processes_of(&s, "logger");
    assert_eq!(loggers.len(), 2, "killed and restarted: {loggers:?}");
    assert_eq!(loggers[0]["exit"]["signal"], libc::SIGKILL, "{s}");
    assert_eq!(loggers[1]["exit"]["code"], 0, "{s}");
    let plant = processes_of(&s, "plant")[0];
    assert_eq!(plant["exit"]["code"], 0, "{plant}");
    let seqs: Vec<i64> = trajectory(&traj).iter().map(|r| r.seq).collect();
    assert_eq!(
        seqs,
        (0..=3000).collect::<Vec<_>>(),
        "the plant's ticks have a gap"
    );
    let second = dir.join("run.1.rrd");
    assert!(
        stderr.contains("logger logger")
            && stderr.contains("was killed by signal 9 (SIGKILL)")
            && stderr.contains(&format!("the recording goes on in {}", second.display())),
        "its exit and restart are reported:\n{stderr}"
    );
    assert_eq!(
        s["logger"]["recordings"],
        serde_json::json!([rrd, second]),
        "{}",
        s["logger"]
    );
    // The first file holds the run from tick 0 up to the kill, the second from its start to
    // the final tick, each without a hole, both under the run's recording id.
    let first = Recording::open(&rrd);
    let before = ticks(&first.scalars("/robot/pitch/true"));
    let rec = Recording::open(&second);
    let after = ticks(&rec.scalars("/robot/pitch/true"));
    assert_eq!(
        (first.recording_id.as_str(), rec.recording_id.as_str()),
        (d.as_str(), d.as_str())
    );
    assert!(rec.has_blueprint);
    assert_eq!(before.first(), Some(&0));
    let (start, end) = (after[0], *after.last().unwrap());
    assert!(
        start > *before.last().unwrap(),
        "the second file starts after the first ends"
    );
    assert_eq!(end, 3000, "the restarted logger records to the final tick");
    assert_eq!(after, (start..=end).collect::<Vec<_>>());
    assert_eq!(before, (0..=*before.last().unwrap()).collect::<Vec<_>>());
    assert!(leftovers(&d).is_empty(), "left behind: {:?}", leftovers(&d));
    let _ = std::fs::remove_dir_all(dir);
}
