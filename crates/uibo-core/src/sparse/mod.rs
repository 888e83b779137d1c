//! A sparse GP over Gaussian inputs: the collapsed variational bound (Titsias 2009) with the
//! Ψ statistics of uncertain inputs ([`crate::psi`]), built from sums over observations so
//! that observations stream in (docs/method.md §10).
//!
//! With inducing points `Z` (`M × D`), `K = K_mm = k(Z, Z) + ε I`, noise variance `σ² = 1/β`,
//! the fixed constant mean `m0` and `r_i = y_i - m0`, everything depends on the data through
//! `n`, `ψ0 = n sf²`, `c = Ψ1ᵀ r`, `Ψ2` and `rᵀr`. With `A = K + β Ψ2`:
//!
//! `F = -n/2 log(2π σ²) - β rᵀr / 2 + ½ log|K| - ½ log|A| + β² cᵀ A⁻¹ c / 2
//!      - β ψ0 / 2 + β tr(K⁻¹ Ψ2) / 2`,
//!
//! a lower bound on the log marginal likelihood of the uncertain-input model (at point inputs
//! with `Z` = the inputs it equals the exact one). The posterior of the inducing values gives,
//! at a query `q` (a point or a distribution, through the expected kernel as in the exact GP):
//!
//! `mean(q) = m0 + k_qᵀ w`, `w = β A⁻¹ c`; `var(q) = k(q, q) - k_qᵀ P k_q`, `P = K⁻¹ - A⁻¹`,
//!
//! with `k_q = E[k(q, Z)]` and `k(q, q)` the expected kernel's diagonal (same-input: `sf²`).
//!
//! **Locality.** Every term of an observation `x ~ N(u, S)` is bounded per dimension:
//! `Ψ2_x[a, b] ≤ sf⁴ exp(-(u_q - z_aq)² / (2 (l_q² + 2 S_qq)))` for each `q` (Cauchy–Schwarz
//! and `‖x - z‖²_Λ⁻¹ ≥ (x_q - z_q)²/l_q²`), and `Ψ1` likewise. With a truncation tolerance
//! `τ > 0` only the inducing points inside the box `|u_q - z_q| ≤ R √(l_q² + 2 S_qq)`,
//! `R = √(2 ln(1/τ))`, are touched: every dropped entry is below `τ sf⁴` (`τ sf²` for `Ψ1`).
//! On an [`InducingGrid`] the box is a block of the grid, and with a diagonal `S` its `Ψ2`
//! term is a Kronecker product of one small matrix per axis, so adding an observation costs
//! `O(W²)` for a block of `W` points instead of `O(M²)`. Predictions use the same boxes.
//! `τ = 0` keeps every term (the exact collapsed model).
//!
//! **Streaming.** [`SparseGp::add`] updates the sums; the posterior (`w`, `P`, the bound) is
//! refreshed lazily, once, at the next prediction or bound. The observations themselves are
//! kept (so hyperparameters can be learnt, [`SparseGp::learn`]) unless
//! [`SparseGp::discard_observations`] is called, after which memory is `O(M²)` whatever `n`.

use std::sync::{Mutex, OnceLock};

use faer::Accum;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use crate::error::{Error, Result, check_dim, check_finite, check_nonnegative, check_positive};
use crate::input::{CovRef, GaussianInput, InputRef, Inputs};
use crate::kernel::{Diagonal, ExpectedKernel, Kernel, SquaredExponential};
use crate::learn::{Hyperparameters, LearnOptions, LearnReport, maximise};
use crate::linalg::{Factor, par_for, view, view_mut};
use crate::psi::check_inducing;

mod grid;
mod surrogate;
use grid::{GridTables, GridTerm};
pub use surrogate::SparseReduction;

/// Relative jitter added to `K_mm`'s diagonal (times `sf²`).
pub const DEFAULT_JITTER: f64 = 1e-10;

/// Default truncation tolerance `τ` of the local terms (module docs): entries below
/// `1e-10 sf⁴` are dropped, `R ≈ 6.8` box half-widths.
pub const DEFAULT_TRUNCATION: f64 = 1e-8;

/// Default spacing of [`InducingGrid::covering`], in lengthscales.
pub const DEFAULT_SPACING: f64 = 0.6;

/// Which uncertain-input model the sparse GP approximates (docs/method.md §10).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum InputModel {
    /// The expected-kernel GP of the paper, the model of [`crate::Gp`] (same-input diagonal):
    /// `Φ = Σ_i Ψ1_iᵀ Ψ1_i / λ_i` with `λ_i = σ² + sf² - E[k(x_i, x_i')]`; as the inducing
    /// points get dense its bound and predictions converge to the exact GP's.
    #[default]
    ExpectedKernel,
    /// The Ψ-statistics bound of Titsias and Lawrence (2010), GPy's `SparseGPRegression` with
    /// `X_variance`: `Φ = Σ_i E[k(Z, x_i) k(x_i, Z)] / σ²`, a bound on the likelihood of
    /// observations of `f` at random locations.
    PsiStatistics,
}

/// Parses `"expected-kernel"` or `"psi-statistics"`; anything else is
/// [`Error::UnknownName`] listing them.
impl std::str::FromStr for InputModel {
    type Err = Error;

    fn from_str(name: &str) -> Result<Self> {
        match name {
            "expected-kernel" => Ok(InputModel::ExpectedKernel),
            "psi-statistics" => Ok(InputModel::PsiStatistics),
            other => Err(Error::UnknownName {
                what: "sparse input model".into(),
                got: other.into(),
                expected: "expected-kernel, psi-statistics".into(),
            }),
        }
    }
}

/// Writes the name [`std::str::FromStr`] accepts.
impl std::fmt::Display for InputModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            InputModel::ExpectedKernel => "expected-kernel",
            InputModel::PsiStatistics => "psi-statistics",
        })
    }
}

/// Queries per block of a prediction.
const QUERY_BLOCK: usize = 256;

/// Observations per block of the hyperparameter-gradient pass (fixed, so the sum's order does
/// not depend on the number of threads).
const GRADIENT_BLOCK: usize = 256;

/// Inducing points on a tensor grid: one strictly increasing list of coordinates per axis.
/// The points are the grid's nodes in row-major order (the last axis varies fastest).
#[derive(Debug, Clone, PartialEq)]
pub struct InducingGrid {
    axes: Vec<Vec<f64>>,
    /// The spacing of each axis if every axis is evenly spaced (to 1e-9 of its step).
    steps: Option<Vec<f64>>,
}

impl InducingGrid {
    /// A grid from its axes (`D ≥ 1` axes, each non-empty, finite and strictly increasing).
    pub fn new(axes: Vec<Vec<f64>>) -> Result<Self> {
        if axes.is_empty() {
            return Err(Error::Empty {
                what: "inducing grid axes".into(),
            });
        }
        for (q, axis) in axes.iter().enumerate() {
            if axis.is_empty() {
                return Err(Error::Empty {
                    what: format!("inducing grid axis {q}"),
                });
            }
            for (i, &v) in axis.iter().enumerate() {
                check_finite(&format!("inducing grid axis {q}"), Some(i), v)?;
                if i > 0 && v <= axis[i - 1] {
                    return Err(Error::Invalid {
                        what: format!("inducing grid axis {q}"),
                        reason: format!("coordinates must increase strictly (index {i})"),
                    });
                }
            }
        }
        let steps: Option<Vec<f64>> = axes
            .iter()
            .map(|axis| {
                if axis.len() < 2 {
                    return Some(1.0);
                }
                let h = (axis[axis.len() - 1] - axis[0]) / (axis.len() - 1) as f64;
                let even = axis
                    .iter()
                    .enumerate()
                    .all(|(i, &v)| (v - (axis[0] + i as f64 * h)).abs() <= 1e-9 * h);
                even.then_some(h)
            })
            .collect();
        Ok(InducingGrid { axes, steps })
    }

    /// Whether every axis is evenly spaced (the fast path of the module docs).
    pub fn is_regular(&self) -> bool {
        self.steps.is_some()
    }

