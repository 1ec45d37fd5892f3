//! The kill matrix (issue 8), for the roles not covered elsewhere (controller: swap.rs,
//! logger: logger.rs). Killing sensor-noise starves the plant: it holds the last torque,
//! then ramps it to zero, reports the starvation (events, status, summary) without blaming
//! the controller, and the loop resumes once the launcher has restarted the sensor. A
//! stopped sensor shows the whole safe command: hold, ramp, zero, and back. Killing the
//! plant ends the run with a report; killing the whole graph, launcher included, leaves
//! stale resources that `doctor` lists and `clean` (or the next `launch`) removes.

use std::time::{Duration, Instant};

use balance_types::{Event, EventKind};
use serde_json::Value;

use crate::common::*;

const LIMIT: Duration = Duration::from_secs(90);

/// Waits until the graph of `domain` has run `ticks` ticks; returns its status.
fn wait_ticks(domain: &str, ticks: u64) -> Value {
    let start = Instant::now();
    loop {
        assert!(start.elapsed() < LIMIT, "the graph did not start");
        std::thread::sleep(Duration::from_millis(50));
        if let Some(s) = status(domain) {
            if s["ticks"].as_u64().unwrap_or(0) >= ticks {
                return s;
            }
        }
    }
}

/// The pid of the domain's sensor-noise, from `balance doctor`.
fn sensor_pid(domain: &str) -> i32 {
    let out = run(&["doctor", "--domain", domain], LIMIT);
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with("sensor-noise") && l.ends_with("alive"))
        .unwrap_or_else(|| panic!("no live sensor-noise in:\n{text}"));
    line.split_whitespace().nth(2).unwrap().parse().unwrap()
}

/// Collects the events of tick `from` on until one of `kind` arrives (at most `limit`);
/// returns all of them. Earlier ones are dropped: on a loaded machine a starvation of its
/// own may be under way when a test starts watching.
fn events_until(watch: &EventWatch, kind: EventKind, from: u64, limit: Duration) -> Vec<Event> {
    let start = Instant::now();
    let mut events = Vec::new();
    while !events.iter().any(|e: &Event| e.kind() == Some(kind)) {
        assert!(
            start.elapsed() < limit,
            "no {} event within {limit:?}; got: {:?}",
            kind.name(),
            events
                .iter()
                .map(|e| e.text().to_owned())
                .collect::<Vec<_>>()
        );
        std::thread::sleep(Duration::from_millis(10));
        watch.poll(&mut events);
        events.retain(|e| e.seq >= from);
    }
    events
}

/// The plant's current tick, asked in-process just before a fault is injected.
fn tick_now(watch: &EventWatch) -> u64 {
    watch.status()["ticks"].as_u64().expect("status has ticks")
}

fn find(events: &[Event], kind: EventKind) -> Event {
    *events.iter().find(|e| e.kind() == Some(kind)).unwrap()
}

