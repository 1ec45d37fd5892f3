//! `balance autotune`: searches a controller's gains that minimise the cost J of a scenario
//! subject to not falling, evaluating every candidate through the real lockstep process
//! graph (`balance launch`, as `balance compare` runs it). The search is argmin's
//! Nelder–Mead over the base-10 logarithms of the gains (gains stay positive, and a step
//! means the same relative change for a gain of 0.05 as for one of 50).
//!
//! A candidate that falls scores `FALL_PENALTY` plus a term that shrinks the longer it
//! stood, so the simplex still has a slope to follow out of the falling region.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Mutex;

use anyhow::{bail, Context, Result};
use argmin::core::{CostFunction, Executor, State};
use argmin::solver::neldermead::NelderMead;
use balance_types::config::{ControllerConfig, ParamValue, Restart};
use balance_types::{Config, ControllerName};
use clap::Args;

use crate::compare::metrics::{self, Metrics};
use crate::compare::scenario::{Contender, Scenario};
use crate::compare::{report, run_all, run_graph, Plan, Run, RunFiles, SetupArgs};

/// What a fall costs, on top of `FALL_RATE` per second it fell early: far above any J of
/// a controller that stands (the paper's presets score 0.005 to 30 on `push`).
const FALL_PENALTY: f64 = 1e6;
const FALL_RATE: f64 = 1e5;

/// The initial simplex: each gain once multiplied by 10^STEP (×2).
const STEP: f64 = 0.3;

#[derive(Args, Debug)]
pub struct AutotuneArgs {
    /// The algorithm to tune: pid (kp, ki, kd), fuzzy (e_scale, de_scale, u_scale) or
    /// fuzzy-pdi (those and ki).
    #[arg(long)]
    pub algo: String,
    /// Scenario: a bundled one (recovery, push, noisy) or a scenario TOML file.
    #[arg(long, default_value = "push")]
    pub scenario: String,
    /// The preset to start from (and to compare against) [default: pid paper-50, fuzzy
    /// paper].
    #[arg(long)]
    pub preset: Option<String>,
    /// Nelder–Mead iterations (each evaluates one to n + 1 candidates).
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u64).range(1..))]
    pub max_iters: u64,
    #[command(flatten)]
    pub setup: SetupArgs,
    /// Name of the tuned controller in the preset printed.
    #[arg(long)]
    pub name: Option<ControllerName>,
    /// Folder for the candidates' runs, the before/after comparison and `tuned.toml` (the
    /// base config with the tuned controller added, for `balance compare --config`).
    #[arg(long)]
    pub out: PathBuf,
}

/// The gains searched for each algorithm.
fn keys(algo: &str) -> Result<&'static [&'static str]> {
    Ok(match algo {
        "pid" => &["kp", "ki", "kd"],
        "fuzzy" => &["e_scale", "de_scale", "u_scale"],
        "fuzzy-pdi" => &["e_scale", "de_scale", "u_scale", "ki"],
        other => bail!("--algo {other:?} cannot be tuned; give pid, fuzzy or fuzzy-pdi"),
    })
}

/// `v` rounded to `digits` significant digits (what the printed preset says).
pub fn round_sig(v: f64, digits: i32) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let scale = 10f64.powi(digits - 1 - v.abs().log10().floor() as i32);
    (v * scale).round() / scale
}

/// The scenario and everything one candidate's run needs.
struct Problem<'a> {
    plan: &'a Plan,
    start: &'a ControllerConfig,
    keys: &'static [&'static str],
    dir: PathBuf,
    /// Evaluations so far, the best seen, and a progress spinner.
    log: Mutex<Log>,
    bar: indicatif::ProgressBar,
}

#[derive(Default)]
struct Log {
    evaluations: u32,
    falls: u32,
    best: Option<(f64, Vec<f64>)>,
}

