//! PID on the pitch error, as the paper's `U = Kp e + Ki ∫e dt + Kd de/dt` with `e = φ − φ_ref`.
//!
//! - The output is the horizontal force `u` [N] (the unit the paper's gains are read in);
//!   the torque is `r · u`, limited to `±u_max_n · r`.
//! - Derivative: by default `de/dt` is the *measured pitch rate* (the gyro), which has no
//!   derivative kick and no differentiation noise; `derivative = "filtered"` instead
//!   differentiates the measured pitch through a first-order filter with time constant
//!   `d_filter_s` (useful when the rate signal is poor).
//! - Anti-windup by clamping: the integrator stops integrating while the output is saturated
//!   in the direction the error pushes it, and is bounded by `i_max_n` (its force share).
//! - Tracking (bumpless transfer): while in shadow mode the integrator is driven towards the
//!   value at which this controller's output equals the torque actually applied, with time
//!   constant `tracking_s` (Simulink's PID tracking mode); at a swap it then takes over
//!   where the previous controller left off.

use balance_types::config::ParamValue;
use balance_types::Config;

use crate::params::{choice, number, unknown_key, unknown_preset, ParamError};
use crate::{Controller, Input};

/// The paper's four gain sets (Kp, Ki, Kd), and the names they go by.
pub const PRESETS: &[&str] = &["paper-25", "paper-50", "paper-100", "paper-1000"];
const PRESET_GAINS: [(f64, f64, f64); 4] = [
    (25.0, 0.8, 0.1),
    (50.0, 0.8, 0.05),
    (100.0, 0.8, 0.1),
    (1000.0, 0.8, 0.05),
];

const KEYS: &[&str] = &[
    "d_filter_s",
    "derivative",
    "i_max_n",
    "kd",
    "ki",
    "kp",
    "pitch_ref_rad",
    "tracking_s",
    "u_max_n",
];

/// Largest gain accepted; beyond it a gain is a typo, not a design.
const GAIN_MAX: f64 = 1e7;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Derivative {
    MeasuredRate,
    Filtered,
}

#[derive(Debug, Clone)]
pub struct Pid {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    pub pitch_ref_rad: f64,
    pub u_max_n: f64,
    pub i_max_n: f64,
    pub derivative: Derivative,
    pub d_filter_s: f64,
    pub tracking_s: f64,
    wheel_radius_m: f64,
    /// ∫e dt [rad·s].
    integral: f64,
    /// Filtered derivative state and the previous error (filtered mode).
    d_state: f64,
    prev_error: Option<f64>,
    /// The force this controller asked for last tick, for tracking.
    last_u_n: f64,
}

impl Pid {
    /// A PID with the named preset (default `paper-50`) and limits from the plant config.
    pub fn new(preset: Option<&str>, config: &Config) -> Result<Self, ParamError> {
        let preset = preset.unwrap_or("paper-50");
        let index = PRESETS
            .iter()
            .position(|p| *p == preset)
            .ok_or_else(|| unknown_preset("pid", preset, PRESETS))?;
        let (kp, ki, kd) = PRESET_GAINS[index];
        let r = config.model.wheel_radius_m;
        let u_max_n = config.plant.max_torque_nm / r;
        Ok(Self {
            kp,
            ki,
            kd,
            pitch_ref_rad: 0.0,
            u_max_n,
            i_max_n: u_max_n,
            derivative: Derivative::MeasuredRate,
            d_filter_s: 0.002,
            tracking_s: 0.05,
            wheel_radius_m: r,
            integral: 0.0,
            d_state: 0.0,
            prev_error: None,
            last_u_n: 0.0,
        })
    }

    fn derivative_term(&mut self, input: &Input, error: f64) -> f64 {
        match self.derivative {
            Derivative::MeasuredRate => input.pitch_rate_radps,
            Derivative::Filtered => {
                let raw = match self.prev_error {
                    Some(prev) => (error - prev) / input.dt_secs,
                    None => 0.0,
                };
                self.prev_error = Some(error);
                let alpha = input.dt_secs / (self.d_filter_s + input.dt_secs);
                self.d_state += alpha * (raw - self.d_state);
                self.d_state
            }
        }
    }
}