    /// `counts[q]` evenly spaced coordinates from `bounds[q].0` to `bounds[q].1` per axis
    /// (one count of 1 puts the axis at the middle).
    pub fn regular(bounds: &[(f64, f64)], counts: &[usize]) -> Result<Self> {
        check_dim("inducing grid counts", bounds.len(), counts.len())?;
        let mut axes = Vec::with_capacity(bounds.len());
        for (q, (&(lo, hi), &k)) in bounds.iter().zip(counts).enumerate() {
            check_bounds(q, lo, hi)?;
            if k == 0 {
                return Err(Error::Empty {
                    what: format!("inducing grid axis {q}"),
                });
            }
            axes.push(if k == 1 {
                vec![0.5 * (lo + hi)]
            } else {
                (0..k)
                    .map(|i| lo + (hi - lo) * i as f64 / (k - 1) as f64)
                    .collect()
            });
        }
        InducingGrid::new(axes)
    }

    /// The default placement: a regular grid over `bounds` whose spacing along axis `q` is at
    /// most `spacing · l_q` (`counts[q] = ⌈(hi - lo) / (spacing · l_q)⌉ + 1`), so the grid
    /// tracks the lengthscales. [`DEFAULT_SPACING`] = 0.6 lengthscales (measured: on 10,000
    /// observations of a 30 m field with l = 3 m the map RMSE is 1.7 % above the exact GP's; 3.6 %
    /// at 0.7, 0.6 % at 0.5).
    pub fn covering(bounds: &[(f64, f64)], lengthscales: &[f64], spacing: f64) -> Result<Self> {
        check_dim("lengthscales", bounds.len(), lengthscales.len())?;
        check_positive("inducing grid spacing", None, spacing)?;
        let mut counts = Vec::with_capacity(bounds.len());
        for (q, (&(lo, hi), &l)) in bounds.iter().zip(lengthscales).enumerate() {
            check_bounds(q, lo, hi)?;
            check_positive("lengthscale", Some(q), l)?;
            let k = ((hi - lo) / (spacing * l)).ceil() + 1.0;
            if k.is_nan() || k > 1e7 {
                return Err(Error::Invalid {
                    what: format!("inducing grid axis {q}"),
                    reason: format!("{k} points: spacing too small for the bounds"),
                });
            }
            counts.push(k as usize);
        }
        InducingGrid::regular(bounds, &counts)
    }

    /// [`InducingGrid::covering`] with at most `max ≥ 1` points: when the covering grid has
    /// `M > max` points, each axis's count is scaled by `(max / M)^(1/D)` (rounded down, at
    /// least 1, then the largest counts lowered until the product fits), so the spacing widens
    /// by the same factor in every axis.
    pub fn covering_at_most(
        bounds: &[(f64, f64)],
        lengthscales: &[f64],
        spacing: f64,
        max: usize,
    ) -> Result<Self> {
        if max == 0 {
            return Err(Error::Invalid {
                what: "inducing grid size".into(),
                reason: "at most 0 points".into(),
            });
        }
        let full = InducingGrid::covering(bounds, lengthscales, spacing)?;
        let m = full.len();
        if m <= max {
            return Ok(full);
        }
        let f = (max as f64 / m as f64).powf(1.0 / bounds.len() as f64);
        let mut counts: Vec<usize> = full
            .axes
            .iter()
            .map(|a| ((a.len() as f64 * f).floor() as usize).max(1))
            .collect();
        while counts.iter().product::<usize>() > max {
            let Some(big) = counts.iter_mut().filter(|c| **c > 1).max_by_key(|c| **c) else {
                break;
            };
            *big -= 1;
        }
        InducingGrid::regular(bounds, &counts)
    }

    /// The coordinates of each axis.
    pub fn axes(&self) -> &[Vec<f64>] {
        &self.axes
    }

    /// Number of points `M = Π_q n_q`.
    pub fn len(&self) -> usize {
        self.axes.iter().map(Vec::len).product()
    }

    /// Whether the grid has no points (never: every axis has one).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The points as rows (`M × D`), row-major over the grid.
    pub fn points(&self) -> DMatrix<f64> {
        let d = self.axes.len();
        let m = self.len();
        let mut out = DMatrix::zeros(m, d);
        for a in 0..m {
            let mut rest = a;
            for q in (0..d).rev() {
                let n = self.axes[q].len();
                out[(a, q)] = self.axes[q][rest % n];
                rest /= n;
            }
        }
        out
    }

    /// The flat index stride of each axis (the last axis has stride 1).
    fn strides(&self) -> Vec<usize> {
        let d = self.axes.len();
        let mut s = vec![1; d];
        for q in (0..d.saturating_sub(1)).rev() {
            s[q] = s[q + 1] * self.axes[q + 1].len();
        }
        s
    }
}

fn check_bounds(q: usize, lo: f64, hi: f64) -> Result<()> {
    if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
        return Err(Error::Invalid {
            what: format!("bounds of axis {q}"),
            reason: format!("need finite lower ≤ upper, got ({lo}, {hi})"),
        });
    }
    Ok(())
}

/// The weighted sums over observations (weights `w_i = 1/λ_i`, module docs).
#[derive(Debug, Clone)]
struct Stats {
    n: usize,
    /// `c = Σ_i w_i r_i Ψ1_i`.
    c: DVector<f64>,
    /// `Φ = Σ_i w_i T_i` and the terms not yet added to it.
    psi2: Psi2Sum,
    /// `Σ_i w_i r_i²`.
    rr: f64,
    /// `Σ_i log λ_i`.
    log_lambda: f64,
    /// `Σ_i w_i e_i`.
    trace: f64,
}

impl Stats {
    fn new(m: usize) -> Self {
        Stats {
            n: 0,
            c: DVector::zeros(m),
            psi2: Psi2Sum(Mutex::new(Psi2State {
                upper: DMatrix::zeros(m, m),
                pending: Vec::new(),
            })),
            rr: 0.0,
            log_lambda: 0.0,
            trace: 0.0,
        }
    }
}

/// A term of `Φ` waiting to be added: a grid block's `Ψ2` term, or the rank-one
/// `w ψ ψᵀ` of the expected-kernel model over the points `idx` (ascending).
#[derive(Debug, Clone)]
enum Term {
    Grid(GridTerm),
    RankOne {
        idx: Vec<usize>,
        v: Vec<f64>,
        w: f64,
        /// Runs of consecutive indices `(flat, local, len)` (on a grid, one per block row).
        runs: Vec<(usize, usize, usize)>,
    },
}

/// The runs of consecutive values of an ascending index list.
fn runs_of(idx: &[usize]) -> Vec<(usize, usize, usize)> {
    let mut runs: Vec<(usize, usize, usize)> = Vec::new();
    for (k, &a) in idx.iter().enumerate() {
        match runs.last_mut() {
            Some(run) if run.0 + run.2 == a => run.2 += 1,
            _ => runs.push((a, k, 1)),
        }
    }
    runs
}

impl Term {
    fn key(&self) -> usize {
        match self {
            Term::Grid(t) => t.first(),
            Term::RankOne { idx, .. } => idx.first().copied().unwrap_or(0),
        }
    }

    fn accumulate(
        &self,
        tables: Option<&GridTables>,
        block: &mut [f64],
        m: usize,
        cols: std::ops::Range<usize>,
    ) {
        match self {
            Term::Grid(t) => {
                if let Some(tables) = tables {
                    t.accumulate(tables, block, m, cols);
                }
            }
            Term::RankOne { idx, v, w, runs } => {
                // Only the columns of this block; each column's update is a few contiguous
                // multiply-adds, one per run.
                let lo = idx.partition_point(|&b| b < cols.start);
                let hi = idx.partition_point(|&b| b < cols.end);
                for kb in lo..hi {
                    let b = idx[kb];
                    let col = &mut block[(b - cols.start) * m..(b - cols.start + 1) * m];
                    let wb = w * v[kb];
                    for &(flat, local, len) in runs {
                        if flat > b {
                            break;
                        }
                        let len = len.min(b - flat + 1);
                        let dst = &mut col[flat..flat + len];
                        for (o, &va) in dst.iter_mut().zip(&v[local..local + len]) {
                            *o += wb * va;
                        }
                    }
                }
            }
        }
    }
}

/// `Ψ2` (upper triangle only; the lower one is never read) and the grid terms waiting to be
/// added. Terms are added in batches of [`PENDING`], sorted by block so that consecutive terms
/// touch the same memory, in parallel over blocks of columns: every entry receives its terms in
/// the batch's order whatever the number of threads, so the sums do not depend on it.
#[derive(Debug)]
struct Psi2Sum(Mutex<Psi2State>);

#[derive(Debug, Clone)]
struct Psi2State {
    upper: DMatrix<f64>,
    pending: Vec<Term>,
}

impl Clone for Psi2Sum {
    fn clone(&self) -> Self {
        Psi2Sum(Mutex::new(self.lock().clone()))
    }
}

