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

use crate::error::{Error, Result};

/// Problems at least this large are parallelised.
const PARALLEL_THRESHOLD: usize = 192;

/// Relative jitters tried in turn when the Cholesky factorisation fails (METHOD.md §2):
/// `0, 1e-10·s, 1e-8·s, 1e-6·s, 1e-4·s` where `s` is the prior variance.
pub const JITTER_SCHEDULE: [f64; 5] = [0.0, 1e-10, 1e-8, 1e-6, 1e-4];

pub(crate) fn par_for(n: usize) -> Par {
    if n >= PARALLEL_THRESHOLD && rayon_threads() > 1 {
        Par::rayon(0)
    } else {
        Par::Seq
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

/// Lower Cholesky factor `L` of `a + jitter·I` (`a` symmetric, lower triangle read), trying the
/// jitters `JITTER_SCHEDULE · scale` in turn. Returns `L` (upper triangle zeroed) and the jitter
/// that was added.
pub(crate) fn cholesky_jittered(a: &DMatrix<f64>, scale: f64) -> Result<(DMatrix<f64>, f64)> {
    let n = a.nrows();
    let par = par_for(n);
    let req = llt::factor::cholesky_in_place_scratch::<f64>(n, par, Default::default());
    let mut mem = MemBuffer::new(req);
    for &rel in &JITTER_SCHEDULE {
        let jitter = rel * scale;
        let mut l = a.clone();
        if jitter > 0.0 {
            for i in 0..n {
                l[(i, i)] += jitter;
            }
        }
        let ok = llt::factor::cholesky_in_place(
            view_mut(&mut l),
            Default::default(),
            par,
            MemStack::new(&mut mem),
            Default::default(),
        )
        .is_ok();
        if ok {
            zero_upper(&mut l);
            if l.iter().all(|v| v.is_finite()) {
                return Ok((l, jitter));
            }
        }
    }
    Err(Error::NotPositiveDefinite {
        jitter_tried: JITTER_SCHEDULE[JITTER_SCHEDULE.len() - 1] * scale,
    })
}

fn zero_upper(l: &mut DMatrix<f64>) {
    let n = l.nrows();
    for c in 1..n {
        for r in 0..c {
            l[(r, c)] = 0.0;
        }
    }
}

/// Solves `L X = B` in place (`L` lower triangular).
pub(crate) fn solve_lower_in_place(l: &DMatrix<f64>, b: &mut DMatrix<f64>) {
    let par = par_for(l.nrows().max(b.ncols()));
    faer::linalg::triangular_solve::solve_lower_triangular_in_place(view(l), view_mut(b), par);
}

/// Solves `Lᵀ X = B` in place (`L` lower triangular).
pub(crate) fn solve_lower_transpose_in_place(l: &DMatrix<f64>, b: &mut DMatrix<f64>) {
    let par = par_for(l.nrows().max(b.ncols()));
    faer::linalg::triangular_solve::solve_upper_triangular_in_place(
        view(l).transpose(),
        view_mut(b),
        par,
    );
}

/// `(L Lᵀ)⁻¹` as a full symmetric matrix.
pub(crate) fn cholesky_inverse(l: &DMatrix<f64>) -> DMatrix<f64> {
    let n = l.nrows();
    let par = par_for(n);
    let mut out = DMatrix::zeros(n, n);
    let mut mem = MemBuffer::new(llt::inverse::inverse_scratch::<f64>(n, par));
    llt::inverse::inverse(view_mut(&mut out), view(l), par, MemStack::new(&mut mem));
    for c in 1..n {
        for r in 0..c {
            out[(r, c)] = out[(c, r)];
        }
    }
    out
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
        // a smooth kernel matrix plus a small ridge: well conditioned, dense
        let mut a = DMatrix::from_fn(n, n, |i, j| (-((i as f64 - j as f64) / 7.0).powi(2)).exp());
        for i in 0..n {
            a[(i, i)] += 0.5;
        }
        a
    }

    #[test]
    fn cholesky_reproduces_the_matrix_and_its_inverse() {
        let a = spd(300);
        let (l, jitter) = cholesky_jittered(&a, 1.0).unwrap();
        assert_eq!(jitter, 0.0);
        assert!((&l * l.transpose() - &a).abs().max() < 1e-12);
        let inv = cholesky_inverse(&l);
        assert!((&inv * &a - DMatrix::identity(300, 300)).abs().max() < 1e-10);
        let mut x = DMatrix::from_fn(300, 5, |i, j| (i * 3 + j) as f64 / 100.0);
        let b = x.clone();
        solve_lower_in_place(&l, &mut x);
        solve_lower_transpose_in_place(&l, &mut x);
        assert!((&a * x - b).abs().max() < 1e-10);
    }

    #[test]
    fn results_do_not_depend_on_the_number_of_threads() {
        let a = spd(400);
        let (l_par, _) = cholesky_jittered(&a, 1.0).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let (l_seq, _) = pool.install(|| cholesky_jittered(&a, 1.0).unwrap());
        assert_eq!(
            l_par, l_seq,
            "parallel and sequential factors must be bitwise equal"
        );
        let p = mul_tn(&l_par, &a);
        let s = pool.install(|| mul_tn(&l_par, &a));
        assert_eq!(p, s);
    }

    #[test]
    fn singular_matrix_gets_jitter_and_reports_it() {
        let ones = DMatrix::from_element(4, 4, 1.0); // rank one
        let (l, jitter) = cholesky_jittered(&ones, 1.0).unwrap();
        assert!(jitter > 0.0);
        assert!((&l * l.transpose() - ones).abs().max() <= jitter * 1.0001);
        let bad = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1.0]);
        assert!(matches!(
            cholesky_jittered(&bad, 1.0),
            Err(Error::NotPositiveDefinite { .. })
        ));
    }
}
