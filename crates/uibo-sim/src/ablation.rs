//! The heteroscedastic-localisation ablation (docs/method.md §6.2): on the very observations one
//! closed-loop run collected, compare the uncertain-input GP given each observation's reported
//! covariance, the same GP given one constant covariance (the mean reported variance), and the
//! standard GP on the estimated locations.

use nalgebra::DMatrix;
use uibo_core::Inputs;

use crate::config::Experiment;
use crate::error::Result;
use crate::method::MethodSpec;
use crate::trial::{self, evaluate};

/// RMSE and WRMSE of the three models fitted to the same observations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AblationResult {
    /// Uncertain-input GP with per-observation covariances `(rmse, wrmse)`.
    pub per_observation: (f64, f64),
    /// Uncertain-input GP with one constant covariance.
    pub constant: (f64, f64),
    /// Standard GP on the estimated locations.
    pub standard: (f64, f64),
    /// Number of observations.
    pub observations: usize,
}

/// Runs `method` (normally `uibo-ducb`) on `trial`, then fits the three models to the
/// observations it collected and evaluates them on the metric grid.
pub fn ablation(
    experiment: &Experiment,
    method: MethodSpec,
    trial: usize,
) -> Result<AblationResult> {
    let result = trial::run_trial(experiment, method, trial)?;
    let domain = experiment.domain();
    let terrain = trial::terrain(experiment, trial)?;
    let gp = trial::gp_params(experiment)?;
    let dim = domain.dim();
    let n = result.observations.len();
    let means = DMatrix::from_fn(n, dim, |i, q| result.observations[i].estimate_in_world[q]);
    let variances = DMatrix::from_fn(n, dim, |i, _| result.observations[i].estimate_variance);
    let mean_variance = variances.mean();
    let z: Vec<f64> = result.observations.iter().map(|o| o.value).collect();
    let per_observation = gp.fit(&Inputs::from_variances(&means, &variances)?, &z)?;
    let constant = gp.fit(
        &Inputs::from_variances(&means, &DMatrix::from_element(n, dim, mean_variance))?,
        &z,
    )?;
    let standard = gp.fit(&Inputs::from_points(&means)?, &z)?;
    let grid = experiment.config().metrics.grid;
    Ok(AblationResult {
        per_observation: evaluate(&per_observation, &terrain, domain, grid)?,
        constant: evaluate(&constant, &terrain, domain, grid)?,
        standard: evaluate(&standard, &terrain, domain, grid)?,
        observations: n,
    })
}
