//! The logger's loop. Each round drains every subscriber (commands first, then measurements,
//! states and events: a command is published after its tick's state, so every command
//! drained in a round finds its state drained in the same round), turns the new samples into
//! columns, and every [`FLUSH_NANOS`] hands the columns to the sinks' writer threads. It
//! never blocks on anything but its poll sleep.
//!
//! Per-tick values go to the entity paths of [`balance_dashboards::paths`]; the plant's
//! state `k` reports the torque applied over tick `k − 1`, which is logged at tick `k − 1`,
//! so `/torque/applied` and `/torque/controller/<active>` line up tick for tick (and so does
//! the robot's torque arrow). Each state also poses the robot in 3D, and each push event
//! draws its arrow.
//!
//! The run ends for the logger with the plant's `FINAL` state, once the final tick's
//! measurement and commands are in (or nothing arrived for [`QUIET_NANOS`]), or
//! [`QUIET_NANOS`] after SIGINT/SIGTERM; either way it flushes the recording before it exits.

use std::collections::BTreeMap;
use std::fmt::Debug;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use balance_dashboards::paths;
use balance_ipc::{signal, time, Graph, IpcError, Subscriber};
use balance_types::msg::flags;
use balance_types::{
    services, Command, Config, ControllerName, Domain, Event, EventKind, Measurement, PlantState,
    StateVec,
};
use iceoryx2::prelude::ZeroCopySend;

use crate::batch::{Batch, Column, RobotRows, Text, TextKind};
use crate::cost::{CostWeights, StateTerms};
use crate::gaps::{Seen, SeqTracker};
use crate::robot::{PushArrow, Stamp};
use crate::sink::{RecordingId, Sinks, Writer};
use crate::{LoggerError, LoggerOptions, LoggerStats, SinkStats};

/// Sleep between rounds that found nothing. Subscriber buffers hold 4096 samples, i.e.
/// 400 ms at 10 kHz: this leaves a margin of two orders of magnitude.
const POLL: Duration = Duration::from_millis(2);
/// How often the gathered columns go to the sinks.
const FLUSH_NANOS: u64 = 100_000_000;
/// After the final state: stop once nothing has arrived for this long.
const QUIET_NANOS: u64 = 500_000_000;
/// Most samples taken from one subscriber per round, so one busy stream cannot starve the
/// others (or the flushes) for long.
const DRAIN_MAX: usize = 65_536;
/// Recent ticks whose state term is kept for the per-controller cost.
const STATE_TERMS: usize = 1 << 16;
/// Gap reports printed per stream; later ones are only counted.
const GAP_REPORTS: u64 = 5;
/// Live view rate that automatic decimation aims at [ticks/s].
const LIVE_RATE_HZ: f64 = 1000.0;

// Indices of the fixed series; per-controller series follow.
const PITCH_T: usize = 0;
const PITCH_M: usize = 1;
const RATE_T: usize = 2;
const RATE_M: usize = 3;
const X_T: usize = 4;
const X_M: usize = 5;
const V_T: usize = 6;
const V_M: usize = 7;
const TORQUE_APPLIED: usize = 8;
const COST_APPLIED: usize = 9;
const FIXED: [&str; 10] = [
    paths::PITCH_TRUE,
    paths::PITCH_MEASURED,
    paths::PITCH_RATE_TRUE,
    paths::PITCH_RATE_MEASURED,
    paths::X_TRUE,
    paths::X_MEASURED,
    paths::V_TRUE,
    paths::V_MEASURED,
    paths::TORQUE_APPLIED,
    paths::COST_APPLIED,
];

/// Columns, texts and robot rows gathered for one sink since its last flush.
#[derive(Default)]
struct Pending {
    columns: Vec<Column>,
    texts: Vec<Text>,
    robot: RobotRows,
}

impl Pending {
    fn take(&mut self, paths: &[Arc<str>]) -> Batch {
        let scalars = self
            .columns
            .iter_mut()
            .zip(paths)
            .filter(|(c, _)| !c.is_empty())
            .map(|(c, p)| (p.clone(), std::mem::take(c)))
            .collect();
        Batch {
            scalars,
            texts: std::mem::take(&mut self.texts),
            robot: std::mem::take(&mut self.robot),
        }
    }
}

