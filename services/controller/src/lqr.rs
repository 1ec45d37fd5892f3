//! LQR state feedback `u = −K (x − x_ref)`, designed from the robot model's linearisation,
//! as the paper's Q/R experiments and the `balance gains lqr` tool need it.
//!
//! - Models: `pitch`, the 2-state sub-model `[φ, φ̇]` (the paper's), and `full`, the 4-state
//!   `[x, ẋ, φ, φ̇]`, which also holds `x` near `x_ref_m`. A pitch design balances the
//!   pitch model, but not the robot for long: pitch feedback alone cannot stop the cart,
//!   whose friction then tips the body, so one slow real pole of the robot's loop is
//!   unstable (+0.054 rad/s for Q1R1) and the cart runs away, speeding up, until the robot
//!   falls (~20 s from 0.1 rad). [`Design::robot_poles`] shows it; `full` does not have it.
//!   The state comes from the measurement: `[pitch_rad − pitch_ref_rad, pitch_rate]` or
//!   `[x − x_ref_m, v, pitch − pitch_ref_rad, pitch_rate]`.
//! - Designs: `continuous` solves the CARE for `(A, B)`; its gains are only right if the loop
//!   is fast compared with the closed loop's fastest pole (for `Q1R1`, −3644 rad/s, a sampled
//!   loop needs more than ~1.8 kHz; see [`min_stable_rate_hz`]). `discrete` solves the DARE
//!   for the zero-order-hold model at the loop's own tick `dt_secs`, which is what the plant
//!   actually does, and is stable at any rate.
//! - The discrete design is made for the configured loop rate when the controller is built,
//!   and made again (lazily, inside `step`) if a measurement's `dt_secs` differs from it by
//!   more than 1e-9 relative. That redesign allocates (a few small matrices, ~10 µs); the
//!   steady-state step does not allocate. Should the redesign fail (it cannot for valid
//!   weights and dt), the previous gains stay.
//! - Weights: `q1`, `q2` (pitch model: pitch [1/rad²], pitch rate [s²/rad²]) or `q1`..`q4`
//!   (full model: x [1/m²], v [s²/m²], pitch, pitch rate), the diagonal of `Q` in the model's
//!   state order, and `r` [1/N²]; so `balance tune lqr q2=1000` sets the rate weight. The two
//!   models keep separate weights (q and r), so switching `model` and back loses nothing.
//! - Output: the force is limited to `±u_max_n` (default: the plant's torque limit over the
//!   wheel radius), the torque is `r_wheel · u`. No integrator, so shadow mode needs no
//!   tracking and `reset` has nothing to forget.
//!
//! Sign: our `B` has `−m l / p` on the pitch row where the paper has `+m l / p`, so the pitch
//! gains here have the opposite sign to the paper's; magnitudes, poles and costs agree.

use balance_types::config::ParamValue;
use balance_types::{Config, RobotModel};
use nalgebra::{Complex, DMatrix};

use crate::params::{choice, number, unknown_key, unknown_preset, ParamError};
use crate::riccati::{self, Mat};
use crate::{Controller, Input};

/// The presets: the paper's two weightings with a continuous design, the first with a
/// discrete design at the loop rate, and a 4-state design that also holds the position.
pub const PRESETS: &[&str] = &["Q1R1", "Q2R2", "Q1R1-discrete", "full"];

/// The preset used when none is named: the only pitch design stable at the default 1 kHz.
pub const DEFAULT_PRESET: &str = "Q1R1-discrete";

/// `full` weights, by Bryson's rule (1 / acceptable deviation²): x 0.1 m → 100, v 0.32 m/s
/// → 10, pitch 0.1 rad → 100, pitch rate 1 rad/s → 1, force 3.2 N → r = 0.1. Poles −46,
/// −9.5, −2.5 ± 1.4j rad/s: slow enough for any loop above ~50 Hz, and from 0.1 rad it asks
/// for 8 N (0.26 N·m), a quarter of the 1 N·m torque limit.
const FULL_Q: [f64; 4] = [100.0, 10.0, 100.0, 1.0];
const FULL_R: f64 = 0.1;
const Q1: [f64; 2] = [10.0, 100.0];
const R1: f64 = 0.001;
const Q2: [f64; 2] = [100.0, 1000.0];
const R2: f64 = 0.0001;

const KEYS_PITCH: &[&str] = &[
    "design",
    "model",
    "pitch_ref_rad",
    "q1",
    "q2",
    "r",
    "u_max_n",
    "x_ref_m",
];
const KEYS_FULL: &[&str] = &[
    "design",
    "model",
    "pitch_ref_rad",
    "q1",
    "q2",
    "q3",
    "q4",
    "r",
    "u_max_n",
    "x_ref_m",
];

/// Largest weight accepted; beyond it a weight is a typo, not a design.
const WEIGHT_MAX: f64 = 1e12;

/// Which linearisation the design uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateModel {
    /// `[φ, φ̇]`.
    Pitch,
    /// `[x, ẋ, φ, φ̇]`.
    Full,
}

impl StateModel {
    pub const NAMES: &'static [&'static str] = &["pitch", "full"];

    pub fn name(self) -> &'static str {
        match self {
            StateModel::Pitch => "pitch",
            StateModel::Full => "full",
        }
    }

    /// Reads `"pitch"` or `"full"`.
    pub fn parse(text: &str) -> Result<Self, ParamError> {
        match text {
            "pitch" => Ok(StateModel::Pitch),
            "full" => Ok(StateModel::Full),
            _ => Err(ParamError::new(format!(
                "model = {text:?} is not one of: pitch, full"
            ))),
        }
    }

    /// Number of states.
    pub fn states(self) -> usize {
        match self {
            StateModel::Pitch => 2,
            StateModel::Full => 4,
        }
    }
}

/// Which Riccati equation the design solves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DesignKind {
    /// CARE for `(A, B)`: gains for an ideal continuous loop.
    Continuous,
    /// DARE for the ZOH model at the loop rate.
    Discrete,
}

impl DesignKind {
    pub const NAMES: &'static [&'static str] = &["continuous", "discrete"];

    pub fn name(self) -> &'static str {
        match self {
            DesignKind::Continuous => "continuous",
            DesignKind::Discrete => "discrete",
        }
    }

    /// Reads `"continuous"` or `"discrete"`.
    pub fn parse(text: &str) -> Result<Self, ParamError> {
        match text {
            "continuous" => Ok(DesignKind::Continuous),
            "discrete" => Ok(DesignKind::Discrete),
            _ => Err(ParamError::new(format!(
                "design = {text:?} is not one of: continuous, discrete"
            ))),
        }
    }
}

/// A preset's weights, for tools that design without building a controller.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights {
    pub model: StateModel,
    pub kind: DesignKind,
    /// Diagonal of `Q`, in the model's state order.
    pub q: Vec<f64>,
    /// Input weight [1/N²].
    pub r: f64,
}

