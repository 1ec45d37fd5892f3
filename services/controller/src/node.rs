//! The controller process: receives every measurement, runs its algorithm, publishes a
//! command for every tick whether it is active or in shadow mode, and serves its own part of
//! the control plane (`balance/control/<name>`: tune, params) between two steps, so a tune
//! takes effect atomically at a tick boundary.
//!
//! A repeated measurement (the plant re-sends a state it is still waiting on) is answered
//! with the same command again without stepping the algorithm, so lost samples and late
//! joiners never change a deterministic run.

use balance_ipc::{time, Graph, IpcError, Publisher, Server, Waiter, Wake};
use balance_types::config::{ParamValue, WaitConfig};
use balance_types::control::{ControlReply, ControlRequest, Refusal, RequestKind};
use balance_types::msg::flags;
use balance_types::{services, Command, ControllerName, Domain, Event, EventKind, Measurement};
use serde_json::json;

use crate::{Controller, Input};

/// How long a wait for a measurement lasts before the control plane is polled again.
const CONTROL_POLL_NANOS: u64 = 20_000_000;

/// A fault to inject, for robustness tests of the plant and the watchdog.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// After this many steps, every command's torque is NaN.
    NanAfter(u64),
    /// After this many steps, commands claim an absurd torque (1e9 N·m).
    GarbageAfter(u64),
    /// After this many steps, no more commands (the process stays alive, as if hung).
    StallAfter(u64),
}

impl std::str::FromStr for Fault {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let usage = "use nan-after=N, garbage-after=N or stall-after=N (N steps)";
        let (kind, n) = s
            .split_once('=')
            .ok_or_else(|| format!("fault {s:?} is not kind=N; {usage}"))?;
        let n: u64 = n
            .parse()
            .map_err(|_| format!("fault {s:?}: {n:?} is not a whole number; {usage}"))?;
        match kind {
            "nan-after" => Ok(Fault::NanAfter(n)),
            "garbage-after" => Ok(Fault::GarbageAfter(n)),
            "stall-after" => Ok(Fault::StallAfter(n)),
            _ => Err(format!("unknown fault {kind:?}; {usage}")),
        }
    }
}

/// Counters a controller reports when it exits.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ControllerStats {
    pub steps: u64,
    pub repeats: u64,
    pub rejected_measurements: u64,
    pub tunes: u64,
    pub refused_tunes: u64,
    /// Moves between the loop's CPU and the others (`run.loop_cpu`) on a swap in or out.
    pub moves: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

fn value_json(v: &ParamValue) -> serde_json::Value {
    match v {
        ParamValue::Number(n) => json!(n),
        ParamValue::Text(t) => json!(t),
    }
}

/// Applies every `key=value` of `text`, or none of them: on the first refusal the keys
/// already set are put back. Returns the changes as `(key, old, new)`.
pub fn tune(
    controller: &mut dyn Controller,
    text: &str,
) -> Result<Vec<(String, ParamValue, ParamValue)>, String> {
    let pairs: Vec<(&str, &str)> = text
        .split_whitespace()
        .map(|pair| match pair.split_once('=') {
            Some((k, v)) if !k.is_empty() && !v.is_empty() => Ok((k, v)),
            _ => Err(format!("{pair:?} is not key=value; write e.g. kp=60")),
        })
        .collect::<Result<_, _>>()?;
    if pairs.is_empty() {
        return Err("nothing to tune; give key=value pairs, e.g. kp=60".into());
    }
    let before = controller.params();
    let old_of = |key: &str| {
        before
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, v)| v.clone())
    };
    let mut done: Vec<(String, ParamValue, ParamValue)> = Vec::new();
    for (key, raw) in pairs {
        let value = ParamValue::parse(raw);
        if let Err(e) = controller.set(key, &value) {
            for (k, old, _) in done.iter().rev() {
                let _ = controller.set(k, old);
            }
            return Err(format!("{e}; nothing was changed"));
        }
        let old = old_of(key).unwrap_or(ParamValue::Text(String::new()));
        done.push((key.to_owned(), old, value));
    }
    Ok(done)
}

fn handle(
    request: &ControlRequest,
    name: ControllerName,
    controller: &mut dyn Controller,
    stats: &mut ControllerStats,
    events: &Publisher<Event>,
    last_seq: u64,
) -> ControlReply {
    match RequestKind::from_u32(request.kind) {
        Some(RequestKind::Params) => {
            let params: serde_json::Map<String, serde_json::Value> =
                controller.params().iter().map(|(k, v)| (k.to_string(), value_json(v))).collect();
            let cpus = time::allowed_cpus().unwrap_or_default();
            let reply = json!({ "name": name.as_str(), "algo": controller.algo(), "pid": std::process::id(), "cpus": cpus, "moves": stats.moves, "params": params });
            ControlReply::ok(&reply.to_string())
        }
        Some(RequestKind::Tune) => {
            let Some(text) = request.text() else {
                stats.refused_tunes += 1;
                return ControlReply::refused(Refusal::Invalid, "the tune request's text is not NUL-terminated UTF-8");
            };
            match tune(controller, text) {
                Ok(changes) => {
                    stats.tunes += 1;
                    let summary: Vec<String> = changes.iter().map(|(k, o, n)| format!("{k} {o} -> {n}")).collect();
                    let mut e = Event::new(EventKind::Tune, last_seq, 0, &format!("tune {name}: {}", summary.join(", ")));
                    e.controller = name;
                    let _ = events.send(e);
                    let changes: Vec<_> =
                        changes.iter().map(|(k, o, n)| json!({ "key": k, "old": value_json(o), "new": value_json(n) })).collect();
                    ControlReply::ok(&json!({ "controller": name.as_str(), "changes": changes }).to_string())
                }
                Err(e) => {
                    stats.refused_tunes += 1;
                    ControlReply::refused(Refusal::Invalid, &format!("controller {name}: {e}"))
                }
            }
        }
        Some(_) => ControlReply::refused(Refusal::WrongServer, &format!(
            "request kind {} is not served by a controller; it serves tune and params (swap, push, reset and status go to the plant)",
            request.kind
        )),
        None => ControlReply::refused(Refusal::Invalid, &format!(
            "unknown request kind {}; a controller serves tune and params",
            request.kind
        )),
    }
}