/// The rows bound for each sink: every tick for the file, one in `decimate` for the live view.
struct Recorder {
    paths: Vec<Arc<str>>,
    file: Option<Pending>,
    live: Option<Pending>,
    decimate: u64,
}

impl Recorder {
    fn add_series(&mut self, path: String) -> usize {
        self.paths.push(Arc::from(path));
        for p in [&mut self.file, &mut self.live].into_iter().flatten() {
            p.columns.push(Column::default());
        }
        self.paths.len() - 1
    }

    fn scalar(&mut self, series: usize, tick: u64, sim_nanos: u64, value: f64) {
        if let Some(f) = &mut self.file {
            f.columns[series].push(tick, sim_nanos, value);
        }
        if let Some(l) = &mut self.live {
            if tick.is_multiple_of(self.decimate) {
                l.columns[series].push(tick, sim_nanos, value);
            }
        }
    }

    /// Poses the robot at `at` (the live view only at its decimated ticks, as the scalars).
    fn pose(&mut self, at: Stamp, state: StateVec) {
        if let Some(f) = &mut self.file {
            f.robot.poses.push((at, state));
        }
        if let Some(l) = &mut self.live {
            if (at.tick as u64).is_multiple_of(self.decimate) {
                l.robot.poses.push((at, state));
            }
        }
    }

    /// The torque arrow at `at`: the torque applied over that tick [N·m].
    fn torque(&mut self, at: Stamp, torque_nm: f64) {
        if let Some(f) = &mut self.file {
            f.robot.torques.push((at, torque_nm));
        }
        if let Some(l) = &mut self.live {
            if (at.tick as u64).is_multiple_of(self.decimate) {
                l.robot.torques.push((at, torque_nm));
            }
        }
    }

    /// A push arrow; rare, so both sinks get every one.
    fn push(&mut self, push: PushArrow) {
        for p in [&mut self.file, &mut self.live].into_iter().flatten() {
            p.robot.pushes.push(push);
        }
    }

    fn text(&mut self, text: Text) {
        if let Some(l) = &mut self.live {
            l.texts.push(text.clone());
        }
        if let Some(f) = &mut self.file {
            f.texts.push(text);
        }
    }

    fn flush(&mut self, file: Option<&mut Writer>, live: Option<&mut Writer>) {
        if let (Some(p), Some(w)) = (&mut self.file, file) {
            w.offer(p.take(&self.paths));
        }
        if let (Some(p), Some(w)) = (&mut self.live, live) {
            w.offer(p.take(&self.paths));
        }
    }
}

/// One controller as the logger sees it.
struct Ctl {
    torque: usize,
    cost: usize,
    seq: SeqTracker,
    /// Running cost with this controller's torque in the control term.
    cost_so_far: f64,
}

/// Everything the loop knows: counters, running costs, the last active controller.
struct Logger {
    rec: Recorder,
    weights: CostWeights,
    terms: StateTerms,
    tick_nanos: u64,
    state: SeqTracker,
    measurement: SeqTracker,
    controllers: BTreeMap<ControllerName, Ctl>,
    events: u64,
    rejected: u64,
    gap_reports: BTreeMap<String, u64>,
    cost_applied: f64,
    active: ControllerName,
    final_seq: Option<u64>,
    last_tick: (u64, u64),
}

impl Logger {
    fn controller(&mut self, name: ControllerName) -> &mut Ctl {
        let rec = &mut self.rec;
        self.controllers.entry(name).or_insert_with(|| Ctl {
            torque: rec.add_series(paths::controller_torque(name.as_str())),
            cost: rec.add_series(paths::controller_cost(name.as_str())),
            seq: SeqTracker::default(),
            cost_so_far: 0.0,
        })
    }

    fn dt_secs(&self) -> f64 {
        self.tick_nanos as f64 * 1e-9
    }

    /// Reports a hole in `stream`: on stderr for the first few, always on `/logger`.
    fn gap(&mut self, stream: &str, from: u64, to: u64) {
        let n = to - from + 1;
        let text = format!("lost {n} sample(s) of {stream}: ticks {from}..={to}");
        let reports = self.gap_reports.entry(stream.to_owned()).or_default();
        *reports += 1;
        if *reports <= GAP_REPORTS {
            balance_ipc::note!("logger: {text}");
        } else if *reports == GAP_REPORTS + 1 {
            balance_ipc::note!(
                "logger: more gaps in {stream}; counting them without reporting each"
            );
        }
        let (tick, sim_nanos) = (to + 1, (to + 1).saturating_mul(self.tick_nanos));
        self.rec.text(Text {
            path: paths::LOGGER,
            tick,
            sim_nanos,
            kind: TextKind::Log("ERROR"),
            text,
        });
    }

