//! `balance compare` and `balance autotune` (issue 6): a small comparison writes every output
//! file, each parses, and the metrics agree with the recorded trajectories (recomputed here
//! from the CSV, independently of the tool's code); the same inputs give the same bytes;
//! autotune beats the paper's best PID on `push` and its result stands in a fresh compare.
//! The recording holds every run's curves and its robot, posed by the run's pitch.

use std::path::Path;
use std::time::Duration;

use crate::common::*;
use crate::robot::{one_per_row, rotations};
use crate::rrd::Recording;

/// A hang guard, not a speed target: a loaded 2-core machine runs these several times slower.
const LIMIT: Duration = Duration::from_secs(300);

fn compare(out: &Path, extra: &[&str]) {
    let mut args = vec!["compare", "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = run(&args, LIMIT);
    assert!(
        o.status.success(),
        "balance {args:?} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The CSV as rows of fields, header first.
fn csv(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .map(|l| l.split(',').map(String::from).collect())
        .collect()
}

fn field<'a>(table: &'a [Vec<String>], row: usize, column: &str) -> &'a str {
    let i = table[0].iter().position(|c| c == column).unwrap();
    &table[row][i]
}

fn number(table: &[Vec<String>], row: usize, column: &str) -> f64 {
    field(table, row, column).parse().unwrap()
}

/// Relative agreement (the tool sums in the same order, so this is tight).
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-12)
}

#[test]
fn a_small_comparison_writes_every_output_and_agrees_with_its_trajectories() {
    let dir = scratch("compare-small");
    compare(
        &dir,
        &[
            "--scenario",
            "recovery",
            "--controllers",
            "pid:paper-50,lqr:full",
            "--duration",
            "1",
        ],
    );
    let table = csv(&dir.join("metrics.csv"));
    assert_eq!(table.len(), 3, "a header and two rows: {table:?}");
    assert_eq!(table[0].len(), 17, "{:?}", table[0]);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(json["scenario"]["name"], "recovery");
    assert_eq!(json["scenario"]["duration_s"], 1.0);
    let md = std::fs::read_to_string(dir.join("metrics.md")).unwrap();
    for png in ["pitch.png", "torque.png", "position.png"] {
        let bytes = std::fs::read(dir.join(png)).unwrap();
        assert!(
            bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
            "{png} is not a PNG"
        );
        assert!(
            bytes.len() > 10_000,
            "{png} is {} bytes: an empty plot?",
            bytes.len()
        );
    }
    let rec = Recording::open(&dir.join("compare.rrd"));

    // Q = diag(0, 0, 10, 100), R = 0.001 on the force τ / r with r = 0.0316 m (the defaults).
    let (q, r_force, radius, dt) = ([0.0, 0.0, 10.0, 100.0], 0.001, 0.0316, 0.001);
    for (row, (label, slug)) in [("pid:paper-50", "pid-paper-50"), ("lqr:full", "lqr-full")]
        .into_iter()
        .enumerate()
        .map(|(i, x)| (i + 1, x))
    {
        assert_eq!(field(&table, row, "label"), label);
        assert!(md.contains(&format!("| {label} |")), "{md}");
        assert_eq!(json["controllers"][row - 1]["label"], label);
        let traj = csv(&dir.join("runs").join(format!("{slug}.csv")));
        let rows: Vec<[f64; 7]> = traj[1..]
            .iter()
            .map(|r| std::array::from_fn(|i| r[i].parse().unwrap()))
            .collect();
        assert_eq!(rows.len(), 1001, "1 s at 1 kHz: 1000 ticks, 1001 states");
        let (mut iae, mut effort, mut j, mut peak_tau) = (0.0, 0.0, 0.0, 0.0f64);
        for k in 0..rows.len() - 1 {
            let s = &rows[k][2..6];
            let tau = rows[k + 1][6];
            iae += s[2].abs() * dt;
            effort += tau * tau * dt;
            let sqs: f64 = (0..4).map(|i| q[i] * s[i] * s[i]).sum();
            j += (sqs + r_force * (tau / radius).powi(2)) * dt;
            peak_tau = peak_tau.max(tau.abs());
        }
        let peak_pitch = rows.iter().map(|r| r[4].abs()).fold(0.0, f64::max);
        let drift = rows.last().unwrap()[2] - rows[0][2];
        for (column, expect) in [
            ("iae_rad_s", iae),
            ("effort_nm2_s", effort),
            ("cost_j", j),
            ("peak_torque_nm", peak_tau),
            ("peak_pitch_rad", peak_pitch),
            ("final_drift_m", drift),
        ] {
            let got = number(&table, row, column);
            assert!(close(got, expect), "{label} {column}: {got} vs {expect}");
            let in_json = json["controllers"][row - 1]["metrics"][column]
                .as_f64()
                .unwrap();
            // serde_json's default float parser may be one ulp off the shortest text.
            assert!(
                close(in_json, got),
                "{label} {column}: json {in_json}, csv {got}"
            );
        }
        assert_eq!(field(&table, row, "fell"), "false");

        // The recording holds the same trajectory, tick for tick.
        let pitch = rec.scalars(&format!("/compare/{slug}/pitch"));
        assert_eq!(pitch.len(), rows.len(), "{label}: ticks in compare.rrd");
        for (k, r) in rows.iter().enumerate() {
            assert_eq!(pitch[&(k as i64)].1, r[4], "{label}: pitch at tick {k}");
        }
        // And its robot: the chassis pitched by the run's pitch at every tick (1 kHz: no
        // decimation), as f32 exactly.
        let chassis = one_per_row(rec.batches_of(
            &format!("/robots/{slug}/axle/chassis"),
            "Transform3D:rotation_axis_angle",
            rotations,
        ));
        assert_eq!(chassis.len(), rows.len(), "{label}: robot poses");
        for ((tick, (_, angle)), r) in chassis.iter().zip(&rows) {
            assert_eq!(*angle, r[4] as f32, "{label}: robot pitch at tick {tick}");
        }
        let cost = rec.scalars(&format!("/compare/{slug}/cost"));
        let last = cost[&(rows.len() as i64 - 1)].1;
        assert!(close(last, j), "{label}: running cost {last} vs J {j}");
    }
}

