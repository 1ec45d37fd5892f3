//! Criterion micro-benchmarks of one `Controller::step` of each algorithm, so that the cost
//! of a controller in the 1 kHz (or faster) loop is a measured number, not a guess. The
//! plant stays out: this crate must not depend on it. Run with
//! `cargo bench -p balance-controller --bench step -- --warm-up-time 1 --measurement-time 2`.

use std::hint::black_box;

use balance_controller::fuzzy::Fuzzy;
use balance_controller::lqr::Lqr;
use balance_controller::pid::Pid;
use balance_controller::{Controller, Input};
use balance_types::Config;
use criterion::{criterion_group, criterion_main, Criterion};

/// Inputs cycled through by every benchmark: a fixed spread over the operating range
/// (|pitch| ≤ 0.15 rad, |rate| ≤ 1.5 rad/s), so the fuzzy rules fire in varied
/// combinations, at the configured 1 kHz tick (a discrete LQR never redesigns).
fn inputs() -> [Input; 64] {
    std::array::from_fn(|k| {
        let k = k as f64;
        Input {
            x_m: 0.1 * (0.13 * k).sin(),
            v_mps: 0.2 * (0.29 * k).cos(),
            pitch_rad: 0.15 * (0.37 * k).sin(),
            pitch_rate_radps: 1.5 * (0.91 * k).cos(),
            dt_secs: 1e-3,
            applied_torque_nm: 0.0,
            active: true,
        }
    })
}

fn controllers(config: &Config) -> Vec<(&'static str, Box<dyn Controller>)> {
    let fail = |name: &str, e: &dyn std::fmt::Display| -> ! {
        panic!("benchmark controller {name} cannot be built: {e}")
    };
    let pid = Pid::new(Some("paper-50"), config).unwrap_or_else(|e| fail("pid", &e));
    let lqr_pitch =
        Lqr::new(Some("Q1R1-discrete"), config).unwrap_or_else(|e| fail("lqr pitch", &e));
    let lqr_full = Lqr::new(Some("full"), config).unwrap_or_else(|e| fail("lqr full", &e));
    let fuzzy = Fuzzy::new(false, Some("paper"), config).unwrap_or_else(|e| fail("fuzzy", &e));
    let pdi = Fuzzy::new(true, Some("paper"), config).unwrap_or_else(|e| fail("fuzzy-pdi", &e));
    vec![
        ("pid paper-50", Box::new(pid)),
        ("lqr Q1R1-discrete (pitch)", Box::new(lqr_pitch)),
        ("lqr full", Box::new(lqr_full)),
        ("fuzzy paper", Box::new(fuzzy)),
        ("fuzzy-pdi paper", Box::new(pdi)),
    ]
}

fn step(c: &mut Criterion) {
    let config = Config::default_config();
    let inputs = inputs();
    let mut group = c.benchmark_group("step");
    for (name, mut controller) in controllers(&config) {
        let mut k = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                k = (k + 1) % inputs.len();
                controller.step(black_box(&inputs[k]))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, step);
criterion_main!(benches);
