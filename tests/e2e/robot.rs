//! The robot in 3D (issue 9): a lockstep run saved with `--save` holds the robot's entities
//! under `/robot3d`, and a pose per tick that is the plant's own state — the chassis turned
//! by the trajectory's pitch, the axle at its x, the wheels turned by x / r — plus the
//! applied torque's arrow per tick and a push's arrow for a quarter second. Values are
//! compared with the plant's `--trajectory` CSV, exactly: Rerun stores transforms in `f32`,
//! so the recording must hold `pitch as f32` bit for bit.

use std::path::Path;
use std::time::Duration;

use rerun::dataframe::external::arrow::array::{Array, AsArray};
use rerun::dataframe::external::arrow::datatypes::Float32Type;

use crate::common::*;
use crate::rrd::Recording;

const LIMIT: Duration = Duration::from_secs(120);
const ROOT: &str = "/robot3d";

/// The documented paths of the robot (README, "Rerun entity paths").
const PARTS: [&str; 10] = [
    "",
    "/track",
    "/axle",
    "/axle/chassis",
    "/axle/chassis/push",
    "/axle/wheel_left",
    "/axle/wheel_left/spoke",
    "/axle/wheel_right",
    "/axle/wheel_right/spoke",
    "/axle/torque",
];

/// One row of `--trajectory`: seq, sim_time_s, x, v, pitch, pitch rate, applied torque.
struct Row {
    seq: i64,
    x: f64,
    pitch: f64,
    applied: f64,
}

fn trajectory(path: &Path) -> Vec<Row> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            let n = |i: usize| f[i].parse::<f64>().unwrap();
            Row {
                seq: f[0].parse().unwrap(),
                x: n(2),
                pitch: n(4),
                applied: n(6),
            }
        })
        .collect()
}

/// A batch of `Vec3D`s (translations, arrow vectors and origins).
pub fn vec3s(a: &dyn Array) -> Vec<[f32; 3]> {
    let list = a.as_fixed_size_list();
    (0..list.len())
        .map(|i| {
            let v = list.value(i);
            let v = v.as_primitive::<Float32Type>();
            [v.value(0), v.value(1), v.value(2)]
        })
        .collect()
}

/// A batch of `RotationAxisAngle`s as (axis, angle [rad]).
pub fn rotations(a: &dyn Array) -> Vec<([f32; 3], f32)> {
    let s = a.as_struct();
    let axes = vec3s(s.column_by_name("axis").expect("an axis field").as_ref());
    let angles = s.column_by_name("angle").expect("an angle field");
    let angles = angles.as_primitive::<Float32Type>();
    axes.into_iter()
        .enumerate()
        .map(|(i, axis)| (axis, angles.value(i)))
        .collect()
}

/// The single value of each row, by tick; panics on a row with more or fewer than one.
pub fn one_per_row<T: Clone + std::fmt::Debug>(rows: Vec<(i64, Vec<T>)>) -> Vec<(i64, T)> {
    rows.into_iter()
        .map(|(tick, v)| {
            assert_eq!(v.len(), 1, "tick {tick}: {v:?}");
            (tick, v[0].clone())
        })
        .collect()
}

