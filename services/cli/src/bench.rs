//! `balance bench`: the loop at the machine's limit, measured against a raw iceoryx2 ring
//! in the same run (this VM is shared and noisy, so only ratios to a same-run baseline mean
//! anything). Prints a table; `--json` prints one JSON object; `--markdown FILE` rewrites
//! docs/PERFORMANCE.md with the method and the figures.
//!
//! What it runs, in order:
//! 1. the raw ring unpaced, per wait strategy (round trips/s);
//! 2. the graph (plant + sensor-noise + 1 controller) in lockstep, per wait strategy, and with
//!    4 more controllers in shadow mode (steps/s);
//! 3. the same loop in one process without IPC (the upper bound of our own code);
//! 4. realtime at each rate (default 1, 10, 20 kHz; hybrid waits), ring first, then the graph:
//!    deadline misses, loop latency percentiles and CPU share per process;
//! 5. realtime 1 kHz with `event` waits, ring and graph (the CPU bar);
//! 6. the Rerun logger writing every sample to an `.rrd` (no live view): realtime at 1 and
//!    10 kHz and lockstep, with the default three controllers: samples/s, rows/s, its CPU
//!    share and any sample it lost. Every other graph run has no logger (`--viewer none`);
//! 7. `balance compare --paper` (eleven graphs, 5 s simulated each, every output file) at 1
//!    and 10 kHz: wall time.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::{ExitCode, Stdio};

use anyhow::{Context, Result};
use balance_controller::Input;
use balance_ipc::signal;
use balance_types::config::{Mode, WaitStrategy};
use balance_types::{Config, Domain};
use clap::Args;
use serde_json::{json, Value};

use crate::launch::{supervise, Proc};

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Seconds of each realtime run (graph and ring each).
    #[arg(long, default_value_t = 60.0)]
    pub realtime_secs: f64,
    /// Realtime rates to measure [Hz].
    #[arg(long, value_delimiter = ',', default_value = "1000,10000,20000,50000")]
    pub rates: Vec<f64>,
    /// Ticks of each lockstep run.
    #[arg(long, default_value_t = 300_000)]
    pub lockstep_ticks: u64,
    /// Short runs everywhere (a smoke test of the benchmark itself, not a measurement).
    #[arg(long)]
    pub quick: bool,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Rewrite this Markdown file (docs/PERFORMANCE.md) with the method and the figures.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
    /// Only the logger's runs (step 6).
    #[arg(long)]
    pub logger_only: bool,
    /// Only the comparison's runs (step 7).
    #[arg(long, conflicts_with = "logger_only")]
    pub compare_only: bool,
}

const STRATEGIES: [WaitStrategy; 3] = [
    WaitStrategy::Event,
    WaitStrategy::Hybrid,
    WaitStrategy::Spin,
];

fn exe() -> Result<PathBuf> {
    std::env::current_exe().context("cannot find the balance binary")
}

/// Runs the raw ring; returns the driver's result plus each process's CPU share.
fn ring(count: u64, rate_hz: f64, wait: WaitStrategy) -> Result<Value> {
    let domain = Domain::fresh();
    let out = std::env::temp_dir().join(format!("balance-ring-{domain}.json"));
    let mut procs = Vec::new();
    for index in [1usize, 2, 0] {
        let child = std::process::Command::new(exe()?)
            .args([
                "bench-ring",
                "--domain",
                domain.as_str(),
                "--index",
                &index.to_string(),
            ])
            .args([
                "--count",
                &count.to_string(),
                "--rate-hz",
                &rate_hz.to_string(),
                "--wait",
                &wait.to_string(),
            ])
            .args(["--out", &out.display().to_string()])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .spawn()?;
        procs.push(Proc::new("ring", index.to_string(), child));
    }
    supervise(&mut procs, &mut |_| None);
    balance_ipc::clean::clean_domain(&domain)?;
    let text = std::fs::read_to_string(&out).context("the ring driver wrote no result")?;
    let _ = std::fs::remove_file(&out);
    let mut result: Value = serde_json::from_str(&text)?;
    let wall = result["wall_time_s"].as_f64().unwrap_or(1.0);
    let cpu: f64 = procs.iter().map(|p| p.cpu_s).sum();
    result["cpu_share_total"] = json!(cpu / wall);
    Ok(result)
}