/// The weights of a named preset.
pub fn preset_weights(preset: &str) -> Result<Weights, ParamError> {
    let (model, kind, q, r) = match preset {
        "Q1R1" => (StateModel::Pitch, DesignKind::Continuous, Q1.to_vec(), R1),
        "Q2R2" => (StateModel::Pitch, DesignKind::Continuous, Q2.to_vec(), R2),
        "Q1R1-discrete" => (StateModel::Pitch, DesignKind::Discrete, Q1.to_vec(), R1),
        "full" => (
            StateModel::Full,
            DesignKind::Continuous,
            FULL_Q.to_vec(),
            FULL_R,
        ),
        _ => return Err(unknown_preset("lqr", preset, PRESETS)),
    };
    Ok(Weights { model, kind, q, r })
}

/// The continuous linearisation `(A, B)` of `model`, `u` the force [N].
pub fn plant_matrices(robot: &RobotModel, model: StateModel) -> (Mat, Mat) {
    let lin = robot.linearize();
    let rows: &[usize] = match model {
        StateModel::Pitch => &[2, 3],
        StateModel::Full => &[0, 1, 2, 3],
    };
    let n = rows.len();
    let a = DMatrix::from_fn(n, n, |i, j| lin.a[rows[i]][rows[j]]);
    let b = DMatrix::from_fn(n, 1, |i, _| lin.b[rows[i]]);
    (a, b)
}

/// A design and what it does at a given loop rate.
#[derive(Debug, Clone, PartialEq)]
pub struct Design {
    pub model: StateModel,
    pub kind: DesignKind,
    /// The loop rate the design was evaluated (and, if discrete, made) for [Hz].
    pub rate_hz: f64,
    /// `K` with `u = −K x`, force per state unit (N/rad, N·s/rad, N/m, N·s/m).
    pub k_force: Vec<f64>,
    /// `r_wheel · K`: torque per state unit (N·m/rad, …).
    pub k_torque: Vec<f64>,
    /// The design's own closed-loop poles: continuous, eigenvalues of `A − BK` [rad/s];
    /// discrete, eigenvalues of `Ad − Bd K` (z-plane). Sorted by real part, then imaginary.
    pub poles: Vec<Complex<f64>>,
    /// Eigenvalues of `Ad − Bd K` for these gains held by a ZOH at `rate_hz` (for a discrete
    /// design the same as `poles`), sorted like `poles`.
    pub sampled_poles: Vec<Complex<f64>>,
    /// `|sampled_poles|`, in the same order.
    pub sampled_magnitudes: Vec<f64>,
    /// Whether every sampled magnitude is < 1: the gains stabilise the design model's
    /// sampled loop.
    pub stable_at_rate: bool,
    /// The same sampled loop on the whole robot's linearisation (see [`robot_sampled_poles`]):
    /// for a pitch design this shows what the 2-state model hides, the cart velocity.
    pub robot_poles: Vec<Complex<f64>>,
    /// `|robot_poles|`, in the same order.
    pub robot_magnitudes: Vec<f64>,
    /// Whether every robot magnitude is < 1. False for every pitch design on the default
    /// robot: pitch feedback alone leaves a slow real pole outside the unit circle
    /// (continuous Q1R1: +0.054 rad/s), and the cart runs away, speeding up, until it falls.
    pub robot_stable_at_rate: bool,
    /// The Riccati solution's relative residual (definitions in [`crate::riccati`]).
    pub relative_residual: f64,
}

fn sorted(mut z: Vec<Complex<f64>>) -> Vec<Complex<f64>> {
    z.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
    z
}

fn eig(m: &Mat) -> Result<Vec<Complex<f64>>, ParamError> {
    riccati::eigenvalues(m).map_err(|e| ParamError::new(format!("gains: {e}")))
}

fn check_rate(rate_hz: f64) -> Result<f64, ParamError> {
    if rate_hz.is_finite() && rate_hz > 0.0 {
        Ok(1.0 / rate_hz)
    } else {
        Err(ParamError::new(format!(
            "rate_hz = {rate_hz} must be a finite number > 0; 1000 is the default loop rate"
        )))
    }
}

/// Eigenvalues of `Ad − Bd K` for gains `k_force` held by a ZOH at `rate_hz`.
pub fn sampled_poles(
    robot: &RobotModel,
    model: StateModel,
    k_force: &[f64],
    rate_hz: f64,
) -> Result<Vec<Complex<f64>>, ParamError> {
    let dt = check_rate(rate_hz)?;
    let (a, b) = plant_matrices(robot, model);
    if k_force.len() != a.nrows() {
        return Err(ParamError::new(format!(
            "{} gains given for the {} model; give {}",
            k_force.len(),
            model.name(),
            a.nrows()
        )));
    }
    let (ad, bd) = riccati::zoh(&a, &b, dt).map_err(|e| ParamError::new(e.to_string()))?;
    let k = DMatrix::from_row_slice(1, k_force.len(), k_force);
    Ok(sorted(eig(&(ad - bd * k))?))
}

/// Eigenvalues of the sampled closed loop of gains `k_force` (for `model`'s states) on the
/// robot's full linearisation. A pitch design feeds back neither `x` nor `v`; its loop is
/// then taken on `[v, φ, φ̇]` (the position is a pure integrator nothing depends on, whose
/// pole at 1 says nothing about balance), otherwise on all four states.
pub fn robot_sampled_poles(
    robot: &RobotModel,
    model: StateModel,
    k_force: &[f64],
    rate_hz: f64,
) -> Result<Vec<Complex<f64>>, ParamError> {
    let dt = check_rate(rate_hz)?;
    if k_force.len() != model.states() {
        return Err(ParamError::new(format!(
            "{} gains given for the {} model; give {}",
            k_force.len(),
            model.name(),
            model.states()
        )));
    }
    let (a4, b4) = plant_matrices(robot, StateModel::Full);
    let (first, k): (usize, Vec<f64>) = match model {
        StateModel::Pitch => (1, vec![0.0, k_force[0], k_force[1]]),
        StateModel::Full => (0, k_force.to_vec()),
    };
    let n = 4 - first;
    let a = a4.view((first, first), (n, n)).into_owned();
    let b = b4.view((first, 0), (n, 1)).into_owned();
    let (ad, bd) = riccati::zoh(&a, &b, dt).map_err(|e| ParamError::new(e.to_string()))?;
    let k = DMatrix::from_row_slice(1, n, &k);
    Ok(sorted(eig(&(ad - bd * k))?))
}

