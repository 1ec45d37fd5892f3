//! `balance launch`: writes the resolved config to a run folder, starts sensor-noise, every
//! configured controller and the plant as child processes of this binary in one domain,
//! supervises them, and prints the run summary when the plant ends.
//!
//! Stopping: Ctrl-C / SIGTERM is forwarded to every child; each ends its loop and drops its
//! ports; after the children exit the launcher removes whatever the domain left behind, so
//! no shared-memory file outlives the graph. A child that dies is reported with its status.
//!
//! Faults: a domain with live nodes is refused (two plants in one domain would fight); one
//! with only dead ones — a graph killed with its launcher — is cleaned first, so `launch`
//! again needs no manual clean-up. When the plant dies the run is over: the others are
//! stopped at once, and the summary says how the plant ended (exit status 1).

use std::path::PathBuf;
use std::process::{Child, ExitCode, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use balance_ipc::{clean, signal};
use balance_types::config::Restart;
use balance_types::Domain;
use clap::Args;
use serde_json::{json, Value};

use crate::Overrides;

/// How long children get to finish on their own after the plant ended, or after a stop
/// request was forwarded, before they are sent SIGTERM, and then SIGKILL.
const GRACE: Duration = Duration::from_secs(3);

/// How often one controller is restarted under `restart = "on-failure"` before the launcher
/// gives up on it (a controller that crashes at start would otherwise restart forever).
const MAX_RESTARTS: u32 = 5;

#[derive(Args, Debug)]
pub struct LaunchArgs {
    #[command(flatten)]
    pub overrides: Overrides,
    /// Domain of the graph; a fresh unique one if absent (printed at start).
    #[arg(long)]
    pub domain: Option<Domain>,
    /// Also write the summary JSON to this file.
    #[arg(long)]
    pub summary: Option<PathBuf>,
    /// Record every tick's true state to this CSV file.
    #[arg(long)]
    pub trajectory: Option<PathBuf>,
    /// No status line once a second.
    #[arg(long)]
    pub quiet: bool,
    /// The Rerun logger's sinks; it is started unless `--viewer none` and no `--save`.
    #[command(flatten)]
    pub sinks: crate::logger_cmd::SinkArgs,
}

/// A child process and what its supervisor learned of it.
pub(crate) struct Proc {
    pub(crate) role: &'static str,
    pub(crate) name: String,
    pub(crate) child: Child,
    pub(crate) status: Option<ExitStatus>,
    /// CPU time the process used (user + system) [s], from `wait4`'s resource usage.
    pub(crate) cpu_s: f64,
    started: Instant,
    /// How long it ran [s], once reaped.
    pub(crate) ended_after_s: f64,
    signalled: u8,
}

impl Proc {
    pub(crate) fn new(role: &'static str, name: String, child: Child) -> Self {
        Self {
            role,
            name,
            child,
            status: None,
            cpu_s: 0.0,
            started: Instant::now(),
            ended_after_s: 0.0,
            signalled: 0,
        }
    }
}

/// Reaps `p` if it has exited, recording its status and CPU time. `std`'s `try_wait` does
/// not report resource usage, hence `wait4`.
pub(crate) fn reap(p: &mut Proc) -> bool {
    use std::os::unix::process::ExitStatusExt;
    let mut status = 0;
    // SAFETY: rusage is plain data; wait4 writes it and the status for our own child.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let pid = unsafe {
        libc::wait4(
            p.child.id() as libc::pid_t,
            &mut status,
            libc::WNOHANG,
            &mut usage,
        )
    };
    if pid <= 0 {
        return false;
    }
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    p.cpu_s = secs(usage.ru_utime) + secs(usage.ru_stime);
    p.ended_after_s = p.started.elapsed().as_secs_f64();
    p.status = Some(ExitStatus::from_raw(status));
    true
}

fn describe(status: &ExitStatus) -> Value {
    use std::os::unix::process::ExitStatusExt;
    json!({ "code": status.code(), "signal": status.signal() })
}

fn send_signal(p: &Proc, sig: libc::c_int) {
    // SAFETY: kill with a child's pid; the child is not yet reaped (status is None), so the
    // pid cannot have been reused.
    unsafe { libc::kill(p.child.id() as libc::pid_t, sig) };
}

