//! Bounded memory: `uibo run` streams its outputs, so ten times the trials do not take ten
//! times the memory. Peak RSS is read from the kernel's accounting of the finished process
//! (`wait4`'s `ru_maxrss`, through `python3`, which every test machine here has).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::process::Command;

/// Peak resident set size (KiB) of `uibo run` with `trials` trials.
fn peak_rss_kib(trials: usize, out: &std::path::Path) -> u64 {
    let probe = "import os, subprocess, sys\n\
                 p = subprocess.Popen(sys.argv[1:])\n\
                 _, status, usage = os.wait4(p.pid, 0)\n\
                 assert status == 0, status\n\
                 print(usage.ru_maxrss)";
    let trials = trials.to_string();
    let out = Command::new("python3")
        .args(["-c", probe, env!("CARGO_BIN_EXE_uibo"), "run", "--quiet"])
        .args(["--format", "csv", "--iterations", "4", "--jobs", "2"])
        .args(["--trials", &trials, "--out", out.to_str().unwrap()])
        .output()
        .expect("python3 runs the probe");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).trim().parse().unwrap()
}

#[test]
fn peak_memory_of_300_trials_is_at_most_twice_that_of_30() {
    let tmp = tempfile::tempdir().unwrap();
    let small = peak_rss_kib(30, &tmp.path().join("30"));
    let large = peak_rss_kib(300, &tmp.path().join("300"));
    let rows = std::fs::read_to_string(tmp.path().join("300/iterations.csv"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(
        rows,
        1 + 300 * 6 * 5,
        "every iteration row of every trial is written"
    );
    eprintln!("peak RSS: 30 trials {small} KiB, 300 trials {large} KiB");
    assert!(
        large <= 2 * small,
        "300 trials peaked at {large} KiB, 30 trials at {small} KiB"
    );
}