    fn on_state(&mut self, s: PlantState) {
        match self.state.observe(s.seq) {
            Seen::Repeat => return,
            Seen::AfterGap { from, to } => self.gap("state", from, to),
            Seen::New => {}
        }
        if s.tick_nanos > 0 {
            self.tick_nanos = s.tick_nanos;
        }
        let (k, t) = (s.seq, s.sim_time_nanos);
        self.last_tick = (k, t);
        for (series, v) in [
            (PITCH_T, s.pitch_rad),
            (RATE_T, s.pitch_rate_radps),
            (X_T, s.x_m),
            (V_T, s.v_mps),
        ] {
            self.rec.scalar(series, k, t, v);
        }
        self.rec.pose(
            Stamp::new(k, t),
            [s.x_m, s.v_mps, s.pitch_rad, s.pitch_rate_radps],
        );
        let dt = self.dt_secs();
        if k > 0 && self.state.first_seq != Some(k) {
            // State k carries the torque applied over tick k − 1.
            let prev_nanos = t.saturating_sub(self.tick_nanos);
            self.rec
                .scalar(TORQUE_APPLIED, k - 1, prev_nanos, s.applied_torque_nm);
            self.rec
                .torque(Stamp::new(k - 1, prev_nanos), s.applied_torque_nm);
            self.cost_applied += self.terms.get(k - 1).unwrap_or(0.0)
                + self.weights.control_term(s.applied_torque_nm, dt);
        }
        self.rec.scalar(COST_APPLIED, k, t, self.cost_applied);
        let term = self
            .weights
            .state_term([s.x_m, s.v_mps, s.pitch_rad, s.pitch_rate_radps], dt);
        self.terms.insert(k, term);
        if s.active != self.active {
            self.active = s.active;
            self.rec.text(Text {
                path: paths::ACTIVE_CONTROLLER,
                tick: k,
                sim_nanos: t,
                kind: TextKind::Document,
                text: s.active.to_string(),
            });
        }
        if s.flags & flags::FINAL != 0 {
            self.final_seq = Some(k);
        }
    }

    fn on_measurement(&mut self, m: Measurement) {
        match self.measurement.observe(m.seq) {
            Seen::Repeat => return,
            Seen::AfterGap { from, to } => self.gap("measurement", from, to),
            Seen::New => {}
        }
        for (series, v) in [
            (PITCH_M, m.pitch_rad),
            (RATE_M, m.pitch_rate_radps),
            (X_M, m.x_m),
            (V_M, m.v_mps),
        ] {
            self.rec.scalar(series, m.seq, m.sim_time_nanos, v);
        }
    }

    fn on_command(&mut self, c: Command) {
        if !c.controller.is_valid() {
            self.rejected += 1;
            return;
        }
        let seen = self.controller(c.controller).seq.observe(c.seq);
        match seen {
            Seen::Repeat => return,
            Seen::AfterGap { from, to } => {
                self.gap(&format!("command/{}", c.controller.as_str()), from, to)
            }
            Seen::New => {}
        }
        let t = c.seq.saturating_mul(self.tick_nanos);
        let dt = self.dt_secs();
        let step =
            self.terms.get(c.seq).unwrap_or(0.0) + self.weights.control_term(c.torque_nm, dt);
        let ctl = self.controller(c.controller);
        let (torque, cost, so_far) = (ctl.torque, ctl.cost, ctl.cost_so_far);
        ctl.cost_so_far += step;
        self.rec.scalar(torque, c.seq, t, c.torque_nm);
        self.rec.scalar(cost, c.seq, t, so_far);
    }

