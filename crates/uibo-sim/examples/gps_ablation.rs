//! The gps-degraded ablation over trials: per-observation vs constant covariance vs standard GP,
//! all fitted to the observations uibo-ducb collected closed-loop.
//!
//! `cargo run --release -p uibo-sim --example gps_ablation [trials]`

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use rayon::prelude::*;
use uibo_sim::ablation::ablation;
use uibo_sim::metrics::mean_std;
use uibo_sim::{ExperimentConfig, MethodSpec};

fn main() {
    let text = uibo_sim::presets::GPS_DEGRADED;
    let mut config: ExperimentConfig = toml::from_str(text).unwrap();
    if let Some(t) = std::env::args().nth(1) {
        config.trials = t.parse().unwrap();
    }
    let config = config.check().unwrap();
    let trials = config.config().trials;
    let start = std::time::Instant::now();
    let spec = MethodSpec::parse("uibo-ducb").unwrap();
    let results: Vec<_> = (0..trials)
        .into_par_iter()
        .map(|t| ablation(&config, spec, t).unwrap())
        .collect();
    let col = |f: &dyn Fn(&uibo_sim::ablation::AblationResult) -> f64| {
        mean_std(&results.iter().map(f).collect::<Vec<_>>())
    };
    println!("| model (same observations) | RMSE | WRMSE |\n|---|---|---|");
    for (name, r, w) in [
        (
            "uncertain-input GP, per-observation covariance",
            col(&|a| a.per_observation.0),
            col(&|a| a.per_observation.1),
        ),
        (
            "uncertain-input GP, constant covariance",
            col(&|a| a.constant.0),
            col(&|a| a.constant.1),
        ),
        (
            "standard GP",
            col(&|a| a.standard.0),
            col(&|a| a.standard.1),
        ),
    ] {
        println!(
            "| {name} | {:.3} ± {:.3} | {:.3} ± {:.3} |",
            r.0, r.1, w.0, w.1
        );
    }
    let wins = results
        .iter()
        .filter(|a| a.per_observation.0 < a.constant.0 && a.per_observation.0 < a.standard.0)
        .count();
    let obs = mean_std(
        &results
            .iter()
            .map(|a| a.observations as f64)
            .collect::<Vec<_>>(),
    );
    println!(
        "per-observation lowest RMSE in {wins}/{} trials; {:.0} observations per trial; {:.1} s",
        results.len(),
        obs.0,
        start.elapsed().as_secs_f64()
    );
}
