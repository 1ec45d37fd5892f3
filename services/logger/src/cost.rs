//! The running cost `J = ∫ (sᵀ Q s + R u²) dt` with s = [x, v, pitch, pitch rate] and u the
//! horizontal force τ / r [N], integrated with one rectangle per tick (the torque is held
//! over a tick; the state is the one at its start). Q and R come from the `[cost]` section of
//! the configuration, so every controller is scored with the same weights.
//!
//! Pure arithmetic: the logger feeds it ticks, this module knows nothing of IPC or Rerun.

use balance_types::config::CostConfig;

/// Q, R and the wheel radius that turns torque into force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostWeights {
    q_diag: [f64; 4],
    r_force: f64,
    wheel_radius_m: f64,
}

impl CostWeights {
    pub fn new(cost: &CostConfig, wheel_radius_m: f64) -> Self {
        Self {
            q_diag: cost.q_diag,
            r_force: cost.r_force,
            wheel_radius_m,
        }
    }

    /// `sᵀ Q s · dt` for the state `[x, v, pitch, pitch rate]` held over `dt_secs`; a
    /// non-finite state (a corrupt sample) contributes nothing rather than poisoning J.
    pub fn state_term(&self, s: [f64; 4], dt_secs: f64) -> f64 {
        let q: f64 = s.iter().zip(self.q_diag).map(|(v, q)| q * v * v).sum();
        if q.is_finite() {
            q * dt_secs
        } else {
            0.0
        }
    }

    /// `R u² · dt` for the wheel torque `torque_nm` held over `dt_secs`.
    pub fn control_term(&self, torque_nm: f64, dt_secs: f64) -> f64 {
        let u = torque_nm / self.wheel_radius_m;
        let c = self.r_force * u * u;
        if c.is_finite() {
            c * dt_secs
        } else {
            0.0
        }
    }
}

/// The state terms of recent ticks, by sequence number, so that a command (which arrives
/// after its tick's state) finds the state part of its tick. Old entries are overwritten.
#[derive(Debug)]
pub struct StateTerms {
    slots: Vec<(u64, f64)>,
}

impl StateTerms {
    /// Room for `ticks` recent ticks; commands further behind than that get no state term.
    pub fn new(ticks: usize) -> Self {
        Self {
            slots: vec![(u64::MAX, 0.0); ticks.max(1)],
        }
    }

    pub fn insert(&mut self, seq: u64, term: f64) {
        let n = self.slots.len();
        self.slots[(seq % n as u64) as usize] = (seq, term);
    }

    pub fn get(&self, seq: u64) -> Option<f64> {
        let n = self.slots.len();
        let (s, term) = self.slots[(seq % n as u64) as usize];
        (s == seq).then_some(term)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn weights() -> CostWeights {
        CostWeights::new(&CostConfig::default(), 0.0316)
    }

    /// Each case: state, torque, dt and the expected sᵀQs·dt and Ru²·dt with the defaults
    /// (Q = diag(0, 0, 10, 100), R = 0.001 on u = τ / 0.0316 m).
    #[test]
    fn terms_use_the_paper_weights_on_force() {
        let cases: &[([f64; 4], f64, f64, f64, f64)] = &[
            ([0.0; 4], 0.0, 0.001, 0.0, 0.0),
            ([5.0, -3.0, 0.0, 0.0], 0.0, 0.001, 0.0, 0.0),
            ([0.0, 0.0, 0.1, 0.0], 0.0, 0.001, 10.0 * 0.01 * 0.001, 0.0),
            (
                [0.0, 0.0, 0.0, -2.0],
                0.0,
                0.0001,
                100.0 * 4.0 * 0.0001,
                0.0,
            ),
            (
                [0.0; 4],
                0.0316,
                0.001,
                0.0,
                0.001 * 1.0 * 0.001, // u = 1 N
            ),
            ([0.0, 0.0, f64::NAN, 0.0], f64::INFINITY, 0.001, 0.0, 0.0),
        ];
        let w = weights();
        for (s, torque, dt, state, control) in cases {
            let got = (w.state_term(*s, *dt), w.control_term(*torque, *dt));
            assert!(
                (got.0 - state).abs() < 1e-15 && (got.1 - control).abs() < 1e-15,
                "{s:?} {torque}: {got:?}"
            );
        }
    }

    #[test]
    fn state_terms_keep_only_recent_ticks() {
        let mut terms = StateTerms::new(4);
        for seq in 0..10 {
            terms.insert(seq, seq as f64);
        }
        for (seq, expect) in [
            (9, Some(9.0)),
            (6, Some(6.0)),
            (5, None),
            (0, None),
            (10, None),
        ] {
            assert_eq!(terms.get(seq), expect, "{seq}");
        }
    }
}
