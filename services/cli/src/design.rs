//! The design tools, `balance gains lqr` and `balance surface fuzzy`: what a controller
//! design does, printed without starting a graph, so that a control engineer can check
//! gains, poles and the loop rate (or plot the fuzzy surface) before a run. Both are thin
//! over the controller crate's public design API (`lqr::design`, `fuzzy::surface`); nothing
//! here computes control itself.
//!
//! Conventions (as in the controllers): the LQR gains act on the horizontal force `u` [N]
//! that the paper's weights are stated for, `u = −K·x`; the wheel torque is `τ = r·u` with
//! `r` the wheel radius, so the torque gains are `K_τ = r·K`. Pitch is positive leaning
//! forward, so the pitch gains have the opposite sign to the paper's (CTMS) ones.

use std::io::{self, BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{anyhow, bail, Context, Result};
use balance_controller::fuzzy::{self, Fuzzy, Rules};
use balance_controller::lqr::{self, Design, DesignKind, StateModel};
use balance_types::{Config, RobotModel};
use clap::{Args, Subcommand};
use serde_json::{json, Value};

use crate::Overrides;

#[derive(Subcommand, Debug)]
pub enum GainsCommand {
    /// LQR gains K (u = −K·x, force [N]; torque τ = r·u) for Q = diag(q) and R = r, the
    /// closed-loop poles, and whether a loop at --rate-hz is stable, on the design model and
    /// on the whole robot. Options given override the --preset's.
    Lqr(LqrArgs),
}

#[derive(Args, Debug)]
pub struct LqrArgs {
    /// Start from this lqr preset's model, design and weights (Q1R1, Q2R2, Q1R1-discrete,
    /// full).
    #[arg(long)]
    pub preset: Option<String>,
    /// Linearisation: `pitch` ([pitch, pitch rate]) or `full` ([x, v, pitch, pitch rate]);
    /// default the preset's, else pitch.
    #[arg(long)]
    pub model: Option<String>,
    /// Diagonal of Q in the model's state order, comma-separated: pitch model q1 [1/rad²],
    /// q2 [s²/rad²]; full model x [1/m²], v [s²/m²], pitch, pitch rate.
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub q: Option<Vec<f64>>,
    /// Input weight R on the force [1/N²].
    #[arg(long, allow_negative_numbers = true)]
    pub r: Option<f64>,
    /// `continuous` (CARE) or `discrete` (DARE of the zero-order-hold model at --rate-hz);
    /// default the preset's, else continuous.
    #[arg(long)]
    pub design: Option<String>,
    /// Loop rate [Hz] the gains are checked at (and a discrete design is made for); default
    /// the config's run.rate_hz.
    #[arg(long, allow_negative_numbers = true)]
    pub rate_hz: Option<f64>,
    /// Take the robot model (and default rate) from this config; default the embedded one.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print one JSON object (field names in README.md, "Design tools") instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Subcommand, Debug)]
pub enum SurfaceCommand {
    /// The fuzzy controller's surface u(e, de) as CSV `e,de,u` on the N×N lattice of the
    /// normalised inputs [−1, 1]², e varying slowest. In physical units (the default) e is
    /// in rad (e_n / e_scale, the preset's 5 /rad), de in rad/s (de_n / de_scale, 0.5 s/rad)
    /// and u in N·m (u_scale · u_n, u_scale = the config's plant.max_torque_nm); the scales
    /// are also printed on stderr.
    Fuzzy(FuzzySurfaceArgs),
}

#[derive(Args, Debug)]
pub struct FuzzySurfaceArgs {
    /// Rule table: `paper` or `pd`.
    #[arg(long, default_value = "paper")]
    pub rules: String,
    /// Lattice points per input, 2 to 1001.
    #[arg(long, default_value_t = 21, allow_negative_numbers = true)]
    pub grid: i64,
    /// Print the normalised e_n, de_n, u_n in [−1, 1] instead of physical units.
    #[arg(long)]
    pub normalized: bool,
    /// Take the torque limit (u_scale) from this config; default the embedded one.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// Largest lattice accepted: 1001² ≈ 1e6 rows.
const GRID_MAX: i64 = 1001;
/// The loop rates a config accepts, (0, MAX_RATE_HZ].
const MAX_RATE_HZ: f64 = 1e6;

fn load_config(path: &Option<PathBuf>) -> Result<Config> {
    Overrides {
        config: path.clone(),
        ..Overrides::default()
    }
    .load()
}

/// Writes `text` to stdout; a closed pipe (`| head`) is not an error.
fn emit(write: impl FnOnce(&mut dyn Write) -> io::Result<()>) -> Result<ExitCode> {
    let stdout = io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    match write(&mut out).and_then(|()| out.flush()) {
        Ok(()) => Ok(ExitCode::SUCCESS),
        Err(e) if e.kind() == io::ErrorKind::BrokenPipe => Ok(ExitCode::SUCCESS),
        Err(e) => Err(e).context("cannot write to stdout"),
    }
}

pub fn gains(command: GainsCommand) -> Result<ExitCode> {
    match command {
        GainsCommand::Lqr(args) => gains_lqr(&args),
    }
}

pub fn surface(command: SurfaceCommand) -> Result<ExitCode> {
    match command {
        SurfaceCommand::Fuzzy(args) => surface_fuzzy(&args),
    }
}

/// What `balance gains lqr` designs, after the preset and the options are merged.
#[derive(Debug, Clone, PartialEq)]
struct Request {
    preset: Option<String>,
    model: StateModel,
    kind: DesignKind,
    q: Vec<f64>,
    r: f64,
    rate_hz: f64,
}

/// The states of a model: (JSON name, text label, unit).
fn states(model: StateModel) -> &'static [(&'static str, &'static str, &'static str)] {
    match model {
        StateModel::Pitch => &[
            ("pitch_rad", "pitch", "rad"),
            ("pitch_rate_radps", "pitch rate", "rad/s"),
        ],
        StateModel::Full => &[
            ("x_m", "x", "m"),
            ("v_mps", "v", "m/s"),
            ("pitch_rad", "pitch", "rad"),
            ("pitch_rate_radps", "pitch rate", "rad/s"),
        ],
    }
}

/// An example of weights for a model, for error messages.
fn example_q(model: StateModel) -> &'static str {
    match model {
        StateModel::Pitch => "10,100",
        StateModel::Full => "100,10,100,1",
    }
}