impl Psi2Sum {
    fn lock(&self) -> std::sync::MutexGuard<'_, Psi2State> {
        // A panic while holding the lock cannot leave a half-added term (terms are added
        // column block by column block from an immutable batch), so a poisoned lock is usable.
        self.0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

/// Grid terms per batch.
const PENDING: usize = 512;

/// Columns per parallel task of a batch.
const COLUMN_BLOCK: usize = 32;

impl Psi2State {
    /// Adds the pending terms to the upper triangle, in parallel over fixed blocks of
    /// [`COLUMN_BLOCK`] columns: as one product when [`dense_pays`](Self::dense_pays), else
    /// each term scattered in the batch's sorted order.
    fn flush(&mut self, tables: Option<&GridTables>) {
        if self.pending.is_empty() {
            return;
        }
        let m = self.upper.nrows();
        let dense = self.dense_pays().then(|| self.dense_rows());
        let mut order: Vec<usize> = Vec::new();
        if dense.is_none() {
            order = (0..self.pending.len()).collect();
            order.sort_by_key(|&k| self.pending[k].key());
        }
        let pending = &self.pending;
        self.upper
            .as_mut_slice()
            .par_chunks_mut(m * COLUMN_BLOCK)
            .enumerate()
            .for_each(|(blk, block)| {
                let start = blk * COLUMN_BLOCK;
                let ncols = block.len() / m;
                match &dense {
                    // Ψ2[:, cols] += Vᵀ V[:, cols] over rows 0..end (the upper triangle),
                    // one sequential product per block.
                    Some(v) => {
                        let vt = view(v);
                        let end = start + ncols;
                        let dst = faer::MatMut::from_column_major_slice_mut(block, m, ncols)
                            .subrows_mut(0, end);
                        faer::linalg::matmul::matmul(
                            dst,
                            Accum::Add,
                            vt.transpose().subrows(0, end),
                            vt.subcols(start, ncols),
                            1.0,
                            faer::Par::Seq,
                        );
                    }
                    None => {
                        for &k in &order {
                            pending[k].accumulate(tables, block, m, start..start + ncols);
                        }
                    }
                }
            });
        self.pending.clear();
    }

    /// Whether every pending term is rank-one and their near points cover so much of the `M`
    /// that one matrix product beats the scattered updates: `5 Σ_t W_t² ≥ b M²` for `b` terms
    /// of `W_t` points (a product does `b M²/2` multiply-adds for the upper triangle, several
    /// times faster each than the scattered ones).
    fn dense_pays(&self) -> bool {
        let m = self.upper.nrows();
        let mut pairs = 0usize;
        for t in &self.pending {
            match t {
                Term::RankOne { idx, .. } => pairs += idx.len() * idx.len(),
                Term::Grid(_) => return false,
            }
        }
        5 * pairs >= self.pending.len() * m * m
    }

    /// The batch of rank-one terms as `V` (`b × M`), `√w_t ψ_t` in row `t`, so that the
    /// batch's sum is `Vᵀ V`.
    fn dense_rows(&self) -> DMatrix<f64> {
        let mut v = DMatrix::zeros(self.pending.len(), self.upper.nrows());
        for (t, term) in self.pending.iter().enumerate() {
            if let Term::RankOne {
                idx, v: vals, w, ..
            } = term
            {
                let s = w.sqrt();
                for (&a, &x) in idx.iter().zip(vals) {
                    v[(t, a)] = s * x;
                }
            }
        }
        v
    }
}

/// The refreshed posterior and the pieces of the bound.
#[derive(Debug, Clone)]
struct Posterior {
    /// `a = A⁻¹ c` (the weights of the posterior mean).
    w: DVector<f64>,
    /// `P = K⁻¹ - A⁻¹`, full symmetric.
    p: DMatrix<f64>,
    /// The bound `F`.
    bound: f64,
}

/// A sparse GP over Gaussian inputs with the SE kernel: the sums of its observations and its
/// lazily refreshed posterior (module docs).
#[derive(Debug, Clone)]
pub struct SparseGp {
    kernel: SquaredExponential,
    noise_std: f64,
    mean: f64,
    /// Relative jitter `ε / sf²`.
    jitter: f64,
    inducing: DMatrix<f64>,
    /// The inducing points row by row (`M·D`, row-major).
    z: Vec<f64>,
    grid: Option<InducingGrid>,
    /// The shared tables of a regular grid.
    tables: Option<GridTables>,
    truncation: f64,
    input_model: InputModel,
    kmm: Factor,
    stats: Stats,
    data: Option<(Inputs, Vec<f64>)>,
    posterior: OnceLock<Posterior>,
}

fn radius(truncation: f64) -> f64 {
    if truncation > 0.0 {
        (2.0 * (1.0 / truncation).ln()).max(0.0).sqrt()
    } else {
        f64::INFINITY
    }
}

/// The inducing points near one input (module docs: the box), their `Ψ1` values and, on a
/// grid, the block's index ranges.
#[derive(Debug, Default)]
struct Local {
    idx: Vec<usize>,
    psi1: Vec<f64>,
    /// On a grid: `(first index, count)` per axis.
    ranges: Vec<(usize, usize)>,
}

fn ls_squared(kernel: &SquaredExponential) -> Vec<f64> {
    kernel.lengthscales().iter().map(|l| l * l).collect()
}

/// The diagonal of `S` if `S` is diagonal (or zero).
fn diagonal_of(cov: CovRef<'_>, dim: usize) -> Option<Vec<f64>> {
    match cov {
        CovRef::Zero => Some(vec![0.0; dim]),
        CovRef::Diagonal(v) => Some(v.to_vec()),
        CovRef::Full(_) => None,
    }
}

impl SparseGp {
    /// An empty model with the kernel, the noise std `σ > 0`, the fixed prior mean `m0` and the
    /// inducing points (rows of `inducing`), truncation [`DEFAULT_TRUNCATION`].
    pub fn new(
        kernel: SquaredExponential,
        noise_std: f64,
        mean: f64,
        inducing: DMatrix<f64>,
    ) -> Result<Self> {
        SparseGp::build(
            kernel,
            noise_std,
            mean,
            inducing,
            None,
            DEFAULT_JITTER,
            DEFAULT_TRUNCATION,
        )
    }

    /// An empty model whose inducing points are the nodes of `grid` (the fast path of the
    /// module docs).
    pub fn on_grid(
        kernel: SquaredExponential,
        noise_std: f64,
        mean: f64,
        grid: InducingGrid,
    ) -> Result<Self> {
        check_dim("inducing grid dimension", kernel.dim(), grid.axes.len())?;
        let z = grid.points();
        SparseGp::build(
            kernel,
            noise_std,
            mean,
            z,
            Some(grid),
            DEFAULT_JITTER,
            DEFAULT_TRUNCATION,
        )
    }

    /// The same empty model with the absolute jitter `ε ≥ 0` added to `K_mm`'s diagonal
    /// (default `1e-10 sf²`; GPy's VarDTC adds `1e-8`). The jitter scales with `sf²` when the
    /// hyperparameters change. Errors if the model has observations.
    pub fn with_jitter(self, jitter: f64) -> Result<Self> {
        check_nonnegative("jitter", jitter)?;
        self.check_empty("set the jitter")?;
        let rel = jitter / self.kernel.variance();
        let input_model = self.input_model;
        let mut out = SparseGp::build(
            self.kernel,
            self.noise_std,
            self.mean,
            self.inducing,
            self.grid,
            rel,
            self.truncation,
        )?;
        out.input_model = input_model;
        Ok(out)
    }

    /// The same empty model with the truncation tolerance `τ ∈ [0, 1)` of the local terms
    /// (module docs; `0` keeps every term). Errors if the model has observations.
    pub fn with_truncation(mut self, truncation: f64) -> Result<Self> {
        check_nonnegative("truncation", truncation)?;
        if truncation >= 1.0 {
            return Err(Error::Invalid {
                what: "truncation".into(),
                reason: format!("must be < 1, got {truncation}"),
            });
        }
        self.check_empty("set the truncation")?;
        self.truncation = truncation;
        Ok(self)
    }

    /// The same empty model approximating `model` (default [`InputModel::ExpectedKernel`]).
    /// Errors if the model has observations.
    pub fn with_input_model(mut self, model: InputModel) -> Result<Self> {
        self.check_empty("set the input model")?;
        self.input_model = model;
        Ok(self)
    }

