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

/// Root of the live run's robot in 3D (its parts are [`robot3d`]'s paths under it). Apart
/// from `/robot`, whose scalars a 3D view would otherwise take in.
pub const ROBOT3D: &str = "/robot3d";

/// The robot in 3D under a root: [`ROBOT3D`] in a live run, one root per robot in a
/// recording that shows several (e.g. `/compare/<label>/robot`). Frame: x forward along the
/// track, y to the robot's left (the axle's axis), z up (right-handed; the root carries
/// `ViewCoordinates` RIGHT_HAND_Z_UP), metres; 0 is the track's start, on the ground.
///
/// Per tick (on both timelines): the [`axle`]'s translation, the [`chassis`]'s and the
/// wheels' rotations and the [`torque`] arrow. Logged once (static): the root's translation
/// across the track (the robot's offset in y), the geometry (chassis box, wheel cylinders,
/// spokes, the track) and the colours. A push draws the [`push`] arrow for a moment.
pub mod robot3d {
    /// Length of the [`torque`] arrow per unit of applied torque [m per N·m].
    pub const TORQUE_ARROW_M_PER_NM: f64 = 0.25;
    /// Length of the [`push`] arrow per unit of impulse [m per N·s].
    pub const PUSH_ARROW_M_PER_NS: f64 = 2.0;
    /// How long the [`push`] arrow stays after a push [s of simulated time].
    pub const PUSH_SHOWN_S: f64 = 0.25;

    /// Half the length of the [`track`] drawn under the robot [m].
    pub const TRACK_HALF_LENGTH_M: f64 = 0.5;

    /// The track (static): a line on the ground along x from −[`TRACK_HALF_LENGTH_M`] to
    /// +[`TRACK_HALF_LENGTH_M`], with a mark every 0.1 m, so that travel shows (and the
    /// viewer frames the robot with room around it).
    pub fn track(root: &str) -> String {
        format!("{root}/track")
    }

    /// The axle's centre: translation `(x, 0, r)` [m] from the root, per tick (x the plant's
    /// axle position, r the wheel radius). No rotation: the parts below turn on their own.
    pub fn axle(root: &str) -> String {
        format!("{root}/axle")
    }

    /// The chassis (body): rotation about the axle's axis (+y) by the plant's pitch [rad],
    /// per tick, so a positive pitch leans it forward (+x); a box whose centre, the body's
    /// centre of mass, sits l above the axle.
    pub fn chassis(root: &str) -> String {
        format!("{}/chassis", axle(root))
    }

    /// The left wheel (+y side): rotation about +y by `x / r` [rad], per tick, wrapped to
    /// (−π, π]: rolling forward turns it positively. A cylinder of the wheel's radius and width.
    pub fn wheel_left(root: &str) -> String {
        format!("{}/wheel_left", axle(root))
    }

    /// The right wheel (−y side), turning as [`wheel_left`].
    pub fn wheel_right(root: &str) -> String {
        format!("{}/wheel_right", axle(root))
    }

    /// A spoke on the outer face of `wheel` (one of [`wheel_left`], [`wheel_right`]), so that
    /// its rotation shows (static geometry).
    pub fn spoke(wheel: &str) -> String {
        format!("{wheel}/spoke")
    }

    /// The torque applied over the tick, as an arrow from the axle's centre along x (the way
    /// it drives the robot): [`TORQUE_ARROW_M_PER_NM`] × τ [m], per tick, aligned with
    /// `/torque/applied` (tick k shows the torque applied over tick k).
    pub fn torque(root: &str) -> String {
        format!("{}/torque", axle(root))
    }

    /// A push: an arrow in the body's frame ending at the centre of mass, along the body's x
    /// axis, [`PUSH_ARROW_M_PER_NS`] × impulse [m]; logged at the push's tick and cleared
    /// [`PUSH_SHOWN_S`] later.
    pub fn push(root: &str) -> String {
        format!("{}/push", chassis(root))
    }

    /// Every path of a robot under `root`, in a stable order.
    pub fn all(root: &str) -> Vec<String> {
        let (left, right) = (wheel_left(root), wheel_right(root));
        vec![
            root.to_owned(),
            track(root),
            axle(root),
            chassis(root),
            spoke(&left),
            spoke(&right),
            left,
            right,
            torque(root),
            push(root),
        ]
    }
}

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

/// Parent of a comparison recording's robots in 3D: one [`robot3d`] root per run,
/// [`compare_robot`], side by side across the track.
pub const COMPARE_ROBOTS: &str = "/robots";

/// `/robots/<name>`: the root of run `name`'s robot in a comparison recording.
pub fn compare_robot(name: &str) -> String {
    format!("{COMPARE_ROBOTS}/{name}")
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
    paths.extend(robot3d::all(ROBOT3D));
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
    fn robot_parts_sit_under_their_root() {
        for root in [ROBOT3D, "/compare/lqr/robot"] {
            for (path, expect) in [
                (robot3d::track(root), "/track"),
                (robot3d::axle(root), "/axle"),
                (robot3d::chassis(root), "/axle/chassis"),
                (robot3d::wheel_left(root), "/axle/wheel_left"),
                (robot3d::wheel_right(root), "/axle/wheel_right"),
                (
                    robot3d::spoke(&robot3d::wheel_right(root)),
                    "/axle/wheel_right/spoke",
                ),
                (robot3d::torque(root), "/axle/torque"),
                (robot3d::push(root), "/axle/chassis/push"),
            ] {
                assert_eq!(path, format!("{root}{expect}"));
            }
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
