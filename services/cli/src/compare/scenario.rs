//! Scenarios: the conditions a comparison puts every controller through (initial state,
//! pushes, sensor noise and seed, duration, rate), as TOML files in `scenarios/`. The ones in
//! the repository are built into the binary, so `--scenario push` works anywhere; any other
//! value is read as a path.

use std::path::Path;

use anyhow::{bail, Context, Result};
use balance_types::config::{ControllerConfig, InitialState, Mode, Push, Restart, SensorConfig};
use balance_types::{Config, ControllerName};
use serde::{Deserialize, Serialize};

/// The scenarios of the repository's `scenarios/` folder, by name.
pub const BUNDLED: &[(&str, &str)] = &[
    (
        "recovery",
        include_str!("../../../../scenarios/recovery.toml"),
    ),
    ("push", include_str!("../../../../scenarios/push.toml")),
    ("noisy", include_str!("../../../../scenarios/noisy.toml")),
];

fn default_rate() -> f64 {
    1000.0
}

fn default_seed() -> u64 {
    1
}

fn default_settling_floor() -> f64 {
    0.001
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// The file's stem (or the bundled name); not part of the file.
    #[serde(skip)]
    pub name: String,
    /// One line saying what the scenario tests.
    pub description: String,
    /// Simulated seconds per controller.
    pub duration_s: f64,
    /// Loop rate [Hz]; `--rate-hz` overrides it.
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// Seed of the sensor noise: every controller sees the same noise sequence.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// State at t = 0 (absent fields are 0).
    #[serde(default)]
    pub initial: InitialState,
    /// Impulses on the body.
    #[serde(default)]
    pub pushes: Vec<Push>,
    /// The sensor's noise; absent = the default sensor.
    #[serde(default)]
    pub sensor: SensorConfig,
    /// The narrowest settling band [rad] (default 1 mrad, twice the default sensor's pitch
    /// noise): a noisy sensor keeps the true pitch jittering, so a band of 2 % of a small
    /// peak would call every controller unsettled.
    #[serde(default = "default_settling_floor")]
    pub settling_floor_rad: f64,
}

impl Scenario {
    /// A bundled scenario by name, or a scenario file by path.
    pub fn load(name_or_path: &str) -> Result<Self> {
        if let Some((name, text)) = BUNDLED.iter().find(|(n, _)| *n == name_or_path) {
            return Self::parse(name, text);
        }
        let path = Path::new(name_or_path);
        if !path.exists() {
            let names: Vec<&str> = BUNDLED.iter().map(|(n, _)| *n).collect();
            bail!(
                "scenario {name_or_path:?} is neither a bundled scenario ({}) nor a file",
                names.join(", ")
            );
        }
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read scenario {}", path.display()))?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| name_or_path.to_owned());
        Self::parse(&name, &text).with_context(|| format!("scenario {}", path.display()))
    }

    pub fn parse(name: &str, text: &str) -> Result<Self> {
        let mut s: Scenario =
            toml::from_str(text).with_context(|| format!("invalid scenario {name:?}"))?;
        s.name = name.to_owned();
        if !(s.duration_s.is_finite() && s.duration_s > 0.0) {
            bail!(
                "scenario {name:?}: duration_s = {} must be a positive number of seconds",
                s.duration_s
            );
        }
        if !(s.settling_floor_rad.is_finite() && s.settling_floor_rad >= 0.0) {
            bail!(
                "scenario {name:?}: settling_floor_rad = {} must be a non-negative angle in rad",
                s.settling_floor_rad
            );
        }
        Ok(s)
    }

    /// When the disturbance starts [s]: the first push, or 0 (an initial deviation).
    pub fn disturbance_at_s(&self) -> f64 {
        let tilted = self.initial != InitialState::default();
        match self.pushes.iter().map(|p| p.at_s).reduce(f64::min) {
            Some(at) if !tilted => at,
            _ => 0.0,
        }
    }

