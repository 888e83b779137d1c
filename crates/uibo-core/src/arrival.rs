//! The localisation the robot will have on arrival at a target (beyond the paper).
//!
//! The paper queries the GP at `N(x, Σ_x)` with one constant `Σ_x`. On a robot, how well the
//! position reached at a target will be known depends on the target and on the way there: in a
//! GNSS-denied area the error after driving grows with the distance driven. An
//! [`ArrivalCovariance`] predicts it, for each candidate target, from the current location
//! estimate and its covariance; robot stacks implement it (a constant, a lookup on a map of GNSS
//! quality, an EKF's predicted covariance), and `uibo-sim` implements it for its own
//! localisation models. [`ConstantArrival`] is the paper's case.
//!
//! A model answers two questions about a target `x` (docs/method.md §9):
//!
//! * [`ArrivalCovariance::query_covariance`] `Σ_q(x)`: the spread of the position at which the
//!   observation taken at `x` will be recorded, around `x` — the query distribution
//!   `P_x = N(x, Σ_q(x))` of UIBO, the sigma points of UBO and the end of a safety path;
//! * [`ArrivalCovariance::arrival_covariance`] `Σ_e(x)`: the covariance localisation will
//!   report there, i.e. the input covariance the GP will store for that observation, which the
//!   variance-reduction information term uses.
//!
//! The planner differentiates the acquisition through `Σ_q(x)` and `Σ_e(x)` by central
//! differences (step `1e-6 · max(1, |x_q|)`), so a model only has to give values.

use std::sync::Arc;

use nalgebra::DMatrix;

use crate::error::{Error, Result, check_dim};
use crate::input::Covariance;

/// A model of the robot's position on arrival at a target and of its localisation there.
pub trait ArrivalCovariance: Send + Sync + std::fmt::Debug {
    /// The dimension `D` of positions.
    fn dim(&self) -> usize;

    /// `Σ_e(target | from, Σ_from)`: the `D × D` covariance of the localisation estimate the
    /// robot will have when it reaches `target` along the straight path from its current
    /// estimate `from`, whose covariance is `from_cov`. Must be symmetric positive
    /// semi-definite and finite for finite arguments.
    fn arrival_covariance(
        &self,
        from: &[f64],
        from_cov: &DMatrix<f64>,
        target: &[f64],
    ) -> DMatrix<f64>;

    /// `Σ_q(target | from, Σ_from)`: the covariance of the recorded position of an observation
    /// taken at `target` around `target` (execution error plus localisation error); the
    /// planner queries the GP with `N(target, Σ_q)`. The default is
    /// [`ArrivalCovariance::arrival_covariance`] (a robot that reaches its targets exactly).
    fn query_covariance(
        &self,
        from: &[f64],
        from_cov: &DMatrix<f64>,
        target: &[f64],
    ) -> DMatrix<f64> {
        self.arrival_covariance(from, from_cov, target)
    }

    /// `Some(Σ)` when both covariances are `Σ` for every target and path (as for
    /// [`ConstantArrival`]): the planner then uses its fixed-query code path, bitwise the
    /// paper's. The default is `None`.
    fn constant(&self) -> Option<&DMatrix<f64>> {
        None
    }
}

/// A shared arrival model, as the planner's settings hold it: cheap to clone, compared by
/// identity (two settings are equal when they hold the same model object).
#[derive(Debug, Clone)]
pub struct ArrivalModel(Arc<dyn ArrivalCovariance>);

impl ArrivalModel {
    /// Wraps `model`.
    pub fn new(model: impl ArrivalCovariance + 'static) -> Self {
        ArrivalModel(Arc::new(model))
    }

    /// Shares an existing model.
    pub fn from_arc(model: Arc<dyn ArrivalCovariance>) -> Self {
        ArrivalModel(model)
    }

    /// The model.
    pub fn get(&self) -> &dyn ArrivalCovariance {
        self.0.as_ref()
    }
}

impl PartialEq for ArrivalModel {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// The two covariances of an arrival model at one target.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetCovariances {
    /// `Σ_q(x)`, of the query distribution.
    pub query: DMatrix<f64>,
    /// `Σ_e(x)`, of the localisation estimate the observation will be stored with.
    pub estimate: DMatrix<f64>,
}

/// An arrival model bound to the robot's current estimate `x̂` and its covariance `Σ_from`:
/// what the acquisitions read for each candidate target.
#[derive(Debug, Clone, Copy)]
pub struct ArrivalQuery<'m> {
    model: &'m dyn ArrivalCovariance,
    from: &'m [f64],
    from_cov: &'m DMatrix<f64>,
}

