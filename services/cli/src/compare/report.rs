//! The comparison's tables: `metrics.csv` (full precision, for scripts), `metrics.json`
//! (the same with the scenario and weights), `metrics.md` (rounded, for people). Every
//! number is formatted deterministically, so equal inputs give equal bytes.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde_json::{json, Value};

use super::{Plan, Run};

/// The CSV's columns after `label,algo,preset,status`, in order; each is a field of
/// [`Metrics`] (README.md "Comparison metrics" defines them).
pub const METRIC_COLUMNS: [&str; 14] = [
    "fell",
    "time_to_fall_s",
    "settling_time_s",
    "overshoot_pct",
    "peak_pitch_rad",
    "rise_time_s",
    "iae_rad_s",
    "ise_rad2_s",
    "effort_nm2_s",
    "peak_torque_nm",
    "saturated_pct",
    "cost_j",
    "final_drift_m",
    "error",
];

fn opt(v: Option<f64>) -> String {
    v.map(|v| v.to_string()).unwrap_or_default()
}

fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_owned()
    }
}

pub fn csv(runs: &[Run]) -> String {
    let mut out = format!("label,algo,preset,{}\n", METRIC_COLUMNS.join(","));
    for r in runs {
        let c = &r.contender.config;
        let head = [
            csv_field(&r.contender.label),
            c.algo.clone(),
            c.preset.clone().unwrap_or_default(),
        ]
        .join(",");
        let rest = match &r.outcome {
            Ok((_, m)) => [
                m.fell.to_string(),
                opt(m.time_to_fall_s),
                opt(m.settling_time_s),
                opt(m.overshoot_pct),
                m.peak_pitch_rad.to_string(),
                opt(m.rise_time_s),
                m.iae_rad_s.to_string(),
                m.ise_rad2_s.to_string(),
                m.effort_nm2_s.to_string(),
                m.peak_torque_nm.to_string(),
                m.saturated_pct.to_string(),
                m.cost_j.to_string(),
                m.final_drift_m.to_string(),
                String::new(),
            ]
            .join(","),
            Err(e) => format!("{}{}", ",".repeat(METRIC_COLUMNS.len() - 1), csv_field(e)),
        };
        writeln!(out, "{head},{rest}").unwrap();
    }
    out
}

pub fn json(plan: &Plan, runs: &[Run]) -> Value {
    let s = &plan.scenario;
    json!({
        "scenario": {
            "name": s.name,
            "description": s.description,
            "duration_s": s.duration_s,
            "rate_hz": plan.rate_hz,
            "seed": s.seed,
            "initial": s.initial,
            "pushes": s.pushes,
            "sensor": s.sensor,
            "settling_floor_rad": s.settling_floor_rad,
        },
        "cost": plan.base.cost,
        "max_torque_nm": plan.base.plant.max_torque_nm,
        "definitions": "README.md#comparison-metrics",
        "controllers": runs.iter().map(|r| {
            let c = &r.contender.config;
            let mut v = json!({
                "label": r.contender.label,
                "name": c.name.as_str(),
                "algo": c.algo,
                "preset": c.preset,
                "params": c.params,
            });
            match &r.outcome {
                Ok((_, m)) => v["metrics"] = serde_json::to_value(m).unwrap(),
                Err(e) => v["error"] = json!(e),
            }
            v
        }).collect::<Vec<_>>(),
    })
}

/// `v` with four significant digits (scientific outside 0.001 … 100 000).
pub fn sig(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.3e}");
    }
    let decimals = (3 - a.log10().floor() as i32).max(0) as usize;
    format!("{v:.decimals$}")
}

fn cell(v: Option<f64>) -> String {
    v.map(sig).unwrap_or_else(|| "—".into())
}