    /// The config of one controller's run: `base` (model, plant limits, cost weights, waits)
    /// with this scenario's conditions, in lockstep, `controller` the only and active one,
    /// nothing restarted. Validated like any config, so a bad value names its field.
    pub fn config(
        &self,
        base: &Config,
        controller: &ControllerConfig,
        rate_hz: f64,
    ) -> Result<Config> {
        let mut c = base.clone();
        c.run.mode = Mode::Lockstep;
        c.run.rate_hz = rate_hz;
        c.run.duration_s = Some(self.duration_s);
        c.run.seed = self.seed;
        c.plant.initial = self.initial;
        c.plant.pushes = self.pushes.clone();
        // One controller per run: a base config's swaps have nobody to swap to.
        c.plant.swaps.clear();
        // Runs proceed in parallel: one loop CPU for all of them would serialise them.
        c.run.loop_cpu = None;
        c.run.other_cpus.clear();
        c.sensor = SensorConfig {
            wait: base.sensor.wait,
            cpu: base.sensor.cpu,
            restart: Restart::Never,
            ..self.sensor
        };
        c.controllers = vec![ControllerConfig {
            restart: Restart::Never,
            ..controller.clone()
        }];
        c.plant.active_controller = controller.name;
        c.plant.fallback_controller = None;
        c.validate()
            .with_context(|| format!("scenario {:?} with {}", self.name, controller.name))?;
        crate::check_controllers(&c)?;
        Ok(c)
    }
}

/// One entry of `--controllers`: a controller of the base config by name, or `algo` /
/// `algo:preset` (e.g. `pid:paper-50`, `lqr:Q1R1`).
#[derive(Debug, Clone, PartialEq)]
pub struct Contender {
    /// As the user wrote it; the label of tables and plots.
    pub label: String,
    pub config: ControllerConfig,
}

impl Contender {
    pub fn resolve(spec: &str, base: &Config) -> Result<Self> {
        let spec = spec.trim();
        if let Ok(name) = spec.parse::<ControllerName>() {
            if let Some(entry) = base.controller(&name) {
                return Ok(Self {
                    label: spec.to_owned(),
                    config: entry.clone(),
                });
            }
        }
        let (algo, preset) = match spec.split_once(':') {
            Some((a, p)) => (a, Some(p.to_owned())),
            None => (spec, None),
        };
        let algos = balance_controller::algorithms();
        let Some((_, presets)) = algos.iter().find(|(a, _)| *a == algo) else {
            let names: Vec<String> = base
                .controllers
                .iter()
                .map(|c| c.name.to_string())
                .collect();
            let known: Vec<&str> = algos.iter().map(|(a, _)| *a).collect();
            bail!(
                "controller {spec:?} is neither a controller of the config ({}) nor an \
                 algorithm ({}); write e.g. pid:paper-50",
                names.join(", "),
                known.join(", ")
            );
        };
        if let Some(p) = &preset {
            if !presets.contains(&p.as_str()) {
                bail!(
                    "controller {spec:?}: {algo} has no preset {p:?}; its presets are {}",
                    presets.join(", ")
                );
            }
        }
        let name: ControllerName = sanitize(spec)
            .parse()
            .map_err(|e| anyhow::anyhow!("controller {spec:?}: {e}"))?;
        Ok(Self {
            label: spec.to_owned(),
            config: ControllerConfig {
                name,
                algo: algo.to_owned(),
                preset,
                params: Default::default(),
                restart: Restart::Never,
                fault: None,
                wait: None,
                cpu: None,
            },
        })
    }

    /// A name safe in file names and entity paths (the controller's name).
    pub fn slug(&self) -> &str {
        self.config.name.as_str()
    }
}