    /// The uncertain-input model this sparse GP approximates.
    pub fn input_model(&self) -> InputModel {
        self.input_model
    }

    fn check_empty(&self, what: &str) -> Result<()> {
        if self.stats.n > 0 {
            return Err(Error::Invalid {
                what: format!("cannot {what}"),
                reason: "the sparse GP already has observations".into(),
            });
        }
        Ok(())
    }

    fn build(
        kernel: SquaredExponential,
        noise_std: f64,
        mean: f64,
        inducing: DMatrix<f64>,
        grid: Option<InducingGrid>,
        jitter: f64,
        truncation: f64,
    ) -> Result<Self> {
        check_positive("noise std", None, noise_std)?;
        check_finite("prior mean", None, mean)?;
        check_inducing(&kernel, &inducing)?;
        let (m, d) = inducing.shape();
        let z: Vec<f64> = (0..m)
            .flat_map(|a| (0..d).map(move |q| (a, q)))
            .map(|(a, q)| inducing[(a, q)])
            .collect();
        let sf2 = kernel.variance();
        let kmm = Factor::new(m, sf2, |j, col| {
            let zj = &z[j * d..(j + 1) * d];
            for (r, v) in col.iter_mut().enumerate().skip(j) {
                *v = kernel.eval(&z[r * d..(r + 1) * d], zj);
            }
            col[j] += jitter * sf2;
        })
        .map_err(|_| Error::Numerical {
            what: "K_mm of the inducing points (are two of them equal?)".into(),
        })?;
        let tables = grid.as_ref().and_then(|g| {
            g.steps
                .as_ref()
                .map(|steps| GridTables::new(&g.axes, steps, g.strides(), &kernel))
        });
        Ok(SparseGp {
            tables,
            stats: Stats::new(m),
            data: Some((Inputs::empty(d)?, Vec::new())),
            posterior: OnceLock::new(),
            kernel,
            noise_std,
            mean,
            jitter,
            inducing,
            z,
            grid,
            truncation,
            input_model: InputModel::default(),
            kmm,
        })
    }

    /// The kernel.
    pub fn kernel(&self) -> &SquaredExponential {
        &self.kernel
    }

    /// The noise std `σ`.
    pub fn noise_std(&self) -> f64 {
        self.noise_std
    }

    /// The prior mean `m0`.
    pub fn mean(&self) -> f64 {
        self.mean
    }

    /// The truncation tolerance `τ`.
    pub fn truncation(&self) -> f64 {
        self.truncation
    }

    /// The inducing points `Z` (`M × D`).
    pub fn inducing_points(&self) -> &DMatrix<f64> {
        &self.inducing
    }

    /// The grid of the inducing points, if they are one.
    pub fn grid(&self) -> Option<&InducingGrid> {
        self.grid.as_ref()
    }

    /// Number of observations.
    pub fn len(&self) -> usize {
        self.stats.n
    }

    /// Whether there are no observations.
    pub fn is_empty(&self) -> bool {
        self.stats.n == 0
    }

    /// The observations added so far (`None` after [`SparseGp::discard_observations`]).
    pub fn observations(&self) -> Option<(&Inputs, &[f64])> {
        self.data.as_ref().map(|(x, y)| (x, y.as_slice()))
    }

    /// Drops the stored observations: memory becomes `O(M²)` whatever `n`, and the model can
    /// still stream, predict and give its bound, but no longer change its hyperparameters.
    pub fn discard_observations(&mut self) {
        self.data = None;
    }

    /// `Ψ2 = Σ_i E[k(Z, x_i) k(x_i, Z)]` (full symmetric `M × M`, truncated as configured).
    pub fn psi2(&self) -> DMatrix<f64> {
        self.with_psi2(symmetric)
    }

    /// `c = Ψ1ᵀ (y - m0)`.
    pub fn psi1_residuals(&self) -> &DVector<f64> {
        &self.stats.c
    }

    /// Adds the observation `y` at the Gaussian input `x`: `O(W²)` for the `W` inducing points
    /// near it (module docs); the posterior is refreshed at the next bound or prediction.
    pub fn add(&mut self, x: &GaussianInput, y: f64) -> Result<()> {
        check_dim("input dimension", self.kernel.dim(), x.dim())?;
        check_finite("target", None, y)?;
        let mut local = Local::default();
        self.add_unchecked(x.as_ref(), y, &mut local)?;
        if let Some((inputs, targets)) = &mut self.data {
            inputs.push(x)?;
            targets.push(y);
        }
        Ok(())
    }

    /// Adds every observation of a batch, in order (the same sums as adding them one by one).
    pub fn add_all(&mut self, inputs: &Inputs, targets: &[f64]) -> Result<()> {
        check_dim("input dimension", self.kernel.dim(), inputs.dim())?;
        check_dim("number of targets", inputs.len(), targets.len())?;
        for (i, &y) in targets.iter().enumerate() {
            check_finite("target", Some(i), y)?;
        }
        let mut local = Local::default();
        for (i, &y) in targets.iter().enumerate() {
            self.add_unchecked(inputs.get(i), y, &mut local)?;
        }
        if let Some((stored, stored_y)) = &mut self.data {
            stored.means.extend_from_slice(&inputs.means);
            stored.covs.extend(inputs.covs.iter().cloned());
            stored_y.extend_from_slice(targets);
        }
        Ok(())
    }

    fn add_unchecked(&mut self, x: InputRef<'_>, y: f64, local: &mut Local) -> Result<()> {
        // The fallible steps first, so that an error leaves the sums untouched.
        let pre = match self.input_model {
            InputModel::PsiStatistics => Some(Psi2Input::new(&self.kernel, x)?),
            InputModel::ExpectedKernel => None,
        };
        let (lambda, e) = self.observation_variances(x)?;
        let w = 1.0 / lambda;
        let r = y - self.mean;
        self.stats.rr += w * r * r;
        self.stats.log_lambda += lambda.ln();
        self.stats.trace += w * e;
        self.stats.n += 1;
        self.posterior = OnceLock::new();
        let m = self.inducing.nrows();
        if !self.local_psi1(x, local) {
            return Ok(());
        }
        for (&a, &v) in local.idx.iter().zip(&local.psi1) {
            self.stats.c[a] += w * r * v;
        }
        let mut state = self.stats.psi2.lock();
        match (&pre, &self.tables) {
            (None, _) => state.pending.push(Term::RankOne {
                runs: runs_of(&local.idx),
                idx: local.idx.clone(),
                v: local.psi1.clone(),
                w,
            }),
            (Some(pre), Some(tables)) => state.pending.push(Term::Grid(GridTerm::new(
                tables,
                &self.kernel,
                x,
                local.ranges.clone(),
                &pre.inv,
                w * pre.scale,
                false,
            ))),
            (Some(pre), None) => {
                let slice = state.upper.as_mut_slice();
                self.psi2_pairs(pre, x, &local.idx, |a, b, t| slice[b * m + a] += w * t);
            }
        }
        if state.pending.len() >= PENDING {
            state.flush(self.tables.as_ref());
        }
        Ok(())
    }

    /// `(λ_i, e_i)` of an input: `λ = σ²`, `e = sf²` for the Ψ-statistics model;
    /// `e = E[k(x, x')] = sf² |Λ|^½ |Λ + 2S|^-½` (`x, x'` independent draws of the input) and
    /// `λ = σ² + sf² - e` for the expected-kernel model (module docs).
    fn observation_variances(&self, x: InputRef<'_>) -> Result<(f64, f64)> {
        let sf2 = self.kernel.variance();
        let s2 = self.noise_var();
        match self.input_model {
            InputModel::PsiStatistics => Ok((s2, sf2)),
            InputModel::ExpectedKernel => {
                let e = self.self_expectation(x)?;
                Ok((s2 + (sf2 - e).max(0.0), e))
            }
        }
    }

    /// `E[k(x, x')] = sf² |Λ|^½ |Λ + 2S|^-½` for independent draws of one input.
    fn self_expectation(&self, x: InputRef<'_>) -> Result<f64> {
        let d = self.kernel.dim();
        let lam = ls_squared(&self.kernel);
        let c = DMatrix::from_fn(d, d, |r, k| {
            2.0 * x.cov.entry(r, k, d) + if r == k { lam[r] } else { 0.0 }
        });
        let chol = c.cholesky().ok_or_else(|| Error::Numerical {
            what: "Λ + 2S of an input".into(),
        })?;
        let log_det = 2.0 * chol.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
        let log_lam: f64 = lam.iter().map(|v| v.ln()).sum();
        Ok(self.kernel.variance() * (0.5 * (log_lam - log_det)).exp())
    }