#[test]
fn killed_sensor_noise_starves_the_plant_is_restarted_and_the_loop_resumes() {
    let dir = scratch("kill-sensor");
    // A short hold, so that the starvation surely begins before the restarted sensor's
    // first measurement (a restart takes some 20 ms here: about the default hold).
    let default = String::from_utf8(run(&["config", "default"], LIMIT).stdout).unwrap();
    let cfg = dir.join("c.toml");
    std::fs::write(
        &cfg,
        default.replacen("starvation_hold_ms = 20", "starvation_hold_ms = 5", 1),
    )
    .unwrap();
    let d = domain("kill-sensor");
    let mut child = balance(&[
        "launch",
        "--config",
        cfg.to_str().unwrap(),
        "--mode",
        "realtime",
        "--duration",
        "5",
        "--domain",
        &d,
        "--quiet",
        "--viewer",
        "none",
    ])
    .spawn()
    .unwrap();
    let lines = crate::logger::stderr_lines(&mut child);
    wait_ticks(&d, 1000);
    let watch = EventWatch::join(&d);
    let pid = sensor_pid(&d);
    let from = tick_now(&watch);
    // SAFETY: a process of our own test's graph.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let mut events = events_until(&watch, EventKind::Starved, from, Duration::from_secs(10));
    let starved = find(&events, EventKind::Starved);
    events.extend(events_until(
        &watch,
        EventKind::Fed,
        starved.seq,
        Duration::from_secs(10),
    ));
    drop(watch);
    let fed = find(&events, EventKind::Fed);
    assert!(starved.seq < fed.seq, "{} / {}", starved.text(), fed.text());
    assert!(
        fed.value >= 5.0,
        "starved for {} ms, less than the hold",
        fed.value
    );
    // The loop resumes: the active controller answers current ticks again.
    let resumed = Instant::now();
    loop {
        assert!(
            resumed.elapsed() < Duration::from_secs(10),
            "the loop did not resume after the sensor was restarted"
        );
        std::thread::sleep(Duration::from_millis(50));
        let Some(s) = status(&d) else { continue };
        let ticks = s["ticks"].as_u64().unwrap_or(0);
        let active = s["active_controller"].as_str().unwrap_or("").to_string();
        let answered = s["controllers"]
            .as_array()
            .and_then(|cs| cs.iter().find(|c| c["name"] == active.as_str()))
            .and_then(|c| c["last_tick"].as_u64());
        if answered.is_some_and(|t| t + 5 >= ticks) {
            assert_eq!(s["starvation"]["starved_since_tick"], Value::Null, "{s}");
            break;
        }
    }
    let out = wait_with_watchdog(child, LIMIT);
    let stderr: Vec<String> = lines.try_iter().collect();
    assert!(out.status.success(), "{}", stderr.join("\n"));
    let s = summary(&out);
    assert_eq!(s["ticks"], 5000, "the plant stopped ticking");
    let sensors = processes_of(&s, "sensor-noise");
    assert_eq!(sensors.len(), 2, "killed and restarted: {sensors:?}");
    assert_eq!(sensors[0]["exit"]["signal"], 9);
    let st = &s["starvation"];
    assert!(st["episodes"].as_u64().unwrap() >= 1, "{st}");
    assert!(st["starved_ticks"].as_u64().unwrap() >= 1, "{st}");
    // Every tick without a measurement is a deadline miss, but not the controller's: the
    // watchdog leaves the active controller in charge.
    let unmeasured = st["unmeasured_misses"].as_u64().unwrap();
    assert!(unmeasured >= 5, "{st}");
    assert!(s["deadline_misses"].as_u64().unwrap() >= unmeasured, "{s}");
    assert_eq!(s["active_controller"], "lqr", "{s}");
    assert_eq!(s["watchdog_events"], 0, "{s}");
    assert!(
        stderr.iter().any(|l| l.starts_with("plant: starved:"))
            && stderr.iter().any(|l| l.starts_with("plant: fed again")),
        "the plant reports the starvation:\n{}",
        stderr.join("\n")
    );
    assert!(leftovers(&d).is_empty(), "{:?}", leftovers(&d));
    let _ = std::fs::remove_dir_all(dir);
}

/// One row of `--trajectory`: (tick, applied torque over the previous tick).
fn applied_torques(path: &std::path::Path) -> Vec<(u64, f64)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[6].parse().unwrap())
        })
        .collect()
}