/// Runs `controller` as `name` in `domain` until the plant's final tick or a stop request.
pub fn run(
    domain: &Domain,
    name: ControllerName,
    mut controller: Box<dyn Controller>,
    wait: WaitConfig,
    fault: Option<Fault>,
    mut placement: Option<time::Placement>,
) -> Result<ControllerStats, NodeError> {
    let graph = Graph::join(domain, &format!("controller-{}", name.as_str()))?;
    let measurements = graph
        .subscriber::<Measurement>(services::MEASUREMENT, Some(services::MEASUREMENT_READY))?;
    let commands = graph.publisher::<Command>(services::COMMAND, services::COMMAND_READY)?;
    let events = graph.publisher::<Event>(services::EVENTS, services::EVENTS_READY)?;
    let control: Server<ControlRequest, ControlReply> =
        graph.server(&services::controller_control(&name))?;
    let waiter = Waiter::new(wait);
    let pid = std::process::id();
    let mut stats = ControllerStats::default();
    let mut last: Option<Command> = None;
    // In the loop now if the caller placed the process on the loop's CPUs.
    let mut in_loop = placement
        .as_ref()
        .is_some_and(|p| time::allowed_cpus().is_ok_and(|cpus| cpus == p.loop_cpus));
    loop {
        while let Ok(Some(pending)) = control.poll() {
            let seq = last.map(|c| c.seq).unwrap_or(0);
            let reply = handle(
                &pending.request,
                name,
                controller.as_mut(),
                &mut stats,
                &events,
                seq,
            );
            pending.reply(reply);
        }
        let until = time::now_nanos() + CONTROL_POLL_NANOS;
        let m = match waiter.wait(&measurements, until, || measurements.try_recv().transpose()) {
            Wake::Ready(Ok(m)) => m,
            Wake::Ready(Err(e)) => return Err(e.into()),
            Wake::Timeout => continue,
            Wake::Stop => break,
        };
        if let Some(prev) = last {
            if prev.seq == m.seq {
                stats.repeats += 1;
                commands.send(prev)?;
                continue;
            }
        }
        if m.validate().is_err() {
            stats.rejected_measurements += 1;
            continue;
        }
        if m.flags & flags::RESET != 0 {
            controller.reset();
        }
        let active = m.active == name;
        let input = Input {
            x_m: m.x_m,
            v_mps: m.v_mps,
            pitch_rad: m.pitch_rad,
            pitch_rate_radps: m.pitch_rate_radps,
            dt_secs: m.dt_secs(),
            applied_torque_nm: m.applied_torque_nm,
            active,
        };
        let mut torque_nm = controller.step(&input);
        stats.steps += 1;
        match fault {
            Some(Fault::NanAfter(n)) if stats.steps > n => torque_nm = f64::NAN,
            Some(Fault::GarbageAfter(n)) if stats.steps > n => torque_nm = 1e9,
            Some(Fault::StallAfter(n)) if stats.steps > n => {
                if m.flags & flags::FINAL != 0 {
                    break;
                }
                continue;
            }
            _ => {}
        }
        let command = Command {
            seq: m.seq,
            torque_nm,
            controller: name,
            pid,
            _reserved: 0,
        };
        commands.send(command)?;
        last = Some(command);
        // With `run.loop_cpu`, the active controller runs on the loop's CPU and a shadow
        // beside it: move once the command of the tick that changed the role is out.
        if let Some(p) = &placement {
            if active != in_loop {
                in_loop = active;
                if let Err(e) = p.place(active) {
                    balance_ipc::note!(
                        "controller {name}: cannot move to CPUs {:?} ({e}); staying where it is from now on",
                        if active { &p.loop_cpus } else { &p.other_cpus }
                    );
                    placement = None;
                } else {
                    stats.moves += 1;
                }
            }
        }
        if m.flags & flags::FINAL != 0 {
            break;
        }
    }
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use balance_types::Config;

    #[test]
    fn tune_is_all_or_nothing() {
        let config = Config::default_config();
        let entry = config.controllers.iter().find(|c| c.algo == "pid").unwrap();
        let mut pid = crate::build(entry, &config).unwrap();
        let before = pid.params();
        for bad in ["kp=60 kd=nan", "kp=60 nope=1", "kp", "", "kp=60 ki=-1"] {
            assert!(tune(pid.as_mut(), bad).is_err(), "{bad:?} accepted");
            assert_eq!(pid.params(), before, "{bad:?} changed something");
        }
        let changes = tune(pid.as_mut(), "kp=60 kd=0.2").unwrap();
        assert_eq!(
            changes[0],
            (
                "kp".into(),
                ParamValue::Number(50.0),
                ParamValue::Number(60.0)
            )
        );
        assert_eq!(changes[1].2, ParamValue::Number(0.2));
    }

    #[test]
    fn faults_parse() {
        assert_eq!("nan-after=10".parse::<Fault>(), Ok(Fault::NanAfter(10)));
        assert_eq!("stall-after=0".parse::<Fault>(), Ok(Fault::StallAfter(0)));
        for bad in ["nan-after", "nan-after=x", "boom=3"] {
            assert!(bad.parse::<Fault>().is_err(), "{bad}");
        }
    }
}
