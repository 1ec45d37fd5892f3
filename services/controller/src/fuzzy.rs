//! Mamdani fuzzy PD (`fuzzy`) and fuzzy PD+I (`fuzzy-pdi`) on the pitch error, the paper's
//! fuzzy controllers, with a surface export for `balance surface fuzzy`.
//!
//! - Inputs: `e = φ − φ_ref` [rad] and `ė` = the measured pitch rate [rad/s], normalised as
//!   `e_n = clamp(e_scale · e, −1, 1)`, `ė_n = clamp(de_scale · ė, −1, 1)`; so `e_scale` is
//!   in 1/rad (5 maps 0.2 rad to full scale) and `de_scale` in s/rad (0.5 maps 2 rad/s).
//! - Output: `u_n ∈ [−1, 1]`, the torque is `u_scale · u_n` [N·m] (so `u_scale` is in N·m),
//!   limited to `±max_torque_nm` (default: the plant's limit).
//! - Five triangles on every variable: LN/HN `tri(−1, −1, −0.5)`, SN/N `tri(−1, −0.5, 0)`,
//!   M/Z `tri(−0.5, 0, 0.5)`, SP/P `tri(0, 0.5, 1)`, LP/HP `tri(0.5, 1, 1)`.
//! - Inference: AND = min, implication = min (clipping), aggregation = max, centroid
//!   defuzzification. The centroid is exact: on each half-unit interval only two output sets
//!   overlap, and the clipped aggregate there is linear between at most seven known
//!   breakpoints, so it is integrated in closed form — no output grid, no allocation,
//!   0.1–0.2 µs a step. (scikit-fuzzy 0.5 samples the output universe, adds each set's
//!   clipping points and integrates the interpolant; on its 0.01 grid it agrees to 1e-5.)
//! - Rule tables ([`Rules`]): `paper`, the paper's table, and `pd`, the diagonal table
//!   `out = clamp(i + j − 2, 0, 4)` (an odd surface: `u(−e, −ė) = −u(e, ė)`).
//! - `fuzzy-pdi` adds `ki · ∫e dt` [N·m] to the fuzzy PD torque, with anti-windup by clamping
//!   as in `pid`: no integration while the output is saturated in the direction the error
//!   pushes it, and `|ki · ∫e dt| ≤ i_max_nm`. In shadow mode the integrator tracks the
//!   applied torque (time constant `tracking_s`), for a bumpless take-over.
//!
//! Preset scales: `e_scale = 5 /rad` (0.2 rad is full scale: the presets bring the robot back
//! from there), `de_scale = 0.5 s/rad` (2 rad/s), `u_scale` = the plant's torque limit. Near
//! upright the `pd` surface has slope ≈ 1.3 in each input, i.e. a PD with
//! `Kp ≈ 6.7 N·m/rad` (210 N/rad) and `Kd ≈ 0.67 N·m·s/rad`: poles ≈ −10 and −230 rad/s on
//! the pitch model, stable in a 1 kHz loop. Like every pitch-only controller it balances the
//! robot but does not hold the cart, which creeps away (see the closed-loop test).

use balance_types::config::ParamValue;
use balance_types::Config;

use crate::params::{choice, number, unknown_key, unknown_preset, ParamError};
use crate::{Controller, Input};

/// Presets of both `fuzzy` and `fuzzy-pdi`: the rule table, with the scales above.
pub const PRESETS: &[&str] = &["paper", "pd"];

const E_SCALE_PER_RAD: f64 = 5.0;
const DE_SCALE_S_PER_RAD: f64 = 0.5;
/// `fuzzy-pdi`'s integral gain [N·m/(rad·s)]: ~1/60 of the fuzzy Kp, the ratio of the
/// paper's PID (Ki/Kp = 0.8/50).
const KI_NM_PER_RAD_S: f64 = 0.1;

const KEYS_PD: &[&str] = &[
    "de_scale",
    "e_scale",
    "max_torque_nm",
    "pitch_ref_rad",
    "rules",
    "u_scale",
];
const KEYS_PDI: &[&str] = &[
    "de_scale",
    "e_scale",
    "i_max_nm",
    "ki",
    "max_torque_nm",
    "pitch_ref_rad",
    "rules",
    "tracking_s",
    "u_scale",
];

/// Largest scale or gain accepted; beyond it a value is a typo, not a design.
const GAIN_MAX: f64 = 1e6;

/// The rule table, indexed `[ė][e]` (LN SN M SP LP), giving the output set (HN N Z P HP as
/// 0..4).
type Table = [[u8; 5]; 5];

const PAPER_TABLE: Table = [
    [0, 1, 2, 3, 3], // ė = LN: HN N Z P P
    [0, 1, 2, 4, 4], // ė = SN: HN N Z HP HP
    [0, 0, 2, 4, 4], // ė = M:  HN HN Z HP HP
    [0, 1, 2, 3, 4], // ė = SP: HN N Z P HP
    [1, 1, 2, 3, 4], // ė = LP: N N Z P HP
];

