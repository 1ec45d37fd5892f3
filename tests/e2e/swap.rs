//! Swap, join, tune and the watchdog (issue 4), with real processes: a swap keeps the
//! plant and its tick sequence, bumpless swaps are ≥ 10× smoother than hard ones from the
//! same state, a killed or NaN-emitting active controller is replaced by the fallback, and a
//! controller started by hand joins, takes over and is tuned live.

use std::process::Child;
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::common::*;

const LIMIT: Duration = Duration::from_secs(90);

/// A config with the given controllers (TOML tables), active and fallback.
fn config(
    dir: &std::path::Path,
    name: &str,
    mode: &str,
    duration: f64,
    active: &str,
    fallback: &str,
    tables: &str,
) -> String {
    let text = format!(
        "[run]\nmode = \"{mode}\"\nrate_hz = 1000\nduration_s = {duration}\nseed = 3\n\n\
         [plant]\nactive_controller = \"{active}\"\nfallback_controller = \"{fallback}\"\nwatchdog_ticks = {WATCHDOG_TICKS}\n\n\
         [plant.initial]\npitch_rad = 0.0\n\n{tables}"
    );
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

/// The watchdog of the test graphs: the default, 50 ticks, long enough that a stall of this
/// loaded 2-core machine does not trip it (a dead process is caught on its first miss anyway).
const WATCHDOG_TICKS: u64 = 50;

const PID: &str = "[[controllers]]\nname = \"pid\"\nalgo = \"pid\"\npreset = \"paper-50\"\n\n";
const LQR_PITCH: &str =
    "[[controllers]]\nname = \"lqr\"\nalgo = \"lqr\"\npreset = \"Q1R1-discrete\"\n\n";
const LQR_FULL: &str = "[[controllers]]\nname = \"lqr\"\nalgo = \"lqr\"\npreset = \"full\"\n\n";
const FUZZY: &str = "[[controllers]]\nname = \"fuzzy\"\nalgo = \"fuzzy\"\npreset = \"paper\"\n\n";

/// A paper-50 PID controller table named `name` with an injected `fault`.
fn faulty_pid(name: &str, fault: &str) -> String {
    format!("[[controllers]]\nname = \"{name}\"\nalgo = \"pid\"\npreset = \"paper-50\"\nfault = \"{fault}\"\n\n")
}

/// Polls `balance status` until `pred` holds (or fails the test after `limit`).
fn wait_status(domain: &str, limit: Duration, what: &str, pred: impl Fn(&Value) -> bool) -> Value {
    let start = Instant::now();
    loop {
        if let Some(s) = status(domain) {
            if pred(&s) {
                return s;
            }
        }
        assert!(start.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(30));
    }
}

fn controller<'a>(s: &'a Value, name: &str) -> Option<&'a Value> {
    s["controllers"]
        .as_array()?
        .iter()
        .find(|c| c["name"] == name)
}

fn launch(args: &[&str]) -> Child {
    balance(&[&["launch", "--quiet", "--viewer", "none"][..], args].concat())
        .spawn()
        .unwrap()
}

