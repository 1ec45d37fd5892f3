//! Criterion micro-benchmark of one measurement (four normal draws, bias, quantisation).
//! Run with `cargo bench -p balance-sensor-noise --bench measure -- --warm-up-time 1 --measurement-time 2`.

use std::hint::black_box;

use balance_sensor_noise::Sensor;
use balance_types::config::SensorConfig;
use balance_types::{ControllerName, PlantState};
use criterion::{criterion_group, criterion_main, Criterion};

fn benches(c: &mut Criterion) {
    let mut sensor = Sensor::new(
        SensorConfig {
            pitch_quantum_rad: 1e-4,
            ..SensorConfig::default()
        },
        1,
    );
    let truth = PlantState {
        seq: 1,
        sim_time_nanos: 1_000_000,
        tick_nanos: 1_000_000,
        x_m: 0.1,
        v_mps: 0.0,
        pitch_rad: 0.05,
        pitch_rate_radps: -0.2,
        applied_torque_nm: 0.01,
        active: ControllerName::NONE,
        flags: 0,
        _reserved: 0,
    };
    c.bench_function("sensor measure", |b| {
        b.iter(|| black_box(sensor.measure(black_box(&truth))))
    });
}

criterion_group!(measure, benches);
criterion_main!(measure);