const fn pd_table() -> Table {
    let mut t = [[0u8; 5]; 5];
    let mut i = 0;
    while i < 5 {
        let mut j = 0;
        while j < 5 {
            let s = i + j;
            t[i][j] = if s < 2 {
                0
            } else if s > 6 {
                4
            } else {
                (s - 2) as u8
            };
            j += 1;
        }
        i += 1;
    }
    t
}

const PD_TABLE: Table = pd_table();

/// Which rule table the inference uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rules {
    /// The paper's table.
    Paper,
    /// `out = clamp(i + j − 2, 0, 4)`.
    Pd,
}

impl Rules {
    pub const NAMES: &'static [&'static str] = &["paper", "pd"];

    pub fn name(self) -> &'static str {
        match self {
            Rules::Paper => "paper",
            Rules::Pd => "pd",
        }
    }

    /// Reads `"paper"` or `"pd"`.
    pub fn parse(text: &str) -> Result<Self, ParamError> {
        match text {
            "paper" => Ok(Rules::Paper),
            "pd" => Ok(Rules::Pd),
            _ => Err(ParamError::new(format!(
                "rules = {text:?} is not one of: paper, pd"
            ))),
        }
    }

    fn table(self) -> &'static Table {
        match self {
            Rules::Paper => &PAPER_TABLE,
            Rules::Pd => &PD_TABLE,
        }
    }
}

/// Memberships of `x` (clamped to `[−1, 1]`) in the five triangles centred at −1, −0.5, 0,
/// 0.5, 1 with half-width 0.5 (the end ones are the shoulders `tri(−1, −1, −0.5)` and
/// `tri(0.5, 1, 1)` on `[−1, 1]`). A NaN has no membership anywhere.
fn memberships(x: f64) -> [f64; 5] {
    let x = x.clamp(-1.0, 1.0);
    let mut m = [0.0; 5];
    for (k, mk) in m.iter_mut().enumerate() {
        let centre = -1.0 + 0.5 * k as f64;
        *mk = (1.0 - 2.0 * (x - centre).abs()).max(0.0);
    }
    m
}

/// Exact centroid of `max_k min(α_k, μ_k(u))` over `[−1, 1]`; 0 if every `α_k` is 0.
fn centroid(alpha: &[f64; 5]) -> f64 {
    let (mut area, mut moment) = (0.0, 0.0);
    for h in 0..4 {
        let (al, ar) = (alpha[h], alpha[h + 1]);
        if al <= 0.0 && ar <= 0.0 {
            continue;
        }
        // On [v, v + 0.5], u = v + t/2, t ∈ [0, 1]: set h falls as 1 − t, set h + 1 rises
        // as t. The aggregate max(min(al, 1 − t), min(ar, t)) bends only at these points.
        let v = -1.0 + 0.5 * h as f64;
        let mut t = [0.0, 1.0, 1.0 - al, ar, 0.5, 1.0 - ar, al];
        for i in 1..t.len() {
            let mut j = i;
            while j > 0 && t[j - 1] > t[j] {
                t.swap(j - 1, j);
                j -= 1;
            }
        }
        let mu = |t: f64| al.min(1.0 - t).max(ar.min(t));
        let (mut area_t, mut moment_t) = (0.0, 0.0);
        let mut y1 = mu(t[0]);
        for w in t.windows(2) {
            let (t1, t2) = (w[0], w[1]);
            let y2 = mu(t2);
            let width = t2 - t1;
            if width > 0.0 {
                area_t += width * (y1 + y2) * 0.5;
                moment_t += width * (y1 * (2.0 * t1 + t2) + y2 * (t1 + 2.0 * t2)) / 6.0;
            }
            y1 = y2;
        }
        area += 0.5 * area_t;
        moment += 0.5 * (v * area_t + 0.5 * moment_t);
    }
    if area > 0.0 {
        moment / area
    } else {
        0.0
    }
}

fn infer(table: &Table, e_n: f64, de_n: f64) -> f64 {
    let me = memberships(e_n);
    let md = memberships(de_n);
    let mut alpha = [0.0_f64; 5];
    for (row, mi) in table.iter().zip(md) {
        if mi <= 0.0 {
            continue;
        }
        for (out, mj) in row.iter().zip(me) {
            let a = &mut alpha[usize::from(*out)];
            *a = a.max(mi.min(mj));
        }
    }
    centroid(&alpha)
}

/// The normalised controller surface `u_n(e_n, ė_n)`, inputs clamped to `[−1, 1]`.
pub fn evaluate(rules: Rules, e_n: f64, de_n: f64) -> f64 {
    infer(rules.table(), e_n, de_n)
}

