//! The acquisition optimiser: maximises an [`Objective`] over a box (docs/method.md §3).
//!
//! Two stages, deterministic for a seed:
//!
//! 1. **Scan.** A dense candidate set — a Halton sequence with a seeded Cranley–Patterson shift,
//!    or a regular cell-centred grid — plus any caller-supplied candidates (for example the
//!    current estimate, where the DUCB distance term has its kink), all evaluated in one batched
//!    call (for a GP acquisition: one batched [`FittedGp::predict`](crate::FittedGp::predict)).
//! 2. **Refine.** From the best few candidates, kept apart by at least two candidate spacings so
//!    that they sit in different basins, bounded L-BFGS
//!    (the crate's projected L-BFGS) on `-h` with the analytic gradient,
//!    projected onto the box. The best of the refined points and the scanned candidates wins, so
//!    refinement can never make the answer worse than the scan.

use std::fmt;
use std::str::FromStr;

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::acquisition::Objective;
use crate::error::{Error, Result, check_dim, check_finite};
pub use crate::optim::BoundedOptions;
use crate::optim::minimize_bounded;

/// How the scan's candidates are laid out in the box.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CandidateSet {
    /// A Halton low-discrepancy sequence (bases 2, 3, 5, …) shifted by a seeded uniform vector
    /// modulo 1 (Cranley–Patterson rotation).
    #[default]
    Halton,
    /// A regular grid of `⌈m^(1/D)⌉` cell centres per coordinate (so possibly more than `m`
    /// points); the seed is unused.
    Grid,
}

/// Parses `"halton"` or `"grid"`; anything else is [`Error::UnknownName`] listing them.
impl FromStr for CandidateSet {
    type Err = Error;

    fn from_str(name: &str) -> Result<Self> {
        match name {
            "halton" => Ok(CandidateSet::Halton),
            "grid" => Ok(CandidateSet::Grid),
            other => Err(Error::UnknownName {
                what: "candidate set".into(),
                got: other.into(),
                expected: "halton, grid".into(),
            }),
        }
    }
}

/// Writes the name [`FromStr`] accepts: `halton` or `grid`.
impl fmt::Display for CandidateSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            CandidateSet::Halton => "halton",
            CandidateSet::Grid => "grid",
        })
    }
}

/// Settings of [`maximize`].
#[derive(Debug, Clone, PartialEq)]
pub struct AcqOptimOptions {
    /// Number of scanned candidates `m` (≥ 1).
    pub candidates: usize,
    /// Layout of the candidates.
    pub candidate_set: CandidateSet,
    /// Number of local refinements, from the best separated candidates (0: scan only).
    pub starts: usize,
    /// Seed of the candidate shift.
    pub seed: u64,
    /// Stopping rules of each local refinement.
    pub local: BoundedOptions,
}

impl Default for AcqOptimOptions {
    /// 1024 Halton candidates, 4 refinements of at most 60 evaluations each, seed 0.
    fn default() -> Self {
        AcqOptimOptions {
            candidates: 1024,
            candidate_set: CandidateSet::Halton,
            starts: 4,
            seed: 0,
            local: BoundedOptions {
                max_iterations: 50,
                max_evaluations: 60,
                gradient_tolerance: 1e-7,
                f_tolerance: 1e-12,
                memory: 8,
            },
        }
    }
}

/// The result of [`maximize`].
#[derive(Debug, Clone, PartialEq)]
pub struct AcqOptimum {
    /// The maximiser found, inside the box.
    pub x: Vec<f64>,
    /// `h(x)`.
    pub value: f64,
    /// The best value of the scan alone.
    pub scan_value: f64,
    /// Objective evaluations in the refinement stage (the scan counts as one batch).
    pub evaluations: usize,
}

