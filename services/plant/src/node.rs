//! The plant process loop. One tick `k`:
//!
//! 1. answer control requests (swap, push, reset, status) — so every change happens at a
//!    tick boundary; apply the pushes due at `t_k`; publish state `k` (true state, the torque
//!    applied over the previous tick, the active controller, flags);
//! 2. wait for the active controller's command for `k` — lockstep: until it comes (re-sending
//!    the state every 50 ms in case a sample was lost, giving up after `command_timeout_ms`,
//!    and failing over at once if the controller's process is gone); realtime: until
//!    `deadline_fraction` of the tick has passed. Every other command received on the way
//!    updates the roster of live controllers;
//! 3. validate it (a garbage command is counted, never integrated, and makes the watchdog
//!    fail over), saturate it, blend it if a bumpless swap is under way — or count a
//!    deadline miss and look at the measurements: if tick `k`'s arrived, the controller is
//!    late: hold the last applied torque (`watchdog_ticks` in a row fail over); if not, the
//!    plant is starved of input and [`Starvation`] gives the safe command (hold, then ramp
//!    to zero torque), which is not the controller's fault and not the watchdog's business;
//! 4. integrate one tick; in realtime, sleep until the next tick's absolute start time.
//!
//! Tick 0 waits up to `startup_timeout_ms` in both modes, while the other processes start,
//! until every configured controller has answered it (past the timeout it starts with the
//! active controller alone, and says who is missing); the realtime clock starts then. In
//! lockstep every later tick also waits for the configured shadows (see `await_shadows`).
//! The last state of a run carries [`flags::FINAL`] so that every process downstream ends
//! cleanly.

use std::io::Write;
use std::path::PathBuf;

use balance_ipc::{signal, time, Graph, IpcError, Publisher, Server, Subscriber, Waiter, Wake};
use balance_types::config::{Mode, WaitStrategy};
use balance_types::control::{ControlReply, ControlRequest, Refusal, RequestKind, Transition};
use balance_types::model::ix;
use balance_types::msg::{flags, Invalid};
use balance_types::{
    services, Command, Config, ControllerName, Domain, Event, EventKind, Measurement, PlantState,
};
use serde_json::json;

use crate::authority::{Authority, SwapReason};
use crate::roster::{Recorded, Roster};
use crate::sim::Sim;
use crate::starvation::{Change, Starvation};
use crate::stats::{LatencyHistogram, PlantSummary};

/// Lockstep: how often the plant re-sends the state it is waiting on.
const RETRANSMIT_NANOS: u64 = 50_000_000;
/// Lockstep: after this long without the active command, check that its process lives.
const LIVENESS_CHECK_NANOS: u64 = 20_000_000;
/// At most one deadline-miss (or rejected-command) event per this much simulated time.
const EVENT_INTERVAL_NANOS: u64 = 100_000_000;

#[derive(Debug, Default, Clone)]
pub struct PlantOptions {
    /// Write every tick's true state as CSV here at the end of the run.
    pub trajectory: Option<PathBuf>,
    /// Write the summary JSON here (it is always printed on stdout too).
    pub summary: Option<PathBuf>,
    /// Print a status line on stderr about once a second.
    pub progress: bool,
}

#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(
        "no command from the active controller {controller:?} within {timeout_ms} ms of start; \
         is it running in domain {domain}? start it with `balance controller --name {controller} --domain {domain}`"
    )]
    NoController {
        controller: String,
        timeout_ms: u32,
        domain: String,
    },
    #[error("cannot write {path}: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
}

/// One row of the recorded trajectory.
#[derive(Debug, Clone, Copy)]
struct Row {
    seq: u64,
    sim_time_s: f64,
    state: [f64; 4],
    applied_torque_nm: f64,
}

/// The plant's ports.
struct Ports {
    states: Publisher<PlantState>,
    commands: Subscriber<Command>,
    events: Publisher<Event>,
    control: Server<ControlRequest, ControlReply>,
    /// The newest measurement only: looked at when a command is late, to tell a late
    /// controller from a starved loop.
    measurements: Subscriber<Measurement>,
}

/// Counters of a run.
#[derive(Debug, Default, Clone, Copy)]
struct Counters {
    misses: u64,
    rejected: u64,
    saturated: u64,
    roster_full: u64,
    requests: u64,
    refused_requests: u64,
    impostors: u64,
    /// Lockstep: ticks a shadow controller did not answer within `command_timeout_ms`.
    shadow_timeouts: u64,
}

