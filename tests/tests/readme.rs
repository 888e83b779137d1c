//! The README's Rust quick-start snippets, compiled and run (kept in sync by hand).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use nalgebra::DMatrix;
use uibo_core::planner::{AcquisitionKind, Method};
use uibo_core::{GaussianInput, GpParams, Inputs, Planner, PlannerConfig, SquaredExponential};

#[test]
fn readme_gp_snippet_runs() -> Result<(), uibo_core::Error> {
    let mut inputs = Inputs::empty(2)?;
    for (x, y) in [(0.1, 0.2), (0.5, 0.5), (0.8, 0.3)] {
        inputs.push(&GaussianInput::isotropic(&[x, y], 0.07 * 0.07)?)?;
    }
    let gp = GpParams::new(SquaredExponential::isotropic(2, 0.1, 1.0)?, 0.1)
        .with_mean(3.0)
        .check()?;
    let posterior = gp.fit(&inputs, &[3.2, 2.5, 3.9])?;
    let at = Inputs::from_points(&DMatrix::from_row_slice(1, 2, &[0.5, 0.5]))?;
    let p = posterior.predict(&at)?; // predict_with_covariance also gives the full covariance
    assert!(p.mean[0] < 3.0 && p.latent_variance[0] > 0.0 && p.latent_variance[0] < 1.0);
    Ok(())
}

#[test]
fn readme_planner_snippet_runs() -> Result<(), uibo_core::Error> {
    let gp = GpParams::new(SquaredExponential::isotropic(2, 0.1, 1.0)?, 0.1)
        .with_mean(3.0)
        .check()?;
    let config = PlannerConfig::new(gp, vec![(0.0, 1.0), (0.0, 1.0)])
        .with_method(Method::Uibo)
        .with_acquisition(AcquisitionKind::Ducb)
        .with_query_variance(0.1 * 0.1)
        .with_seed(7);
    let mut planner = Planner::new(config)?;
    let (mut estimate, cov) = (
        vec![0.5, 0.5],
        DMatrix::from_diagonal_element(2, 2, 0.07 * 0.07),
    );
    for _ in 0..10 {
        let vibration = 3.0;
        planner.observe_with_covariance(&estimate, &cov, vibration)?;
        estimate = planner.suggest(&estimate)?.target;
        assert!(estimate.iter().all(|v| (0.0..=1.0).contains(v)));
    }
    assert_eq!(planner.len(), 10);
    Ok(())
}