/// Runs `balance launch` with `config` and no logger and returns its summary.
fn graph(config: &Config) -> Result<Value> {
    graph_with(config, &["--viewer", "none"])
}

/// Runs `balance launch` with `config` and the `extra` options and returns its summary.
fn graph_with(config: &Config, extra: &[&str]) -> Result<Value> {
    let dir = std::env::temp_dir().join(format!("balance-bench-{}", Domain::fresh()));
    std::fs::create_dir_all(&dir)?;
    let cfg = dir.join("config.toml");
    std::fs::write(&cfg, config.to_toml())?;
    let out = std::process::Command::new(exe()?)
        .args(["launch", "--quiet", "--config", &cfg.display().to_string()])
        .args(extra)
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output()?;
    let _ = std::fs::remove_dir_all(&dir);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().last().context("launch printed no summary")?;
    let mut s: Value = serde_json::from_str(line)?;
    let wall = s["wall_time_s"].as_f64().unwrap_or(1.0);
    let ticks = s["ticks"].as_f64().unwrap_or(0.0);
    s["steps_per_s"] = json!(ticks / wall);
    let mut total = 0.0;
    let mut per_role = serde_json::Map::new();
    for p in s["processes"].as_array().cloned().unwrap_or_default() {
        let share = p["cpu_s"].as_f64().unwrap_or(0.0) / wall;
        total += share;
        let key = format!(
            "{}:{}",
            p["role"].as_str().unwrap_or("?"),
            p["name"].as_str().unwrap_or("?")
        );
        per_role.insert(key, json!(share));
    }
    s["cpu_share"] = Value::Object(per_role);
    s["cpu_share_total"] = json!(total);
    Ok(s)
}

/// Runs the default graph (three controllers) with the logger writing every sample to an
/// `.rrd` and no live view; returns the logger's figures over the plant's loop time.
fn logger_run(mode: Mode, rate_hz: f64, ticks: u64) -> Result<Value> {
    let rrd = std::env::temp_dir().join(format!("balance-bench-{}.rrd", Domain::fresh()));
    let path = rrd.display().to_string();
    let mut config = base_config(mode, rate_hz, ticks, WaitStrategy::Hybrid);
    let default = Config::default_config();
    config.controllers = default.controllers;
    config.plant.fallback_controller = default.plant.fallback_controller;
    let g = graph_with(&config, &["--viewer", "none", "--save", &path])?;
    let rrd_bytes = std::fs::metadata(&rrd).map(|m| m.len()).unwrap_or(0);
    let _ = std::fs::remove_file(&rrd);
    let (l, wall) = (&g["logger"], f(&g["wall_time_s"]));
    Ok(json!({
        "mode": mode.to_string(),
        "rate_hz": rate_hz,
        "ticks": g["ticks"],
        "controllers": config.controllers.len(),
        "samples_per_s": f(&l["samples"]) / wall,
        "rows_per_s": f(&l["file"]["written"]) / wall,
        "cpu_share": g["cpu_share"]["logger:logger"],
        "lost_samples": l["lost_samples"],
        "dropped_rows": l["file"]["dropped"],
        "rrd_bytes": rrd_bytes,
        "plant_steps_per_s": g["steps_per_s"],
        "deadline_misses": g["deadline_misses"],
    }))
}

/// Step 6: the logger at 1 and 10 kHz realtime, then in lockstep.
fn logger_runs(rt_secs: f64, lock_ticks: u64, progress: &dyn Fn(&str)) -> Result<Value> {
    let mut runs = Vec::new();
    for rate in [1000.0, 10_000.0] {
        progress(&format!("logger to .rrd: realtime {rate} Hz, {rt_secs} s"));
        runs.push(logger_run(Mode::Realtime, rate, (rate * rt_secs) as u64)?);
    }
    progress(&format!("logger to .rrd: lockstep, {lock_ticks} ticks"));
    runs.push(logger_run(Mode::Lockstep, 1000.0, lock_ticks)?);
    Ok(Value::Array(runs))
}