#[test]
fn same_inputs_give_byte_identical_metrics() {
    let (a, b) = (scratch("compare-a"), scratch("compare-b"));
    let args = [
        "--scenario",
        "noisy",
        "--controllers",
        "pid,fuzzy:pd,lqr:Q1R1",
        "--duration",
        "1",
        "--no-rrd",
    ];
    compare(&a, &args);
    compare(&b, &args);
    for file in ["metrics.csv", "metrics.json", "metrics.md"] {
        let (x, y) = (
            std::fs::read(a.join(file)).unwrap(),
            std::fs::read(b.join(file)).unwrap(),
        );
        assert!(!x.is_empty());
        assert!(
            x == y,
            "{file} differs between two runs with the same inputs"
        );
    }
}

#[test]
fn autotune_beats_the_paper_s_best_pid_on_push_and_stands_in_a_fresh_compare() {
    let dir = scratch("autotune");
    let out = run(
        &[
            "autotune",
            "--algo",
            "pid",
            "--scenario",
            "push",
            "--max-iters",
            "12",
            "--out",
            dir.to_str().unwrap(),
        ],
        LIMIT,
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("[[controllers]]\nname = \"pid-tuned\""),
        "{stdout}"
    );
    let table = csv(&dir.join("metrics.csv"));
    assert_eq!(field(&table, 1, "label"), "pid:paper-50");
    assert_eq!(field(&table, 2, "label"), "pid-tuned");
    let (before, after) = (number(&table, 1, "cost_j"), number(&table, 2, "cost_j"));
    assert!(
        after < before,
        "tuned J {after} is not below paper-50's {before}"
    );

    // A fresh comparison with the tuned config: the tuned PID stands.
    let fresh = scratch("autotune-fresh");
    compare(
        &fresh,
        &[
            "--config",
            dir.join("tuned.toml").to_str().unwrap(),
            "--scenario",
            "push",
            "--controllers",
            "pid-tuned",
            "--no-rrd",
        ],
    );
    let table = csv(&fresh.join("metrics.csv"));
    assert_eq!(field(&table, 1, "fell"), "false");
    assert!(
        close(number(&table, 1, "cost_j"), after),
        "the same run, the same J"
    );
}

#[test]
fn bad_compare_input_names_the_value_and_starts_nothing() {
    let dir = scratch("compare-bad");
    for (args, needle) in [
        (vec!["--controllers", "pid:paper-51"], "its presets are"),
        (
            vec!["--controllers", "pid", "--scenario", "nowhere"],
            "neither a bundled",
        ),
        (vec!["--controllers", "pid", "--rate-hz=-5"], "run.rate_hz"),
        (
            vec!["--controllers", "pid", "--duration", "0"],
            "--duration 0",
        ),
        (
            vec!["--paper", "--controllers", "pid"],
            "cannot be used with",
        ),
    ] {
        let mut all = vec!["compare", "--out", dir.to_str().unwrap()];
        all.extend(args.iter());
        let o = run(&all, LIMIT);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{all:?} succeeded");
        assert!(err.contains(needle), "{all:?}: {err}");
    }
    assert!(
        !dir.join("metrics.csv").exists(),
        "a refused comparison wrote results"
    );
}