    /// Runs `f` on `Ψ2`'s upper triangle with every pending term added.
    fn with_psi2<R>(&self, f: impl FnOnce(&DMatrix<f64>) -> R) -> R {
        let mut state = self.stats.psi2.lock();
        state.flush(self.tables.as_ref());
        f(&state.upper)
    }

    /// Box half-widths `R √(l_q² + 2 S_qq)` of an input.
    fn half_widths(&self, x: InputRef<'_>) -> Vec<f64> {
        let r = radius(self.truncation);
        let d = self.kernel.dim();
        self.kernel
            .lengthscales()
            .iter()
            .enumerate()
            .map(|(q, l)| r * (l * l + 2.0 * x.cov.entry(q, q, d)).sqrt())
            .collect()
    }

    /// Fills `local` with the inducing points near `x` and their `Ψ1` values
    /// `E[k(x, z_a)]` (on a grid with a diagonal covariance, the Kronecker product of per-axis
    /// factors). Returns whether any point is near.
    fn local_psi1(&self, x: InputRef<'_>, local: &mut Local) -> bool {
        let d = self.kernel.dim();
        let half = self.half_widths(x);
        local.idx.clear();
        local.psi1.clear();
        local.ranges.clear();
        let Some(grid) = &self.grid else {
            let m = self.inducing.nrows();
            for a in 0..m {
                let za = &self.z[a * d..(a + 1) * d];
                if (0..d).all(|q| (x.mean[q] - za[q]).abs() <= half[q]) {
                    local.idx.push(a);
                    local
                        .psi1
                        .push(self.kernel.expected(x, InputRef::point(za)));
                }
            }
            return !local.idx.is_empty();
        };
        for (q, axis) in grid.axes.iter().enumerate() {
            let lo = axis.partition_point(|&g| g < x.mean[q] - half[q]);
            let hi = axis.partition_point(|&g| g <= x.mean[q] + half[q]);
            if hi <= lo {
                return false;
            }
            local.ranges.push((lo, hi - lo));
        }
        let strides = grid.strides();
        // The block's flat indices, row-major (ascending).
        local.idx.push(0);
        for q in 0..d {
            let (lo, w) = local.ranges[q];
            let prev = std::mem::take(&mut local.idx);
            local.idx.reserve(prev.len() * w);
            for base in prev {
                for i in 0..w {
                    local.idx.push(base + (lo + i) * strides[q]);
                }
            }
        }
        match diagonal_of(x.cov, d) {
            Some(s) => {
                let ls = self.kernel.lengthscales();
                local.psi1.push(self.kernel.variance());
                for q in 0..d {
                    let (lo, w) = local.ranges[q];
                    let l2 = ls[q] * ls[q];
                    let c1 = l2 + s[q];
                    let norm1 = (l2 / c1).sqrt();
                    let f: Vec<f64> = grid.axes[q][lo..lo + w]
                        .iter()
                        .map(|&gi| norm1 * (-0.5 * (x.mean[q] - gi).powi(2) / c1).exp())
                        .collect();
                    let prev = std::mem::take(&mut local.psi1);
                    for base in prev {
                        for &v in &f {
                            local.psi1.push(base * v);
                        }
                    }
                }
            }
            None => {
                // Ψ1_a = sf² |Λ|^½ |Λ + S|^-½ exp(-½ d_aᵀ (Λ + S)⁻¹ d_a), d_a = u - z_a.
                let lam: Vec<f64> = ls_squared(&self.kernel);
                let c = DMatrix::from_fn(d, d, |r, k| {
                    x.cov.entry(r, k, d) + if r == k { lam[r] } else { 0.0 }
                });
                let Some(chol) = c.cholesky() else {
                    // Λ + S with S PSD is positive definite; fall back to the kernel anyway.
                    for &a in &local.idx {
                        let za = &self.z[a * d..(a + 1) * d];
                        local
                            .psi1
                            .push(self.kernel.expected(x, InputRef::point(za)));
                    }
                    return true;
                };
                let log_det = 2.0 * chol.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
                let log_lam: f64 = lam.iter().map(|v| v.ln()).sum();
                let norm = self.kernel.variance() * (0.5 * (log_lam - log_det)).exp();
                let inv = chol.inverse();
                let mut dv = vec![0.0; d];
                for &a in &local.idx {
                    let za = &self.z[a * d..(a + 1) * d];
                    for q in 0..d {
                        dv[q] = x.mean[q] - za[q];
                    }
                    let mut quad = 0.0;
                    for p in 0..d {
                        for q in 0..d {
                            quad += dv[p] * inv[(p, q)] * dv[q];
                        }
                    }
                    local.psi1.push(norm * (-0.5 * quad).exp());
                }
            }
        }
        true
    }

    /// Calls `f(a, b, T_ab)` for every pair `a ≤ b` of `idx` (ascending) with the `Ψ2` term
    /// `T_ab = E[k(z_a, x) k(x, z_b)]` of one input (any covariance; [`crate::psi`]).
    fn psi2_pairs(
        &self,
        pre: &Psi2Input,
        x: InputRef<'_>,
        idx: &[usize],
        mut f: impl FnMut(usize, usize, f64),
    ) {
        let d = self.kernel.dim();
        let mut e = vec![0.0; d];
        for (kb, &b) in idx.iter().enumerate() {
            let zb = &self.z[b * d..(b + 1) * d];
            for &a in &idx[..=kb] {
                let za = &self.z[a * d..(a + 1) * d];
                f(a, b, pre.term(x.mean, za, zb, &mut e));
            }
        }
    }

    fn noise_var(&self) -> f64 {
        self.noise_std * self.noise_std
    }

    /// The posterior, refreshed if the data changed (`O(M³)`).
    fn posterior(&self) -> Result<&Posterior> {
        if let Some(p) = self.posterior.get() {
            return Ok(p);
        }
        let p = self.refresh()?;
        Ok(self.posterior.get_or_init(|| p))
    }

    /// `B = I + β L⁻¹ Ψ2 L⁻ᵀ` (so `A = L B Lᵀ`), its factor, and from them `w`, `P` and the
    /// bound. Working with `B` instead of `A` keeps everything accurate when `K_mm` is
    /// ill-conditioned (inducing points closer than a lengthscale).
    fn refresh(&self) -> Result<Posterior> {
        let m = self.inducing.nrows();
        let mut w = self.with_psi2(symmetric);
        self.kmm.solve_lower_in_place(&mut w);
        w.transpose_mut();
        self.kmm.solve_lower_in_place(&mut w);
        let b = Factor::new(m, 1.0, |j, col| {
            for r in j..m {
                col[r] = 0.5 * (w[(r, j)] + w[(j, r)]) + if r == j { 1.0 } else { 0.0 };
            }
        })
        .map_err(|_| Error::Numerical {
            what: "I + L⁻¹ Φ L⁻ᵀ of the sparse GP (K_mm is too ill-conditioned for this noise: \
                   inducing points much closer than a lengthscale; space them wider or raise \
                   the jitter)"
                .into(),
        })?;
        let trace_b = m as f64 + (0..m).map(|i| w[(i, i)]).sum::<f64>();
        drop(w);
        // P = L⁻ᵀ (I - B⁻¹) L⁻¹.
        let mut p = b.inverse();
        p.neg_mut();
        for i in 0..m {
            p[(i, i)] += 1.0;
        }
        self.kmm.solve_lower_transpose_in_place(&mut p);
        p.transpose_mut();
        self.kmm.solve_lower_transpose_in_place(&mut p);
        let p = symmetric_average(p);
        // a = A⁻¹ c = L⁻ᵀ B⁻¹ L⁻¹ c; the bound's quadratic term cᵀ A⁻¹ c = |L_B⁻¹ L⁻¹ c|².
        let mut v = DMatrix::from_column_slice(m, 1, self.stats.c.as_slice());
        self.kmm.solve_lower_in_place(&mut v);
        b.solve_lower_in_place(&mut v);
        let quad = v.norm_squared();
        b.solve_lower_transpose_in_place(&mut v);
        self.kmm.solve_lower_transpose_in_place(&mut v);
        let weights = DVector::from_column_slice(v.as_slice());
        let n = self.stats.n as f64;
        let bound = -0.5 * n * (2.0 * std::f64::consts::PI).ln()
            - 0.5 * self.stats.log_lambda
            - 0.5 * self.stats.rr
            - b.half_log_det()
            + 0.5 * quad
            - 0.5 * self.stats.trace
            + 0.5 * (trace_b - m as f64);
        if !bound.is_finite() || weights.iter().any(|v| !v.is_finite()) {
            return Err(Error::Numerical {
                what: "the sparse GP's posterior".into(),
            });
        }
        Ok(Posterior {
            w: weights,
            p,
            bound,
        })
    }

