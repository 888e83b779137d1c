//! Hyperparameter learning by maximising the log marginal likelihood (docs/method.md §2).
//!
//! The variables are the log-hyperparameters `θ = (log l_1…log l_D, log sf, log sn)`; each may
//! be learnt within bounds or held fixed. Two learners:
//!
//! * [`Learner::Lbfgs`]: projected L-BFGS on the analytic gradient, from the current values and
//!   `restarts` further starts drawn uniformly in the log-bounds from the seed.
//! * [`Learner::Cobyla`]: derivative-free COBYLA (Powell 1994), the paper's choice for the field
//!   experiment, with the same restarts.
//!
//! Input covariances are data and are never learnt. Lengthscale and input noise partly trade
//! off, so bounds and restarts matter.

use std::fmt;
use std::str::FromStr;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};
use crate::gp::{FittedGp, Gp};
use crate::input::Inputs;
use crate::kernel::ExpectedKernelGradient;
use crate::optim::{BoundedOptions, minimize_bounded};

/// Which optimiser maximises the log marginal likelihood.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Learner {
    /// Bounded L-BFGS with the analytic gradient.
    #[default]
    Lbfgs,
    /// COBYLA (derivative free).
    Cobyla,
}

/// Parses `"lbfgs"` (aliases `"l-bfgs"`, `"l-bfgs-b"`) or `"cobyla"`; anything else is
/// [`Error::UnknownName`] listing them.
impl FromStr for Learner {
    type Err = Error;

    fn from_str(name: &str) -> Result<Self> {
        match name {
            "lbfgs" | "l-bfgs" | "l-bfgs-b" => Ok(Learner::Lbfgs),
            "cobyla" => Ok(Learner::Cobyla),
            other => Err(Error::UnknownName {
                what: "learner".into(),
                got: other.into(),
                expected: "lbfgs, cobyla".into(),
            }),
        }
    }
}

/// Writes the canonical name [`FromStr`] accepts: `lbfgs` or `cobyla`.
impl fmt::Display for Learner {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Learner::Lbfgs => "lbfgs",
            Learner::Cobyla => "cobyla",
        })
    }
}

/// What to learn and how. Bounds are in natural units (not logs), one pair per hyperparameter
/// in the order of [`Gp::param_names`].
#[derive(Debug, Clone, PartialEq)]
pub struct LearnOptions {
    /// The optimiser.
    pub learner: Learner,
    /// Further random starts beyond the current hyperparameters.
    pub restarts: usize,
    /// Seed of the random starts.
    pub seed: u64,
    /// Objective evaluations allowed per start.
    pub max_evaluations: usize,
    /// L-BFGS stops when a step lowers the objective by less than
    /// `f_tolerance · max(|f|, 1)` (default `1e-12`; SciPy's L-BFGS-B default, `factr = 1e7`,
    /// is `2.2e-9`). COBYLA keeps its own tolerances.
    pub f_tolerance: f64,
    /// `(lower, upper)` per hyperparameter, natural units, `0 < lower ≤ upper`.
    pub bounds: Vec<(f64, f64)>,
    /// Whether each hyperparameter is learnt (`false`: held at its current value).
    pub learnt: Vec<bool>,
}

impl LearnOptions {
    /// Learns every hyperparameter of `gp` with L-BFGS and 5 restarts (seed 0), bounds
    /// lengthscales and signal std in `[1e-3, 1e3]` and noise std in `[1e-4, 1e2]`.
    pub fn for_gp(gp: &impl Hyperparameters) -> Self {
        let names = gp.param_names();
        let bounds = names
            .iter()
            .map(|n| {
                if n == "noise_std" {
                    (1e-4, 1e2)
                } else {
                    (1e-3, 1e3)
                }
            })
            .collect();
        LearnOptions {
            learner: Learner::Lbfgs,
            restarts: 5,
            seed: 0,
            max_evaluations: 500,
            f_tolerance: 1e-12,
            bounds,
            learnt: vec![true; names.len()],
        }
    }

    /// Sets the learner.
    pub fn with_learner(mut self, learner: Learner) -> Self {
        self.learner = learner;
        self
    }

    /// Sets the number of extra random starts and their seed.
    pub fn with_restarts(mut self, restarts: usize, seed: u64) -> Self {
        self.restarts = restarts;
        self.seed = seed;
        self
    }

    /// Sets [`LearnOptions::f_tolerance`], L-BFGS's relative decrease for convergence.
    pub fn with_f_tolerance(mut self, f_tolerance: f64) -> Self {
        self.f_tolerance = f_tolerance;
        self
    }