/// Everything the loop decides with, apart from the ports.
struct Plant<'c> {
    config: &'c Config,
    mode: Mode,
    tick_nanos: u64,
    reject_above_nm: f64,
    sim: Sim,
    authority: Authority,
    starvation: Starvation,
    /// The tick of the last measurement the watcher saw (the newest published, not the
    /// largest ever seen, so one forged far-future sample cannot hide starvation for good).
    measured_seq: u64,
    roster: Roster,
    counters: Counters,
    /// Torque applied over the previous tick [N·m].
    applied_nm: f64,
    pending_flags: u32,
    last_miss_event: Option<u64>,
    last_reject_event: Option<u64>,
    fall_reported: bool,
    /// Swaps waiting for their tick (the config's `plant.swaps` and live `--at-tick`
    /// requests), in tick order.
    scheduled_swaps: Vec<(ControllerName, Transition, u64)>,
    /// Lockstep: shadows that let `command_timeout_ms` pass on a tick, not waited for until
    /// they catch up (a hung shadow costs one timeout, not one per tick).
    lagging: Vec<ControllerName>,
}

impl<'c> Plant<'c> {
    fn sim_nanos(&self, k: u64) -> u64 {
        k * self.tick_nanos
    }

    fn emit(
        &self,
        ports: &Ports,
        kind: EventKind,
        k: u64,
        text: &str,
        fill: impl FnOnce(&mut Event),
    ) {
        let mut e = Event::new(kind, k, self.sim_nanos(k), text);
        fill(&mut e);
        // Events are a report, not the loop: a failed send must not stop the plant.
        let _ = ports.events.send(e);
    }

    /// Receives every waiting command; returns the active controller's command for `k`.
    fn drain_commands(&mut self, ports: &Ports, k: u64) -> Option<Result<f64, Invalid>> {
        let active = self.authority.active();
        loop {
            let c = match ports.commands.try_recv() {
                Ok(Some(c)) => c,
                Ok(None) | Err(_) => return None,
            };
            // A command for a tick not yet published is garbage (or a forgery), whatever its
            // torque; one from the past is merely late and only updates the roster.
            let checked = match c.validate(self.reject_above_nm) {
                Ok(()) if c.seq > k => Err(Invalid::OutOfRange),
                other => other,
            };
            if let Err(why) = checked {
                self.counters.rejected += 1;
                let due = self
                    .last_reject_event
                    .is_none_or(|t| self.sim_nanos(k) >= t + EVENT_INTERVAL_NANOS);
                if due {
                    self.last_reject_event = Some(self.sim_nanos(k));
                    let text = format!(
                        "rejected a command from {} for tick {}: {why}",
                        c.controller, c.seq
                    );
                    self.emit(ports, EventKind::Rejected, k, &text, |e| {
                        e.controller = c.controller
                    });
                }
                // Garbage under the name of a controller whose live process is another is an
                // impostor's: it must not make the watchdog drop the genuine controller.
                let holder = self.roster.get(&c.controller).map(|e| e.pid);
                if holder.is_some_and(|pid| pid != c.pid && process_exists(pid)) {
                    self.counters.impostors += 1;
                    continue;
                }
                if c.controller == active && c.controller.is_valid() {
                    return Some(Err(why));
                }
                continue;
            }
            match self.roster.record(&c, time::now_nanos(), process_exists) {
                Recorded::Joined => {
                    let text = format!("controller {} (pid {}) joined", c.controller, c.pid);
                    self.emit(ports, EventKind::Joined, k, &text, |e| {
                        e.controller = c.controller
                    });
                }
                Recorded::Full => self.counters.roster_full += 1,
                Recorded::Impostor => {
                    self.counters.rejected += 1;
                    self.counters.impostors += 1;
                    continue;
                }
                Recorded::Known => {}
            }
            if c.seq == k && c.controller == active {
                return Some(Ok(c.torque_nm));
            }
        }
    }

    /// Whether tick `k`'s measurement has been published (the watcher holds the newest).
    fn measured(&mut self, ports: &Ports, k: u64) -> bool {
        while let Ok(Some(m)) = ports.measurements.try_recv() {
            self.measured_seq = m.seq;
        }
        self.measured_seq >= k
    }

    /// Reports the start and the end of a starvation, on stderr and as an event.
    fn report_starvation(&self, ports: &Ports, k: u64, change: Change) {
        let plant = &self.config.plant;
        let (kind, text, value) = match change {
            Change::None
            | Change::Ended {
                starved_ticks: 0, ..
            } => return,
            Change::Began { since, held_nm } => (
                EventKind::Starved,
                format!(
                    "starved: no measurement since tick {since}; held {held_nm:+.4} N·m for {} ms, now ramping it to zero over {} ms",
                    plant.starvation_hold_ms, plant.starvation_ramp_ms
                ),
                held_nm,
            ),
            Change::Ended {
                unmeasured_ticks,
                starved_ticks,
            } => {
                let ms = unmeasured_ticks as f64 * self.tick_nanos as f64 * 1e-6;
                (
                    EventKind::Fed,
                    format!(
                        "fed again at tick {k}: measurements resumed after {ms:.1} ms ({starved_ticks} ticks under the safe command)"
                    ),
                    ms,
                )
            }
        };
        balance_ipc::note!("plant: {text}");
        let active = self.authority.active();
        self.emit(ports, kind, k, &text, |e| {
            e.value = value;
            e.controller = active;
        });
    }