#[test]
fn a_stopped_sensor_gets_hold_then_ramp_to_zero_torque_then_control_again() {
    // The default config: hold 20 ms, ramp 100 ms, at 1 kHz.
    const HOLD: u64 = 20;
    const RAMP: u64 = 100;
    let dir = scratch("stop-sensor");
    let traj = dir.join("traj.csv");
    let d = domain("stop-sensor");
    let child = balance(&[
        "launch",
        "--mode",
        "realtime",
        "--duration",
        "4",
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
    wait_ticks(&d, 1000);
    let watch = EventWatch::join(&d);
    let pid = sensor_pid(&d);
    // The stop lasts STOP whatever else this machine does (a longer one would let the robot
    // fall under the zero torque after the ramp, and prove nothing more).
    const STOP: Duration = Duration::from_millis(300);
    let from = tick_now(&watch);
    let stopped = Instant::now();
    // SAFETY: a process of our own test's graph; it is continued below.
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    let mut events = events_until(&watch, EventKind::Starved, from, Duration::from_secs(5));
    let during = watch.status();
    std::thread::sleep(STOP.saturating_sub(stopped.elapsed()));
    let resumed = tick_now(&watch);
    // SAFETY: as above.
    unsafe { libc::kill(pid, libc::SIGCONT) };
    let b = find(&events, EventKind::Starved).seq;
    events.extend(events_until(
        &watch,
        EventKind::Fed,
        b,
        Duration::from_secs(5),
    ));
    drop(watch);
    assert!(
        during["starvation"]["starved_since_tick"].is_u64(),
        "status shows the starvation: {}",
        during["starvation"]
    );
    let out = wait_with_watchdog(child, LIMIT);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&out);
    assert_eq!(s["ticks"], 4000, "{s}");
    assert_eq!(s["fell"], false, "{s}");
    assert_eq!(s["active_controller"], "lqr", "{s}");
    assert_eq!(
        s["watchdog_events"], 0,
        "a starved loop is not the controller's fault: {s}"
    );

    // Tick `b` is the first under the safe command, `f` the first with measurements again.
    let (b, f) = (
        find(&events, EventKind::Starved).seq,
        find(&events, EventKind::Fed).seq,
    );
    let held = find(&events, EventKind::Starved).value;
    // Starved over the whole stop, in the plant's own ticks: on a loaded machine the plant
    // may run fewer than 300 in those 300 ms (it catches up afterwards, fed again).
    assert!(
        b <= from + HOLD + 20 && f >= resumed,
        "starved from tick {b} to {f}; the sensor was stopped at tick {from} and continued at {resumed}"
    );
    assert!(
        f - b > RAMP + 20,
        "the stop ({from} to {resumed}) covers the {HOLD}-tick hold and the {RAMP}-tick ramp: {b} to {f}"
    );
    let rows = applied_torques(&traj);
    // Row j + 1 holds the torque applied over tick j.
    let torque = |j: u64| {
        let (seq, t) = rows[j as usize + 1];
        assert_eq!(seq, j + 1);
        t
    };
    for j in b - HOLD..b {
        assert_eq!(
            torque(j),
            held,
            "tick {j}: the last torque is held for {HOLD} ms"
        );
    }
    for j in b..f {
        let step = (j - b + 1).min(RAMP);
        let expect = held * (1.0 - step as f64 / RAMP as f64);
        assert!(
            (torque(j) - expect).abs() <= 1e-12,
            "tick {j}: {} N·m, the ramp from {held} wants {expect}",
            torque(j)
        );
    }
    assert!(
        (b + RAMP..f).all(|j| torque(j) == 0.0),
        "zero torque after the ramp"
    );
    assert!(
        (f..f + 20).any(|j| torque(j) != 0.0),
        "the controller's commands are applied again from tick {f}"
    );
    let st = &s["starvation"];
    assert!(st["starved_ticks"].as_u64().unwrap() >= f - b, "{st}");
    assert!(
        st["longest_unmeasured_ticks"].as_u64().unwrap() >= f - b + HOLD,
        "{st}"
    );
    assert!(leftovers(&d).is_empty(), "{:?}", leftovers(&d));
    let _ = std::fs::remove_dir_all(dir);
}

/// Starts a realtime graph in `domain` that runs until stopped, and waits until it ticks.
fn start_endless(domain: &str) -> (std::process::Child, Value) {
    let child = balance(&[
        "launch",
        "--mode",
        "realtime",
        "--duration",
        "0",
        "--domain",
        domain,
        "--quiet",
        "--viewer",
        "none",
    ])
    .spawn()
    .unwrap();
    let s = wait_ticks(domain, 500);
    (child, s)
}

/// A short lockstep run in `domain`.
fn launch_again(domain: &str) -> std::process::Output {
    run(
        &[
            "launch",
            "--mode",
            "lockstep",
            "--duration",
            "1",
            "--domain",
            domain,
            "--quiet",
            "--viewer",
            "none",
        ],
        LIMIT,
    )
}

/// [`launch_again`], which must succeed and run its 1000 ticks.
fn launches_again(domain: &str) -> std::process::Output {
    let out = launch_again(domain);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(summary(&out)["ticks"], 1000);
    out
}

#[test]
fn a_killed_plant_is_reported_and_the_same_domain_launches_again() {
    let d = domain("kill-plant");
    let (child, s) = start_endless(&d);
    // A second graph in a domain in use is refused, and harms nothing.
    let second = launch_again(&d);
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success(), "{stderr}");
    assert!(
        stderr.contains(&format!("domain {d} is in use")) && !stderr.contains("started"),
        "{stderr}"
    );
    let plant = s["plant"]["pid"].as_i64().unwrap();
    // SAFETY: a process of our own test's graph.
    unsafe { libc::kill(plant as i32, libc::SIGKILL) };
    let out = wait_with_watchdog(child, LIMIT);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(1),
        "a dead plant fails the run:
{stderr}"
    );
    assert!(
        stderr.contains(&format!(
            "plant plant (pid {plant}) was killed by signal 9 (SIGKILL)"
        )),
        "the launcher names the role and the signal:
{stderr}"
    );
    let s = summary(&out);
    let error = s["error"].as_str().unwrap_or_default();
    assert!(
        error.contains("the plant") && error.contains("signal 9 (SIGKILL)"),
        "{s}"
    );
    assert_eq!(s["plant_exit"]["signal"], 9, "{s}");
    assert_eq!(s["domain"], d.as_str());
    for p in s["processes"].as_array().unwrap() {
        let pid = p["pid"].as_u64().unwrap();
        assert!(!alive(pid), "{} (pid {pid}) outlived the plant", p["role"]);
    }
    assert!(leftovers(&d).is_empty(), "{:?}", leftovers(&d));
    // The same domain again, with no clean-up by hand.
    launches_again(&d);
    assert!(leftovers(&d).is_empty(), "{:?}", leftovers(&d));
}

