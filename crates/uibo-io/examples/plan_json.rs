//! Runs the ask/tell planner on a script read from standard input and prints every suggestion:
//! the planner's API used directly from Rust, as a robot stack would. The Python test
//! `python/tests/test_planner_rust.py` feeds the same script to `uibo.Planner` and requires
//! bit-identical suggestions.
//!
//! Every number travels as the `u64` bit pattern of its `f64` (JSON integers are exact; JSON
//! decimals need not round-trip), covariances as row-major `d × d` lists:
//!
//! ```text
//! {"bounds": [[lo, hi], ...],
//!  "gp": {"lengthscale": [...], "signal_std": s, "noise_std": s, "mean": m,
//!         "mean_policy": "fixed" | "optimal", "diagonal": "same-input" | "embedding"},
//!  "method": "uibo", "acquisition": "ducb", "kappa": k, "gamma": g, "query_cov": [...],
//!  "seed": 0, "safety": null | {"threshold": t, "beta": b, "samples": 16,
//!                               "mode": "forbid" | "penalty", "weight": w},
//!  "steps": [{"observe": {"x": [...], "cov": [...], "y": y}},
//!            {"suggest": {"estimate": [...], "cov": null | [...]}}]}
//! ```
//!
//! Output: one JSON array, per `suggest` step `{"target": [...], "value": v, "risk": r | null,
//! "safe": bool}` (numbers again as bit patterns).
//!
//! `cargo run -p uibo-io --example plan_json < script.json` (it uses only `uibo-core`; it lives here
//! so that it builds with the same dependency features as the `uibo` binary).

use std::io::Read;

use nalgebra::DMatrix;
use serde_json::{Value, json};
use uibo_core::gp::MeanPolicy;
use uibo_core::planner::{AcquisitionKind, Method};
use uibo_core::safety::SafetyMode;
use uibo_core::{GpParams, Planner, PlannerConfig, SafetyOptions, SquaredExponential};

type Failure = Box<dyn std::error::Error>;

fn float(v: &Value, what: &str) -> Result<f64, Failure> {
    let bits = v
        .as_u64()
        .ok_or_else(|| format!("{what}: expected the bit pattern of an f64, got {v}"))?;
    Ok(f64::from_bits(bits))
}

fn floats(v: &Value, what: &str) -> Result<Vec<f64>, Failure> {
    v.as_array()
        .ok_or_else(|| format!("{what}: expected a list"))?
        .iter()
        .map(|x| float(x, what))
        .collect()
}

fn text<'a>(v: &'a Value, what: &str) -> Result<&'a str, Failure> {
    Ok(v.as_str()
        .ok_or_else(|| format!("{what}: expected a string"))?)
}

fn matrix(v: &Value, dim: usize, what: &str) -> Result<DMatrix<f64>, Failure> {
    let values = floats(v, what)?;
    if values.len() != dim * dim {
        return Err(format!("{what}: expected {} numbers", dim * dim).into());
    }
    Ok(DMatrix::from_row_slice(dim, dim, &values))
}

fn bits(x: f64) -> Value {
    json!(x.to_bits())
}

fn main() -> Result<(), Failure> {
    let mut input = String::new();
    std::io::stdin().read_to_string(&mut input)?;
    let script: Value = serde_json::from_str(&input)?;
    let bounds: Vec<(f64, f64)> = script["bounds"]
        .as_array()
        .ok_or("bounds: expected a list")?
        .iter()
        .map(|row| {
            let r = floats(row, "bounds")?;
            match r.as_slice() {
                &[lo, hi] => Ok((lo, hi)),
                _ => Err(Failure::from("bounds: expected [lo, hi] rows")),
            }
        })
        .collect::<Result<_, _>>()?;
    let dim = bounds.len();
    let g = &script["gp"];
    let mut lengthscale = floats(&g["lengthscale"], "gp.lengthscale")?;
    if lengthscale.len() == 1 {
        lengthscale = vec![lengthscale[0]; dim];
    }
    let kernel = SquaredExponential::new(&lengthscale, float(&g["signal_std"], "signal_std")?)?;
    let policy = match text(&g["mean_policy"], "gp.mean_policy")? {
        "optimal" => MeanPolicy::Optimal,
        _ => MeanPolicy::Fixed,
    };
    let gp = GpParams::new(kernel, float(&g["noise_std"], "noise_std")?)
        .with_mean(float(&g["mean"], "mean")?)
        .with_mean_policy(policy)
        .with_diagonal(text(&g["diagonal"], "gp.diagonal")?.parse()?)
        .check()?;
    let mut config = PlannerConfig::new(gp, bounds)
        .with_method(text(&script["method"], "method")?.parse::<Method>()?)
        .with_acquisition(text(&script["acquisition"], "acquisition")?.parse::<AcquisitionKind>()?)
        .with_seed(script["seed"].as_u64().ok_or("seed: expected an integer")?);
    config.kappa = float(&script["kappa"], "kappa")?;
    config.gamma = float(&script["gamma"], "gamma")?;
    config.query_covariance = matrix(&script["query_cov"], dim, "query_cov")?;
    let s = &script["safety"];
    if !s.is_null() {
        let mode = match text(&s["mode"], "safety.mode")? {
            "penalty" => SafetyMode::Penalty {
                weight: float(&s["weight"], "safety.weight")?,
            },
            _ => SafetyMode::Forbid,
        };
        config = config.with_safety(SafetyOptions {
            threshold: float(&s["threshold"], "safety.threshold")?,
            beta: float(&s["beta"], "safety.beta")?,
            samples: s["samples"].as_u64().ok_or("safety.samples")? as usize,
            mode,
        });
    }
    let mut planner = Planner::new(config)?;
    let mut out = Vec::new();
    for step in script["steps"].as_array().ok_or("steps: expected a list")? {
        if let Some(o) = step.get("observe") {
            let x = floats(&o["x"], "observe.x")?;
            let cov = matrix(&o["cov"], dim, "observe.cov")?;
            planner.observe_with_covariance(&x, &cov, float(&o["y"], "observe.y")?)?;
        } else if let Some(q) = step.get("suggest") {
            let estimate = floats(&q["estimate"], "suggest.estimate")?;
            let s = if q["cov"].is_null() {
                planner.suggest(&estimate)?
            } else {
                planner.suggest_with_covariance(&estimate, &matrix(&q["cov"], dim, "cov")?)?
            };
            out.push(json!({
                "target": s.target.iter().map(|&v| bits(v)).collect::<Vec<_>>(),
                "value": bits(s.value),
                "risk": s.risk.map(bits),
                "safe": s.safe,
            }));
        } else {
            return Err(format!("unknown step {step}").into());
        }
    }
    println!("{}", Value::Array(out));
    Ok(())
}