/// How a process ended, in words: "exited with code 1", "was killed by signal 9 (SIGKILL)".
pub(crate) fn ended(status: &ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(code), _) => format!("exited with code {code}"),
        (None, Some(sig)) => {
            let name = match sig {
                libc::SIGHUP => " (SIGHUP)",
                libc::SIGINT => " (SIGINT)",
                libc::SIGQUIT => " (SIGQUIT)",
                libc::SIGILL => " (SIGILL)",
                libc::SIGABRT => " (SIGABRT)",
                libc::SIGBUS => " (SIGBUS)",
                libc::SIGFPE => " (SIGFPE)",
                libc::SIGKILL => " (SIGKILL)",
                libc::SIGSEGV => " (SIGSEGV)",
                libc::SIGPIPE => " (SIGPIPE)",
                libc::SIGTERM => " (SIGTERM)",
                _ => "",
            };
            format!("was killed by signal {sig}{name}")
        }
        (None, None) => format!("ended ({status})"),
    }
}

/// The launcher's folder for a domain's run: the resolved config, the plant's and the
/// logger's summaries. Removed at the end of a run; a killed launcher leaves it behind.
pub(crate) fn run_dir(domain: &Domain) -> PathBuf {
    std::env::temp_dir().join(format!("balance-{domain}"))
}

/// Refuses a domain in use; removes what killed processes left in it.
fn prepare_domain(domain: &Domain) -> Result<()> {
    // A control-plane client (a script polling `balance status` until the graph is up) is
    // not a graph: it may come first, and it must not make the launch fail.
    let live: Vec<String> = clean::list_nodes(domain)?
        .into_iter()
        .filter(|n| n.alive && !n.name.starts_with(crate::control::CLIENT_NODE_PREFIX))
        .map(|n| format!("{} (pid {})", n.name, n.pid))
        .collect();
    if !live.is_empty() {
        anyhow::bail!(
            "domain {domain} is in use: {} live node(s): {}; stop that graph first, or launch in another --domain",
            live.len(),
            live.join(", ")
        );
    }
    let cleaned = clean::clean_domain(domain)?;
    let stale_dir = run_dir(domain).exists();
    if !cleaned.is_empty() || stale_dir {
        let _ = std::fs::remove_dir_all(run_dir(domain));
        balance_ipc::note!(
            "balance: domain {domain} held what killed processes left behind; removed {} dead node(s), {} file(s){}",
            cleaned.dead_nodes,
            cleaned.files.len(),
            if stale_dir { " and the old run folder" } else { "" }
        );
    }
    Ok(())
}