    /// The collapsed bound `F` of the module docs (a lower bound on the log marginal
    /// likelihood), evaluated as `-n/2 log(2πσ²) - β rᵀr/2 - ½ log|B| + β² |L_B⁻¹ L⁻¹ c|²/2
    /// - β ψ0/2 + tr(B - I)/2` with `B = I + β L⁻¹ Ψ2 L⁻ᵀ`.
    pub fn bound(&self) -> Result<f64> {
        Ok(self.posterior()?.bound)
    }

    /// Posterior mean and latent variance at each query (points or distributions):
    /// `m0 + k_qᵀ w` and `k(q, q) - k_qᵀ P k_q` over the inducing points near `q`.
    pub fn predict(&self, queries: &Inputs) -> Result<(Vec<f64>, Vec<f64>)> {
        check_dim("query dimension", self.kernel.dim(), queries.dim())?;
        let post = self.posterior()?;
        let blocks: Vec<(Vec<f64>, Vec<f64>)> = (0..queries.len().div_ceil(QUERY_BLOCK))
            .into_par_iter()
            .map(|blk| {
                let start = blk * QUERY_BLOCK;
                let end = (start + QUERY_BLOCK).min(queries.len());
                self.predict_block(post, queries, start..end)
            })
            .collect();
        let mut means = Vec::with_capacity(queries.len());
        let mut vars = Vec::with_capacity(queries.len());
        for (m, v) in blocks {
            means.extend(m);
            vars.extend(v);
        }
        Ok((means, vars))
    }

    /// Mean and variance of a block of queries: the quadratic form `k_qᵀ P k_q` over each
    /// query's own inducing points, or, when those cover much of the `M` points, as the row
    /// sums of `(K_qm P) ∘ K_qm` with one matrix product (each block's arithmetic is fixed, so
    /// results do not depend on the number of threads).
    fn predict_block(
        &self,
        post: &Posterior,
        queries: &Inputs,
        range: std::ops::Range<usize>,
    ) -> (Vec<f64>, Vec<f64>) {
        let m = self.inducing.nrows();
        let b = range.len();
        let mut local = Local::default();
        let mut windows: Vec<(Vec<usize>, Vec<f64>)> = Vec::with_capacity(b);
        let mut means = Vec::with_capacity(b);
        let mut priors = Vec::with_capacity(b);
        let mut pairs = 0usize;
        for j in range {
            let q = queries.get(j);
            priors.push(self.kernel.expected_diag(q, Diagonal::SameInput));
            if self.local_psi1(q, &mut local) {
                let mean: f64 = local
                    .idx
                    .iter()
                    .zip(&local.psi1)
                    .map(|(&a, v)| post.w[a] * v)
                    .sum();
                means.push(self.mean + mean);
                pairs += local.idx.len() * local.idx.len();
                windows.push((local.idx.clone(), local.psi1.clone()));
            } else {
                means.push(self.mean);
                windows.push((Vec::new(), Vec::new()));
            }
        }
        let p = post.p.as_slice();
        let vars = if 4 * pairs > b * m * m / 2 {
            let mut kq = DMatrix::zeros(b, m);
            for (j, (idx, k)) in windows.iter().enumerate() {
                for (&a, &v) in idx.iter().zip(k) {
                    kq[(j, a)] = v;
                }
            }
            let mut t = DMatrix::zeros(b, m);
            faer::linalg::matmul::matmul(
                view_mut(&mut t),
                Accum::Replace,
                view(&kq),
                view(&post.p),
                1.0,
                faer::Par::Seq,
            );
            (0..b)
                .map(|j| priors[j] - t.row(j).dot(&kq.row(j)))
                .collect()
        } else {
            windows
                .iter()
                .zip(&priors)
                .map(|((idx, k), prior)| {
                    // k_qᵀ P k_q over the near points, by symmetry from the upper triangle:
                    // Σ_b k_b (P_bb k_b + 2 Σ_{a<b} P_ab k_a).
                    let mut quad = 0.0;
                    for (j, (&bi, &kb)) in idx.iter().zip(k).enumerate() {
                        let col = &p[bi * m..(bi + 1) * m];
                        let below: f64 = idx[..j]
                            .iter()
                            .zip(&k[..j])
                            .map(|(&a, &ka)| col[a] * ka)
                            .sum();
                        quad += kb * (col[bi] * kb + 2.0 * below);
                    }
                    prior - quad
                })
                .collect()
        };
        (means, vars)
    }

    /// All log-hyperparameters `θ = (log l_1 … log l_D, log sf, log σ)`.
    pub fn log_params(&self) -> Vec<f64> {
        let mut p = self.kernel.log_params();
        p.push(self.noise_std.ln());
        p
    }

    /// Names of [`SparseGp::log_params`] entries (without the `log`), as for the exact GP.
    pub fn param_names(&self) -> Vec<String> {
        let mut n = self.kernel.param_names();
        n.push("noise_std".into());
        n
    }

    /// The same model (inducing points, jitter, truncation, mean) with new log-hyperparameters,
    /// its sums recomputed from the stored observations (`O(n W²)`). Errors after
    /// [`SparseGp::discard_observations`] if there were observations.
    pub fn with_log_params(&self, log_params: &[f64]) -> Result<SparseGp> {
        let nk = self.kernel.log_params().len();
        check_dim("hyperparameters", nk + 1, log_params.len())?;
        for (i, &v) in log_params.iter().enumerate() {
            check_finite("log hyperparameter", Some(i), v)?;
        }
        let kernel = self.kernel.with_log_params(&log_params[..nk])?;
        self.rebuilt(kernel, log_params[nk].exp(), self.mean)
    }

    /// The same model with another prior mean, its sums recomputed from the stored
    /// observations.
    pub fn with_mean(&self, mean: f64) -> Result<SparseGp> {
        check_finite("prior mean", None, mean)?;
        self.rebuilt(self.kernel.clone(), self.noise_std, mean)
    }

    /// This model's inducing points, jitter, truncation and input model with another kernel,
    /// noise and mean, its sums recomputed from the stored observations.
    fn rebuilt(&self, kernel: SquaredExponential, noise_std: f64, mean: f64) -> Result<SparseGp> {
        let mut out = SparseGp::build(
            kernel,
            noise_std,
            mean,
            self.inducing.clone(),
            self.grid.clone(),
            self.jitter,
            self.truncation,
        )?;
        out.input_model = self.input_model;
        self.refill(&mut out)?;
        Ok(out)
    }

    fn refill(&self, out: &mut SparseGp) -> Result<()> {
        match &self.data {
            Some((inputs, targets)) => out.add_all(inputs, targets),
            None if self.stats.n == 0 => {
                out.data = None;
                Ok(())
            }
            None => Err(Error::Invalid {
                what: "changing the sparse GP's hyperparameters".into(),
                reason: "its observations were discarded".into(),
            }),
        }
    }