    /// Holds the named hyperparameter (`"signal_std"`, `"noise_std"`, `"lengthscale[q]"`, or
    /// `"lengthscale"` for all lengthscales) fixed.
    pub fn fix(mut self, gp: &impl Hyperparameters, name: &str) -> Result<Self> {
        for i in matching(gp, name)? {
            self.learnt[i] = false;
        }
        Ok(self)
    }

    /// Sets the bounds of the named hyperparameter(s) (natural units).
    pub fn bound(
        mut self,
        gp: &impl Hyperparameters,
        name: &str,
        lower: f64,
        upper: f64,
    ) -> Result<Self> {
        for i in matching(gp, name)? {
            self.bounds[i] = (lower, upper);
        }
        Ok(self)
    }

    /// Validates these options for `gp`'s hyperparameters, as [`Gp::learn`] does before it
    /// starts: a bound and a mask entry per hyperparameter, finite `0 < lower ≤ upper`,
    /// `max_evaluations ≥ 1` and a finite `f_tolerance ≥ 0`.
    pub fn check(&self, gp: &impl Hyperparameters) -> Result<()> {
        let current = gp.log_params();
        validate(self, current.len(), &current).map(|_| ())
    }
}

fn matching(gp: &impl Hyperparameters, name: &str) -> Result<Vec<usize>> {
    let names = gp.param_names();
    let idx: Vec<usize> = names
        .iter()
        .enumerate()
        .filter(|(_, n)| {
            n.as_str() == name || (name == "lengthscale" && n.starts_with("lengthscale["))
        })
        .map(|(i, _)| i)
        .collect();
    if idx.is_empty() {
        let mut expected = names.join(", ");
        expected.push_str(", lengthscale");
        return Err(Error::UnknownName {
            what: "hyperparameter".into(),
            got: name.into(),
            expected,
        });
    }
    Ok(idx)
}

/// What learning achieved.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnReport {
    /// The final log marginal likelihood.
    pub log_marginal_likelihood: f64,
    /// The learnt hyperparameters in natural units, in the order of `names`.
    pub params: Vec<f64>,
    /// Hyperparameter names.
    pub names: Vec<String>,
    /// Objective evaluations over all starts.
    pub evaluations: usize,
    /// Whether the best start met its convergence tolerance.
    pub converged: bool,
    /// Number of starts that produced a finite likelihood.
    pub successful_starts: usize,
}

fn validate(options: &LearnOptions, n_params: usize, current: &[f64]) -> Result<Vec<(f64, f64)>> {
    if options.bounds.len() != n_params {
        return Err(Error::DimensionMismatch {
            what: "hyperparameter bounds".into(),
            expected: n_params,
            got: options.bounds.len(),
        });
    }
    if options.learnt.len() != n_params {
        return Err(Error::DimensionMismatch {
            what: "learnt mask".into(),
            expected: n_params,
            got: options.learnt.len(),
        });
    }
    let mut log_bounds = Vec::with_capacity(n_params);
    for (i, &(lo, hi)) in options.bounds.iter().enumerate() {
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
            return Err(Error::Invalid {
                what: format!("bounds of hyperparameter {i}"),
                reason: format!("need finite 0 < lower ≤ upper, got ({lo}, {hi})"),
            });
        }
        if options.learnt[i] {
            log_bounds.push((lo.ln(), hi.ln()));
        } else {
            log_bounds.push((current[i], current[i]));
        }
    }
    if options.max_evaluations == 0 {
        return Err(Error::Invalid {
            what: "max_evaluations".into(),
            reason: "must be ≥ 1".into(),
        });
    }
    if !(options.f_tolerance >= 0.0 && options.f_tolerance.is_finite()) {
        return Err(Error::Invalid {
            what: "f_tolerance".into(),
            reason: format!("must be finite and ≥ 0, got {}", options.f_tolerance),
        });
    }
    Ok(log_bounds)
}

/// A model whose log-hyperparameters can be learnt: the exact GP ([`Gp`]) and the sparse one
/// ([`crate::sparse::SparseGp`]). [`LearnOptions`] names and bounds them through this.
pub trait Hyperparameters {
    /// The log-hyperparameters `θ`.
    fn log_params(&self) -> Vec<f64>;

    /// One name per entry of `θ`.
    fn param_names(&self) -> Vec<String>;
}