pub fn launch(args: LaunchArgs) -> Result<ExitCode> {
    signal::install();
    let config = args.overrides.load()?;
    let domain = args.domain.clone().unwrap_or_else(Domain::fresh);
    prepare_domain(&domain)?;
    let run_dir = run_dir(&domain);
    std::fs::create_dir_all(&run_dir)
        .with_context(|| format!("cannot create {}", run_dir.display()))?;
    let config_path = run_dir.join("config.toml");
    std::fs::write(&config_path, config.to_toml())
        .with_context(|| format!("cannot write {}", config_path.display()))?;
    let summary_path = run_dir.join("plant-summary.json");
    let _ = std::fs::remove_file(&summary_path);
    let logger_ready = run_dir.join("logger-ready");
    let logger_stats = run_dir.join("logger-stats.json");
    let _ = std::fs::remove_file(&logger_ready);
    let _ = std::fs::remove_file(&logger_stats);
    balance_ipc::note!(
        "balance: domain {domain} · {} · {} Hz · {} · active {}",
        config.run.mode,
        config.run.rate_hz,
        config
            .run
            .duration_s
            .map(|d| format!("{d} s"))
            .unwrap_or_else(|| "until Ctrl-C".into()),
        config.plant.active_controller
    );

    // With `run.loop_cpu` the launcher, which wakes every few ms to supervise, keeps off the
    // loop's CPU like the logger; its children start with the CPUs it had, and place
    // themselves.
    let children_cpus = match crate::placement(&config)? {
        Some(placement) => {
            let allowed = balance_ipc::time::allowed_cpus()
                .context("cannot read this process's CPU affinity for run.loop_cpu")?;
            let set = balance_ipc::time::cpu_set(&allowed)?;
            placement
                .place(false)
                .context("run.loop_cpu: cannot move the launcher off the loop's CPU")?;
            Some(set)
        }
        None => None,
    };
    let exe = std::env::current_exe().context("cannot find the balance binary")?;
    let spawn = |role: &'static str, name: String, extra: Vec<String>| -> Result<Proc> {
        let mut cmd = std::process::Command::new(&exe);
        if let Some(set) = children_cpus {
            use std::os::unix::process::CommandExt as _;
            // SAFETY: the closure makes one system call and allocates nothing, as code
            // between fork and exec must.
            unsafe {
                cmd.pre_exec(move || balance_ipc::time::set_affinity(0, &set));
            }
        }
        cmd.arg(role)
            .arg("--domain")
            .arg(domain.as_str())
            .arg("--config")
            .arg(&config_path)
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::null());
        let child = cmd
            .spawn()
            .with_context(|| format!("cannot start {role}"))?;
        Ok(Proc::new(role, name, child))
    };

    let mut procs = Vec::new();
    let started = (|| -> Result<()> {
        // The logger first, so that it sees the run from tick 0; nothing waits for it later.
        if let Some(extra) =
            crate::logger_cmd::child_args(&args.sinks, &logger_ready, &logger_stats)
        {
            let mut logger = spawn("logger", "logger".into(), extra)?;
            crate::logger_cmd::wait_ready(&mut logger, &logger_ready);
            procs.push(logger);
        }
        procs.push(spawn("sensor-noise", "sensor-noise".into(), vec![])?);
        for c in &config.controllers {
            procs.push(spawn(
                "controller",
                c.name.as_str().into(),
                vec!["--name".into(), c.name.as_str().into()],
            )?);
        }
        let mut extra = vec!["--summary-out".into(), summary_path.display().to_string()];
        if let Some(t) = &args.trajectory {
            extra.push("--trajectory".into());
            extra.push(t.display().to_string());
        }
        if !args.quiet {
            extra.push("--progress".into());
        }
        procs.push(spawn("plant", "plant".into(), extra)?);
        Ok(())
    })();
    if let Err(e) = started {
        signal::request_stop();
        supervise(&mut procs, &mut |_| None);
        clean::clean_domain(&domain)?;
        return Err(e);
    }
    for p in &procs {
        balance_ipc::note!(
            "balance: started {} {} (pid {})",
            p.role,
            p.name,
            p.child.id()
        );
    }

    let mut restarts: std::collections::BTreeMap<String, u32> = Default::default();
    // Each logger writes its own stats file and, with --save, its own .rrd (numbered after
    // the first); the summary reports the last logger's counts and every recording.
    let mut logger_stats = logger_stats;
    let mut recordings: Vec<PathBuf> = args.sinks.save.iter().cloned().collect();
    supervise(&mut procs, &mut |p| {
        // A restarted logger's stats file and recording, taken on once it runs.
        let mut logger_files = None;
        let (policy, extra) = match p.role {
            "controller" => (
                config
                    .controllers
                    .iter()
                    .find(|c| c.name.as_str() == p.name)
                    .map(|c| c.restart),
                vec!["--name".to_string(), p.name.clone()],
            ),
            "sensor-noise" => (Some(config.sensor.restart), vec![]),
            "logger" => {
                let n = restarts.get(&p.name).copied().unwrap_or(0) + 1;
                let sinks = crate::logger_cmd::SinkArgs {
                    save: args
                        .sinks
                        .save
                        .as_deref()
                        .map(|path| crate::logger_cmd::numbered(path, n)),
                    ..args.sinks.clone()
                };
                let stats = run_dir.join(format!("logger-stats.{n}.json"));
                let ready = run_dir.join(format!("logger-ready.{n}"));
                let extra = crate::logger_cmd::child_args(&sinks, &ready, &stats);
                logger_files = Some((stats, sinks.save));
                (Some(config.logger.restart), extra.unwrap_or_default())
            }
            _ => (None, vec![]),
        };
        if policy != Some(Restart::OnFailure) {
            return None;
        }
        let count = restarts.entry(p.name.clone()).or_default();
        if *count >= MAX_RESTARTS {
            balance_ipc::note!(
                "balance: {} {} failed {MAX_RESTARTS} times; not restarting it again",
                p.role,
                p.name
            );
            return None;
        }
        *count += 1;
        match spawn(p.role, p.name.clone(), extra) {
            Ok(new) => {
                balance_ipc::note!(
                    "balance: restarted {} {} (pid {}; restart {count} of {MAX_RESTARTS})",
                    p.role,
                    p.name,
                    new.child.id()
                );
                if let Some((stats, save)) = logger_files {
                    if let Some(path) = &save {
                        balance_ipc::note!("balance: the recording goes on in {}", path.display());
                    }
                    logger_stats = stats;
                    recordings.extend(save);
                }
                Some(new)
            }
            Err(e) => {
                balance_ipc::note!("balance: cannot restart {} {}: {e:#}", p.role, p.name);
                None
            }
        }
    });
    let removed = clean::clean_domain(&domain)?.files;
    let leftovers = clean::leftover_files(&domain);
    if !leftovers.is_empty() {
        balance_ipc::note!("balance: {} file(s) of domain {domain} could not be removed; run `balance clean --domain {domain}`", leftovers.len());
    }

    let plant = procs.iter().find(|p| p.role == "plant");
    let plant_ok = plant.is_some_and(|p| p.status.is_some_and(|s| s.success()));
    let plant_summary: Option<Value> = std::fs::read_to_string(&summary_path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let logger_summary: Option<Value> = std::fs::read_to_string(&logger_stats)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let processes: Vec<Value> = procs
        .iter()
        .map(|p| {
            json!({
                "role": p.role,
                "name": p.name,
                "pid": p.child.id(),
                "exit": p.status.as_ref().map(describe),
                "cpu_s": p.cpu_s,
            })
        })
        .collect();
    let _ = std::fs::remove_dir_all(&run_dir);
    let mut summary = match plant_summary {
        Some(Value::Object(summary)) if plant_ok => summary,
        _ => {
            // No run summary: say how the plant ended, in the summary line too, so that a
            // script reading it learns what happened without parsing stderr.
            let (how, exit) = match plant.and_then(|p| p.status.map(|s| (p, s))) {
                Some((p, status)) => (
                    format!(
                        "the plant (pid {}) {} after {:.1} s",
                        p.child.id(),
                        ended(&status),
                        p.ended_after_s
                    ),
                    describe(&status),
                ),
                None => ("the plant did not start".to_owned(), Value::Null),
            };
            let error = format!("{how}; the run has no plant summary");
            if leftovers.is_empty() {
                balance_ipc::note!(
                    "balance: error: {error}; the domain is clean, so `balance launch --domain {domain}` starts the graph again"
                );
            } else {
                balance_ipc::note!("balance: error: {error}");
            }
            let mut s = serde_json::Map::new();
            s.insert("error".into(), json!(error));
            s.insert("plant_exit".into(), exit);
            s
        }
    };
    summary.insert("domain".into(), json!(domain.as_str()));
    summary.insert("processes".into(), Value::Array(processes));
    if let Some(mut logger) = logger_summary {
        if args.sinks.save.is_some() {
            logger["recordings"] = json!(recordings);
        }
        summary.insert("logger".into(), logger);
    }
    summary.insert("cleaned_files".into(), json!(removed.len()));
    let line = Value::Object(summary).to_string();
    {
        // Not println!: a closed stdout must not turn a finished run into a panic.
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), "{line}");
    }
    if let Some(path) = &args.summary {
        std::fs::write(path, format!("{line}\n"))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(if plant_ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// Waits for every child; reports each exit, and offers each failure to `restart` (which
/// may start a replacement) while the run goes on. When the plant has ended or a stop was
/// requested, the others get `GRACE` to finish, then SIGTERM, then SIGKILL; when the plant
/// failed, no final tick will come, so they get SIGTERM at once.
pub(crate) fn supervise(procs: &mut Vec<Proc>, restart: &mut dyn FnMut(&Proc) -> Option<Proc>) {
    let mut wind_down: Option<Instant> = None;
    let mut forwarded = false;
    let mut plant_failed = false;
    loop {
        let mut restarted = Vec::new();
        for p in procs.iter_mut().filter(|p| p.status.is_none()) {
            if reap(p) {
                let failed = p.status.filter(|s| !s.success());
                if let Some(status) = failed {
                    balance_ipc::note!(
                        "balance: {} {} (pid {}) {} after {:.1} s",
                        p.role,
                        p.name,
                        p.child.id(),
                        ended(&status),
                        p.ended_after_s
                    );
                    if wind_down.is_none() && !signal::stop_requested() {
                        restarted.extend(restart(p));
                    }
                }
                if p.role == "plant" && wind_down.is_none() {
                    wind_down = Some(Instant::now());
                    plant_failed = failed.is_some();
                }
            }
        }
        procs.extend(restarted);
        if plant_failed {
            plant_failed = false;
            balance_ipc::note!(
                "balance: without the plant the run is over; stopping the other processes"
            );
            for p in procs.iter_mut().filter(|p| p.status.is_none()) {
                send_signal(p, libc::SIGTERM);
                p.signalled = 1;
            }
        }
        if procs.iter().all(|p| p.status.is_some()) {
            return;
        }
        if signal::stop_requested() && !forwarded {
            forwarded = true;
            for p in procs.iter().filter(|p| p.status.is_none()) {
                send_signal(p, libc::SIGTERM);
            }
            wind_down.get_or_insert_with(Instant::now);
        }
        if let Some(since) = wind_down {
            let waited = since.elapsed();
            for p in procs.iter_mut().filter(|p| p.status.is_none()) {
                if waited >= GRACE && p.signalled == 0 {
                    send_signal(p, libc::SIGTERM);
                    p.signalled = 1;
                } else if waited >= 2 * GRACE && p.signalled == 1 {
                    balance_ipc::note!(
                        "balance: {} {} (pid {}) ignored SIGTERM; killing it",
                        p.role,
                        p.name,
                        p.child.id()
                    );
                    send_signal(p, libc::SIGKILL);
                    p.signalled = 2;
                }
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}