fn join(values: &[f64]) -> String {
    values
        .iter()
        .map(|v| v.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

/// Merges `--preset` with the explicit options and checks every value, naming the option.
fn request(args: &LqrArgs, default_rate_hz: f64) -> Result<Request> {
    let preset = match &args.preset {
        Some(name) => Some(lqr::preset_weights(name).map_err(|e| anyhow!("--preset: {e}"))?),
        None => None,
    };
    let model = match &args.model {
        Some(text) => StateModel::parse(text).map_err(|e| anyhow!("--model: {e}"))?,
        None => preset.as_ref().map_or(StateModel::Pitch, |w| w.model),
    };
    let kind = match &args.design {
        Some(text) => DesignKind::parse(text).map_err(|e| anyhow!("--design: {e}"))?,
        None => preset.as_ref().map_or(DesignKind::Continuous, |w| w.kind),
    };
    // A preset's weights belong to its model; another model needs weights of its own.
    let base = preset.as_ref().filter(|w| w.model == model);
    let n = model.states();
    let names: Vec<&str> = states(model).iter().map(|s| s.1).collect();
    let q = match (&args.q, base, &preset) {
        (Some(q), _, _) => q.clone(),
        (None, Some(w), _) => w.q.clone(),
        (None, None, Some(w)) => bail!(
            "--model {} differs from the preset's model ({}), whose weights do not apply; give \
             the {n} weights of the {} model ({}) with --q, e.g. --q {}, and --r",
            model.name(),
            w.model.name(),
            model.name(),
            names.join(", "),
            example_q(model)
        ),
        (None, None, None) => bail!(
            "--q is missing: give the {n} weights of the {} model ({}), e.g. --q {}, or start \
             from --preset NAME (presets: {})",
            model.name(),
            names.join(", "),
            example_q(model),
            lqr::PRESETS.join(", ")
        ),
    };
    if q.len() != n {
        bail!(
            "--q {} has {} weight(s) but the {} model has {n} states ({}); give {n} \
             comma-separated weights, e.g. --q {}",
            join(&q),
            q.len(),
            model.name(),
            names.join(", "),
            example_q(model)
        );
    }
    for (i, w) in q.iter().enumerate() {
        if !(w.is_finite() && *w >= 0.0) {
            bail!(
                "--q {}: q{} = {w} is not a weight; give finite numbers >= 0, e.g. --q {}",
                join(&q),
                i + 1,
                example_q(model)
            );
        }
    }
    let r = match (args.r, base) {
        (Some(r), _) => r,
        (None, Some(w)) => w.r,
        (None, None) => bail!(
            "--r is missing: give the input weight on the force [1/N²], e.g. --r 0.001, or \
             start from --preset NAME (presets: {})",
            lqr::PRESETS.join(", ")
        ),
    };
    if !(r.is_finite() && r > 0.0) {
        bail!("--r {r} is not an input weight; give a finite number > 0 [1/N²], e.g. --r 0.001");
    }
    let rate_hz = args.rate_hz.unwrap_or(default_rate_hz);
    if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= MAX_RATE_HZ) {
        bail!(
            "--rate-hz {rate_hz} is not a loop rate; give a number in (0, {MAX_RATE_HZ}] Hz, \
             e.g. --rate-hz 1000"
        );
    }
    Ok(Request {
        preset: args.preset.clone(),
        model,
        kind,
        q,
        r,
        rate_hz,
    })
}

/// A designed request and what it does.
struct Report {
    request: Request,
    wheel_radius_m: f64,
    friction_nspm: f64,
    design: Design,
    /// The lowest loop rate at which continuous gains are stable (design model); `None` for
    /// a discrete design, whose gains are made for `rate_hz` itself.
    min_stable_rate_hz: Option<f64>,
}

fn report(request: Request, robot: &RobotModel) -> Result<Report> {
    let design = lqr::design(
        robot,
        request.model,
        &request.q,
        request.r,
        request.kind,
        request.rate_hz,
    )?;
    let min_stable_rate_hz = match request.kind {
        DesignKind::Continuous => lqr::min_stable_rate_hz(robot, request.model, &design.k_force),
        DesignKind::Discrete => None,
    };
    Ok(Report {
        request,
        wheel_radius_m: robot.wheel_radius_m,
        friction_nspm: robot.friction_nspm,
        design,
        min_stable_rate_hz,
    })
}

fn gains_lqr(args: &LqrArgs) -> Result<ExitCode> {
    let config = load_config(&args.config)?;
    let request = request(args, config.run.rate_hz)?;
    let report = report(request, &config.model)?;
    let text = if args.json {
        format!("{}\n", report_json(&report))
    } else {
        report_text(&report)
    };
    emit(|out| out.write_all(text.as_bytes()))
}

/// `x` with 6 significant digits (see [`sig_n`]).
fn sig(x: f64) -> String {
    sig_n(x, 6)
}

/// `x` with `digits` significant digits: plain between 1e-4 and 1e6, else scientific.
fn sig_n(x: f64, digits: usize) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{}", x + 0.0);
    }
    let exponent = x.abs().log10().floor();
    let top = digits as f64 - 1.0;
    if (-4.0..6.0).contains(&exponent) {
        let decimals = (top - exponent).max(0.0) as usize;
        let s = format!("{x:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        let s = format!("{x:.*e}", digits.saturating_sub(1));
        match s.split_once('e') {
            Some((mantissa, exp)) if mantissa.contains('.') => {
                let m = mantissa.trim_end_matches('0').trim_end_matches('.');
                format!("{m}e{exp}")
            }
            _ => s,
        }
    }
}

