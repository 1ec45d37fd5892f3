//! Entry points of the roles (`balance plant`, `balance sensor-noise`, `balance controller`)
//! and of the domain tools (`doctor`, `clean`). Each is a thin wrapper around its crate.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Result};
use balance_ipc::time::Placement;
use balance_ipc::{clean, signal, time};
use balance_types::config::ControllerConfig;
use balance_types::Config;
use balance_types::{ControllerName, Domain};
use clap::Args;

use crate::{parse_param, Overrides};

#[derive(Args, Debug)]
pub struct PlantArgs {
    #[arg(long)]
    pub domain: Domain,
    #[command(flatten)]
    pub overrides: Overrides,
    /// Write every tick's true state here as CSV at the end.
    #[arg(long)]
    pub trajectory: Option<PathBuf>,
    /// Write the summary JSON here instead of printing it.
    #[arg(long)]
    pub summary_out: Option<PathBuf>,
    /// Print a status line about once a second.
    #[arg(long)]
    pub progress: bool,
}

#[derive(Args, Debug)]
pub struct SensorArgs {
    #[arg(long)]
    pub domain: Domain,
    #[command(flatten)]
    pub overrides: Overrides,
}

#[derive(Args, Debug)]
pub struct ControllerArgs {
    #[arg(long)]
    pub domain: Domain,
    /// The controller's name (its identity in commands and status).
    #[arg(long)]
    pub name: ControllerName,
    /// Algorithm; if absent, the config's entry of that name is used.
    #[arg(long)]
    pub algo: Option<String>,
    /// A preset of the algorithm (e.g. paper-50 for pid).
    #[arg(long)]
    pub preset: Option<String>,
    /// A parameter, key=value (repeatable), applied after the preset.
    #[arg(long = "param", value_parser = parse_param)]
    pub params: Vec<(String, balance_types::config::ParamValue)>,
    /// Inject a fault for robustness tests: nan-after=N, garbage-after=N or stall-after=N.
    #[arg(long)]
    pub fault: Option<balance_controller::node::Fault>,
    #[command(flatten)]
    pub overrides: Overrides,
}

/// Where a process runs: pinned to its own `cpu`, or placed by `run.loop_cpu` in the loop
/// (plant, sensor-noise, the active controller) or beside it (logger, shadows).
#[derive(Debug, Clone, Copy)]
pub(crate) enum Place {
    Loop,
    Beside,
}

/// Applies the process-level options of the config: memory locking and CPU placement.
/// Returns the placement a controller follows when it is swapped in or out (none if the
/// process has its own `cpu` or `run.loop_cpu` is absent).
pub(crate) fn process_options(
    config: &Config,
    own_cpu: Option<usize>,
    place: Place,
) -> Result<Option<Placement>> {
    if config.run.lock_memory {
        time::lock_memory().map_err(|e| {
            anyhow::anyhow!("run.lock_memory = true but mlockall failed ({e}); raise `ulimit -l`, run with CAP_IPC_LOCK, or set it to false")
        })?;
    }
    if let Some(cpu) = own_cpu {
        time::pin_process(&[cpu]).map_err(|e| {
            anyhow::anyhow!(
                "cpu = {cpu} cannot be used ({e}); this process may use CPUs {:?}",
                time::allowed_cpus().unwrap_or_default()
            )
        })?;
        return Ok(None);
    }
    let Some(placement) = crate::placement(config)? else {
        return Ok(None);
    };
    placement
        .place(matches!(place, Place::Loop))
        .map_err(|e| anyhow::anyhow!("run.loop_cpu: cannot pin this process ({e})"))?;
    Ok(Some(placement))
}

pub fn plant(args: PlantArgs) -> Result<ExitCode> {
    signal::install();
    let config = args.overrides.load()?;
    process_options(&config, config.plant.cpu, Place::Loop)?;
    let opts = balance_plant::PlantOptions {
        trajectory: args.trajectory,
        summary: args.summary_out.clone(),
        progress: args.progress,
    };
    let summary = balance_plant::run(&config, &args.domain, &opts)?;
    if args.summary_out.is_none() {
        println!("{}", serde_json::to_string(&summary)?);
    }
    Ok(ExitCode::SUCCESS)
}