    fn on_event(&mut self, e: Event) {
        let Some(kind) = e.kind() else {
            self.rejected += 1;
            return;
        };
        self.events += 1;
        let level = match kind {
            EventKind::Fall | EventKind::Starved => "ERROR",
            EventKind::Watchdog
            | EventKind::DeadlineMiss
            | EventKind::Rejected
            | EventKind::Left
            | EventKind::Fed => "WARN",
            EventKind::Swap
            | EventKind::Tune
            | EventKind::Push
            | EventKind::Reset
            | EventKind::Joined => "INFO",
        };
        if kind == EventKind::Push && e.value.is_finite() {
            let at = Stamp::new(e.seq, e.sim_time_nanos);
            self.rec.push(PushArrow::new(at, e.value, self.tick_nanos));
        }
        let text = match (e.text(), e.controller.is_valid()) {
            ("", true) => format!("{}: {}", kind.name(), e.controller.as_str()),
            ("", false) => kind.name().to_owned(),
            (text, _) => format!("{}: {text}", kind.name()),
        };
        self.rec.text(Text {
            path: paths::EVENTS,
            tick: e.seq,
            sim_nanos: e.sim_time_nanos,
            kind: TextKind::Log(level),
            text,
        });
    }

    /// Whether every stream has delivered the final tick.
    fn caught_up(&self, final_seq: u64) -> bool {
        self.measurement.reached(final_seq)
            && self
                .controllers
                .values()
                .filter(|c| c.seq.received > 0)
                .all(|c| c.seq.reached(final_seq))
    }

    fn lost(&self) -> u64 {
        self.state.missing
            + self.measurement.missing
            + self
                .controllers
                .values()
                .map(|c| c.seq.missing)
                .sum::<u64>()
    }

    fn received(&self) -> u64 {
        self.state.received
            + self.measurement.received
            + self
                .controllers
                .values()
                .map(|c| c.seq.received)
                .sum::<u64>()
            + self.events
    }
}

fn drain<T: Debug + ZeroCopySend + Copy + 'static>(
    sub: &Subscriber<T>,
    out: &mut Vec<T>,
) -> Result<(), IpcError> {
    while out.len() < DRAIN_MAX {
        match sub.try_recv()? {
            Some(v) => out.push(v),
            None => break,
        }
    }
    Ok(())
}

fn sink_stats(w: &Option<Writer>) -> Option<SinkStats> {
    w.as_ref().map(|w| SinkStats {
        written: w.counts.written.load(Ordering::Relaxed),
        dropped: w.dropped,
        failed: w.counts.failed.load(Ordering::Relaxed),
        flushed: w.counts.flushed.load(Ordering::Relaxed),
    })
}

