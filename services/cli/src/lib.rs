//! The command line: argument parsing, config loading with overrides, the launcher, and the
//! thin entry points of each role. This crate is a leaf: nothing depends on it.

pub mod autotune;
pub mod bench;
pub mod compare;
pub mod control;
pub mod design;
pub mod launch;
pub mod logger_cmd;
pub mod ring;
pub mod roles;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use balance_types::config::{Mode, ParamValue, WaitConfig, WaitStrategy};
use balance_types::{Config, ControllerName, Domain};
use clap::{Args, Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "balance",
    version,
    about = "A multi-process control-loop bench for a two-wheeled self-balancing robot"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Start plant, sensor-noise and the configured controllers as separate processes in a
    /// fresh domain and supervise them; prints a JSON summary line at the end.
    Launch(launch::LaunchArgs),
    /// Run the plant (the process that integrates the dynamics).
    Plant(roles::PlantArgs),
    /// Run the sensor-noise process.
    SensorNoise(roles::SensorArgs),
    /// Run one controller; joins a running graph.
    Controller(roles::ControllerArgs),
    /// Stream a running graph to Rerun (live viewer and/or .rrd file); joins a running graph.
    Logger(logger_cmd::LoggerArgs),
    /// Make another controller active at the next tick boundary (bumpless by default).
    Swap(control::SwapArgs),
    /// Change a running controller's parameters (all given pairs, or none).
    Tune(control::TuneArgs),
    /// Push the robot: an impulse [N·s] on its body.
    Push(control::PushArgs),
    /// Put the robot upright at rest (or at --pitch).
    Reset(control::ResetArgs),
    /// Show a running graph: controllers, the active one, ticks, misses, the last swap.
    Status(control::StatusArgs),
    /// Run controllers through the same scenario, each in a lockstep graph of its own, and
    /// write metrics (md, csv, json), PNG plots and a Rerun recording.
    Compare(compare::CompareArgs),
    /// Search a controller's gains that minimise J on a scenario without falling, every
    /// candidate through the lockstep graph; prints a preset and a before/after table.
    Autotune(autotune::AutotuneArgs),
    /// Print or check configurations.
    #[command(subcommand)]
    Config(ConfigCommand),
    /// List the nodes and leftover files of a domain.
    Doctor(DomainArgs),
    /// Remove what dead processes of a domain left behind (records and shared memory).
    Clean(DomainArgs),
    /// Measure the loop against a raw iceoryx2 ring in the same run (see docs/PERFORMANCE.md).
    Bench(bench::BenchArgs),
    /// Design tools: LQR gains, poles and loop-rate stability for given weights.
    #[command(subcommand)]
    Gains(design::GainsCommand),
    /// Export a controller's surface as CSV (the fuzzy controller's u(e, de)).
    #[command(subcommand)]
    Surface(design::SurfaceCommand),
    /// One process of the benchmark's raw iceoryx2 ring (started by `balance bench`).
    #[command(hide = true)]
    BenchRing(ring::RingArgs),
}

#[derive(Subcommand, Debug)]
pub enum ConfigCommand {
    /// Print the embedded default configuration.
    Default,
    /// Check a configuration file (including every controller's parameters).
    Check { path: PathBuf },
}

#[derive(Args, Debug)]
pub struct DomainArgs {
    #[arg(long)]
    pub domain: Domain,
}

/// Options that override the config file; shared by `launch` and the role subcommands.
#[derive(Args, Debug, Default, Clone)]
pub struct Overrides {
    /// Configuration file (TOML); the embedded default if absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Timing mode: lockstep or realtime.
    #[arg(long)]
    pub mode: Option<Mode>,
    /// Loop rate [Hz].
    #[arg(long)]
    pub rate_hz: Option<f64>,
    /// Simulated duration [s]; 0 means run until stopped.
    #[arg(long)]
    pub duration: Option<f64>,
    /// The active controller (must be configured; if it was the fallback, the previously
    /// active one becomes the fallback).
    #[arg(long)]
    pub controller: Option<ControllerName>,
    /// Noise seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Initial pitch [rad].
    #[arg(long)]
    pub initial_pitch: Option<f64>,
    /// Wait strategy of every process: event, hybrid or spin.
    #[arg(long)]
    pub wait: Option<WaitStrategy>,
    /// Run the loop (plant, sensor-noise, the active controller) on this CPU and the logger
    /// and shadow controllers on the others (`run.loop_cpu`).
    #[arg(long)]
    pub loop_cpu: Option<usize>,
}

