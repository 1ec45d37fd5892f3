//! Controller algorithms behind one trait, and the controller process that runs one of them.
//!
//! The algorithms (`pid`, and those the controller issue adds) are pure: they map a
//! measurement to a torque and do no IPC, so they are unit-tested and benchmarked in
//! isolation. [`node`] is the thin process around one of them.
//!
//! Every algorithm computes the horizontal force `u` [N] that the paper's gains and weights
//! are stated for, and returns the wheel torque `τ = r · u` [N·m].

pub mod fuzzy;
pub mod lqr;
pub mod node;
pub mod params;
pub mod pid;
pub mod riccati;

use balance_types::config::{ControllerConfig, ParamValue};
use balance_types::Config;

pub use params::ParamError;

/// What a controller sees each tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Input {
    pub x_m: f64,
    pub v_mps: f64,
    pub pitch_rad: f64,
    pub pitch_rate_radps: f64,
    /// Tick length [s].
    pub dt_secs: f64,
    /// The torque the plant applied during the previous tick [N·m]. A controller in shadow
    /// mode tracks it so that its internal state matches the loop it may take over.
    pub applied_torque_nm: f64,
    /// Whether this controller's command is the one the plant applies.
    pub active: bool,
}

/// A control algorithm: pure, deterministic, allocation-free in `step`.
pub trait Controller: Send {
    /// The algorithm's name as written in the config (`pid`, …).
    fn algo(&self) -> &'static str;
    /// One step: the wheel torque [N·m] for this tick.
    fn step(&mut self, input: &Input) -> f64;
    /// Forgets all internal state (integrators, filters), as after a plant reset.
    fn reset(&mut self);
    /// The current parameters, sorted by key.
    fn params(&self) -> Vec<(&'static str, ParamValue)>;
    /// Changes one parameter; on error nothing changes.
    fn set(&mut self, key: &str, value: &ParamValue) -> Result<(), ParamError>;
}

/// Every algorithm this crate provides, with its presets.
pub fn algorithms() -> Vec<(&'static str, &'static [&'static str])> {
    vec![
        ("pid", pid::PRESETS),
        ("lqr", lqr::PRESETS),
        ("fuzzy", fuzzy::PRESETS),
        ("fuzzy-pdi", fuzzy::PRESETS),
    ]
}

/// Builds the controller a config entry describes: algorithm, preset, then each `params`
/// entry in key order. Fails with a message naming the controller and the bad value.
pub fn build(entry: &ControllerConfig, config: &Config) -> Result<Box<dyn Controller>, ParamError> {
    let mut controller: Box<dyn Controller> = match entry.algo.as_str() {
        "pid" => Box::new(pid::Pid::new(entry.preset.as_deref(), config)?),
        "lqr" => Box::new(lqr::Lqr::new(entry.preset.as_deref(), config)?),
        "fuzzy" => Box::new(fuzzy::Fuzzy::new(false, entry.preset.as_deref(), config)?),
        "fuzzy-pdi" => Box::new(fuzzy::Fuzzy::new(true, entry.preset.as_deref(), config)?),
        other => {
            let known: Vec<&str> = algorithms().iter().map(|(a, _)| *a).collect();
            return Err(ParamError::new(format!(
                "controller {:?}: unknown algo {other:?}; known: {}",
                entry.name.as_str(),
                known.join(", ")
            )));
        }
    };
    for (key, value) in &entry.params {
        controller
            .set(key, value)
            .map_err(|e| ParamError::new(format!("controller {:?}: {e}", entry.name.as_str())))?;
    }
    Ok(controller)
}