/// Checks a box: one `(lower, upper)` per dimension, finite, `lower ≤ upper`.
pub(crate) fn check_bounds(bounds: &[(f64, f64)], dim: usize) -> Result<()> {
    check_dim("bounds", dim, bounds.len())?;
    for (q, &(lo, hi)) in bounds.iter().enumerate() {
        check_finite("lower bound", Some(q), lo)?;
        check_finite("upper bound", Some(q), hi)?;
        if lo > hi {
            return Err(Error::Invalid {
                what: format!("bounds of coordinate {q}"),
                reason: format!("lower {lo} > upper {hi}"),
            });
        }
    }
    Ok(())
}

const PRIMES: [u32; 32] = [
    2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53, 59, 61, 67, 71, 73, 79, 83, 89, 97,
    101, 103, 107, 109, 113, 127, 131,
];

/// The radical inverse of `i` in base `b`: the digits of `i` mirrored about the radix point.
fn radical_inverse(mut i: u64, b: u32) -> f64 {
    let b = u64::from(b);
    let inv = 1.0 / b as f64;
    let mut f = inv;
    let mut r = 0.0;
    while i > 0 {
        r += f * (i % b) as f64;
        i /= b;
        f *= inv;
    }
    r
}

/// The scan's candidates in `bounds` as rows of a matrix (see [`CandidateSet`]), followed by
/// the `2^D` corners of the box when `D ≤ MAX_CORNER_DIM`. Acquisitions often peak on the
/// boundary (a variance term grows towards the box's far corners), and neither a shifted Halton
/// sequence nor cell centres ever reach a corner, from which projected L-BFGS refinement
/// cannot always walk back.
///
/// Errors on invalid bounds, `count = 0`, or a Halton set in more than 32 dimensions.
pub fn candidates(
    bounds: &[(f64, f64)],
    count: usize,
    set: CandidateSet,
    seed: u64,
) -> Result<DMatrix<f64>> {
    let dim = bounds.len();
    if dim == 0 || count == 0 {
        return Err(Error::Empty {
            what: "candidate set".into(),
        });
    }
    check_bounds(bounds, dim)?;
    let inner = inner_candidates(bounds, count, set, seed)?;
    if dim > MAX_CORNER_DIM {
        return Ok(inner);
    }
    let base = inner.nrows();
    let corners = 1usize << dim;
    let mut all = inner.resize_vertically(base + corners, 0.0);
    for c in 0..corners {
        for q in 0..dim {
            all[(base + c, q)] = if (c >> q) & 1 == 0 {
                bounds[q].0
            } else {
                bounds[q].1
            };
        }
    }
    Ok(all)
}

/// Up to this dimension [`candidates`] adds the box corners (`2^10 = 1024` of them).
pub const MAX_CORNER_DIM: usize = 10;

fn inner_candidates(
    bounds: &[(f64, f64)],
    count: usize,
    set: CandidateSet,
    seed: u64,
) -> Result<DMatrix<f64>> {
    let dim = bounds.len();
    let scale = |q: usize, t: f64| bounds[q].0 + (bounds[q].1 - bounds[q].0) * t;
    match set {
        CandidateSet::Halton => {
            if dim > PRIMES.len() {
                return Err(Error::OutOfRange {
                    what: "dimension of a Halton candidate set".into(),
                    index: None,
                    value: dim as f64,
                    lower: 1.0,
                    upper: PRIMES.len() as f64,
                });
            }
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let shift: Vec<f64> = (0..dim).map(|_| rng.random::<f64>()).collect();
            Ok(DMatrix::from_fn(count, dim, |i, q| {
                let t = radical_inverse(i as u64 + 1, PRIMES[q]) + shift[q];
                scale(q, t - t.floor())
            }))
        }
        CandidateSet::Grid => {
            let per = (count as f64).powf(1.0 / dim as f64).ceil().max(1.0) as usize;
            let per = if per.pow(dim as u32) < count {
                per + 1
            } else {
                per
            };
            let total = per.pow(dim as u32);
            Ok(DMatrix::from_fn(total, dim, |i, q| {
                let digit = (i / per.pow(q as u32)) % per;
                scale(q, (digit as f64 + 0.5) / per as f64)
            }))
        }
    }
}

