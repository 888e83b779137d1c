//! The localisation the robot will have on arrival at a target (beyond the paper).
//!
//! The paper queries the GP at `N(x, Σ_x)` with one constant `Σ_x`. On a robot, how well the
//! position reached at a target will be known depends on the target and on the way there: in a
//! GNSS-denied area the error after driving grows with the distance driven. An
//! [`ArrivalCovariance`] predicts it, for each candidate target, from the current location
//! estimate and its covariance; robot stacks implement it (a constant, a lookup on a map of GNSS
//! quality, an EKF's predicted covariance), and `uibo-sim` implements it for its own
//! localisation models. [`ConstantArrival`] is the paper's case.

use nalgebra::DMatrix;

use crate::error::{Result, check_dim};
use crate::input::Covariance;

/// A model of the covariance of the robot's position estimate on arrival at a target.
pub trait ArrivalCovariance: Send + Sync + std::fmt::Debug {
    /// The dimension `D` of positions.
    fn dim(&self) -> usize;

    /// `Σ(target | from, Σ_from)`: the `D × D` covariance of the localisation estimate the
    /// robot will have when it reaches `target` along the straight path from its current
    /// estimate `from`, whose covariance is `from_cov`. Must be symmetric positive
    /// semi-definite and finite for finite arguments.
    fn arrival_covariance(
        &self,
        from: &[f64],
        from_cov: &DMatrix<f64>,
        target: &[f64],
    ) -> DMatrix<f64>;
}

/// The paper's model: the same covariance `Σ_x` at every target, whatever the path.
#[derive(Debug, Clone, PartialEq)]
pub struct ConstantArrival {
    covariance: DMatrix<f64>,
}

impl ConstantArrival {
    /// `Σ_x` everywhere; it must be a finite, symmetric PSD square matrix.
    pub fn new(covariance: DMatrix<f64>) -> Result<Self> {
        check_dim(
            "arrival covariance columns",
            covariance.nrows(),
            covariance.ncols(),
        )?;
        Covariance::from_matrix(&covariance, covariance.nrows(), None)?;
        Ok(ConstantArrival { covariance })
    }

    /// `σ² I` in dimension `dim`.
    pub fn isotropic(dim: usize, variance: f64) -> Result<Self> {
        ConstantArrival::new(DMatrix::from_diagonal_element(dim, dim, variance))
    }

    /// The covariance.
    pub fn covariance(&self) -> &DMatrix<f64> {
        &self.covariance
    }
}

impl ArrivalCovariance for ConstantArrival {
    fn dim(&self) -> usize {
        self.covariance.nrows()
    }

    fn arrival_covariance(&self, _: &[f64], _: &DMatrix<f64>, _: &[f64]) -> DMatrix<f64> {
        self.covariance.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_constant_model_returns_its_covariance_and_rejects_bad_ones() {
        let c = DMatrix::from_row_slice(2, 2, &[0.02, 0.005, 0.005, 0.01]);
        let m = ConstantArrival::new(c.clone()).unwrap();
        assert_eq!(m.dim(), 2);
        let any = DMatrix::identity(2, 2);
        assert_eq!(m.arrival_covariance(&[0.0, 0.0], &any, &[5.0, -3.0]), c);
        assert!(
            ConstantArrival::new(DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0])).is_err()
        );
        assert!(ConstantArrival::new(DMatrix::zeros(2, 3)).is_err());
        assert!(ConstantArrival::isotropic(2, f64::NAN).is_err());
        assert_eq!(
            ConstantArrival::isotropic(3, 0.01).unwrap().covariance(),
            &DMatrix::from_diagonal_element(3, 3, 0.01)
        );
    }
}
