//! Terrains: the unknown vibration map `f` the robot feels.

use nalgebra::{DMatrix, DVector};
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};
use uibo_core::SquaredExponential;
use uibo_core::kernel::Kernel;

use crate::domain::Domain;
use crate::error::{Error, Result, invalid};

/// A vibration map over the domain. Implement it to bring your own terrain.
pub trait Terrain: Send + Sync {
    /// Input dimension.
    fn dim(&self) -> usize;
    /// The vibration `f(x)` at a true location `x`.
    fn value(&self, x: &[f64]) -> f64;
}

/// The paper's random terrain (§6.1): a finite kernel expansion plus a constant mean,
///
/// `f(x) = m0 + Σ_{i=1..M} α_i k(x, c_i)`, `α = K_cc⁻¹ y`, `y ~ N(0, K_cc + jitter·I)`,
///
/// with `M` centres `c_i` uniform in the domain and `k` the SE kernel with the GP's
/// hyperparameters, so `f(c_i) = m0 + y_i` (up to the jitter) and `f - m0` lies in the RKHS of `k`.
#[derive(Debug, Clone)]
pub struct RkhsTerrain {
    kernel: SquaredExponential,
    centres: Vec<Vec<f64>>,
    weights: Vec<f64>,
    mean: f64,
}

/// Jitter added to `K_cc` when sampling `y` (relative to `sf²`).
pub const RKHS_JITTER: f64 = 1e-8;

impl RkhsTerrain {
    /// Draws a terrain from `rng`.
    pub fn sample<R: Rng + ?Sized>(
        domain: &Domain,
        lengthscale: f64,
        signal_std: f64,
        mean: f64,
        centres: usize,
        rng: &mut R,
    ) -> Result<Self> {
        if centres == 0 {
            return Err(invalid("terrain.centres", 0, "must be ≥ 1"));
        }
        if !mean.is_finite() {
            return Err(invalid("terrain.mean", mean, "must be finite"));
        }
        let kernel =
            SquaredExponential::isotropic(domain.dim(), lengthscale, signal_std).map_err(|e| {
                match e {
                    uibo_core::Error::NotPositive { what, value, .. }
                    | uibo_core::Error::NotFinite { what, value, .. } => {
                        invalid(&format!("terrain.{what}"), value, "must be finite and > 0")
                    }
                    other => Error::Core(other),
                }
            })?;
        let cs: Vec<Vec<f64>> = (0..centres)
            .map(|_| {
                let u: Vec<f64> = (0..domain.dim()).map(|_| rng.random::<f64>()).collect();
                domain.from_unit(&u)
            })
            .collect();
        let m = cs.len();
        let jitter = RKHS_JITTER * kernel.variance();
        let k = DMatrix::from_fn(m, m, |i, j| {
            kernel.eval(&cs[i], &cs[j]) + if i == j { jitter } else { 0.0 }
        });
        let chol =
            k.clone()
                .cholesky()
                .ok_or(Error::Core(uibo_core::Error::NotPositiveDefinite {
                    jitter_tried: jitter,
                }))?;
        let e = DVector::from_fn(m, |_, _| StandardNormal.sample(rng));
        let y = chol.l() * e;
        let alpha = chol.solve(&y);
        Ok(RkhsTerrain {
            kernel,
            centres: cs,
            weights: alpha.as_slice().to_vec(),
            mean,
        })
    }

    /// The centres `c_i`.
    pub fn centres(&self) -> &[Vec<f64>] {
        &self.centres
    }
}

impl Terrain for RkhsTerrain {
    fn dim(&self) -> usize {
        self.kernel.dim()
    }

    fn value(&self, x: &[f64]) -> f64 {
        self.mean
            + self
                .centres
                .iter()
                .zip(&self.weights)
                .map(|(c, w)| w * self.kernel.eval(x, c))
                .sum::<f64>()
    }
}

/// A gridded 2-D map, bilinearly interpolated and clamped at the edges: `values[(r, c)]` is the
/// vibration at `x = x0 + c·dx`, `y = y0 + r·dy`.
#[derive(Debug, Clone, PartialEq)]
pub struct GridTerrain {
    origin: [f64; 2],
    spacing: [f64; 2],
    values: DMatrix<f64>,
}

impl GridTerrain {
    /// A grid of at least 2×2 finite values with positive spacing.
    pub fn new(origin: [f64; 2], spacing: [f64; 2], values: DMatrix<f64>) -> Result<Self> {
        if values.nrows() < 2 || values.ncols() < 2 {
            return Err(Error::InvalidGrid(format!(
                "needs at least 2×2 values, got {}×{}",
                values.nrows(),
                values.ncols()
            )));
        }
        if !(spacing[0] > 0.0 && spacing[1] > 0.0 && spacing.iter().all(|s| s.is_finite())) {
            return Err(Error::InvalidGrid(format!(
                "spacing must be finite and > 0, got {spacing:?}"
            )));
        }
        if !origin.iter().all(|v| v.is_finite()) {
            return Err(Error::InvalidGrid(format!(
                "origin must be finite, got {origin:?}"
            )));
        }
        if let Some((k, v)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            let (r, c) = (k % values.nrows(), k / values.nrows());
            return Err(Error::InvalidGrid(format!(
                "value at row {r}, column {c} is {v}"
            )));
        }
        Ok(GridTerrain {
            origin,
            spacing,
            values,
        })
    }
}