/// Complex numbers as text, conjugate pairs (adjacent after the design's sort) as `a ± bj`.
fn complex_list(z: &[(f64, f64)]) -> Vec<String> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < z.len() {
        let (re, im) = z[i];
        let conjugate = z.get(i + 1).is_some_and(|(re2, im2)| {
            im != 0.0
                && (re2 - re).abs() <= 1e-9 * re.abs().max(1.0)
                && (im2 + im).abs() <= 1e-9 * im.abs()
        });
        if conjugate {
            out.push(format!("{} ± {}j", sig(re), sig(im.abs())));
            i += 2;
        } else {
            if im == 0.0 {
                out.push(sig(re));
            } else {
                let sign = if im < 0.0 { '−' } else { '+' };
                out.push(format!("{} {sign} {}j", sig(re), sig(im.abs())));
            }
            i += 1;
        }
    }
    out
}

fn list(values: &[f64]) -> String {
    values
        .iter()
        .map(|v| sig(*v))
        .collect::<Vec<_>>()
        .join(", ")
}

fn max(values: &[f64]) -> f64 {
    values.iter().copied().fold(0.0, f64::max)
}

/// The gain units of one state: (force gain, torque gain).
fn gain_units(unit: &str) -> (String, String) {
    match unit {
        "rad" => ("N/rad".into(), "N·m/rad".into()),
        "rad/s" => ("N·s/rad".into(), "N·m·s/rad".into()),
        "m" => ("N/m".into(), "N·m/m".into()),
        _ => ("N·s/m".into(), "N·m·s/m".into()),
    }
}

