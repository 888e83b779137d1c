//! Runs the paper-sim protocol (Table 1) and prints the summary with the wall time.
//!
//! `cargo run --release -p uibo-sim --example paper_table [trials] [iterations]`

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::time::Instant;
use uibo_sim::{ExperimentConfig, run_experiment};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mut config = ExperimentConfig::default();
    if let Some(t) = args.get(1) {
        config.trials = t.parse().unwrap();
    }
    if let Some(i) = args.get(2) {
        config.iterations = i.parse().unwrap();
    }
    let config = config.check().unwrap();
    let start = Instant::now();
    let result = run_experiment(&config, &|| {}).unwrap();
    let config = config.config();
    let secs = start.elapsed().as_secs_f64();
    println!("| method | RMSE | WRMSE | distance | relative vibration | mean vibration |");
    println!("|---|---|---|---|---|---|");
    for r in &result.summary {
        println!(
            "| {} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.2} ± {:.2} |",
            r.method,
            r.rmse.0,
            r.rmse.1,
            r.wrmse.0,
            r.wrmse.1,
            r.distance.0,
            r.distance.1,
            r.relative_vibration.0,
            r.relative_vibration.1,
            r.mean_vibration.0,
            r.mean_vibration.1
        );
    }
    println!(
        "{} trials × {} methods × {} iterations in {secs:.1} s",
        config.trials,
        config.methods.len(),
        config.iterations
    );
}
