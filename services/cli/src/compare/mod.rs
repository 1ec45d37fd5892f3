//! `balance compare`: every controller runs the same scenario in a process graph of its own
//! (its own domain), in lockstep, with the same seed; runs proceed in parallel. From the
//! recorded trajectories it writes the metrics (Markdown, CSV, JSON), PNG plots of pitch and
//! torque, and a Rerun recording on the comparison dashboard.
//!
//! The outputs depend only on the inputs: lockstep runs are deterministic and nothing time-
//! or machine-dependent (wall time, domain names) goes into a file, so the same inputs give
//! byte-identical `metrics.csv` / `metrics.json` / `metrics.md`.

pub mod metrics;
pub mod plot;
pub mod recording;
pub mod report;
pub mod scenario;

use std::path::{Path, PathBuf};
use std::process::{ExitCode, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use balance_logger::cost::CostWeights;
use balance_types::Config;
use clap::Args;

use metrics::{Metrics, Setup, Trajectory};
use scenario::{Contender, Scenario};

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// Scenario: a bundled one (recovery, push, noisy) or a scenario TOML file.
    #[arg(long, default_value = "recovery")]
    pub scenario: String,
    /// Controllers, comma separated: names of controllers in --config (the default config
    /// has lqr, pid, fuzzy) or ALGO[:PRESET], e.g. pid:paper-50,lqr:Q1R1.
    #[arg(
        long,
        value_delimiter = ',',
        conflicts_with = "paper",
        required_unless_present = "paper"
    )]
    pub controllers: Vec<String>,
    /// The paper's eight configurations (PID ×4, fuzzy PD and PD+I, continuous LQR Q1R1 and
    /// Q2R2) and ours: discrete LQR at the loop rate, full-state LQR, fuzzy with the pd table.
    #[arg(long)]
    pub paper: bool,
    #[command(flatten)]
    pub setup: SetupArgs,
    /// Output folder (created; files of the same names in it are replaced).
    #[arg(long)]
    pub out: PathBuf,
    /// Runs at once [default: the number of CPUs].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub jobs: Option<u32>,
    /// Skip the Rerun recording (compare.rrd).
    #[arg(long)]
    pub no_rrd: bool,
    /// Also put the Markdown table and the pitch plot into this file, between the lines
    /// `<!-- compare:ID:begin -->` and `<!-- compare:ID:end -->` (ID from --section).
    #[arg(long, requires = "section")]
    pub readme: Option<PathBuf>,
    /// The ID of the --readme section.
    #[arg(long, requires = "readme")]
    pub section: Option<String>,
}

/// What `compare` and `autotune` share: the base config and what overrides the scenario.
#[derive(Args, Debug, Clone, Default)]
pub struct SetupArgs {
    /// Loop rate [Hz]; the scenario's if absent.
    #[arg(long)]
    pub rate_hz: Option<f64>,
    /// Simulated seconds per run; the scenario's if absent.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Base configuration: the model, plant limits, cost weights and named controllers.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

impl SetupArgs {
    /// The base config (validated), the default one if no --config.
    pub fn base(&self) -> Result<Config> {
        crate::Overrides {
            config: self.config.clone(),
            ..Default::default()
        }
        .load()
    }
}

/// One controller's run and what came of it.
pub struct Run {
    pub contender: Contender,
    /// The trajectory and its metrics, or why there are none.
    pub outcome: Result<(Trajectory, Metrics), String>,
}

/// Everything one comparison needs, resolved and validated before any process starts.
pub struct Plan {
    pub scenario: Scenario,
    pub rate_hz: f64,
    pub base: Config,
    pub contenders: Vec<Contender>,
    /// One validated config per contender, in the same order.
    pub configs: Vec<Config>,
}

impl Plan {
    pub fn new(
        mut scenario: Scenario,
        rate_hz: Option<f64>,
        duration: Option<f64>,
        base: Config,
        contenders: Vec<Contender>,
    ) -> Result<Self> {
        if let Some(d) = duration {
            if !(d.is_finite() && d > 0.0) {
                bail!("--duration {d} must be a positive number of seconds");
            }
            scenario.duration_s = d;
        }
        let rate_hz = rate_hz.unwrap_or(scenario.rate_hz);
        scenario.rate_hz = rate_hz;
        let configs = contenders
            .iter()
            .map(|c| scenario.config(&base, &c.config, rate_hz))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            scenario,
            rate_hz,
            base,
            contenders,
            configs,
        })
    }

    pub fn setup(&self) -> Setup {
        Setup {
            dt_s: 1.0 / self.rate_hz,
            disturbance_at_s: self.scenario.disturbance_at_s(),
            weights: CostWeights::new(&self.base.cost, self.base.model.wheel_radius_m),
            max_torque_nm: self.base.plant.max_torque_nm,
            settling_floor_rad: self.scenario.settling_floor_rad,
        }
    }
}

/// The files of one run in `dir`: config, trajectory, summary and the launcher's log.
pub struct RunFiles {
    pub config: PathBuf,
    pub trajectory: PathBuf,
    pub summary: PathBuf,
    pub log: PathBuf,
}

