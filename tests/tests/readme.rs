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

/// Dead reckoning: the covariance grows with the distance driven.
#[derive(Debug)]
struct DeadReckoning {
    growth_per_metre: f64,
}

impl uibo_core::arrival::ArrivalCovariance for DeadReckoning {
    fn dim(&self) -> usize {
        2
    }
    fn arrival_covariance(
        &self,
        from: &[f64],
        from_cov: &DMatrix<f64>,
        target: &[f64],
    ) -> DMatrix<f64> {
        let d = (target[0] - from[0]).hypot(target[1] - from[1]);
        from_cov + DMatrix::from_diagonal_element(2, 2, self.growth_per_metre * d)
    }
}

#[test]
fn readme_arrival_snippet_runs() -> Result<(), uibo_core::Error> {
    use uibo_core::arrival::ArrivalModel;
    use uibo_core::planner::Information;
    let gp = GpParams::new(SquaredExponential::isotropic(2, 0.1, 1.0)?, 0.1)
        .with_mean(3.0)
        .check()?;
    let config = PlannerConfig::new(gp, vec![(0.0, 1.0), (0.0, 1.0)])
        .with_arrival(ArrivalModel::new(DeadReckoning {
            growth_per_metre: 0.02,
        }))
        .with_information(Information::Reduction);
    let mut planner = Planner::new(config)?;
    let cov = DMatrix::from_diagonal_element(2, 2, 1e-4);
    planner.observe_with_covariance(&[0.5, 0.5], &cov, 3.2)?;
    let next = planner.suggest_with_covariance(&[0.5, 0.5], &cov)?;
    assert!(next.target.iter().all(|v| (0.0..=1.0).contains(v)));
    // One observation at the centre: the most informative target is away from it.
    assert!(
        (next.target[0] - 0.5).hypot(next.target[1] - 0.5) > 0.1,
        "{next:?}"
    );
    Ok(())
}
