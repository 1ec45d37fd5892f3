//! The comparison's metrics, computed from a recorded trajectory alone (pure arithmetic, no
//! IPC). README.md ("Comparison metrics") states every definition; this file is their
//! implementation and the two must say the same.
//!
//! A trajectory of N ticks has N + 1 rows: row k holds the state at the start of tick k and
//! the torque applied over tick k − 1 (row 0 has none), as the plant records it. Integrals use
//! one rectangle per tick: the state at the start of tick k and the torque applied over it,
//! as the logger's running cost does, so `cost_j` here equals the logger's `/cost/applied`.

use std::path::Path;

use anyhow::{bail, Context, Result};
use balance_logger::cost::CostWeights;
use serde::Serialize;

/// A fall: |pitch| reached this; the plant freezes the state there.
pub const FALL_PITCH_RAD: f64 = std::f64::consts::FRAC_PI_2;

/// The settling band, as a fraction of the peak deviation (MATLAB's `stepinfo` default);
/// never narrower than the scenario's `settling_floor_rad`, because sensor noise keeps the
/// true pitch jittering by about its standard deviation however well a controller does.
pub const SETTLING_FRACTION: f64 = 0.02;

/// The rise-time levels, as fractions of the peak deviation: from 90 % down to 10 %.
pub const RISE_FROM: f64 = 0.9;
pub const RISE_TO: f64 = 0.1;

/// A recorded run, column by column.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    pub seq: Vec<u64>,
    pub t_s: Vec<f64>,
    /// `[x, v, pitch, pitch rate]` at the start of each row's tick.
    pub state: Vec<[f64; 4]>,
    /// The torque applied over the row's previous tick [N·m].
    pub applied_nm: Vec<f64>,
}

impl Trajectory {
    /// Reads the plant's `--trajectory` CSV.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read trajectory {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("trajectory {}", path.display()))
    }

    pub fn parse(text: &str) -> Result<Self> {
        let mut lines = text.lines();
        const HEADER: &str =
            "seq,sim_time_s,x_m,v_mps,pitch_rad,pitch_rate_radps,applied_torque_nm";
        match lines.next() {
            Some(HEADER) => {}
            other => bail!("header is {other:?}, expected {HEADER:?}"),
        }
        let mut t = Trajectory::default();
        for (i, line) in lines.enumerate() {
            let row = i + 2;
            let v: Vec<&str> = line.split(',').collect();
            if v.len() != 7 {
                bail!("line {row} has {} fields, expected 7", v.len());
            }
            let num = |j: usize| -> Result<f64> {
                v[j].parse::<f64>()
                    .with_context(|| format!("line {row}, field {}: {:?}", j + 1, v[j]))
            };
            t.seq.push(
                v[0].parse()
                    .with_context(|| format!("line {row}, seq {:?}", v[0]))?,
            );
            t.t_s.push(num(1)?);
            t.state.push([num(2)?, num(3)?, num(4)?, num(5)?]);
            t.applied_nm.push(num(6)?);
        }
        if t.seq.len() < 2 {
            bail!(
                "{} rows; a run needs at least one tick (two rows)",
                t.seq.len()
            );
        }
        Ok(t)
    }

    pub fn pitch(&self, row: usize) -> f64 {
        self.state[row][2]
    }

    /// Number of ticks (rows − 1).
    pub fn ticks(&self) -> usize {
        self.seq.len() - 1
    }
}

/// What the metrics need to know about the run besides its trajectory.
#[derive(Debug, Clone, Copy)]
pub struct Setup {
    /// Tick length [s].
    pub dt_s: f64,
    /// When the disturbance starts [s]: the first push, or 0 for an initial tilt.
    pub disturbance_at_s: f64,
    pub weights: CostWeights,
    /// The plant's torque limit [N·m]; a tick at it counts as saturated.
    pub max_torque_nm: f64,
    /// The narrowest settling band [rad].
    pub settling_floor_rad: f64,
}