    /// The bound `F` and its gradient with respect to [`SparseGp::log_params`] (docs/method.md
    /// §10): with `a = A⁻¹ c`, `G2 = ∂F/∂Ψ2 = β/2 (P - β² a aᵀ)`, `∂F/∂c = β² a` and
    /// `GK = ∂F/∂K = ½ P - β²/2 a aᵀ - β/2 K⁻¹ Ψ2 K⁻¹`, each kernel hyperparameter's derivative
    /// is `GK : ∂K/∂θ + Σ_i [r_i β² aᵀ ∂Ψ1_i/∂θ + G2 : ∂Ψ2_i/∂θ] - β/2 ∂ψ0/∂θ` (one pass over
    /// the stored observations), and the noise's comes from `∂F/∂β` in closed form.
    pub fn bound_with_gradient(&self) -> Result<(f64, Vec<f64>)> {
        let Some((inputs, targets)) = &self.data else {
            return Err(Error::Invalid {
                what: "the sparse GP's bound gradient".into(),
                reason: "its observations were discarded".into(),
            });
        };
        let post = self.posterior()?;
        let m = self.inducing.nrows();
        let d = self.kernel.dim();
        let sf2 = self.kernel.variance();
        let s2 = self.noise_var();
        let kinv = self.kmm.inverse();
        let a = &post.w;
        let phi = self.with_psi2(symmetric);
        // K⁻¹ Φ K⁻¹.
        let mut t = DMatrix::zeros(m, m);
        let mut kpk = DMatrix::zeros(m, m);
        let par = par_for(m);
        faer::linalg::matmul::matmul(
            view_mut(&mut t),
            Accum::Replace,
            view(&kinv),
            view(&phi),
            1.0,
            par,
        );
        faer::linalg::matmul::matmul(
            view_mut(&mut kpk),
            Accum::Replace,
            view(&t),
            view(&kinv),
            1.0,
            par,
        );
        drop(t);
        let g2 = DMatrix::from_fn(m, m, |r, c| 0.5 * (post.p[(r, c)] - a[r] * a[c]));
        let gk = DMatrix::from_fn(m, m, |r, c| {
            0.5 * post.p[(r, c)] - 0.5 * a[r] * a[c] - 0.5 * kpk[(r, c)]
        });
        drop(kpk);
        let np = d + 2;
        let mut grad = vec![0.0; np];
        // K_mm: ∂K_ab/∂log l_q = k(z_a, z_b) (z_aq - z_bq)² / l_q²; ∂K/∂log sf = 2K.
        let ls = self.kernel.lengthscales();
        let jitter = self.jitter * sf2 + self.kmm.jitter();
        for c in 0..m {
            let zc = &self.z[c * d..(c + 1) * d];
            for r in 0..m {
                let zr = &self.z[r * d..(r + 1) * d];
                let k = self.kernel.eval(zr, zc);
                let g = gk[(r, c)];
                for q in 0..d {
                    grad[q] += g * k * (zr[q] - zc[q]).powi(2) / (ls[q] * ls[q]);
                }
                grad[d] += g * 2.0 * (k + if r == c { jitter } else { 0.0 });
            }
        }
        let n = self.stats.n as f64;
        let g2_phi = g2.component_mul(&phi).sum();
        let a_c = a.dot(&self.stats.c);
        if self.input_model == InputModel::PsiStatistics {
            // λ = σ² and e = sf² for every observation: the sf and noise terms in closed form
            // (Ψ1 ∝ sf², Ψ2 ∝ sf⁴, e ∝ sf²; ∂F/∂λ summed over i with w = 1/σ²).
            grad[d] += 2.0 * a_c + 4.0 * g2_phi - self.stats.trace;
            let w = 1.0 / s2;
            let dlambda = -0.5 * n * w + 0.5 * w * self.stats.rr + 0.5 * w * self.stats.trace
                - w * g2_phi
                - w * a_c;
            grad[d + 1] = 2.0 * s2 * dlambda;
        }
        // The per-observation terms, in fixed blocks.
        let blocks: Vec<Result<Vec<f64>>> = (0..inputs.len().div_ceil(GRADIENT_BLOCK))
            .into_par_iter()
            .map(|blk| {
                let mut acc = vec![0.0; np];
                let mut local = Local::default();
                let start = blk * GRADIENT_BLOCK;
                let end = (start + GRADIENT_BLOCK).min(inputs.len());
                // Expected kernel: G2 Ψ1_i for the whole block as one product (Ψ1 of the block
                // dense, b × M), instead of a gather over each observation's near points.
                let g_block = (self.input_model == InputModel::ExpectedKernel).then(|| {
                    let mut psi = DMatrix::zeros(end - start, m);
                    for i in start..end {
                        if self.local_psi1(inputs.get(i), &mut local) {
                            for (&ia, &v) in local.idx.iter().zip(&local.psi1) {
                                psi[(i - start, ia)] = v;
                            }
                        }
                    }
                    let mut out = DMatrix::zeros(end - start, m);
                    faer::linalg::matmul::matmul(
                        view_mut(&mut out),
                        Accum::Replace,
                        view(&psi),
                        view(&g2),
                        1.0,
                        faer::Par::Seq,
                    );
                    out
                });
                for i in start..end {
                    let x = inputs.get(i);
                    let r = targets[i] - self.mean;
                    let g_row = g_block.as_ref().map(|g| (g, i - start));
                    self.observation_terms(x, r, a, &g2, g_row, &mut local, &mut acc)?;
                }
                Ok(acc)
            })
            .collect();
        for blk in blocks {
            for (g, v) in grad.iter_mut().zip(blk?) {
                *g += v;
            }
        }
        if grad.iter().any(|g| !g.is_finite()) {
            return Err(Error::Numerical {
                what: "the sparse GP's bound gradient".into(),
            });
        }
        Ok((post.bound, grad))
    }

    /// Adds one observation's terms of the gradient to `acc` (docs/method.md §10): with
    /// `w = 1/λ`, `r = y - m0`, `T` its term of `Φ/w`,
    /// `∂F/∂θ ∋ w r aᵀ ∂Ψ1/∂θ + w G2 : ∂T/∂θ - ½ w ∂e/∂θ + ∂F/∂λ ∂λ/∂θ`,
    /// `∂F/∂λ = -½ w + ½ w² (r² + e) - w² G2 : T - w² r aᵀ Ψ1`. Lengthscale factors:
    /// `∂ log Ψ1_a/∂log l_q = 1 - Λ_qq (C⁻¹)_qq + Λ_qq ((C⁻¹ d_a)_q)²` with `C = Λ + S`,
    /// `d_a = u - z_a`; Ψ-statistics `∂ log T_ab/∂log l_q = ½ δ_q²/Λ_qq + 1 -
    /// ½ Λ_qq (C₂⁻¹)_qq + ½ Λ_qq ((C₂⁻¹ e)_q)²` with `C₂ = Λ/2 + S`, `δ = z_a - z_b`,
    /// `e = u - (z_a + z_b)/2`; expected kernel `T = Ψ1 Ψ1ᵀ`, `G2 : ∂T = 2 (G2 Ψ1)ᵀ ∂Ψ1`, and
    /// `∂ log e/∂log l_q = 1 - Λ_qq ((Λ + 2S)⁻¹)_qq`. (The Ψ-statistics model's sf and noise
    /// terms are summed in closed form by the caller.)
    #[allow(clippy::too_many_arguments)]
    fn observation_terms(
        &self,
        x: InputRef<'_>,
        r: f64,
        a: &DVector<f64>,
        g2: &DMatrix<f64>,
        g_row: Option<(&DMatrix<f64>, usize)>,
        local: &mut Local,
        acc: &mut [f64],
    ) -> Result<()> {
        let d = self.kernel.dim();
        let (lambda, e) = self.observation_variances(x)?;
        let w = 1.0 / lambda;
        let lam = ls_squared(&self.kernel);
        let near = self.local_psi1(x, local);
        // ∂ log Ψ1_a/∂log l_q per point and q, and aᵀΨ1.
        let mut dpsi = vec![0.0; local.idx.len() * d];
        let mut a_psi = 0.0;
        if near {
            let c1 = Psi2Input::inverse_of(&lam, 1.0, x, d)?;
            let mut cd = vec![0.0; d];
            for (k, (&ia, &v)) in local.idx.iter().zip(&local.psi1).enumerate() {
                let za = &self.z[ia * d..(ia + 1) * d];
                mat_vec(&c1, d, |q| x.mean[q] - za[q], &mut cd);
                a_psi += a[ia] * v;
                for q in 0..d {
                    let f = 1.0 - lam[q] * c1[q * d + q] + lam[q] * cd[q] * cd[q];
                    dpsi[k * d + q] = v * f;
                    acc[q] += w * r * a[ia] * v * f;
                }
            }
        }
        match self.input_model {
            InputModel::PsiStatistics => {
                if !near {
                    return Ok(());
                }
                let pre = Psi2Input::new(&self.kernel, x)?;
                let mut dl = vec![0.0; d];
                if let Some(tables) = &self.tables {
                    let term = GridTerm::new(
                        tables,
                        &self.kernel,
                        x,
                        local.ranges.clone(),
                        &pre.inv,
                        pre.scale,
                        true,
                    );
                    term.gradient(tables, g2, &mut dl);
                } else {
                    let mut ev = vec![0.0; d];
                    let mut ce = vec![0.0; d];
                    for (kb, &ib) in local.idx.iter().enumerate() {
                        let zb = &self.z[ib * d..(ib + 1) * d];
                        for &ia in &local.idx[..=kb] {
                            let za = &self.z[ia * d..(ia + 1) * d];
                            let t = pre.term(x.mean, za, zb, &mut ev);
                            let weight = if ia == ib { 1.0 } else { 2.0 } * g2[(ia, ib)] * t;
                            mat_vec(&pre.inv, d, |q| ev[q], &mut ce);
                            for q in 0..d {
                                let delta = za[q] - zb[q];
                                dl[q] += weight
                                    * (0.5 * delta * delta / lam[q] + 1.0
                                        - 0.5 * lam[q] * pre.inv[q * d + q]
                                        + 0.5 * lam[q] * ce[q] * ce[q]);
                            }
                        }
                    }
                }
                for q in 0..d {
                    acc[q] += w * dl[q];
                }
            }
            InputModel::ExpectedKernel => {
                // g = G2 Ψ1 over the near points, G2 : T = Ψ1ᵀ g.
                let (block, row) = g_row.ok_or_else(|| Error::Numerical {
                    what: "internal: the expected-kernel gradient needs the block's G2 Ψ1".into(),
                })?;
                let g: Vec<f64> = local.idx.iter().map(|&ib| block[(row, ib)]).collect();
                let g2_t: f64 = g.iter().zip(&local.psi1).map(|(a, b)| a * b).sum();
                let dlambda =
                    -0.5 * w + 0.5 * w * w * (r * r + e) - w * w * g2_t - w * w * r * a_psi;
                // ∂e/∂log l_q = e (1 - Λ_qq ((Λ + 2S)⁻¹)_qq); ∂λ/∂log l_q = -∂e/∂log l_q.
                let c2 = Psi2Input::inverse_of(&lam, 0.5, x, d)?; // (Λ/2 + S)⁻¹ = 2 (Λ + 2S)⁻¹
                let sf2 = self.kernel.variance();
                let shrink = e < sf2; // λ = σ² + sf² - e (clamped at e ≤ sf²)
                for q in 0..d {
                    let de = e * (1.0 - 0.5 * lam[q] * c2[q * d + q]);
                    let dt: f64 = (0..local.idx.len()).map(|k| g[k] * dpsi[k * d + q]).sum();
                    acc[q] += w * 2.0 * dt - 0.5 * w * de - if shrink { dlambda * de } else { 0.0 };
                }
                // log sf: Ψ1 ∝ sf², T ∝ sf⁴, e ∝ sf², λ - σ² = sf² - e ∝ sf².
                acc[d] += 2.0 * w * r * a_psi + 4.0 * w * g2_t - w * e
                    + if shrink {
                        dlambda * 2.0 * (sf2 - e)
                    } else {
                        0.0
                    };
                acc[d + 1] += dlambda * 2.0 * self.noise_var();
            }
        }
        Ok(())
    }

