//! The boundary every balance process shares: wire messages, names, configuration and the
//! robot model.
//!
//! Everything here is an API: the `#[repr(C)]` messages are read by other processes (and by
//! other languages through iceoryx2's bindings), the configuration is what users write, and
//! the model is the physics every controller design is checked against.
//!
//! Units are SI throughout. Pitch `φ` is in radians, positive when the robot leans forward
//! (towards +x); the cart position `x` is in metres along the track. Controllers command a
//! wheel torque `τ` [N·m]; the plant converts it to the horizontal force `u = τ / r` [N] that
//! the paper's cart–pendulum model takes.

pub mod config;
pub mod control;
pub mod event;
pub mod model;
pub mod msg;
pub mod name;
pub mod services;

pub use config::{Config, ConfigError};
pub use event::{Event, EventKind};
pub use model::{RobotModel, StateVec};
pub use msg::{Command, Measurement, PlantState};
pub use name::{ControllerName, Domain, NameError};
