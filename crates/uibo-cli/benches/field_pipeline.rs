//! The field pipeline's speed target, as a benchmark rather than a timed test: a 30-minute bag
//! (200 Hz IMU ≈ 360k messages, ≈ 3600 vibration estimates) replayed end to end by the real
//! `uibo` binary, learning included, in under 120 s on 2 cores.
//!
//! `cargo bench -p uibo-cli --bench field_pipeline` prints the time and MET or MISSED; it
//! exits non-zero only when a command fails, never on the time.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::process::Command;
use std::time::Instant;

const TARGET_SECONDS: f64 = 120.0;

fn uibo(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_uibo"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "uibo {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn main() {
    // `cargo bench` passes `--bench`; a filter that does not name this benchmark skips it.
    let filters: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    if !filters.is_empty()
        && !filters
            .iter()
            .any(|f| "field_pipeline".contains(f.as_str()))
    {
        return;
    }
    let dir = std::env::temp_dir().join(format!("uibo-bench-field-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bag = dir.join("long.mcap");
    let out = dir.join("out");
    let (bag_s, out_s) = (bag.to_str().unwrap(), out.to_str().unwrap());
    uibo(&[
        "simulate-bag",
        "--out",
        bag_s,
        "--lanes",
        "33",
        "--single-pass",
    ]);
    let started = Instant::now();
    let report = uibo(&[
        "replay",
        bag_s,
        "--imu-topic",
        "/imu/data",
        "--pose-topic",
        "/odometry/filtered",
        "--out",
        out_s,
    ]);
    let seconds = started.elapsed().as_secs_f64();
    print!("{report}");
    println!(
        "field_pipeline: 30-minute bag replayed in {seconds:.1} s (target < {TARGET_SECONDS} s): {}",
        if seconds < TARGET_SECONDS {
            "MET"
        } else {
            "MISSED"
        }
    );
    let _ = std::fs::remove_dir_all(&dir);
}
