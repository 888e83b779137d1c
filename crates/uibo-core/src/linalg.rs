//! Dense linear algebra for the O(n³) and O(n²m) work, done by `faer` on nalgebra storage.
//!
//! nalgebra stays at the public API; its column-major contiguous storage is viewed by faer
//! without copying. Large problems use faer's rayon parallelism; each output entry is reduced
//! in an order fixed by the matrix size, not the thread count (tested below), so results do not
//! depend on the number of threads.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt;
use faer::{Accum, MatMut, MatRef, Par};
use nalgebra::DMatrix;
use rayon::prelude::*;

use crate::error::{Error, Result};

/// Problems at least this large are parallelised.
const PARALLEL_THRESHOLD: usize = 192;

/// Relative jitters tried in turn when the Cholesky factorisation fails (docs/method.md §2):
/// `0, 1e-10·s, 1e-8·s, 1e-6·s, 1e-4·s` where `s` is the prior variance.
pub const JITTER_SCHEDULE: [f64; 5] = [0.0, 1e-10, 1e-8, 1e-6, 1e-4];

pub(crate) fn par_for(n: usize) -> Par {
    if n >= PARALLEL_THRESHOLD && rayon_threads() > 1 {
        Par::rayon(0)
    } else {
        Par::Seq
    }
}

/// A triangular solve with at most this many right-hand sides (a prediction with its
/// gradients: `1 + D` columns per query) is memory-bound: splitting it over threads only pays
/// once the factor no longer fits in cache. Measured on a 2-core EPYC (32 MB L3) with
/// `predict_with_gradients` on one query: sequential 0.05 / 0.12 / 0.37 ms at n = 500 / 1,000
/// / 1,500 against 0.17 / 0.35 / 0.69 ms in parallel; about even at 2,000 (1.9 against
/// 1.7 ms), parallel ahead at 3,000 (3.5 against 5.6 ms).
const FEW_COLUMNS: usize = 16;

/// From this order on, a solve with [`FEW_COLUMNS`] or fewer right-hand sides is parallel.
const FEW_COLUMNS_PARALLEL_THRESHOLD: usize = 2048;

/// The parallelism of a triangular solve of order `n` with `cols` right-hand sides (bitwise
/// the same result either way, tested below).
fn par_for_solve(n: usize, cols: usize) -> Par {
    if cols == 1 || (cols <= FEW_COLUMNS && n < FEW_COLUMNS_PARALLEL_THRESHOLD) {
        Par::Seq
    } else {
        par_for(n.max(cols))
    }
}

fn rayon_threads() -> usize {
    rayon::current_num_threads()
}

pub(crate) fn view(m: &DMatrix<f64>) -> MatRef<'_, f64> {
    MatRef::from_column_major_slice(m.as_slice(), m.nrows(), m.ncols())
}

pub(crate) fn view_mut(m: &mut DMatrix<f64>) -> MatMut<'_, f64> {
    let (r, c) = m.shape();
    MatMut::from_column_major_slice_mut(m.as_mut_slice(), r, c)
}

/// A lower Cholesky factor `L` (`L Lᵀ = K_y + jitter·I`) stored in the top-left `n×n` block of a
/// larger `cap×cap` column-major buffer, so that adding an observation writes one row in place
/// instead of copying the whole factor. Only the lower triangle of the block is meaningful and
/// only it is read or written (faer's factorisation, solves and inverse touch the lower triangle
/// alone, tested below with NaN above the diagonal); the rest of the buffer stays as allocated,
/// zero, so its pages are never touched.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub(crate) struct Factor {
    buf: Vec<f64>,
    cap: usize,
    n: usize,
    jitter: f64,
}

/// Spare rows reserved beyond `n` when a factor is created or grown.
fn headroom(n: usize) -> usize {
    64 + n / 8
}

impl Factor {
    /// Factorises the symmetric matrix whose lower triangle is written by `fill`: it receives
    /// `(j, column j of length n)` and must write rows `j..n` (rows above are ignored). Tries the
    /// jitters `JITTER_SCHEDULE · scale` in turn; `fill` is called again for each retry.
    pub(crate) fn new<F>(n: usize, scale: f64, fill: F) -> Result<Self>
    where
        F: Fn(usize, &mut [f64]) + Sync,
    {
        let cap = n + headroom(n);
        let par = par_for(n);
        let req = llt::factor::cholesky_in_place_scratch::<f64>(n, par, Default::default());
        let mut mem = MemBuffer::new(req);
        let mut buf = vec![0.0; cap * cap];
        for &rel in &JITTER_SCHEDULE {
            let jitter = rel * scale;
            buf.par_chunks_mut(cap)
                .take(n)
                .enumerate()
                .for_each(|(j, col)| {
                    fill(j, &mut col[..n]);
                    col[j] += jitter;
                });
            let view = MatMut::from_column_major_slice_with_stride_mut(&mut buf, n, n, cap);
            let ok = llt::factor::cholesky_in_place(
                view,
                Default::default(),
                par,
                MemStack::new(&mut mem),
                Default::default(),
            )
            .is_ok();
            let mut factor = Factor {
                buf,
                cap,
                n,
                jitter,
            };
            if ok && factor.lower_is_finite() {
                return Ok(factor);
            }
            buf = std::mem::take(&mut factor.buf);
        }
        Err(Error::NotPositiveDefinite {
            jitter_tried: JITTER_SCHEDULE[JITTER_SCHEDULE.len() - 1] * scale,
        })
    }