fn base_config(mode: Mode, rate_hz: f64, ticks: u64, wait: WaitStrategy) -> Config {
    let mut c = Config::default_config();
    c.run.mode = mode;
    c.run.rate_hz = rate_hz;
    c.run.duration_s = Some(ticks as f64 / rate_hz);
    c.run.wait = Some(balance_types::config::WaitConfig {
        strategy: wait,
        ..Default::default()
    });
    c.plant.initial.pitch_rad = 0.05;
    // One controller, the full-state LQR: it holds the robot for any duration (the paper's
    // pitch-only designs let the cart run away within a minute, which would end a long run).
    let active = c.plant.active_controller;
    c.controllers.retain(|entry| entry.name == active);
    c.plant.fallback_controller = None;
    c
}

/// The paper's continuous Q2/R2 LQR (closed-loop pole at −36 000 rad/s, stable in a
/// sampled loop only above 18.2 kHz) at 20 and 50 kHz: in lockstep (2 s, no misses) and in
/// realtime (`secs`), where deadline misses hold the last command.
fn q2r2_runs(secs: f64, progress: &dyn Fn(&str)) -> Result<Value> {
    let mut runs = Vec::new();
    for (mode, rate, run_secs) in [
        (Mode::Lockstep, 20_000.0, 2.0),
        (Mode::Lockstep, 50_000.0, 2.0),
        (Mode::Realtime, 20_000.0, secs),
        (Mode::Realtime, 50_000.0, secs),
    ] {
        progress(&format!(
            "continuous Q2R2 LQR, {mode} {rate} Hz, {run_secs} s"
        ));
        let mut c = base_config(mode, rate, (rate * run_secs) as u64, WaitStrategy::Hybrid);
        c.controllers[0].preset = Some("Q2R2".into());
        let g = graph(&c)?;
        runs.push(json!({
            "mode": mode.to_string(), "rate_hz": rate, "secs": run_secs,
            "fell": g["fell"], "max_abs_pitch_rad": g["max_abs_pitch_rad"],
            "final_pitch_rad": g["final_pitch_rad"], "deadline_misses": g["deadline_misses"],
            "ticks": g["ticks"],
        }));
    }
    Ok(Value::Array(runs))
}

