//! The pure simulation of one run: the nonlinear cart–pendulum integrated with classic RK4
//! (`substeps` steps per tick), wheel-torque saturation, scheduled pushes and falls.
//!
//! A fall (|pitch| ≥ π/2) is final: the body lies on the ground, so the state freezes with
//! the pitch at ±π/2 and zero velocities, and no torque is applied any more.

use std::f64::consts::FRAC_PI_2;

use balance_types::config::Push;
use balance_types::model::ix;
use balance_types::{Config, RobotModel, StateVec};

/// One classic fourth-order Runge–Kutta step of length `h` with constant force `u_n`.
pub fn rk4(model: &RobotModel, s: &StateVec, u_n: f64, h: f64) -> StateVec {
    let add = |a: &StateVec, k: &StateVec, f: f64| {
        [
            a[0] + f * k[0],
            a[1] + f * k[1],
            a[2] + f * k[2],
            a[3] + f * k[3],
        ]
    };
    let k1 = model.derivative(s, u_n);
    let k2 = model.derivative(&add(s, &k1, h / 2.0), u_n);
    let k3 = model.derivative(&add(s, &k2, h / 2.0), u_n);
    let k4 = model.derivative(&add(s, &k3, h), u_n);
    let mut out = *s;
    for i in 0..4 {
        out[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    out
}

#[derive(Debug, Clone)]
pub struct Sim {
    model: RobotModel,
    state: StateVec,
    substeps: u32,
    tick_secs: f64,
    max_torque_nm: f64,
    /// Pushes sorted by time; `next_push` indexes the first not yet applied.
    pushes: Vec<Push>,
    next_push: usize,
    fallen_at_tick: Option<u64>,
}

impl Sim {
    pub fn new(config: &Config) -> Self {
        let init = &config.plant.initial;
        let mut pushes = config.plant.pushes.clone();
        pushes.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        Self {
            model: config.model,
            state: [init.x_m, init.v_mps, init.pitch_rad, init.pitch_rate_radps],
            substeps: config.plant.substeps,
            tick_secs: config.tick_nanos() as f64 * 1e-9,
            max_torque_nm: config.plant.max_torque_nm,
            pushes,
            next_push: 0,
            fallen_at_tick: None,
        }
    }

    pub fn state(&self) -> &StateVec {
        &self.state
    }

    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    pub fn fallen_at_tick(&self) -> Option<u64> {
        self.fallen_at_tick
    }

    /// Clamps a requested torque to the motor limit.
    pub fn saturate(&self, torque_nm: f64) -> f64 {
        torque_nm.clamp(-self.max_torque_nm, self.max_torque_nm)
    }

    /// Applies every scheduled push due by simulated time `t_secs`; returns their sum [N·s].
    pub fn apply_due_pushes(&mut self, t_secs: f64) -> f64 {
        let mut total = 0.0;
        while let Some(push) = self.pushes.get(self.next_push) {
            if push.at_s > t_secs + 1e-12 {
                break;
            }
            total += push.impulse_ns;
            self.next_push += 1;
        }
        if total != 0.0 {
            self.push(total);
        }
        total
    }

    /// An immediate impulse [N·s] on the body's centre of mass (ignored once fallen).
    pub fn push(&mut self, impulse_ns: f64) {
        if self.fallen_at_tick.is_none() {
            self.model.apply_impulse(&mut self.state, impulse_ns);
        }
    }

    /// Puts the robot back upright (or at `pitch_rad`) at rest, as after a reset.
    pub fn reset(&mut self, pitch_rad: f64) {
        self.state = [0.0, 0.0, pitch_rad, 0.0];
        self.fallen_at_tick = None;
    }

    /// Integrates one tick (`tick`, the index of the tick being integrated) with the given
    /// wheel torque, already saturated. Returns the torque actually applied (0 once fallen).
    pub fn step(&mut self, tick: u64, torque_nm: f64) -> f64 {
        if self.fallen_at_tick.is_some() {
            return 0.0;
        }
        let u_n = torque_nm / self.model.wheel_radius_m;
        let h = self.tick_secs / self.substeps as f64;
        for _ in 0..self.substeps {
            self.state = rk4(&self.model, &self.state, u_n, h);
            if self.state[ix::PITCH].abs() >= FRAC_PI_2 {
                self.state[ix::PITCH] = FRAC_PI_2.copysign(self.state[ix::PITCH]);
                self.state[ix::V] = 0.0;
                self.state[ix::PITCH_RATE] = 0.0;
                self.fallen_at_tick = Some(tick + 1);
                break;
            }
        }
        torque_nm
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Without friction and torque the mechanical energy is conserved. RK4 at 1 kHz with 4
    /// substeps (the plant's default step) must keep the relative drift below 1e-8 over 10 s,
    /// both for a fast swing near upright and for the hanging pendulum's many oscillations.
    #[test]
    fn energy_is_conserved_without_friction_and_torque() {
        let model = RobotModel {
            friction_nspm: 0.0,
            ..RobotModel::default()
        };
        let h = 1e-3 / 4.0;
        for (start, steps) in [
            ([0.0, 0.3, 0.0, 2.0], 40_000),
            ([0.0, 0.0, std::f64::consts::PI - 0.5, 0.0], 40_000),
        ] {
            let mut s: StateVec = start;
            let e0 = model.energy(&s);
            for _ in 0..steps {
                s = rk4(&model, &s, 0.0, h);
            }
            let e1 = model.energy(&s);
            assert!(
                ((e1 - e0) / e0.abs()).abs() < 1e-8,
                "from {start:?}: energy {e0} -> {e1}"
            );
        }
    }

    #[test]
    fn fall_is_detected_and_final() {
        let mut config = Config::default_config();
        config.plant.initial.pitch_rad = 0.3;
        let mut sim = Sim::new(&config);
        let mut tick = 0;
        while sim.fallen_at_tick().is_none() && tick < 10_000 {
            sim.step(tick, 0.0);
            tick += 1;
        }
        assert!(sim.fallen_at_tick().is_some());
        assert_eq!(sim.state()[ix::PITCH], FRAC_PI_2);
        assert_eq!(sim.step(tick, 0.5), 0.0, "no torque once fallen");
    }

    #[test]
    fn pushes_fire_once_in_order() {
        let mut config = Config::default_config();
        config.plant.initial.pitch_rad = 0.0;
        config.plant.pushes = vec![
            Push {
                at_s: 0.5,
                impulse_ns: 0.1,
            },
            Push {
                at_s: 0.2,
                impulse_ns: -0.1,
            },
        ];
        let mut sim = Sim::new(&config);
        assert_eq!(sim.apply_due_pushes(0.1), 0.0);
        assert_eq!(sim.apply_due_pushes(0.2), -0.1);
        assert_eq!(sim.apply_due_pushes(0.3), 0.0);
        assert_eq!(sim.apply_due_pushes(0.6), 0.1);
        assert_eq!(sim.apply_due_pushes(9.0), 0.0);
    }
}
