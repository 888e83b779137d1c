//! Gaussian inputs `N(u, S)`: the locations of observations and queries when the robot does not
//! know exactly where it is. A deterministic point is a Gaussian input with `S = 0`.

use nalgebra::{DMatrix, DVector};

use crate::error::{Error, Result, check_dim};

/// Relative tolerance of the symmetry and positive semi-definiteness checks, measured against
/// the largest absolute entry of the covariance.
pub const COVARIANCE_TOLERANCE: f64 = 1e-9;

/// The covariance of a Gaussian input, stored in the cheapest exact form.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Covariance {
    /// `S = 0`: a deterministic point.
    Zero,
    /// `S = diag(v)`, the variances `v` (each ≥ 0).
    Diagonal(Vec<f64>),
    /// A full symmetric positive semi-definite `S`, column-major `D×D`.
    Full(Vec<f64>),
}

impl Covariance {
    /// A borrowed view of this covariance.
    pub fn as_ref(&self) -> CovRef<'_> {
        match self {
            Covariance::Zero => CovRef::Zero,
            Covariance::Diagonal(v) => CovRef::Diagonal(v),
            Covariance::Full(s) => CovRef::Full(s),
        }
    }

    /// Checks a dense covariance (finite, symmetric and PSD within [`COVARIANCE_TOLERANCE`]) and
    /// stores it in its cheapest exact form. `index` names the input in errors.
    pub fn from_matrix(cov: &DMatrix<f64>, dim: usize, index: Option<usize>) -> Result<Self> {
        check_dim("covariance rows", dim, cov.nrows())?;
        check_dim("covariance columns", dim, cov.ncols())?;
        let mut scale = 0.0f64;
        for (k, &v) in cov.iter().enumerate() {
            if !v.is_finite() {
                return Err(Error::NotFinite {
                    what: format!("covariance entry ({}, {})", k % dim, k / dim),
                    index,
                    value: v,
                });
            }
            scale = scale.max(v.abs());
        }
        if scale == 0.0 {
            return Ok(Covariance::Zero);
        }
        let tol = COVARIANCE_TOLERANCE * scale;
        let mut worst = (0, 0, 0.0f64);
        for c in 0..dim {
            for r in (c + 1)..dim {
                let diff = (cov[(r, c)] - cov[(c, r)]).abs();
                if diff > worst.2 {
                    worst = (r, c, diff);
                }
            }
        }
        if worst.2 > tol {
            return Err(Error::NotSymmetric {
                index,
                row: worst.0,
                col: worst.1,
                difference: worst.2,
            });
        }
        // ½S + ½Sᵀ rather than ½(S + Sᵀ): the sum of two entries near f64::MAX overflows, and
        // halving first is exact (the same bits wherever the sum does not overflow)
        let sym = cov * 0.5 + cov.transpose() * 0.5;
        let min_eigenvalue = sym.symmetric_eigenvalues().min();
        if min_eigenvalue < -tol {
            return Err(Error::NotPositiveSemiDefinite {
                index,
                min_eigenvalue,
            });
        }
        let off_diagonal_zero = (0..dim).all(|c| (0..dim).all(|r| r == c || sym[(r, c)] == 0.0));
        if off_diagonal_zero {
            Ok(Covariance::Diagonal(
                sym.diagonal().iter().map(|v| v.max(0.0)).collect(),
            ))
        } else {
            Ok(Covariance::Full(sym.as_slice().to_vec()))
        }
    }

    /// Checks per-coordinate variances (finite, ≥ 0) and stores them.
    pub fn from_variances(variances: &[f64], dim: usize, index: Option<usize>) -> Result<Self> {
        check_dim("variances", dim, variances.len())?;
        for (q, &v) in variances.iter().enumerate() {
            if !v.is_finite() {
                return Err(Error::NotFinite {
                    what: format!("variance[{q}]"),
                    index,
                    value: v,
                });
            }
            if v < 0.0 {
                return Err(Error::NotPositiveSemiDefinite {
                    index,
                    min_eigenvalue: v,
                });
            }
        }
        if variances.iter().all(|&v| v == 0.0) {
            Ok(Covariance::Zero)
        } else {
            Ok(Covariance::Diagonal(variances.to_vec()))
        }
    }

    /// The dense `D×D` matrix.
    pub fn to_matrix(&self, dim: usize) -> DMatrix<f64> {
        match self {
            Covariance::Zero => DMatrix::zeros(dim, dim),
            Covariance::Diagonal(v) => DMatrix::from_diagonal(&DVector::from_column_slice(v)),
            Covariance::Full(s) => DMatrix::from_column_slice(dim, dim, s),
        }
    }
}