/// The whole loop in one process, no IPC: simulation, noise and the controller, tick after tick.
fn in_process(ticks: u64) -> f64 {
    let config = base_config(Mode::Lockstep, 1000.0, ticks, WaitStrategy::Hybrid);
    let mut sim = balance_plant::Sim::new(&config);
    let mut sensor = balance_sensor_noise::Sensor::new(config.sensor, config.run.seed);
    let mut controller = match balance_controller::build(&config.controllers[0], &config) {
        Ok(c) => c,
        Err(_) => return 0.0,
    };
    let dt = config.tick_nanos() as f64 * 1e-9;
    let mut applied = 0.0;
    let start = balance_ipc::time::now_nanos();
    for k in 0..ticks {
        let s = *sim.state();
        let truth = balance_types::PlantState {
            seq: k,
            sim_time_nanos: k * config.tick_nanos(),
            tick_nanos: config.tick_nanos(),
            x_m: s[0],
            v_mps: s[1],
            pitch_rad: s[2],
            pitch_rate_radps: s[3],
            applied_torque_nm: applied,
            active: config.plant.active_controller,
            flags: 0,
            _reserved: 0,
        };
        let m = sensor.measure(&truth);
        let torque = controller.step(&Input {
            x_m: m.x_m,
            v_mps: m.v_mps,
            pitch_rad: m.pitch_rad,
            pitch_rate_radps: m.pitch_rate_radps,
            dt_secs: dt,
            applied_torque_nm: applied,
            active: true,
        });
        applied = sim.step(k, sim.saturate(torque));
    }
    let secs = (balance_ipc::time::now_nanos() - start) as f64 * 1e-9;
    std::hint::black_box(sim.state());
    ticks as f64 / secs
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

pub fn bench(args: BenchArgs) -> Result<ExitCode> {
    signal::install();
    let (rt_secs, lock_ticks) = if args.quick {
        (1.0, 20_000)
    } else {
        (args.realtime_secs, args.lockstep_ticks)
    };
    let progress = |what: &str| balance_ipc::note!("bench: {what}");
    let mut report = serde_json::Map::new();
    if args.logger_only {
        report.insert(
            "logger".into(),
            logger_runs(rt_secs, lock_ticks, &progress)?,
        );
        let report = Value::Object(report);
        if args.json {
            println!("{report}");
        } else {
            print!("{}", render_logger(&report));
        }
        return Ok(ExitCode::SUCCESS);
    }

    if args.compare_only {
        report.insert("compare".into(), compare_runs(args.quick, &progress)?);
        let report = Value::Object(report);
        if args.json {
            println!("{report}");
        } else {
            print!("{}", render_compare(&report));
        }
        return Ok(ExitCode::SUCCESS);
    }

    let mut lockstep = serde_json::Map::new();
    let mut ring_fast = serde_json::Map::new();
    for wait in STRATEGIES {
        progress(&format!("raw ring, unpaced, {wait}"));
        ring_fast.insert(wait.to_string(), ring(lock_ticks, 0.0, wait)?);
        progress(&format!("lockstep graph, 1 controller, {wait}"));
        lockstep.insert(
            wait.to_string(),
            graph(&base_config(Mode::Lockstep, 1000.0, lock_ticks, wait))?,
        );
    }
    progress("lockstep graph, 1 active + 4 shadow controllers, hybrid");
    let mut shadows = base_config(Mode::Lockstep, 1000.0, lock_ticks, WaitStrategy::Hybrid);
    for i in 0..4 {
        let mut c = shadows.controllers[0].clone();
        c.name = balance_types::ControllerName::new(&format!("shadow{i}"))?;
        shadows.controllers.push(c);
    }
    let with_shadows = graph(&shadows)?;
    progress("in-process loop, no IPC");
    let no_ipc = in_process(lock_ticks.max(1_000_000));

    let hybrid_steps = f(&lockstep["hybrid"]["steps_per_s"]);
    let hybrid_ring = f(&ring_fast["hybrid"]["round_trips_per_s"]);
    report.insert(
        "lockstep".into(),
        json!({
            "steps_per_s": hybrid_steps,
            "ratio_to_ring": hybrid_steps / hybrid_ring,
            "by_wait": lockstep,
            "with_4_shadows_steps_per_s": f(&with_shadows["steps_per_s"]),
            "in_process_steps_per_s": no_ipc,
            "ratio_to_in_process": hybrid_steps / no_ipc,
        }),
    );
    report.insert("ring_unpaced".into(), Value::Object(ring_fast));

    let mut realtime = Vec::new();
    let mut runs: Vec<(f64, WaitStrategy)> = args
        .rates
        .iter()
        .map(|r| (*r, WaitStrategy::Hybrid))
        .collect();
    runs.push((1000.0, WaitStrategy::Event));
    for (rate, wait) in runs {
        let ticks = (rate * rt_secs) as u64;
        progress(&format!(
            "realtime {rate} Hz, {wait}: raw ring, {rt_secs} s"
        ));
        let r = ring(ticks, rate, wait)?;
        progress(&format!("realtime {rate} Hz, {wait}: graph, {rt_secs} s"));
        let g = graph(&base_config(Mode::Realtime, rate, ticks, wait))?;
        realtime.push(json!({
            "rate_hz": rate,
            "wait": wait.to_string(),
            "secs": rt_secs,
            "ring": { "deadline_misses": r["deadline_misses"], "latency": r["latency"], "cpu_share_total": r["cpu_share_total"] },
            "graph": {
                "deadline_misses": g["deadline_misses"],
                "latency": g["latency"],
                "cpu_share": g["cpu_share"],
                "cpu_share_total": g["cpu_share_total"],
                "fell": g["fell"],
            },
        }));
    }
    report.insert("realtime".into(), Value::Array(realtime));
    report.insert("q2r2".into(), q2r2_runs(rt_secs.min(10.0), &progress)?);
    report.insert(
        "logger".into(),
        logger_runs(rt_secs, lock_ticks, &progress)?,
    );
    report.insert("compare".into(), compare_runs(args.quick, &progress)?);
    report.insert("quick".into(), json!(args.quick));
    let report = Value::Object(report);

    let table = render(&report);
    if args.json {
        println!("{report}");
    } else {
        print!("{table}");
    }
    if let Some(path) = &args.markdown {
        std::fs::write(path, markdown(&table))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

fn render(r: &Value) -> String {
    let mut t = String::new();
    let l = &r["lockstep"];
    let _ = writeln!(
        t,
        "| lockstep (plant + sensor-noise + 1 LQR) | steps/s | raw ring round trips/s | ratio |"
    );
    let _ = writeln!(t, "|---|---|---|---|");
    for w in STRATEGIES {
        let w = w.to_string();
        let steps = f(&l["by_wait"][&w]["steps_per_s"]);
        let ring = f(&r["ring_unpaced"][&w]["round_trips_per_s"]);
        let _ = writeln!(t, "| {w} | {steps:.0} | {ring:.0} | {:.2} |", steps / ring);
    }
    let _ = writeln!(
        t,
        "| hybrid, + 4 shadow LQR controllers | {:.0} | | |",
        f(&l["with_4_shadows_steps_per_s"])
    );
    let _ = writeln!(
        t,
        "| one process, no IPC | {:.0} | | graph/this = {:.3} |",
        f(&l["in_process_steps_per_s"]),
        f(&l["ratio_to_in_process"])
    );
    let _ = writeln!(t);
    let _ = writeln!(t, "| realtime | wait | s | misses graph / ring | p50 µs graph / ring | p99 µs | p99.9 µs | max µs | CPU graph / ring (share of one core) |");
    let _ = writeln!(t, "|---|---|---|---|---|---|---|---|---|");
    for run in r["realtime"].as_array().cloned().unwrap_or_default() {
        let (g, ring) = (&run["graph"], &run["ring"]);
        let lat = |v: &Value, k: &str| f(&v["latency"][k]);
        let _ = writeln!(
            t,
            "| {} Hz | {} | {} | {} / {} | {} / {} | {} / {} | {} / {} | {:.0} / {:.0} | {:.3} / {:.3} |",
            run["rate_hz"],
            run["wait"].as_str().unwrap_or(""),
            run["secs"],
            g["deadline_misses"],
            ring["deadline_misses"],
            lat(g, "p50_us"),
            lat(ring, "p50_us"),
            lat(g, "p99_us"),
            lat(ring, "p99_us"),
            lat(g, "p999_us"),
            lat(ring, "p999_us"),
            lat(g, "max_us"),
            lat(ring, "max_us"),
            f(&g["cpu_share_total"]),
            f(&ring["cpu_share_total"]),
        );
    }
    let _ = writeln!(t);
    let _ = writeln!(t, "| continuous Q2R2 LQR | rate | s | fell | max \\|pitch\\| rad | final pitch rad | deadline misses / ticks |");
    let _ = writeln!(t, "|---|---|---|---|---|---|---|");
    for q in r["q2r2"].as_array().cloned().unwrap_or_default() {
        let _ = writeln!(
            t,
            "| {} | {} Hz | {} | {} | {:.4} | {:+.5} | {} / {} |",
            q["mode"].as_str().unwrap_or(""),
            q["rate_hz"],
            q["secs"],
            q["fell"],
            f(&q["max_abs_pitch_rad"]),
            f(&q["final_pitch_rad"]),
            q["deadline_misses"],
            q["ticks"]
        );
    }
    let _ = writeln!(t);
    t.push_str(&render_logger(r));
    let _ = writeln!(t);
    t.push_str(&render_compare(r));
    t
}

/// `balance compare --paper` on `recovery` at 1 and 10 kHz, as a user runs it (plots and
/// recording included); the wall time of each. `quick`: 0.5 s simulated instead of 5 s.
fn compare_runs(quick: bool, progress: &dyn Fn(&str)) -> Result<Value> {
    let secs = if quick { 0.5 } else { 5.0 };
    let mut runs = Vec::new();
    for rate in [1000.0, 10000.0] {
        progress(&format!(
            "compare --paper, recovery, {rate} Hz, {secs} s each"
        ));
        let out = std::env::temp_dir().join(format!("balance-bench-compare-{}", Domain::fresh()));
        let started = std::time::Instant::now();
        let status = std::process::Command::new(exe()?)
            .args(["compare", "--paper", "--scenario", "recovery"])
            .arg("--rate-hz")
            .arg(rate.to_string())
            .arg("--duration")
            .arg(secs.to_string())
            .arg("--out")
            .arg(&out)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .context("cannot start balance compare")?;
        let wall_s = started.elapsed().as_secs_f64();
        let _ = std::fs::remove_dir_all(&out);
        anyhow::ensure!(
            status.success(),
            "balance compare --paper at {rate} Hz failed: {status}"
        );
        runs.push(json!({
            "rate_hz": rate,
            "controllers": crate::compare::scenario::PAPER.len(),
            "simulated_s_each": secs,
            "wall_s": wall_s,
        }));
    }
    Ok(Value::Array(runs))
}

fn render_compare(r: &Value) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "| compare --paper (recovery) | controllers | simulated s each | wall time [s] |"
    );
    let _ = writeln!(t, "|---|---|---|---|");
    for run in r["compare"].as_array().cloned().unwrap_or_default() {
        let _ = writeln!(
            t,
            "| {:.0} Hz | {} | {} | {:.1} |",
            f(&run["rate_hz"]),
            run["controllers"],
            run["simulated_s_each"],
            f(&run["wall_s"]),
        );
    }
    t
}

fn render_logger(r: &Value) -> String {
    let mut t = String::new();
    let _ = writeln!(t, "| logger → .rrd (3 controllers) | ticks | samples/s | rows/s | logger CPU (share of one core) | lost samples | dropped rows | .rrd MB | plant steps/s | deadline misses |");
    let _ = writeln!(t, "|---|---|---|---|---|---|---|---|---|---|");
    for run in r["logger"].as_array().cloned().unwrap_or_default() {
        let what = match run["mode"].as_str() {
            Some("lockstep") => "lockstep".to_owned(),
            _ => format!("realtime {} Hz", run["rate_hz"]),
        };
        let _ = writeln!(
            t,
            "| {what} | {} | {:.0} | {:.0} | {:.3} | {} | {} | {:.1} | {:.0} | {} |",
            run["ticks"],
            f(&run["samples_per_s"]),
            f(&run["rows_per_s"]),
            f(&run["cpu_share"]),
            run["lost_samples"],
            run["dropped_rows"],
            f(&run["rrd_bytes"]) / 1e6,
            f(&run["plant_steps_per_s"]),
            run["deadline_misses"],
        );
    }
    t
}

/// Today's date (UTC) as YYYY-MM-DD, from the system clock.
fn today_utc() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    civil_date(secs)
}

