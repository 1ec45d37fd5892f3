//! The configuration users write (TOML), its embedded default, and its validation.
//!
//! Parsing refuses unknown fields; [`Config::validate`] then checks every value and names
//! the offending field, its value and the fix. A [`Config`] returned by [`Config::from_toml`]
//! has passed both, so processes never re-check it. Controller parameters (`params`) are
//! checked by the controller crate, which owns each algorithm's parameter schema; the CLI
//! runs that check too before it starts anything.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

use crate::model::RobotModel;
use crate::name::ControllerName;

/// The configuration `balance launch` uses when no `--config` is given.
pub const DEFAULT_TOML: &str = include_str!("default.toml");

/// Highest loop rate accepted [Hz]; beyond it a tick is shorter than one IPC round trip.
pub const MAX_RATE_HZ: f64 = 1_000_000.0;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub run: RunConfig,
    #[serde(default)]
    pub model: RobotModel,
    pub plant: PlantConfig,
    #[serde(default)]
    pub sensor: SensorConfig,
    pub controllers: Vec<ControllerConfig>,
    /// Weights of the running cost the logger reports.
    #[serde(default)]
    pub cost: CostConfig,
    #[serde(default)]
    pub logger: LoggerConfig,
}

/// The Rerun logger as `balance launch` runs it (its sinks are command-line options).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoggerConfig {
    /// What `balance launch` does when the logger dies. A restarted logger records from the
    /// current tick on, to a new file (`run.rrd` → `run.1.rrd`) with the same recording id,
    /// and serves a new live view; the ticks in between are in neither.
    pub restart: Restart,
}

impl Default for LoggerConfig {
    fn default() -> Self {
        Self {
            restart: Restart::OnFailure,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// The plant waits for the active controller's command of each tick: deterministic,
    /// as fast as the graph allows.
    Lockstep,
    /// The plant ticks on the wall clock; a late command is replaced by the last one and
    /// counted as a deadline miss.
    Realtime,
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
        })
    }
}

impl std::str::FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "lockstep" => Ok(Mode::Lockstep),
            "realtime" => Ok(Mode::Realtime),
            _ => Err(format!(
                "unknown mode {s:?}; use \"lockstep\" or \"realtime\""
            )),
        }
    }
}

/// How a process waits for its next input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WaitStrategy {
    /// Block on an iceoryx2 event until notified: least CPU, ~76 µs per hand-off here.
    Event,
    /// Poll with `yield_now` for up to `spin_us`, then block on the event.
    Hybrid,
    /// Poll with `yield_now` forever; for dedicated cores only.
    Spin,
}

impl std::str::FromStr for WaitStrategy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "event" => Ok(Self::Event),
            "hybrid" => Ok(Self::Hybrid),
            "spin" => Ok(Self::Spin),
            _ => Err(format!(
                "unknown wait strategy {s:?}; use \"event\", \"hybrid\" or \"spin\""
            )),
        }
    }
}

impl fmt::Display for WaitStrategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Event => "event",
            Self::Hybrid => "hybrid",
            Self::Spin => "spin",
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaitConfig {
    pub strategy: WaitStrategy,
    /// How long `hybrid` polls before it blocks [µs].
    #[serde(default = "default_spin_us")]
    pub spin_us: u32,
}

fn default_spin_us() -> u32 {
    100
}