/// `lqr:Q1R1-discrete` → `lqr-q1r1-discrete`: lower case, anything else than a letter,
/// digit, `-` or `_` becomes `-`.
fn sanitize(spec: &str) -> String {
    spec.chars()
        .map(|c| {
            let c = c.to_ascii_lowercase();
            if c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// Resolves every spec; a label given twice is an error (its files would collide).
pub fn contenders(specs: &[String], base: &Config) -> Result<Vec<Contender>> {
    let mut out: Vec<Contender> = Vec::new();
    for spec in specs {
        let c = Contender::resolve(spec, base)?;
        if let Some(other) = out.iter().find(|o| o.slug() == c.slug()) {
            bail!(
                "controllers {:?} and {:?} would share the name {}; give each once",
                other.label,
                c.label,
                c.slug()
            );
        }
        out.push(c);
    }
    if out.is_empty() {
        bail!("no controllers to compare: give --controllers a,b,… or --paper");
    }
    Ok(out)
}

/// The paper's eight configurations (continuous LQR gains as the paper designed them),
/// then our own three: the discrete LQR at the loop rate, the full-state LQR, fuzzy `pd`.
pub const PAPER: &[&str] = &[
    "pid:paper-25",
    "pid:paper-50",
    "pid:paper-100",
    "pid:paper-1000",
    "fuzzy:paper",
    "fuzzy-pdi:paper",
    "lqr:Q1R1",
    "lqr:Q2R2",
    "lqr:Q1R1-discrete",
    "lqr:full",
    "fuzzy:pd",
];

/// How many of [`PAPER`] are the paper's own.
pub const PAPER_OWN: usize = 8;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bundled_scenarios_parse_and_build_a_valid_config() {
        let base = Config::default_config();
        for (name, _) in BUNDLED {
            let s = Scenario::load(name).unwrap();
            assert_eq!(&s.name, name);
            for spec in PAPER {
                let c = Contender::resolve(spec, &base).unwrap();
                let config = s.config(&base, &c.config, s.rate_hz).unwrap();
                assert_eq!(config.controllers.len(), 1);
                assert_eq!(config.plant.active_controller, c.config.name);
                assert_eq!(config.run.mode, Mode::Lockstep);
            }
        }
    }

    #[test]
    fn the_disturbance_starts_at_the_first_push_unless_tilted() {
        assert_eq!(Scenario::load("push").unwrap().disturbance_at_s(), 1.0);
        assert_eq!(Scenario::load("recovery").unwrap().disturbance_at_s(), 0.0);
    }

    #[test]
    fn specs_resolve_to_config_entries_or_algorithm_presets() {
        let base = Config::default_config();
        let c = Contender::resolve("pid", &base).unwrap();
        assert_eq!(c.config.preset.as_deref(), Some("paper-50"));
        let c = Contender::resolve("lqr:Q1R1-discrete", &base).unwrap();
        assert_eq!(c.slug(), "lqr-q1r1-discrete");
        assert_eq!(c.config.algo, "lqr");
        assert_eq!(c.config.preset.as_deref(), Some("Q1R1-discrete"));
    }

    #[test]
    fn bad_specs_and_scenarios_name_the_value_and_the_fix() {
        let base = Config::default_config();
        for (spec, needle) in [
            ("nope", "write e.g. pid:paper-50"),
            ("pid:paper-51", "its presets are paper-25"),
            ("lqr:Q9", "has no preset \"Q9\""),
        ] {
            let e = Contender::resolve(spec, &base).unwrap_err().to_string();
            assert!(e.contains(needle), "{spec}: {e}");
        }
        let specs = vec!["pid:paper-50".to_string(), "pid:paper-50".to_string()];
        let e = contenders(&specs, &base).unwrap_err().to_string();
        assert!(e.contains("give each once"), "{e}");
        let e = Scenario::load("nowhere").unwrap_err().to_string();
        assert!(e.contains("recovery, push, noisy"), "{e}");
        let e = Scenario::parse("x", "description = \"d\"\nduration_s = -1").unwrap_err();
        assert!(e.to_string().contains("duration_s = -1"), "{e}");
        let e = Scenario::parse("x", "description = \"d\"\nduration_s = 1\nfoo = 2").unwrap_err();
        assert!(format!("{e:#}").contains("foo"), "{e:#}");
        let s = Scenario::parse(
            "x",
            "description = \"d\"\nduration_s = 1\n[[pushes]]\nat_s = -3\nimpulse_ns = 1",
        )
        .unwrap();
        let c = Contender::resolve("pid", &base).unwrap();
        let e = s.config(&base, &c.config, 1000.0).unwrap_err();
        assert!(format!("{e:#}").contains("at_s"), "{e:#}");
    }
}