#[test]
fn robot_follows_the_plant_tick_for_tick() {
    let dir = scratch("robot");
    let (rrd, traj, cfg) = (
        dir.join("run.rrd"),
        dir.join("traj.csv"),
        dir.join("push.toml"),
    );
    // The default configuration with one scheduled push at 1 s.
    let default = run(&["config", "default"], LIMIT);
    assert!(default.status.success());
    let mut text = String::from_utf8(default.stdout).unwrap();
    text.push_str("\n[[plant.pushes]]\nat_s = 1.0\nimpulse_ns = 0.05\n");
    std::fs::write(&cfg, text).unwrap();

    let d = domain("robot");
    let out = run(
        &[
            "launch",
            "--config",
            cfg.to_str().unwrap(),
            "--mode",
            "lockstep",
            "--duration",
            "3",
            "--initial-pitch",
            "0.1",
            "--domain",
            &d,
            "--quiet",
            "--viewer",
            "none",
            "--save",
            rrd.to_str().unwrap(),
            "--trajectory",
            traj.to_str().unwrap(),
        ],
        LIMIT,
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "stderr:\n{stderr}");
    let s = summary(&out);
    assert_eq!(s["logger"]["lost_samples"], 0, "{s}");
    assert_eq!(s["logger"]["file"]["dropped"], 0, "{s}");

    let rows = trajectory(&traj);
    let last = rows.last().unwrap().seq;
    assert_eq!(last, 3000);
    let rec = Recording::open(&rrd);
    let entities = rec.entities();
    for part in PARTS {
        let path = format!("{ROOT}{part}");
        assert!(
            entities.contains(&path),
            "{path} missing; the recording has {entities:?}"
        );
    }
    let every: Vec<i64> = (0..=last).collect();
    let r = 0.0316_f64;

    // The chassis: one rotation per tick, about +y, by the plant's pitch (as f32, exactly).
    let chassis = one_per_row(rec.batches_of(
        &format!("{ROOT}/axle/chassis"),
        "Transform3D:rotation_axis_angle",
        rotations,
    ));
    assert_eq!(chassis.iter().map(|(t, _)| *t).collect::<Vec<_>>(), every);
    for ((tick, (axis, angle)), row) in chassis.iter().zip(&rows) {
        assert_eq!(*tick, row.seq);
        assert_eq!(*axis, [0.0, 1.0, 0.0], "tick {tick}");
        assert_eq!(*angle, row.pitch as f32, "pitch at tick {tick}");
    }
    let max_pitch = rows.iter().map(|r| r.pitch.abs()).fold(0.0, f64::max);
    assert!(max_pitch >= 0.1, "the run starts at 0.1 rad: {max_pitch}");

    // The axle: at the plant's x, a wheel radius above the ground.
    let axle =
        one_per_row(rec.batches_of(&format!("{ROOT}/axle"), "Transform3D:translation", vec3s));
    assert_eq!(axle.len(), rows.len());
    for ((tick, xyz), row) in axle.iter().zip(&rows) {
        assert_eq!(*tick, row.seq);
        assert_eq!(*xyz, [row.x as f32, 0.0, r as f32], "axle at tick {tick}");
    }

    // The wheels: turned by x / r (forward rolling turns them positively about +y).
    for wheel in ["wheel_left", "wheel_right"] {
        let turns = one_per_row(rec.batches_of(
            &format!("{ROOT}/axle/{wheel}"),
            "Transform3D:rotation_axis_angle",
            rotations,
        ));
        assert_eq!(turns.len(), rows.len(), "{wheel}");
        for ((tick, (axis, angle)), row) in turns.iter().zip(&rows) {
            assert_eq!(*axis, [0.0, 1.0, 0.0], "{wheel} at tick {tick}");
            let (angle, expect) = (*angle as f64, row.x / r);
            assert!(
                (angle.sin() - expect.sin()).abs() < 1e-6
                    && (angle.cos() - expect.cos()).abs() < 1e-6,
                "{wheel} at tick {tick}: {angle} rad for x / r = {expect}"
            );
        }
    }

    // The torque arrow at tick k is the torque applied over tick k, which state k + 1
    // reports: 0.25 m per N·m along x.
    let torque =
        one_per_row(rec.batches_of(&format!("{ROOT}/axle/torque"), "Arrows3D:vectors", vec3s));
    assert_eq!(
        torque.iter().map(|(t, _)| *t).collect::<Vec<_>>(),
        (0..last).collect::<Vec<_>>()
    );
    for (tick, v) in &torque {
        let applied = rows[*tick as usize + 1].applied;
        assert_eq!(
            *v,
            [(0.25 * applied) as f32, 0.0, 0.0],
            "torque at tick {tick}"
        );
    }
    assert!(
        torque.iter().any(|(_, v)| v[0].abs() > 0.01),
        "the torque arrow never showed"
    );

    // The push at 1 s: an arrow ending at the centre of mass, cleared 0.25 s later.
    let push_path = format!("{ROOT}/axle/chassis/push");
    let push = rec.batches_of(&push_path, "Arrows3D:vectors", vec3s);
    assert_eq!(
        push,
        vec![(1000, vec![[0.1_f32, 0.0, 0.0]]), (1250, vec![])],
        "{push_path}"
    );
    let origins = rec.batches_of(&push_path, "Arrows3D:origins", vec3s);
    assert_eq!(origins[0], (1000, vec![[-0.1_f32, 0.0, 0.157]]));
    let events = rec.texts("/events");
    assert!(
        events
            .iter()
            .any(|(tick, t)| *tick == 1000 && t.contains("push 0.05 N·s at tick 1000 (scheduled)")),
        "{events:?}"
    );
    let _ = std::fs::remove_dir_all(dir);
}