impl<K: ExpectedKernelGradient> Hyperparameters for Gp<K> {
    fn log_params(&self) -> Vec<f64> {
        Gp::log_params(self)
    }

    fn param_names(&self) -> Vec<String> {
        Gp::param_names(self)
    }
}

/// The best start of [`maximise`].
pub(crate) struct Maximum {
    /// All log-hyperparameters (fixed ones at their current values).
    pub(crate) theta: Vec<f64>,
    pub(crate) evaluations: usize,
    pub(crate) converged: bool,
    pub(crate) successful_starts: usize,
}

/// Minimises `objective(θ, gradient)` (a negative log likelihood or bound over all
/// log-hyperparameters; `+∞` where the model cannot be built) over the free entries of `θ`
/// within the options' bounds, from `theta0` and the options' random restarts. `Ok(None)` from
/// the caller's view is an error here: no start gave a finite value.
pub(crate) fn maximise(
    theta0: &[f64],
    options: &LearnOptions,
    objective: impl Fn(&[f64], Option<&mut [f64]>) -> f64,
) -> Result<Maximum> {
    let np = theta0.len();
    let log_bounds = validate(options, np, theta0)?;
    let free: Vec<usize> = (0..np).filter(|&i| options.learnt[i]).collect();
    if free.is_empty() {
        return Ok(Maximum {
            theta: theta0.to_vec(),
            evaluations: 1,
            converged: true,
            successful_starts: 1,
        });
    }
    let free_bounds: Vec<(f64, f64)> = free.iter().map(|&i| log_bounds[i]).collect();
    let full = |x: &[f64]| {
        let mut theta = theta0.to_vec();
        for (k, &i) in free.iter().enumerate() {
            theta[i] = x[k];
        }
        theta
    };
    let on_free = |x: &[f64], grad: Option<&mut [f64]>| -> f64 {
        let theta = full(x);
        match grad {
            Some(g) => {
                let mut all = vec![0.0; np];
                let v = objective(&theta, Some(&mut all));
                for (k, &i) in free.iter().enumerate() {
                    g[k] = all[i];
                }
                v
            }
            None => objective(&theta, None),
        }
    };
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let mut starts = vec![
        free.iter()
            .map(|&i| theta0[i].clamp(log_bounds[i].0, log_bounds[i].1))
            .collect::<Vec<_>>(),
    ];
    for _ in 0..options.restarts {
        starts.push(
            free_bounds
                .iter()
                .map(|&(lo, hi)| lo + (hi - lo) * rng.random::<f64>())
                .collect(),
        );
    }
    let mut best: Option<(Vec<f64>, f64, bool)> = None;
    let mut evaluations = 0;
    let mut successful = 0;
    for x0 in &starts {
        let outcome = match options.learner {
            Learner::Lbfgs => {
                let opts = BoundedOptions {
                    max_evaluations: options.max_evaluations,
                    f_tolerance: options.f_tolerance,
                    ..BoundedOptions::default()
                };
                minimize_bounded(|x, g| on_free(x, Some(g)), x0, &free_bounds, &opts)
                    .map(|r| (r.x, r.value, r.converged, r.evaluations))
            }
            Learner::Cobyla => run_cobyla(
                &|x: &[f64]| on_free(x, None),
                x0,
                &free_bounds,
                options.max_evaluations,
            ),
        };
        let Some((x, value, converged, evals)) = outcome else {
            evaluations += 1;
            continue;
        };
        evaluations += evals;
        if value.is_finite() {
            successful += 1;
            if best.as_ref().is_none_or(|b| value < b.1) {
                best = Some((x, value, converged));
            }
        }
    }
    let Some((x, _, converged)) = best else {
        return Err(Error::Numerical {
            what: "hyperparameter learning: no start gave a finite likelihood".into(),
        });
    };
    Ok(Maximum {
        theta: full(&x),
        evaluations,
        converged,
        successful_starts: successful,
    })
}