pub fn sensor(args: SensorArgs) -> Result<ExitCode> {
    signal::install();
    let config = args.overrides.load()?;
    process_options(&config, config.sensor.cpu, Place::Loop)?;
    let sensor = balance_sensor_noise::Sensor::new(config.sensor, config.run.seed);
    balance_sensor_noise::run(&args.domain, sensor, config.sensor_wait())?;
    Ok(ExitCode::SUCCESS)
}

pub fn controller(args: ControllerArgs) -> Result<ExitCode> {
    signal::install();
    let config = args.overrides.load()?;
    let mut entry = match (config.controller(&args.name), &args.algo) {
        (Some(entry), None) => entry.clone(),
        (_, Some(algo)) => ControllerConfig {
            name: args.name,
            algo: algo.clone(),
            preset: None,
            params: Default::default(),
            restart: Default::default(),
            fault: None,
            wait: None,
            cpu: None,
        },
        (None, None) => {
            let names: Vec<&str> = config.controllers.iter().map(|c| c.name.as_str()).collect();
            bail!(
                "controller {:?} is not in the config (configured: {}); give --algo to start a new one, e.g. --algo pid",
                args.name.as_str(),
                names.join(", ")
            );
        }
    };
    if args.preset.is_some() {
        entry.preset = args.preset;
    }
    entry.params.extend(args.params);
    let controller = balance_controller::build(&entry, &config)?;
    let fault = match (args.fault, &entry.fault) {
        (Some(f), _) => Some(f),
        (None, Some(text)) => Some(
            text.parse()
                .map_err(|e: String| anyhow::anyhow!("controllers[{}].fault: {e}", entry.name))?,
        ),
        (None, None) => None,
    };
    let active = config.plant.active_controller == entry.name;
    let placement = process_options(
        &config,
        entry.cpu,
        if active { Place::Loop } else { Place::Beside },
    )?;
    let wait = config.controller_wait(&entry);
    balance_controller::node::run(&args.domain, args.name, controller, wait, fault, placement)?;
    Ok(ExitCode::SUCCESS)
}

pub fn doctor(domain: &Domain) -> Result<ExitCode> {
    let nodes = clean::list_nodes(domain)?;
    let dead = nodes.iter().filter(|n| !n.alive).count();
    println!(
        "domain {domain}: {} node(s), {} alive, {dead} dead",
        nodes.len(),
        nodes.len() - dead
    );
    for n in &nodes {
        println!(
            "  {:<24} pid {:<8} {}",
            n.name,
            n.pid,
            if n.alive { "alive" } else { "dead" }
        );
    }
    let files = clean::leftover_files(domain);
    println!(
        "{} file(s) with prefix {}",
        files.len(),
        domain.file_prefix()
    );
    for f in &files {
        println!("  {}", f.display());
    }
    let run_dir = crate::launch::run_dir(domain);
    let has_run_dir = run_dir.exists();
    if has_run_dir {
        println!("launcher run folder {}", run_dir.display());
    }
    let alive = nodes.len() - dead;
    if alive > 0 {
        println!("the graph is running; `balance clean` would remove the dead nodes only");
    } else if dead > 0 || !files.is_empty() || has_run_dir {
        println!("left behind by killed processes; `balance clean --domain {domain}` removes it");
    } else {
        println!("nothing left behind");
    }
    Ok(ExitCode::SUCCESS)
}

pub fn clean(domain: &Domain) -> Result<ExitCode> {
    let cleaned = clean::clean_domain(domain)?;
    let alive = clean::list_nodes(domain)?
        .into_iter()
        .filter(|n| n.alive)
        .count();
    if alive > 0 {
        println!(
            "domain {domain} still has {alive} live node(s); removed {} dead node(s) only",
            cleaned.dead_nodes
        );
        return Ok(ExitCode::SUCCESS);
    }
    let run_dir = crate::launch::run_dir(domain);
    let removed_dir = run_dir.exists() && std::fs::remove_dir_all(&run_dir).is_ok();
    println!(
        "domain {domain}: removed {} dead node(s), {} file(s){}",
        cleaned.dead_nodes,
        cleaned.files.len(),
        if removed_dir {
            " and the launcher's run folder"
        } else {
            ""
        }
    );
    let left = clean::leftover_files(domain);
    if !left.is_empty() {
        bail!(
            "{} file(s) of domain {domain} could not be removed (first: {}); check their owner and permissions",
            left.len(),
            left[0].display()
        );
    }
    Ok(ExitCode::SUCCESS)
}