/// The scan's points: [`candidates`] followed by the rows of `extra`, clipped into the box.
pub fn scan_points(
    bounds: &[(f64, f64)],
    extra: &[Vec<f64>],
    options: &AcqOptimOptions,
) -> Result<DMatrix<f64>> {
    let dim = bounds.len();
    let mut scan = candidates(
        bounds,
        options.candidates,
        options.candidate_set,
        options.seed,
    )?;
    if !extra.is_empty() {
        let base = scan.nrows();
        scan = scan.resize_vertically(base + extra.len(), 0.0);
        for (j, x) in extra.iter().enumerate() {
            check_dim("extra candidate", dim, x.len())?;
            for q in 0..dim {
                check_finite("extra candidate", Some(j), x[q])?;
                scan[(base + j, q)] = x[q].clamp(bounds[q].0, bounds[q].1);
            }
        }
    }
    Ok(scan)
}

/// Maximises `objective` over `bounds`: a batched scan of the candidates (plus the rows of
/// `extra`, clipped into the box), then `options.starts` local L-BFGS refinements from the best
/// separated candidates (see the [module docs](self)).
///
/// Errors if the bounds or options are invalid, or if the scan itself fails (a failed local
/// step only ends that refinement).
pub fn maximize(
    objective: &dyn Objective,
    bounds: &[(f64, f64)],
    extra: &[Vec<f64>],
    options: &AcqOptimOptions,
) -> Result<AcqOptimum> {
    check_bounds(bounds, objective.dim())?;
    let scan = scan_points(bounds, extra, options)?;
    let values = objective.values(&scan)?;
    refine_from_scan(objective, bounds, &scan, &values, None, options)
}