impl Default for WaitConfig {
    fn default() -> Self {
        Self {
            strategy: WaitStrategy::Hybrid,
            spin_us: default_spin_us(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    pub mode: Mode,
    /// Loop rate [Hz]: one tick every 1 / rate_hz of simulated time.
    pub rate_hz: f64,
    /// Simulated duration [s]; absent means run until stopped (Ctrl-C, SIGTERM).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
    /// Seed of every random number (sensor noise); the same seed gives the same run.
    #[serde(default)]
    pub seed: u64,
    /// The default wait strategy of every process; a section's own `wait` overrides it.
    /// Absent: chosen by mode and rate from `balance bench`'s measurements (see
    /// [`Config::default_wait`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wait: Option<WaitConfig>,
    /// Lock every process's memory in RAM (`mlockall`) so no page fault stalls a tick.
    /// Needs CAP_IPC_LOCK or a large enough `ulimit -l`.
    #[serde(default)]
    pub lock_memory: bool,
    /// Realtime placement: the plant, the sensor-noise process and the active controller run
    /// on this CPU, the logger and the shadow controllers on `other_cpus` (absent: every
    /// other CPU the launch may use); a controller moves when it is swapped in or out.
    /// Absent: the OS places every process. A process's own `cpu` overrides it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loop_cpu: Option<usize>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub other_cpus: Vec<usize>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct InitialState {
    pub x_m: f64,
    pub v_mps: f64,
    pub pitch_rad: f64,
    pub pitch_rate_radps: f64,
}

/// A horizontal impulse on the body's centre of mass at simulated time `at_s`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Push {
    pub at_s: f64,
    /// Impulse [N·s], positive towards +x.
    pub impulse_ns: f64,
}

/// A swap of the active controller at simulated time `at_s`: what `balance swap --at-tick`
/// asks for live, written down so that a lockstep swap experiment repeats exactly.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwapAt {
    pub at_s: f64,
    /// The controller that takes over; it must be configured.
    pub to: ControllerName,
    #[serde(default)]
    pub transition: crate::control::Transition,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantConfig {
    /// The controller whose commands the plant applies at start.
    pub active_controller: ControllerName,
    /// Where the watchdog switches when the active controller fails; absent = zero torque.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fallback_controller: Option<ControllerName>,
    /// Consecutive missed deadlines of the active controller before the watchdog switches
    /// to the fallback (an invalid command or a dead process switches at once).
    #[serde(default = "default_watchdog_ticks")]
    pub watchdog_ticks: u32,
    /// Bumpless swaps ramp from the torque applied last to the new controller's over this
    /// long [ms].
    #[serde(default = "default_transition_ms")]
    pub transition_ms: f64,
    /// A controller that has sent no command for this long [ms, wall clock] and whose
    /// process is gone leaves `balance status` (a live but silent one after ten times this:
    /// hung). A slow but live shadow controller stays.
    #[serde(default = "default_liveness_ms")]
    pub liveness_ms: f64,
    /// RK4 steps per tick.
    #[serde(default = "default_substeps")]
    pub substeps: u32,
    /// Wheel torque limit [N·m] (both wheels together). Commands beyond it are saturated; a
    /// command beyond `reject_torque_factor` times it is refused as garbage.
    #[serde(default = "default_max_torque")]
    pub max_torque_nm: f64,
    #[serde(default = "default_reject_factor")]
    pub reject_torque_factor: f64,
    #[serde(default)]
    pub initial: InitialState,
    #[serde(default)]
    pub pushes: Vec<Push>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub swaps: Vec<SwapAt>,
    /// Lockstep: how long to wait for a command before holding the last one and counting a
    /// miss [ms] (a stuck controller must not hang the plant).
    #[serde(default = "default_command_timeout_ms")]
    pub command_timeout_ms: u32,
    /// Lockstep: how long to wait for the first command of the run [ms] (processes start).
    #[serde(default = "default_startup_timeout_ms")]
    pub startup_timeout_ms: u32,
    /// Realtime: the command of a tick must arrive within this fraction of the tick.
    #[serde(default = "default_deadline_fraction")]
    pub deadline_fraction: f64,
    /// Starvation (no measurement, so no controller can answer): how long the plant holds
    /// the last applied torque [ms of simulated time] before it starts the safe ramp.
    #[serde(default = "default_starvation_hold_ms")]
    pub starvation_hold_ms: f64,
    /// Starvation: after the hold, the torque ramps linearly to zero over this long [ms]
    /// (0 = drop to zero at once), then stays zero until measurements resume.
    #[serde(default = "default_starvation_ramp_ms")]
    pub starvation_ramp_ms: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wait: Option<WaitConfig>,
    /// Pin the plant to this CPU (0-based); absent = let the OS schedule it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu: Option<usize>,
}

fn default_watchdog_ticks() -> u32 {
    50
}
fn default_transition_ms() -> f64 {
    50.0
}
fn default_liveness_ms() -> f64 {
    200.0
}
fn default_substeps() -> u32 {
    4
}
fn default_max_torque() -> f64 {
    1.0
}
fn default_reject_factor() -> f64 {
    1000.0
}
fn default_command_timeout_ms() -> u32 {
    1000
}
fn default_startup_timeout_ms() -> u32 {
    20_000
}
fn default_deadline_fraction() -> f64 {
    0.8
}
fn default_starvation_hold_ms() -> f64 {
    20.0
}
fn default_starvation_ramp_ms() -> f64 {
    100.0
}

/// Sensor imperfections, per channel: white Gaussian noise (standard deviation), a constant
/// bias, and a quantisation step (0 = none). Applied in that order: `q(truth + bias + noise)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    pub pitch_std_rad: f64,
    pub pitch_rate_std_radps: f64,
    pub x_std_m: f64,
    pub v_std_mps: f64,
    /// Constant gyro bias added to the pitch rate [rad/s].
    pub gyro_bias_radps: f64,
    pub pitch_quantum_rad: f64,
    pub pitch_rate_quantum_radps: f64,
    pub x_quantum_m: f64,
    pub v_quantum_mps: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wait: Option<WaitConfig>,
    /// What `balance launch` does when the sensor-noise process fails. A restarted sensor
    /// starts its noise sequence afresh (the run is no longer bit-reproducible), and the loop
    /// resumes with the next tick; meanwhile the plant is starved (`plant.starvation_*`).
    pub restart: Restart,
    /// Pin sensor-noise to this CPU.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu: Option<usize>,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            pitch_std_rad: 0.0005,
            pitch_rate_std_radps: 0.005,
            x_std_m: 0.0005,
            v_std_mps: 0.005,
            gyro_bias_radps: 0.0,
            pitch_quantum_rad: 0.0,
            pitch_rate_quantum_radps: 0.0,
            x_quantum_m: 0.0,
            v_quantum_mps: 0.0,
            restart: Restart::OnFailure,
            wait: None,
            cpu: None,
        }
    }
}