/// Runs the logger in `domain` until the run's final tick or a stop request.
pub fn run(
    config: &Config,
    domain: &Domain,
    opts: &LoggerOptions,
) -> Result<LoggerStats, LoggerError> {
    let graph = Graph::join(domain, "logger")?;
    let states = graph.subscriber::<PlantState>(services::STATE, None)?;
    let measurements = graph.subscriber::<Measurement>(services::MEASUREMENT, None)?;
    let commands = graph.subscriber::<Command>(services::COMMAND, None)?;
    let events = graph.subscriber::<Event>(services::EVENTS, None)?;

    let names: Vec<&str> = config.controllers.iter().map(|c| c.name.as_str()).collect();
    let id = RecordingId {
        application: "balance",
        id: domain.as_str().to_owned(),
        name: format!("balance {domain}"),
    };
    let mut sinks = Sinks::open(&opts.viewer, opts.save.as_ref(), &id, &names, &config.model)?;
    let decimate = opts
        .decimate
        .unwrap_or_else(|| (config.run.rate_hz / LIVE_RATE_HZ).ceil().max(1.0) as u32)
        .max(1);
    if let Some(url) = &sinks.web_url {
        balance_ipc::note!("logger: web viewer at {url}");
    }
    let rec = Recorder {
        paths: Vec::new(),
        file: sinks.file.as_ref().map(|_| Pending::default()),
        live: sinks.live.as_ref().map(|_| Pending::default()),
        decimate: decimate as u64,
    };
    let mut lg = Logger {
        rec,
        weights: CostWeights::new(&config.cost, config.model.wheel_radius_m),
        terms: StateTerms::new(STATE_TERMS),
        tick_nanos: config.tick_nanos(),
        state: SeqTracker::default(),
        measurement: SeqTracker::default(),
        controllers: BTreeMap::new(),
        events: 0,
        rejected: 0,
        gap_reports: BTreeMap::new(),
        cost_applied: 0.0,
        active: ControllerName::NONE,
        final_seq: None,
        last_tick: (0, 0),
    };
    for path in FIXED {
        lg.rec.add_series(path.to_owned());
    }
    for c in &config.controllers {
        lg.controller(c.name);
    }
    if let Some(path) = &opts.ready_file {
        std::fs::write(path, sinks.web_url.clone().unwrap_or_default()).map_err(|source| {
            LoggerError::Write {
                path: path.display().to_string(),
                source,
            }
        })?;
    }

    let wall_start = time::now_nanos();
    let cpu_start = time::process_cpu_nanos();
    let mut last_flush = wall_start;
    let mut last_sample = wall_start;
    let mut stop_since: Option<u64> = None;
    let (mut cs, mut ms, mut ss, mut es) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    loop {
        drain(&commands, &mut cs)?;
        drain(&measurements, &mut ms)?;
        drain(&states, &mut ss)?;
        drain(&events, &mut es)?;
        let got = cs.len() + ms.len() + ss.len() + es.len();
        for s in ss.drain(..) {
            lg.on_state(s);
        }
        for m in ms.drain(..) {
            lg.on_measurement(m);
        }
        for c in cs.drain(..) {
            lg.on_command(c);
        }
        for e in es.drain(..) {
            lg.on_event(e);
        }
        let now = time::now_nanos();
        if got > 0 {
            last_sample = now;
        }
        if now - last_flush >= FLUSH_NANOS {
            last_flush = now;
            lg.rec.flush(sinks.file.as_mut(), sinks.live.as_mut());
        }
        // A stop request (Ctrl-C reaches the whole process group) also stops the plant,
        // whose last state carries FINAL: wait a moment for it and its tick's samples.
        if signal::stop_requested() {
            let since = *stop_since.get_or_insert(now);
            if now - since >= QUIET_NANOS {
                break;
            }
        }
        if let Some(f) = lg.final_seq {
            if lg.caught_up(f) || now - last_sample >= QUIET_NANOS {
                break;
            }
        }
        if got == 0 {
            std::thread::sleep(POLL);
        }
    }

    let lost = lg.lost();
    let mut command = BTreeMap::new();
    for (name, c) in &lg.controllers {
        command.insert(name.as_str().to_owned(), c.seq);
    }
    let summary = format!(
        "{} samples; lost {lost} (state {}, measurement {}{}); {} event(s)",
        lg.received(),
        lg.state.missing,
        lg.measurement.missing,
        command
            .iter()
            .map(|(n, c)| format!(", command/{n} {}", c.missing))
            .collect::<String>(),
        lg.events,
    );
    let (tick, sim_nanos) = lg.last_tick;
    lg.rec.text(Text {
        path: paths::LOGGER,
        tick,
        sim_nanos,
        kind: TextKind::Log(if lost > 0 { "ERROR" } else { "INFO" }),
        text: summary.clone(),
    });
    lg.rec.flush(sinks.file.as_mut(), sinks.live.as_mut());
    sinks.finish();

    let wall_time_s = (time::now_nanos() - wall_start) as f64 * 1e-9;
    let cpu_s = (time::process_cpu_nanos() - cpu_start) as f64 * 1e-9;
    let stats = LoggerStats {
        state: lg.state,
        measurement: lg.measurement,
        command,
        events: lg.events,
        rejected: lg.rejected,
        lost_samples: lost,
        samples: lg.received(),
        file: sink_stats(&sinks.file),
        live: sink_stats(&sinks.live),
        decimate,
        web_url: sinks.web_url.clone(),
        wall_time_s,
        cpu_s,
        cpu_share: cpu_s / wall_time_s.max(1e-9),
        samples_per_s: lg.received() as f64 / wall_time_s.max(1e-9),
    };
    let dropped: u64 = [&stats.file, &stats.live]
        .into_iter()
        .flatten()
        .map(|s| s.dropped + s.failed)
        .sum();
    balance_ipc::note!(
        "logger: {summary}; {dropped} row(s) dropped by slow sinks; {:.0} samples/s, CPU {:.3}",
        stats.samples_per_s,
        stats.cpu_share
    );
    if let Some(path) = &opts.stats_out {
        let json = serde_json::to_string(&stats).unwrap_or_default();
        std::fs::write(path, json + "\n").map_err(|source| LoggerError::Write {
            path: path.display().to_string(),
            source,
        })?;
    }
    Ok(stats)
}