/// Seconds since the Unix epoch as a proleptic Gregorian date (Howard Hinnant's
/// days-to-civil conversion).
fn civil_date(secs: u64) -> String {
    let z = (secs / 86_400) as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}")
}

fn markdown(table: &str) -> String {
    let cpus = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    format!(
        "# Performance\n\n\
         Regenerated by `cargo run --release -- bench --markdown docs/PERFORMANCE.md`; the figures\n\
         below are from its run of {} on a machine with {cpus} CPUs (the development VM: 2 shared\n\
         cores that stall for over a millisecond about once a second).\n\n\
         ## Method\n\n\
         - **Baseline in the same run.** A raw iceoryx2 ring (`balance bench-ring`: three processes\n\
           passing a 72-byte token 0 → 1 → 2 → 0 with the same ports, wait strategies and pacing as\n\
           the graph, but no simulation, noise or control) runs right before each graph measurement.\n\
         - **Lockstep** steps/s = ticks / wall time of the plant's loop, through plant, sensor-noise\n\
           and one LQR controller (full); the same with four more LQR controllers in shadow mode; and the\n\
           same loop in one process without IPC (the upper bound of our own code).\n\
         - **Realtime**: ticks paced on absolute monotonic deadlines; a command later than 0.8 of\n\
           the tick is a deadline miss (the ring uses the same rule for its token). Latency is\n\
           state published → active command received by the plant (ring: token sent → back).\n\
           CPU share = each process's user + system time (`wait4`) / the loop's wall time, summed.\n\
         - **Logger**: the default graph (LQR active, PID and fuzzy in shadow) with `balance\n\
           logger` writing every sample to an `.rrd` (`--viewer none --save`). samples/s = distinct\n\
           messages received (state, measurement, 3 commands per tick) / the plant's loop time;\n\
           rows/s = Rerun rows written (16 scalar entities, the robot's pose and its torque arrow\n\
           per tick); CPU share as above, for the logger alone (Rerun's encoder and file writer\n\
           threads included). Every other graph run above has no logger.\n\n\
         ## Figures\n\n{table}"
    ,
        today_utc()
    )
}

#[cfg(test)]
mod tests {
    use super::civil_date;

    #[test]
    fn civil_dates() {
        for (secs, date) in [
            (0, "1970-01-01"),
            (951_782_400, "2000-02-29"),
            (1_797_033_600, "2026-12-12"),
            (1_797_033_599, "2026-12-11"),
        ] {
            assert_eq!(civil_date(secs), date);
        }
    }
}