/// What the launcher does when a process exits on its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Restart {
    /// Report the exit and leave it.
    #[default]
    Never,
    /// Start it again after a non-zero exit or a signal (not after a clean exit).
    OnFailure,
}

/// Weights of the running cost `J = ∫ (sᵀ Q s + R u²) dt` that the logger reports for the
/// applied loop and for each controller's command, with s = [x, v, pitch, pitch rate] and u
/// the horizontal force τ / r [N] (the paper's Q and R weigh the force, not the torque).
/// The defaults are the paper's Q1 = diag(10, 100) on pitch and pitch rate and R1 = 0.001.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostConfig {
    /// Diagonal of Q over [x, v, pitch, pitch rate]: [1/m², s²/m², 1/rad², s²/rad²].
    pub q_diag: [f64; 4],
    /// R on the force u [1/N²].
    pub r_force: f64,
}

impl Default for CostConfig {
    fn default() -> Self {
        Self {
            q_diag: [0.0, 0.0, 10.0, 100.0],
            r_force: 0.001,
        }
    }
}

/// A parameter value: a number or a word (e.g. a rule table's name).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ParamValue {
    Number(f64),
    Text(String),
}

impl fmt::Display for ParamValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamValue::Number(v) => write!(f, "{v}"),
            ParamValue::Text(s) => f.write_str(s),
        }
    }
}

impl ParamValue {
    /// Reads `key=value` text as typed on a command line: a number if it parses as one.
    pub fn parse(text: &str) -> ParamValue {
        match text.parse::<f64>() {
            Ok(v) => ParamValue::Number(v),
            Err(_) => ParamValue::Text(text.to_owned()),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    pub name: ControllerName,
    /// The algorithm: `pid` (more come with the controller crate).
    pub algo: String,
    /// A named parameter set of the algorithm (e.g. `paper-50` for PID).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// Parameters applied on top of the preset, with the same keys `balance tune` takes.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub params: BTreeMap<String, ParamValue>,
    /// What `balance launch` does when this controller's process fails.
    #[serde(default)]
    pub restart: Restart,
    /// A fault to inject for robustness tests (`nan-after=N`, `garbage-after=N`,
    /// `stall-after=N`: after N steps the controller sends NaN, an absurd torque, or nothing).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wait: Option<WaitConfig>,
    /// Pin this controller's process to this CPU.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu: Option<usize>,
}

/// A configuration that failed to parse or validate.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{0}")]
    Parse(String),
    #[error("{0}")]
    Invalid(String),
}

fn finite(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::Invalid(format!(
            "{field} = {v} is not a finite number; give a number such as 0.0"
        )))
    }
}

