//! The plant process loop. One tick `k`:
//!
//! 1. apply the pushes due at `t_k`, publish state `k` (true state, the torque applied over
//!    the previous tick, the active controller, flags);
//! 2. wait for the active controller's command for `k` — lockstep: until it comes (re-sending
//!    the state every 50 ms in case a sample was lost, and giving up after
//!    `command_timeout_ms`); realtime: until `deadline_fraction` of the tick has passed;
//! 3. validate it (a garbage command is counted and never integrated), saturate it, or hold
//!    the last good command and count a deadline miss;
//! 4. integrate one tick; in realtime, sleep until the next tick's absolute start time.
//!
//! Tick 0 waits up to `startup_timeout_ms` in both modes, while the other processes start;
//! the realtime clock starts when its command arrives. The last state of a run carries
//! [`flags::FINAL`] so that every process downstream ends cleanly.

use std::io::Write;
use std::path::PathBuf;

use balance_ipc::{signal, time, Graph, IpcError, Waiter, Wake};
use balance_types::config::{Mode, WaitStrategy};
use balance_types::model::ix;
use balance_types::msg::flags;
use balance_types::{services, Command, Config, Domain, PlantState};

use crate::sim::Sim;
use crate::stats::{LatencyHistogram, PlantSummary};

/// Lockstep: how often the plant re-sends the state it is waiting on.
const RETRANSMIT_NANOS: u64 = 50_000_000;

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

/// Runs the plant until the configured duration ends or a stop request arrives.
pub fn run(
    config: &Config,
    domain: &Domain,
    opts: &PlantOptions,
) -> Result<PlantSummary, PlantError> {
    let graph = Graph::join(domain, "plant")?;
    let states = graph.publisher::<PlantState>(services::STATE, services::STATE_READY)?;
    let commands = graph.subscriber::<Command>(services::COMMAND, Some(services::COMMAND_READY))?;
    let wait = config.plant_wait();
    let waiter = Waiter::new(wait);
    time::set_low_timer_slack();

    let mode = config.run.mode;
    let tick_nanos = config.tick_nanos();
    let tick_secs = tick_nanos as f64 * 1e-9;
    let total_ticks = config.total_ticks();
    let active = config.plant.active_controller;
    let reject_above_nm = config.plant.max_torque_nm * config.plant.reject_torque_factor;
    let deadline_nanos = (config.plant.deadline_fraction * tick_nanos as f64) as u64;
    let pacing_spin_nanos = match wait.strategy {
        WaitStrategy::Event => 0,
        WaitStrategy::Hybrid => (wait.spin_us as u64 * 1_000).min(tick_nanos / 2),
        WaitStrategy::Spin => tick_nanos,
    };

    let mut sim = Sim::new(config);
    let mut trajectory: Vec<Row> = match (&opts.trajectory, total_ticks) {
        (Some(_), Some(n)) => Vec::with_capacity(n as usize + 1),
        _ => Vec::new(),
    };
    let mut latency = LatencyHistogram::default();
    let (mut misses, mut rejected, mut saturated) = (0u64, 0u64, 0u64);
    let (mut max_abs_pitch, mut sum_sq_pitch) = (0.0f64, 0.0f64);
    let mut applied_nm = 0.0;
    let mut held_nm = 0.0;
    let wall_start = time::now_nanos();
    let cpu_start = time::process_cpu_nanos();
    let mut clock_start = wall_start;
    let mut last_report = wall_start;
    let mut k: u64 = 0;

    loop {
        let stopping = signal::stop_requested();
        let last = stopping || total_ticks == Some(k);
        let t_secs = k as f64 * tick_secs;
        let mut tick_flags = if last { flags::FINAL } else { 0 };
        if !last && sim.apply_due_pushes(t_secs) != 0.0 {
            tick_flags |= flags::PUSHED;
        }
        if sim.fallen_at_tick().is_some() {
            tick_flags |= flags::FALLEN;
        }
        let s = *sim.state();
        let state = PlantState {
            seq: k,
            sim_time_nanos: k * tick_nanos,
            tick_nanos,
            x_m: s[ix::X],
            v_mps: s[ix::V],
            pitch_rad: s[ix::PITCH],
            pitch_rate_radps: s[ix::PITCH_RATE],
            applied_torque_nm: applied_nm,
            active,
            flags: tick_flags,
            _reserved: 0,
        };
        if opts.trajectory.is_some() {
            trajectory.push(Row {
                seq: k,
                sim_time_s: t_secs,
                state: s,
                applied_torque_nm: applied_nm,
            });
        }
        max_abs_pitch = max_abs_pitch.max(s[ix::PITCH].abs());
        sum_sq_pitch += s[ix::PITCH] * s[ix::PITCH];
        states.send(state)?;
        let published = time::now_nanos();
        if last {
            break;
        }

        let deadline = if k == 0 {
            published + config.plant.startup_timeout_ms as u64 * 1_000_000
        } else {
            match mode {
                Mode::Lockstep => published + config.plant.command_timeout_ms as u64 * 1_000_000,
                Mode::Realtime => clock_start + k * tick_nanos + deadline_nanos,
            }
        };
        let mut poll = || loop {
            match commands.try_recv() {
                Ok(Some(c)) => {
                    if c.validate(reject_above_nm).is_err() {
                        rejected += 1;
                    } else if c.seq == k && c.controller == active {
                        return Some(c.torque_nm);
                    }
                }
                Ok(None) | Err(_) => return None,
            }
        };
        let mut command = None;
        let mut retransmit_at = published + RETRANSMIT_NANOS;
        loop {
            let until = if mode == Mode::Lockstep || k == 0 {
                deadline.min(retransmit_at)
            } else {
                deadline
            };
            match waiter.wait(&commands, until, &mut poll) {
                Wake::Ready(torque) => {
                    command = Some(torque);
                    break;
                }
                Wake::Stop => break,
                Wake::Timeout if time::now_nanos() >= deadline => break,
                Wake::Timeout => {
                    states.send(state)?;
                    retransmit_at += RETRANSMIT_NANOS;
                }
            }
        }
        let received = time::now_nanos();
        let torque_nm = match command {
            Some(requested) => {
                latency.record(received - published);
                let t = sim.saturate(requested);
                if t != requested {
                    saturated += 1;
                }
                held_nm = t;
                t
            }
            None if k == 0 && !signal::stop_requested() => {
                return Err(PlantError::NoController {
                    controller: active.as_str().into(),
                    timeout_ms: config.plant.startup_timeout_ms,
                    domain: domain.as_str().into(),
                });
            }
            None => {
                if !signal::stop_requested() {
                    misses += 1;
                }
                held_nm
            }
        };
        applied_nm = sim.step(k, torque_nm);
        if k == 0 {
            clock_start = received;
        }
        k += 1;
        if mode == Mode::Realtime {
            time::sleep_until(clock_start + k * tick_nanos, pacing_spin_nanos);
        }
        if opts.progress && received - last_report >= 1_000_000_000 {
            last_report = received;
            eprintln!(
                "plant: t = {:.1} s, tick {k}, pitch = {:+.4} rad, misses = {misses}, rejected = {rejected}",
                k as f64 * tick_secs,
                sim.state()[ix::PITCH]
            );
        }
    }

    let wall_nanos = time::now_nanos() - wall_start;
    let ticks = k;
    let fell_at = sim.fallen_at_tick();
    let final_state = *sim.state();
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
        deadline_misses: misses,
        rejected_commands: rejected,
        saturated_ticks: saturated,
        active_controller: active.as_str().into(),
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
