//! A small bounded quasi-Newton minimiser: projected L-BFGS with an Armijo backtracking search
//! along the projected path.
//!
//! Written here because no maintained pure-Rust crate offers box-constrained L-BFGS (argmin's
//! L-BFGS is unconstrained; the `lbfgsb` bindings need Fortran). It serves the hyperparameter
//! learner and the acquisition optimiser, both of which have a handful of variables.
//!
//! Each step: the L-BFGS two-loop direction on the free variables (those not held at a bound by
//! a gradient pointing outward), a backtracking search on `x(t) = P(x + t d)` with the Armijo
//! condition `f(x(t)) ≤ f(x) + c₁ ∇f(x)ᵀ (x(t) - x)`, and a curvature-checked memory update.

/// Stopping rules of the projected L-BFGS minimiser behind each local refinement of the
/// acquisition optimiser ([`AcqOptimOptions::local`](crate::acq_optim::AcqOptimOptions::local)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundedOptions {
    /// Largest number of iterations.
    pub max_iterations: usize,
    /// Largest number of objective evaluations.
    pub max_evaluations: usize,
    /// Converged when every projected-gradient component is below this.
    pub gradient_tolerance: f64,
    /// Converged when a step lowers `f` by less than `f_tolerance · max(|f|, 1)`.
    pub f_tolerance: f64,
    /// Number of correction pairs kept.
    pub memory: usize,
}

impl Default for BoundedOptions {
    fn default() -> Self {
        BoundedOptions {
            max_iterations: 200,
            max_evaluations: 1000,
            gradient_tolerance: 1e-6,
            f_tolerance: 1e-12,
            memory: 8,
        }
    }
}

/// The result of [`minimize_bounded`].
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct BoundedResult {
    /// The best point found (inside the box).
    pub x: Vec<f64>,
    /// `f(x)`.
    pub value: f64,
    /// Iterations taken.
    pub iterations: usize,
    /// Objective evaluations made.
    pub evaluations: usize,
    /// Whether a tolerance was met (rather than an evaluation or iteration limit).
    pub converged: bool,
}

fn project(x: &mut [f64], bounds: &[(f64, f64)]) {
    for (v, &(lo, hi)) in x.iter_mut().zip(bounds) {
        *v = v.clamp(lo, hi);
    }
}