fn positive(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::Invalid(format!(
            "{field} = {v} must be a finite number > 0"
        )))
    }
}

fn non_negative(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::Invalid(format!(
            "{field} = {v} must be a finite number >= 0"
        )))
    }
}

impl Config {
    /// The embedded default configuration.
    pub fn default_config() -> Config {
        // The embedded default is checked by a unit test, so this cannot fail at run time.
        Config::from_toml(DEFAULT_TOML)
            .unwrap_or_else(|e| panic!("embedded default config is invalid: {e}"))
    }

    /// Parses and validates a configuration.
    pub fn from_toml(text: &str) -> Result<Config, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// The configuration as TOML (what the launcher hands to its children).
    pub fn to_toml(&self) -> String {
        // Every field serialises to TOML (no maps with non-string keys, no NaN after validation).
        toml::to_string(self).unwrap_or_else(|e| panic!("config does not serialise: {e}"))
    }

    /// Checks every value; the error names the field, the value and the fix.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let run = &self.run;
        if !(run.rate_hz.is_finite() && run.rate_hz > 0.0 && run.rate_hz <= MAX_RATE_HZ) {
            return Err(ConfigError::Invalid(format!(
                "run.rate_hz = {} must be a number in (0, {MAX_RATE_HZ}]; 1000 is a good start",
                run.rate_hz
            )));
        }
        if let Some(d) = run.duration_s {
            positive("run.duration_s", d)?;
        }
        match run.loop_cpu {
            None if !run.other_cpus.is_empty() => {
                return Err(ConfigError::Invalid(format!(
                    "run.other_cpus = {:?} needs run.loop_cpu (the CPU of the loop); set it, or remove run.other_cpus",
                    run.other_cpus
                )));
            }
            Some(c) if run.other_cpus.contains(&c) => {
                return Err(ConfigError::Invalid(format!(
                    "run.other_cpus = {:?} contains run.loop_cpu = {c}: the loop's CPU is its own; remove {c} from run.other_cpus",
                    run.other_cpus
                )));
            }
            _ => {}
        }
        if let Some((i, c)) = run
            .other_cpus
            .iter()
            .enumerate()
            .find(|(i, c)| run.other_cpus[..*i].contains(c))
        {
            return Err(ConfigError::Invalid(format!(
                "run.other_cpus = {:?} names CPU {c} twice (at {i}); list each CPU once",
                run.other_cpus
            )));
        }
        self.model.validate().map_err(ConfigError::Invalid)?;
        let plant = &self.plant;
        if !(1..=1000).contains(&plant.substeps) {
            return Err(ConfigError::Invalid(format!(
                "plant.substeps = {} must be between 1 and 1000",
                plant.substeps
            )));
        }
        positive("plant.max_torque_nm", plant.max_torque_nm)?;
        if !(plant.reject_torque_factor.is_finite() && plant.reject_torque_factor >= 1.0) {
            return Err(ConfigError::Invalid(format!(
                "plant.reject_torque_factor = {} must be a finite number >= 1",
                plant.reject_torque_factor
            )));
        }
        let init = &plant.initial;
        finite("plant.initial.x_m", init.x_m)?;
        finite("plant.initial.v_mps", init.v_mps)?;
        finite("plant.initial.pitch_rate_radps", init.pitch_rate_radps)?;
        if !(init.pitch_rad.is_finite() && init.pitch_rad.abs() < std::f64::consts::FRAC_PI_2) {
            return Err(ConfigError::Invalid(format!(
                "plant.initial.pitch_rad = {} must be finite and within (-pi/2, pi/2): beyond it the robot starts fallen",
                init.pitch_rad
            )));
        }
        for (i, push) in plant.pushes.iter().enumerate() {
            non_negative(&format!("plant.pushes[{i}].at_s"), push.at_s)?;
            finite(&format!("plant.pushes[{i}].impulse_ns"), push.impulse_ns)?;
        }
        if plant.watchdog_ticks == 0 {
            return Err(ConfigError::Invalid(
                "plant.watchdog_ticks = 0 must be at least 1".into(),
            ));
        }
        if !(plant.transition_ms.is_finite()
            && plant.transition_ms >= 0.0
            && plant.transition_ms <= 10_000.0)
        {
            return Err(ConfigError::Invalid(format!(
                "plant.transition_ms = {} must be in [0, 10000]",
                plant.transition_ms
            )));
        }
        positive("plant.liveness_ms", plant.liveness_ms)?;
        if plant.command_timeout_ms == 0 {
            return Err(ConfigError::Invalid(
                "plant.command_timeout_ms = 0 must be at least 1".into(),
            ));
        }
        if !(plant.deadline_fraction > 0.0 && plant.deadline_fraction <= 1.0) {
            return Err(ConfigError::Invalid(format!(
                "plant.deadline_fraction = {} must be in (0, 1]",
                plant.deadline_fraction
            )));
        }
        for (field, v) in [
            ("plant.starvation_hold_ms", plant.starvation_hold_ms),
            ("plant.starvation_ramp_ms", plant.starvation_ramp_ms),
        ] {
            if !(v.is_finite() && (0.0..=10_000.0).contains(&v)) {
                return Err(ConfigError::Invalid(format!(
                    "{field} = {v} must be in [0, 10000] ms"
                )));
            }
        }
        let s = &self.sensor;
        for (field, v) in [
            ("sensor.pitch_std_rad", s.pitch_std_rad),
            ("sensor.pitch_rate_std_radps", s.pitch_rate_std_radps),
            ("sensor.x_std_m", s.x_std_m),
            ("sensor.v_std_mps", s.v_std_mps),
            ("sensor.pitch_quantum_rad", s.pitch_quantum_rad),
            (
                "sensor.pitch_rate_quantum_radps",
                s.pitch_rate_quantum_radps,
            ),
            ("sensor.x_quantum_m", s.x_quantum_m),
            ("sensor.v_quantum_mps", s.v_quantum_mps),
        ] {
            non_negative(field, v)?;
        }
        finite("sensor.gyro_bias_radps", s.gyro_bias_radps)?;
        for (i, q) in self.cost.q_diag.iter().enumerate() {
            non_negative(&format!("cost.q_diag[{i}]"), *q)?;
        }
        non_negative("cost.r_force", self.cost.r_force)?;
        if self.controllers.is_empty() {
            return Err(ConfigError::Invalid(
                "controllers is empty; add at least one [[controllers]] table".into(),
            ));
        }
        let mut names: Vec<&str> = Vec::new();
        for c in &self.controllers {
            if names.contains(&c.name.as_str()) {
                return Err(ConfigError::Invalid(format!(
                    "controllers: the name {:?} is used twice; give each controller its own name",
                    c.name.as_str()
                )));
            }
            names.push(c.name.as_str());
        }
        if let Some(fallback) = &plant.fallback_controller {
            if !names.contains(&fallback.as_str()) {
                return Err(ConfigError::Invalid(format!(
                    "plant.fallback_controller = {:?} is not a configured controller; configured: {}",
                    fallback.as_str(),
                    names.join(", ")
                )));
            }
            if fallback == &plant.active_controller {
                return Err(ConfigError::Invalid(format!(
                    "plant.fallback_controller = {:?} is also the active controller; choose another one to fall back to",
                    fallback.as_str()
                )));
            }
        }
        for (i, swap) in plant.swaps.iter().enumerate() {
            if !(swap.at_s.is_finite() && swap.at_s > 0.0) {
                return Err(ConfigError::Invalid(format!(
                    "plant.swaps[{i}].at_s = {} must be a finite time after the start [s]; to start with a controller, make it plant.active_controller",
                    swap.at_s
                )));
            }
            if !names.contains(&swap.to.as_str()) {
                return Err(ConfigError::Invalid(format!(
                    "plant.swaps[{i}].to = {:?} is not a configured controller; configured: {}",
                    swap.to.as_str(),
                    names.join(", ")
                )));
            }
        }
        if !names.contains(&plant.active_controller.as_str()) {
            names.sort_unstable();
            return Err(ConfigError::Invalid(format!(
                "plant.active_controller = {:?} is not a configured controller; configured: {}",
                plant.active_controller.as_str(),
                names.join(", ")
            )));
        }
        Ok(())
    }

    /// Tick length [ns], rounded to the nearest nanosecond.
    pub fn tick_nanos(&self) -> u64 {
        (1e9 / self.run.rate_hz).round().max(1.0) as u64
    }

    /// Number of ticks the run lasts, if it has a duration.
    pub fn total_ticks(&self) -> Option<u64> {
        self.run
            .duration_s
            .map(|d| (d * self.run.rate_hz).round().max(1.0) as u64)
    }

    pub fn controller(&self, name: &ControllerName) -> Option<&ControllerConfig> {
        self.controllers.iter().find(|c| &c.name == name)
    }

    /// The wait strategy of processes without one of their own. Measured on this 2-core VM
    /// (docs/PERFORMANCE.md): in lockstep, `hybrid` is ~8× faster than `event`; in realtime
    /// at 1 kHz, `event` misses fewer deadlines and costs a third of the CPU, because a poll
    /// of 100 µs before a message that comes 1 ms later only takes CPU from the others. So:
    /// `hybrid` for lockstep and for ticks shorter than 200 µs (above 5 kHz), else `event`.
    pub fn default_wait(&self) -> WaitConfig {
        self.run.wait.unwrap_or(match self.run.mode {
            Mode::Realtime if self.run.rate_hz <= 5_000.0 => WaitConfig {
                strategy: WaitStrategy::Event,
                spin_us: 0,
            },
            _ => WaitConfig::default(),
        })
    }

    pub fn plant_wait(&self) -> WaitConfig {
        self.plant.wait.unwrap_or(self.default_wait())
    }

    pub fn sensor_wait(&self) -> WaitConfig {
        self.sensor.wait.unwrap_or(self.default_wait())
    }

    pub fn controller_wait(&self, entry: &ControllerConfig) -> WaitConfig {
        entry.wait.unwrap_or(self.default_wait())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_config_is_valid_and_round_trips() {
        let config = Config::default_config();
        let again = Config::from_toml(&config.to_toml()).unwrap();
        assert_eq!(config, again);
    }

    /// Each case is an edit of the default config and a piece of the error it must give.
    #[test]
    fn bad_configs_name_the_field() {
        let cases: &[(&str, &str, &str)] = &[
            ("substeps = 4", "substeps = 1001", "plant.substeps = 1001"),
            (
                "max_torque_nm = 1.0",
                "max_torque_nm = 0",
                "plant.max_torque_nm = 0",
            ),
            (
                "command_timeout_ms = 1000",
                "command_timeout_ms = 0",
                "plant.command_timeout_ms = 0",
            ),
            (
                "watchdog_ticks = 50",
                "watchdog_ticks = 0",
                "plant.watchdog_ticks = 0",
            ),
            (
                "watchdog_ticks = 50",
                "watchdog_ticks = -1",
                "invalid value: integer `-1`",
            ),
            (
                "transition_ms = 50",
                "transition_ms = -1",
                "plant.transition_ms = -1",
            ),
            (
                "transition_ms = 50",
                "transition_ms = \"slow\"",
                "invalid type: string",
            ),
            (
                "fallback_controller = \"pid\"",
                "fallback_controller = \"pdi\"",
                "plant.fallback_controller = \"pdi\"",
            ),
            (
                "fallback_controller = \"pid\"",
                "fallback_controller = \"lqr\"",
                "is also the active controller",
            ),
            (
                "name = \"fuzzy\"",
                "name = \"pid\"",
                "the name \"pid\" is used twice",
            ),
            (
                "x_std_m = 0.0005",
                "x_std_m = -0.1",
                "sensor.x_std_m = -0.1",
            ),
            (
                "v_std_mps = 0.005",
                "v_std_mps = inf",
                "sensor.v_std_mps = inf",
            ),
            ("seed = 1", "seed = -1", "invalid value: integer `-1`"),
            (
                "seed = 1",
                "seed = 1\nother_cpus = [0]",
                "run.other_cpus = [0] needs run.loop_cpu",
            ),
            (
                "seed = 1",
                "seed = 1\nloop_cpu = 1\nother_cpus = [0, 1]",
                "contains run.loop_cpu = 1",
            ),
            (
                "seed = 1",
                "seed = 1\nloop_cpu = 1\nother_cpus = [0, 0]",
                "names CPU 0 twice",
            ),
            (
                "seed = 1",
                "seed = 1\nloop_cpu = -1",
                "invalid value: integer `-1`",
            ),
            ("seed = 1", "seed = 1.5", "invalid type: floating point"),
            (
                "# duration_s = 10.0",
                "duration_s = -3",
                "run.duration_s = -3",
            ),
            (
                "# [[plant.pushes]]\n# at_s = 2.0\n# impulse_ns = 0.05",
                "[[plant.pushes]]\nat_s = -2.0\nimpulse_ns = 0.05",
                "plant.pushes[0].at_s = -2",
            ),
            (
                "# [[plant.swaps]]",
                "[[plant.swaps]]\nat_s = 1.0\nto = \"pdi\"\n#",
                "plant.swaps[0].to = \"pdi\" is not a configured controller",
            ),
            (
                "# [[plant.swaps]]",
                "[[plant.swaps]]\nat_s = 1.0\nto = \"pid\"\ntransition = \"soft\"\n#",
                "unknown variant `soft`",
            ),
            (
                "restart = \"on-failure\"",
                "restart = \"always\"",
                "unknown variant `always`",
            ),
            (
                "preset = \"full\"",
                "presett = \"full\"",
                "unknown field `presett`",
            ),
            (
                "[plant.initial]",
                "[plant.initial]\nroll_rad = 0.1",
                "unknown field `roll_rad`",
            ),
            (
                "# [model] holds",
                "[model]\ncom_height_m = 0\n#",
                "model.com_height_m = 0",
            ),
            ("rate_hz = 1000", "rate_hz = 0", "run.rate_hz = 0"),
            ("rate_hz = 1000", "rate_hz = -5", "run.rate_hz = -5"),
            ("rate_hz = 1000", "rate_hz = nan", "run.rate_hz = NaN"),
            (
                "rate_hz = 1000",
                "rate_hz = 1e9",
                "run.rate_hz = 1000000000",
            ),
            (
                "mode = \"realtime\"",
                "mode = \"fast\"",
                "unknown variant `fast`",
            ),
            ("[run]", "[run]\nspeed = 3", "unknown field `speed`"),
            ("substeps = 4", "substeps = 0", "plant.substeps = 0"),
            (
                "max_torque_nm = 1.0",
                "max_torque_nm = inf",
                "plant.max_torque_nm = inf",
            ),
            (
                "active_controller = \"lqr\"",
                "active_controller = \"lqrr\"",
                "plant.active_controller = \"lqrr\"",
            ),
            (
                "active_controller = \"lqr\"",
                "active_controller = \"Bad Name\"",
                "controller name \"Bad Name\"",
            ),
            (
                "pitch_std_rad = 0.0005",
                "pitch_std_rad = -1.0",
                "sensor.pitch_std_rad = -1",
            ),
            (
                "deadline_fraction = 0.8",
                "deadline_fraction = 1.5",
                "plant.deadline_fraction = 1.5",
            ),
            (
                "pitch_rad = 0.05",
                "pitch_rad = 2.0",
                "plant.initial.pitch_rad = 2",
            ),
            (
                "q_diag = [0.0, 0.0, 10.0, 100.0]",
                "q_diag = [0.0, -1.0, 10.0, 100.0]",
                "cost.q_diag[1] = -1",
            ),
            ("r_force = 0.001", "r_force = nan", "cost.r_force = NaN"),
            ("r_force = 0.001", "r = 0.001", "unknown field `r`"),
            (
                "[logger]",
                "[logger]\nviewer = \"web\"",
                "unknown field `viewer`",
            ),
            (
                "starvation_hold_ms = 20",
                "starvation_hold_ms = -5",
                "plant.starvation_hold_ms = -5",
            ),
            (
                "starvation_ramp_ms = 100",
                "starvation_ramp_ms = inf",
                "plant.starvation_ramp_ms = inf",
            ),
        ];
        for (from, to, expect) in cases {
            let base = DEFAULT_TOML;
            assert!(base.contains(from), "default config lacks {from:?}");
            let text = base.replacen(from, to, 1);
            let err = Config::from_toml(&text).expect_err(to).to_string();
            assert!(err.contains(expect), "{to:?}: {err}");
        }
    }
}
