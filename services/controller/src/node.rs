//! The controller process: receives every measurement, runs its algorithm, publishes a
//! command for every tick whether it is active or in shadow mode.
//!
//! A repeated measurement (the plant re-sends a state it is still waiting on) is answered
//! with the same command again without stepping the algorithm, so lost samples and late
//! joiners never change a deterministic run.

use balance_ipc::{Graph, IpcError, Waiter, Wake};
use balance_types::config::WaitConfig;
use balance_types::msg::flags;
use balance_types::{services, Command, ControllerName, Domain, Measurement};

use crate::{Controller, Input};

/// Counters a controller reports when it exits.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ControllerStats {
    pub steps: u64,
    pub repeats: u64,
    pub rejected_measurements: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

/// Runs `controller` as `name` in `domain` until the plant's final tick or a stop request.
pub fn run(
    domain: &Domain,
    name: ControllerName,
    mut controller: Box<dyn Controller>,
    wait: WaitConfig,
) -> Result<ControllerStats, NodeError> {
    let graph = Graph::join(domain, &format!("controller-{}", name.as_str()))?;
    let measurements = graph
        .subscriber::<Measurement>(services::MEASUREMENT, Some(services::MEASUREMENT_READY))?;
    let commands = graph.publisher::<Command>(services::COMMAND, services::COMMAND_READY)?;
    let waiter = Waiter::new(wait);
    let pid = std::process::id();
    let mut stats = ControllerStats::default();
    let mut last: Option<Command> = None;
    loop {
        let m = match waiter.wait(&measurements, u64::MAX, || {
            measurements.try_recv().transpose()
        }) {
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
        let input = Input {
            x_m: m.x_m,
            v_mps: m.v_mps,
            pitch_rad: m.pitch_rad,
            pitch_rate_radps: m.pitch_rate_radps,
            dt_secs: m.dt_secs(),
            applied_torque_nm: m.applied_torque_nm,
            active: m.active == name,
        };
        let torque_nm = controller.step(&input);
        let command = Command {
            seq: m.seq,
            torque_nm,
            controller: name,
            pid,
            _reserved: 0,
        };
        commands.send(command)?;
        stats.steps += 1;
        last = Some(command);
        if m.flags & flags::FINAL != 0 {
            break;
        }
    }
    Ok(stats)
}