/// A borrowed covariance, the form kernels read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CovRef<'a> {
    /// `S = 0`.
    Zero,
    /// `S = diag(v)`.
    Diagonal(&'a [f64]),
    /// Full `S`, column-major `D×D`.
    Full(&'a [f64]),
}

impl CovRef<'_> {
    /// Entry `(r, c)` of `S` in dimension `dim`.
    #[inline]
    pub fn entry(&self, r: usize, c: usize, dim: usize) -> f64 {
        match *self {
            CovRef::Zero => 0.0,
            CovRef::Diagonal(v) => {
                if r == c {
                    v[r]
                } else {
                    0.0
                }
            }
            CovRef::Full(s) => s[c * dim + r],
        }
    }
}

/// A borrowed Gaussian input: mean `u` and covariance `S`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputRef<'a> {
    /// The mean `u`.
    pub mean: &'a [f64],
    /// The covariance `S`.
    pub cov: CovRef<'a>,
}

impl<'a> InputRef<'a> {
    /// A deterministic point (`S = 0`).
    pub fn point(mean: &'a [f64]) -> Self {
        InputRef {
            mean,
            cov: CovRef::Zero,
        }
    }
}

/// One Gaussian input `N(u, S)` in dimension `D ≥ 1`, validated on construction.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct GaussianInput {
    mean: Vec<f64>,
    cov: Covariance,
}

impl GaussianInput {
    /// `N(mean, cov)`: `mean` finite, `cov` finite, symmetric and PSD (see
    /// [`COVARIANCE_TOLERANCE`]), dimensions agreeing.
    pub fn new(mean: &DVector<f64>, cov: &DMatrix<f64>) -> Result<Self> {
        let mean = check_mean(mean.as_slice(), None)?;
        let cov = Covariance::from_matrix(cov, mean.len(), None)?;
        Ok(GaussianInput { mean, cov })
    }

    /// A deterministic point (`S = 0`).
    pub fn point(mean: &[f64]) -> Result<Self> {
        Ok(GaussianInput {
            mean: check_mean(mean, None)?,
            cov: Covariance::Zero,
        })
    }

    /// `N(mean, variance · I)`.
    pub fn isotropic(mean: &[f64], variance: f64) -> Result<Self> {
        let mean = check_mean(mean, None)?;
        let cov = Covariance::from_variances(&vec![variance; mean.len()], mean.len(), None)?;
        Ok(GaussianInput { mean, cov })
    }

    /// `N(mean, diag(variances))`.
    pub fn diagonal(mean: &[f64], variances: &[f64]) -> Result<Self> {
        let mean = check_mean(mean, None)?;
        let cov = Covariance::from_variances(variances, mean.len(), None)?;
        Ok(GaussianInput { mean, cov })
    }

    /// The dimension `D`.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// The mean `u`.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// The covariance in its stored form.
    pub fn covariance(&self) -> &Covariance {
        &self.cov
    }

    /// The covariance as a dense matrix.
    pub fn cov_matrix(&self) -> DMatrix<f64> {
        self.cov.to_matrix(self.dim())
    }

    /// Whether this input is a deterministic point.
    pub fn is_point(&self) -> bool {
        self.cov == Covariance::Zero
    }

    /// A borrowed view.
    pub fn as_ref(&self) -> InputRef<'_> {
        InputRef {
            mean: &self.mean,
            cov: self.cov.as_ref(),
        }
    }
}

