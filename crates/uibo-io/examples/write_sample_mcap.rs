//! Writes one short trial (uibo-ducb, 5 iterations, the default scenario) as an MCAP file:
//!
//! ```text
//! cargo run -q -p uibo-io --example write_sample_mcap -- OUT.mcap
//! ```
//!
//! It is the writer `uibo run` uses for every trial (`uibo_io::mcap_out::TrialMcap`), driven
//! from the simulation's observer; `python/tests/test_mcap_outputs.py` checks that writer's
//! files against the official readers and the run's CSV.

use anyhow::{Context, Result, bail};
use uibo_io::mcap_out::{RunMeta, TrialMcap};
use uibo_sim::{ExperimentConfig, MethodSpec, run_trial_observed, trial};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [out] = args.as_slice() else {
        bail!("usage: write_sample_mcap OUT.mcap");
    };
    let config = ExperimentConfig {
        trials: 1,
        iterations: 5,
        ..Default::default()
    };
    let config_toml = toml::to_string(&config).context("serialising the configuration")?;
    let experiment = config.check()?;
    let method = "uibo-ducb";
    let spec = MethodSpec::parse(method)?;
    let domain = experiment.domain();
    let terrain = trial::terrain(&experiment, 0)?;
    let start = trial::start(&experiment, 0)?;
    let meta = RunMeta {
        version: env!("CARGO_PKG_VERSION"),
        method,
        trial: 0,
        seed: experiment.config().seed,
        config_toml: &config_toml,
    };
    let path = std::path::Path::new(out);
    let c = experiment.config();
    let mut writer = TrialMcap::create(path, &meta, &terrain, domain, &c.mcap, c.iterations)?;
    run_trial_observed(&experiment, spec, 0, &terrain, &start, &mut |view| {
        writer.iteration(view).map_err(|e| e.chain().into())
    })?;
    writer.finish()?;
    Ok(())
}