impl<K: ExpectedKernelGradient> Gp<K> {
    /// Learns the hyperparameters on `(inputs, targets)` by maximising the log marginal
    /// likelihood, and returns the posterior fitted with them plus a report.
    pub fn learn(
        &self,
        inputs: &Inputs,
        targets: &[f64],
        options: &LearnOptions,
    ) -> Result<(FittedGp<K>, LearnReport)> {
        // Fitting once validates the data and gives the baseline.
        let baseline = self.fit(inputs, targets)?;
        let theta0 = self.log_params();
        let names = self.param_names();
        validate(options, theta0.len(), &theta0)?;
        if !options.learnt.iter().any(|&l| l) {
            let report = LearnReport {
                log_marginal_likelihood: baseline.log_marginal_likelihood(),
                params: theta0.iter().map(|v| v.exp()).collect(),
                names,
                evaluations: 1,
                converged: true,
                successful_starts: 1,
            };
            return Ok((baseline, report));
        }
        // Negative LML (and gradient) at log-parameters; +∞ where the fit fails.
        let objective = |theta: &[f64], grad: Option<&mut [f64]>| -> f64 {
            let Ok(gp) = self.with_log_params(theta) else {
                return f64::INFINITY;
            };
            let Ok(fitted) = gp.fit(inputs, targets) else {
                return f64::INFINITY;
            };
            match grad {
                Some(g) => {
                    let ll = fitted.log_marginal_likelihood_with_gradient();
                    for (gi, v) in g.iter_mut().zip(&ll.gradient) {
                        *gi = -v;
                    }
                    -ll.value
                }
                None => -fitted.log_marginal_likelihood(),
            }
        };
        let best = maximise(&theta0, options, objective)?;
        let gp = self.with_log_params(&best.theta)?;
        let fitted = gp.fit(inputs, targets)?;
        let report = LearnReport {
            log_marginal_likelihood: fitted.log_marginal_likelihood(),
            params: best.theta.iter().map(|v| v.exp()).collect(),
            names,
            evaluations: best.evaluations,
            converged: best.converged,
            successful_starts: best.successful_starts,
        };
        Ok((fitted, report))
    }
}

