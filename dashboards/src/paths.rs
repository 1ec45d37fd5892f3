//! The entity paths and timelines balance writes to Rerun. They are a public interface: users
//! build their own views and queries on them, the dashboards refer to them, and the logger
//! writes exactly these. README.md ("Rerun entity paths") documents each with its unit; a
//! change here is a breaking change.
//!
//! Every per-tick value is stamped on both timelines: [`TICK`] (the plant's sequence number)
//! and [`SIM_TIME`] (simulated time, `tick × 1 / rate_hz`).

/// Sequence timeline: the plant's tick number `seq`.
pub const TICK: &str = "tick";
/// Duration timeline: the simulated time at the start of the tick.
pub const SIM_TIME: &str = "sim_time";

/// True pitch at the start of the tick [rad], positive leaning forward.
pub const PITCH_TRUE: &str = "/robot/pitch/true";
/// Pitch as sensor-noise measured it [rad].
pub const PITCH_MEASURED: &str = "/robot/pitch/measured";
/// True pitch rate [rad/s].
pub const PITCH_RATE_TRUE: &str = "/robot/pitch_rate/true";
/// Measured pitch rate [rad/s] (gyro: noise and bias included).
pub const PITCH_RATE_MEASURED: &str = "/robot/pitch_rate/measured";
/// True axle position along the track [m].
pub const X_TRUE: &str = "/robot/x/true";
/// Measured axle position [m].
pub const X_MEASURED: &str = "/robot/x/measured";
/// True axle velocity [m/s].
pub const V_TRUE: &str = "/robot/v/true";
/// Measured axle velocity [m/s].
pub const V_MEASURED: &str = "/robot/v/measured";

/// Wheel torque the plant applied over the tick [N·m], after saturation.
pub const TORQUE_APPLIED: &str = "/torque/applied";
/// Parent of every controller's commanded torque; see [`controller_torque`].
pub const TORQUE_CONTROLLER: &str = "/torque/controller";

/// Running cost of the applied loop, `J = ∫ (sᵀ Q s + R u²) dt` up to the start of the tick.
pub const COST_APPLIED: &str = "/cost/applied";
/// Parent of the per-controller running costs; see [`controller_cost`].
pub const COST_CONTROLLER: &str = "/cost/controller";

/// Name of the controller the plant applies (a text document, logged when it changes).
pub const ACTIVE_CONTROLLER: &str = "/active_controller";
/// Events of the run (swaps, tunes, pushes, watchdog, deadline misses, …) as a text log.
pub const EVENTS: &str = "/events";
/// The logger's own reports: sequence gaps as they are found, and its counts at the end.
pub const LOGGER: &str = "/logger";

/// The torque `name` commanded for the tick [N·m], before the plant's saturation; every
/// controller has one, active or in shadow mode.
pub fn controller_torque(name: &str) -> String {
    format!("{TORQUE_CONTROLLER}/{name}")
}

/// The running cost with `name`'s commanded torque in the control term and the applied
/// loop's state in the state term: what the applied trajectory would have cost had this
/// controller's effort produced it. For the active controller it differs from
/// [`COST_APPLIED`] only by saturation.
pub fn controller_cost(name: &str) -> String {
    format!("{COST_CONTROLLER}/{name}")
}

/// Parent of the runs of a comparison recording (`balance compare`'s `compare.rrd`); each
/// run's quantities sit under `/compare/<controller>/`, see [`compare_run`].
pub const COMPARE: &str = "/compare";

/// The quantities of a comparison run, with their units: true pitch [rad], applied torque
/// [N·m], axle position x [m], running cost J (as [`COST_APPLIED`]).
pub const COMPARE_QUANTITIES: [&str; 4] = ["pitch", "torque", "x", "cost"];

/// `/compare/<name>/<quantity>`: one quantity of the comparison run of controller `name`
/// (the controller's name as `balance compare` derived it, e.g. `lqr-q1r1`).
pub fn compare_run(name: &str, quantity: &str) -> String {
    format!("{COMPARE}/{name}/{quantity}")
}

/// Every path a run with `controllers` writes, in a stable order (for docs and tests).
pub fn all(controllers: &[&str]) -> Vec<String> {
    let mut paths: Vec<String> = [
        PITCH_TRUE,
        PITCH_MEASURED,
        PITCH_RATE_TRUE,
        PITCH_RATE_MEASURED,
        X_TRUE,
        X_MEASURED,
        V_TRUE,
        V_MEASURED,
        TORQUE_APPLIED,
        COST_APPLIED,
        ACTIVE_CONTROLLER,
        EVENTS,
        LOGGER,
    ]
    .into_iter()
    .map(String::from)
    .collect();
    for name in controllers {
        paths.push(controller_torque(name));
        paths.push(controller_cost(name));
    }
    paths
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn controller_paths_sit_under_their_parents() {
        for (name, torque, cost) in [
            ("lqr", "/torque/controller/lqr", "/cost/controller/lqr"),
            (
                "pid-2",
                "/torque/controller/pid-2",
                "/cost/controller/pid-2",
            ),
        ] {
            assert_eq!(controller_torque(name), torque);
            assert_eq!(controller_cost(name), cost);
        }
    }

    #[test]
    fn every_path_is_absolute_and_unique() {
        let paths = all(&["lqr", "pid"]);
        let unique: std::collections::BTreeSet<&String> = paths.iter().collect();
        assert_eq!(unique.len(), paths.len());
        assert!(paths
            .iter()
            .all(|p| p.starts_with('/') && !p.ends_with('/')));
        // Every path must parse to itself, so the documented spelling is the stored one.
        for p in &paths {
            assert_eq!(&rerun::EntityPath::from(p.as_str()).to_string(), p);
        }
    }
}