    /// Learns the hyperparameters by maximising the bound with the exact GP's learners and
    /// options ([`LearnOptions`], bounds and mask in the order of [`SparseGp::param_names`]),
    /// from the current values plus the options' random restarts, with the inducing points,
    /// mean, jitter and truncation held. Returns the model refitted with the best values.
    pub fn learn(&self, options: &LearnOptions) -> Result<(SparseGp, LearnReport)> {
        if self.is_empty() {
            return Err(Error::Empty {
                what: "observations to learn from".into(),
            });
        }
        if self.data.is_none() {
            return Err(Error::Invalid {
                what: "learning the sparse GP's hyperparameters".into(),
                reason: "its observations were discarded".into(),
            });
        }
        let theta0 = self.log_params();
        let objective = |theta: &[f64], grad: Option<&mut [f64]>| -> f64 {
            let Ok(model) = self.with_log_params(theta) else {
                return f64::INFINITY;
            };
            match grad {
                Some(g) => match model.bound_with_gradient() {
                    Ok((v, dg)) => {
                        for (gi, di) in g.iter_mut().zip(dg) {
                            *gi = -di;
                        }
                        -v
                    }
                    Err(_) => f64::INFINITY,
                },
                None => model.bound().map_or(f64::INFINITY, |v| -v),
            }
        };
        let best = maximise(&theta0, options, objective)?;
        let model = self.with_log_params(&best.theta)?;
        let report = LearnReport {
            log_marginal_likelihood: model.bound()?,
            params: best.theta.iter().map(|v| v.exp()).collect(),
            names: self.param_names(),
            evaluations: best.evaluations,
            converged: best.converged,
            successful_starts: best.successful_starts,
        };
        Ok((model, report))
    }
}

impl Hyperparameters for SparseGp {
    fn log_params(&self) -> Vec<f64> {
        SparseGp::log_params(self)
    }

    fn param_names(&self) -> Vec<String> {
        SparseGp::param_names(self)
    }
}

/// `out = M v` for a `d × d` row-major (symmetric) `M` and `v_q = v(q)`.
fn mat_vec(mat: &[f64], d: usize, v: impl Fn(usize) -> f64, out: &mut [f64]) {
    for (p, o) in out.iter_mut().enumerate() {
        *o = (0..d).map(|q| mat[p * d + q] * v(q)).sum();
    }
}

/// One input's precomputed part of its `Ψ2` terms: `C₂⁻¹ = (Λ/2 + S)⁻¹` and the scale
/// `sf⁴ |Λ/2|^½ |Λ/2 + S|^-½`.
struct Psi2Input {
    inv: Vec<f64>,
    scale: f64,
    inv_lambda: Vec<f64>,
}

impl Psi2Input {
    fn new(kernel: &SquaredExponential, x: InputRef<'_>) -> Result<Self> {
        let d = kernel.dim();
        let lam: Vec<f64> = kernel.lengthscales().iter().map(|l| l * l).collect();
        let c2 = DMatrix::from_fn(d, d, |r, c| {
            x.cov.entry(r, c, d) + if r == c { 0.5 * lam[r] } else { 0.0 }
        });
        let chol = c2.cholesky().ok_or_else(|| Error::Numerical {
            what: "Λ/2 + S of a Ψ2 term".into(),
        })?;
        let log_det = 2.0 * chol.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
        let log_det_half: f64 = lam.iter().map(|v| (0.5 * v).ln()).sum();
        let inv = chol.inverse();
        Ok(Psi2Input {
            inv: (0..d * d).map(|k| inv[(k / d, k % d)]).collect(),
            scale: kernel.variance().powi(2) * (0.5 * (log_det_half - log_det)).exp(),
            inv_lambda: lam.iter().map(|v| 1.0 / v).collect(),
        })
    }

    /// `(s Λ + S)⁻¹` row-major.
    fn inverse_of(lam: &[f64], s: f64, x: InputRef<'_>, d: usize) -> Result<Vec<f64>> {
        let c = DMatrix::from_fn(d, d, |r, k| {
            x.cov.entry(r, k, d) + if r == k { s * lam[r] } else { 0.0 }
        });
        let inv = c.cholesky().ok_or_else(|| Error::Numerical {
            what: "Λ + S of a Ψ1 term".into(),
        })?;
        let inv = inv.inverse();
        Ok((0..d * d).map(|k| inv[(k / d, k % d)]).collect())
    }

    /// `T_ab`, leaving `e = u - (z_a + z_b)/2` in `e`.
    fn term(&self, u: &[f64], za: &[f64], zb: &[f64], e: &mut [f64]) -> f64 {
        let d = u.len();
        let mut sep = 0.0;
        for q in 0..d {
            let delta = za[q] - zb[q];
            sep += delta * delta * self.inv_lambda[q];
            e[q] = u[q] - 0.5 * (za[q] + zb[q]);
        }
        let mut quad = 0.0;
        for p in 0..d {
            let row = &self.inv[p * d..(p + 1) * d];
            quad += e[p] * row.iter().zip(e.iter()).map(|(m, v)| m * v).sum::<f64>();
        }
        self.scale * (-0.25 * sep - 0.5 * quad).exp()
    }
}

/// The full symmetric matrix of an upper triangle.
fn symmetric(upper: &DMatrix<f64>) -> DMatrix<f64> {
    let m = upper.nrows();
    DMatrix::from_fn(
        m,
        m,
        |r, c| if r <= c { upper[(r, c)] } else { upper[(c, r)] },
    )
}

fn symmetric_average(mut p: DMatrix<f64>) -> DMatrix<f64> {
    let m = p.nrows();
    for c in 1..m {
        for r in 0..c {
            let v = 0.5 * (p[(r, c)] + p[(c, r)]);
            p[(r, c)] = v;
            p[(c, r)] = v;
        }
    }
    p
}

#[cfg(test)]
mod tests;