/// The Markdown table (with a heading line naming the scenario).
pub fn markdown(plan: &Plan, runs: &[Run]) -> String {
    let s = &plan.scenario;
    let mut out = String::new();
    writeln!(
        out,
        "Scenario `{}` ({}), {} Hz lockstep, {} s, seed {}; J with Q = diag{:?}, R = {}.\n",
        s.name,
        s.description,
        plan.rate_hz,
        s.duration_s,
        s.seed,
        plan.base.cost.q_diag,
        plan.base.cost.r_force
    )
    .unwrap();
    out.push_str(
        "| controller | fell | settling [s] | overshoot [%] | peak pitch [rad] | rise [s] \
         | IAE [rad·s] | ISE [rad²·s] | ∫τ² dt [N²m²s] | peak τ [N·m] | saturated [%] | J \
         | drift x [m] |\n",
    );
    out.push_str("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for r in runs {
        match &r.outcome {
            Ok((_, m)) => {
                writeln!(
                    out,
                    "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    r.contender.label,
                    m.time_to_fall_s
                        .map(|t| format!("at {} s", sig(t)))
                        .unwrap_or_else(|| "no".into()),
                    cell(m.settling_time_s),
                    cell(m.overshoot_pct),
                    sig(m.peak_pitch_rad),
                    cell(m.rise_time_s),
                    sig(m.iae_rad_s),
                    sig(m.ise_rad2_s),
                    sig(m.effort_nm2_s),
                    sig(m.peak_torque_nm),
                    sig(m.saturated_pct),
                    sig(m.cost_j),
                    sig(m.final_drift_m),
                )
                .unwrap();
            }
            Err(_) => writeln!(
                out,
                "| {} | run failed |{}",
                r.contender.label,
                " |".repeat(11)
            )
            .unwrap(),
        }
    }
    out.push_str(
        "\nFigures up to the fall for controllers that fell; — = undefined (see README.md, \
         \"Comparison metrics\").\n",
    );
    out
}

/// Replaces the lines between `<!-- compare:SECTION:begin -->` and
/// `<!-- compare:SECTION:end -->` of `file` with the Markdown table and a link to `plot`
/// (relative to the file's folder when it lies below it).
pub fn splice(file: &Path, section: &str, plan: &Plan, runs: &[Run], plot: &Path) -> Result<()> {
    let text =
        std::fs::read_to_string(file).with_context(|| format!("cannot read {}", file.display()))?;
    let (begin, end) = (
        format!("<!-- compare:{section}:begin -->"),
        format!("<!-- compare:{section}:end -->"),
    );
    let (Some(b), Some(e)) = (text.find(&begin), text.find(&end)) else {
        anyhow::bail!(
            "{} has no section {section}: add the lines {begin} and {end} where it goes",
            file.display()
        );
    };
    if e < b {
        anyhow::bail!("{}: {end} comes before {begin}", file.display());
    }
    let folder = match file.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let plot = std::path::absolute(plot).unwrap_or_else(|_| plot.to_path_buf());
    let folder = std::path::absolute(folder).unwrap_or_else(|_| folder.to_path_buf());
    let link = plot.strip_prefix(&folder).unwrap_or(&plot);
    let body = format!(
        "{begin}\n{}\n![Pitch, every controller, scenario {}]({})\n{end}",
        markdown(plan, runs),
        plan.scenario.name,
        link.display()
    );
    let updated = format!("{}{body}{}", &text[..b], &text[e + end.len()..]);
    std::fs::write(file, updated).with_context(|| format!("cannot write {}", file.display()))
}

/// Writes `metrics.csv`, `metrics.json` and `metrics.md` to `dir`; returns their paths.
pub fn write_all(plan: &Plan, runs: &[Run], dir: &Path) -> Result<Vec<PathBuf>> {
    let files = [
        ("metrics.csv", csv(runs)),
        (
            "metrics.json",
            format!("{}\n", serde_json::to_string_pretty(&json(plan, runs))?),
        ),
        ("metrics.md", markdown(plan, runs)),
    ];
    let mut paths = Vec::new();
    for (name, text) in files {
        let path = dir.join(name);
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
        paths.push(path);
    }
    Ok(paths)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn four_significant_digits() {
        for (v, s) in [
            (0.0, "0"),
            (1.0, "1.000"),
            (0.12345, "0.1235"),
            (-12.5, "-12.50"),
            (1234.56, "1235"),
            (0.0001234, "1.234e-4"),
            (123456.0, "1.235e5"),
        ] {
            assert_eq!(sig(v), s, "{v}");
        }
    }

    #[test]
    fn csv_quotes_what_needs_it() {
        assert_eq!(csv_field("a,b"), "\"a,b\"");
        assert_eq!(csv_field("say \"x\""), "\"say \"\"x\"\"\"");
        assert_eq!(csv_field("plain"), "plain");
    }
}
