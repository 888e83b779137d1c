//! One observation's `Ψ2` term on a regular inducing grid, from small tables.
//!
//! On a regular grid (axis `q`: `g_q + i h_q`), for a block of the grid starting at `lo_q` and
//! the pair `a = (i_q)`, `b = (i'_q)` (local indices), the term of an input `N(u, S)` is
//!
//! `T_ab = s · Π_q E1_q[|i_q - i'_q|] · E2[i + i']`,
//!
//! `E1_q[k] = exp(-¼ (k h_q)² / l_q²)` (a property of the model, shared by all observations),
//! `E2[σ] = exp(-½ e(σ)ᵀ C₂⁻¹ e(σ))` with `e_q(σ) = u_q - g_q[lo_q] - σ_q h_q / 2` and
//! `C₂ = Λ/2 + S`, and `s = sf⁴ |Λ/2|^½ |C₂|^-½` ([`crate::psi`]). `E2` has `Π_q (2w_q - 1)`
//! entries for a block of `Π_q w_q` points, so a term costs that many exponentials (a product of
//! per-axis ones when `S` is diagonal) and `O(W²)` multiply-adds, instead of an exponential per
//! pair. The last axis is contiguous in the flat index, so the inner loops run over contiguous
//! column segments.

use nalgebra::DMatrix;

use crate::input::InputRef;
use crate::kernel::SquaredExponential;

/// One observation's `Ψ2` term on a block of a regular grid (module docs).
#[derive(Debug, Clone)]
pub(super) struct GridTerm {
    /// `(lo_q, w_q)` per axis.
    pub(super) ranges: Vec<(usize, usize)>,
    scale: f64,
    /// `E2` over the sum multi-index `σ`, row-major (last axis fastest), extents `2w_q - 1`.
    e2: Vec<f64>,
    /// With gradients: `H_q[σ] = ½ Λ_qq ((C₂⁻¹ e(σ))_q)²` per axis, and the constants
    /// `1 - ½ Λ_qq (C₂⁻¹)_qq`.
    h: Vec<Vec<f64>>,
    constants: Vec<f64>,
    /// The outer axes' offsets and digits, and `toeplitz[j' w + j] = E1_last[|j - j'|]`.
    outer: Outer,
    toeplitz: Vec<f64>,
    /// The flat indices of the block's first and last points.
    span: (usize, usize),
}

/// The model's shared tables of a regular grid: `E1_q` and, for gradients,
/// `D_q[k] = ½ (k h_q)² / l_q²`, plus the flat strides of the grid.
#[derive(Debug, Clone)]
pub(super) struct GridTables {
    pub(super) e1: Vec<Vec<f64>>,
    pub(super) d: Vec<Vec<f64>>,
    pub(super) strides: Vec<usize>,
    pub(super) origin: Vec<f64>,
    pub(super) steps: Vec<f64>,
}

impl GridTables {
    pub(super) fn new(
        axes: &[Vec<f64>],
        steps: &[f64],
        strides: Vec<usize>,
        kernel: &SquaredExponential,
    ) -> Self {
        let ls = kernel.lengthscales();
        let e1 = axes
            .iter()
            .zip(steps)
            .zip(ls)
            .map(|((axis, &h), &l)| {
                (0..axis.len())
                    .map(|k| (-0.25 * (k as f64 * h / l).powi(2)).exp())
                    .collect()
            })
            .collect();
        let d = axes
            .iter()
            .zip(steps)
            .zip(ls)
            .map(|((axis, &h), &l)| {
                (0..axis.len())
                    .map(|k| 0.5 * (k as f64 * h / l).powi(2))
                    .collect()
            })
            .collect();
        GridTables {
            e1,
            d,
            strides,
            origin: axes.iter().map(|a| a[0]).collect(),
            steps: steps.to_vec(),
        }
    }
}

/// The outer axes' (all but the last) local multi-indices of a block: flat offsets into the
/// grid and the digits.
#[derive(Debug, Clone)]
struct Outer {
    offsets: Vec<usize>,
    digits: Vec<Vec<usize>>,
}

