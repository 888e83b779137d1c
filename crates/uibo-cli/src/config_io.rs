//! Reading and writing experiment configurations (TOML).

use std::path::Path;

use anyhow::{Context, Result, bail};
use uibo_sim::ExperimentConfig;

use crate::cli::RunArgs;

/// The embedded default: `experiments/paper-sim.toml`.
pub const DEFAULT_CONFIG: &str = include_str!("../../../experiments/paper-sim.toml");

/// Parses a TOML configuration. Unknown keys and wrong types are rejected by serde with the
/// key, line and column; `origin` names the source in the message.
pub fn parse(text: &str, origin: &str) -> Result<ExperimentConfig> {
    let config: ExperimentConfig =
        toml::from_str(text).map_err(|e| anyhow::anyhow!("{origin}: {e}"))?;
    Ok(config)
}

/// Reads a configuration file.
pub fn load(path: &Path) -> Result<ExperimentConfig> {
    if path.is_dir() {
        bail!("{} is a directory, expected a TOML file", path.display());
    }
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading config {}", path.display()))?;
    parse(&text, &path.display().to_string())
}

/// Defaults < file < flags; validated.
pub fn resolve(args: &RunArgs) -> Result<ExperimentConfig> {
    let mut config = match &args.config {
        Some(path) => load(path)?,
        None => parse(DEFAULT_CONFIG, "embedded paper-sim.toml")?,
    };
    if let Some(t) = args.trials {
        config.trials = t;
    }
    if let Some(i) = args.iterations {
        config.iterations = i;
    }
    if let Some(s) = args.seed {
        config.seed = s;
    }
    if let Some(m) = &args.methods {
        config.methods = m.clone();
    }
    config.validate().context("invalid configuration")?;
    Ok(config)
}

/// The fully resolved configuration as TOML (enough to reproduce the run bit for bit).
pub fn to_toml(config: &ExperimentConfig) -> Result<String> {
    let body = toml::to_string(config).context("serialising the configuration")?;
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
        let text = include_str!("../../../experiments/gps-degraded.toml");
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
        assert!(err.contains("trials") || err.contains("line 1"), "{err}");
        assert!(err.contains("x.toml"));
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
