//! The control-plane commands: `balance swap`, `tune`, `push`, `reset` and `status`. Each
//! joins the domain as a short-lived client, sends one request (status: one to the plant and
//! one to each live controller) and prints the reply; a refusal exits non-zero with the
//! plant's or controller's own message, and nothing changed.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use balance_ipc::{CallError, Client, Graph};
use balance_types::control::{ControlReply, ControlRequest, Refusal, RequestKind, Transition};
use balance_types::{services, ControllerName, Domain};
use clap::Args;
use serde_json::Value;

const TIMEOUT: Duration = Duration::from_secs(3);

#[derive(Args, Debug)]
pub struct SwapArgs {
    /// The controller to make active.
    pub controller: ControllerName,
    #[arg(long, default_value = "bumpless")]
    pub transition: Transition,
    /// Swap at the boundary of this tick instead of the next one (reproducible experiments).
    #[arg(long)]
    pub at_tick: Option<u64>,
    #[arg(long)]
    pub domain: Domain,
}

#[derive(Args, Debug)]
pub struct TuneArgs {
    /// The controller to tune.
    pub controller: ControllerName,
    /// Parameters as key=value (all are applied together, or none).
    #[arg(required = true)]
    pub params: Vec<String>,
    #[arg(long)]
    pub domain: Domain,
}

#[derive(Args, Debug)]
pub struct PushArgs {
    /// Horizontal impulse on the body [N·s], positive towards +x (0.05 is a firm push).
    #[arg(allow_negative_numbers = true)]
    pub impulse_ns: f64,
    #[arg(long)]
    pub domain: Domain,
}

#[derive(Args, Debug)]
pub struct ResetArgs {
    /// Pitch to restart from [rad].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub pitch: f64,
    #[arg(long)]
    pub domain: Domain,
}

#[derive(Args, Debug)]
pub struct StatusArgs {
    #[arg(long)]
    pub domain: Domain,
    /// Print the status as one JSON object (a contract for scripts).
    #[arg(long)]
    pub json: bool,
}