    fn lower_is_finite(&self) -> bool {
        (0..self.n).all(|c| {
            self.buf[c * self.cap + c..c * self.cap + self.n]
                .iter()
                .all(|v| v.is_finite())
        })
    }

    /// The jitter that was added to the diagonal.
    pub(crate) fn jitter(&self) -> f64 {
        self.jitter
    }

    /// `L_ij`.
    pub(crate) fn get(&self, i: usize, j: usize) -> f64 {
        self.buf[j * self.cap + i]
    }

    fn view(&self) -> MatRef<'_, f64> {
        MatRef::from_column_major_slice_with_stride(&self.buf, self.n, self.n, self.cap)
    }

    /// `L` as a dense `n×n` matrix (upper triangle zero).
    pub(crate) fn to_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_fn(
            self.n,
            self.n,
            |i, j| if i >= j { self.get(i, j) } else { 0.0 },
        )
    }

    /// `Σ log L_ii = ½ log |K_y|`.
    pub(crate) fn half_log_det(&self) -> f64 {
        (0..self.n).map(|i| self.get(i, i).ln()).sum()
    }

    /// Solves `L X = B` in place.
    pub(crate) fn solve_lower_in_place(&self, b: &mut DMatrix<f64>) {
        let par = par_for_solve(self.n, b.ncols());
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(
            self.view(),
            view_mut(b),
            par,
        );
    }

    /// Solves `L X = B` in place, sequentially, for the `cols` columns of `b` stored with column
    /// stride `stride` (column `j` is `b[j * stride..j * stride + n]`). Callers parallelise over
    /// blocks of columns; each column's arithmetic is then fixed by the block it is in.
    pub(crate) fn solve_lower_block(&self, b: &mut [f64], cols: usize, stride: usize) {
        if cols == 0 {
            return;
        }
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(
            self.view(),
            MatMut::from_column_major_slice_with_stride_mut(b, self.n, cols, stride),
            Par::Seq,
        );
    }

    /// Solves `Lᵀ X = B` in place.
    pub(crate) fn solve_lower_transpose_in_place(&self, b: &mut DMatrix<f64>) {
        let par = par_for_solve(self.n, b.ncols());
        faer::linalg::triangular_solve::solve_upper_triangular_in_place(
            self.view().transpose(),
            view_mut(b),
            par,
        );
    }

    /// `(L Lᵀ)⁻¹` as a full symmetric matrix.
    pub(crate) fn inverse(&self) -> DMatrix<f64> {
        let n = self.n;
        let par = par_for(n);
        let mut out = DMatrix::zeros(n, n);
        let mut mem = MemBuffer::new(llt::inverse::inverse_scratch::<f64>(n, par));
        llt::inverse::inverse(
            view_mut(&mut out),
            self.view(),
            par,
            MemStack::new(&mut mem),
        );
        for c in 1..n {
            for r in 0..c {
                out[(r, c)] = out[(c, r)];
            }
        }
        out
    }

    /// Appends row `n` of the factor, `[row, diagonal]`, growing the buffer when full
    /// (amortised O(n) data movement per row).
    pub(crate) fn push_row(&mut self, row: &[f64], diagonal: f64) {
        let n = self.n;
        if n == self.cap {
            let cap = n + headroom(n).max(n);
            let mut buf = vec![0.0; cap * cap];
            for c in 0..n {
                buf[c * cap..c * cap + n]
                    .copy_from_slice(&self.buf[c * self.cap..c * self.cap + n]);
            }
            self.buf = buf;
            self.cap = cap;
        }
        for (c, &v) in row.iter().enumerate() {
            self.buf[c * self.cap + n] = v;
        }
        self.buf[n * self.cap..n * self.cap + n]
            .iter_mut()
            .for_each(|v| *v = 0.0);
        self.buf[n * self.cap + n] = diagonal;
        self.n = n + 1;
    }
}