/// One controller's figures. `None` where a figure is undefined (documented per field);
/// CSV writes it empty, JSON `null`, Markdown "—".
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    pub fell: bool,
    /// Simulated time of the first row with |pitch| ≥ π/2 [s].
    pub time_to_fall_s: Option<f64>,
    /// Time from the disturbance after which |pitch| stays within 2 % of the peak
    /// deviation, or within the scenario's floor if that is wider [s]; `None` if it fell or
    /// was still outside the band at the end.
    pub settling_time_s: Option<f64>,
    /// Largest excursion to the side opposite the peak, after the peak, in % of the peak.
    pub overshoot_pct: Option<f64>,
    /// Largest |pitch| from the disturbance on [rad].
    pub peak_pitch_rad: f64,
    /// Time from |pitch| first at or below 90 % of the peak to first at or below 10 %, after
    /// the peak [s]; `None` if it never got to 10 %.
    pub rise_time_s: Option<f64>,
    /// ∫ |pitch| dt [rad·s].
    pub iae_rad_s: f64,
    /// ∫ pitch² dt [rad²·s].
    pub ise_rad2_s: f64,
    /// ∫ τ² dt [N²·m²·s].
    pub effort_nm2_s: f64,
    /// Largest |τ| applied [N·m].
    pub peak_torque_nm: f64,
    /// Ticks at the torque limit, in % of the ticks counted.
    pub saturated_pct: f64,
    /// `J = ∫ (sᵀ Q s + R u²) dt` with the `[cost]` weights.
    pub cost_j: f64,
    /// x at the end minus x at the start [m] (at the fall, if it fell).
    pub final_drift_m: f64,
}

/// The running-cost term of tick `k`: the state at its start, the torque applied over it.
pub fn tick_cost(traj: &Trajectory, setup: &Setup, k: usize) -> f64 {
    setup.weights.state_term(traj.state[k], setup.dt_s)
        + setup
            .weights
            .control_term(traj.applied_nm[k + 1], setup.dt_s)
}