    /// Switches to the fallback (or keeps a late but live controller, or zero torque) and
    /// reports it. `active_usable` is false when the active controller is dead or sent
    /// garbage.
    fn fail_over(&mut self, ports: &Ports, k: u64, why: &str, active_usable: bool) {
        let from = self.authority.active();
        let fallback_alive = self.authority.fallback().is_some_and(|f| {
            self.roster.alive(&f) && self.roster.get(&f).is_some_and(|e| process_exists(e.pid))
        });
        let from_last = self.roster.get(&from).map(|e| e.last_seq);
        let to = self.authority.fail_over(k, fallback_alive, active_usable);
        if to != from {
            self.authority.note_swap(from_last, None);
        }
        let text = if to == from {
            format!("watchdog: {from} {why}; no live fallback, keeping it")
        } else {
            format!("watchdog: {from} {why}; now {to}")
        };
        self.emit(ports, EventKind::Watchdog, k, &text, |e| {
            e.controller = to;
            e.previous = from;
        });
    }

    /// Answers one control request at the boundary before tick `k`.
    fn handle(
        &mut self,
        request: &ControlRequest,
        k: u64,
    ) -> (ControlReply, Option<(EventKind, String, f64)>) {
        let Some(kind) = RequestKind::from_u32(request.kind) else {
            return (
                ControlReply::refused(
                    Refusal::Invalid,
                    &format!(
                        "unknown request kind {}; this plant serves status, swap, push and reset",
                        request.kind
                    ),
                ),
                None,
            );
        };
        match kind {
            RequestKind::Status => (ControlReply::ok(&self.status_json(k).to_string()), None),
            RequestKind::Swap => {
                let to = request.controller;
                let Some(transition) = Transition::from_u32(request.transition) else {
                    return (
                        ControlReply::refused(
                            Refusal::Invalid,
                            &format!(
                                "unknown transition {}; use bumpless or hard",
                                request.transition
                            ),
                        ),
                        None,
                    );
                };
                if request.at_tick > k {
                    if !to.is_valid() {
                        return (
                            ControlReply::refused(
                                Refusal::Invalid,
                                "the controller name of the request is not a valid name",
                            ),
                            None,
                        );
                    }
                    self.schedule_swap(to, transition, request.at_tick);
                    let reply = json!({ "scheduled": { "to": to.as_str(), "tick": request.at_tick, "transition": transition.name() } });
                    return (ControlReply::ok(&reply.to_string()), None);
                }
                match self.try_swap(to, transition, k) {
                    Ok(from) => {
                        let text =
                            format!("swap {from} -> {to} ({}) at tick {k}", transition.name());
                        let reply = json!({ "swapped": { "from": from.as_str(), "to": to.as_str(), "tick": k, "transition": transition.name() } });
                        (
                            ControlReply::ok(&reply.to_string()),
                            Some((EventKind::Swap, text, 0.0)),
                        )
                    }
                    Err((reason, why)) => (ControlReply::refused(reason, &why), None),
                }
            }
            RequestKind::Push => {
                let impulse = request.value;
                if !(impulse.is_finite() && impulse.abs() <= 10.0) {
                    return (ControlReply::refused(Refusal::Invalid, &format!("impulse {impulse} N·s is out of range; give a finite value within ±10 N·s (0.05 is a firm push)")), None);
                }
                self.sim.push(impulse);
                self.pending_flags |= flags::PUSHED;
                let reply = json!({ "pushed": { "impulse_ns": impulse, "tick": k } });
                (
                    ControlReply::ok(&reply.to_string()),
                    Some((
                        EventKind::Push,
                        format!("push {impulse} N·s at tick {k}"),
                        impulse,
                    )),
                )
            }
            RequestKind::Reset => {
                let pitch = request.value;
                if !(pitch.is_finite() && pitch.abs() < std::f64::consts::FRAC_PI_2) {
                    return (
                        ControlReply::refused(
                            Refusal::Invalid,
                            &format!(
                            "pitch {pitch} rad is out of range; give a value within (-pi/2, pi/2)"
                        ),
                        ),
                        None,
                    );
                }
                self.sim.reset(pitch);
                self.applied_nm = 0.0;
                self.fall_reported = false;
                self.pending_flags |= flags::RESET;
                let reply = json!({ "reset": { "pitch_rad": pitch, "tick": k } });
                (
                    ControlReply::ok(&reply.to_string()),
                    Some((
                        EventKind::Reset,
                        format!("reset to pitch {pitch} rad at tick {k}"),
                        pitch,
                    )),
                )
            }
            RequestKind::Tune | RequestKind::Params => (
                ControlReply::refused(
                    Refusal::WrongServer,
                    "tune and params go to a controller (balance/control/<name>), not to the plant",
                ),
                None,
            ),
        }
    }

