//! Reading and writing experiment configurations (TOML).

use std::path::{Path, PathBuf};

use crate::error::{Context, Error, Result};
use uibo_sim::{Experiment, ExperimentConfig, MethodSpec};

/// The embedded default: `experiments/paper-sim.toml` ([`uibo_sim::presets::PAPER_SIM`]).
pub const DEFAULT_CONFIG: &str = uibo_sim::presets::PAPER_SIM;

/// Parses a TOML configuration. Unknown keys and wrong types are rejected by serde with the
/// key, line and column; `origin` names the source in the message.
pub fn parse(text: &str, origin: &str) -> Result<ExperimentConfig> {
    toml::from_str(text).map_err(|e: toml::de::Error| Error::Config {
        origin: origin.to_owned(),
        key: None,
        message: e.to_string(),
    })
}

/// Reads a configuration file.
pub fn load(path: &Path) -> Result<ExperimentConfig> {
    if path.is_dir() {
        return Err(Error::IsADirectory {
            path: path.to_path_buf(),
            expected: "a TOML file",
        });
    }
    let text = std::fs::read_to_string(path).io_context("reading config", path)?;
    parse(&text, &path.display().to_string())
}

/// The sections whose keys the user chooses (`[planner.methods."<method>"]`), created by
/// [`set_value`] when first set.
const OPEN_TABLES: [&str; 1] = ["planner.methods"];

/// Sets the configuration value at the dotted `key` (e.g. `noise.localisation_std`) to
/// `value`. Unknown keys and values of the wrong type are errors naming the key; the entries
/// of `planner.methods` are created when first set (`planner.methods.uibo-ducb.kappa`). (The
/// tree is TOML, not JSON, so non-finite values elsewhere in the configuration survive.)
pub fn set_value(
    config: &ExperimentConfig,
    key: &str,
    value: toml::Value,
) -> Result<ExperimentConfig> {
    let bad = |message: String| Error::Config {
        origin: format!("setting {key}"),
        key: Some(key.to_owned()),
        message,
    };
    let mut tree = toml::Value::try_from(config)
        .map_err(|e| bad(format!("cannot serialise the configuration ({e})")))?;
    let segments: Vec<&str> = key.split('.').collect();
    if segments.iter().any(|s| s.is_empty()) {
        return Err(bad(format!(
            "configuration key {key:?} is not a dotted key such as noise.localisation_std"
        )));
    }
    let Some((last, parents)) = segments.split_last() else {
        return Err(bad("empty configuration key".into()));
    };
    let mut node = &mut tree;
    for (depth, segment) in parents.iter().enumerate() {
        let path = segments[..=depth].join(".");
        let parent = segments[..depth].join(".");
        // Tables keyed by the user (one entry per method) are created when first set.
        let open = OPEN_TABLES.contains(&path.as_str()) || OPEN_TABLES.contains(&parent.as_str());
        node = match node {
            toml::Value::Table(map) => {
                if open && !map.contains_key(*segment) {
                    map.insert(
                        (*segment).to_owned(),
                        toml::Value::Table(toml::Table::new()),
                    );
                }
                map.get_mut(*segment)
                    .ok_or_else(|| bad(format!("unknown configuration key {path:?}")))?
            }
            _ => {
                return Err(bad(format!(
                    "configuration key {path:?} is a value, not a section"
                )));
            }
        };
    }
    let toml::Value::Table(map) = node else {
        return Err(bad(format!(
            "configuration key {:?} is a value, not a section",
            parents.join(".")
        )));
    };
    map.insert((*last).to_owned(), value);
    tree.try_into()
        .map_err(|e: toml::de::Error| bad(e.message().to_owned()))
}

/// As [`set_value`] with a JSON value (from Python); `null` is refused.
pub fn set_json_value(
    config: &ExperimentConfig,
    key: &str,
    value: serde_json::Value,
) -> Result<ExperimentConfig> {
    let value = toml::Value::try_from(&value).map_err(|e| Error::Config {
        origin: format!("setting {key}"),
        key: Some(key.to_owned()),
        message: format!("{value} is not a TOML value ({e})"),
    })?;
    set_value(config, key, value)
}

/// Applies one `--set KEY=VALUE` flag; the value is read as TOML, or as a string when it is
/// not TOML.
pub fn apply_set(config: &ExperimentConfig, assignment: &str) -> Result<ExperimentConfig> {
    let Some((key, text)) = assignment.split_once('=') else {
        return Err(Error::Config {
            origin: format!("--set {assignment:?}"),
            key: None,
            message: "expected KEY=VALUE".into(),
        });
    };
    let (key, text) = (key.trim(), text.trim());
    let value = match toml::from_str::<toml::Table>(&format!("v = {text}")) {
        Ok(mut table) => table
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(text.to_owned())),
        Err(_) => toml::Value::String(text.to_owned()),
    };
    set_value(config, key, value).map_err(|e| e.context(format!("--set {assignment}")))
}

/// Where a run's configuration comes from and what is changed on top of it, in order of
/// precedence: the embedded default (or `file`) < each `set` assignment < the other fields.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Overrides {
    /// A TOML file replacing the embedded default.
    pub config: Option<PathBuf>,
    /// `KEY=VALUE` assignments (see [`apply_set`]), applied in order.
    pub set: Vec<String>,
    /// Number of trials.
    pub trials: Option<usize>,
    /// Planner iterations per trial.
    pub iterations: Option<usize>,
    /// Master seed.
    pub seed: Option<u64>,
    /// Method names, e.g. `bo-ducb`.
    pub methods: Option<Vec<String>>,
}