impl Controller for Pid {
    fn algo(&self) -> &'static str {
        "pid"
    }

    fn step(&mut self, input: &Input) -> f64 {
        let dt = input.dt_secs;
        let error = input.pitch_rad - self.pitch_ref_rad;
        if !input.active && self.ki > 0.0 {
            // Back-calculation towards the applied force, using last tick's output.
            let applied_n = input.applied_torque_nm / self.wheel_radius_m;
            self.integral +=
                (applied_n - self.last_u_n) / self.ki * (dt / self.tracking_s).min(1.0);
        }
        let de = self.derivative_term(input, error);
        let pd = self.kp * error + self.kd * de;
        let unsat = pd + self.ki * self.integral;
        let pushes_further =
            (unsat >= self.u_max_n && error > 0.0) || (unsat <= -self.u_max_n && error < 0.0);
        if !pushes_further {
            self.integral += error * dt;
        }
        if self.ki > 0.0 {
            let bound = self.i_max_n / self.ki;
            self.integral = self.integral.clamp(-bound, bound);
        }
        let u = (pd + self.ki * self.integral).clamp(-self.u_max_n, self.u_max_n);
        self.last_u_n = u;
        u * self.wheel_radius_m
    }

    fn reset(&mut self) {
        self.integral = 0.0;
        self.d_state = 0.0;
        self.prev_error = None;
        self.last_u_n = 0.0;
    }

    fn params(&self) -> Vec<(&'static str, ParamValue)> {
        let n = ParamValue::Number;
        vec![
            ("d_filter_s", n(self.d_filter_s)),
            (
                "derivative",
                ParamValue::Text(match self.derivative {
                    Derivative::MeasuredRate => "measured-rate".into(),
                    Derivative::Filtered => "filtered".into(),
                }),
            ),
            ("i_max_n", n(self.i_max_n)),
            ("kd", n(self.kd)),
            ("ki", n(self.ki)),
            ("kp", n(self.kp)),
            ("pitch_ref_rad", n(self.pitch_ref_rad)),
            ("tracking_s", n(self.tracking_s)),
            ("u_max_n", n(self.u_max_n)),
        ]
    }

    fn set(&mut self, key: &str, value: &ParamValue) -> Result<(), ParamError> {
        match key {
            "kp" => self.kp = number(key, value, 0.0, GAIN_MAX)?,
            "ki" => self.ki = number(key, value, 0.0, GAIN_MAX)?,
            "kd" => self.kd = number(key, value, 0.0, GAIN_MAX)?,
            "pitch_ref_rad" => self.pitch_ref_rad = number(key, value, -0.5, 0.5)?,
            "u_max_n" => self.u_max_n = number(key, value, 1e-6, 1e6)?,
            "i_max_n" => self.i_max_n = number(key, value, 0.0, 1e6)?,
            "d_filter_s" => self.d_filter_s = number(key, value, 0.0, 10.0)?,
            "tracking_s" => self.tracking_s = number(key, value, 1e-6, 100.0)?,
            "derivative" => {
                self.derivative = match choice(key, value, &["measured-rate", "filtered"])? {
                    "filtered" => Derivative::Filtered,
                    _ => Derivative::MeasuredRate,
                }
            }
            _ => return Err(unknown_key("pid", key, KEYS)),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pid() -> Pid {
        Pid::new(Some("paper-50"), &Config::default_config()).unwrap()
    }

    fn input(pitch: f64, active: bool) -> Input {
        Input {
            pitch_rad: pitch,
            dt_secs: 1e-3,
            active,
            ..Input::default()
        }
    }

    #[test]
    fn presets_are_the_papers() {
        for (preset, gains) in PRESETS.iter().zip(PRESET_GAINS) {
            let p = Pid::new(Some(preset), &Config::default_config()).unwrap();
            assert_eq!((p.kp, p.ki, p.kd), gains);
        }
        assert!(Pid::new(Some("paper-51"), &Config::default_config())
            .unwrap_err()
            .to_string()
            .contains("paper-50"));
    }

    #[test]
    fn proportional_and_derivative_terms() {
        let mut p = pid();
        p.ki = 0.0;
        let r = p.wheel_radius_m;
        let out = p.step(&Input {
            pitch_rad: 0.01,
            pitch_rate_radps: 0.2,
            dt_secs: 1e-3,
            active: true,
            ..Input::default()
        });
        assert!((out - (50.0 * 0.01 + 0.05 * 0.2) * r).abs() < 1e-15);
    }

    #[test]
    fn anti_windup_stops_the_integrator_in_saturation() {
        // A large constant error saturates the output; without anti-windup the integrator
        // would grow for the whole second and hold the output saturated long after the error
        // reverses. With it, the output leaves saturation on the first tick of the reversal.
        let mut p = pid();
        p.ki = 100.0;
        for _ in 0..1000 {
            p.step(&input(1.0, true));
        }
        assert!(
            p.integral.abs() < 1e-9,
            "integrated while saturated: {}",
            p.integral
        );
        let out = p.step(&input(-0.01, true));
        assert!(out < 0.0, "output stuck by windup: {out}");
    }

    #[test]
    fn integrator_bound() {
        let mut p = pid();
        p.kp = 0.0;
        p.ki = 10.0;
        p.i_max_n = 1.0;
        for _ in 0..100_000 {
            p.step(&input(0.05, true));
        }
        assert!((p.ki * p.integral - 1.0).abs() < 1e-9);
    }

    #[test]
    fn shadow_tracks_the_applied_torque() {
        let mut p = pid();
        let applied = 0.2;
        let mut out = 0.0;
        for _ in 0..2000 {
            out = p.step(&Input {
                applied_torque_nm: applied,
                ..input(0.001, false)
            });
        }
        assert!(
            (out - applied).abs() < 1e-3 * applied,
            "shadow output {out} vs applied {applied}"
        );
    }

    #[test]
    fn bad_params_change_nothing() {
        let mut p = pid();
        for (key, value) in [
            ("kp", ParamValue::Number(f64::NAN)),
            ("kp", ParamValue::Number(-1.0)),
            ("kp", ParamValue::Text("fast".into())),
            ("kpp", ParamValue::Number(1.0)),
            ("derivative", ParamValue::Text("magic".into())),
        ] {
            let before = p.params();
            assert!(p.set(key, &value).is_err(), "{key}={value}");
            assert_eq!(before, p.params());
        }
        p.set("kp", &ParamValue::Number(60.0)).unwrap();
        assert_eq!(p.kp, 60.0);
    }
}
