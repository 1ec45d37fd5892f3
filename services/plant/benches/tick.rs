//! Criterion micro-benchmarks of the plant's own work per tick, without IPC: one RK4 step of
//! the nonlinear model, and one whole tick (`substeps` RK4 steps with saturation and the fall
//! check) at the default 4 substeps. Run with
//! `cargo bench -p balance-plant --bench tick -- --warm-up-time 1 --measurement-time 2`.

use std::hint::black_box;

use balance_plant::sim::{rk4, Sim};
use balance_types::{Config, RobotModel};
use criterion::{criterion_group, criterion_main, Criterion};

fn benches(c: &mut Criterion) {
    let model = RobotModel::default();
    let state = [0.01, -0.02, 0.05, 0.1];
    c.bench_function("rk4 step", |b| {
        b.iter(|| rk4(black_box(&model), black_box(&state), black_box(3.0), 2.5e-4))
    });

    // Exactly upright at rest with zero torque is an (unstable) equilibrium the integrator
    // holds exactly, so every iteration does the full work and the robot never falls (a
    // fallen plant returns at once, which would time nothing).
    let mut config = Config::default_config();
    config.plant.initial.pitch_rad = 0.0;
    let mut sim = Sim::new(&config);
    let mut k = 0u64;
    c.bench_function("plant tick (4 substeps)", |b| {
        b.iter(|| {
            k += 1;
            black_box(sim.step(k, sim.saturate(black_box(0.0))))
        })
    });
    assert!(
        sim.fallen_at_tick().is_none(),
        "the benchmark's robot fell; it timed nothing"
    );
}

criterion_group!(tick, benches);
criterion_main!(tick);