fn outer(ranges: &[(usize, usize)], strides: &[usize]) -> Outer {
    let d = ranges.len();
    let mut offsets = vec![0usize];
    let mut digits: Vec<Vec<usize>> = vec![Vec::new()];
    for q in 0..d - 1 {
        let (lo, w) = ranges[q];
        let mut no = Vec::with_capacity(offsets.len() * w);
        let mut nd = Vec::with_capacity(offsets.len() * w);
        for (o, dg) in offsets.iter().zip(&digits) {
            for i in 0..w {
                no.push(o + (lo + i) * strides[q]);
                let mut v = dg.clone();
                v.push(i);
                nd.push(v);
            }
        }
        offsets = no;
        digits = nd;
    }
    Outer { offsets, digits }
}

impl GridTerm {
    /// The term of input `x` on the block `ranges` (`C₂⁻¹` row-major `inv`, scale `s`);
    /// with `gradients`, also the tables of the lengthscale derivatives.
    pub(super) fn new(
        tables: &GridTables,
        kernel: &SquaredExponential,
        x: InputRef<'_>,
        ranges: Vec<(usize, usize)>,
        inv: &[f64],
        scale: f64,
        gradients: bool,
    ) -> Self {
        let d = ranges.len();
        let ext: Vec<usize> = ranges.iter().map(|&(_, w)| 2 * w - 1).collect();
        let total: usize = ext.iter().product();
        let base: Vec<f64> = (0..d)
            .map(|q| x.mean[q] - tables.origin[q] - ranges[q].0 as f64 * tables.steps[q])
            .collect();
        let diagonal = (0..d).all(|p| (0..d).all(|q| p == q || inv[p * d + q] == 0.0));
        let mut e2 = vec![0.0; total];
        let lam: Vec<f64> = kernel.lengthscales().iter().map(|l| l * l).collect();
        let mut h = if gradients {
            vec![vec![0.0; total]; d]
        } else {
            Vec::new()
        };
        if diagonal && !gradients {
            // A product of per-axis factors.
            let per_axis: Vec<Vec<f64>> = (0..d)
                .map(|q| {
                    (0..ext[q])
                        .map(|s| {
                            let e = base[q] - 0.5 * s as f64 * tables.steps[q];
                            (-0.5 * e * e * inv[q * d + q]).exp()
                        })
                        .collect()
                })
                .collect();
            let mut out = vec![1.0];
            for f in &per_axis {
                let mut next = Vec::with_capacity(out.len() * f.len());
                for &o in &out {
                    for &v in f {
                        next.push(o * v);
                    }
                }
                out = next;
            }
            e2 = out;
        } else {
            let mut e = vec![0.0; d];
            let mut ce = vec![0.0; d];
            for (flat, slot) in e2.iter_mut().enumerate() {
                let mut rest = flat;
                for q in (0..d).rev() {
                    let s = rest % ext[q];
                    rest /= ext[q];
                    e[q] = base[q] - 0.5 * s as f64 * tables.steps[q];
                }
                let mut quad = 0.0;
                for p in 0..d {
                    ce[p] = (0..d).map(|q| inv[p * d + q] * e[q]).sum();
                    quad += e[p] * ce[p];
                }
                *slot = (-0.5 * quad).exp();
                if gradients {
                    for q in 0..d {
                        h[q][flat] = 0.5 * lam[q] * ce[q] * ce[q];
                    }
                }
            }
        }
        let constants = (0..d)
            .map(|q| 1.0 - 0.5 * lam[q] * inv[q * d + q])
            .collect();
        let outer = outer(&ranges, &tables.strides);
        let (lo, w) = ranges[d - 1];
        let e1l = &tables.e1[d - 1];
        let toeplitz = (0..w * w).map(|k| e1l[(k / w).abs_diff(k % w)]).collect();
        let first = outer.offsets[0] + lo;
        let last = outer.offsets[outer.offsets.len() - 1] + lo + w - 1;
        GridTerm {
            ranges,
            scale,
            e2,
            h,
            constants,
            outer,
            toeplitz,
            span: (first, last),
        }
    }

    /// The flat index of the block's first point (terms are batched in this order).
    pub(super) fn first(&self) -> usize {
        self.span.0
    }