/// `C = Aᵀ B`.
pub(crate) fn mul_tn(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    let mut c = DMatrix::zeros(a.ncols(), b.ncols());
    let par = par_for(a.ncols().max(b.ncols()));
    faer::linalg::matmul::matmul(
        view_mut(&mut c),
        Accum::Replace,
        view(a).transpose(),
        view(b),
        1.0,
        par,
    );
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd(n: usize) -> DMatrix<f64> {
        // a smooth kernel matrix plus a ridge: well conditioned, dense
        let mut a = DMatrix::from_fn(n, n, |i, j| (-((i as f64 - j as f64) / 7.0).powi(2)).exp());
        for i in 0..n {
            a[(i, i)] += 0.5;
        }
        a
    }

    /// Factorises `a`, with NaN written above the diagonal: nothing may read it.
    fn factor(a: &DMatrix<f64>) -> Result<Factor> {
        Factor::new(a.nrows(), 1.0, |j, col| {
            col.copy_from_slice(a.column(j).as_slice());
            col[..j].iter_mut().for_each(|v| *v = f64::NAN);
        })
    }

    #[test]
    fn cholesky_reproduces_the_matrix_and_its_inverse() {
        let a = spd(300);
        let f = factor(&a).unwrap();
        assert_eq!(f.jitter(), 0.0);
        let l = f.to_matrix();
        assert!((&l * l.transpose() - &a).abs().max() < 1e-12);
        let inv = f.inverse();
        assert!((&inv * &a - DMatrix::identity(300, 300)).abs().max() < 1e-10);
        let mut x = DMatrix::from_fn(300, 5, |i, j| (i * 3 + j) as f64 / 100.0);
        let b = x.clone();
        f.solve_lower_in_place(&mut x);
        f.solve_lower_transpose_in_place(&mut x);
        assert!((&a * x - b).abs().max() < 1e-10);
        assert!(
            (f.half_log_det() - 0.5 * a.clone().cholesky().unwrap().determinant().ln()).abs()
                < 1e-9
        );
    }

    #[test]
    fn appending_rows_equals_factorising_the_bordered_matrix() {
        // Grow a factor row by row past its capacity; it must equal the factor of the whole.
        let a = spd(200);
        let first = a.view((0, 0), (10, 10)).into_owned();
        let mut f = factor(&first).unwrap();
        for k in 10..200 {
            let mut row = DMatrix::from_column_slice(k, 1, &a.column(k).as_slice()[..k]);
            f.solve_lower_in_place(&mut row);
            let d = (a[(k, k)] - row.norm_squared()).sqrt();
            f.push_row(row.as_slice(), d);
        }
        let whole = factor(&a).unwrap();
        assert!((f.to_matrix() - whole.to_matrix()).abs().max() < 1e-12);
    }

    #[test]
    fn results_do_not_depend_on_the_number_of_threads() {
        let a = spd(400);
        let par = factor(&a).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let seq = pool.install(|| factor(&a).unwrap());
        assert_eq!(
            par.to_matrix(),
            seq.to_matrix(),
            "parallel and sequential factors must be bitwise equal"
        );
        let l = par.to_matrix();
        assert_eq!(mul_tn(&l, &a), pool.install(|| mul_tn(&l, &a)));
        let mut x1 = DMatrix::from_fn(400, 300, |i, j| ((i + 2 * j) % 17) as f64);
        let mut x2 = x1.clone();
        par.solve_lower_in_place(&mut x1);
        pool.install(|| par.solve_lower_in_place(&mut x2));
        assert_eq!(x1, x2);
        // a few right-hand sides, solved sequentially below FEW_COLUMNS_PARALLEL_THRESHOLD:
        // the same bits as the parallel solve
        let mut y1 = DMatrix::from_fn(400, 3, |i, j| ((3 * i + j) % 11) as f64 - 5.0);
        let mut y2 = y1.clone();
        par.solve_lower_in_place(&mut y1);
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(
            par.view(),
            view_mut(&mut y2),
            Par::rayon(2),
        );
        assert_eq!(y1, y2);
        par.solve_lower_transpose_in_place(&mut y1);
        faer::linalg::triangular_solve::solve_upper_triangular_in_place(
            par.view().transpose(),
            view_mut(&mut y2),
            Par::rayon(2),
        );
        assert_eq!(y1, y2);
    }

    #[test]
    fn singular_matrix_gets_jitter_and_reports_it() {
        let ones = DMatrix::from_element(4, 4, 1.0); // rank one
        let f = factor(&ones).unwrap();
        assert!(f.jitter() > 0.0);
        let l = f.to_matrix();
        assert!((&l * l.transpose() - ones).abs().max() <= f.jitter() * 1.0001);
        let bad = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1.0]);
        assert!(matches!(
            factor(&bad),
            Err(Error::NotPositiveDefinite { .. })
        ));
    }
}
