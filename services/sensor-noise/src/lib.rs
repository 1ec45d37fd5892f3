//! The sensor-noise process: turns each true [`PlantState`] into a [`Measurement`] with
//! seeded Gaussian noise, a constant gyro bias and quantisation.
//!
//! Determinism: exactly four normal draws per new tick, in a fixed order (pitch, pitch rate,
//! x, v), from a xoshiro256** generator seeded through SplitMix64, whatever the noise levels.
//! A repeated state (the plant re-sending a tick) gets the cached measurement, not new noise.
//! So the same seed gives a bit-identical measurement stream.

pub mod rng;

use balance_ipc::{Graph, IpcError, Waiter, Wake};
use balance_types::config::{SensorConfig, WaitConfig};
use balance_types::msg::flags;
use balance_types::{services, Domain, Measurement, PlantState};

use rng::Rng;

/// The noise model of one process run.
#[derive(Debug, Clone)]
pub struct Sensor {
    config: SensorConfig,
    rng: Rng,
}

fn quantize(v: f64, quantum: f64) -> f64 {
    if quantum > 0.0 {
        (v / quantum).round() * quantum
    } else {
        v
    }
}

impl Sensor {
    pub fn new(config: SensorConfig, seed: u64) -> Self {
        Self {
            config,
            rng: Rng::seeded(seed),
        }
    }

    /// The measurement of `truth`; advances the generator by four draws.
    pub fn measure(&mut self, truth: &PlantState) -> Measurement {
        let c = &self.config;
        let n = [
            self.rng.normal(),
            self.rng.normal(),
            self.rng.normal(),
            self.rng.normal(),
        ];
        Measurement {
            seq: truth.seq,
            sim_time_nanos: truth.sim_time_nanos,
            tick_nanos: truth.tick_nanos,
            pitch_rad: quantize(
                truth.pitch_rad + c.pitch_std_rad * n[0],
                c.pitch_quantum_rad,
            ),
            pitch_rate_radps: quantize(
                truth.pitch_rate_radps + c.gyro_bias_radps + c.pitch_rate_std_radps * n[1],
                c.pitch_rate_quantum_radps,
            ),
            x_m: quantize(truth.x_m + c.x_std_m * n[2], c.x_quantum_m),
            v_mps: quantize(truth.v_mps + c.v_std_mps * n[3], c.v_quantum_mps),
            applied_torque_nm: truth.applied_torque_nm,
            active: truth.active,
            flags: truth.flags,
            _reserved: 0,
        }
    }
}

/// Counters the process reports when it exits.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SensorStats {
    pub measurements: u64,
    pub repeats: u64,
}

/// Runs the sensor in `domain` until the plant's final tick or a stop request.
pub fn run(domain: &Domain, mut sensor: Sensor, wait: WaitConfig) -> Result<SensorStats, IpcError> {
    let graph = Graph::join(domain, "sensor-noise")?;
    let states = graph.subscriber::<PlantState>(services::STATE, Some(services::STATE_READY))?;
    let out = graph.publisher::<Measurement>(services::MEASUREMENT, services::MEASUREMENT_READY)?;
    let waiter = Waiter::new(wait);
    let mut stats = SensorStats::default();
    let mut last: Option<Measurement> = None;
    loop {
        let truth = match waiter.wait(&states, u64::MAX, || states.try_recv().transpose()) {
            Wake::Ready(r) => r?,
            Wake::Timeout => continue,
            Wake::Stop => break,
        };
        let m = match last {
            Some(prev) if prev.seq == truth.seq => {
                stats.repeats += 1;
                prev
            }
            _ => {
                stats.measurements += 1;
                sensor.measure(&truth)
            }
        };
        out.send(m)?;
        last = Some(m);
        if truth.flags & flags::FINAL != 0 {
            break;
        }
    }
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use balance_types::ControllerName;

    fn truth(seq: u64) -> PlantState {
        PlantState {
            seq,
            sim_time_nanos: seq * 1_000_000,
            tick_nanos: 1_000_000,
            x_m: 0.1,
            v_mps: 0.0,
            pitch_rad: 0.05,
            pitch_rate_radps: -0.2,
            applied_torque_nm: 0.01,
            active: ControllerName::new("pid").unwrap(),
            flags: 0,
            _reserved: 0,
        }
    }

    #[test]
    fn same_seed_same_stream_bit_for_bit() {
        let config = SensorConfig::default();
        let (mut a, mut b, mut c) = (
            Sensor::new(config, 7),
            Sensor::new(config, 7),
            Sensor::new(config, 8),
        );
        let mut differs = false;
        for k in 0..1000 {
            let (ma, mb, mc) = (
                a.measure(&truth(k)),
                b.measure(&truth(k)),
                c.measure(&truth(k)),
            );
            assert_eq!(ma.pitch_rad.to_bits(), mb.pitch_rad.to_bits());
            assert_eq!(ma.v_mps.to_bits(), mb.v_mps.to_bits());
            differs |= ma.pitch_rad != mc.pitch_rad;
        }
        assert!(differs, "different seeds gave the same noise");
    }

    #[test]
    fn noise_statistics_bias_and_quantisation() {
        let config = SensorConfig {
            pitch_std_rad: 0.01,
            gyro_bias_radps: 0.3,
            pitch_rate_std_radps: 0.0,
            x_quantum_m: 0.25,
            ..SensorConfig::default()
        };
        let mut s = Sensor::new(config, 1);
        let n = 20_000;
        let (mut sum, mut sum_sq) = (0.0, 0.0);
        for k in 0..n {
            let m = s.measure(&truth(k));
            let e = m.pitch_rad - 0.05;
            sum += e;
            sum_sq += e * e;
            assert_eq!(m.pitch_rate_radps, -0.2 + 0.3);
            assert_eq!(m.x_m, 0.0, "0.1 m rounds to the 0.25 m grid's 0");
        }
        let mean = sum / n as f64;
        let std = (sum_sq / n as f64 - mean * mean).sqrt();
        assert!(
            mean.abs() < 3.0 * 0.01 / (n as f64).sqrt() * 1.5,
            "mean {mean}"
        );
        assert!((std - 0.01).abs() < 0.0003, "std {std}");
    }
}