impl Problem<'_> {
    fn entry(&self, gains: &[f64]) -> ControllerConfig {
        let mut entry = self.start.clone();
        for (k, g) in self.keys.iter().zip(gains) {
            entry.params.insert(k.to_string(), ParamValue::Number(*g));
        }
        entry
    }

    /// Runs `gains` through the lockstep graph; returns the score and the metrics.
    fn evaluate(&self, gains: &[f64]) -> Result<(f64, Option<Metrics>)> {
        let entry = self.entry(gains);
        // Gains the controller refuses (out of its range) score like a fall at t = 0.
        let Ok(config) = self
            .plan
            .scenario
            .config(&self.plan.base, &entry, self.plan.rate_hz)
        else {
            return Ok((
                FALL_PENALTY + FALL_RATE * self.plan.scenario.duration_s,
                None,
            ));
        };
        let files = RunFiles::new(&self.dir, "candidate");
        let traj = run_graph(&config, &files)?;
        let m = metrics::compute(&traj, &self.plan.setup());
        let score = match m.time_to_fall_s {
            Some(t) => FALL_PENALTY + FALL_RATE * (self.plan.scenario.duration_s - t),
            None => m.cost_j,
        };
        Ok((score, Some(m)))
    }
}

impl CostFunction for Problem<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, log_gains: &Self::Param) -> Result<f64, argmin::core::Error> {
        let gains: Vec<f64> = log_gains.iter().map(|l| 10f64.powf(*l)).collect();
        let (score, m) = self.evaluate(&gains)?;
        let mut log = self.log.lock().unwrap();
        log.evaluations += 1;
        if m.as_ref().is_none_or(|m| m.fell) {
            log.falls += 1;
        }
        if log.best.as_ref().is_none_or(|(b, _)| score < *b) {
            log.best = Some((score, gains));
        }
        let best = log.best.as_ref().map(|b| b.0).unwrap_or(f64::NAN);
        self.bar.set_message(format!(
            "{} candidates ({} fell) · best J {}",
            log.evaluations,
            log.falls,
            report::sig(best)
        ));
        self.bar.tick();
        Ok(score)
    }
}

/// The start preset's value of every key, from the controller the preset builds.
fn start_gains(entry: &ControllerConfig, base: &Config, keys: &[&str]) -> Result<Vec<f64>> {
    let controller = balance_controller::build(entry, base)?;
    let params: BTreeMap<&str, ParamValue> = controller.params().into_iter().collect();
    keys.iter()
        .map(|k| match params.get(k) {
            Some(ParamValue::Number(v)) if *v > 0.0 => Ok(*v),
            other => bail!(
                "{}'s {k} is {other:?}; autotune needs a positive number to start from",
                entry.algo
            ),
        })
        .collect()
}

/// The TOML a user pastes into a config's controllers.
pub fn preset_toml(entry: &ControllerConfig) -> String {
    let params: Vec<String> = entry
        .params
        .iter()
        .map(|(k, v)| format!("{k} = {v}"))
        .collect();
    format!(
        "[[controllers]]\nname = \"{}\"\nalgo = \"{}\"\n{}params = {{ {} }}\n",
        entry.name,
        entry.algo,
        entry
            .preset
            .as_ref()
            .map(|p| format!("preset = \"{p}\"\n"))
            .unwrap_or_default(),
        params.join(", ")
    )
}