impl Overrides {
    /// Loads the config file (or the default), applies the overrides and validates all of it,
    /// controllers' parameters included.
    pub fn load(&self) -> Result<Config> {
        let mut config = match &self.config {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("cannot read config {}", path.display()))?;
                Config::from_toml(&text)
                    .with_context(|| format!("invalid config {}", path.display()))?
            }
            None => Config::default_config(),
        };
        if let Some(mode) = self.mode {
            config.run.mode = mode;
        }
        if let Some(rate) = self.rate_hz {
            config.run.rate_hz = rate;
        }
        if let Some(d) = self.duration {
            config.run.duration_s = if d == 0.0 { None } else { Some(d) };
        }
        if let Some(c) = self.controller {
            // The fallback cannot be the active controller: if the new active one was the
            // fallback, the previously active one falls back instead.
            if config.plant.fallback_controller == Some(c) {
                config.plant.fallback_controller = Some(config.plant.active_controller);
            }
            config.plant.active_controller = c;
        }
        if let Some(seed) = self.seed {
            config.run.seed = seed;
        }
        if let Some(p) = self.initial_pitch {
            config.plant.initial.pitch_rad = p;
        }
        if let Some(w) = self.wait {
            config.run.wait = Some(WaitConfig {
                strategy: w,
                ..WaitConfig::default()
            });
            config.plant.wait = None;
            config.sensor.wait = None;
            for c in &mut config.controllers {
                c.wait = None;
            }
        }
        if let Some(cpu) = self.loop_cpu {
            config.run.loop_cpu = Some(cpu);
        }
        config.validate().context("invalid option")?;
        check_controllers(&config)?;
        Ok(config)
    }
}

/// Builds every configured controller once and checks the CPU numbers against this machine,
/// so that a bad value stops the launch before any process starts.
pub fn check_controllers(config: &Config) -> Result<()> {
    for entry in &config.controllers {
        balance_controller::build(entry, config)?;
        if let Some(fault) = &entry.fault {
            fault
                .parse::<balance_controller::node::Fault>()
                .map_err(|e| {
                    anyhow::anyhow!("controllers[{}].fault = {fault:?}: {e}", entry.name)
                })?;
        }
    }
    let cpus = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let pinned = [
        ("plant.cpu".to_string(), config.plant.cpu),
        ("sensor.cpu".to_string(), config.sensor.cpu),
    ]
    .into_iter()
    .chain(
        config
            .controllers
            .iter()
            .map(|c| (format!("controllers[{}].cpu", c.name), c.cpu)),
    );
    for (field, cpu) in pinned {
        if let Some(cpu) = cpu.filter(|c| *c >= cpus) {
            bail!(
                "{field} = {cpu} does not exist: this machine has CPUs 0 to {}",
                cpus - 1
            );
        }
    }
    placement(config)?;
    Ok(())
}

/// The realtime placement of `run.loop_cpu`, checked against the CPUs this process may use.
pub fn placement(config: &Config) -> Result<Option<balance_ipc::time::Placement>> {
    let Some(loop_cpu) = config.run.loop_cpu else {
        return Ok(None);
    };
    let allowed = balance_ipc::time::allowed_cpus()
        .context("cannot read this process's CPU affinity for run.loop_cpu")?;
    balance_ipc::time::Placement::resolve(loop_cpu, &config.run.other_cpus, &allowed)
        .map(Some)
        .map_err(|e| anyhow::anyhow!(e))
}

/// Parses `key=value`.
pub fn parse_param(text: &str) -> Result<(String, ParamValue)> {
    match text.split_once('=') {
        Some((k, v)) if !k.is_empty() => Ok((k.to_owned(), ParamValue::parse(v))),
        _ => bail!("parameter {text:?} is not key=value; write e.g. kp=50"),
    }
}

pub fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Launch(args) => launch::launch(args),
        Command::Plant(args) => roles::plant(args),
        Command::SensorNoise(args) => roles::sensor(args),
        Command::Controller(args) => roles::controller(args),
        Command::Logger(args) => logger_cmd::logger(args),
        Command::Swap(args) => control::swap(args),
        Command::Tune(args) => control::tune(args),
        Command::Push(args) => control::push(args),
        Command::Reset(args) => control::reset(args),
        Command::Status(args) => control::status(args),
        Command::Config(ConfigCommand::Default) => {
            print!("{}", balance_types::config::DEFAULT_TOML);
            Ok(ExitCode::SUCCESS)
        }
        Command::Config(ConfigCommand::Check { path }) => {
            Overrides {
                config: Some(path.clone()),
                ..Overrides::default()
            }
            .load()?;
            println!("{}: ok", path.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Doctor(args) => roles::doctor(&args.domain),
        Command::Clean(args) => roles::clean(&args.domain),
        Command::Bench(args) => bench::bench(args),
        Command::Compare(args) => compare::compare(args),
        Command::Autotune(args) => autotune::autotune(args),
        Command::BenchRing(args) => ring::ring(args),
        Command::Gains(command) => design::gains(command),
        Command::Surface(command) => design::surface(command),
    }
}