/// One COBYLA run; returns `(x, value, converged, evaluations)`.
fn run_cobyla(
    f: &dyn Fn(&[f64]) -> f64,
    x0: &[f64],
    bounds: &[(f64, f64)],
    max_evaluations: usize,
) -> Option<(Vec<f64>, f64, bool, usize)> {
    let count = std::cell::Cell::new(0usize);
    // COBYLA needs finite values; a failed fit gets a large finite penalty instead of ∞.
    let g = |x: &[f64], _: &mut ()| {
        count.set(count.get() + 1);
        let v = f(x);
        if v.is_finite() { v } else { 1e300 }
    };
    if !f(x0).is_finite() {
        return None;
    }
    let no_constraints: Vec<&dyn cobyla::Func<()>> = Vec::new();
    let tols = cobyla::StopTols {
        ftol_rel: 1e-10,
        xtol_rel: 1e-8,
        ..cobyla::StopTols::default()
    };
    let (converged, x, value) = match cobyla::minimize(
        g,
        x0,
        bounds,
        &no_constraints,
        (),
        max_evaluations,
        cobyla::RhoBeg::All(0.5),
        Some(tols),
    ) {
        Ok((status, x, v)) => (
            !matches!(status, cobyla::SuccessStatus::MaxEvalReached),
            x,
            v,
        ),
        Err((_, x, v)) => (false, x, v),
    };
    let value = if value >= 1e300 { f64::INFINITY } else { value };
    Some((x, value, converged, count.get() + 1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gp::GpParams;
    use crate::input::GaussianInput;
    use crate::kernel::{Kernel, SquaredExponential};
    use nalgebra::{DMatrix, DVector};
    use rand_distr::{Distribution, StandardNormal};

    /// 150 noisy draws from a GP with lengthscale 0.2, signal std 1, noise std 0.1.
    fn gp_sample(seed: u64) -> (Inputs, Vec<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = 150;
        let pts = DMatrix::from_fn(n, 2, |_, _| rng.random::<f64>());
        let truth = SquaredExponential::isotropic(2, 0.2, 1.0).unwrap();
        let k = DMatrix::from_fn(n, n, |i, j| {
            let a: Vec<f64> = pts.row(i).iter().copied().collect();
            let b: Vec<f64> = pts.row(j).iter().copied().collect();
            truth.eval(&a, &b) + if i == j { 1e-8 } else { 0.0 }
        });
        let l = k.cholesky().unwrap().l();
        let e = DVector::from_fn(n, |_, _| StandardNormal.sample(&mut rng));
        let f = l * e;
        let z: Vec<f64> = (0..n)
            .map(|i| {
                let e: f64 = StandardNormal.sample(&mut rng);
                f[i] + 0.1 * e
            })
            .collect();
        (Inputs::from_points(&pts).unwrap(), z)
    }

    fn start_gp() -> Gp<SquaredExponential> {
        GpParams::new(SquaredExponential::isotropic(2, 0.6, 0.5).unwrap(), 0.5)
            .check()
            .unwrap()
    }

    /// A looser `f_tolerance` stops L-BFGS earlier near the same optimum; a NaN one is refused.
    #[test]
    fn a_looser_f_tolerance_stops_sooner_at_the_same_optimum() {
        let (inputs, z) = gp_sample(4);
        let gp = start_gp();
        let tight = LearnOptions::for_gp(&gp).with_restarts(0, 0);
        let loose = tight.clone().with_f_tolerance(1e-6);
        let (_, t) = gp.learn(&inputs, &z, &tight).unwrap();
        let (_, l) = gp.learn(&inputs, &z, &loose).unwrap();
        assert!(t.converged && l.converged, "{t:?} {l:?}");
        assert!(l.evaluations < t.evaluations, "{l:?} vs {t:?}");
        let gap = t.log_marginal_likelihood - l.log_marginal_likelihood;
        assert!((0.0..1e-2).contains(&gap), "{gap}");
        let bad = tight.with_f_tolerance(f64::NAN);
        match gp.learn(&inputs, &z, &bad) {
            Err(Error::Invalid { what, .. }) => assert_eq!(what, "f_tolerance"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn both_learners_raise_the_likelihood_and_recover_the_generating_lengthscale() {
        let (inputs, z) = gp_sample(3);
        let gp = start_gp();
        let before = gp.fit(&inputs, &z).unwrap().log_marginal_likelihood();
        let opts = LearnOptions::for_gp(&gp).with_restarts(2, 1);
        let (_, lb) = gp.learn(&inputs, &z, &opts).unwrap();
        let (_, cb) = gp
            .learn(&inputs, &z, &opts.clone().with_learner(Learner::Cobyla))
            .unwrap();
        for r in [&lb, &cb] {
            assert!(
                r.log_marginal_likelihood > before + 10.0,
                "{r:?} vs {before}"
            );
            // 150 points pin the lengthscale to within a factor ~1.5 of the truth (0.2)
            assert!(r.params[0] > 0.13 && r.params[0] < 0.3, "{r:?}");
            assert!(r.params[3] > 0.05 && r.params[3] < 0.2, "{r:?}");
        }
        assert!(lb.converged, "{lb:?}");
        // the two optimisers find the same optimum
        assert!(
            (lb.log_marginal_likelihood - cb.log_marginal_likelihood).abs() < 1e-3,
            "{lb:?} {cb:?}"
        );
    }

    #[test]
    fn fixed_hyperparameters_stay_put_and_bounds_are_respected() {
        let (inputs, z) = gp_sample(4);
        let gp = start_gp();
        let opts = LearnOptions::for_gp(&gp)
            .fix(&gp, "noise_std")
            .unwrap()
            .bound(&gp, "lengthscale", 0.4, 2.0)
            .unwrap()
            .with_restarts(1, 0);
        let (fitted, r) = gp.learn(&inputs, &z, &opts).unwrap();
        assert_eq!(fitted.gp().noise_std(), 0.5);
        assert!(r.params[0] >= 0.4 - 1e-12 && r.params[0] <= 2.0 + 1e-12);
        assert!(
            (r.params[0] - 0.4).abs() < 1e-6,
            "the true 0.2 is below the bound: {r:?}"
        );
        assert!(matches!(
            LearnOptions::for_gp(&gp).fix(&gp, "colour"),
            Err(Error::UnknownName { .. })
        ));
        let bad = LearnOptions::for_gp(&gp)
            .bound(&gp, "signal_std", 2.0, 1.0)
            .unwrap();
        assert!(matches!(
            gp.learn(&inputs, &z, &bad),
            Err(Error::Invalid { .. })
        ));
    }

    #[test]
    fn learning_is_deterministic_for_a_seed() {
        let (inputs, z) = gp_sample(5);
        let mut inputs_u = Inputs::empty(2).unwrap();
        for i in 0..inputs.len() {
            inputs_u
                .push(&GaussianInput::isotropic(inputs.get(i).mean, 0.01).unwrap())
                .unwrap();
        }
        let gp = start_gp();
        let opts = LearnOptions::for_gp(&gp).with_restarts(3, 42);
        let a = gp.learn(&inputs_u, &z, &opts).unwrap().1;
        let b = gp.learn(&inputs_u, &z, &opts).unwrap().1;
        assert_eq!(a, b);
    }
}