    /// Swaps to `to` at the boundary before tick `k` if it can take over; returns the
    /// previous controller, or why not (nothing changed then).
    fn try_swap(
        &mut self,
        to: ControllerName,
        transition: Transition,
        k: u64,
    ) -> Result<ControllerName, (Refusal, String)> {
        let running = self.running_names();
        if !to.is_valid() || !self.roster.alive(&to) {
            return Err((
                Refusal::NotRunning,
                format!(
                    "controller {:?} is not running; running: {running}",
                    to.as_str()
                ),
            ));
        }
        if to == self.authority.active() {
            return Err((
                Refusal::AlreadyDone,
                format!("controller {to} is already active"),
            ));
        }
        // It must have answered one of the last two ticks: a shadow controller's command for
        // the tick just ended may still be on its way.
        let last = self.roster.get(&to).map(|e| e.last_seq).unwrap_or(0);
        if k > 1 && last + 2 < k {
            return Err((
                Refusal::Retry,
                format!(
                    "controller {to} has not produced a command for tick {} (its last is for tick {last}); try again",
                    k - 1
                ),
            ));
        }
        let from = self.authority.active();
        let from_last = self.roster.get(&from).map(|e| e.last_seq);
        self.authority.swap(to, transition, k, SwapReason::Request);
        self.authority.note_swap(from_last, None);
        Ok(from)
    }

    /// Queues a swap for tick `at`, after the ones already due at or before it.
    fn schedule_swap(&mut self, to: ControllerName, transition: Transition, at: u64) {
        let i = self.scheduled_swaps.partition_point(|(_, _, t)| *t <= at);
        self.scheduled_swaps.insert(i, (to, transition, at));
    }

    /// Lockstep: the roster entries of the configured shadows, not lagging, that have not
    /// yet answered tick `k` (shadows that never joined are not waited for).
    fn behind(&self, k: u64) -> impl Iterator<Item = &crate::roster::Entry> {
        let active = self.authority.active();
        self.config
            .controllers
            .iter()
            .filter(move |c| c.name != active && !self.lagging.contains(&c.name))
            .filter_map(|c| self.roster.get(&c.name))
            .filter(move |e| e.last_seq < k)
    }

    /// Lockstep: the shadows behind tick `k` whose process lives (probes each one).
    fn shadows_behind(&self, k: u64) -> Vec<ControllerName> {
        self.behind(k)
            .filter(|e| process_exists(e.pid))
            .map(|e| e.name)
            .collect()
    }

    /// Lockstep: after the active command of tick `k`, waits (until `deadline`) for every
    /// configured shadow to answer `k` too, so that shadows see the run tick for tick and
    /// a swap or a fail-over to one of them happens in the same state on every run.
    fn await_shadows(
        &mut self,
        ports: &Ports,
        waiter: &Waiter,
        state: PlantState,
        deadline: u64,
    ) -> Result<(), IpcError> {
        let k = state.seq;
        // A lagging shadow that has caught up is waited for again.
        if !self.lagging.is_empty() {
            let roster = &self.roster;
            self.lagging
                .retain(|n| roster.get(n).is_some_and(|e| e.last_seq + 1 < k));
        }
        let now = time::now_nanos();
        let mut liveness_at = now + LIVENESS_CHECK_NANOS;
        // A restarted shadow subscribed after state k was sent: it sees k only when re-sent.
        let mut retransmit_at = now + RETRANSMIT_NANOS;
        loop {
            let poll = || {
                while self.drain_commands(ports, k).is_some() {}
                self.shadows_caught_up(k).then_some(())
            };
            let until = deadline.min(liveness_at).min(retransmit_at);
            match waiter.wait(&ports.commands, until, poll) {
                Wake::Ready(()) | Wake::Stop => return Ok(()),
                Wake::Timeout => {
                    let now = time::now_nanos();
                    // `shadows_behind` probes the processes: a killed shadow is not waited for.
                    let behind = self.shadows_behind(k);
                    if behind.is_empty() {
                        return Ok(());
                    }
                    if now >= deadline {
                        self.counters.shadow_timeouts += behind.len() as u64;
                        let names: Vec<&str> = behind.iter().map(|n| n.as_str()).collect();
                        let text = format!(
                            "lockstep: {} did not answer tick {k} within command_timeout_ms = {}; going on without waiting for it until it catches up",
                            names.join(", "),
                            self.config.plant.command_timeout_ms
                        );
                        balance_ipc::note!("plant: {text}");
                        self.emit(ports, EventKind::DeadlineMiss, k, &text, |e| {
                            e.controller = behind[0]
                        });
                        self.lagging.extend(behind);
                        return Ok(());
                    }
                    if now >= liveness_at {
                        liveness_at = now + LIVENESS_CHECK_NANOS;
                    }
                    if now >= retransmit_at {
                        ports.states.send(state)?;
                        retransmit_at = now + RETRANSMIT_NANOS;
                    }
                }
            }
        }
    }

    /// Whether no configured, non-lagging shadow is behind tick `k` (without probing
    /// processes: the cheap check the wait polls with).
    fn shadows_caught_up(&self, k: u64) -> bool {
        self.behind(k).next().is_none()
    }