/// Computes every metric of `traj`. After a fall the state is frozen on the ground, so every
/// figure covers the rows (and ticks) before the fall only.
pub fn compute(traj: &Trajectory, setup: &Setup) -> Metrics {
    let rows = traj.seq.len();
    let fall_row = (0..rows).find(|&k| traj.pitch(k).abs() >= FALL_PITCH_RAD);
    // Rows counted: all, or those before the fall; ticks: those that start at such a row.
    let end_row = fall_row.unwrap_or(rows);
    let ticks = end_row.min(traj.ticks());
    let dt = setup.dt_s;

    let (mut iae, mut ise, mut effort, mut cost, mut peak_tau) = (0.0, 0.0, 0.0, 0.0, 0.0f64);
    let mut saturated = 0usize;
    for k in 0..ticks {
        let s = traj.state[k];
        let tau = traj.applied_nm[k + 1];
        iae += s[2].abs() * dt;
        ise += s[2] * s[2] * dt;
        effort += tau * tau * dt;
        cost += tick_cost(traj, setup, k);
        peak_tau = peak_tau.max(tau.abs());
        if tau.abs() >= setup.max_torque_nm * (1.0 - 1e-9) {
            saturated += 1;
        }
    }

    // The disturbance's first row, and the peak deviation from it on (the fall row
    // included, so a fall's peak is π/2).
    let first = (0..end_row)
        .find(|&k| traj.t_s[k] >= setup.disturbance_at_s - dt * 1e-6)
        .unwrap_or(end_row);
    let peak_end = fall_row.map_or(rows, |k| k + 1);
    let (peak_row, peak) =
        (first..peak_end)
            .map(|k| (k, traj.pitch(k)))
            .fold((first, 0.0f64), |best, (k, p)| {
                if p.abs() > best.1.abs() {
                    (k, p)
                } else {
                    best
                }
            });
    // Response figures need a deviation to respond to, and no fall.
    let response = peak != 0.0 && fall_row.is_none();
    let first_at_or_below =
        |fraction: f64| (peak_row..end_row).find(|&k| traj.pitch(k).abs() <= fraction * peak.abs());
    let overshoot_pct = response.then(|| {
        let opposite = (peak_row..end_row)
            .map(|k| -peak.signum() * traj.pitch(k))
            .fold(0.0f64, f64::max);
        100.0 * opposite / peak.abs()
    });
    let rise_time_s = response
        .then(|| {
            Some(traj.t_s[first_at_or_below(RISE_TO)?] - traj.t_s[first_at_or_below(RISE_FROM)?])
        })
        .flatten();
    let settling_time_s = response
        .then(|| {
            let band = (SETTLING_FRACTION * peak.abs()).max(setup.settling_floor_rad);
            let last_out = (first..end_row)
                .rev()
                .find(|&k| traj.pitch(k).abs() > band)?;
            // Still outside the band at the last row: not settled.
            (last_out + 1 < end_row).then(|| traj.t_s[last_out + 1] - traj.t_s[first])
        })
        .flatten();

    let end_state = traj.state[fall_row.unwrap_or(rows - 1)];
    Metrics {
        fell: fall_row.is_some(),
        time_to_fall_s: fall_row.map(|k| traj.t_s[k]),
        settling_time_s,
        overshoot_pct,
        peak_pitch_rad: peak.abs(),
        rise_time_s,
        iae_rad_s: iae,
        ise_rad2_s: ise,
        effort_nm2_s: effort,
        peak_torque_nm: peak_tau,
        saturated_pct: if ticks == 0 {
            0.0
        } else {
            100.0 * saturated as f64 / ticks as f64
        },
        cost_j: cost,
        final_drift_m: end_state[0] - traj.state[0][0],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use balance_types::config::CostConfig;

    const DT: f64 = 0.001;

    /// A trajectory of `ticks` ticks whose pitch is `pitch(t)`, torque `torque(t)`, x = t.
    fn synthetic(
        ticks: usize,
        pitch: impl Fn(f64) -> f64,
        torque: impl Fn(f64) -> f64,
    ) -> Trajectory {
        let mut t = Trajectory::default();
        for k in 0..=ticks {
            let time = k as f64 * DT;
            t.seq.push(k as u64);
            t.t_s.push(time);
            t.state.push([time, 1.0, pitch(time), 0.0]);
            t.applied_nm
                .push(if k == 0 { 0.0 } else { torque(time - DT) });
        }
        t
    }

    fn setup(disturbance_at_s: f64) -> Setup {
        Setup {
            dt_s: DT,
            disturbance_at_s,
            weights: CostWeights::new(
                &CostConfig {
                    q_diag: [0.0, 0.0, 10.0, 100.0],
                    r_force: 0.001,
                },
                0.05,
            ),
            max_torque_nm: 1.0,
            settling_floor_rad: 0.0,
        }
    }

    #[test]
    fn an_exponential_decay_has_stepinfo_figures() {
        let (theta0, tau) = (0.1, 0.2);
        let traj = synthetic(5000, |t| theta0 * (-t / tau).exp(), |_| 0.0);
        let m = compute(&traj, &setup(0.0));
        assert!(!m.fell && m.time_to_fall_s.is_none());
        assert_eq!(m.peak_pitch_rad, theta0);
        assert_eq!(m.overshoot_pct, Some(0.0));
        // 2 % band: e^(−t/τ) = 0.02 at τ·ln 50; 90 % → 10 %: τ·ln 9. Sampled: within a tick.
        let settle = m.settling_time_s.unwrap();
        assert!((settle - tau * 50f64.ln()).abs() <= DT, "{settle}");
        let rise = m.rise_time_s.unwrap();
        assert!((rise - tau * 9f64.ln()).abs() <= DT, "{rise}");
        // ∫ θ0 e^(−t/τ) dt over 5 s; the left rectangles add about θ0·dt/2.
        let iae = theta0 * tau * (1.0 - (-5.0 / tau).exp());
        assert!((m.iae_rad_s - iae).abs() < theta0 * DT, "{}", m.iae_rad_s);
        let ise = theta0 * theta0 * tau / 2.0;
        assert!(
            (m.ise_rad2_s - ise).abs() < theta0 * theta0 * DT,
            "{}",
            m.ise_rad2_s
        );
        assert_eq!(m.final_drift_m, 5.0);
    }

    #[test]
    fn a_damped_oscillation_overshoots_by_its_first_opposite_peak() {
        let (theta0, a, b) = (0.1, 2.0, 10.0);
        let traj = synthetic(5000, |t| theta0 * (-a * t).exp() * (b * t).cos(), |_| 0.0);
        let m = compute(&traj, &setup(0.0));
        // The first opposite extremum of e^(−at)·cos(bt): tan(bt) = −a/b, bt in (π/2, π).
        let t1 = (std::f64::consts::PI - (a / b).atan()) / b;
        let expect = 100.0 * (-a * t1).exp() * (b * t1).cos().abs();
        let got = m.overshoot_pct.unwrap();
        assert!((got - expect).abs() < 0.05, "{got} vs {expect}");
    }

    #[test]
    fn a_push_is_measured_from_the_push() {
        // Upright until 1 s, then a bump of 0.05 rad that decays.
        let traj = synthetic(
            5000,
            |t| {
                if t < 1.0 {
                    0.0
                } else {
                    0.05 * (t - 1.0) / 0.05 * (-(t - 1.0) / 0.05).exp() * std::f64::consts::E
                }
            },
            |_| 0.0,
        );
        let m = compute(&traj, &setup(1.0));
        assert!(
            (m.peak_pitch_rad - 0.05).abs() < 1e-6,
            "{}",
            m.peak_pitch_rad
        );
        let settle = m.settling_time_s.unwrap();
        assert!(settle > 0.05 && settle < 1.0, "{settle}");
    }

    #[test]
    fn a_fall_ends_every_figure_at_the_fall() {
        // Pitch grows linearly to π/2 at 0.5 s, then lies frozen on the ground.
        let traj = synthetic(
            2000,
            |t| (t / 0.5 * FALL_PITCH_RAD).min(FALL_PITCH_RAD),
            |_| 1.0,
        );
        let m = compute(&traj, &setup(0.0));
        assert!(m.fell);
        assert!((m.time_to_fall_s.unwrap() - 0.5).abs() < 1e-9);
        assert_eq!(m.peak_pitch_rad, FALL_PITCH_RAD);
        assert_eq!(m.settling_time_s, None);
        assert_eq!(m.overshoot_pct, None);
        // 500 ticks before the fall, each at full torque.
        assert!((m.effort_nm2_s - 0.5).abs() < 1e-9, "{}", m.effort_nm2_s);
        assert_eq!(m.saturated_pct, 100.0);
        assert!((m.final_drift_m - 0.5).abs() < 1e-9);
    }

    #[test]
    fn the_cost_is_the_logger_s_rectangle_sum() {
        let traj = synthetic(1000, |_| 0.01, |_| 0.1);
        let m = compute(&traj, &setup(0.0));
        // sᵀQs = 10·0.01² (pitch rate 0), R·(τ/r)² = 0.001·(0.1/0.05)², for 1 s.
        let expect = 10.0 * 1e-4 + 0.001 * 4.0;
        assert!((m.cost_j - expect).abs() < 1e-12, "{}", m.cost_j);
        assert!((m.peak_torque_nm - 0.1).abs() < 1e-15);
        // A deviation that never decays never gets within 2 % of itself: not settled.
        assert_eq!(m.settling_time_s, None);
    }

    #[test]
    fn csv_round_trips_and_bad_rows_name_the_line() {
        let text = "seq,sim_time_s,x_m,v_mps,pitch_rad,pitch_rate_radps,applied_torque_nm\n\
                    0,0,0,0,0.1,0,0\n1,0.001,0,0,0.09,0,0.2\n";
        let t = Trajectory::parse(text).unwrap();
        assert_eq!(t.ticks(), 1);
        assert_eq!(t.applied_nm[1], 0.2);
        let e = Trajectory::parse(&text.replace("0.09", "x")).unwrap_err();
        assert!(format!("{e:#}").contains("line 3"), "{e:#}");
        assert!(Trajectory::parse("a,b\n").is_err());
    }
}