impl<'m> ArrivalQuery<'m> {
    /// `model` from `from` (covariance `from_cov`); errors if the dimensions disagree or a value
    /// is not finite.
    pub fn new(
        model: &'m dyn ArrivalCovariance,
        from: &'m [f64],
        from_cov: &'m DMatrix<f64>,
    ) -> Result<Self> {
        let dim = model.dim();
        check_dim("arrival origin", dim, from.len())?;
        check_dim("arrival origin covariance rows", dim, from_cov.nrows())?;
        check_dim("arrival origin covariance columns", dim, from_cov.ncols())?;
        for (q, &v) in from.iter().enumerate() {
            crate::error::check_finite("arrival origin", Some(q), v)?;
        }
        Ok(ArrivalQuery {
            model,
            from,
            from_cov,
        })
    }

    /// The model's dimension.
    pub fn dim(&self) -> usize {
        self.model.dim()
    }

    /// Both covariances at `target`, checked (finite, symmetric PSD, `D × D`): a model that
    /// breaks its contract is an [`Error::Invalid`] naming the target, not a panic.
    pub fn at(&self, target: &[f64]) -> Result<TargetCovariances> {
        let dim = self.dim();
        let query = self
            .model
            .query_covariance(self.from, self.from_cov, target);
        let estimate = self
            .model
            .arrival_covariance(self.from, self.from_cov, target);
        for (what, m) in [("query", &query), ("estimate", &estimate)] {
            let ok = m.nrows() == dim
                && m.ncols() == dim
                && Covariance::from_matrix(m, dim, None).is_ok();
            if !ok {
                return Err(Error::Invalid {
                    what: format!("arrival model's {what} covariance at {target:?}"),
                    reason: "not a finite symmetric positive semi-definite D × D matrix".into(),
                });
            }
        }
        Ok(TargetCovariances { query, estimate })
    }
}

/// Adds to `grad` the part of `d/dx h(x, Σ(x))` that comes through the covariances: for each
/// coordinate `q`, `[h(x, Σ(x + δ e_q)) - h(x, Σ(x - δ e_q))] / (2δ)` with
/// `δ = 1e-6 · max(1, |x_q|)`, where `value_with(Σ)` is `h` at `x` with the covariances held at
/// `Σ`. Coordinates along which both perturbed covariances equal `Σ(x)` (a model that is flat
/// there, e.g. outside a GNSS-denied zone) cost nothing.
pub(crate) fn covariance_gradient(
    arrival: &ArrivalQuery<'_>,
    x: &[f64],
    at_x: &TargetCovariances,
    grad: &mut [f64],
    mut value_with: impl FnMut(&TargetCovariances) -> Result<f64>,
) -> Result<()> {
    let mut p = x.to_vec();
    for q in 0..x.len() {
        let delta = 1e-6 * x[q].abs().max(1.0);
        p[q] = x[q] + delta;
        let plus = arrival.at(&p)?;
        p[q] = x[q] - delta;
        let minus = arrival.at(&p)?;
        p[q] = x[q];
        if plus == *at_x && minus == *at_x {
            continue;
        }
        grad[q] += (value_with(&plus)? - value_with(&minus)?) / (2.0 * delta);
    }
    Ok(())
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

    fn constant(&self) -> Option<&DMatrix<f64>> {
        Some(&self.covariance)
    }
}

/// Target-dependent models for the crate's tests.
#[cfg(test)]
pub(crate) mod test_models {
    use nalgebra::DMatrix;

    /// Localisation degrading with the squared distance driven:
    /// `Σ_e(x) = (a + b |x - from|²) R + c Σ_from` with `R = [[1, r], [r, s]]`, and
    /// `Σ_q = Σ_e + e I`.
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct Growing {
        pub a: f64,
        pub b: f64,
        pub c: f64,
        pub e: f64,
        pub r: f64,
        pub s: f64,
    }

    impl Growing {
        /// `(a + b d²) I`.
        pub(crate) fn isotropic(a: f64, b: f64) -> Self {
            Growing {
                a,
                b,
                c: 0.0,
                e: 0.0,
                r: 0.0,
                s: 1.0,
            }
        }
    }

    impl super::ArrivalCovariance for Growing {
        fn dim(&self) -> usize {
            2
        }

        fn arrival_covariance(&self, from: &[f64], cov: &DMatrix<f64>, x: &[f64]) -> DMatrix<f64> {
            let d2 = (x[0] - from[0]).powi(2) + (x[1] - from[1]).powi(2);
            let v = self.a + self.b * d2;
            DMatrix::from_row_slice(2, 2, &[v, self.r * v, self.r * v, self.s * v]) + cov * self.c
        }

        fn query_covariance(&self, from: &[f64], cov: &DMatrix<f64>, x: &[f64]) -> DMatrix<f64> {
            self.arrival_covariance(from, cov, x) + DMatrix::from_diagonal_element(2, 2, self.e)
        }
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
