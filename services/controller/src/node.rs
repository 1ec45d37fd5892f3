//! The controller process: receives every measurement, runs its algorithm, publishes a
//! command for every tick whether it is active or in shadow mode, and serves its own part of
//! the control plane (`balance/control/<name>`: tune, params) between two steps, so a tune
//! takes effect atomically at a tick boundary.
//!
//! A repeated measurement (the plant re-sends a state it is still waiting on) is answered
//! with the same command again without stepping the algorithm, so lost samples and late
//! joiners never change a deterministic run.

use balance_ipc::{signal, time, Graph, IpcError, Publisher, Server, Waiter, Wake};
use balance_types::config::{ParamValue, WaitConfig};
use balance_types::control::{ControlReply, ControlRequest, Refusal, RequestKind};
use balance_types::msg::flags;
use balance_types::{services, Command, ControllerName, Domain, Event, EventKind, Measurement};
use serde_json::json;

use crate::{Controller, Input};

/// How long a wait for a measurement lasts before the control plane is polled again.
const CONTROL_POLL_NANOS: u64 = 20_000_000;

/// How often a pacing shadow looks again when the measurement it expects is not there yet.
const PACE_STEP_NANOS: u64 = 50_000;

/// When a shadow controller of a realtime run looks for its next measurement.
///
/// Woken by sensor-noise for every measurement, each shadow would cost the loop's CPU a
/// cross-CPU wake-up every tick (with `run.loop_cpu` the shadows run elsewhere), and on a VM a
/// wake-up of another vCPU costs the waker 10–40 µs, right inside the tick. A shadow needs
/// only to keep up, so it looks at the time the next measurement should land: the plant's
/// ticks start at its clock's start plus `seq · tick` and the measurement follows by the
/// pipeline's delay, so the earliest `seen − sim_time` observed estimates both (it rises by a
/// thousandth of a tick per measurement, so that it follows a later start), and if the
/// measurement is not there yet it looks again every [`PACE_STEP_NANOS`]. A shadow that has
/// seen nothing for two ticks (the plant paused or gone) blocks on the wake-up again.
#[derive(Debug, Default)]
struct Pace {
    /// Earliest `seen − sim_time_nanos` [ns], if pacing.
    offset: Option<u64>,
    /// When the next measurement is expected [ns, monotonic clock].
    expected: u64,
    tick_nanos: u64,
}

impl Pace {
    /// When to look next, or `None` to block on the wake-up.
    fn next_look(&self, now: u64) -> Option<u64> {
        let pacing = self.offset.is_some() && now < self.expected + 2 * self.tick_nanos;
        pacing.then_some(self.expected)
    }

    /// Measurement `m` was taken at `now`; `pacing` if its controller is a realtime shadow.
    fn seen(&mut self, m: &Measurement, now: u64, pacing: bool) {
        if !pacing {
            self.offset = None;
            return;
        }
        let observed = now.saturating_sub(m.sim_time_nanos);
        let offset = match self.offset {
            Some(o) => (o + m.tick_nanos / 1000).min(observed),
            None => observed,
        };
        self.offset = Some(offset);
        self.tick_nanos = m.tick_nanos;
        self.expected = offset + m.sim_time_nanos + m.tick_nanos;
    }
}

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
    let mut pace = Pace::default();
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
        let now = time::now_nanos();
        let m = match pace.next_look(now) {
            // A shadow in a realtime run: look at the expected time, not when woken.
            Some(at) => {
                measurements.drain_wakeups();
                match measurements.try_recv()? {
                    Some(m) => m,
                    None => {
                        if signal::stop_requested() {
                            break;
                        }
                        time::sleep_until(at.max(now + PACE_STEP_NANOS), 0);
                        continue;
                    }
                }
            }
            None => {
                let until = now + CONTROL_POLL_NANOS;
                match waiter.wait(&measurements, until, || measurements.try_recv().transpose()) {
                    Wake::Ready(Ok(m)) => m,
                    Wake::Ready(Err(e)) => return Err(e.into()),
                    Wake::Timeout => continue,
                    Wake::Stop => break,
                }
            }
        };
        let active = m.active == name;
        // The plant waits for the active controller's command alone in realtime: a shadow's
        // is found when the plant next drains, and waking the plant for it would cost the
        // loop's CPU a cross-CPU wake-up every tick.
        let unannounced = !active && m.flags & flags::REALTIME != 0 && m.seq > 0;
        pace.seen(&m, time::now_nanos(), unannounced);
        let send = |c: Command| {
            if unannounced {
                commands.send_unannounced(c)
            } else {
                commands.send(c)
            }
        };
        if let Some(prev) = last {
            if prev.seq == m.seq {
                stats.repeats += 1;
                send(prev)?;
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
        send(command)?;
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

    fn measurement(seq: u64, tick: u64) -> Measurement {
        Measurement {
            seq,
            sim_time_nanos: seq * tick,
            tick_nanos: tick,
            pitch_rad: 0.0,
            pitch_rate_radps: 0.0,
            x_m: 0.0,
            v_mps: 0.0,
            applied_torque_nm: 0.0,
            active: ControllerName::new("lqr").unwrap(),
            flags: flags::REALTIME,
            _reserved: 0,
        }
    }

    #[test]
    fn a_realtime_shadow_looks_when_its_measurement_lands() {
        const TICK: u64 = 1_000_000;
        let start = 5_000_000_000;
        let lands = |k: u64| start + k * TICK + 30_000;
        let mut pace = Pace::default();
        assert_eq!(pace.next_look(start), None, "blocks until it has seen one");
        // Tick 1 seen when it landed; tick 2 seen 400 µs late (the shadow was busy).
        pace.seen(&measurement(1, TICK), lands(1), true);
        assert_eq!(pace.next_look(lands(1)), Some(lands(2)));
        pace.seen(&measurement(2, TICK), lands(2) + 400_000, true);
        // A late look does not make it look late from then on.
        assert_eq!(pace.next_look(lands(2)), Some(lands(3) + TICK / 1000));
        // Seen early on from then on (each look finds it there), the estimate rises by a
        // thousandth of a tick per tick until a look comes too early.
        for k in 3..10 {
            let at = pace.next_look(lands(k - 1) + 500_000).unwrap();
            assert!(at >= lands(k) && at <= lands(k) + 10_000, "tick {k}: {at}");
            pace.seen(&measurement(k, TICK), at, true);
        }
        // Nothing for two ticks: the plant paused or left; back to blocking.
        assert!(pace.next_look(lands(10) + TICK).is_some());
        assert_eq!(pace.next_look(lands(12) + 10_000), None);
        // Active (or lockstep): never paced.
        pace.seen(&measurement(13, TICK), lands(13), false);
        assert_eq!(pace.next_look(lands(13)), None);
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