fn finish(child: Child) -> Value {
    let out = wait_with_watchdog(child, LIMIT);
    assert!(
        out.status.success(),
        "launch failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    summary(&out)
}

#[test]
fn lockstep_swap_keeps_the_plant_and_bumpless_is_ten_times_smoother() {
    let dir = scratch("swap-lockstep");
    let mut steps = Vec::new();
    for transition in ["hard", "bumpless"] {
        // Scheduled in the config for 60 s of simulated time, so both runs swap in the same
        // state, however fast this machine runs the lockstep loop (a live `balance swap
        // --at-tick` could arrive after the tick on a loaded machine; the realtime test
        // below sends one).
        let swap = format!(
            "[[plant.swaps]]\nat_s = 60.0\nto = \"lqr\"\ntransition = \"{transition}\"\n\n"
        );
        let cfg = config(
            &dir,
            &format!("{transition}.toml"),
            "lockstep",
            65.0,
            "pid",
            "lqr",
            &format!("{swap}{PID}{LQR_PITCH}"),
        );
        let d = domain(&format!("swap-{transition}"));
        let traj = dir.join(format!("{transition}.csv"));
        let child = launch(&[
            "--config",
            &cfg,
            "--domain",
            &d,
            "--trajectory",
            traj.to_str().unwrap(),
        ]);
        let s = finish(child);
        let plants = processes_of(&s, "plant");
        assert_eq!(plants.len(), 1, "one plant process for the whole run: {s}");
        assert_eq!(plants[0]["exit"]["code"], 0, "{s}");
        assert_eq!(s["fell"], false, "{transition}: {s}");
        assert_eq!(s["active_controller"], "lqr");
        assert_eq!(s["deadline_misses"], 0, "a tick went without its command");
        assert_eq!(s["ticks"], 65_000);
        let swap = &s["last_swap"];
        assert_eq!(
            swap["tick"], 60_000,
            "the swap must happen at the scheduled tick: {swap}"
        );
        assert_eq!(swap["transition"], transition);
        // Every tick is in the trajectory, in order, with a finite applied torque.
        let text = std::fs::read_to_string(&traj).unwrap();
        for (i, line) in text.lines().skip(1).enumerate() {
            let mut cols = line.split(',');
            assert_eq!(
                cols.next().unwrap().parse::<usize>().unwrap(),
                i,
                "tick sequence broken"
            );
            assert!(cols
                .next_back()
                .unwrap()
                .parse::<f64>()
                .unwrap()
                .is_finite());
        }
        steps.push(swap["torque_step_nm"].as_f64().unwrap().abs());
    }
    let (hard, bumpless) = (steps[0], steps[1]);
    assert!(
        hard > 1e-4,
        "the hard swap's step is too small to compare: {hard}"
    );
    assert!(
        bumpless * 10.0 <= hard,
        "bumpless step {bumpless} N·m is not 10× below hard {hard} N·m"
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn realtime_swap_keeps_ticking_and_its_latency_is_ordinary() {
    let dir = scratch("swap-rt");
    let cfg = config(
        &dir,
        "c.toml",
        "realtime",
        5.0,
        "pid",
        "lqr",
        &format!("{PID}{LQR_FULL}"),
    );
    let d = domain("swap-rt");
    let child = launch(&["--config", &cfg, "--domain", &d]);
    wait_status(&d, LIMIT, "1 s of running", |s| {
        s["ticks"].as_u64().unwrap_or(0) > 1000
    });
    let out = run(&["swap", "lqr", "--domain", &d], LIMIT);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // "swapped pid -> lqr at tick T (bumpless)": then back to pid, scheduled 1 s later.
    let tick: u64 = text
        .split("at tick ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no tick in the swap reply: {text}"));
    let back = (tick + 1000).to_string();
    let out = run(
        &[
            "swap",
            "pid",
            "--at-tick",
            &back,
            "--transition",
            "hard",
            "--domain",
            &d,
        ],
        LIMIT,
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains(&format!("scheduled at tick {back}")),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = finish(child);
    assert_eq!(s["ticks"], 5000, "the plant stopped ticking");
    assert_eq!(s["active_controller"], "pid");
    assert_eq!(s["last_swap"]["tick"].to_string(), back, "{s}");
    assert_eq!(s["last_swap"]["transition"], "hard");
    assert_eq!(s["fell"], false);
    let latency = s["last_swap"]["latency_us"].as_f64().expect("swap latency");
    let p999 = s["latency"]["p999_us"].as_f64().unwrap();
    // p99.9 is the upper bound of a 1 µs histogram bucket, so a latency in its bucket passes.
    assert!(
        latency <= p999,
        "swap tick latency {latency} µs > the run's p99.9 {p999} µs"
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn killing_the_active_controller_engages_the_fallback() {
    let dir = scratch("kill");
    let cfg = config(
        &dir,
        "c.toml",
        "realtime",
        4.0,
        "lqr",
        "pid",
        &format!("{LQR_FULL}{PID}"),
    );
    let d = domain("kill");
    let child = launch(&["--config", &cfg, "--domain", &d]);
    let s = wait_status(&d, LIMIT, "1 s of running", |s| {
        s["ticks"].as_u64().unwrap_or(0) > 1000
    });
    let lqr_pid = controller(&s, "lqr").unwrap()["pid"].as_u64().unwrap();
    // SAFETY: a process of our own test's graph.
    unsafe { libc::kill(lqr_pid as i32, libc::SIGKILL) };
    let s = finish(child);
    assert_eq!(s["ticks"], 4000, "the plant stopped ticking");
    assert_eq!(s["fell"], false, "{s}");
    assert_eq!(s["active_controller"], "pid");
    let swap = &s["last_swap"];
    assert_eq!(swap["reason"], "watchdog");
    assert_eq!(swap["from"], "lqr");
    let gap = swap["tick"].as_u64().unwrap() - swap["from_last_tick"].as_u64().unwrap();
    assert!(
        gap <= WATCHDOG_TICKS + 1,
        "fallback after {gap} ticks without lqr; watchdog_ticks = {WATCHDOG_TICKS}"
    );
    let killed = s["processes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "lqr")
        .unwrap();
    assert_eq!(killed["exit"]["signal"], 9, "the launcher reports the kill");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn nan_commands_are_rejected_and_the_fallback_takes_over() {
    let dir = scratch("nan");
    let cfg = config(
        &dir,
        "c.toml",
        "lockstep",
        5.0,
        "bad",
        "pid",
        &format!("{}{PID}", faulty_pid("bad", "nan-after=1000")),
    );
    // Twice: lockstep waits for every shadow on every tick, so the fallback takes over in
    // the same state each time and the two trajectories are byte-identical.
    let mut runs = Vec::new();
    for i in 0..2 {
        let d = domain("nan");
        let traj = dir.join(format!("t{i}.csv"));
        let s = finish(launch(&[
            "--config",
            &cfg,
            "--domain",
            &d,
            "--trajectory",
            traj.to_str().unwrap(),
        ]));
        runs.push((s, std::fs::read(&traj).unwrap()));
    }
    assert!(
        runs[0].1 == runs[1].1,
        "two lockstep runs with a fail-over differ"
    );
    let (s, text) = &runs[0];
    let text = String::from_utf8_lossy(text);
    assert!(s["rejected_commands"].as_u64().unwrap() >= 1, "{s}");
    assert_eq!(s["watchdog_events"], 1);
    assert_eq!(s["active_controller"], "pid");
    assert_eq!(s["fell"], false);
    assert_eq!(
        s["last_swap"]["tick"], 1000,
        "the first NaN (step 1001 answers tick 1000) switches at once"
    );
    assert!(
        !text.to_lowercase().contains("nan"),
        "a NaN reached the state"
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_controller_started_by_hand_joins_is_swapped_to_and_tuned_live() {
    let dir = scratch("join");
    let cfg = config(
        &dir,
        "c.toml",
        "realtime",
        12.0,
        "lqr",
        "pid",
        &format!("{LQR_FULL}{PID}{FUZZY}"),
    );
    let d = domain("join");
    let graph = launch(&["--config", &cfg, "--domain", &d]);
    wait_status(&d, LIMIT, "the graph", |s| {
        s["ticks"].as_u64().unwrap_or(0) > 200
    });
    let mut joiner = balance(&[
        "controller",
        "--algo",
        "pid",
        "--name",
        "pid2",
        "--preset",
        "paper-50",
        "--domain",
        &d,
    ])
    .spawn()
    .unwrap();
    let s = wait_status(&d, Duration::from_secs(20), "pid2 to join", |s| {
        controller(s, "pid2").is_some()
    });
    assert_eq!(controller(&s, "pid2").unwrap()["algo"], "pid");
    let out = run(&["swap", "pid2", "--domain", &d], LIMIT);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    wait_status(&d, LIMIT, "pid2 active", |s| {
        s["active_controller"] == "pid2"
    });

    let out = run(&["tune", "pid2", "kp=55", "kd=0.06", "--domain", &d], LIMIT);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && stdout.contains("kp: 50.0 -> 55.0"),
        "{stdout}"
    );
    wait_status(&d, LIMIT, "kp = 55", |s| {
        controller(s, "pid2").is_some_and(|c| c["params"]["kp"] == 55.0)
    });
    // A shadow tuned to zero output shows the changed command within a few ticks.
    let out = run(&["tune", "fuzzy", "u_scale=0", "--domain", &d], LIMIT);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    wait_status(&d, Duration::from_secs(5), "fuzzy's zero command", |s| {
        controller(s, "fuzzy").is_some_and(|c| c["last_torque_nm"] == 0.0)
    });
    // Invalid tunes change nothing and say why.
    for (args, expect) in [
        (vec!["pid2", "kp=nan"], "kp = NaN"),
        (vec!["pid2", "kp=70", "kq=1"], "unknown parameter \"kq\""),
        (vec!["pid2", "kp=-3"], "kp = -3"),
        (vec!["nobody", "kp=1"], "not running"),
    ] {
        let out = run(&[&["tune"][..], &args, &["--domain", &d]].concat(), LIMIT);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && stderr.contains(expect),
            "{args:?}: {stderr}"
        );
    }
    let s = status(&d).unwrap();
    assert_eq!(
        controller(&s, "pid2").unwrap()["params"]["kp"],
        55.0,
        "an invalid tune changed kp"
    );
    for (args, expect) in [
        (vec!["swap", "nobody"], "not running"),
        (vec!["push", "nan"], "out of range"),
        (vec!["reset", "--pitch", "2"], "out of range"),
    ] {
        let out = run(&[&args[..], &["--domain", &d]].concat(), LIMIT);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && stderr.contains(expect),
            "{args:?}: {stderr}"
        );
    }
    // Leaving: swap back, stop the joiner; it disappears from status.
    assert!(run(&["swap", "lqr", "--domain", &d], LIMIT)
        .status
        .success());
    let _ = joiner.kill();
    let _ = joiner.wait();
    wait_status(&d, Duration::from_secs(10), "pid2 to leave", |s| {
        controller(s, "pid2").is_none()
    });
    assert!(run(&["push", "0.02", "--domain", &d], LIMIT)
        .status
        .success());
    let s = finish(graph);
    assert_eq!(s["fell"], false, "{s}");
    assert!(s["refused_requests"].as_u64().unwrap() >= 3);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_hung_shadow_costs_lockstep_one_timeout_and_is_counted() {
    let dir = scratch("hung-shadow");
    let cfg = config(
        &dir,
        "c.toml",
        "lockstep",
        3.0,
        "pid",
        "lqr",
        &format!("{PID}{LQR_FULL}{}", faulty_pid("stuck", "stall-after=500")),
    );
    let d = domain("hung-shadow");
    let start = Instant::now();
    let s = finish(launch(&["--config", &cfg, "--domain", &d]));
    let took = start.elapsed();
    assert_eq!(s["ticks"], 3000, "{s}");
    assert_eq!(s["fell"], false, "{s}");
    assert_eq!(
        s["deadline_misses"], 0,
        "the active controller was never late: {s}"
    );
    assert_eq!(
        s["shadow_timeouts"], 1,
        "one timeout, then the hung shadow is not waited for: {s}"
    );
    // One command_timeout_ms (1 s) for the hung shadow, not one per tick.
    assert!(took < Duration::from_secs(30), "the run took {took:?}");
    let _ = std::fs::remove_dir_all(dir);
}

/// The CPUs every thread of `pid` may run on, as one list per thread (`Cpus_allowed_list`).
fn thread_cpus(pid: u32) -> Vec<Vec<usize>> {
    let mut lists = Vec::new();
    for task in std::fs::read_dir(format!("/proc/{pid}/task"))
        .unwrap()
        .flatten()
    {
        let status = std::fs::read_to_string(task.path().join("status")).unwrap_or_default();
        let Some(line) = status
            .lines()
            .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
        else {
            continue;
        };
        let mut cpus = Vec::new();
        for part in line.trim().split(',') {
            match part.split_once('-') {
                Some((a, b)) => cpus.extend(a.parse::<usize>().unwrap()..=b.parse().unwrap()),
                None => cpus.push(part.parse().unwrap()),
            }
        }
        lists.push(cpus);
    }
    lists
}

/// The launcher's children by name: a controller's `--name`, else its role.
fn children_by_name(launcher: u32) -> Vec<(String, u32)> {
    children(launcher)
        .into_iter()
        .map(|(pid, role)| {
            let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            let args: Vec<String> = cmdline
                .split(|b| *b == 0)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            let name = args
                .iter()
                .position(|a| a == "--name")
                .and_then(|i| args.get(i + 1).cloned())
                .unwrap_or(role);
            (name, pid)
        })
        .collect()
}

/// Waits until every thread of each named process may run exactly on `cpus`.
fn wait_placed(launcher: u32, names: &[&str], cpus: &[usize], what: &str) {
    let start = Instant::now();
    loop {
        let found = children_by_name(launcher);
        let placed = names.iter().all(|name| {
            found.iter().any(|(n, pid)| {
                n == name && {
                    let threads = thread_cpus(*pid);
                    !threads.is_empty() && threads.iter().all(|t| t == cpus)
                }
            })
        });
        if placed {
            return;
        }
        assert!(
            start.elapsed() < LIMIT,
            "{what}: {names:?} not on CPUs {cpus:?}: {:?}",
            found
                .iter()
                .map(|(n, p)| (n.clone(), thread_cpus(*p)))
                .collect::<Vec<_>>()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn the_loop_runs_on_its_cpu_and_a_swapped_in_controller_moves_to_it() {
    let allowed = balance_ipc::time::allowed_cpus().unwrap();
    let loop_cpu = *allowed.last().unwrap();
    let dir = scratch("placement");
    let cfg = config(
        &dir,
        "c.toml",
        "realtime",
        8.0,
        "pid",
        "lqr",
        &format!("{PID}{LQR_FULL}"),
    );
    if allowed.len() < 2 {
        // One CPU: nowhere to put the rest; refused before anything starts.
        let out = run(
            &[
                "launch",
                "--config",
                &cfg,
                "--loop-cpu",
                &loop_cpu.to_string(),
            ],
            LIMIT,
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains("leaves no CPU"),
            "{err}"
        );
        return;
    }
    // A CPU this process may not use is refused, naming the field, and starts nothing.
    let out = run(&["launch", "--config", &cfg, "--loop-cpu", "4000"], LIMIT);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("run.loop_cpu = 4000"),
        "{err}"
    );
    assert!(!err.contains("started"), "{err}");

    let others: Vec<usize> = allowed.iter().copied().filter(|&c| c != loop_cpu).collect();
    let d = domain("placement");
    let rrd = dir.join("p.rrd").display().to_string();
    let child = launch(&[
        "--config",
        &cfg,
        "--domain",
        &d,
        "--loop-cpu",
        &loop_cpu.to_string(),
        "--save",
        &rrd,
    ]);
    let launcher = child.id();
    wait_status(&d, LIMIT, "the graph", |s| {
        s["ticks"].as_u64().unwrap_or(0) > 200
    });
    let lp = [loop_cpu];
    wait_placed(launcher, &["plant", "sensor-noise", "pid"], &lp, "the loop");
    // The logger's threads (Rerun's among them) and the shadow stay off the loop's CPU, and
    // so does the launcher.
    wait_placed(launcher, &["logger", "lqr"], &others, "beside the loop");
    let threads = thread_cpus(launcher);
    assert!(
        !threads.is_empty() && threads.iter().all(|t| *t == others),
        "the launcher is on CPUs {threads:?}, not {others:?}"
    );

    let out = run(&["swap", "lqr", "--domain", &d], LIMIT);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    wait_placed(launcher, &["lqr"], &lp, "the swapped-in controller");
    wait_placed(launcher, &["pid"], &others, "the swapped-out controller");
    let st = status(&d).expect("status of the running graph");
    let lqr = controller(&st, "lqr").expect("lqr in status");
    assert_eq!(lqr["moves"], 1, "{lqr}");
    assert_eq!(lqr["cpus"], serde_json::json!(lp), "{lqr}");

    let s = finish(child);
    assert_eq!(s["ticks"], 8000, "the plant stopped ticking");
    assert_eq!(s["active_controller"], "lqr");
    assert_eq!(s["fell"], false);
    let _ = std::fs::remove_dir_all(dir);
}