/// SIGKILLs the launcher of `child` and then each of its children: nothing of the graph
/// gets to clean up. Returns the children's roles.
fn kill_whole_graph(mut child: std::process::Child) -> Vec<String> {
    let kids = children(child.id());
    // SAFETY: our own child and its children.
    unsafe { libc::kill(child.id() as i32, libc::SIGKILL) };
    let _ = child.wait();
    for (pid, _) in &kids {
        unsafe { libc::kill(*pid as i32, libc::SIGKILL) };
    }
    let start = Instant::now();
    while kids.iter().any(|(pid, _)| alive(*pid as u64)) {
        assert!(start.elapsed() < LIMIT, "killed processes still run");
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut roles: Vec<String> = kids.into_iter().map(|(_, role)| role).collect();
    roles.sort();
    roles
}

fn doctor(domain: &str) -> String {
    let out = run(&["doctor", "--domain", domain], LIMIT);
    assert!(out.status.success());
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn a_graph_killed_with_its_launcher_is_listed_by_doctor_and_removed_by_clean() {
    let d = domain("kill-all");
    let (child, _) = start_endless(&d);
    let roles = kill_whole_graph(child);
    assert_eq!(
        roles,
        [
            "controller",
            "controller",
            "controller",
            "plant",
            "sensor-noise"
        ]
    );
    let report = doctor(&d);
    let nodes: Vec<&str> = report.lines().filter(|l| l.contains(" pid ")).collect();
    assert_eq!(nodes.len(), 5, "{report}");
    assert!(nodes.iter().all(|l| l.ends_with("dead")), "{report}");
    for role in ["plant", "sensor-noise", "controller-lqr"] {
        assert!(
            nodes.iter().any(|l| l.trim_start().starts_with(role)),
            "{report}"
        );
    }
    let files = leftovers(&d);
    assert!(!files.is_empty(), "a killed graph leaves shared memory");
    assert!(
        report.contains(&format!("{} file(s) with prefix", files.len()))
            && files.iter().all(|f| report.contains(f.as_str())),
        "doctor lists every file:
{report}"
    );
    assert!(
        report.contains(&format!("balance clean --domain {d}")),
        "{report}"
    );

    let out = run(&["clean", "--domain", &d], LIMIT);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("removed 5 dead node(s)"), "{text}");
    let report = doctor(&d);
    assert!(
        report.contains("0 node(s)")
            && report.contains("0 file(s)")
            && report.contains("nothing left behind"),
        "{report}"
    );
    assert!(leftovers(&d).is_empty(), "{:?}", leftovers(&d));
    let run_dir = std::env::temp_dir().join(format!("balance-{d}"));
    assert!(!run_dir.exists(), "{} is left", run_dir.display());
}

#[test]
fn launch_cleans_up_after_a_graph_killed_with_its_launcher() {
    let d = domain("kill-relaunch");
    let (child, _) = start_endless(&d);
    kill_whole_graph(child);
    assert!(!leftovers(&d).is_empty());
    let again = launches_again(&d);
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(
        stderr.contains(&format!(
            "domain {d} held what killed processes left behind; removed 5 dead node(s)"
        )),
        "{stderr}"
    );
    assert!(leftovers(&d).is_empty(), "{:?}", leftovers(&d));
    assert!(doctor(&d).contains("nothing left behind"));
}

#[test]
fn a_launcher_whose_stderr_closes_finishes_its_run_and_leaves_no_process() {
    let d = domain("epipe");
    let mut child = balance(&[
        "launch",
        "--mode",
        "realtime",
        "--duration",
        "2",
        "--domain",
        &d,
        "--viewer",
        "none",
    ])
    .spawn()
    .unwrap();
    // Whoever read the launcher's stderr (and its processes', which inherit it) went away.
    drop(child.stderr.take());
    let out = wait_with_watchdog(child, LIMIT);
    assert!(
        out.status.success(),
        "the launcher ended with {}",
        out.status
    );
    assert_eq!(summary(&out)["ticks"], 2000);
    // No process of the domain outlives the launcher (orphans would be children of init).
    let left: Vec<String> = std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| std::fs::read(e.path().join("cmdline")).ok())
        .map(|c| String::from_utf8_lossy(&c).replace('\0', " "))
        .filter(|c| c.contains(&d))
        .collect();
    assert!(left.is_empty(), "{left:?}");
    assert!(leftovers(&d).is_empty(), "{:?}", leftovers(&d));
}

#[test]
fn a_status_client_waiting_for_the_graph_does_not_block_its_launch() {
    // A script that polls `balance status` until the graph is up may join the domain before
    // the launcher looks at it; the launcher must not take it for a running graph.
    let d = domain("early-client");
    let domain = balance_types::Domain::new(&d).unwrap();
    let client = balance_ipc::Graph::join(&domain, &format!("cli-{}", std::process::id())).unwrap();
    launches_again(&d);
    drop(client);
    let _ = run(&["clean", "--domain", &d], LIMIT);
    assert!(leftovers(&d).is_empty(), "{:?}", leftovers(&d));
}