pub fn autotune(args: AutotuneArgs) -> Result<ExitCode> {
    let keys = keys(&args.algo)?;
    let mut base = args.setup.base()?;
    let preset = args.preset.clone().unwrap_or_else(|| {
        if args.algo == "pid" {
            "paper-50".into()
        } else {
            "paper".into()
        }
    });
    let baseline = Contender::resolve(&format!("{}:{preset}", args.algo), &base)?;
    let name = args.name.unwrap_or_else(|| {
        format!("{}-tuned", args.algo)
            .parse()
            .expect("a valid name")
    });
    let start = ControllerConfig {
        name,
        restart: Restart::Never,
        ..baseline.config.clone()
    };
    let x0 = start_gains(&start, &base, keys)?;
    let scenario = Scenario::load(&args.scenario)?;
    let plan = Plan::new(
        scenario,
        args.setup.rate_hz,
        args.setup.duration,
        base.clone(),
        vec![baseline.clone()],
    )?;
    let dir = args.out.join("candidates");
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;

    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_prefix(format!("autotune {} on {}", args.algo, plan.scenario.name));
    bar.set_style(
        indicatif::ProgressStyle::with_template("{prefix} {spinner} {elapsed} · {msg}")
            .expect("a valid template"),
    );
    let problem = Problem {
        plan: &plan,
        start: &start,
        keys,
        dir,
        log: Mutex::new(Log::default()),
        bar: bar.clone(),
    };
    let l0: Vec<f64> = x0.iter().map(|g| g.log10()).collect();
    let mut simplex = vec![l0.clone()];
    for i in 0..l0.len() {
        let mut v = l0.clone();
        v[i] += STEP;
        simplex.push(v);
    }
    let solver = NelderMead::new(simplex).with_sd_tolerance(1e-6)?;
    let result = Executor::new(problem, solver)
        .configure(|s| s.max_iters(args.max_iters))
        .run()
        .context("the search failed")?;
    bar.finish();
    let problem = result
        .problem
        .problem
        .as_ref()
        .expect("the problem comes back");
    let log = problem.log.lock().unwrap();
    let Some((best_score, best)) = log.best.clone() else {
        bail!("no candidate was evaluated");
    };
    let iterations = result.state().get_iter();
    if best_score >= FALL_PENALTY {
        bail!(
            "every one of {} candidates fell on {}; start from another --preset",
            log.evaluations,
            plan.scenario.name
        );
    }

    // The preset as printed (4 significant digits) is what the user gets: compare that.
    let mut tuned = problem.entry(&best.iter().map(|g| round_sig(*g, 4)).collect::<Vec<_>>());
    tuned.restart = Restart::Never;
    base.controllers.retain(|c| c.name != tuned.name);
    base.controllers.push(tuned.clone());
    let tuned_path = args.out.join("tuned.toml");
    std::fs::write(&tuned_path, base.to_toml())
        .with_context(|| format!("cannot write {}", tuned_path.display()))?;
    let contenders = vec![
        baseline,
        Contender {
            label: tuned.name.to_string(),
            config: tuned.clone(),
        },
    ];
    let check = Plan::new(
        plan.scenario.clone(),
        Some(plan.rate_hz),
        None,
        base,
        contenders,
    )?;
    let runs_dir = args.out.join("runs");
    std::fs::create_dir_all(&runs_dir)?;
    let runs: Vec<Run> = run_all(&check, &runs_dir, 2);
    report::write_all(&check, &runs, &args.out)?;
    balance_ipc::note!(
        "balance autotune: {} Nelder–Mead iterations, {} candidates through the lockstep graph \
         ({} fell); wrote {}",
        iterations,
        log.evaluations,
        log.falls,
        tuned_path.display()
    );
    println!(
        "# Tuned by `balance autotune --algo {} --scenario {}` from {preset}:",
        args.algo, plan.scenario.name
    );
    println!("{}", preset_toml(&tuned));
    print!("{}", report::markdown(&check, &runs));
    let tuned_run = &runs[1];
    match &tuned_run.outcome {
        Ok((_, m)) if !m.fell => Ok(ExitCode::SUCCESS),
        Ok(_) => bail!("the tuned gains, rounded as printed, fell in the check run"),
        Err(e) => bail!("the check run of the tuned gains failed: {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_keeps_four_significant_digits() {
        assert_eq!(round_sig(61.23456, 4), 61.23);
        assert_eq!(round_sig(0.0512345, 4), 0.05123);
        assert_eq!(round_sig(12345.6, 4), 12350.0);
        assert_eq!(round_sig(0.0, 4), 0.0);
    }

    #[test]
    fn the_preset_pastes_into_a_config() {
        let base = Config::default_config();
        let mut entry = Contender::resolve("pid:paper-50", &base).unwrap().config;
        entry.name = "pid-tuned".parse().unwrap();
        entry.params.insert("kp".into(), ParamValue::Number(61.23));
        entry.params.insert("kd".into(), ParamValue::Number(0.07));
        let text = format!("{}{}", base.to_toml(), preset_toml(&entry));
        let config = Config::from_toml(&text).unwrap();
        let got = config.controller(&entry.name).unwrap();
        assert_eq!(got.params, entry.params);
        assert_eq!(got.preset.as_deref(), Some("paper-50"));
    }

    #[test]
    fn start_gains_are_the_preset_s() {
        let base = Config::default_config();
        let entry = Contender::resolve("pid:paper-50", &base).unwrap().config;
        assert_eq!(
            start_gains(&entry, &base, keys("pid").unwrap()).unwrap(),
            [50.0, 0.8, 0.05]
        );
        assert!(keys("lqr").unwrap_err().to_string().contains("pid, fuzzy"));
    }
}