fn report_text(rep: &Report) -> String {
    let (req, d) = (&rep.request, &rep.design);
    let st = states(req.model);
    let state_list: Vec<&str> = st.iter().map(|s| s.1).collect();
    let mut t = String::new();
    let mut line = |s: String| {
        t.push_str(&s);
        t.push('\n');
    };
    let kind = match req.kind {
        DesignKind::Continuous => "continuous design (CARE)",
        DesignKind::Discrete => "discrete design (DARE, zero-order hold)",
    };
    let preset = req
        .preset
        .as_deref()
        .map_or(String::new(), |p| format!(", from preset {p}"));
    line(format!(
        "LQR: {} model [{}], {kind}{preset}",
        req.model.name(),
        state_list.join(", ")
    ));
    line(format!(
        "Q = diag({}), R = {} 1/N²; loop rate {} Hz; wheel radius r = {} m",
        list(&req.q),
        sig(req.r),
        sig(req.rate_hz),
        sig(rep.wheel_radius_m)
    ));
    line(String::new());
    line("gains, u = −K·x (u: force on the cart [N]; wheel torque τ = r·u, so K_τ = r·K):".into());
    line(format!(
        "  {:<20} {:>20} {:>22}",
        "state", "K (force)", "K_τ (torque)"
    ));
    for ((name, unit), (kf, kt)) in st
        .iter()
        .map(|s| (s.1, s.2))
        .zip(d.k_force.iter().zip(&d.k_torque))
    {
        let (uf, ut) = gain_units(unit);
        line(format!(
            "  {:<20} {:>20} {:>22}",
            format!("{name} [{unit}]"),
            format!("{} {uf}", sig(*kf)),
            format!("{} {ut}", sig(*kt))
        ));
    }
    line(String::new());
    let poles: Vec<(f64, f64)> = d.poles.iter().map(|z| (z.re, z.im)).collect();
    match req.kind {
        DesignKind::Continuous => {
            line(format!(
                "closed-loop poles, eig(A − B·K) [rad/s]: {}",
                complex_list(&poles).join(", ")
            ));
            match rep.min_stable_rate_hz {
                Some(f) => line(format!(
                    "lowest loop rate at which these gains, held by a zero-order hold, are \
                     stable: {} Hz",
                    sig_n(f, 4)
                )),
                None => line("these gains are unstable even sampled at 10 MHz".into()),
            }
        }
        DesignKind::Discrete => {
            let magnitudes: Vec<f64> = d.poles.iter().map(|z| z.norm()).collect();
            line(format!(
                "closed-loop poles, eig(Ad − Bd·K) at {} Hz: |z| = {}",
                sig(req.rate_hz),
                list(&magnitudes)
            ));
            line("(a discrete design is made for its loop rate; redesign for another rate)".into());
        }
    }
    line(String::new());
    line(format!(
        "at {} Hz (gains held for one tick, zero-order hold):",
        sig(req.rate_hz)
    ));
    let verdict = |stable: bool| if stable { "stable" } else { "UNSTABLE" };
    line(format!(
        "  {} model: max |z| = {} → {}",
        req.model.name(),
        sig(max(&d.sampled_magnitudes)),
        verdict(d.stable_at_rate)
    ));
    if !d.stable_at_rate {
        let hint = match rep.min_stable_rate_hz {
            Some(f) => format!(
                "the loop is slower than the {} Hz these continuous gains need: it chatters\n    \
                 at the torque limit; use --design discrete or a faster loop",
                sig_n(f, 4)
            ),
            None => "lower the weights or use --design discrete".into(),
        };
        line(format!("    {hint}"));
    }
    let robot_states = match req.model {
        StateModel::Pitch => "v, pitch, pitch rate",
        StateModel::Full => "x, v, pitch, pitch rate",
    };
    line(format!(
        "  whole robot [{robot_states}]: max |z| = {} → {}",
        sig(max(&d.robot_magnitudes)),
        verdict(d.robot_stable_at_rate)
    ));
    if req.model == StateModel::Pitch && !d.robot_stable_at_rate {
        if d.stable_at_rate {
            let growth = max(&d.robot_magnitudes).ln() * req.rate_hz;
            line(format!(
                "    a pitch-only design feeds back neither x nor v: the cart's friction\n    \
                 (b = {} N·s/m) tips the body, and one slow mode grows at {} 1/s (e-folding\n    \
                 time {} s): the cart runs away, faster and faster, until the robot falls\n    \
                 (the pitch presets at 1 kHz from 0.1 rad: after 17-22 s)",
                sig(rep.friction_nspm),
                sig_n(growth, 4),
                sig_n(1.0 / growth, 3)
            ));
        } else {
            line("    unstable already on the pitch model (above)".into());
        }
        line("    to hold the cart as well, design on --model full (e.g. --preset full)".into());
    }
    line(String::new());
    line(format!(
        "Riccati relative residual {:.1e}. Sign: pitch is positive leaning forward, so the\n\
         pitch gains have the opposite sign to the paper's.",
        d.relative_residual
    ));
    t
}

