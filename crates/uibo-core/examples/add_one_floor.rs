//! The memory floor of add-one at n = 2000: adding an observation solves `L l = k` once, which
//! reads the lower triangle of the Cholesky factor (n²/2 doubles, 16 MB) and does 2 flops per
//! double read, so its time is the time to stream 16 MB. This times, on the same factor (stored
//! with a column stride as `FittedGp` stores it):
//!
//! * the sequential forward substitution add-one uses, with the factor cold (the caches flushed
//!   by reading 512 MB first, as after a fit, a prediction or a clone) and hot (just used);
//! * a two-thread blocked forward substitution (diagonal block sequential, the panel below split
//!   over both cores, one join per block), cold;
//! * a plain two-thread read of the lower triangle (no arithmetic, no dependencies), cold: no
//!   two-thread algorithm can beat it.
//!
//! Minimum over repeats, in ms and GB/s. `cargo run --release -p uibo-core --example add_one_floor`

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::time::Instant;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt;
use faer::{MatMut, MatRef, Par};

/// `b[r0..r1] -= L[r0..r1, c0..c0 + x.len()] x`.
fn panel(l: &[f64], cap: usize, rows: (usize, usize), c0: usize, x: &[f64], b: &mut [f64]) {
    for (k, &xk) in x.iter().enumerate() {
        let c = c0 + k;
        for (bi, li) in b.iter_mut().zip(&l[c * cap + rows.0..c * cap + rows.1]) {
            *bi -= xk * li;
        }
    }
}

fn forward_two_threads(l: &[f64], cap: usize, n: usize, b: &mut [f64], nb: usize) {
    let mut r0 = 0;
    while r0 < n {
        let r1 = (r0 + nb).min(n);
        for j in r0..r1 {
            let x = b[j] / l[j * cap + j];
            b[j] = x;
            for (bi, li) in b[j + 1..r1]
                .iter_mut()
                .zip(&l[j * cap + j + 1..j * cap + r1])
            {
                *bi -= x * li;
            }
        }
        if r1 < n {
            let (head, tail) = b.split_at_mut(r1);
            let x = &head[r0..r1];
            let mid = (n - r1) / 2;
            let (t1, t2) = tail.split_at_mut(mid);
            rayon::join(
                || panel(l, cap, (r1, r1 + mid), r0, x, t1),
                || panel(l, cap, (r1 + mid, n), r0, x, t2),
            );
        }
        r0 = r1;
    }
}

fn main() {
    let n = 2000;
    let cap = n + 64 + n / 8; // the headroom FittedGp keeps
    let mut buf = vec![0.0; cap * cap];
    let pts: Vec<[f64; 2]> = (0..n)
        .map(|i| {
            [
                ((i * 7919) % 1000) as f64 / 1e3,
                ((i * 104_729) % 997) as f64 / 997.0,
            ]
        })
        .collect();
    for j in 0..n {
        for i in j..n {
            let d = [(pts[i][0] - pts[j][0]) / 0.1, (pts[i][1] - pts[j][1]) / 0.1];
            buf[j * cap + i] = (-0.5 * (d[0] * d[0] + d[1] * d[1])).exp();
        }
        buf[j * cap + j] += 0.01;
    }
    let req = llt::factor::cholesky_in_place_scratch::<f64>(n, Par::rayon(0), Default::default());
    let mut mem = MemBuffer::new(req);
    let view = MatMut::from_column_major_slice_with_stride_mut(&mut buf, n, n, cap);
    llt::factor::cholesky_in_place(
        view,
        Default::default(),
        Par::rayon(0),
        MemStack::new(&mut mem),
        Default::default(),
    )
    .unwrap();
    let l = MatRef::from_column_major_slice_with_stride(&buf, n, n, cap);
    let b0: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
    let faer_seq = |b: &mut [f64]| {
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(
            l,
            MatMut::from_column_major_slice_mut(b, n, 1),
            Par::Seq,
        )
    };
    let mut want = b0.clone();
    faer_seq(&mut want);
    let junk: Vec<f64> = (0..(64usize << 20)).map(|i| i as f64).collect();
    let flush = || {
        std::hint::black_box(junk.iter().sum::<f64>());
        rayon::join(|| (), || ()); // wake the pool
    };
    let names = [
        "sequential, cold (add-one)",
        "sequential, hot",
        "two threads, blocks of 256, cold",
        "two threads, blocks of 512, cold",
        "two-thread plain read, cold",
    ];
    let mut best = [f64::INFINITY; 5];
    for _ in 0..10 {
        for (k, best) in best.iter_mut().enumerate() {
            let mut b = b0.clone();
            if k != 1 {
                flush();
            } else {
                faer_seq(&mut b.clone());
            }
            let t = Instant::now();
            match k {
                0 | 1 => faer_seq(&mut b),
                2 => forward_two_threads(&buf, cap, n, &mut b, 256),
                3 => forward_two_threads(&buf, cap, n, &mut b, 512),
                _ => {
                    let half = |odd: usize| {
                        (odd..n)
                            .step_by(2)
                            .map(|j| buf[j * cap + j..j * cap + n].iter().sum::<f64>())
                            .sum::<f64>()
                    };
                    std::hint::black_box(rayon::join(|| half(0), || half(1)));
                    b.clone_from(&want);
                }
            }
            *best = best.min(t.elapsed().as_secs_f64());
            let err = b
                .iter()
                .zip(&want)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-9, "{}: {err}", names[k]);
        }
    }
    let bytes = (n * (n + 1) / 2 * 8) as f64;
    for (name, t) in names.iter().zip(best) {
        println!(
            "{name:>34}: {:6.3} ms  {:5.1} GB/s",
            t * 1e3,
            bytes / t / 1e9
        );
    }
}
