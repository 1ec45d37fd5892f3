//! The robot model: the paper's cart–pendulum (Michigan CTMS form) with its parameters, the
//! nonlinear dynamics the plant integrates, and the linearisation about upright that the
//! controller design tools use.
//!
//! Generalised coordinates `q = (x, φ)`: `x` the axle position [m], `φ` the pitch from upright
//! [rad], positive leaning forward (+x). The body's centre of mass sits at `(x + l sin φ,
//! l cos φ)`. The input is the horizontal force `u` [N] on the cart; the wheels produce it as
//! `u = τ / r`. From the Lagrangian,
//!
//! ```text
//! (M + m) ẍ + m l cos φ · φ̈ − m l sin φ · φ̇² = u − b ẋ
//! m l cos φ · ẍ + (I + m l²) φ̈ − m g l sin φ = 0
//! ```
//!
//! Linearised about `φ = 0` with `p = I (M + m) + M m l²` this is exactly the paper's
//! state-space model (its denominator's `M m²` is a typo for `M m l²`), except for the sign
//! of the pitch rows: the paper (after CTMS) counts `φ` positive the other way, so our `B`
//! has `−m l / p` where the paper has `+m l / p`, and our LQR pitch gains have the opposite
//! sign to the paper's. Magnitudes, poles and costs are identical.
//!
//! Deliberately absent by default: wheel rotational inertia and the motor's reaction torque
//! on the body (the paper's model has neither); `wheel_inertia_kgm2` adds the former.

use serde::{Deserialize, Serialize};

/// The state `[x, ẋ, φ, φ̇]` in SI units.
pub type StateVec = [f64; 4];

/// Index of each component in a [`StateVec`].
pub mod ix {
    pub const X: usize = 0;
    pub const V: usize = 1;
    pub const PITCH: usize = 2;
    pub const PITCH_RATE: usize = 3;
}

/// Physical parameters. Defaults are the paper's values (DESIGN.md); the paper omits the
/// body mass, for which we take 1.0 kg.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotModel {
    /// Cart (wheels) mass M [kg].
    pub cart_mass_kg: f64,
    /// Body (pendulum) mass m [kg]; not given by the paper.
    pub body_mass_kg: f64,
    /// Body moment of inertia about its centre of mass, I [kg·m²].
    pub body_inertia_kgm2: f64,
    /// Viscous friction of the cart, b [N·s/m].
    pub friction_nspm: f64,
    /// Axle to body centre of mass, l [m].
    pub com_height_m: f64,
    /// Gravity g [m/s²].
    pub gravity_mps2: f64,
    /// Wheel radius r [m] (the paper's URDF).
    pub wheel_radius_m: f64,
    /// Rotational inertia of both wheels together about the axle [kg·m²]; it adds
    /// `J / r²` to the cart's effective mass. Zero in the paper's model.
    pub wheel_inertia_kgm2: f64,
}

impl Default for RobotModel {
    fn default() -> Self {
        Self {
            cart_mass_kg: 0.0754,
            body_mass_kg: 1.0,
            body_inertia_kgm2: 0.01094,
            friction_nspm: 0.65,
            com_height_m: 0.157,
            gravity_mps2: 9.8,
            wheel_radius_m: 0.0316,
            wheel_inertia_kgm2: 0.0,
        }
    }
}

/// The continuous linear model `ẋ = A x + B u` about upright, `u` the force [N].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linear4 {
    pub a: [[f64; 4]; 4],
    pub b: [f64; 4],
}

impl RobotModel {
    /// Effective translational mass of the cart, including the wheels' rotation.
    fn cart_mass_eff(&self) -> f64 {
        self.cart_mass_kg + self.wheel_inertia_kgm2 / (self.wheel_radius_m * self.wheel_radius_m)
    }

    /// The mass matrix `M(φ)` of the generalised coordinates `(x, φ)`.
    pub fn mass_matrix(&self, pitch_rad: f64) -> [[f64; 2]; 2] {
        let (m, l) = (self.body_mass_kg, self.com_height_m);
        let c = pitch_rad.cos();
        [
            [self.cart_mass_eff() + m, m * l * c],
            [m * l * c, self.body_inertia_kgm2 + m * l * l],
        ]
    }

    /// Time derivative of the state under the nonlinear dynamics with force `u_n` [N].
    pub fn derivative(&self, s: &StateVec, u_n: f64) -> StateVec {
        let (m, l, g) = (self.body_mass_kg, self.com_height_m, self.gravity_mps2);
        let (sin, _) = s[ix::PITCH].sin_cos();
        let mm = self.mass_matrix(s[ix::PITCH]);
        let w = s[ix::PITCH_RATE];
        let r1 = u_n - self.friction_nspm * s[ix::V] + m * l * sin * w * w;
        let r2 = m * g * l * sin;
        let det = mm[0][0] * mm[1][1] - mm[0][1] * mm[1][0];
        let acc = (mm[1][1] * r1 - mm[0][1] * r2) / det;
        let ang_acc = (mm[0][0] * r2 - mm[1][0] * r1) / det;
        [s[ix::V], acc, w, ang_acc]
    }

