//! What the plant counts during a run and reports at its end.

use serde::Serialize;

/// Loop latencies (state published → active command received) in 1 µs buckets up to
/// 100 ms; longer ones land in the last bucket, and the maximum is kept exactly. Fixed size,
/// so recording allocates nothing.
pub struct LatencyHistogram {
    buckets: Box<[u32; Self::BUCKETS]>,
    count: u64,
    max_nanos: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self {
            buckets: Box::new([0; Self::BUCKETS]),
            count: 0,
            max_nanos: 0,
        }
    }
}

/// Latency percentiles [µs] of a run.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct LatencySummary {
    pub count: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

impl LatencyHistogram {
    const BUCKETS: usize = 100_000;

    #[inline]
    pub fn record(&mut self, nanos: u64) {
        let i = ((nanos / 1_000) as usize).min(Self::BUCKETS - 1);
        self.buckets[i] = self.buckets[i].saturating_add(1);
        self.count += 1;
        self.max_nanos = self.max_nanos.max(nanos);
    }

    /// The smallest bucket upper bound [µs] with at least `q` of the samples at or below it.
    fn quantile_us(&self, q: f64) -> f64 {
        let target = ((self.count as f64) * q).ceil().max(1.0) as u64;
        let mut seen = 0u64;
        for (i, n) in self.buckets.iter().enumerate() {
            seen += *n as u64;
            if seen >= target {
                return (i + 1) as f64;
            }
        }
        self.max_nanos as f64 / 1e3
    }

    pub fn summary(&self) -> Option<LatencySummary> {
        (self.count > 0).then(|| LatencySummary {
            count: self.count,
            p50_us: self.quantile_us(0.5),
            p99_us: self.quantile_us(0.99),
            p999_us: self.quantile_us(0.999),
            max_us: self.max_nanos as f64 / 1e3,
        })
    }
}

/// The plant's part of the run summary (the launcher adds wall time and processes).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PlantSummary {
    pub ticks: u64,
    pub sim_time_s: f64,
    pub mode: String,
    pub rate_hz: f64,
    pub fell: bool,
    /// Simulated time of the fall [s], if it fell.
    pub fell_at_s: Option<f64>,
    pub max_abs_pitch_rad: f64,
    pub final_pitch_rad: f64,
    pub rms_pitch_rad: f64,
    pub final_x_m: f64,
    /// Ticks whose active command did not arrive in time (the last command was held).
    pub deadline_misses: u64,
    /// Commands refused by validation (non-finite, absurd torque, bad name, a tick not yet
    /// published, an impostor's), never applied.
    pub rejected_commands: u64,
    /// Of those, commands under the name of a controller whose live process is another.
    pub impostor_commands: u64,
    /// Lockstep: ticks a shadow controller let `command_timeout_ms` pass (it is then not
    /// waited for until it catches up); 0 in realtime, where shadows are never waited for.
    pub shadow_timeouts: u64,
    /// Ticks without a measurement, and the safe command they got.
    pub starvation: crate::starvation::StarvationStats,
    /// Ticks whose applied torque hit the motor limit.
    pub saturated_ticks: u64,
    /// The controller active at the end (after any swaps and watchdog fail-overs).
    pub active_controller: String,
    /// How often the watchdog replaced the active controller.
    pub watchdog_events: u64,
    /// The last swap of the run (requested or by the watchdog), as `balance status` shows it.
    pub last_swap: Option<crate::authority::SwapRecord>,
    /// Control-plane requests answered, and how many of them were refused.
    pub control_requests: u64,
    pub refused_requests: u64,
    /// Loop latency percentiles (state published → active command received).
    pub latency: Option<LatencySummary>,
    /// CPU time the plant process used, as a share of one core over the run's wall time.
    pub plant_cpu_share: f64,
    pub wall_time_s: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles() {
        let mut h = LatencyHistogram::default();
        for us in 1..=1000u64 {
            h.record(us * 1000 - 500);
        }
        let s = h.summary().unwrap();
        assert_eq!(s.count, 1000);
        assert_eq!(s.p50_us, 500.0);
        assert_eq!(s.p99_us, 990.0);
        assert_eq!(s.p999_us, 999.0);
        assert_eq!(s.max_us, 999.5);
        assert!(LatencyHistogram::default().summary().is_none());
    }
}
