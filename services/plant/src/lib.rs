//! The plant: the only place the robot's dynamics are integrated, and the owner of time and
//! authority in a process graph. It stamps every tick, decides which controller is active,
//! validates and applies only that controller's command, and reports what happened.
//!
//! [`sim`] is the pure simulation (RK4 on the nonlinear model, saturation, falls, pushes);
//! [`node`] is the process loop around it in lockstep or realtime mode; [`authority`] decides
//! who is applied and [`starvation`] what is applied when no measurement comes; [`stats`]
//! holds the run's counters, latency histogram and summary.

pub mod authority;
pub mod node;
pub mod roster;
pub mod sim;
pub mod starvation;
pub mod stats;

pub use node::{run, PlantOptions};
pub use sim::Sim;
pub use stats::{LatencyHistogram, PlantSummary};