    /// Total mechanical energy [J] (kinetic + potential, zero potential at the axle height).
    /// Conserved by the dynamics when friction and force are zero.
    pub fn energy(&self, s: &StateVec) -> f64 {
        let mm = self.mass_matrix(s[ix::PITCH]);
        let (v, w) = (s[ix::V], s[ix::PITCH_RATE]);
        let kinetic = 0.5 * (mm[0][0] * v * v + 2.0 * mm[0][1] * v * w + mm[1][1] * w * w);
        kinetic + self.body_mass_kg * self.gravity_mps2 * self.com_height_m * s[ix::PITCH].cos()
    }

    /// The velocity change caused by a horizontal impulse `impulse_ns` [N·s] at the body's
    /// centre of mass (positive pushes towards +x): `Δq̇ = M(φ)⁻¹ Jᵀ P` with `J = [1, l cos φ]`.
    pub fn apply_impulse(&self, s: &mut StateVec, impulse_ns: f64) {
        let mm = self.mass_matrix(s[ix::PITCH]);
        let gen = [
            impulse_ns,
            impulse_ns * self.com_height_m * s[ix::PITCH].cos(),
        ];
        let det = mm[0][0] * mm[1][1] - mm[0][1] * mm[1][0];
        s[ix::V] += (mm[1][1] * gen[0] - mm[0][1] * gen[1]) / det;
        s[ix::PITCH_RATE] += (mm[0][0] * gen[1] - mm[1][0] * gen[0]) / det;
    }

    /// The linearisation about upright at rest, state `[x, ẋ, φ, φ̇]`, input force `u` [N].
    pub fn linearize(&self) -> Linear4 {
        let (m, l, g, b) = (
            self.body_mass_kg,
            self.com_height_m,
            self.gravity_mps2,
            self.friction_nspm,
        );
        let mc = self.cart_mass_eff();
        let i = self.body_inertia_kgm2;
        let p = i * (mc + m) + mc * m * l * l;
        Linear4 {
            a: [
                [0.0, 1.0, 0.0, 0.0],
                [0.0, -(i + m * l * l) * b / p, -(m * m * g * l * l) / p, 0.0],
                [0.0, 0.0, 0.0, 1.0],
                [0.0, m * l * b / p, m * g * l * (mc + m) / p, 0.0],
            ],
            b: [0.0, (i + m * l * l) / p, 0.0, -m * l / p],
        }
    }

    /// Checks that every parameter is finite and physically meaningful.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("model.cart_mass_kg", self.cart_mass_kg),
            ("model.body_mass_kg", self.body_mass_kg),
            ("model.body_inertia_kgm2", self.body_inertia_kgm2),
            ("model.com_height_m", self.com_height_m),
            ("model.gravity_mps2", self.gravity_mps2),
            ("model.wheel_radius_m", self.wheel_radius_m),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{field} = {v} must be a finite number > 0"));
            }
        }
        for (field, v) in [
            ("model.friction_nspm", self.friction_nspm),
            ("model.wheel_inertia_kgm2", self.wheel_inertia_kgm2),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{field} = {v} must be a finite number >= 0"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linearisation_matches_finite_differences() {
        let model = RobotModel {
            wheel_inertia_kgm2: 1e-5,
            ..RobotModel::default()
        };
        for model in [RobotModel::default(), model] {
            let lin = model.linearize();
            let zero = [0.0; 4];
            let h = 1e-6;
            for j in 0..4 {
                let mut plus = zero;
                let mut minus = zero;
                plus[j] += h;
                minus[j] -= h;
                let (fp, fm) = (model.derivative(&plus, 0.0), model.derivative(&minus, 0.0));
                for i in 0..4 {
                    let fd = (fp[i] - fm[i]) / (2.0 * h);
                    assert!(
                        (fd - lin.a[i][j]).abs() <= 1e-6 * (1.0 + fd.abs()),
                        "A[{i}][{j}]: {fd} vs {}",
                        lin.a[i][j]
                    );
                }
            }
            let (fp, fm) = (model.derivative(&zero, h), model.derivative(&zero, -h));
            for i in 0..4 {
                let fd = (fp[i] - fm[i]) / (2.0 * h);
                assert!((fd - lin.b[i]).abs() <= 1e-6 * (1.0 + fd.abs()), "B[{i}]");
            }
        }
    }

    #[test]
    fn paper_numbers() {
        // p = I (M + m) + M m l² for the paper's parameters and m = 1 kg.
        let lin = RobotModel::default().linearize();
        let p = 0.01094 * 1.0754 + 0.0754 * 0.157 * 0.157;
        assert!((lin.a[3][2] - 9.8 * 0.157 * 1.0754 / p).abs() < 1e-12);
        assert!((lin.b[3] + 0.157 / p).abs() < 1e-12);
    }

    #[test]
    fn impulse_moves_the_centre_of_mass_as_momentum_says() {
        // Linear momentum of the whole robot changes by exactly the impulse.
        let model = RobotModel::default();
        let mut s = [0.0, 0.0, 0.2, 0.0];
        model.apply_impulse(&mut s, 0.1);
        let (m, l) = (model.body_mass_kg, model.com_height_m);
        let momentum = model.cart_mass_kg * s[1] + m * (s[1] + l * s[2].cos() * s[3]);
        assert!((momentum - 0.1).abs() < 1e-12, "{momentum}");
    }

    #[test]
    fn validation_names_the_field() {
        let bad = RobotModel {
            com_height_m: f64::NAN,
            ..RobotModel::default()
        };
        assert!(bad.validate().unwrap_err().contains("model.com_height_m"));
        assert!(RobotModel::default().validate().is_ok());
    }
}