    /// Whether every configured controller is in the roster (allocation-free, for polling).
    fn all_configured_joined(&self) -> bool {
        self.config
            .controllers
            .iter()
            .all(|c| self.roster.alive(&c.name))
    }

    /// The configured controllers not (or no longer) in the roster.
    fn missing_controllers(&self) -> Vec<ControllerName> {
        self.config
            .controllers
            .iter()
            .map(|c| c.name)
            .filter(|n| !self.roster.alive(n))
            .collect()
    }

    fn running_names(&self) -> String {
        let names: Vec<String> = self
            .roster
            .entries()
            .into_iter()
            .filter(|e| self.roster.alive(&e.name))
            .map(|e| e.name.to_string())
            .collect();
        if names.is_empty() {
            "none".into()
        } else {
            names.join(", ")
        }
    }

    fn status_json(&self, k: u64) -> serde_json::Value {
        let s = self.sim.state();
        let controllers: Vec<_> = self
            .roster
            .entries()
            .into_iter()
            .map(|e| {
                json!({
                    "name": e.name.as_str(),
                    "pid": e.pid,
                    "alive": self.roster.alive(&e.name),
                    "active": e.name == self.authority.active(),
                    "last_tick": e.last_seq,
                    "last_torque_nm": e.last_torque_nm,
                })
            })
            .collect();
        let last_swap = self.authority.last_swap().map(|s| {
            json!({
                "tick": s.tick, "from": s.from.as_str(), "to": s.to.as_str(), "transition": s.transition,
                "reason": s.reason, "torque_step_nm": s.torque_step_nm,
                "latency_us": s.latency_us, "from_last_tick": s.from_last_tick,
            })
        });
        json!({
            "ticks": k,
            "sim_time_s": k as f64 * self.tick_nanos as f64 * 1e-9,
            "mode": self.mode.to_string(),
            "rate_hz": self.config.run.rate_hz,
            "active_controller": self.authority.active().as_str(),
            "fallback_controller": self.authority.fallback().map(|f| f.as_str().to_owned()),
            "deadline_misses": self.counters.misses,
            "rejected_commands": self.counters.rejected,
            "impostor_commands": self.counters.impostors,
            "starvation": self.starvation.stats(),
            "roster_full_commands": self.counters.roster_full,
            "shadow_timeouts": self.counters.shadow_timeouts,
            "saturated_ticks": self.counters.saturated,
            "watchdog_events": self.authority.watchdog_events(),
            "last_swap": last_swap,
            "fell": self.sim.fallen_at_tick().is_some(),
            "pitch_rad": s[ix::PITCH],
            "x_m": s[ix::X],
            "applied_torque_nm": self.applied_nm,
            "plant": { "pid": std::process::id() },
            "controllers": controllers,
        })
    }
}

/// Whether the process `pid` still exists (signal 0 probes without delivering anything).
fn process_exists(pid: u32) -> bool {
    // SAFETY: kill with signal 0 only checks permissions and existence.
    pid != 0 && unsafe { libc::kill(pid as libc::pid_t, 0) } == 0
}