    /// Adds the term to the upper triangle of the columns `cols` of the column-major `Ψ2`
    /// (`block` holds exactly those columns, `m` rows each).
    pub(super) fn accumulate(
        &self,
        tables: &GridTables,
        block: &mut [f64],
        m: usize,
        cols: std::ops::Range<usize>,
    ) {
        if self.span.1 < cols.start || self.span.0 >= cols.end {
            return;
        }
        let d = self.ranges.len();
        let out = &self.outer;
        let toeplitz = &self.toeplitz;
        let (lo, w) = self.ranges[d - 1];
        let ext: Vec<usize> = self.ranges.iter().map(|&(_, w)| 2 * w - 1).collect();
        let sstride = sum_strides(&ext);
        let wo = out.offsets.len();
        for kb in 0..wo {
            let cbase = out.offsets[kb] + lo;
            if cbase + w <= cols.start || cbase >= cols.end {
                continue;
            }
            for ka in 0..=kb {
                let mut c = self.scale;
                let mut sbase = 0;
                for q in 0..d - 1 {
                    let (i, ip) = (out.digits[ka][q], out.digits[kb][q]);
                    c *= tables.e1[q][i.abs_diff(ip)];
                    sbase += (i + ip) * sstride[q];
                }
                let rbase = out.offsets[ka] + lo;
                for jp in 0..w {
                    let col = cbase + jp;
                    if !cols.contains(&col) {
                        continue;
                    }
                    let len = if ka == kb { jp + 1 } else { w };
                    let start = (col - cols.start) * m + rbase;
                    let dst = &mut block[start..start + len];
                    let t1 = &toeplitz[jp * w..jp * w + len];
                    let e2 = &self.e2[sbase + jp..sbase + jp + len];
                    for ((o, a), b) in dst.iter_mut().zip(t1).zip(e2) {
                        *o += c * a * b;
                    }
                }
            }
        }
    }

    /// Adds `G2 : ∂T/∂log l_q` (summed over the full symmetric block) to `acc[q]`
    /// (`∂ log T_ab/∂log l_q = D_q[|i_q - i'_q|] + constant_q + H_q[i + i']`).
    pub(super) fn gradient(&self, tables: &GridTables, g2: &DMatrix<f64>, acc: &mut [f64]) {
        let d = self.ranges.len();
        let m = g2.nrows();
        let g = g2.as_slice();
        let out = &self.outer;
        let (lo, w) = self.ranges[d - 1];
        let ext: Vec<usize> = self.ranges.iter().map(|&(_, w)| 2 * w - 1).collect();
        let sstride = sum_strides(&ext);
        let e1l = &tables.e1[d - 1];
        let dl = &tables.d[d - 1];
        let wo = out.offsets.len();
        let mut sh = vec![0.0; d];
        for kb in 0..wo {
            let cbase = out.offsets[kb] + lo;
            for ka in 0..=kb {
                let mut c = self.scale;
                let mut sbase = 0;
                for q in 0..d - 1 {
                    let (i, ip) = (out.digits[ka][q], out.digits[kb][q]);
                    c *= tables.e1[q][i.abs_diff(ip)];
                    sbase += (i + ip) * sstride[q];
                }
                let rbase = out.offsets[ka] + lo;
                let (mut s0, mut sd) = (0.0, 0.0);
                sh.iter_mut().for_each(|v| *v = 0.0);
                for jp in 0..w {
                    let col = cbase + jp;
                    let len = if ka == kb { jp + 1 } else { w };
                    let gcol = &g[col * m + rbase..col * m + rbase + len];
                    for (j, &gv) in gcol.iter().enumerate() {
                        let k = j.abs_diff(jp);
                        let s = sbase + j + jp;
                        let weight = if ka == kb && j == jp { 1.0 } else { 2.0 };
                        let gt = weight * gv * c * e1l[k] * self.e2[s];
                        s0 += gt;
                        sd += gt * dl[k];
                        for q in 0..d {
                            sh[q] += gt * self.h[q][s];
                        }
                    }
                }
                for q in 0..d - 1 {
                    let (i, ip) = (out.digits[ka][q], out.digits[kb][q]);
                    acc[q] += s0 * (self.constants[q] + tables.d[q][i.abs_diff(ip)]) + sh[q];
                }
                acc[d - 1] += s0 * self.constants[d - 1] + sd + sh[d - 1];
            }
        }
    }
}

fn sum_strides(ext: &[usize]) -> Vec<usize> {
    let d = ext.len();
    let mut s = vec![1; d];
    for q in (0..d.saturating_sub(1)).rev() {
        s[q] = s[q + 1] * ext[q + 1];
    }
    s
}
