//! The unscented transform (Julier and Uhlmann 1997), as used by unscented Bayesian optimisation
//! (Nogueira et al. 2016) to average a point acquisition over a query distribution
//! (docs/method.md §3, UBO).
//!
//! For `N(x, Σ)` in dimension `D` and a scaling `k` with `D + k > 0`, the `2D + 1` sigma points
//! are
//!
//! `x⁰ = x`, `x^{+i} = x + (√((D+k) Σ))_i`, `x^{-i} = x - (√((D+k) Σ))_i`, `i = 1…D`,
//!
//! where `(√M)_i` is column `i` of the lower Cholesky factor of `M`, with weights
//!
//! `w⁰ = k / (D+k)`, `w^{±i} = 1 / (2 (D+k))`.
//!
//! The weights sum to one, and the weighted points reproduce the mean and covariance exactly:
//! `Σ_i w^i x^i = x`, `Σ_i w^i (x^i - x)(x^i - x)ᵀ = Σ`. The paper's default is `k = 1`.

use nalgebra::DMatrix;

use crate::error::{Error, Result, check_dim, check_finite};
use crate::input::Covariance;

/// The paper's default unscented scaling `k = 1` (so `D + k = 3` in 2-D).
pub const DEFAULT_UNSCENTED_K: f64 = 1.0;

/// Sigma points and weights of `N(mean, cov)` with scaling `k` (see the [module docs](self)).
///
/// Returns a `(2D+1) × D` matrix whose rows are `x⁰, x^{+1}, …, x^{+D}, x^{-1}, …, x^{-D}`, and
/// the matching weights. `cov` must be symmetric positive semi-definite (a singular `cov` is
/// fine: its zero directions give coincident points); `k` must be finite with `D + k > 0`.
pub fn sigma_points(mean: &[f64], cov: &DMatrix<f64>, k: f64) -> Result<(DMatrix<f64>, Vec<f64>)> {
    let dim = mean.len();
    if dim == 0 {
        return Err(Error::Empty {
            what: "sigma-point mean".into(),
        });
    }
    for (q, &v) in mean.iter().enumerate() {
        check_finite("sigma-point mean", Some(q), v)?;
    }
    let offsets = SigmaOffsets::new(&Covariance::from_matrix(cov, dim, None)?, dim, k)?;
    let mut points = DMatrix::zeros(offsets.len(), dim);
    for p in 0..offsets.len() {
        for q in 0..dim {
            points[(p, q)] = mean[q] + offsets.offset(p)[q];
        }
    }
    Ok((points, offsets.weights.clone()))
}

/// The sigma-point offsets `x^i - x` and weights of a fixed covariance, independent of the mean.
///
/// Because the offsets do not depend on `x`, `∂x^i/∂x = I` and the gradient of an unscented
/// average is the weighted average of the point gradients.
#[derive(Debug, Clone, PartialEq)]
pub struct SigmaOffsets {
    dim: usize,
    /// The scaling `k`.
    k: f64,
    /// Row-major `(2D+1) × D` offsets.
    offsets: Vec<f64>,
    weights: Vec<f64>,
}

impl SigmaOffsets {
    /// Offsets and weights for covariance `cov` in dimension `dim` with scaling `k`
    /// (`D + k > 0`).
    pub fn new(cov: &Covariance, dim: usize, k: f64) -> Result<Self> {
        check_finite("unscented k", None, k)?;
        let scale = dim as f64 + k;
        if scale <= 0.0 {
            return Err(Error::OutOfRange {
                what: "unscented k".into(),
                index: None,
                value: k,
                lower: -(dim as f64),
                upper: f64::INFINITY,
            });
        }
        if let Covariance::Diagonal(v) | Covariance::Full(v) = cov {
            let expected = if matches!(cov, Covariance::Diagonal(_)) {
                dim
            } else {
                dim * dim
            };
            check_dim("unscented covariance", expected, v.len())?;
        }
        let root = semidefinite_cholesky(&(cov.to_matrix(dim) * scale));
        let n = 2 * dim + 1;
        let mut offsets = vec![0.0; n * dim];
        for i in 0..dim {
            for q in 0..dim {
                offsets[(1 + i) * dim + q] = root[(q, i)];
                offsets[(1 + dim + i) * dim + q] = -root[(q, i)];
            }
        }
        let mut weights = vec![1.0 / (2.0 * scale); n];
        weights[0] = k / scale;
        Ok(SigmaOffsets {
            dim,
            k,
            offsets,
            weights,
        })
    }

