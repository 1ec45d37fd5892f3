//! Every controller preset in the real lockstep graph, and the design tools (issue 3): what
//! each of the paper's presets and each of our designs does from 0.1 rad at 1 kHz, measured
//! through three processes and asserted with margins; the pitch-only designs' cart runaway;
//! continuous Q1R1 gains at 10 kHz (stable) against 1 kHz (chatter); and `balance gains lqr`
//! / `balance surface fuzzy` against the controller library.

use std::path::Path;
use std::time::Duration;

use serde_json::Value;

use crate::common::*;

const LIMIT: Duration = Duration::from_secs(60);

/// Writes a config with the one controller `name` (and makes it active) into `dir`.
fn config_with(dir: &Path, name: &str, algo: &str, preset: &str) -> String {
    let path = dir.join(format!("{name}.toml"));
    let text = format!(
        "[run]\nmode = \"lockstep\"\nrate_hz = 1000\n\n\
         [plant]\nactive_controller = \"{name}\"\n\n\
         [[controllers]]\nname = \"{name}\"\nalgo = \"{algo}\"\npreset = \"{preset}\"\n"
    );
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

/// `balance launch --mode lockstep` from 0.1 rad with one controller; the summary.
fn lockstep(dir: &Path, (name, algo, preset): (&str, &str, &str), rate: &str, secs: &str) -> Value {
    let config = config_with(dir, name, algo, preset);
    let d = domain(name);
    let out = run(
        &[
            "launch",
            "--config",
            &config,
            "--mode",
            "lockstep",
            "--duration",
            secs,
            "--rate-hz",
            rate,
            "--initial-pitch",
            "0.1",
            "--controller",
            name,
            "--domain",
            &d,
            "--quiet",
        ],
        LIMIT,
    );
    assert!(
        out.status.success(),
        "{name}: stderr:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&out);
    assert_eq!(s["active_controller"], name, "{s}");
    assert_eq!(s["deadline_misses"], 0, "{name}: {s}");
    assert!(leftovers(&d).is_empty(), "{name}: {:?}", leftovers(&d));
    s
}

fn num(s: &Value, key: &str) -> f64 {
    s[key]
        .as_f64()
        .unwrap_or_else(|| panic!("summary lacks {key}: {s}"))
}

/// What a 5 s run shows (all from 0.1 rad; none falls within 5 s).
#[derive(Debug, Clone, Copy)]
enum Outcome {
    /// Never leans past the start and ends with |pitch| below the bound [rad].
    Settles(f64),
    /// Never leans past the start, but still leans forward at the end, within this range
    /// [rad]: the cart accelerates away (a pitch-only design on the whole robot).
    LeansAway(f64, f64),
    /// A limit cycle or chatter at the torque limit: max |pitch| and rms pitch above these.
    Oscillates { max_above: f64, rms_above: f64 },
}

#[test]
fn every_preset_in_the_lockstep_graph() {
    use Outcome::*;
    let dir = scratch("presets");
    // Measured (5 s, 1 kHz, seed 1, from 0.1 rad): max|pitch|, final pitch, rms, final x.
    // pid paper-25: 0.1, 0.0051, 0.019, 0.32 m · paper-50: 0.1, 0.00098, 0.022, 0.063 m ·
    // paper-100: 0.1, −0.00019, 0.021, 0.040 m · paper-1000: 0.134, 0.131, 0.093 (a bang-bang
    // limit cycle of ±0.13 rad at the torque limit; Kd = 0.05 is too little damping for
    // Kp = 1000) · fuzzy paper: 0.1, −0.035, 0.043 (a slowly decaying oscillation) ·
    // fuzzy-pdi paper: 0.1, −0.023, 0.044 · lqr Q1R1 (continuous at 1 kHz, below the 1.8 kHz
    // it needs): 0.154, 0.154, 0.138, 15.9 m (chatters at the limit, cart at 6.7 m/s) · Q2R2:
    // 0.124, 0.124, 0.109, 12.9 m · Q1R1-discrete: 0.1, 0.064, 0.068, 8.9 m (balanced, but the
    // cart runs away) · full: 0.1, 0.00029, 0.011, −5e-5 m · fuzzy pd: 0.1, 0.00061, 0.011,
    // 0.60 m.
    // (name, algo, preset, outcome, |final x| bound [m] or NaN for none)
    let cases = [
        ("pid-paper-25", "pid", "paper-25", Settles(0.02), 1.0),
        ("pid-paper-50", "pid", "paper-50", Settles(0.005), 0.5),
        ("pid-paper-100", "pid", "paper-100", Settles(0.002), 0.5),
        (
            "pid-paper-1000",
            "pid",
            "paper-1000",
            Oscillates {
                max_above: 0.12,
                rms_above: 0.05,
            },
            0.5,
        ),
        ("fuzzy-paper", "fuzzy", "paper", Settles(0.05), 0.5),
        ("fuzzy-pdi-paper", "fuzzy-pdi", "paper", Settles(0.05), 0.5),
        (
            "lqr-q1r1",
            "lqr",
            "Q1R1",
            Oscillates {
                max_above: 0.14,
                rms_above: 0.1,
            },
            f64::NAN,
        ),
        (
            "lqr-q2r2",
            "lqr",
            "Q2R2",
            Oscillates {
                max_above: 0.11,
                rms_above: 0.08,
            },
            f64::NAN,
        ),
        (
            "lqr-q1r1-discrete",
            "lqr",
            "Q1R1-discrete",
            LeansAway(0.03, 0.1),
            f64::NAN,
        ),
        ("lqr-full", "lqr", "full", Settles(0.002), 0.002),
        ("fuzzy-pd", "fuzzy", "pd", Settles(0.002), 1.0),
    ];
    for (name, algo, preset, outcome, x_bound) in cases {
        let s = lockstep(&dir, (name, algo, preset), "1000", "5");
        let (max, fin, rms, x) = (
            num(&s, "max_abs_pitch_rad"),
            num(&s, "final_pitch_rad"),
            num(&s, "rms_pitch_rad"),
            num(&s, "final_x_m"),
        );
        println!("{name}: max |pitch| {max:.4}, final {fin:.5}, rms {rms:.4}, x {x:.4} m");
        assert_eq!(s["fell"], false, "{name}: {s}");
        assert_eq!(s["ticks"], 5000, "{name}");
        match outcome {
            Settles(bound) => {
                assert!(max <= 0.1 + 1e-9, "{name}: overshoot {max}");
                assert!(fin.abs() < bound, "{name}: final pitch {fin}");
            }
            LeansAway(lo, hi) => {
                assert!(max <= 0.1 + 1e-9, "{name}: overshoot {max}");
                assert!((lo..hi).contains(&fin), "{name}: final pitch {fin}");
                assert!(x > 1.0, "{name}: the cart should run away: x {x}");
            }
            Oscillates {
                max_above,
                rms_above,
            } => {
                assert!(max > max_above, "{name}: max |pitch| {max}");
                assert!(rms > rms_above, "{name}: rms pitch {rms}");
            }
        }
        if !x_bound.is_nan() {
            assert!(x.abs() < x_bound, "{name}: final x {x}");
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn pitch_only_designs_run_away_and_full_holds() {
    let dir = scratch("runaway");
    // Measured over 30 s at 1 kHz from 0.1 rad: pid paper-25 falls at 17.8 s, lqr Q1R1 at
    // 21.7 s, Q2R2 at 17.6 s, Q1R1-discrete at 19.6 s, after the cart ran 48 m (pid) and
    // 220-420 m (lqr), the slow robot mode lqr::Design::robot_poles shows; full holds,
    // x = 2e-5 m.
    // (name, algo, preset, fall time range [s] or None for standing)
    let cases = [
        ("pid-paper-25", "pid", "paper-25", Some((15.0, 21.0))),
        ("lqr-q1r1", "lqr", "Q1R1", Some((18.0, 25.0))),
        ("lqr-q2r2", "lqr", "Q2R2", Some((14.0, 21.0))),
        (
            "lqr-q1r1-discrete",
            "lqr",
            "Q1R1-discrete",
            Some((16.0, 23.0)),
        ),
        ("lqr-full", "lqr", "full", None),
    ];
    for (name, algo, preset, falls) in cases {
        let s = lockstep(&dir, (name, algo, preset), "1000", "30");
        println!("{name}: fell {} at {}", s["fell"], s["fell_at_s"]);
        match falls {
            Some((lo, hi)) => {
                assert_eq!(s["fell"], true, "{name}: {s}");
                let at = num(&s, "fell_at_s");
                assert!((lo..hi).contains(&at), "{name}: fell at {at} s");
                assert!(num(&s, "final_x_m").abs() > 20.0, "{name}: {s}");
            }
            None => {
                assert_eq!(s["fell"], false, "{name}: {s}");
                assert!(num(&s, "final_pitch_rad").abs() < 1e-3, "{name}: {s}");
                assert!(num(&s, "final_x_m").abs() < 1e-3, "{name}: {s}");
            }
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn continuous_q1r1_needs_a_fast_loop() {
    let dir = scratch("q1r1rate");
    // Measured over 5 s from 0.1 rad: at 10 kHz max |pitch| 0.1, final 0.030, rms 0.058
    // (balanced, the cart runs away slowly); at 1 kHz, below the 1.8 kHz the gains need,
    // max 0.154, final 0.154, rms 0.138 (chatter at the torque limit).
    let q1r1 = ("lqr-q1r1", "lqr", "Q1R1");
    let fast = lockstep(&dir, q1r1, "10000", "5");
    let slow = lockstep(&dir, q1r1, "1000", "5");
    assert_eq!(fast["ticks"], 50_000);
    for s in [&fast, &slow] {
        assert_eq!(s["fell"], false, "{s}");
    }
    assert!(num(&fast, "max_abs_pitch_rad") <= 0.1 + 1e-9, "{fast}");
    assert!(num(&fast, "final_pitch_rad").abs() < 0.05, "{fast}");
    assert!(num(&slow, "max_abs_pitch_rad") > 0.14, "{slow}");
    assert!(num(&slow, "final_pitch_rad") > 0.1, "{slow}");
    assert!(
        num(&slow, "rms_pitch_rad") > 2.0 * num(&fast, "rms_pitch_rad"),
        "{slow} vs {fast}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

fn gains(args: &[&str]) -> Value {
    let mut all = vec!["gains", "lqr", "--json"];
    all.extend(args);
    let out = run(&all, LIMIT);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 1, "one JSON line: {text}");
    serde_json::from_str(&text).unwrap()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn close(name: &str, got: &[f64], want: &[f64], rel: f64) {
    assert_eq!(got.len(), want.len(), "{name}: {got:?}");
    for (g, w) in got.iter().zip(want) {
        assert!(
            (g - w).abs() <= rel * w.abs(),
            "{name}: {got:?} vs {want:?}"
        );
    }
}

#[test]
fn gains_lqr_json_matches_the_library() {
    // The reference gains of services/controller/src/lqr.rs (python-control), 1e-6 relative.
    // (args, model, design, K [N per state unit], stable at the rate, robot stable)
    type Case = (
        &'static [&'static str],
        &'static str,
        &'static str,
        &'static [f64],
        bool,
        bool,
    );
    let cases: [Case; 6] = [
        (
            &["--model", "pitch", "--q", "10,100", "--r", "0.001"],
            "pitch",
            "continuous",
            &[-111.0927306427411, -316.2582485394425],
            false,
            false,
        ),
        (
            &["--preset", "Q2R2", "--rate-hz", "1000"],
            "pitch",
            "continuous",
            &[-1010.5944528748417, -3162.3053908916245],
            false,
            false,
        ),
        (
            &["--preset", "Q1R1", "--design", "discrete"],
            "pitch",
            "discrete",
            &[-36.3127978336563, -81.08886235680053],
            true,
            false,
        ),
        (
            &["--preset", "Q1R1-discrete", "--rate-hz", "10000"],
            "pitch",
            "discrete",
            &[-94.42453308134263, -263.83913000308536],
            true,
            false,
        ),
        (
            &["--preset", "full"],
            "full",
            "continuous",
            &[
                -31.622776601684286,
                -24.200375610929363,
                -80.91758143035403,
                -10.626071762555895,
            ],
            true,
            true,
        ),
        (
            &[
                "--model",
                "full",
                "--q",
                "100,10,100,1",
                "--r",
                "0.1",
                "--design",
                "discrete",
            ],
            "full",
            "discrete",
            &[
                -30.699931889086425,
                -23.528668239402045,
                -78.98049073619772,
                -10.355835628271514,
            ],
            true,
            true,
        ),
    ];
    for (args, model, design, k, stable, robot_stable) in cases {
        let j = gains(args);
        let name = format!("{args:?}");
        assert_eq!(j["model"], model, "{name}");
        assert_eq!(j["design"], design, "{name}");
        close(&name, &floats(&j["k_force"]), k, 1e-6);
        let r = j["wheel_radius_m"].as_f64().unwrap();
        assert_eq!(r, 0.0316);
        let torque: Vec<f64> = k.iter().map(|k| k * r).collect();
        close(&name, &floats(&j["k_torque"]), &torque, 1e-6);
        assert_eq!(j["stable_at_rate"], stable, "{name}");
        assert_eq!(j["robot_stable_at_rate"], robot_stable, "{name}");
        let states = j["states"].as_array().unwrap().len();
        assert_eq!(states, k.len(), "{name}");
        assert_eq!(j["poles"].as_array().unwrap().len(), states, "{name}");
        assert!(j["relative_residual"].as_f64().unwrap() < 1e-9, "{name}");
        // Continuous gains have a lowest stable rate; a discrete design has none.
        assert_eq!(j["min_stable_rate_hz"].is_null(), design == "discrete");
    }
    // Q1R1's poles and the rate its continuous gains need (about 1.8 kHz; stable at 10 kHz).
    let j = gains(&["--preset", "Q1R1"]);
    let re: Vec<f64> = j["poles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|z| z["re"].as_f64().unwrap())
        .collect();
    close(
        "Q1R1 poles",
        &re,
        &[-3644.330671562622, -0.3179761623810009],
        1e-6,
    );
    let f = j["min_stable_rate_hz"].as_f64().unwrap();
    assert!((1500.0..2500.0).contains(&f), "{f}");
    let fast = gains(&["--preset", "Q1R1", "--rate-hz", "10000"]);
    assert_eq!(fast["stable_at_rate"], true);
    let max = floats(&fast["sampled_magnitudes"])
        .into_iter()
        .fold(0.0, f64::max);
    close("Q1R1 10 kHz", &[max], &[0.9999682028395727], 1e-6);
}

#[test]
fn gains_lqr_text_and_bad_input() {
    let out = run(&["gains", "lqr", "--preset", "Q1R1-discrete"], LIMIT);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for needle in [
        "K_τ = r·K",
        "-36.3128 N/rad",
        "pitch model: max |z| = 0.999682 → stable",
        "whole robot [v, pitch, pitch rate]",
        "UNSTABLE",
        "--model full",
    ] {
        assert!(text.contains(needle), "{needle:?} not in\n{text}");
    }
    // (args, texts stderr must contain)
    let cases: [(&[&str], &[&str]); 7] = [
        (&["--q", "nan,100", "--r", "0.001"], &["q1 = NaN", ">= 0"]),
        (&["--q", "10,100", "--r", "-1"], &["--r -1", "> 0"]),
        (
            &["--q", "10,100,1", "--r", "0.001"],
            &["3 weight(s)", "give 2"],
        ),
        (
            &["--model", "full", "--q", "10,100", "--r", "0.1"],
            &["--q 10,100", "give 4"],
        ),
        (&["--preset", "Q9"], &["\"Q9\"", "Q1R1-discrete"]),
        (&["--preset", "Q1R1", "--rate-hz", "0"], &["--rate-hz 0"]),
        (&["--q", "10,100"], &["--r is missing", "--r 0.001"]),
    ];
    for (args, needles) in cases {
        let mut all = vec!["gains", "lqr"];
        all.extend(args);
        let out = run(&all, LIMIT);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} was accepted");
        assert!(out.stdout.is_empty(), "{args:?} printed a result");
        for needle in needles {
            assert!(
                stderr.contains(needle),
                "{args:?}: {needle:?} not in {stderr}"
            );
        }
    }
}

fn surface(args: &[&str]) -> Vec<(f64, f64, f64)> {
    let mut all = vec!["surface", "fuzzy"];
    all.extend(args);
    let out = run(&all, LIMIT);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("e,de,u"), "{args:?}");
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            assert_eq!(v.len(), 3, "{l}");
            (v[0], v[1], v[2])
        })
        .collect()
}

#[test]
fn surface_fuzzy_csv() {
    // (rules, grid, normalised?, |e| max, |de| max, |u| bound)
    let cases = [
        ("pd", 21, true, 1.0, 1.0, 1.0),
        ("paper", 11, true, 1.0, 1.0, 1.0),
        ("pd", 5, false, 0.2, 2.0, 1.0),
        ("paper", 2, false, 0.2, 2.0, 1.0),
    ];
    for (rules, n, normalized, e_max, de_max, u_max) in cases {
        let grid = n.to_string();
        let mut args = vec!["--rules", rules, "--grid", &grid];
        if normalized {
            args.push("--normalized");
        }
        let rows = surface(&args);
        let name = format!("{args:?}");
        assert_eq!(rows.len(), n * n, "{name}");
        assert_eq!(rows[0].0, -e_max, "{name}");
        assert_eq!(rows[0].1, -de_max, "{name}");
        assert_eq!(rows[n * n - 1].0, e_max, "{name}");
        assert_eq!(rows[n * n - 1].1, de_max, "{name}");
        assert!(rows.iter().all(|r| r.2.abs() <= u_max), "{name}");
        // e varies slowest.
        assert_eq!(rows[1].0, rows[0].0, "{name}");
        assert!(rows[n].0 > rows[0].0, "{name}");
        if rules == "pd" {
            // The pd table is odd: u(−e, −de) = −u(e, de); row k mirrors row N² − 1 − k.
            for (a, b) in rows.iter().zip(rows.iter().rev()) {
                assert!(
                    (a.0 + b.0).abs() < 1e-12 && (a.1 + b.1).abs() < 1e-12,
                    "{name}"
                );
                assert!((a.2 + b.2).abs() < 1e-12, "{name}: {a:?} vs {b:?}");
            }
        }
    }
    // The same surface in both units: u scales by the torque limit (1 N·m), e by 1/5.
    let normalised = surface(&["--rules", "paper", "--grid", "11", "--normalized"]);
    let physical = surface(&["--rules", "paper", "--grid", "11"]);
    for (n, p) in normalised.iter().zip(&physical) {
        assert!((n.0 / 5.0 - p.0).abs() < 1e-12 && (n.1 / 0.5 - p.1).abs() < 1e-12);
        assert!((n.2 - p.2).abs() < 1e-12, "{n:?} vs {p:?}");
    }
    // (args, text stderr must contain)
    let cases: [(&[&str], &str); 4] = [
        (&["--grid", "1"], "--grid 1"),
        (&["--grid", "1002"], "2 to 1001"),
        (&["--grid", "-3"], "--grid -3"),
        (&["--rules", "table"], "paper, pd"),
    ];
    for (args, needle) in cases {
        let mut all = vec!["surface", "fuzzy"];
        all.extend(args);
        let out = run(&all, LIMIT);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} was accepted");
        assert!(
            stderr.contains(needle),
            "{args:?}: {needle:?} not in {stderr}"
        );
    }
}