/// The refinement stage of [`maximize`] on an already evaluated scan: `values[j]` is the
/// objective at row `j` of `scan`. When `eligible` is given, only eligible rows may be the scan's
/// answer or a start (at least one must be eligible).
pub fn refine_from_scan(
    objective: &dyn Objective,
    bounds: &[(f64, f64)],
    scan: &DMatrix<f64>,
    values: &[f64],
    eligible: Option<&[bool]>,
    options: &AcqOptimOptions,
) -> Result<AcqOptimum> {
    let dim = objective.dim();
    check_bounds(bounds, dim)?;
    check_dim("scan columns", dim, scan.ncols())?;
    check_dim("scan values", scan.nrows(), values.len())?;
    if let Some(e) = eligible {
        check_dim("eligible mask", scan.nrows(), e.len())?;
    }
    let allowed = |j: usize| eligible.is_none_or(|e| e[j]);
    let mut order: Vec<usize> = (0..values.len()).filter(|&j| allowed(j)).collect();
    // Descending by value, ties by index: deterministic.
    order.sort_by(|&a, &b| values[b].total_cmp(&values[a]).then(a.cmp(&b)));
    let Some(&best) = order.first() else {
        return Err(Error::Empty {
            what: "eligible scan candidates".into(),
        });
    };
    let mut result = AcqOptimum {
        x: scan.row(best).iter().copied().collect(),
        value: values[best],
        scan_value: values[best],
        evaluations: 0,
    };
    // Starts at least two candidate spacings apart, in box-normalised coordinates.
    let spacing = (options.candidates.max(1) as f64).powf(-1.0 / dim as f64);
    let min_sep2 = (2.0 * spacing).powi(2);
    let normalised = |j: usize, q: usize| {
        let w = bounds[q].1 - bounds[q].0;
        if w > 0.0 {
            (scan[(j, q)] - bounds[q].0) / w
        } else {
            0.0
        }
    };
    let mut starts: Vec<usize> = Vec::new();
    for &j in &order {
        if starts.len() >= options.starts {
            break;
        }
        let far = starts.iter().all(|&s| {
            (0..dim)
                .map(|q| (normalised(j, q) - normalised(s, q)).powi(2))
                .sum::<f64>()
                >= min_sep2
        });
        if far {
            starts.push(j);
        }
    }
    // The starts are independent: refined in parallel, then taken in start order, so the
    // result is the sequential one whatever the number of threads.
    let refined: Vec<_> = starts
        .par_iter()
        .map(|&s| {
            let x0: Vec<f64> = scan.row(s).iter().copied().collect();
            minimize_bounded(
                |x, g| match objective.value_and_gradient(x, g) {
                    Ok(v) => {
                        g.iter_mut().for_each(|gq| *gq = -*gq);
                        -v
                    }
                    Err(_) => f64::INFINITY,
                },
                &x0,
                bounds,
                &options.local,
            )
        })
        .collect();
    for refined in refined {
        let Some(r) = refined else {
            result.evaluations += 1;
            continue;
        };
        result.evaluations += r.evaluations;
        if r.value.is_finite() && -r.value > result.value {
            result.value = -r.value;
            result.x =
                r.x.iter()
                    .zip(bounds)
                    .map(|(v, &(lo, hi))| v.clamp(lo, hi))
                    .collect();
        }
    }
    Ok(result)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::acquisition::{Acquisition, Lcb, QueryModel, Variance};
    use crate::gp::{FittedGp, GpParams};
    use crate::input::{Covariance, GaussianInput, Inputs};
    use crate::kernel::SquaredExponential;
    use crate::unscented::SigmaOffsets;

    fn random_posterior(seed: u64, n: usize, uncertain: bool) -> FittedGp<SquaredExponential> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut inputs = Inputs::empty(2).unwrap();
        let mut z = Vec::new();
        for _ in 0..n {
            let u = [rng.random::<f64>(), rng.random::<f64>()];
            let g = if uncertain {
                GaussianInput::isotropic(&u, 0.07 * 0.07).unwrap()
            } else {
                GaussianInput::point(&u).unwrap()
            };
            inputs.push(&g).unwrap();
            z.push(3.0 + 2.0 * (rng.random::<f64>() - 0.5));
        }
        let l = 0.08 + 0.2 * rng.random::<f64>();
        GpParams::new(SquaredExponential::isotropic(2, l, 1.0).unwrap(), 0.1)
            .with_mean(3.0)
            .check()
            .unwrap()
            .fit(&inputs, &z)
            .unwrap()
    }

    fn grid_best(obj: &dyn Objective, per: usize) -> f64 {
        let g = DMatrix::from_fn(per * per, 2, |i, q| {
            let k = if q == 0 { i % per } else { i / per };
            k as f64 / (per - 1) as f64
        });
        obj.values(&g).unwrap().into_iter().fold(f64::MIN, f64::max)
    }

    #[test]
    fn optimum_is_within_1e_3_of_the_best_of_a_256_by_256_grid_on_200_random_posteriors() {
        // 200 posteriors over BO, UIBO and UBO DUCB (κ = 10, γ = 1, random last location) and
        // exploration; the issue asks for ≥ 99% within 1e-3 of a 65 536-point grid's best.
        let bounds = [(0.0, 1.0), (0.0, 1.0)];
        let sx2 = Covariance::from_variances(&[0.01, 0.01], 2, None).unwrap();
        let mut ok = 0;
        let mut worst = 0.0f64;
        for case in 0..200u64 {
            let mut rng = ChaCha8Rng::seed_from_u64(1000 + case);
            let n = 1 + (case as usize % 15);
            let kind = case % 4;
            let post = random_posterior(case, n, kind == 1);
            let from = vec![rng.random::<f64>(), rng.random::<f64>()];
            let query = match kind {
                0 | 3 => QueryModel::Point,
                1 => QueryModel::Distribution(sx2.clone()),
                _ => QueryModel::Unscented(SigmaOffsets::new(&sx2, 2, 1.0).unwrap()),
            };
            let options = AcqOptimOptions {
                seed: case,
                ..AcqOptimOptions::default()
            };
            let (found, best) = if kind == 3 {
                let acq = Acquisition::new(&post, Variance, query).unwrap();
                let r = maximize(&acq, &bounds, &[], &options).unwrap();
                (r.value, grid_best(&acq, 256))
            } else {
                let acq = Acquisition::new(&post, Lcb { kappa: 10.0 }, query)
                    .unwrap()
                    .with_distance(&from, 1.0)
                    .unwrap();
                let r = maximize(&acq, &bounds, std::slice::from_ref(&from), &options).unwrap();
                assert!((acq.value(&r.x).unwrap() - r.value).abs() < 1e-12);
                assert!(r.x.iter().all(|v| (0.0..=1.0).contains(v)));
                (r.value, grid_best(&acq, 256))
            };
            worst = worst.max(best - found);
            if found >= best - 1e-3 {
                ok += 1;
            }
        }
        assert!(ok >= 198, "{ok}/200 within 1e-3; worst shortfall {worst}");
    }

    #[test]
    fn refinement_improves_on_the_scan_and_the_result_is_deterministic_for_a_seed() {
        let mut improved = 0;
        for seed in 1..=10 {
            let post = random_posterior(seed, 10, false);
            let acq = Acquisition::new(&post, Lcb { kappa: 2.0 }, QueryModel::Point).unwrap();
            let bounds = [(0.0, 1.0), (0.0, 1.0)];
            let options = AcqOptimOptions {
                candidates: 64,
                ..AcqOptimOptions::default()
            };
            let a = maximize(&acq, &bounds, &[], &options).unwrap();
            let b = maximize(&acq, &bounds, &[], &options).unwrap();
            assert_eq!(a, b);
            // Never worse than the scan; strictly better whenever the optimum is not a
            // scanned point (a corner).
            assert!(a.value >= a.scan_value, "{} vs {}", a.value, a.scan_value);
            if a.value > a.scan_value {
                improved += 1;
            }
            // the refined optimum is a stationary point or on the boundary
            let mut g = [0.0; 2];
            acq.value_and_gradient(&a.x, &mut g).unwrap();
            for q in 0..2 {
                let inside = a.x[q] > 1e-9 && a.x[q] < 1.0 - 1e-9;
                assert!(!inside || g[q].abs() < 1e-4, "gradient {g:?} at {:?}", a.x);
            }
        }
        assert!(
            improved >= 3,
            "refinement improved on the scan in only {improved} of 10"
        );
    }

    #[test]
    fn candidates_fill_the_box_and_bad_boxes_are_rejected() {
        let bounds = [(-1.0, 1.0), (2.0, 3.0), (0.0, 0.0)];
        for set in [CandidateSet::Halton, CandidateSet::Grid] {
            let c = candidates(&bounds, 100, set, 3).unwrap();
            assert!(c.nrows() >= 100 + 8);
            // The last 2^D rows are the corners, each once.
            let mut corners: Vec<Vec<f64>> = (c.nrows() - 8..c.nrows())
                .map(|i| c.row(i).iter().copied().collect())
                .collect();
            corners.sort_by(|a, b| a.partial_cmp(b).unwrap());
            corners.dedup();
            assert_eq!(corners.len(), 4, "(0, 0) is degenerate: 4 distinct of 8");
            for x in &corners {
                for q in 0..3 {
                    assert!(x[q] == bounds[q].0 || x[q] == bounds[q].1, "{x:?}");
                }
            }
            for i in 0..c.nrows() {
                for q in 0..3 {
                    assert!(c[(i, q)] >= bounds[q].0 && c[(i, q)] <= bounds[q].1);
                }
            }
        }
        assert!(matches!(
            candidates(&[(1.0, 0.0)], 10, CandidateSet::Halton, 0),
            Err(Error::Invalid { .. })
        ));
        assert!(matches!(
            candidates(&[(0.0, f64::NAN)], 10, CandidateSet::Grid, 0),
            Err(Error::NotFinite { .. })
        ));
        assert!(matches!(
            "sobol".parse::<CandidateSet>(),
            Err(Error::UnknownName { .. })
        ));
        for set in [CandidateSet::Halton, CandidateSet::Grid] {
            assert_eq!(set.to_string().parse::<CandidateSet>(), Ok(set));
        }
    }
}