fn complex_json(z: impl Iterator<Item = (f64, f64)>) -> Value {
    Value::Array(z.map(|(re, im)| json!({"re": re, "im": im})).collect())
}

fn report_json(rep: &Report) -> Value {
    let (req, d) = (&rep.request, &rep.design);
    let robot_states: &[&str] = match req.model {
        StateModel::Pitch => &["v_mps", "pitch_rad", "pitch_rate_radps"],
        StateModel::Full => &["x_m", "v_mps", "pitch_rad", "pitch_rate_radps"],
    };
    json!({
        "preset": req.preset,
        "model": req.model.name(),
        "design": req.kind.name(),
        "states": states(req.model).iter().map(|s| s.0).collect::<Vec<_>>(),
        "q": req.q,
        "r": req.r,
        "rate_hz": req.rate_hz,
        "wheel_radius_m": rep.wheel_radius_m,
        "k_force": d.k_force,
        "k_torque": d.k_torque,
        "poles": complex_json(d.poles.iter().map(|z| (z.re, z.im))),
        "pole_magnitudes": d.poles.iter().map(|z| z.norm()).collect::<Vec<_>>(),
        "min_stable_rate_hz": rep.min_stable_rate_hz,
        "sampled_poles": complex_json(d.sampled_poles.iter().map(|z| (z.re, z.im))),
        "sampled_magnitudes": d.sampled_magnitudes,
        "stable_at_rate": d.stable_at_rate,
        "robot_states": robot_states,
        "robot_poles": complex_json(d.robot_poles.iter().map(|z| (z.re, z.im))),
        "robot_magnitudes": d.robot_magnitudes,
        "robot_stable_at_rate": d.robot_stable_at_rate,
        "relative_residual": d.relative_residual,
    })
}

/// The physical scales of a fuzzy preset: e [rad] = e_n / e_scale, de [rad/s] = de_n /
/// de_scale, u [N·m] = u_scale · u_n.
fn fuzzy_scales(rules: Rules, config: &Config) -> Result<(f64, f64, f64)> {
    let f = Fuzzy::new(false, Some(rules.name()), config)?;
    Ok((f.e_scale, f.de_scale, f.u_scale))
}