/// Runs the plant until the configured duration ends or a stop request arrives.
pub fn run(
    config: &Config,
    domain: &Domain,
    opts: &PlantOptions,
) -> Result<PlantSummary, PlantError> {
    let graph = Graph::join(domain, "plant")?;
    let ports = Ports {
        states: graph.publisher::<PlantState>(services::STATE, services::STATE_READY)?,
        commands: graph.subscriber::<Command>(services::COMMAND, Some(services::COMMAND_READY))?,
        events: graph.publisher::<Event>(services::EVENTS, services::EVENTS_READY)?,
        control: graph.server::<ControlRequest, ControlReply>(services::CONTROL)?,
        measurements: graph.watcher::<Measurement>(services::MEASUREMENT)?,
    };
    let wait = config.plant_wait();
    let waiter = Waiter::new(wait);
    time::set_low_timer_slack();

    let mode = config.run.mode;
    let tick_nanos = config.tick_nanos();
    let tick_secs = tick_nanos as f64 * 1e-9;
    let total_ticks = config.total_ticks();
    let deadline_nanos = (config.plant.deadline_fraction * tick_nanos as f64) as u64;
    let pacing_spin_nanos = match wait.strategy {
        WaitStrategy::Event => 0,
        WaitStrategy::Hybrid => (wait.spin_us as u64 * 1_000).min(tick_nanos / 2),
        WaitStrategy::Spin => tick_nanos,
    };
    let ticks_of = |ms: f64| (ms * 1e6 / tick_nanos as f64).round() as u64;
    let mut plant = Plant {
        config,
        mode,
        tick_nanos,
        reject_above_nm: config.plant.max_torque_nm * config.plant.reject_torque_factor,
        sim: Sim::new(config),
        authority: Authority::new(
            config.plant.active_controller,
            config.plant.fallback_controller,
            config.plant.watchdog_ticks,
            ticks_of(config.plant.transition_ms),
        ),
        starvation: Starvation::new(
            ticks_of(config.plant.starvation_hold_ms),
            ticks_of(config.plant.starvation_ramp_ms),
        ),
        measured_seq: 0,
        roster: Roster::new((config.plant.liveness_ms * 1e6) as u64),
        counters: Counters::default(),
        applied_nm: 0.0,
        pending_flags: 0,
        last_miss_event: None,
        last_reject_event: None,
        fall_reported: false,
        scheduled_swaps: Vec::new(),
        lagging: Vec::new(),
    };
    for swap in &config.plant.swaps {
        let at = (swap.at_s * config.run.rate_hz).round() as u64;
        plant.schedule_swap(swap.to, swap.transition, at);
    }

    let mut trajectory: Vec<Row> = match (&opts.trajectory, total_ticks) {
        (Some(_), Some(n)) => Vec::with_capacity(n as usize + 1),
        _ => Vec::new(),
    };
    let mut latency = LatencyHistogram::default();
    let (mut max_abs_pitch, mut sum_sq_pitch) = (0.0f64, 0.0f64);
    let wall_start = time::now_nanos();
    let cpu_start = time::process_cpu_nanos();
    let mut clock_start = wall_start;
    let mut last_report = wall_start;
    let mut k: u64 = 0;

    loop {
        while let Ok(Some(pending)) = ports.control.poll() {
            // Take in the commands still queued, so the roster is current for this request.
            let _ = plant.drain_commands(&ports, k);
            plant.counters.requests += 1;
            let (reply, event) = plant.handle(&pending.request, k);
            if !reply.is_ok() {
                plant.counters.refused_requests += 1;
            }
            pending.reply(reply);
            if let Some((kind, text, value)) = event {
                let (to, from) = (
                    plant.authority.active(),
                    plant.authority.last_swap().map(|s| s.from),
                );
                plant.emit(&ports, kind, k, &text, |e| {
                    e.value = value;
                    if kind == EventKind::Swap {
                        e.controller = to;
                        e.previous = from.unwrap_or(ControllerName::NONE);
                    }
                });
            }
        }
        while plant
            .scheduled_swaps
            .first()
            .is_some_and(|(_, _, at)| *at <= k)
        {
            let (to, transition, at) = plant.scheduled_swaps.remove(0);
            let _ = plant.drain_commands(&ports, k);
            match plant.try_swap(to, transition, k) {
                Ok(from) => {
                    let text = format!(
                        "swap {from} -> {to} ({}) at tick {k}, scheduled for tick {at}",
                        transition.name()
                    );
                    plant.emit(&ports, EventKind::Swap, k, &text, |e| {
                        e.controller = to;
                        e.previous = from;
                    });
                }
                Err((_, why)) => {
                    let text = format!("scheduled swap to {to} at tick {at} refused: {why}");
                    plant.emit(&ports, EventKind::Swap, k, &text, |e| e.controller = to);
                }
            }
        }
        plant.roster.expire(time::now_nanos(), process_exists, |e| {
            let text = format!(
                "controller {} (pid {}) left: nothing since tick {}",
                e.name, e.pid, e.last_seq
            );
            let _ = ports
                .events
                .send(Event::new(EventKind::Left, k, k * tick_nanos, &text));
        });

        let stopping = signal::stop_requested();
        let last = stopping || total_ticks == Some(k);
        let t_secs = k as f64 * tick_secs;
        let mut tick_flags = std::mem::take(&mut plant.pending_flags);
        if last {
            tick_flags |= flags::FINAL;
        }
        if mode == Mode::Realtime {
            tick_flags |= flags::REALTIME;
        }
        let scheduled_ns = if last {
            0.0
        } else {
            plant.sim.apply_due_pushes(t_secs)
        };
        if scheduled_ns != 0.0 {
            tick_flags |= flags::PUSHED;
            // Reported like a push asked for on the control plane, so that an observer (the
            // logger's push arrow) sees both with their impulse.
            plant.emit(
                &ports,
                EventKind::Push,
                k,
                &format!("push {scheduled_ns} N·s at tick {k} (scheduled)"),
                |e| e.value = scheduled_ns,
            );
        }
        if plant.sim.fallen_at_tick().is_some() {
            tick_flags |= flags::FALLEN;
            if !plant.fall_reported {
                plant.fall_reported = true;
                plant.emit(
                    &ports,
                    EventKind::Fall,
                    k,
                    &format!("the robot fell at t = {t_secs:.3} s"),
                    |_| {},
                );
            }
        }
        let s = *plant.sim.state();
        let active = plant.authority.active();
        let state = PlantState {
            seq: k,
            sim_time_nanos: k * tick_nanos,
            tick_nanos,
            x_m: s[ix::X],
            v_mps: s[ix::V],
            pitch_rad: s[ix::PITCH],
            pitch_rate_radps: s[ix::PITCH_RATE],
            applied_torque_nm: plant.applied_nm,
            active,
            flags: tick_flags,
            _reserved: 0,
        };
        if opts.trajectory.is_some() {
            trajectory.push(Row {
                seq: k,
                sim_time_s: t_secs,
                state: s,
                applied_torque_nm: plant.applied_nm,
            });
        }
        max_abs_pitch = max_abs_pitch.max(s[ix::PITCH].abs());
        sum_sq_pitch += s[ix::PITCH] * s[ix::PITCH];
        ports.states.send(state)?;
        let published = time::now_nanos();
        if last {
            break;
        }

        // With no active controller there is nothing to wait for: zero torque.
        let command = if active.is_none() {
            Some(Ok(0.0))
        } else {
            let deadline = if k == 0 {
                published + config.plant.startup_timeout_ms as u64 * 1_000_000
            } else {
                match mode {
                    Mode::Lockstep => {
                        published + config.plant.command_timeout_ms as u64 * 1_000_000
                    }
                    Mode::Realtime => clock_start + k * tick_nanos + deadline_nanos,
                }
            };
            let mut command = None;
            // Tick 0: the active controller's answer, held until every configured controller
            // has answered too, so that the run (and, in lockstep, every shadow's and the
            // fallback's view of it) starts with the whole graph up.
            let mut first = None;
            let mut retransmit_at = published + RETRANSMIT_NANOS;
            let mut liveness_at = published + LIVENESS_CHECK_NANOS;
            loop {
                let until = if mode == Mode::Lockstep || k == 0 {
                    deadline.min(retransmit_at).min(liveness_at)
                } else {
                    deadline
                };
                let poll = || {
                    let c = plant.drain_commands(&ports, k);
                    if k > 0 {
                        return c;
                    }
                    first = first.take().or(c);
                    if first.is_some() && plant.all_configured_joined() {
                        first.take()
                    } else {
                        None
                    }
                };
                match waiter.wait(&ports.commands, until, poll) {
                    Wake::Ready(c) => {
                        command = Some(c);
                        break;
                    }
                    Wake::Stop => break,
                    Wake::Timeout => {
                        let now = time::now_nanos();
                        if now >= deadline {
                            if let Some(c) = first.take() {
                                let missing = plant.missing_controllers();
                                let text = format!(
                                    "starting without {}: no answer within startup_timeout_ms = {}",
                                    missing
                                        .iter()
                                        .map(|n| n.as_str())
                                        .collect::<Vec<_>>()
                                        .join(", "),
                                    config.plant.startup_timeout_ms
                                );
                                balance_ipc::note!("plant: {text}");
                                plant.emit(&ports, EventKind::Left, k, &text, |_| {});
                                command = Some(c);
                            }
                            break;
                        }
                        if now >= liveness_at {
                            liveness_at = now + LIVENESS_CHECK_NANOS;
                            let pid = plant.roster.get(&active).map(|e| e.pid).unwrap_or(0);
                            if k > 0 && pid != 0 && !process_exists(pid) {
                                command = Some(Err(Invalid::OutOfRange));
                                plant.fail_over(
                                    &ports,
                                    k,
                                    &format!("process {pid} is gone"),
                                    false,
                                );
                                break;
                            }
                        }
                        if now >= retransmit_at {
                            ports.states.send(state)?;
                            retransmit_at = now + RETRANSMIT_NANOS;
                        }
                    }
                }
            }
            command
        };
        let received = time::now_nanos();
        if mode == Mode::Lockstep && command.is_some() {
            let deadline = received + config.plant.command_timeout_ms as u64 * 1_000_000;
            plant.await_shadows(&ports, &waiter, state, deadline)?;
        }
        if matches!(command, Some(Ok(_))) && !active.is_none() {
            // The active controller answered tick k, so its measurement came.
            let change = plant.starvation.on_measured(k);
            plant.report_starvation(&ports, k, change);
        }
        let torque_nm = match command {
            Some(Ok(requested)) => {
                if !active.is_none() {
                    latency.record(received - published);
                    if plant.authority.last_swap().is_some_and(|s| s.tick == k) {
                        plant
                            .authority
                            .note_swap(None, Some((received - published) as f64 / 1e3));
                    }
                }
                let t = plant.sim.saturate(requested);
                if t != requested {
                    plant.counters.saturated += 1;
                }
                plant.authority.on_command(k, t, plant.applied_nm)
            }
            Some(Err(why)) => {
                // Garbage from the active controller: never integrated; hold, and fail over
                // (unless the liveness check above already did).
                if plant.authority.active() == active {
                    plant.fail_over(
                        &ports,
                        k,
                        &format!("sent an invalid command ({why})"),
                        false,
                    );
                }
                plant.applied_nm
            }
            None if k == 0 && !signal::stop_requested() => {
                return Err(PlantError::NoController {
                    controller: active.as_str().into(),
                    timeout_ms: config.plant.startup_timeout_ms,
                    domain: domain.as_str().into(),
                });
            }
            None if signal::stop_requested() => plant.applied_nm,
            None => {
                plant.counters.misses += 1;
                let now_sim = plant.sim_nanos(k);
                if plant
                    .last_miss_event
                    .is_none_or(|t| now_sim >= t + EVENT_INTERVAL_NANOS)
                {
                    plant.last_miss_event = Some(now_sim);
                    let text = format!(
                        "{active} missed the deadline of tick {k} ({} misses so far)",
                        plant.counters.misses
                    );
                    let misses = plant.counters.misses as f64;
                    plant.emit(&ports, EventKind::DeadlineMiss, k, &text, |e| {
                        e.controller = active;
                        e.value = misses;
                    });
                }
                // A miss costs a liveness probe (one system call) and a look at the
                // newest measurement; a dead controller is replaced at once rather than
                // after `watchdog_ticks` misses.
                let pid = plant.roster.get(&active).map(|e| e.pid).unwrap_or(0);
                let alive = pid == 0 || process_exists(pid);
                let measured = plant.measured(&ports, k);
                if !alive {
                    plant.fail_over(&ports, k, &format!("process {pid} is gone"), false);
                } else if measured && plant.authority.on_miss() {
                    let why = format!("missed {} deadlines in a row", config.plant.watchdog_ticks);
                    plant.fail_over(&ports, k, &why, true);
                }
                if measured {
                    let change = plant.starvation.on_measured(k);
                    plant.report_starvation(&ports, k, change);
                    plant.applied_nm
                } else {
                    let (torque, change) = plant.starvation.on_unmeasured(k, plant.applied_nm);
                    plant.report_starvation(&ports, k, change);
                    torque
                }
            }
        };
        plant.applied_nm = plant.sim.step(k, torque_nm);
        if k == 0 {
            clock_start = received;
        }
        k += 1;
        if mode == Mode::Realtime {
            time::sleep_until(clock_start + k * tick_nanos, pacing_spin_nanos);
        }
        if opts.progress && received - last_report >= 1_000_000_000 {
            last_report = received;
            balance_ipc::note!(
                "plant: t = {:.1} s, tick {k}, pitch = {:+.4} rad, active {}, misses = {}, rejected = {}",
                k as f64 * tick_secs,
                plant.sim.state()[ix::PITCH],
                plant.authority.active(),
                plant.counters.misses,
                plant.counters.rejected
            );
        }
    }

    let wall_nanos = time::now_nanos() - wall_start;
    let ticks = k;
    let fell_at = plant.sim.fallen_at_tick();
    let final_state = *plant.sim.state();
    let summary = PlantSummary {
        ticks,
        sim_time_s: ticks as f64 * tick_secs,
        mode: mode.to_string(),
        rate_hz: config.run.rate_hz,
        fell: fell_at.is_some(),
        fell_at_s: fell_at.map(|t| t as f64 * tick_secs),
        max_abs_pitch_rad: max_abs_pitch,
        final_pitch_rad: final_state[ix::PITCH],
        rms_pitch_rad: (sum_sq_pitch / (ticks + 1) as f64).sqrt(),
        final_x_m: final_state[ix::X],
        deadline_misses: plant.counters.misses,
        rejected_commands: plant.counters.rejected,
        impostor_commands: plant.counters.impostors,
        shadow_timeouts: plant.counters.shadow_timeouts,
        starvation: plant.starvation.stats(),
        saturated_ticks: plant.counters.saturated,
        active_controller: plant.authority.active().as_str().into(),
        watchdog_events: plant.authority.watchdog_events(),
        last_swap: plant.authority.last_swap(),
        control_requests: plant.counters.requests,
        refused_requests: plant.counters.refused_requests,
        latency: latency.summary(),
        plant_cpu_share: (time::process_cpu_nanos() - cpu_start) as f64 / wall_nanos.max(1) as f64,
        wall_time_s: wall_nanos as f64 * 1e-9,
    };
    if let Some(path) = &opts.trajectory {
        write_trajectory(path, &trajectory)?;
    }
    if let Some(path) = &opts.summary {
        let json = serde_json::to_string(&summary).unwrap_or_default();
        std::fs::write(path, json + "\n").map_err(|source| PlantError::Write {
            path: path.display().to_string(),
            source,
        })?;
    }
    Ok(summary)
}

fn write_trajectory(path: &PathBuf, rows: &[Row]) -> Result<(), PlantError> {
    let write = || -> std::io::Result<()> {
        let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
        writeln!(
            out,
            "seq,sim_time_s,x_m,v_mps,pitch_rad,pitch_rate_radps,applied_torque_nm"
        )?;
        for r in rows {
            let [x, v, p, w] = r.state;
            writeln!(
                out,
                "{},{},{x},{v},{p},{w},{}",
                r.seq, r.sim_time_s, r.applied_torque_nm
            )?;
        }
        out.flush()
    };
    write().map_err(|source| PlantError::Write {
        path: path.display().to_string(),
        source,
    })
}