    /// The scaling `k` the offsets were built with.
    pub fn k(&self) -> f64 {
        self.k
    }

    /// Number of sigma points `2D + 1`.
    pub fn len(&self) -> usize {
        self.weights.len()
    }

    /// Never true: there is always the centre point.
    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }

    /// Offset `x^p - x` of sigma point `p`.
    pub fn offset(&self, p: usize) -> &[f64] {
        &self.offsets[p * self.dim..(p + 1) * self.dim]
    }

    /// The weights `w^p`, summing to one.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }
}

/// Lower Cholesky factor of a symmetric PSD matrix that tolerates zero pivots (a zero or
/// rounding-negative pivot gives a zero column), so `L Lᵀ = A` also for singular `A`.
fn semidefinite_cholesky(a: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    let scale = a.diagonal().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let tol = 1e-14 * scale;
    let mut l = DMatrix::zeros(n, n);
    for j in 0..n {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if d <= tol {
            continue;
        }
        let ljj = d.sqrt();
        l[(j, j)] = ljj;
        for i in (j + 1)..n {
            let mut v = a[(i, j)];
            for k in 0..j {
                v -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = v / ljj;
        }
    }
    l
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn random_cov(entries: &[f64], dim: usize) -> DMatrix<f64> {
        let b = DMatrix::from_row_slice(dim, dim, &entries[..dim * dim]);
        &b * b.transpose()
    }

    proptest! {
        #[test]
        fn sigma_points_reproduce_the_mean_and_covariance_exactly(
            dim in 1usize..5,
            k in 0.1f64..3.0,
            entries in proptest::collection::vec(-1.0f64..1.0, 16),
            mean in proptest::collection::vec(-2.0f64..2.0, 4),
        ) {
            let cov = random_cov(&entries, dim);
            let (points, weights) = sigma_points(&mean[..dim], &cov, k).unwrap();
            prop_assert_eq!(points.nrows(), 2 * dim + 1);
            prop_assert!((weights.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            let mut m = vec![0.0; dim];
            let mut c = DMatrix::zeros(dim, dim);
            for p in 0..points.nrows() {
                for q in 0..dim {
                    m[q] += weights[p] * points[(p, q)];
                }
                for r in 0..dim {
                    for s in 0..dim {
                        c[(r, s)] += weights[p]
                            * (points[(p, r)] - mean[r])
                            * (points[(p, s)] - mean[s]);
                    }
                }
            }
            for q in 0..dim {
                prop_assert!((m[q] - mean[q]).abs() < 1e-12);
            }
            prop_assert!((c - cov).abs().max() < 1e-10);
        }
    }

    #[test]
    fn paper_default_in_two_dimensions_has_weights_one_third_and_one_sixth() {
        // D + k = 3: w⁰ = 1/3, w^{±i} = 1/6, offsets ±√3 σ along each axis for Σ = σ² I.
        let cov = DMatrix::from_diagonal_element(2, 2, 0.01);
        let (points, weights) = sigma_points(&[0.5, 0.5], &cov, DEFAULT_UNSCENTED_K).unwrap();
        assert!((weights[0] - 1.0 / 3.0).abs() < 1e-15);
        assert!(weights[1..].iter().all(|w| (w - 1.0 / 6.0).abs() < 1e-15));
        let h = 3f64.sqrt() * 0.1;
        assert!((points[(1, 0)] - (0.5 + h)).abs() < 1e-15 && points[(1, 1)] == 0.5);
        assert!((points[(4, 1)] - (0.5 - h)).abs() < 1e-15 && points[(4, 0)] == 0.5);
    }

    #[test]
    fn singular_covariance_gives_coincident_points_and_bad_k_is_rejected() {
        let cov = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        let (points, _) = sigma_points(&[0.0, 0.0], &cov, 1.0).unwrap();
        // rank one: the second column of the root is zero
        assert_eq!(points.row(2), points.row(0));
        assert!(matches!(
            sigma_points(&[0.0, 0.0], &cov, -2.0),
            Err(Error::OutOfRange { .. })
        ));
        let bad = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(matches!(
            sigma_points(&[0.0, 0.0], &bad, 1.0),
            Err(Error::NotPositiveSemiDefinite { .. })
        ));
    }
}