/// A refusal by the plant or a controller: its reason code (`None` if this build does not
/// know it) and its message, which is what the user sees.
#[derive(Debug)]
struct Refused {
    reason: Option<Refusal>,
    message: String,
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for Refused {}

/// One request to `service`; a refusal becomes a [`Refused`] error carrying the server's
/// message and reason.
fn call(graph: &Graph, service: &str, request: ControlRequest) -> Result<Value> {
    let client: Client<ControlRequest, ControlReply> = graph.client(service)?;
    let reply = client.call(request, graph.domain(), TIMEOUT)?;
    let value: Value = serde_json::from_str(reply.text()).context("the reply is not JSON")?;
    if !reply.is_ok() {
        return Err(Refused {
            reason: reply.refusal(),
            message: value["error"].as_str().unwrap_or(reply.text()).to_owned(),
        }
        .into());
    }
    Ok(value)
}

fn refusal(e: &anyhow::Error) -> Option<Refusal> {
    e.downcast_ref::<Refused>().and_then(|r| r.reason)
}

/// Node names of control-plane clients (`status`, `swap`, `push`, `tune`, …): `cli-<pid>`.
pub(crate) const CLIENT_NODE_PREFIX: &str = "cli-";

fn join(domain: &Domain) -> Result<Graph> {
    Ok(Graph::join(
        domain,
        &format!("{CLIENT_NODE_PREFIX}{}", std::process::id()),
    )?)
}

pub fn swap(args: SwapArgs) -> Result<ExitCode> {
    let graph = join(&args.domain)?;
    let mut request = ControlRequest::new(RequestKind::Swap);
    request.controller = args.controller;
    request.transition = args.transition as u32;
    request.at_tick = args.at_tick.unwrap_or(0);
    // A shadow controller a few ticks behind (a loaded machine) is refused for now
    // (`Refusal::Retry`); so try again, for up to a second, before reporting the refusal.
    let start = std::time::Instant::now();
    let reply = loop {
        match call(&graph, services::CONTROL, request) {
            Err(e)
                if refusal(&e) == Some(Refusal::Retry)
                    && start.elapsed() < Duration::from_secs(1) =>
            {
                std::thread::sleep(Duration::from_millis(5));
            }
            other => break other?,
        }
    };
    if let Some(s) = reply.get("scheduled") {
        println!(
            "swap to {} scheduled at tick {} ({})",
            args.controller,
            s["tick"],
            s["transition"].as_str().unwrap_or("")
        );
        return Ok(ExitCode::SUCCESS);
    }
    let s = &reply["swapped"];
    println!(
        "swapped {} -> {} at tick {} ({})",
        s["from"].as_str().unwrap_or(""),
        s["to"].as_str().unwrap_or(""),
        s["tick"],
        s["transition"].as_str().unwrap_or("")
    );
    Ok(ExitCode::SUCCESS)
}

pub fn tune(args: TuneArgs) -> Result<ExitCode> {
    let graph = join(&args.domain)?;
    let request = ControlRequest::new(RequestKind::Tune)
        .with_text(&args.params.join(" "))
        .map_err(anyhow::Error::msg)?;
    let service = services::controller_control(&args.controller);
    let reply = call(&graph, &service, request).map_err(|e| {
        if matches!(e.downcast_ref::<CallError>(), Some(CallError::NoServer { .. })) {
            anyhow::anyhow!("controller {:?} is not running in domain {}; `balance status --domain {}` lists the running ones", args.controller.as_str(), args.domain, args.domain)
        } else {
            e
        }
    })?;
    for change in reply["changes"].as_array().cloned().unwrap_or_default() {
        println!(
            "{} {}: {} -> {}",
            args.controller,
            change["key"].as_str().unwrap_or(""),
            change["old"],
            change["new"]
        );
    }
    Ok(ExitCode::SUCCESS)
}

pub fn push(args: PushArgs) -> Result<ExitCode> {
    let graph = join(&args.domain)?;
    let mut request = ControlRequest::new(RequestKind::Push);
    request.value = args.impulse_ns;
    let reply = call(&graph, services::CONTROL, request)?;
    println!(
        "pushed {} N·s at tick {}",
        reply["pushed"]["impulse_ns"], reply["pushed"]["tick"]
    );
    Ok(ExitCode::SUCCESS)
}

pub fn reset(args: ResetArgs) -> Result<ExitCode> {
    let graph = join(&args.domain)?;
    let mut request = ControlRequest::new(RequestKind::Reset);
    request.value = args.pitch;
    let reply = call(&graph, services::CONTROL, request)?;
    println!(
        "reset to pitch {} rad at tick {}",
        reply["reset"]["pitch_rad"], reply["reset"]["tick"]
    );
    Ok(ExitCode::SUCCESS)
}

/// The plant's status with each live controller's algorithm and parameters merged in.
pub fn status_value(domain: &Domain) -> Result<Value> {
    let graph = join(domain)?;
    let mut status = call(
        &graph,
        services::CONTROL,
        ControlRequest::new(RequestKind::Status),
    )?;
    if let Some(controllers) = status["controllers"].as_array_mut() {
        controllers.retain(|c| c["alive"] == true);
        for c in controllers.iter_mut() {
            let Some(name) = c["name"].as_str().and_then(|n| ControllerName::new(n).ok()) else {
                continue;
            };
            match call(
                &graph,
                &services::controller_control(&name),
                ControlRequest::new(RequestKind::Params),
            ) {
                Ok(p) => {
                    c["algo"] = p["algo"].clone();
                    c["params"] = p["params"].clone();
                    c["cpus"] = p["cpus"].clone();
                    c["moves"] = p["moves"].clone();
                }
                Err(e) => {
                    c["algo"] = Value::Null;
                    c["params"] = Value::Null;
                    c["error"] = Value::String(e.to_string());
                }
            }
        }
    }
    Ok(status)
}

pub fn status(args: StatusArgs) -> Result<ExitCode> {
    let s = status_value(&args.domain)?;
    if args.json {
        println!("{s}");
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "domain {} · {} · {} Hz · tick {} ({:.2} s) · active {} · fallback {}",
        args.domain,
        s["mode"].as_str().unwrap_or(""),
        s["rate_hz"],
        s["ticks"],
        s["sim_time_s"].as_f64().unwrap_or(0.0),
        s["active_controller"]
            .as_str()
            .filter(|a| !a.is_empty())
            .unwrap_or("(none: zero torque)"),
        s["fallback_controller"].as_str().unwrap_or("(none)"),
    );
    println!(
        "pitch {:+.4} rad · x {:+.3} m · torque {:+.4} N·m · misses {} · rejected {} · watchdog {}{}",
        s["pitch_rad"].as_f64().unwrap_or(0.0),
        s["x_m"].as_f64().unwrap_or(0.0),
        s["applied_torque_nm"].as_f64().unwrap_or(0.0),
        s["deadline_misses"],
        s["rejected_commands"],
        s["watchdog_events"],
        if s["fell"] == true { " · FALLEN" } else { "" }
    );
    if let Some(w) = s["last_swap"].as_object() {
        println!(
            "last swap: {} -> {} at tick {} ({}, {}), torque step {} N·m",
            w["from"].as_str().unwrap_or(""),
            w["to"].as_str().unwrap_or(""),
            w["tick"],
            w["transition"].as_str().unwrap_or(""),
            w["reason"].as_str().unwrap_or(""),
            w["torque_step_nm"]
        );
    }
    for c in s["controllers"].as_array().cloned().unwrap_or_default() {
        let params: Vec<String> = c["params"]
            .as_object()
            .map(|p| {
                p.iter()
                    .map(|(k, v)| {
                        format!(
                            "{k}={}",
                            v.as_str()
                                .map(str::to_owned)
                                .unwrap_or_else(|| v.to_string())
                        )
                    })
                    .collect()
            })
            .unwrap_or_default();
        println!(
            "  {} {:<12} {:<9} pid {:<7} {}",
            if c["active"] == true { "*" } else { " " },
            c["name"].as_str().unwrap_or(""),
            c["algo"].as_str().unwrap_or("?"),
            c["pid"],
            params.join(" ")
        );
    }
    Ok(ExitCode::SUCCESS)
}