impl Terrain for GridTerrain {
    fn dim(&self) -> usize {
        2
    }

    fn value(&self, x: &[f64]) -> f64 {
        let (rows, cols) = self.values.shape();
        let fc = ((x[0] - self.origin[0]) / self.spacing[0]).clamp(0.0, (cols - 1) as f64);
        let fr = ((x[1] - self.origin[1]) / self.spacing[1]).clamp(0.0, (rows - 1) as f64);
        let (c0, r0) = (
            (fc.floor() as usize).min(cols - 2),
            (fr.floor() as usize).min(rows - 2),
        );
        let (tc, tr) = (fc - c0 as f64, fr - r0 as f64);
        let v = &self.values;
        (1.0 - tr) * ((1.0 - tc) * v[(r0, c0)] + tc * v[(r0, c0 + 1)])
            + tr * ((1.0 - tc) * v[(r0 + 1, c0)] + tc * v[(r0 + 1, c0 + 1)])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn rkhs_terrain_passes_through_its_samples_at_the_centres() {
        let (l, sf, m0, m) = (0.1, 1.0, 3.0, 100);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let t = RkhsTerrain::sample(&Domain::unit_square(), l, sf, m0, m, &mut rng).unwrap();
        // The sample, drawn again from the same stream by the documented recipe: M centres
        // uniform in the unit square, then e ~ N(0, I) and y = L e with L L' = K_cc + jitter·I
        // (K written out here as sf² exp(-|c_i - c_j|² / 2l²), not through the crate's kernel).
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let centres: Vec<[f64; 2]> = (0..m)
            .map(|_| [rng.random::<f64>(), rng.random::<f64>()])
            .collect();
        for (c, got) in centres.iter().zip(t.centres()) {
            assert_eq!(&c[..], &got[..], "the centres are the stream's first draws");
        }
        let jitter = RKHS_JITTER * sf * sf;
        let k = DMatrix::from_fn(m, m, |i, j| {
            let d2 =
                (centres[i][0] - centres[j][0]).powi(2) + (centres[i][1] - centres[j][1]).powi(2);
            sf * sf * (-0.5 * d2 / (l * l)).exp() + if i == j { jitter } else { 0.0 }
        });
        let e = DVector::from_fn(m, |_, _| StandardNormal.sample(&mut rng));
        let y = k.cholesky().unwrap().l() * e;
        // f(c_i) - m0 = (K_cc α)_i = y_i - jitter·α_i exactly, with α = (K_cc + jitter·I)⁻¹ y:
        // the terrain passes through its samples up to the jitter's share.
        let mut worst = 0.0f64;
        for (i, c) in t.centres().iter().enumerate() {
            let f = t.value(c) - m0;
            let want = y[i] - jitter * t.weights[i];
            assert!(
                (f - want).abs() < 1e-6 * (1.0 + y[i].abs()),
                "f(c_{i}) - m0 = {f}, sample {}",
                y[i]
            );
            worst = worst.max((f - y[i]).abs());
        }
        assert!(worst < 1e-3, "off its samples by {worst}");
        // and the samples are N(0, sf²)-sized, not all zero
        let var = y.iter().map(|v| v * v).sum::<f64>() / m as f64;
        assert!(var > 0.3 && var < 3.0, "sample variance {var}");
        let far = t.value(&[1e6, 1e6]);
        assert!((far - m0).abs() < 1e-12, "far from every centre f = m0");
    }

    #[test]
    fn grid_terrain_interpolates_bilinearly_and_clamps() {
        let v = DMatrix::from_row_slice(2, 3, &[0.0, 1.0, 2.0, 10.0, 11.0, 12.0]);
        let g = GridTerrain::new([0.0, 0.0], [1.0, 2.0], v).unwrap();
        assert_eq!(g.value(&[0.5, 0.0]), 0.5);
        assert_eq!(g.value(&[1.0, 1.0]), 6.0);
        assert_eq!(g.value(&[5.0, 9.0]), 12.0);
        assert!(
            GridTerrain::new([0.0, 0.0], [1.0, 1.0], DMatrix::from_element(1, 3, 0.0)).is_err()
        );
        assert!(
            GridTerrain::new(
                [0.0, 0.0],
                [1.0, 1.0],
                DMatrix::from_element(2, 2, f64::NAN)
            )
            .is_err()
        );
    }
}