/// The lowest loop rate [Hz] in `[1, 1e7]` at which gains `k_force` held by a ZOH give a
/// stable loop, to 0.1 %; `None` if they are unstable even at 10 MHz. (Stability is assumed
/// to hold at every rate above it, as for any gains designed for the continuous loop.)
pub fn min_stable_rate_hz(robot: &RobotModel, model: StateModel, k_force: &[f64]) -> Option<f64> {
    let stable = |rate: f64| {
        sampled_poles(robot, model, k_force, rate)
            .map(|z| z.iter().all(|p| p.norm() < 1.0))
            .unwrap_or(false)
    };
    let (mut lo, mut hi) = (1.0_f64, 1e7_f64);
    if !stable(hi) {
        return None;
    }
    if stable(lo) {
        return Some(lo);
    }
    while hi / lo > 1.001 {
        let mid = (lo * hi).sqrt();
        if stable(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(hi)
}

/// Designs the LQR gains for `model` with `Q = diag(q)` and input weight `r` [1/N²], and
/// evaluates them in a loop sampled at `rate_hz` (a discrete design is made for it).
pub fn design(
    robot: &RobotModel,
    model: StateModel,
    q: &[f64],
    r: f64,
    kind: DesignKind,
    rate_hz: f64,
) -> Result<Design, ParamError> {
    let n = model.states();
    if q.len() != n {
        return Err(ParamError::new(format!(
            "{} weights q given for the {} model; give {n} (q1..q{n})",
            q.len(),
            model.name()
        )));
    }
    for (i, w) in q.iter().enumerate() {
        if !(w.is_finite() && *w >= 0.0) {
            return Err(ParamError::new(format!(
                "q{} = {w} must be a finite number >= 0",
                i + 1
            )));
        }
    }
    if !(r.is_finite() && r > 0.0) {
        return Err(ParamError::new(format!(
            "r = {r} must be a finite number > 0; e.g. 0.001"
        )));
    }
    let dt = check_rate(rate_hz)?;
    let (a, b) = plant_matrices(robot, model);
    let qm = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(q));
    let rm = DMatrix::from_element(1, 1, r);
    let fail = |e: riccati::RiccatiError| {
        ParamError::new(format!(
            "lqr design failed for model = {}, design = {}, q = {q:?}, r = {r}: {e}{}",
            model.name(),
            kind.name(),
            if model == StateModel::Full && q[0] == 0.0 {
                "; the full model needs q1 > 0 (the cart position is a pure integrator)"
            } else {
                ""
            }
        ))
    };
    let (ad, bd) = riccati::zoh(&a, &b, dt).map_err(fail)?;
    let (k, poles, relative_residual) = match kind {
        DesignKind::Continuous => {
            let x = riccati::care(&a, &b, &qm, &rm).map_err(fail)?;
            let k = b.transpose() * &x / r;
            let poles = eig(&(&a - &b * &k))?;
            let rel = riccati::care_relative_residual(&a, &b, &qm, &rm, &x).map_err(fail)?;
            (k, poles, rel)
        }
        DesignKind::Discrete => {
            let x = riccati::dare(&ad, &bd, &qm, &rm).map_err(fail)?;
            let btx = bd.transpose() * &x;
            let denominator = r + (&btx * &bd)[(0, 0)];
            let k = &btx * &ad / denominator;
            let poles = eig(&(&ad - &bd * &k))?;
            let rel = riccati::dare_relative_residual(&ad, &bd, &qm, &rm, &x).map_err(fail)?;
            (k, poles, rel)
        }
    };
    let k_force: Vec<f64> = k.iter().copied().collect();
    let sampled = sorted(eig(&(&ad - &bd * &k))?);
    let sampled_magnitudes: Vec<f64> = sampled.iter().map(|z| z.norm()).collect();
    let robot_poles = robot_sampled_poles(robot, model, &k_force, rate_hz)?;
    let robot_magnitudes: Vec<f64> = robot_poles.iter().map(|z| z.norm()).collect();
    Ok(Design {
        model,
        kind,
        rate_hz,
        k_torque: k_force.iter().map(|k| k * robot.wheel_radius_m).collect(),
        k_force,
        poles: sorted(poles),
        stable_at_rate: sampled_magnitudes.iter().all(|m| *m < 1.0),
        sampled_poles: sampled,
        sampled_magnitudes,
        robot_stable_at_rate: robot_magnitudes.iter().all(|m| *m < 1.0),
        robot_poles,
        robot_magnitudes,
        relative_residual,
    })
}

/// The LQR controller.
#[derive(Debug, Clone)]
pub struct Lqr {
    model: StateModel,
    kind: DesignKind,
    q_pitch: [f64; 2],
    q_full: [f64; 4],
    r_pitch: f64,
    r_full: f64,
    pub pitch_ref_rad: f64,
    /// Position reference [m] (full model only).
    pub x_ref_m: f64,
    pub u_max_n: f64,
    robot: RobotModel,
    /// Force gains in full-state order `[x, v, pitch, pitch_rate]` (zeros for the pitch
    /// model's absent states), so `step` is the same for both models.
    gains: [f64; 4],
    /// The tick the discrete gains were made for [s]; the configured one at first.
    design_dt_secs: f64,
}

impl Lqr {
    /// An LQR with the named preset (default [`DEFAULT_PRESET`]), the robot model and force
    /// limit from the config; a discrete design is made for the config's loop rate.
    pub fn new(preset: Option<&str>, config: &Config) -> Result<Self, ParamError> {
        let w = preset_weights(preset.unwrap_or(DEFAULT_PRESET))?;
        let (mut q_pitch, mut r_pitch) = (Q1, R1);
        let (mut q_full, mut r_full) = (FULL_Q, FULL_R);
        match w.model {
            StateModel::Pitch => {
                q_pitch.copy_from_slice(&w.q);
                r_pitch = w.r;
            }
            StateModel::Full => {
                q_full.copy_from_slice(&w.q);
                r_full = w.r;
            }
        }
        let mut lqr = Self {
            model: w.model,
            kind: w.kind,
            q_pitch,
            q_full,
            r_pitch,
            r_full,
            pitch_ref_rad: 0.0,
            x_ref_m: 0.0,
            u_max_n: config.plant.max_torque_nm / config.model.wheel_radius_m,
            robot: config.model,
            gains: [0.0; 4],
            design_dt_secs: config.tick_nanos() as f64 * 1e-9,
        };
        lqr.redesign(lqr.design_dt_secs)?;
        Ok(lqr)
    }

    /// The current weights (diagonal of `Q` for the current model).
    pub fn q(&self) -> &[f64] {
        match self.model {
            StateModel::Pitch => &self.q_pitch,
            StateModel::Full => &self.q_full,
        }
    }

    /// The current input weight [1/N²].
    pub fn r(&self) -> f64 {
        match self.model {
            StateModel::Pitch => self.r_pitch,
            StateModel::Full => self.r_full,
        }
    }

    /// The force gains in use, in the model's state order.
    pub fn k_force(&self) -> Vec<f64> {
        match self.model {
            StateModel::Pitch => self.gains[2..].to_vec(),
            StateModel::Full => self.gains.to_vec(),
        }
    }

    /// The current weights designed and evaluated at `rate_hz` (what `balance gains lqr`
    /// prints for a configured controller).
    pub fn design_at(&self, rate_hz: f64) -> Result<Design, ParamError> {
        design(
            &self.robot,
            self.model,
            self.q(),
            self.r(),
            self.kind,
            rate_hz,
        )
    }

    /// Recomputes the gains for tick `dt_secs` (used only by a discrete design).
    fn redesign(&mut self, dt_secs: f64) -> Result<(), ParamError> {
        let d = design(
            &self.robot,
            self.model,
            self.q(),
            self.r(),
            self.kind,
            1.0 / dt_secs,
        )?;
        self.gains = [0.0; 4];
        let offset = 4 - d.k_force.len();
        self.gains[offset..].copy_from_slice(&d.k_force);
        self.design_dt_secs = dt_secs;
        Ok(())
    }

    /// Applies `change` to a copy, redesigns it, and keeps it only if that succeeds.
    fn with_redesign(&mut self, change: impl FnOnce(&mut Self)) -> Result<(), ParamError> {
        let mut next = self.clone();
        change(&mut next);
        next.redesign(next.design_dt_secs)?;
        *self = next;
        Ok(())
    }
}

impl Controller for Lqr {
    fn algo(&self) -> &'static str {
        "lqr"
    }

    fn step(&mut self, input: &Input) -> f64 {
        let dt = input.dt_secs;
        if self.kind == DesignKind::Discrete
            && dt.is_finite()
            && dt > 0.0
            && (dt - self.design_dt_secs).abs() > 1e-9 * self.design_dt_secs
        {
            // Allocates; happens only when the tick changes. On failure the old gains stay
            // and the next step tries again.
            let _ = self.redesign(dt);
        }
        let k = &self.gains;
        let u = -(k[0] * (input.x_m - self.x_ref_m)
            + k[1] * input.v_mps
            + k[2] * (input.pitch_rad - self.pitch_ref_rad)
            + k[3] * input.pitch_rate_radps);
        u.clamp(-self.u_max_n, self.u_max_n) * self.robot.wheel_radius_m
    }

    /// Nothing to forget: the gains are the design, not state.
    fn reset(&mut self) {}

    fn params(&self) -> Vec<(&'static str, ParamValue)> {
        let n = ParamValue::Number;
        let mut out = vec![
            ("design", ParamValue::Text(self.kind.name().into())),
            ("model", ParamValue::Text(self.model.name().into())),
            ("pitch_ref_rad", n(self.pitch_ref_rad)),
        ];
        const Q_KEYS: [&str; 4] = ["q1", "q2", "q3", "q4"];
        out.extend(Q_KEYS.iter().zip(self.q()).map(|(key, w)| (*key, n(*w))));
        out.extend([
            ("r", n(self.r())),
            ("u_max_n", n(self.u_max_n)),
            ("x_ref_m", n(self.x_ref_m)),
        ]);
        out
    }

    fn set(&mut self, key: &str, value: &ParamValue) -> Result<(), ParamError> {
        let keys = match self.model {
            StateModel::Pitch => KEYS_PITCH,
            StateModel::Full => KEYS_FULL,
        };
        match key {
            "pitch_ref_rad" => self.pitch_ref_rad = number(key, value, -0.5, 0.5)?,
            "x_ref_m" => self.x_ref_m = number(key, value, -1e3, 1e3)?,
            "u_max_n" => self.u_max_n = number(key, value, 1e-6, 1e6)?,
            "r" => {
                let r = number(key, value, 1e-12, WEIGHT_MAX)?;
                self.with_redesign(|c| match c.model {
                    StateModel::Pitch => c.r_pitch = r,
                    StateModel::Full => c.r_full = r,
                })?;
            }
            "model" => {
                let model = StateModel::parse(choice(key, value, StateModel::NAMES)?)?;
                self.with_redesign(|c| c.model = model)?;
            }
            "design" => {
                let kind = DesignKind::parse(choice(key, value, DesignKind::NAMES)?)?;
                self.with_redesign(|c| c.kind = kind)?;
            }
            "q1" | "q2" | "q3" | "q4" => {
                let index = usize::from(key.as_bytes()[1] - b'1');
                if index >= self.model.states() {
                    return Err(ParamError::new(format!(
                        "{key} = {value} has no state in the pitch model (q1 = pitch, q2 = \
                         pitch rate); set model = full first to weight x (q1..q4 = x, v, \
                         pitch, pitch rate)"
                    )));
                }
                let w = number(key, value, 0.0, WEIGHT_MAX)?;
                self.with_redesign(|c| match c.model {
                    StateModel::Pitch => c.q_pitch[index] = w,
                    StateModel::Full => c.q_full[index] = w,
                })?;
            }
            _ => return Err(unknown_key("lqr", key, keys)),
        }
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    /// Counts this thread's allocations, to show that the steady-state step makes none.
    struct CountingAlloc;

    thread_local! {
        static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    }

    // SAFETY: forwards to the system allocator; the counter is a const-initialised
    // thread-local without a destructor, so touching it never allocates.
    unsafe impl GlobalAlloc for CountingAlloc {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
            // SAFETY: same contract as ours.
            unsafe { System.alloc(layout) }
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            // SAFETY: same contract as ours.
            unsafe { System.dealloc(ptr, layout) }
        }
    }

    #[global_allocator]
    static GLOBAL: CountingAlloc = CountingAlloc;

    fn allocations() -> u64 {
        ALLOCATIONS.with(|c| c.get())
    }

    fn config() -> Config {
        Config::default_config()
    }

    fn robot() -> RobotModel {
        RobotModel::default()
    }

    fn assert_close(name: &str, got: &[f64], want: &[f64], rel: f64) -> f64 {
        assert_eq!(got.len(), want.len(), "{name}");
        let mut worst = 0.0_f64;
        for (g, w) in got.iter().zip(want) {
            let e = (g - w).abs() / w.abs();
            worst = worst.max(e);
            assert!(e <= rel, "{name}: {got:?} vs {want:?} (relative {e:e})");
        }
        worst
    }

    /// Gains against python-control's `lqr` / `dlqr` on `c2d(sys, dt, 'zoh')`
    /// (scripts/reference_values.py), 1e-6 relative.
    #[test]
    fn gains_match_python_control() {
        // (name, model, kind, rate, q, r, K)
        type Case = (
            &'static str,
            StateModel,
            DesignKind,
            f64,
            Vec<f64>,
            f64,
            Vec<f64>,
        );
        let (p, f) = (StateModel::Pitch, StateModel::Full);
        let (c, d) = (DesignKind::Continuous, DesignKind::Discrete);
        let cases: Vec<Case> = vec![
            (
                "Q1R1",
                p,
                c,
                1e3,
                Q1.to_vec(),
                R1,
                vec![-111.0927306427411, -316.2582485394425],
            ),
            (
                "Q2R2",
                p,
                c,
                1e3,
                Q2.to_vec(),
                R2,
                vec![-1010.5944528748417, -3162.3053908916245],
            ),
            (
                "full",
                f,
                c,
                1e3,
                FULL_Q.to_vec(),
                FULL_R,
                vec![
                    -31.622776601684286,
                    -24.200375610929363,
                    -80.91758143035403,
                    -10.626071762555895,
                ],
            ),
            (
                "Q1R1 1 kHz",
                p,
                d,
                1e3,
                Q1.to_vec(),
                R1,
                vec![-36.3127978336563, -81.08886235680053],
            ),
            (
                "Q1R1 10 kHz",
                p,
                d,
                1e4,
                Q1.to_vec(),
                R1,
                vec![-94.42453308134263, -263.83913000308536],
            ),
            (
                "Q2R2 1 kHz",
                p,
                d,
                1e3,
                Q2.to_vec(),
                R2,
                vec![-37.95505244737247, -86.72532268953],
            ),
            (
                "full 1 kHz",
                f,
                d,
                1e3,
                FULL_Q.to_vec(),
                FULL_R,
                vec![
                    -30.699931889086425,
                    -23.528668239402045,
                    -78.98049073619772,
                    -10.355835628271514,
                ],
            ),
        ];
        for (name, model, kind, rate, q, r, want) in cases {
            let d = design(&robot(), model, &q, r, kind, rate).unwrap();
            let worst = assert_close(name, &d.k_force, &want, 1e-6);
            println!("{name}: K agrees with python-control to {worst:.1e} relative");
            let radius = robot().wheel_radius_m;
            for (kt, kf) in d.k_torque.iter().zip(&d.k_force) {
                assert_eq!(*kt, kf * radius);
            }
            assert!(
                d.relative_residual < 1e-12,
                "{name}: {}",
                d.relative_residual
            );
        }
    }

    #[test]
    fn poles_and_sampled_stability_match_python_control() {
        // (name, weights, rate, continuous poles or discrete |poles|, max sampled |z|, stable)
        type Case = (&'static str, &'static str, f64, Vec<f64>, f64, bool);
        let cases: Vec<Case> = vec![
            (
                "Q1R1 at 1 kHz",
                "Q1R1",
                1e3,
                vec![-3644.330671562622, -0.3179761623810009],
                2.6449231800079764,
                false,
            ),
            (
                "Q1R1 at 10 kHz",
                "Q1R1",
                1e4,
                vec![-3644.330671562622, -0.3179761623810009],
                0.9999682028395727,
                true,
            ),
            (
                "Q2R2 at 1 kHz",
                "Q2R2",
                1e3,
                vec![-36442.976917280765, -0.316245298141439],
                35.44941645950314,
                false,
            ),
            (
                "Q2R2 at 10 kHz",
                "Q2R2",
                1e4,
                vec![-36442.976917280765, -0.316245298141439],
                2.6443554472590924,
                false,
            ),
            (
                "full at 1 kHz",
                "full",
                1e3,
                vec![
                    -46.45106103941995,
                    -9.471633176354437,
                    -2.506755685106181,
                    -2.506755685106181,
                ],
                0.9974976869467748,
                true,
            ),
            (
                "Q1R1 discrete at 1 kHz",
                "Q1R1-discrete",
                1e3,
                vec![0.06572045449999249, 0.9996820776011717],
                0.9996820776011717,
                true,
            ),
            (
                "Q1R1 discrete at 10 kHz",
                "Q1R1-discrete",
                1e4,
                vec![0.6959719050348128, 0.999968202892516],
                0.999968202892516,
                true,
            ),
        ];
        for (name, preset, rate, poles_want, max_want, stable) in cases {
            let w = preset_weights(preset).unwrap();
            let d = design(&robot(), w.model, &w.q, w.r, w.kind, rate).unwrap();
            let got: Vec<f64> = match w.kind {
                DesignKind::Continuous => d.poles.iter().map(|z| z.re).collect(),
                DesignKind::Discrete => {
                    let mut m: Vec<f64> = d.poles.iter().map(|z| z.norm()).collect();
                    m.sort_by(f64::total_cmp);
                    m
                }
            };
            assert_close(name, &got, &poles_want, 1e-6);
            let max = d.sampled_magnitudes.iter().copied().fold(0.0, f64::max);
            assert_close(name, &[max], &[max_want], 1e-6);
            assert_eq!(d.stable_at_rate, stable, "{name}");
        }
        // The full design's complex pair.
        let w = preset_weights("full").unwrap();
        let d = design(&robot(), w.model, &w.q, w.r, w.kind, 1e3).unwrap();
        assert_close(
            "full imag",
            &[d.poles[2].im.abs()],
            &[1.3541127284645909],
            1e-6,
        );
    }

    #[test]
    fn continuous_gains_need_a_fast_loop() {
        // The fast pole −3644 rad/s held by a ZOH is stable only for dt·3644 ≲ 2.
        let w = preset_weights("Q1R1").unwrap();
        let d = design(&robot(), w.model, &w.q, w.r, w.kind, 1e3).unwrap();
        let q1r1 = min_stable_rate_hz(&robot(), w.model, &d.k_force).unwrap();
        let w2 = preset_weights("Q2R2").unwrap();
        let d2 = design(&robot(), w2.model, &w2.q, w2.r, w2.kind, 1e3).unwrap();
        let q2r2 = min_stable_rate_hz(&robot(), w2.model, &d2.k_force).unwrap();
        println!("lowest stable ZOH rate: Q1R1 {q1r1:.0} Hz, Q2R2 {q2r2:.0} Hz");
        assert!((1750.0..1900.0).contains(&q1r1), "{q1r1}");
        assert!((17_500.0..19_000.0).contains(&q2r2), "{q2r2}");
    }

    /// A closed-loop run: the state after every tick and the torque applied during it.
    #[derive(Debug)]
    pub(crate) struct Trajectory {
        pub rate_hz: f64,
        pub states: Vec<[f64; 4]>,
        pub torques_nm: Vec<f64>,
        /// When |pitch| first exceeded 1 rad (the run stops there).
        pub fell_at_s: Option<f64>,
    }

    impl Trajectory {
        /// Largest |state[index]| over the ticks in `[from_s, to_s)`.
        pub fn worst(&self, index: usize, from_s: f64, to_s: f64) -> f64 {
            let (a, b) = (
                (from_s * self.rate_hz) as usize,
                (to_s * self.rate_hz) as usize,
            );
            self.states[a.min(self.states.len())..b.min(self.states.len())]
                .iter()
                .map(|s| s[index].abs())
                .fold(0.0, f64::max)
        }

        pub fn last(&self) -> [f64; 4] {
            self.states.last().copied().unwrap_or([f64::NAN; 4])
        }

        pub fn worst_torque_nm(&self) -> f64 {
            self.torques_nm.iter().map(|t| t.abs()).fold(0.0, f64::max)
        }
    }

    /// The plant a closed-loop test runs on.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub(crate) enum Plant {
        /// `RobotModel::derivative`: the nonlinear 4-state robot.
        Robot,
        /// The linear 2-state pitch model the pitch designs are made for (the paper's).
        LinearPitch,
    }

    impl Plant {
        fn derivative(self, model: &RobotModel, s: &[f64; 4], u: f64) -> [f64; 4] {
            match self {
                Plant::Robot => model.derivative(s, u),
                Plant::LinearPitch => {
                    let lin = model.linearize();
                    [0.0, 0.0, s[3], lin.a[3][2] * s[2] + lin.b[3] * u]
                }
            }
        }
    }

    /// The controller in a loop with the nonlinear robot; see [`simulate_on`].
    pub(crate) fn simulate(
        controller: &mut dyn Controller,
        rate_hz: f64,
        secs: f64,
        initial: [f64; 4],
    ) -> Trajectory {
        simulate_on(Plant::Robot, controller, rate_hz, secs, initial)
    }

    /// The controller in a loop with `plant`: the torque is held over each tick (ZOH) and
    /// limited to the default 1 N·m, the plant integrated by RK4 with 4 substeps a tick as
    /// the plant process does.
    pub(crate) fn simulate_on(
        plant: Plant,
        controller: &mut dyn Controller,
        rate_hz: f64,
        secs: f64,
        initial: [f64; 4],
    ) -> Trajectory {
        let model = robot();
        let limit = config().plant.max_torque_nm;
        let dt = 1.0 / rate_hz;
        let h = dt / 4.0;
        let ticks = (secs * rate_hz).round() as usize;
        let mut t = Trajectory {
            rate_hz,
            states: Vec::with_capacity(ticks),
            torques_nm: Vec::with_capacity(ticks),
            fell_at_s: None,
        };
        let mut s = initial;
        let mut applied = 0.0;
        let add = |s: &[f64; 4], k: &[f64; 4], c: f64| {
            [
                s[0] + c * k[0],
                s[1] + c * k[1],
                s[2] + c * k[2],
                s[3] + c * k[3],
            ]
        };
        for tick in 0..ticks {
            let torque = controller.step(&Input {
                x_m: s[0],
                v_mps: s[1],
                pitch_rad: s[2],
                pitch_rate_radps: s[3],
                dt_secs: dt,
                applied_torque_nm: applied,
                active: true,
            });
            applied = torque.clamp(-limit, limit);
            let u = applied / model.wheel_radius_m;
            for _ in 0..4 {
                let k1 = plant.derivative(&model, &s, u);
                let k2 = plant.derivative(&model, &add(&s, &k1, h / 2.0), u);
                let k3 = plant.derivative(&model, &add(&s, &k2, h / 2.0), u);
                let k4 = plant.derivative(&model, &add(&s, &k3, h), u);
                for i in 0..4 {
                    s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                }
            }
            t.states.push(s);
            t.torques_nm.push(applied);
            if s[2].is_nan() || s[2].abs() > 1.0 {
                t.fell_at_s = Some((tick + 1) as f64 * dt);
                break;
            }
        }
        t
    }

    /// Prints a run once a second (for the test logs).
    pub(crate) fn describe(name: &str, t: &Trajectory) {
        let every = t.rate_hz as usize;
        let samples: Vec<String> = t
            .states
            .iter()
            .skip(every - 1)
            .step_by(every)
            .map(|s| {
                format!(
                    "[{:.3} m, {:.3} m/s, {:.4} rad, {:.3} rad/s]",
                    s[0], s[1], s[2], s[3]
                )
            })
            .collect();
        println!(
            "{name}: fell at {:?} s, worst torque {:.3} N·m, per second: {}",
            t.fell_at_s,
            t.worst_torque_nm(),
            samples.join(" ")
        );
    }

    /// What a closed-loop run from 0.1 rad does.
    #[derive(Debug, Clone, Copy)]
    enum Outcome {
        /// Balances: |pitch| never exceeds the start, is below `pitch_rad` at the end, and
        /// |x| ends below `x_m`.
        Settles { pitch_rad: f64, x_m: f64 },
        /// The unstable sampled loop saturates and the torque chatters: over the last half,
        /// at least half the ticks at the limit, nine in ten of opposite sign to the one
        /// before. (Measured: Q1R1 at 1 kHz lets the pitch grow to 0.13 rad within the
        /// second; Q2R2 at 10 kHz still pulls it down on average, 0.1 → 0.08 rad, like a
        /// relay controller, at a full-torque 5 kHz buzz.)
        Chatters,
        /// Holds the pitch within the start for `balanced_s`, while the cart speeds up, then
        /// falls between the two times.
        RunsAway {
            balanced_s: f64,
            falls_s: (f64, f64),
        },
    }

    #[test]
    fn closed_loops() {
        use Outcome::*;
        use Plant::*;
        // (preset, rate, plant, seconds, start pitch, outcome)
        let cases = [
            // The paper's view: on the 2-state pitch model the designs that are stable at
            // the loop rate balance, decaying with the slow pole (−0.32 rad/s: 1.7e-4 rad
            // after 20 s); continuous gains at too slow a rate chatter.
            (
                "Q1R1-discrete",
                1e3,
                LinearPitch,
                20.0,
                0.1,
                Settles {
                    pitch_rad: 1e-3,
                    x_m: 0.0,
                },
            ),
            (
                "Q1R1-discrete",
                1e4,
                LinearPitch,
                20.0,
                0.1,
                Settles {
                    pitch_rad: 1e-3,
                    x_m: 0.0,
                },
            ),
            (
                "Q1R1",
                1e4,
                LinearPitch,
                20.0,
                0.1,
                Settles {
                    pitch_rad: 1e-3,
                    x_m: 0.0,
                },
            ),
            ("Q1R1", 1e3, LinearPitch, 1.0, 0.1, Chatters),
            ("Q2R2", 1e3, LinearPitch, 1.0, 0.1, Chatters),
            ("Q2R2", 1e4, LinearPitch, 1.0, 0.1, Chatters),
            // The robot: pitch feedback alone cannot stop the cart, whose friction then
            // tips the body (the robot pole above); the stiffer the pitch loop the slower
            // the runaway. Measured: falls at 19.5 s (Q1R1-discrete, 1 kHz), 21.7 s (Q1R1
            // chattering at 1 kHz), 17.6 s (Q2R2 at 1 kHz).
            (
                "Q1R1-discrete",
                1e3,
                Robot,
                30.0,
                0.1,
                RunsAway {
                    balanced_s: 8.0,
                    falls_s: (15.0, 25.0),
                },
            ),
            (
                "Q1R1",
                1e3,
                Robot,
                30.0,
                0.1,
                RunsAway {
                    balanced_s: 0.0,
                    falls_s: (15.0, 25.0),
                },
            ),
            (
                "Q2R2",
                1e3,
                Robot,
                30.0,
                0.1,
                RunsAway {
                    balanced_s: 0.0,
                    falls_s: (12.0, 25.0),
                },
            ),
            // The 4-state design holds the robot and brings the cart back.
            (
                "full",
                1e3,
                Robot,
                10.0,
                0.1,
                Settles {
                    pitch_rad: 1e-4,
                    x_m: 1e-3,
                },
            ),
            (
                "full",
                1e3,
                Robot,
                10.0,
                0.3,
                Settles {
                    pitch_rad: 1e-4,
                    x_m: 1e-3,
                },
            ),
        ];
        for (preset, rate, plant, secs, pitch0, outcome) in cases {
            let mut config = config();
            config.run.rate_hz = rate;
            let mut lqr = Lqr::new(Some(preset), &config).unwrap();
            let t = simulate_on(plant, &mut lqr, rate, secs, [0.0, 0.0, pitch0, 0.0]);
            let name = format!("{preset} at {rate} Hz on {plant:?} from {pitch0} rad");
            describe(&name, &t);
            let limit = config.plant.max_torque_nm;
            match outcome {
                Settles { pitch_rad, x_m } => {
                    assert_eq!(t.fell_at_s, None, "{name}");
                    let end = t.last();
                    assert!(t.worst(2, 0.0, secs) <= pitch0 + 1e-9, "{name}: overshoot");
                    assert!(end[2].abs() < pitch_rad, "{name}: end pitch {end:?}");
                    if plant == Robot {
                        assert!(end[0].abs() < x_m, "{name}: end x {end:?}");
                    }
                }
                Chatters => {
                    let n = t.torques_nm.len();
                    let half = &t.torques_nm[n / 2..];
                    let at_limit = half.iter().filter(|u| u.abs() >= limit).count();
                    let flips = half.windows(2).filter(|w| w[0] * w[1] < 0.0).count();
                    println!(
                        "  last half: {at_limit} of {} ticks at the limit, {flips} sign flips",
                        half.len()
                    );
                    assert!(
                        at_limit * 2 >= half.len(),
                        "{name}: {at_limit} at the limit"
                    );
                    assert!(flips * 10 >= half.len() * 9, "{name}: {flips} sign flips");
                }
                RunsAway {
                    balanced_s,
                    falls_s,
                } => {
                    let fell = t.fell_at_s.unwrap_or(f64::INFINITY);
                    assert!(
                        (falls_s.0..falls_s.1).contains(&fell),
                        "{name}: fell at {fell} s"
                    );
                    if balanced_s > 0.0 {
                        assert!(t.worst(2, 0.0, balanced_s) <= pitch0, "{name}");
                    }
                    let v_at = |secs: f64| t.states[(secs * rate) as usize][1];
                    assert!(
                        v_at(10.0) > v_at(5.0) && v_at(5.0) > 1.0,
                        "{name}: cart speed"
                    );
                }
            }
        }
    }

    #[test]
    fn robot_poles_show_the_pitch_designs_runaway() {
        // Against python-control (scripts/reference_values.py): the pitch gains on the
        // robot's [v, φ, φ̇] loop, sampled. Continuous Q1R1 gains at 10 kHz are stable on the
        // pitch model, but one real robot pole sits at e^{0.054 · dt} > 1; its continuous
        // value is +0.05412942199952575 rad/s (Q2R2: +0.006246267307398202).
        // (preset, rate, stable on the pitch model?, max |z| on the robot)
        let cases = [
            ("Q1R1", 1e3, false, 2.6435269844713227),
            ("Q1R1", 1e4, true, 1.0000054129699365),
            ("Q2R2", 1e3, false, 35.42018605909089),
            ("Q2R2", 1e4, false, 2.6442158432043383),
            ("Q1R1-discrete", 1e3, true, 1.0001632174953266),
        ];
        for (preset, rate, stable, want) in cases {
            let w = preset_weights(preset).unwrap();
            let d = design(&robot(), w.model, &w.q, w.r, w.kind, rate).unwrap();
            let worst = d.robot_magnitudes.iter().copied().fold(0.0, f64::max);
            assert!(
                (worst - want).abs() <= 1e-12 * want,
                "{preset} at {rate} Hz: {worst} vs {want}"
            );
            assert_eq!(d.stable_at_rate, stable, "{preset} at {rate} Hz");
            assert!(!d.robot_stable_at_rate, "{preset} at {rate} Hz");
            assert_eq!(d.robot_poles.len(), 3);
        }
        let w = preset_weights("full").unwrap();
        let d = design(&robot(), w.model, &w.q, w.r, w.kind, 1e3).unwrap();
        assert_eq!(d.robot_poles, d.sampled_poles);
        assert!(d.robot_stable_at_rate);
    }

    #[test]
    fn designs_are_robust_across_rates_and_weights() {
        // (model, kind, q, r, rates): every combination must design with a tiny residual.
        let (p, f) = (StateModel::Pitch, StateModel::Full);
        let (c, d) = (DesignKind::Continuous, DesignKind::Discrete);
        let rates = [50.0, 100.0, 1e3, 1e4, 1e5, 1e6];
        let cases: Vec<(StateModel, DesignKind, Vec<f64>, f64)> = vec![
            (p, c, Q1.to_vec(), R1),
            (p, d, Q1.to_vec(), R1),
            (p, d, Q2.to_vec(), R2),
            (p, c, vec![0.0, 0.0], 1.0),
            (p, c, vec![1e9, 1e9], 1e-9),
            (p, d, vec![1e9, 1e9], 1e-9),
            (f, c, FULL_Q.to_vec(), FULL_R),
            (f, d, FULL_Q.to_vec(), FULL_R),
            (f, c, vec![1e-6, 0.0, 0.0, 0.0], 1e3),
            (f, d, vec![1e6, 1e3, 1e6, 1e3], 1e-6),
        ];
        for (model, kind, q, r) in cases {
            for rate in rates {
                let d = design(&robot(), model, &q, r, kind, rate).unwrap_or_else(|e| {
                    panic!("{model:?} {kind:?} q={q:?} r={r} at {rate} Hz: {e}")
                });
                assert!(
                    d.relative_residual < 1e-9,
                    "{model:?} {kind:?} q={q:?} r={r} at {rate} Hz: {}",
                    d.relative_residual
                );
                if kind == DesignKind::Discrete {
                    assert!(d.stable_at_rate, "{model:?} q={q:?} at {rate} Hz");
                }
            }
        }
        // Refusals: (result, text the error must contain).
        let refusals = [
            (design(&robot(), p, &[1.0], 1.0, c, 1e3), "give 2"),
            (design(&robot(), p, &[1.0, -1.0], 1.0, c, 1e3), "q2"),
            (design(&robot(), p, &Q1, 0.0, c, 1e3), "r = 0"),
            (design(&robot(), p, &Q1, 1.0, d, 0.0), "rate_hz"),
            (
                design(&robot(), f, &[0.0, 1.0, 1.0, 1.0], 1.0, c, 1e3),
                "q1 > 0",
            ),
            (
                design(&robot(), f, &[0.0, 1.0, 1.0, 1.0], 1.0, d, 1e3),
                "q1 > 0",
            ),
        ];
        for (result, needle) in refusals {
            let err = result.expect_err(needle).to_string();
            assert!(err.contains(needle), "{err}");
        }
        assert!(sampled_poles(&robot(), p, &[f64::NAN, 1.0], 1e3).is_err());
        assert!(robot_sampled_poles(&robot(), p, &[1.0], 1e3).is_err());
    }

    #[test]
    fn step_is_u_equals_minus_k_x() {
        let mut lqr = Lqr::new(Some("full"), &config()).unwrap();
        lqr.x_ref_m = 0.5;
        lqr.pitch_ref_rad = 0.01;
        let k = lqr.k_force();
        let input = Input {
            x_m: 0.51,
            v_mps: -0.02,
            pitch_rad: 0.013,
            pitch_rate_radps: 0.1,
            dt_secs: 1e-3,
            active: true,
            ..Input::default()
        };
        let u = -(k[0] * 0.01 + k[1] * -0.02 + k[2] * 0.003 + k[3] * 0.1);
        let got = lqr.step(&input);
        assert!(
            (got - u * robot().wheel_radius_m).abs() < 1e-15,
            "{got} vs {u}"
        );
        // Saturation at the plant's torque limit.
        let big = Input {
            pitch_rad: 0.5,
            ..input
        };
        assert!((lqr.step(&big).abs() - config().plant.max_torque_nm).abs() < 1e-12);
    }

    #[test]
    fn discrete_gains_follow_the_tick_without_steady_state_allocation() {
        let mut lqr = Lqr::new(Some("Q1R1-discrete"), &config()).unwrap();
        let input = |dt| Input {
            pitch_rad: 0.01,
            dt_secs: dt,
            active: true,
            ..Input::default()
        };
        assert_close(
            "1 kHz",
            &lqr.k_force(),
            &[-36.3127978336563, -81.08886235680053],
            1e-6,
        );
        let before = allocations();
        for _ in 0..1000 {
            lqr.step(&input(1e-3));
        }
        assert_eq!(allocations() - before, 0, "steady-state step allocated");
        lqr.step(&input(1e-4));
        assert!(allocations() > before, "a new tick must redesign");
        assert_close(
            "10 kHz",
            &lqr.k_force(),
            &[-94.42453308134263, -263.83913000308536],
            1e-6,
        );
        let before = allocations();
        lqr.step(&input(1e-4));
        assert_eq!(allocations() - before, 0);
        // Garbage dt keeps the gains.
        lqr.step(&input(f64::NAN));
        lqr.step(&input(0.0));
        assert_close(
            "kept",
            &lqr.k_force(),
            &[-94.42453308134263, -263.83913000308536],
            1e-6,
        );
    }

    #[test]
    fn tuning_redesigns() {
        let mut lqr = Lqr::new(Some("Q1R1"), &config()).unwrap();
        // q1 = 100, q2 = 1000, r = 1e-4 turns Q1R1 into Q2R2.
        for (key, v) in [("q1", 100.0), ("q2", 1000.0), ("r", 1e-4)] {
            lqr.set(key, &ParamValue::Number(v)).unwrap();
        }
        assert_close(
            "Q2R2",
            &lqr.k_force(),
            &[-1010.5944528748417, -3162.3053908916245],
            1e-6,
        );
        lqr.set("design", &ParamValue::Text("discrete".into()))
            .unwrap();
        assert_close(
            "Q2R2 1 kHz",
            &lqr.k_force(),
            &[-37.95505244737247, -86.72532268953],
            1e-6,
        );
        // Switching models keeps each model's weights.
        lqr.set("model", &ParamValue::Text("full".into())).unwrap();
        assert_eq!(lqr.q(), &FULL_Q);
        lqr.set("design", &ParamValue::Text("continuous".into()))
            .unwrap();
        assert_close("full", &lqr.k_force()[..1], &[-31.622776601684286], 1e-6);
        lqr.set("model", &ParamValue::Text("pitch".into())).unwrap();
        assert_eq!(lqr.q(), &[100.0, 1000.0]);
        let keys: Vec<&str> = lqr.params().iter().map(|(k, _)| *k).collect();
        assert_eq!(keys, KEYS_PITCH);
        lqr.set("model", &ParamValue::Text("full".into())).unwrap();
        let keys: Vec<&str> = lqr.params().iter().map(|(k, _)| *k).collect();
        assert_eq!(keys, KEYS_FULL);
    }

    #[test]
    fn bad_params_change_nothing() {
        let mut lqr = Lqr::new(Some("Q1R1"), &config()).unwrap();
        let mut full = Lqr::new(Some("full"), &config()).unwrap();
        // (on the full-model controller?, key, value, text the error must contain)
        for (on_full, key, value, needle) in [
            (false, "q1", ParamValue::Number(-1.0), "q1"),
            (false, "q2", ParamValue::Number(f64::NAN), "q2"),
            (false, "q3", ParamValue::Number(1.0), "model = full"),
            (false, "r", ParamValue::Number(0.0), "r"),
            (
                false,
                "model",
                ParamValue::Text("half".into()),
                "pitch, full",
            ),
            (
                false,
                "design",
                ParamValue::Text("magic".into()),
                "continuous, discrete",
            ),
            (false, "qq", ParamValue::Number(1.0), "q1"),
            (true, "q1", ParamValue::Number(0.0), "q1 > 0"),
            (true, "q5", ParamValue::Number(1.0), "q4"),
        ] {
            let c = if on_full { &mut full } else { &mut lqr };
            let before = (c.params(), c.k_force());
            let err = c.set(key, &value).expect_err(key).to_string();
            assert!(err.contains(needle), "{key}={value}: {err}");
            assert_eq!(
                before,
                (c.params(), c.k_force()),
                "{key}={value} changed something"
            );
        }
        assert!(Lqr::new(Some("Q3R3"), &config())
            .unwrap_err()
            .to_string()
            .contains("Q1R1-discrete"));
    }
}