impl RunFiles {
    pub fn new(dir: &Path, slug: &str) -> Self {
        Self {
            config: dir.join(format!("{slug}.toml")),
            trajectory: dir.join(format!("{slug}.csv")),
            summary: dir.join(format!("{slug}.summary.json")),
            log: dir.join(format!("{slug}.log")),
        }
    }
}

/// Runs `config` as a lockstep process graph of its own (`balance launch` in a fresh
/// domain, no viewer) and returns its trajectory.
pub fn run_graph(config: &Config, files: &RunFiles) -> Result<Trajectory> {
    std::fs::write(&files.config, config.to_toml())
        .with_context(|| format!("cannot write {}", files.config.display()))?;
    let log = std::fs::File::create(&files.log)
        .with_context(|| format!("cannot create {}", files.log.display()))?;
    let exe = std::env::current_exe().context("cannot find the balance binary")?;
    let status = std::process::Command::new(exe)
        .arg("launch")
        .arg("--config")
        .arg(&files.config)
        .arg("--trajectory")
        .arg(&files.trajectory)
        .arg("--summary")
        .arg(&files.summary)
        .args(["--quiet", "--viewer", "none"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .status()
        .context("cannot start balance launch")?;
    if !status.success() {
        let text = std::fs::read_to_string(&files.log).unwrap_or_default();
        let last = text.lines().last().unwrap_or("").to_owned();
        bail!(
            "the run failed ({status}): {last} (full log: {})",
            files.log.display()
        );
    }
    Trajectory::read(&files.trajectory)
}

/// Runs every contender of `plan`, `jobs` at a time, with a progress bar on stderr; files go
/// to `dir`. Results are in the plan's order whatever order the runs finished in.
pub fn run_all(plan: &Plan, dir: &Path, jobs: usize) -> Vec<Run> {
    let n = plan.contenders.len();
    let bar = indicatif::ProgressBar::new(n as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} runs · {elapsed} · {msg}",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );
    bar.set_prefix(format!(
        "compare {} @ {} Hz",
        plan.scenario.name, plan.rate_hz
    ));
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<Trajectory, String>>>> =
        Mutex::new((0..n).map(|_| None).collect());
    let setup = plan.setup();
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(n).max(1) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= n {
                    break;
                }
                let c = &plan.contenders[i];
                let files = RunFiles::new(dir, c.slug());
                let r = run_graph(&plan.configs[i], &files).map_err(|e| format!("{e:#}"));
                bar.set_message(format!(
                    "{} {}",
                    c.label,
                    if r.is_ok() { "done" } else { "FAILED" }
                ));
                bar.inc(1);
                results.lock().unwrap()[i] = Some(r);
            });
        }
    });
    bar.finish();
    let results = results.into_inner().unwrap();
    plan.contenders
        .iter()
        .zip(results)
        .map(|(c, r)| Run {
            contender: c.clone(),
            outcome: r.expect("every run has a result").map(|t| {
                let m = metrics::compute(&t, &setup);
                (t, m)
            }),
        })
        .collect()
}

fn default_jobs() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

pub fn compare(args: CompareArgs) -> Result<ExitCode> {
    let base = args.setup.base()?;
    let scenario = Scenario::load(&args.scenario)?;
    let specs: Vec<String> = if args.paper {
        scenario::PAPER.iter().map(|s| s.to_string()).collect()
    } else {
        args.controllers.clone()
    };
    let contenders = scenario::contenders(&specs, &base)?;
    let plan = Plan::new(
        scenario,
        args.setup.rate_hz,
        args.setup.duration,
        base,
        contenders,
    )?;

    let runs_dir = args.out.join("runs");
    std::fs::create_dir_all(&runs_dir)
        .with_context(|| format!("cannot create {}", runs_dir.display()))?;
    let started = Instant::now();
    let jobs = args.jobs.map(|j| j as usize).unwrap_or_else(default_jobs);
    let runs = run_all(&plan, &runs_dir, jobs);
    let ran = started.elapsed();

    let written = report::write_all(&plan, &runs, &args.out)?;
    let mut files = written;
    files.extend(plot::plot_all(&plan, &runs, &args.out)?);
    if !args.no_rrd {
        files.push(recording::write(
            &plan,
            &runs,
            &args.out.join("compare.rrd"),
        )?);
    }
    balance_ipc::note!(
        "balance compare: {} runs in {:.1} s ({} at once); wrote {}",
        runs.len(),
        ran.as_secs_f64(),
        jobs.min(runs.len()),
        files
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    if let (Some(readme), Some(section)) = (&args.readme, &args.section) {
        report::splice(readme, section, &plan, &runs, &args.out.join("pitch.png"))?;
        balance_ipc::note!(
            "balance compare: updated section {section} of {}",
            readme.display()
        );
    }
    print!("{}", report::markdown(&plan, &runs));
    let failed: Vec<&str> = runs
        .iter()
        .filter(|r| r.outcome.is_err())
        .map(|r| r.contender.label.as_str())
        .collect();
    if !failed.is_empty() {
        for r in runs.iter().filter(|r| r.outcome.is_err()) {
            balance_ipc::note!(
                "balance compare: {}: {}",
                r.contender.label,
                r.outcome.as_ref().err().unwrap()
            );
        }
        bail!(
            "{} of {} runs failed: {}",
            failed.len(),
            runs.len(),
            failed.join(", ")
        );
    }
    Ok(ExitCode::SUCCESS)
}