fn check_mean(mean: &[f64], index: Option<usize>) -> Result<Vec<f64>> {
    if mean.is_empty() {
        return Err(Error::Empty {
            what: "input mean (dimension must be ≥ 1)".into(),
        });
    }
    for (q, &v) in mean.iter().enumerate() {
        if !v.is_finite() {
            return Err(Error::NotFinite {
                what: format!("input mean[{q}]"),
                index,
                value: v,
            });
        }
    }
    Ok(mean.to_vec())
}

/// A batch of `n` Gaussian inputs of one dimension `D`: means stored row-major and contiguous,
/// covariances in their cheapest exact form. This is what the GP is fitted on and queried with.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Inputs {
    pub(crate) dim: usize,
    pub(crate) means: Vec<f64>,
    pub(crate) covs: Vec<Covariance>,
}

impl Inputs {
    /// An empty batch of dimension `dim ≥ 1`.
    pub fn empty(dim: usize) -> Result<Self> {
        if dim == 0 {
            return Err(Error::Empty {
                what: "input dimension".into(),
            });
        }
        Ok(Inputs {
            dim,
            means: Vec::new(),
            covs: Vec::new(),
        })
    }

    /// Deterministic points, one per row of `points` (`n×D`).
    pub fn from_points(points: &DMatrix<f64>) -> Result<Self> {
        let mut inputs = Inputs::empty(points.ncols())?;
        for i in 0..points.nrows() {
            let row: Vec<f64> = points.row(i).iter().copied().collect();
            inputs.push_checked(&row, Covariance::Zero, i)?;
        }
        Ok(inputs)
    }

    /// Points with per-coordinate variances: row `i` of `means` with `diag(variances row i)`.
    pub fn from_variances(means: &DMatrix<f64>, variances: &DMatrix<f64>) -> Result<Self> {
        check_dim("variance rows", means.nrows(), variances.nrows())?;
        check_dim("variance columns", means.ncols(), variances.ncols())?;
        let mut inputs = Inputs::empty(means.ncols())?;
        for i in 0..means.nrows() {
            let row: Vec<f64> = means.row(i).iter().copied().collect();
            let var: Vec<f64> = variances.row(i).iter().copied().collect();
            let cov = Covariance::from_variances(&var, inputs.dim, Some(i))?;
            inputs.push_checked(&row, cov, i)?;
        }
        Ok(inputs)
    }

    /// Row `i` of `means` with full covariance `covs[i]`.
    pub fn from_covariances(means: &DMatrix<f64>, covs: &[DMatrix<f64>]) -> Result<Self> {
        check_dim("number of covariances", means.nrows(), covs.len())?;
        let mut inputs = Inputs::empty(means.ncols())?;
        for (i, cov) in covs.iter().enumerate() {
            let row: Vec<f64> = means.row(i).iter().copied().collect();
            let cov = Covariance::from_matrix(cov, inputs.dim, Some(i))?;
            inputs.push_checked(&row, cov, i)?;
        }
        Ok(inputs)
    }

    /// Collects already validated inputs, which must share one dimension.
    pub fn from_gaussians(inputs: &[GaussianInput]) -> Result<Self> {
        let first = inputs.first().ok_or_else(|| Error::Empty {
            what: "inputs".into(),
        })?;
        let mut batch = Inputs::empty(first.dim())?;
        for x in inputs {
            batch.push(x)?;
        }
        Ok(batch)
    }

    fn push_checked(&mut self, mean: &[f64], cov: Covariance, index: usize) -> Result<()> {
        for (q, &v) in mean.iter().enumerate() {
            if !v.is_finite() {
                return Err(Error::NotFinite {
                    what: format!("input mean[{q}]"),
                    index: Some(index),
                    value: v,
                });
            }
        }
        self.means.extend_from_slice(mean);
        self.covs.push(cov);
        Ok(())
    }

    /// Appends one input (its dimension must match).
    pub fn push(&mut self, input: &GaussianInput) -> Result<()> {
        check_dim("input dimension", self.dim, input.dim())?;
        self.means.extend_from_slice(input.mean());
        self.covs.push(input.covariance().clone());
        Ok(())
    }

    /// Number of inputs `n`.
    pub fn len(&self) -> usize {
        self.covs.len()
    }