/// The surface on the `grid_n × grid_n` lattice of `[−1, 1]²` (`grid_n = 1`: the origin),
/// as `(e_n, ė_n, u_n)` with `e_n` varying slowest.
pub fn surface(rules: Rules, grid_n: usize) -> Vec<(f64, f64, f64)> {
    let at = |i: usize| {
        if grid_n < 2 {
            0.0
        } else {
            -1.0 + 2.0 * i as f64 / (grid_n - 1) as f64
        }
    };
    let mut out = Vec::with_capacity(grid_n * grid_n);
    for i in 0..grid_n {
        for j in 0..grid_n {
            let (e, de) = (at(i), at(j));
            out.push((e, de, evaluate(rules, e, de)));
        }
    }
    out
}

/// The fuzzy PD or PD+I controller.
#[derive(Debug, Clone)]
pub struct Fuzzy {
    with_integral: bool,
    rules: Rules,
    /// [1/rad].
    pub e_scale: f64,
    /// [s/rad].
    pub de_scale: f64,
    /// [N·m].
    pub u_scale: f64,
    pub pitch_ref_rad: f64,
    pub max_torque_nm: f64,
    /// Integral gain [N·m/(rad·s)] (`fuzzy-pdi` only).
    pub ki: f64,
    pub i_max_nm: f64,
    pub tracking_s: f64,
    /// ∫e dt [rad·s].
    integral: f64,
    /// The torque this controller asked for last tick, for tracking.
    last_torque_nm: f64,
}

impl Fuzzy {
    /// A fuzzy PD (`with_integral = false`, algo `fuzzy`) or PD+I (`fuzzy-pdi`) with the
    /// named preset (default `paper`) and the torque limit from the plant config.
    pub fn new(
        with_integral: bool,
        preset: Option<&str>,
        config: &Config,
    ) -> Result<Self, ParamError> {
        let algo = if with_integral { "fuzzy-pdi" } else { "fuzzy" };
        let preset = preset.unwrap_or("paper");
        let rules = match preset {
            "paper" => Rules::Paper,
            "pd" => Rules::Pd,
            _ => return Err(unknown_preset(algo, preset, PRESETS)),
        };
        let max_torque_nm = config.plant.max_torque_nm;
        Ok(Self {
            with_integral,
            rules,
            e_scale: E_SCALE_PER_RAD,
            de_scale: DE_SCALE_S_PER_RAD,
            u_scale: max_torque_nm,
            pitch_ref_rad: 0.0,
            max_torque_nm,
            ki: if with_integral { KI_NM_PER_RAD_S } else { 0.0 },
            i_max_nm: max_torque_nm,
            tracking_s: 0.05,
            integral: 0.0,
            last_torque_nm: 0.0,
        })
    }

    pub fn rules(&self) -> Rules {
        self.rules
    }

    /// The fuzzy PD torque [N·m] before saturation.
    fn pd_torque_nm(&self, error: f64, rate: f64) -> f64 {
        self.u_scale
            * infer(
                self.rules.table(),
                self.e_scale * error,
                self.de_scale * rate,
            )
    }
}

