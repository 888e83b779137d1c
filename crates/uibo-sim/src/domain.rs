//! The search domain: an axis-aligned box.

use crate::error::{Result, invalid};

/// An axis-aligned box `[lower, upper]` in `D ≥ 1` dimensions.
#[derive(Debug, Clone, PartialEq)]
pub struct Domain {
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl Domain {
    /// A box; every bound finite and `lower[q] < upper[q]`.
    pub fn new(lower: &[f64], upper: &[f64]) -> Result<Self> {
        if lower.is_empty() {
            return Err(invalid(
                "domain.lower",
                "[]",
                "needs at least one dimension",
            ));
        }
        if lower.len() != upper.len() {
            return Err(invalid(
                "domain.upper",
                format!("{upper:?}"),
                &format!(
                    "has {} entries but domain.lower has {}",
                    upper.len(),
                    lower.len()
                ),
            ));
        }
        for q in 0..lower.len() {
            if !lower[q].is_finite() || !upper[q].is_finite() {
                return Err(invalid(
                    &format!("domain[{q}]"),
                    format!("[{}, {}]", lower[q], upper[q]),
                    "bounds must be finite",
                ));
            }
            if lower[q] >= upper[q] {
                return Err(invalid(
                    &format!("domain[{q}]"),
                    format!("[{}, {}]", lower[q], upper[q]),
                    "lower must be < upper (an empty or degenerate domain)",
                ));
            }
        }
        Ok(Domain {
            lower: lower.to_vec(),
            upper: upper.to_vec(),
        })
    }

    /// The unit square `[0, 1]²` of the paper.
    pub fn unit_square() -> Self {
        Domain {
            lower: vec![0.0, 0.0],
            upper: vec![1.0, 1.0],
        }
    }

    /// Dimension `D`.
    pub fn dim(&self) -> usize {
        self.lower.len()
    }

    /// Lower corner.
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper corner.
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// `(lower, upper)` per dimension.
    pub fn bounds(&self) -> Vec<(f64, f64)> {
        self.lower
            .iter()
            .copied()
            .zip(self.upper.iter().copied())
            .collect()
    }

    /// Clips a point into the box.
    pub fn clip(&self, x: &mut [f64]) {
        for q in 0..x.len().min(self.dim()) {
            x[q] = x[q].clamp(self.lower[q], self.upper[q]);
        }
    }

    /// The uniform `G^D` grid of cell-centre-free node points: `G` evenly spaced values per
    /// dimension from lower to upper inclusive, first coordinate fastest. `G ≥ 2`.
    pub fn grid(&self, g: usize) -> Vec<Vec<f64>> {
        let d = self.dim();
        let g = g.max(2);
        let total = g.pow(d as u32);
        (0..total)
            .map(|mut k| {
                (0..d)
                    .map(|q| {
                        let i = k % g;
                        k /= g;
                        self.lower[q] + (self.upper[q] - self.lower[q]) * i as f64 / (g - 1) as f64
                    })
                    .collect()
            })
            .collect()
    }

    /// A point drawn uniformly in the box from `u`, values in `[0, 1)` one per dimension.
    pub fn from_unit(&self, u: &[f64]) -> Vec<f64> {
        (0..self.dim())
            .map(|q| self.lower[q] + (self.upper[q] - self.lower[q]) * u[q])
            .collect()
    }
}