    /// Whether there are no inputs.
    pub fn is_empty(&self) -> bool {
        self.covs.is_empty()
    }

    /// The dimension `D`.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Input `i` borrowed. Panics if `i ≥ len()`; use [`Inputs::try_get`] for user indices.
    #[inline]
    pub fn get(&self, i: usize) -> InputRef<'_> {
        InputRef {
            mean: &self.means[i * self.dim..(i + 1) * self.dim],
            cov: self.covs[i].as_ref(),
        }
    }

    /// Input `i`, or `None` if out of range.
    pub fn try_get(&self, i: usize) -> Option<InputRef<'_>> {
        (i < self.len()).then(|| self.get(i))
    }

    /// Input `i` as an owned [`GaussianInput`], or `None` if out of range.
    pub fn gaussian(&self, i: usize) -> Option<GaussianInput> {
        self.try_get(i).map(|x| GaussianInput {
            mean: x.mean.to_vec(),
            cov: self.covs[i].clone(),
        })
    }

    /// The means as an `n×D` matrix.
    pub fn means(&self) -> DMatrix<f64> {
        DMatrix::from_row_slice(self.len(), self.dim, &self.means)
    }

    /// Whether every input is a deterministic point.
    pub fn all_points(&self) -> bool {
        self.covs.iter().all(|c| *c == Covariance::Zero)
    }

    /// The same means with every covariance dropped (the "equivalent noise-free" inputs of
    /// standard BO).
    pub fn to_points(&self) -> Inputs {
        Inputs {
            dim: self.dim,
            means: self.means.clone(),
            covs: vec![Covariance::Zero; self.len()],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn asymmetric_covariance_is_rejected_with_the_worst_entry() {
        let cov = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.1, 1.0]);
        let err = GaussianInput::new(&DVector::from_vec(vec![0.0, 0.0]), &cov).unwrap_err();
        assert!(
            matches!(err, Error::NotSymmetric { row: 1, col: 0, .. }),
            "{err}"
        );
    }

    #[test]
    fn indefinite_covariance_is_rejected_with_its_eigenvalue() {
        // eigenvalues of [[1, 2], [2, 1]] are 3 and -1
        let cov = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        let err = GaussianInput::new(&DVector::from_vec(vec![0.0, 0.0]), &cov).unwrap_err();
        match err {
            Error::NotPositiveSemiDefinite { min_eigenvalue, .. } => {
                assert!((min_eigenvalue + 1.0).abs() < 1e-12)
            }
            other => panic!("unexpected {other}"),
        }
    }

    #[test]
    fn nan_mean_and_wrong_shapes_are_rejected() {
        assert!(matches!(
            GaussianInput::point(&[0.0, f64::NAN]),
            Err(Error::NotFinite { .. })
        ));
        let cov = DMatrix::identity(3, 3);
        assert!(matches!(
            GaussianInput::new(&DVector::from_vec(vec![0.0, 0.0]), &cov),
            Err(Error::DimensionMismatch {
                expected: 2,
                got: 3,
                ..
            })
        ));
        assert!(matches!(
            GaussianInput::point(&[]),
            Err(Error::Empty { .. })
        ));
        let means = DMatrix::from_row_slice(2, 1, &[0.0, f64::INFINITY]);
        assert!(matches!(
            Inputs::from_points(&means),
            Err(Error::NotFinite { index: Some(1), .. })
        ));
    }

    #[test]
    fn covariances_are_stored_in_their_cheapest_exact_form() {
        let zero = GaussianInput::new(&DVector::zeros(2), &DMatrix::zeros(2, 2)).unwrap();
        assert!(zero.is_point());
        let diag = GaussianInput::new(
            &DVector::zeros(2),
            &DMatrix::from_diagonal_element(2, 2, 0.3),
        )
        .unwrap();
        assert_eq!(diag.covariance(), &Covariance::Diagonal(vec![0.3, 0.3]));
        let full = DMatrix::from_row_slice(2, 2, &[0.3, 0.1, 0.1, 0.2]);
        let g = GaussianInput::new(&DVector::zeros(2), &full).unwrap();
        assert_eq!(g.cov_matrix(), full);
    }
}