impl Controller for Fuzzy {
    fn algo(&self) -> &'static str {
        if self.with_integral {
            "fuzzy-pdi"
        } else {
            "fuzzy"
        }
    }

    fn step(&mut self, input: &Input) -> f64 {
        let error = input.pitch_rad - self.pitch_ref_rad;
        let pd = self.pd_torque_nm(error, input.pitch_rate_radps);
        let limit = self.max_torque_nm;
        if !self.with_integral {
            return pd.clamp(-limit, limit);
        }
        let dt = input.dt_secs;
        if !input.active && self.ki > 0.0 {
            // Back-calculation towards the applied torque, using last tick's output.
            self.integral += (input.applied_torque_nm - self.last_torque_nm) / self.ki
                * (dt / self.tracking_s).min(1.0);
        }
        let unsat = pd + self.ki * self.integral;
        let pushes_further = (unsat >= limit && error > 0.0) || (unsat <= -limit && error < 0.0);
        if !pushes_further {
            self.integral += error * dt;
        }
        if self.ki > 0.0 {
            let bound = self.i_max_nm / self.ki;
            self.integral = self.integral.clamp(-bound, bound);
        }
        let torque = (pd + self.ki * self.integral).clamp(-limit, limit);
        self.last_torque_nm = torque;
        torque
    }

    fn reset(&mut self) {
        self.integral = 0.0;
        self.last_torque_nm = 0.0;
    }

    fn params(&self) -> Vec<(&'static str, ParamValue)> {
        let n = ParamValue::Number;
        let mut out = vec![("de_scale", n(self.de_scale)), ("e_scale", n(self.e_scale))];
        if self.with_integral {
            out.extend([("i_max_nm", n(self.i_max_nm)), ("ki", n(self.ki))]);
        }
        out.extend([
            ("max_torque_nm", n(self.max_torque_nm)),
            ("pitch_ref_rad", n(self.pitch_ref_rad)),
            ("rules", ParamValue::Text(self.rules.name().into())),
        ]);
        if self.with_integral {
            out.push(("tracking_s", n(self.tracking_s)));
        }
        out.push(("u_scale", n(self.u_scale)));
        out
    }

    fn set(&mut self, key: &str, value: &ParamValue) -> Result<(), ParamError> {
        let keys = if self.with_integral {
            KEYS_PDI
        } else {
            KEYS_PD
        };
        let integral_only = ["i_max_nm", "ki", "tracking_s"].contains(&key);
        if integral_only && !self.with_integral {
            return Err(ParamError::new(format!(
                "{key} = {value}: fuzzy has no integral term; use algo = \"fuzzy-pdi\" for \
                 one (fuzzy's parameters: {})",
                KEYS_PD.join(", ")
            )));
        }
        match key {
            "e_scale" => self.e_scale = number(key, value, 0.0, GAIN_MAX)?,
            "de_scale" => self.de_scale = number(key, value, 0.0, GAIN_MAX)?,
            "u_scale" => self.u_scale = number(key, value, 0.0, GAIN_MAX)?,
            "pitch_ref_rad" => self.pitch_ref_rad = number(key, value, -0.5, 0.5)?,
            "max_torque_nm" => self.max_torque_nm = number(key, value, 1e-9, GAIN_MAX)?,
            "ki" => self.ki = number(key, value, 0.0, GAIN_MAX)?,
            "i_max_nm" => self.i_max_nm = number(key, value, 0.0, GAIN_MAX)?,
            "tracking_s" => self.tracking_s = number(key, value, 1e-6, 100.0)?,
            "rules" => self.rules = Rules::parse(choice(key, value, Rules::NAMES)?)?,
            _ => return Err(unknown_key(self.algo(), key, keys)),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lqr::tests::{describe, simulate};

    fn config() -> Config {
        Config::default_config()
    }

    /// scikit-fuzzy 0.5 ControlSystem, universes `linspace(−1, 1, 201)`, on the 11×11
    /// lattice: rows e_n = −1, −0.8, …, 1; columns ė_n likewise (scripts/reference_values.py).
    const SKFUZZY_PAPER: [[f64; 11]; 11] = [
        [
            -0.8333333333333337,
            -0.8142857142857146,
            -0.8277777777777782,
            -0.8277777777777781,
            -0.8142857142857146,
            -0.8333333333333337,
            -0.8142857142857143,
            -0.8277777777777781,
            -0.6725490196078433,
            -0.5376811594202896,
            -0.4999999999999999,
        ],
        [
            -0.5878048780487806,
            -0.5878048780487806,
            -0.5878048780487806,
            -0.5878048780487806,
            -0.5878048780487806,
            -0.8142857142857146,
            -0.5878048780487803,
            -0.5878048780487806,
            -0.5878048780487806,
            -0.5376811594202896,
            -0.4999999999999998,
        ],
        [
            -0.5095238095238094,
            -0.5108527131782944,
            -0.5095238095238094,
            -0.5095238095238095,
            -0.5878048780487806,
            -0.8277777777777782,
            -0.5878048780487805,
            -0.5095238095238094,
            -0.5095238095238094,
            -0.5108527131782944,
            -0.49999999999999983,
        ],
        [
            -0.3793103448275859,
            -0.3653846153846151,
            -0.3793103448275859,
            -0.3892655367231636,
            -0.43333333333333324,
            -0.47301587301587306,
            -0.43333333333333324,
            -0.3892655367231635,
            -0.3793103448275859,
            -0.3653846153846151,
            -0.3793103448275859,
        ],
        [
            -0.20967741935483863,
            -0.20967741935483863,
            -0.20967741935483863,
            -0.2216931216931216,
            -0.2535353535353534,
            -0.21954022988505742,
            -0.25353535353535345,
            -0.22169312169312153,
            -0.20967741935483863,
            -0.20967741935483863,
            -0.20967741935483863,
        ],
        [
            -1.3552527156068805e-19,
            -8.421927589842756e-18,
            -1.459720112434911e-17,
            -1.4117215787571674e-19,
            -8.421927589842756e-18,
            -1.3552527156068805e-19,
            -1.6133960900081914e-19,
            1.4314856808597676e-17,
            -1.4117215787571674e-19,
            -8.421927589842756e-18,
            -1.3552527156068805e-19,
        ],
        [
            0.20967741935483894,
            0.2535353535353537,
            0.22888888888888909,
            0.21954022988505767,
            0.21954022988505767,
            0.21954022988505767,
            0.2535353535353538,
            0.22169312169312186,
            0.20967741935483894,
            0.20967741935483894,
            0.20967741935483894,
        ],
        [
            0.37931034482758635,
            0.40595238095238106,
            0.4742424242424244,
            0.47301587301587317,
            0.43846153846153857,
            0.4730158730158732,
            0.43333333333333346,
            0.389265536723164,
            0.37931034482758635,
            0.3653846153846155,
            0.37931034482758635,
        ],
        [
            0.49999999999999994,
            0.5376811594202899,
            0.6725490196078431,
            0.8277777777777778,
            0.8142857142857144,
            0.8277777777777778,
            0.5878048780487806,
            0.5095238095238096,
            0.5095238095238096,
            0.5108527131782946,
            0.5095238095238096,
        ],
        [
            0.5,
            0.5376811594202899,
            0.6483870967741935,
            0.8142857142857144,
            0.8142857142857144,
            0.8142857142857144,
            0.5878048780487805,
            0.5878048780487806,
            0.5878048780487806,
            0.5878048780487806,
            0.5878048780487806,
        ],
        [
            0.5,
            0.5376811594202899,
            0.6725490196078431,
            0.8277777777777778,
            0.8142857142857144,
            0.8333333333333333,
            0.814285714285714,
            0.827777777777778,
            0.8277777777777778,
            0.8142857142857144,
            0.8333333333333333,
        ],
    ];

    const SKFUZZY_PD: [[f64; 11]; 11] = [
        [
            -0.8333333333333337,
            -0.8142857142857146,
            -0.8277777777777782,
            -0.8277777777777781,
            -0.8142857142857146,
            -0.8333333333333337,
            -0.5878048780487805,
            -0.5095238095238096,
            -0.3793103448275859,
            -0.20967741935483863,
            -1.3552527156068805e-19,
        ],
        [
            -0.8142857142857146,
            -0.8142857142857146,
            -0.8142857142857146,
            -0.6483870967741937,
            -0.5878048780487806,
            -0.5878048780487806,
            -0.34590163934426227,
            -0.3010582010582009,
            -0.15277777777777762,
            -1.459375790098629e-17,
            0.20967741935483872,
        ],
        [
            -0.8277777777777782,
            -0.8142857142857146,
            -0.8277777777777782,
            -0.6725490196078433,
            -0.5376811594202896,
            -0.5095238095238094,
            -0.3010582010582009,
            -0.13502824858757057,
            7.934207442398518e-17,
            0.1527777777777778,
            0.37931034482758635,
        ],
        [
            -0.8277777777777781,
            -0.6483870967741937,
            -0.6725490196078433,
            -0.4742424242424242,
            -0.4059523809523806,
            -0.3793103448275859,
            -0.15277777777777762,
            1.4056760887022543e-16,
            0.13502824858757073,
            0.30105820105820114,
            0.5095238095238096,
        ],
        [
            -0.8142857142857146,
            -0.5878048780487806,
            -0.5376811594202896,
            -0.4059523809523806,
            -0.2535353535353534,
            -0.20967741935483863,
            5.310276799079156e-17,
            0.15277777777777793,
            0.30105820105820114,
            0.34590163934426227,
            0.5878048780487806,
        ],
        [
            -0.8333333333333337,
            -0.5878048780487806,
            -0.5095238095238094,
            -0.3793103448275859,
            -0.20967741935483863,
            -1.3552527156068805e-19,
            0.20967741935483894,
            0.37931034482758635,
            0.5095238095238096,
            0.5878048780487806,
            0.8333333333333333,
        ],
        [
            -0.5878048780487805,
            -0.34590163934426227,
            -0.3010582010582009,
            -0.15277777777777762,
            5.310276799079156e-17,
            0.20967741935483894,
            0.2535353535353538,
            0.40595238095238106,
            0.53768115942029,
            0.5878048780487805,
            0.814285714285714,
        ],
        [
            -0.5095238095238096,
            -0.3010582010582009,
            -0.13502824858757057,
            1.4056760887022543e-16,
            0.15277777777777793,
            0.37931034482758635,
            0.40595238095238106,
            0.47424242424242435,
            0.6725490196078431,
            0.6483870967741934,
            0.827777777777778,
        ],
        [
            -0.3793103448275859,
            -0.15277777777777762,
            7.934207442398518e-17,
            0.13502824858757073,
            0.30105820105820114,
            0.5095238095238096,
            0.53768115942029,
            0.6725490196078431,
            0.8277777777777778,
            0.8142857142857144,
            0.8277777777777778,
        ],
        [
            -0.20967741935483863,
            -1.459375790098629e-17,
            0.1527777777777778,
            0.30105820105820114,
            0.34590163934426227,
            0.5878048780487806,
            0.5878048780487805,
            0.6483870967741934,
            0.8142857142857144,
            0.8142857142857144,
            0.8142857142857144,
        ],
        [
            -1.3552527156068805e-19,
            0.20967741935483872,
            0.37931034482758635,
            0.5095238095238096,
            0.5878048780487806,
            0.8333333333333333,
            0.814285714285714,
            0.827777777777778,
            0.8277777777777778,
            0.8142857142857144,
            0.8333333333333333,
        ],
    ];

    /// Off-lattice spot values `(rules, e_n, ė_n, skfuzzy u_n)`.
    const SKFUZZY_SPOTS: [(Rules, f64, f64, f64); 16] = [
        (Rules::Paper, 0.13, -0.37, 0.1524558375050345),
        (Rules::Paper, 0.61, 0.08, 0.6916546083674107),
        (Rules::Paper, -0.92, 0.44, -0.6962422744128565),
        (Rules::Paper, 0.3, 0.3, 0.3292929292929293),
        (Rules::Paper, 0.05, 0.0, 0.06674347158218127),
        (Rules::Paper, -0.27, 0.71, -0.2660205062479971),
        (Rules::Paper, 0.999, -0.999, 0.5000099331744026),
        (Rules::Paper, 0.01, 0.02, 0.014823614110871165),
        (Rules::Pd, 0.13, -0.37, -0.16524373450839908),
        (Rules::Pd, 0.61, 0.08, 0.5114907426385189),
        (Rules::Pd, -0.92, 0.44, -0.4035178696566209),
        (Rules::Pd, 0.3, 0.3, 0.34590163934426227),
        (Rules::Pd, 0.05, 0.0, 0.06651376146788991),
        (Rules::Pd, -0.27, 0.71, 0.27990872362711366),
        (Rules::Pd, 0.999, -0.999, -1.8842507885131907e-18),
        (Rules::Pd, 0.01, 0.02, 0.028691828743821927),
    ];

    #[test]
    fn memberships_are_the_five_triangles() {
        // (x, memberships LN SN M SP LP)
        let cases = [
            (-1.0, [1.0, 0.0, 0.0, 0.0, 0.0]),
            (-2.0, [1.0, 0.0, 0.0, 0.0, 0.0]),
            (-0.75, [0.5, 0.5, 0.0, 0.0, 0.0]),
            (-0.5, [0.0, 1.0, 0.0, 0.0, 0.0]),
            (-0.1, [0.0, 0.2, 0.8, 0.0, 0.0]),
            (0.0, [0.0, 0.0, 1.0, 0.0, 0.0]),
            (0.3, [0.0, 0.0, 0.4, 0.6, 0.0]),
            (0.9, [0.0, 0.0, 0.0, 0.2, 0.8]),
            (1.0, [0.0, 0.0, 0.0, 0.0, 1.0]),
            (7.0, [0.0, 0.0, 0.0, 0.0, 1.0]),
            (f64::NAN, [0.0; 5]),
        ];
        for (x, want) in cases {
            let got = memberships(x);
            for (g, w) in got.iter().zip(want) {
                assert!((g - w).abs() < 1e-15, "x = {x}: {got:?} vs {want:?}");
            }
        }
        assert_eq!(evaluate(Rules::Pd, f64::NAN, 0.3), 0.0);
    }

    #[test]
    fn tables_are_as_specified() {
        let names = ["HN", "N", "Z", "P", "HP"];
        let row = |t: &Table, i: usize| {
            t[i].iter()
                .map(|k| names[*k as usize])
                .collect::<Vec<_>>()
                .join(" ")
        };
        // Rows ė = LN SN M SP LP, columns e = LN SN M SP LP.
        let paper = [
            "HN N Z P P",
            "HN N Z HP HP",
            "HN HN Z HP HP",
            "HN N Z P HP",
            "N N Z P HP",
        ];
        let pd = [
            "HN HN HN N Z",
            "HN HN N Z P",
            "HN N Z P HP",
            "N Z P HP HP",
            "Z P HP HP HP",
        ];
        for i in 0..5 {
            assert_eq!(row(&PAPER_TABLE, i), paper[i]);
            assert_eq!(row(&PD_TABLE, i), pd[i]);
        }
    }

    /// The closed-form centroid against brute-force midpoint integration of the aggregate.
    #[test]
    fn centroid_is_exact() {
        let cases: [[f64; 5]; 7] = [
            [0.0, 0.0, 1.0, 0.0, 0.0],
            [0.3, 0.0, 0.0, 0.0, 0.9],
            [0.0, 0.2, 0.7, 0.0, 0.0],
            [0.1, 0.4, 0.4, 0.35, 0.05],
            [1.0, 1.0, 1.0, 1.0, 1.0],
            [0.0, 0.0, 0.0, 0.6, 0.6],
            [0.25, 0.75, 0.5, 0.0, 0.0],
        ];
        for alpha in cases {
            let n = 200_000;
            let (mut area, mut moment) = (0.0, 0.0);
            for i in 0..n {
                let u = -1.0 + (i as f64 + 0.5) * 2.0 / n as f64;
                let m = memberships(u);
                let y = (0..5).map(|k| alpha[k].min(m[k])).fold(0.0, f64::max);
                area += y;
                moment += y * u;
            }
            let want = moment / area;
            let got = centroid(&alpha);
            assert!((got - want).abs() < 1e-8, "{alpha:?}: {got} vs {want}");
        }
        assert_eq!(centroid(&[0.0; 5]), 0.0);
    }

    #[test]
    fn surfaces_match_scikit_fuzzy() {
        let mut worst = 0.0_f64;
        for (rules, table) in [(Rules::Paper, &SKFUZZY_PAPER), (Rules::Pd, &SKFUZZY_PD)] {
            let s = surface(rules, 11);
            assert_eq!(s.len(), 121);
            for (index, (e, de, u)) in s.iter().enumerate() {
                let (i, j) = (index / 11, index % 11);
                assert!((e - (-1.0 + 0.2 * i as f64)).abs() < 1e-12);
                assert!((de - (-1.0 + 0.2 * j as f64)).abs() < 1e-12);
                let diff = (u - table[i][j]).abs();
                worst = worst.max(diff);
                assert!(
                    diff <= 0.01,
                    "{rules:?} e={e} de={de}: {u} vs {}",
                    table[i][j]
                );
            }
        }
        for (rules, e, de, want) in SKFUZZY_SPOTS {
            let diff = (evaluate(rules, e, de) - want).abs();
            worst = worst.max(diff);
            assert!(
                diff <= 0.01,
                "{rules:?} ({e}, {de}): {} vs {want}",
                evaluate(rules, e, de)
            );
        }
        println!("worst difference from scikit-fuzzy: {worst:.1e}");
        assert_eq!(
            surface(Rules::Pd, 1),
            vec![(0.0, 0.0, evaluate(Rules::Pd, 0.0, 0.0))]
        );
        assert!(surface(Rules::Pd, 0).is_empty());
    }

    #[test]
    fn pd_surface_is_odd() {
        for (e, de, u) in surface(Rules::Pd, 41) {
            let mirrored = evaluate(Rules::Pd, -e, -de);
            assert!(
                (u + mirrored).abs() < 1e-12,
                "({e}, {de}): {u} vs {mirrored}"
            );
        }
    }

    fn input(pitch: f64, rate: f64, active: bool) -> Input {
        Input {
            pitch_rad: pitch,
            pitch_rate_radps: rate,
            dt_secs: 1e-3,
            active,
            ..Input::default()
        }
    }

    #[test]
    fn step_scales_and_saturates() {
        let mut f = Fuzzy::new(false, Some("pd"), &config()).unwrap();
        f.pitch_ref_rad = 0.01;
        f.u_scale = 2.0;
        // (pitch, rate, expected torque)
        let cases = [
            (0.03, 0.4, 2.0 * evaluate(Rules::Pd, 0.1, 0.2)),
            (-0.05, 0.0, 2.0 * evaluate(Rules::Pd, -0.3, 0.0)),
            (0.5, 5.0, 1.0), // 2 · 0.833 saturates at the 1 N·m limit
            (-0.5, -5.0, -1.0),
        ];
        for (pitch, rate, want) in cases {
            let got = f.step(&input(pitch, rate, true));
            assert!(
                (got - want).abs() < 1e-12,
                "({pitch}, {rate}): {got} vs {want}"
            );
        }
    }

    #[test]
    fn pdi_anti_windup_stops_the_integrator_in_saturation() {
        // A large constant error saturates the PD part alone (2 · 0.83 N·m > 1 N·m); without
        // anti-windup the integrator would grow for the whole second and hold the output
        // saturated after the error reverses.
        let mut f = Fuzzy::new(true, Some("pd"), &config()).unwrap();
        f.ki = 10.0;
        f.u_scale = 2.0;
        for _ in 0..1000 {
            f.step(&input(1.0, 0.0, true));
        }
        assert!(
            f.integral.abs() < 1e-9,
            "integrated while saturated: {}",
            f.integral
        );
        let out = f.step(&input(-0.01, 0.0, true));
        assert!(out < 0.0, "output stuck by windup: {out}");
    }

    #[test]
    fn pdi_integrator_bound_and_integral_action() {
        let mut f = Fuzzy::new(true, Some("pd"), &config()).unwrap();
        f.u_scale = 0.0; // the integral alone
        f.ki = 2.0;
        f.i_max_nm = 0.3;
        let first = f.step(&input(0.05, 0.0, true));
        assert!((first - 2.0 * 0.05 * 1e-3).abs() < 1e-15, "{first}");
        for _ in 0..100_000 {
            f.step(&input(0.05, 0.0, true));
        }
        assert!((f.ki * f.integral - 0.3).abs() < 1e-12);
        f.reset();
        assert_eq!(f.step(&input(0.0, 0.0, true)), 0.0);
    }

    #[test]
    fn pdi_shadow_tracks_the_applied_torque() {
        let mut f = Fuzzy::new(true, Some("paper"), &config()).unwrap();
        let applied = 0.2;
        let mut out = 0.0;
        for _ in 0..2000 {
            out = f.step(&Input {
                applied_torque_nm: applied,
                ..input(0.001, 0.0, false)
            });
        }
        assert!(
            (out - applied).abs() < 1e-3 * applied,
            "shadow {out} vs applied {applied}"
        );
    }

    #[test]
    fn closed_loops_on_the_nonlinear_model() {
        // (with integral?, preset, start pitch [rad], |pitch| bound over the last 5 of 30 s)
        // All balance the robot from up to 0.2 rad with the 1 N·m limit. Like any pitch-only
        // controller they do not hold the cart: with `pd` it creeps away at a slowly growing
        // speed (0.11 → 0.25 m/s over 30 s from 0.1 rad); `paper` settles through a decaying
        // oscillation and drifts less.
        let cases = [
            (false, "pd", 0.05, 1e-3),
            (false, "pd", 0.2, 2e-3),
            (true, "pd", 0.1, 1e-3),
            (true, "pd", 0.2, 1e-3),
            (false, "paper", 0.1, 1e-3),
            (false, "paper", 0.2, 1e-3),
            (true, "paper", 0.1, 1e-3),
            (true, "paper", 0.2, 1e-3),
        ];
        for (with_integral, preset, pitch0, bound) in cases {
            let mut f = Fuzzy::new(with_integral, Some(preset), &config()).unwrap();
            let t = simulate(&mut f, 1e3, 30.0, [0.0, 0.0, pitch0, 0.0]);
            let name = format!("{} {preset} from {pitch0} rad", f.algo());
            describe(&name, &t);
            assert_eq!(t.fell_at_s, None, "{name}");
            assert!(t.worst(2, 0.0, 30.0) <= pitch0 + 1e-9, "{name}: overshoot");
            let late = t.worst(2, 25.0, 30.0);
            assert!(late < bound, "{name}: |pitch| {late} over the last 5 s");
            assert!(t.worst_torque_nm() <= 1.0, "{name}");
        }
    }

    #[test]
    fn step_is_fast() {
        for with_integral in [false, true] {
            let mut f = Fuzzy::new(with_integral, Some("paper"), &config()).unwrap();
            let n = 200_000;
            let start = std::time::Instant::now();
            let mut sum = 0.0;
            for i in 0..n {
                let x = (i as f64 * 0.000_37).sin();
                sum += f.step(&input(0.15 * x, 1.5 * (i as f64 * 0.000_91).cos(), true));
            }
            let per_step_ns = start.elapsed().as_nanos() as f64 / n as f64;
            println!("{}: {per_step_ns:.0} ns per step ({sum})", f.algo());
            assert!(per_step_ns < 5_000.0, "{per_step_ns} ns per step");
        }
    }

    #[test]
    fn bad_params_change_nothing() {
        let mut f = Fuzzy::new(false, Some("paper"), &config()).unwrap();
        let mut pdi = Fuzzy::new(true, Some("paper"), &config()).unwrap();
        // (on fuzzy-pdi?, key, value, text the error must contain)
        for (on_pdi, key, value, needle) in [
            (false, "ki", ParamValue::Number(1.0), "fuzzy-pdi"),
            (false, "e_scale", ParamValue::Number(-1.0), "e_scale"),
            (
                false,
                "rules",
                ParamValue::Text("table".into()),
                "paper, pd",
            ),
            (false, "kp", ParamValue::Number(1.0), "u_scale"),
            (true, "ki", ParamValue::Number(f64::NAN), "ki"),
            (true, "tracking_s", ParamValue::Number(0.0), "tracking_s"),
            (true, "kd", ParamValue::Number(1.0), "tracking_s"),
        ] {
            let c = if on_pdi { &mut pdi } else { &mut f };
            let before = c.params();
            let err = c.set(key, &value).expect_err(key).to_string();
            assert!(err.contains(needle), "{key}={value}: {err}");
            assert_eq!(before, c.params());
        }
        let keys: Vec<&str> = f.params().iter().map(|(k, _)| *k).collect();
        assert_eq!(keys, KEYS_PD);
        let keys: Vec<&str> = pdi.params().iter().map(|(k, _)| *k).collect();
        assert_eq!(keys, KEYS_PDI);
        f.set("rules", &ParamValue::Text("pd".into())).unwrap();
        assert_eq!(f.rules(), Rules::Pd);
        assert!(Fuzzy::new(true, Some("fast"), &config())
            .unwrap_err()
            .to_string()
            .contains("fuzzy-pdi preset"));
    }
}