/// `x` for CSV: the shortest text that reads back as `x`, scientific if tiny or huge, and
/// −0 as 0.
fn csv_number(x: f64) -> String {
    let x = x + 0.0;
    if x == 0.0 || (1e-5..1e16).contains(&x.abs()) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// The CSV of a fuzzy surface (`e,de,u` and N² rows); `scales = None` for normalised values.
fn surface_csv(rules: Rules, grid: usize, scales: Option<(f64, f64, f64)>) -> String {
    let (e_scale, de_scale, u_scale) = scales.unwrap_or((1.0, 1.0, 1.0));
    let mut csv = String::with_capacity(24 * grid * grid + 8);
    csv.push_str("e,de,u\n");
    for (e, de, u) in fuzzy::surface(rules, grid) {
        let row = format!(
            "{},{},{}\n",
            csv_number(e / e_scale),
            csv_number(de / de_scale),
            csv_number(u * u_scale)
        );
        csv.push_str(&row);
    }
    csv
}

fn surface_fuzzy(args: &FuzzySurfaceArgs) -> Result<ExitCode> {
    let rules = Rules::parse(&args.rules).map_err(|e| anyhow!("--rules: {e}"))?;
    if !(2..=GRID_MAX).contains(&args.grid) {
        bail!(
            "--grid {} is out of range; give 2 to {GRID_MAX} points per input (the surface has \
             N×N rows), e.g. --grid 21",
            args.grid
        );
    }
    let grid = usize::try_from(args.grid).context("--grid")?;
    let config = load_config(&args.config)?;
    let scales = if args.normalized {
        balance_ipc::note!(
            "balance: fuzzy surface, rules {}, {grid}×{grid}, normalised: e_n, de_n, u_n in [−1, 1]",
            rules.name()
        );
        None
    } else {
        let (e, de, u) = fuzzy_scales(rules, &config)?;
        balance_ipc::note!(
            "balance: fuzzy surface, rules {}, {grid}×{grid}: e [rad] = e_n / {e}, de [rad/s] \
             = de_n / {de}, u [N·m] = {u} · u_n",
            rules.name()
        );
        Some((e, de, u))
    };
    let csv = surface_csv(rules, grid, scales);
    emit(|out| out.write_all(csv.as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(preset: Option<&str>, model: Option<&str>, q: Option<Vec<f64>>) -> LqrArgs {
        LqrArgs {
            preset: preset.map(String::from),
            model: model.map(String::from),
            q,
            r: None,
            design: None,
            rate_hz: None,
            config: None,
            json: false,
        }
    }

    #[test]
    fn significant_digits() {
        // (value, text)
        let cases = [
            (0.0, "0"),
            (-0.0, "0"),
            (-111.0927306427411, "-111.093"),
            (-3644.330671562622, "-3644.33"),
            (0.0316, "0.0316"),
            (1000.0, "1000"),
            (0.9999682028395727, "0.999968"),
            (2.5e-16, "2.5e-16"),
            (1e7, "1e7"),
            (123456.7, "123457"),
        ];
        for (x, want) in cases {
            assert_eq!(sig(x), want, "{x}");
        }
        assert_eq!(sig_n(1822.8132949038027, 4), "1823");
        assert_eq!(sig_n(6.127, 3), "6.13");
        // (value, CSV text)
        let cases = [
            (-0.0, "0"),
            (0.2, "0.2"),
            (-0.8333333333333334, "-0.8333333333333334"),
            (1.3877787807814457e-17, "1.3877787807814457e-17"),
        ];
        for (x, want) in cases {
            assert_eq!(csv_number(x), want, "{x}");
            assert_eq!(want.parse::<f64>().ok(), Some(x + 0.0));
        }
        assert_eq!(
            complex_list(&[(-2.5, -1.25), (-2.5, 1.25), (-9.0, 0.0), (1.0, 0.5)]),
            ["-2.5 ± 1.25j", "-9", "1 + 0.5j"]
        );
    }

    #[test]
    fn preset_and_options_merge() {
        // (args, model, kind, q, r)
        let q1 = lqr::preset_weights("Q1R1").unwrap();
        let full = lqr::preset_weights("full").unwrap();
        let mut discrete = args(Some("Q1R1"), None, None);
        discrete.design = Some("discrete".into());
        discrete.r = Some(0.5);
        let cases = [
            (
                args(Some("Q1R1"), None, None),
                StateModel::Pitch,
                DesignKind::Continuous,
                q1.q.clone(),
                q1.r,
            ),
            (
                args(Some("full"), None, None),
                StateModel::Full,
                DesignKind::Continuous,
                full.q.clone(),
                full.r,
            ),
            (
                discrete,
                StateModel::Pitch,
                DesignKind::Discrete,
                q1.q.clone(),
                0.5,
            ),
            (
                LqrArgs {
                    r: Some(2.0),
                    ..args(None, Some("full"), Some(vec![1.0, 2.0, 3.0, 4.0]))
                },
                StateModel::Full,
                DesignKind::Continuous,
                vec![1.0, 2.0, 3.0, 4.0],
                2.0,
            ),
        ];
        for (a, model, kind, q, r) in cases {
            let got = request(&a, 1000.0).unwrap();
            assert_eq!((got.model, got.kind, &got.q, got.r), (model, kind, &q, r));
            assert_eq!(got.rate_hz, 1000.0);
        }
    }

    #[test]
    fn bad_requests_name_the_option_and_the_fix() {
        let with = |f: &dyn Fn(&mut LqrArgs)| {
            let mut a = args(Some("Q1R1"), None, None);
            f(&mut a);
            a
        };
        // (args, texts the error must contain)
        let cases: Vec<(LqrArgs, &[&str])> = vec![
            (
                with(&|a| a.q = Some(vec![f64::NAN, 1.0])),
                &["q1 = NaN", ">= 0"],
            ),
            (with(&|a| a.r = Some(-1.0)), &["--r -1", "> 0"]),
            (with(&|a| a.r = Some(f64::INFINITY)), &["--r inf"]),
            (
                with(&|a| a.q = Some(vec![1.0, 2.0, 3.0])),
                &["--q 1,2,3", "3 weight(s)", "give 2"],
            ),
            (
                with(&|a| a.preset = Some("Q3R3".into())),
                &["Q3R3", "Q1R1-discrete"],
            ),
            (
                with(&|a| a.model = Some("half".into())),
                &["--model", "pitch, full"],
            ),
            (
                with(&|a| a.model = Some("full".into())),
                &["--model full differs", "4 weights", "100,10,100,1"],
            ),
            (
                args(None, Some("full"), None),
                &["--q is missing", "4 weights", "100,10,100,1"],
            ),
            (with(&|a| a.design = Some("magic".into())), &["--design"]),
            (with(&|a| a.rate_hz = Some(0.0)), &["--rate-hz 0", "1000"]),
            (with(&|a| a.rate_hz = Some(f64::NAN)), &["--rate-hz NaN"]),
            (args(None, None, Some(vec![1.0, 1.0])), &["--r is missing"]),
        ];
        for (a, needles) in cases {
            let err = request(&a, 1000.0).expect_err("refused").to_string();
            for needle in needles {
                assert!(err.contains(needle), "{a:?}: {needle:?} not in {err}");
            }
        }
    }

    #[test]
    fn text_report_says_what_is_stable() {
        let robot = RobotModel::default();
        // (preset, rate, texts the report must contain)
        let cases: [(&str, f64, &[&str]); 3] = [
            (
                "Q1R1",
                1000.0,
                &[
                    "-111.093 N/rad",
                    "-3.51053 N·m/rad",
                    "-3644.33",
                    "UNSTABLE",
                    "chatters",
                ],
            ),
            (
                "Q1R1-discrete",
                1000.0,
                &[
                    "|z| = 0.0657205, 0.999682",
                    "pitch model: max |z| = 0.999682 → stable",
                    "runs away",
                ],
            ),
            ("full", 1000.0, &["-2.50676 ± 1.35411j", "→ stable\n"]),
        ];
        for (preset, rate, needles) in cases {
            let a = LqrArgs {
                rate_hz: Some(rate),
                ..args(Some(preset), None, None)
            };
            let text = report_text(&report(request(&a, rate).unwrap(), &robot).unwrap());
            for needle in needles {
                assert!(text.contains(needle), "{preset}: {needle:?} not in\n{text}");
            }
            if preset == "full" {
                assert!(!text.contains("UNSTABLE"), "{text}");
            }
        }
    }

    #[test]
    fn surface_csv_has_the_lattice_and_scales() {
        let config = Config::default_config();
        let scales = fuzzy_scales(Rules::Pd, &config).unwrap();
        assert_eq!(scales, (5.0, 0.5, config.plant.max_torque_nm));
        // (scales, grid, first data row, last data row)
        let cases = [
            (None, 3, "-1,-1,", "1,1,"),
            (Some(scales), 3, "-0.2,-2,", "0.2,2,"),
        ];
        for (s, grid, first, last) in cases {
            let csv = surface_csv(Rules::Pd, grid, s);
            let lines: Vec<&str> = csv.lines().collect();
            assert_eq!(lines[0], "e,de,u");
            assert_eq!(lines.len(), 1 + grid * grid);
            assert!(lines[1].starts_with(first), "{}", lines[1]);
            assert!(
                lines[grid * grid].starts_with(last),
                "{}",
                lines[grid * grid]
            );
            let centre = lines[1 + grid * grid / 2];
            let u: f64 = centre.trim_start_matches("0,0,").parse().unwrap();
            assert!(centre.starts_with("0,0,") && u.abs() < 1e-12, "{centre}");
        }
    }
}