/// Whether variable `i` is held at a bound by a gradient pointing out of the box.
fn at_bound(x: f64, g: f64, (lo, hi): (f64, f64)) -> bool {
    (x <= lo && g > 0.0) || (x >= hi && g < 0.0)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Minimises `f` over the box `bounds` from `x0` (projected into the box first). `f` returns the
/// value and writes the gradient into its second argument; a non-finite value marks a point the
/// search must step back from. Returns `None` if `f(x0)` is not finite.
pub(crate) fn minimize_bounded<F>(
    mut f: F,
    x0: &[f64],
    bounds: &[(f64, f64)],
    options: &BoundedOptions,
) -> Option<BoundedResult>
where
    F: FnMut(&[f64], &mut [f64]) -> f64,
{
    let n = x0.len();
    let mut x = x0.to_vec();
    project(&mut x, bounds);
    let mut g = vec![0.0; n];
    let mut fx = f(&x, &mut g);
    let mut evaluations = 1;
    if !fx.is_finite() || g.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mut s_mem: Vec<Vec<f64>> = Vec::new();
    let mut y_mem: Vec<Vec<f64>> = Vec::new();
    let mut converged = false;
    let mut iterations = 0;
    let mut x_new = vec![0.0; n];
    let mut g_new = vec![0.0; n];
    while iterations < options.max_iterations && evaluations < options.max_evaluations {
        let free: Vec<bool> = (0..n).map(|i| !at_bound(x[i], g[i], bounds[i])).collect();
        let pg_max = (0..n)
            .filter(|&i| free[i])
            .map(|i| g[i].abs())
            .fold(0.0, f64::max);
        if pg_max <= options.gradient_tolerance {
            converged = true;
            break;
        }
        iterations += 1;
        // Two-loop recursion on the free variables.
        let mut d: Vec<f64> = (0..n).map(|i| if free[i] { -g[i] } else { 0.0 }).collect();
        let m = s_mem.len();
        let mut alphas = vec![0.0; m];
        for k in (0..m).rev() {
            let rho = 1.0 / dot(&y_mem[k], &s_mem[k]);
            alphas[k] = rho * dot(&s_mem[k], &d);
            for i in 0..n {
                d[i] -= alphas[k] * y_mem[k][i];
            }
        }
        if let (Some(s), Some(y)) = (s_mem.last(), y_mem.last()) {
            let gamma = dot(s, y) / dot(y, y);
            d.iter_mut().for_each(|v| *v *= gamma);
        }
        for k in 0..m {
            let rho = 1.0 / dot(&y_mem[k], &s_mem[k]);
            let beta = rho * dot(&y_mem[k], &d);
            for i in 0..n {
                d[i] += s_mem[k][i] * (alphas[k] - beta);
            }
        }
        for i in 0..n {
            if !free[i] {
                d[i] = 0.0;
            }
        }
        if dot(&d, &g) >= 0.0 {
            // Not a descent direction: forget the curvature and use steepest descent.
            s_mem.clear();
            y_mem.clear();
            d = (0..n).map(|i| if free[i] { -g[i] } else { 0.0 }).collect();
        }
        // First step without curvature information: unit length in the largest coordinate.
        let mut t = if s_mem.is_empty() {
            1.0 / d.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1e-300)
        } else {
            1.0
        };
        t = t.min(1e10);
        let mut accepted = false;
        let mut f_new = fx;
        for _ in 0..40 {
            for i in 0..n {
                x_new[i] = x[i] + t * d[i];
            }
            project(&mut x_new, bounds);
            let step: Vec<f64> = (0..n).map(|i| x_new[i] - x[i]).collect();
            if step.iter().all(|v| *v == 0.0) {
                break;
            }
            f_new = f(&x_new, &mut g_new);
            evaluations += 1;
            if f_new.is_finite()
                && g_new.iter().all(|v| v.is_finite())
                && f_new <= fx + 1e-4 * dot(&g, &step)
            {
                accepted = true;
                break;
            }
            if evaluations >= options.max_evaluations {
                break;
            }
            t *= 0.5;
        }
        if !accepted {
            if s_mem.is_empty() {
                // Even steepest descent cannot make progress: we are at a (numerical) minimum.
                converged = true;
                break;
            }
            s_mem.clear();
            y_mem.clear();
            continue;
        }
        let s: Vec<f64> = (0..n).map(|i| x_new[i] - x[i]).collect();
        let y: Vec<f64> = (0..n).map(|i| g_new[i] - g[i]).collect();
        let decrease = fx - f_new;
        x.copy_from_slice(&x_new);
        g.copy_from_slice(&g_new);
        fx = f_new;
        let sy = dot(&s, &y);
        if sy > 1e-10 * dot(&s, &s).sqrt() * dot(&y, &y).sqrt() {
            s_mem.push(s);
            y_mem.push(y);
            if s_mem.len() > options.memory {
                s_mem.remove(0);
                y_mem.remove(0);
            }
        }
        if decrease <= options.f_tolerance * fx.abs().max(1.0) {
            converged = true;
            break;
        }
    }
    Some(BoundedResult {
        x,
        value: fx,
        iterations,
        evaluations,
        converged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rosenbrock(x: &[f64], g: &mut [f64]) -> f64 {
        let (a, b) = (x[0], x[1]);
        g[0] = -2.0 * (1.0 - a) - 400.0 * a * (b - a * a);
        g[1] = 200.0 * (b - a * a);
        (1.0 - a).powi(2) + 100.0 * (b - a * a).powi(2)
    }

    #[test]
    fn finds_the_rosenbrock_minimum_inside_the_box() {
        let r = minimize_bounded(
            rosenbrock,
            &[-1.2, 1.0],
            &[(-2.0, 2.0), (-2.0, 2.0)],
            &BoundedOptions::default(),
        )
        .unwrap();
        assert!(r.converged);
        assert!(
            (r.x[0] - 1.0).abs() < 1e-4 && (r.x[1] - 1.0).abs() < 1e-4,
            "{r:?}"
        );
    }

    #[test]
    fn stops_on_an_active_bound_with_the_kkt_point() {
        // Unconstrained minimum (1, 1) lies outside; on the box [-2, 0.5]² the minimum of the
        // Rosenbrock function is at a = 0.5, b = 0.25 (b = a² on the valley floor).
        let r = minimize_bounded(
            rosenbrock,
            &[-1.0, -1.0],
            &[(-2.0, 0.5), (-2.0, 0.5)],
            &BoundedOptions::default(),
        )
        .unwrap();
        assert!(
            (r.x[0] - 0.5).abs() < 1e-6 && (r.x[1] - 0.25).abs() < 1e-4,
            "{r:?}"
        );
    }

    #[test]
    fn non_finite_start_is_reported_and_walls_of_infinity_are_avoided() {
        let wall = |x: &[f64], g: &mut [f64]| {
            g[0] = 2.0 * (x[0] - 3.0);
            if x[0] > 1.0 {
                f64::INFINITY
            } else {
                (x[0] - 3.0).powi(2)
            }
        };
        assert!(
            minimize_bounded(wall, &[2.0], &[(-5.0, 5.0)], &BoundedOptions::default()).is_none()
        );
        let r = minimize_bounded(wall, &[0.0], &[(-5.0, 5.0)], &BoundedOptions::default()).unwrap();
        assert!(
            r.value.is_finite() && r.x[0] <= 1.0 && r.x[0] > 0.9,
            "{r:?}"
        );
    }
}