/// Defaults < file < `--set` < the other overrides, checked once into an [`Experiment`].
pub fn resolve(args: &Overrides) -> Result<Experiment> {
    let mut config = match &args.config {
        Some(path) => load(path)?,
        None => parse(DEFAULT_CONFIG, "embedded paper-sim.toml")?,
    };
    for assignment in &args.set {
        config = apply_set(&config, assignment)?;
    }
    if let Some(t) = args.trials {
        config.trials = t;
    }
    if let Some(i) = args.iterations {
        config.iterations = i;
    }
    if let Some(s) = args.seed {
        config.seed = s;
    }
    if let Some(names) = &args.methods {
        config.methods = parse_methods(names, "--methods")?;
    }
    check(config, "invalid configuration")
}

/// Method names (from a flag or keyword named `origin`) parsed in order; an unknown one is an
/// [`Error::Config`] naming its index (`methods[2]`).
pub fn parse_methods(names: &[String], origin: &str) -> Result<Vec<MethodSpec>> {
    names
        .iter()
        .enumerate()
        .map(|(i, name)| {
            name.parse::<MethodSpec>().map_err(|e| Error::Config {
                origin: origin.to_owned(),
                key: Some(format!("methods[{i}]")),
                message: format!("methods[{i}] = {name:?}: {e}"),
            })
        })
        .collect()
}

/// [`ExperimentConfig::check`], its failure an [`Error::InvalidConfig`] with `context`.
pub fn check(config: ExperimentConfig, context: &str) -> Result<Experiment> {
    config.check().map_err(|source| Error::InvalidConfig {
        context: context.to_owned(),
        source,
    })
}

/// The fully resolved configuration as TOML (enough to reproduce the run bit for bit).
pub fn to_toml(config: &ExperimentConfig) -> Result<String> {
    let body = toml::to_string(config).map_err(|e| Error::Config {
        origin: "the resolved configuration".into(),
        key: None,
        message: format!("cannot serialise it ({e})"),
    })?;
    Ok(format!(
        "# resolved configuration written by uibo {}\n{body}",
        env!("CARGO_PKG_VERSION")
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_default_is_the_papers_protocol() {
        assert_eq!(
            parse(DEFAULT_CONFIG, "default").unwrap(),
            ExperimentConfig::default()
        );
    }

    #[test]
    fn the_gps_degraded_experiment_parses_and_validates() {
        let text = uibo_sim::presets::GPS_DEGRADED;
        let c = parse(text, "gps-degraded").unwrap();
        c.validate().unwrap();
        assert_eq!(c.localisation.zones.len(), 2);
    }

    #[test]
    fn unknown_keys_and_wrong_types_name_the_key_and_line() {
        let err = parse("seed = 1\n[noise]\nexecution_sd = 0.1\n", "x.toml")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("execution_sd") && err.contains("line 3"),
            "{err}"
        );
        let err = parse("trials = \"many\"\n", "x.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("trials") && err.contains("line 1"), "{err}");
        assert!(err.contains("x.toml"));
    }

    #[test]
    fn set_changes_one_value_and_names_unknown_keys() {
        let c = ExperimentConfig::default();
        let s = apply_set(&c, "noise.localisation_std=0.12").unwrap();
        assert_eq!(s.noise.localisation_std, 0.12);
        assert_eq!(
            ExperimentConfig {
                noise: c.noise.clone(),
                ..s.clone()
            },
            c
        );
        let s = apply_set(&c, "localisation.kind = gps-denied").unwrap();
        assert_ne!(s, c);
        assert_eq!(apply_set(&c, "trials=3").unwrap().trials, 3);
        // Non-finite values elsewhere in the configuration survive a --set.
        let mut odd = c.clone();
        odd.terrain.mean = f64::INFINITY;
        assert_eq!(
            apply_set(&odd, "trials=3").unwrap().terrain.mean,
            f64::INFINITY
        );
        assert!(
            set_json_value(&c, "noise.query_std", serde_json::json!(0.2))
                .unwrap()
                .noise
                .query_std
                == 0.2
        );
        assert!(set_json_value(&c, "noise.query_std", serde_json::Value::Null).is_err());
        assert_eq!(
            apply_set(&c, "planner.lengthscale=0.2")
                .unwrap()
                .planner
                .lengthscale,
            Some(0.2)
        );
        // One method's own κ: the entry is created; a second key joins it.
        let s = apply_set(&c, "planner.methods.uibo-ducb.kappa=3").unwrap();
        let s = apply_set(&s, "planner.methods.uibo-ducb.gamma=2").unwrap();
        assert_eq!(s.planner.weights("uibo-ducb"), (3.0, 2.0));
        assert_eq!(s.planner.weights("bo-ducb"), (10.0, 1.0));
        for (bad, named) in [
            ("planner.methods.uibo-ducb.kapa=3", "kapa"),
            ("planner.method.uibo-ducb.kappa=3", "planner.method"),
            ("noise.localisation_sd=0.1", "localisation_sd"),
            ("nosie.localisation_std=0.1", "nosie"),
            ("trials=many", "trials"),
            ("seed.x=1", "seed"),
            ("noise", "KEY=VALUE"),
            ("noise..x=1", "dotted"),
        ] {
            let err = apply_set(&c, bad).unwrap_err().chain();
            assert!(err.contains(named), "{bad}: {err}");
        }
    }

    #[test]
    fn resolved_config_round_trips_exactly() {
        let mut c = ExperimentConfig::default();
        c.noise.execution_std = 0.1 + 0.2; // not representable in short decimal
        c.planner.lengthscale = Some(0.3);
        let back = parse(&to_toml(&c).unwrap(), "round trip").unwrap();
        assert_eq!(back, c);
    }
}
