//! End-to-end tests of the real `uibo` binary at the process boundary.
//!
//! (They live in this crate rather than the workspace `tests/` crate because Cargo only hands
//! the binary's path, `CARGO_BIN_EXE_uibo`, to the binary's own integration tests.)

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fs;
use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn uibo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_uibo"))
}

fn run_ok(args: &[&str]) -> Output {
    let out = uibo().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "uibo {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

const SMALL: &[&str] = &[
    "--trials",
    "3",
    "--iterations",
    "8",
    "--methods",
    "bo-ducb,uibo-ducb,uibo-es",
    "--quiet",
];

fn small_run(out: &Path, extra: &[&str]) {
    let mut args = vec!["run", "--out", out.to_str().unwrap()];
    args.extend_from_slice(SMALL);
    args.extend_from_slice(extra);
    run_ok(&args);
}

fn files_under(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    fn walk(base: &Path, dir: &Path, out: &mut Vec<String>) {
        for e in fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                out.push(p.strip_prefix(base).unwrap().display().to_string());
            }
        }
    }
    walk(dir, dir, &mut out);
    out.sort();
    out
}

#[test]
fn jobs_one_and_jobs_two_give_byte_identical_csv_and_mcap_files() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    small_run(&a, &["--jobs", "1", "--format", "csv,mcap"]);
    small_run(&b, &["--jobs", "2", "--format", "csv,mcap"]);
    let files = files_under(&a);
    assert_eq!(files, files_under(&b), "the same files");
    // 3 methods × 3 trials of MCAP next to the CSV files
    assert_eq!(
        files.iter().filter(|f| f.ends_with(".mcap")).count(),
        9,
        "{files:?}"
    );
    for f in &files {
        assert_eq!(
            fs::read(a.join(f)).unwrap(),
            fs::read(b.join(f)).unwrap(),
            "{f} differs"
        );
    }
    let csv = fs::read_to_string(a.join("iterations.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert_eq!(
        header,
        "method,trial,iteration,target_x,target_y,true_x,true_y,estimate_x,estimate_y,observation,vibration,distance"
    );
    // 3 methods × 3 trials × (1 + 8 iterations) rows
    assert_eq!(csv.lines().count(), 1 + 3 * 3 * 9);
    let summary = fs::read_to_string(a.join("summary.csv")).unwrap();
    assert!(summary.starts_with("method,trials,rmse_mean,rmse_std,wrmse_mean,wrmse_std,distance_mean,distance_std,relative_vibration_mean,relative_vibration_std,mean_vibration_mean,mean_vibration_std\n"));
    assert_eq!(summary.lines().count(), 4);
}

#[test]
fn the_resolved_config_reproduces_the_run() {
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("a");
    small_run(&a, &["--format", "csv", "--seed", "5"]);
    let b = tmp.path().join("b");
    let cfg = a.join("config.toml");
    run_ok(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
        "--format",
        "csv",
        "--quiet",
    ]);
    assert_eq!(
        fs::read(a.join("iterations.csv")).unwrap(),
        fs::read(b.join("iterations.csv")).unwrap()
    );
}

#[test]
fn sigkill_then_resume_gives_the_files_of_an_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let full = tmp.path().join("full");
    let args = [
        "--trials",
        "6",
        "--iterations",
        "25",
        "--methods",
        "bo-ducb,uibo-ducb",
        "--quiet",
        "--jobs",
        "1",
    ];
    let mut a = vec!["run", "--out", full.to_str().unwrap()];
    a.extend_from_slice(&args);
    run_ok(&a);

    let cut = tmp.path().join("cut");
    let mut b = vec!["run", "--out", cut.to_str().unwrap()];
    b.extend_from_slice(&args);
    let mut child = uibo().args(&b).spawn().unwrap();
    // wait until at least two runs are finished, then SIGKILL the child while it still runs
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let parts = cut.join(".parts");
        let done = fs::read_dir(parts.join("bo-ducb"))
            .map(|d| d.count())
            .unwrap_or(0);
        if done >= 2 {
            break;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run finished before it could be killed: nothing would be resumed"
        );
        assert!(Instant::now() < deadline, "no run finished within 120 s");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(
            status.signal(),
            Some(9),
            "the child must die of SIGKILL, not finish on its own: {status:?}"
        );
    }
    // What the kill left is incomplete: no summary, and fewer stored runs than the run needs
    // (6 trials × (bo-ducb, uibo-ducb and the hidden bo-es reference)).
    assert!(
        !cut.join("summary.csv").exists(),
        "summary.csv after a kill"
    );
    let stored: usize = ["bo-ducb", "uibo-ducb", "bo-es"]
        .iter()
        .map(|m| {
            fs::read_dir(cut.join(".parts").join(m))
                .map(|d| d.count())
                .unwrap_or(0)
        })
        .sum();
    assert!(
        (2..18).contains(&stored),
        "{stored} runs stored when killed"
    );
    let mut c = b.clone();
    c.push("--resume");
    run_ok(&c);
    assert_eq!(
        files_under(&full),
        files_under(&cut),
        "same set of files, no temporaries left"
    );
    for f in ["iterations.csv", "summary.csv", "config.toml"] {
        assert_eq!(
            fs::read(full.join(f)).unwrap(),
            fs::read(cut.join(f)).unwrap(),
            "{f} differs after resume"
        );
    }
}

#[test]
fn usage_errors_exit_2_and_runtime_errors_exit_1_with_context() {
    let out = uibo().args(["run", "--trials", "many"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let out = uibo().args(["frobnicate"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));

    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("nope.toml");
    let out = uibo()
        .args(["run", "--config", missing.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope.toml"));

    let bad = tmp.path().join("bad.toml");
    fs::write(&bad, "trials = 2\n\n[planner]\nkapa = 3.0\n").unwrap();
    let out = uibo()
        .args([
            "run",
            "--config",
            bad.to_str().unwrap(),
            "--out",
            tmp.path().join("o").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("kapa") && err.contains("line 4"), "{err}");

    let out = uibo()
        .args([
            "run",
            "--trials",
            "0",
            "--out",
            tmp.path().join("z").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("trials"));

    let out = uibo()
        .args(["table", tmp.path().to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("summary.csv"));
}

#[test]
fn table_and_config_print_what_users_expect() {
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("a");
    small_run(&a, &["--format", "csv"]);
    let out = run_ok(&["table", a.to_str().unwrap()]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.starts_with("| Method | RMSE | WRMSE |"));
    assert!(text.contains("| UIBO-DUCB |") && text.contains(" ± "));
    let out = run_ok(&["config"]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("kappa = 10.0") && text.contains('#'));
}

#[test]
fn plot_writes_the_figures_as_svg_and_png() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("r");
    small_run(&dir, &["--format", "csv"]);
    let out = run_ok(&["plot", dir.to_str().unwrap(), "--png"]);
    let figures = dir.join("figures");
    let listed = String::from_utf8(out.stdout).unwrap();
    for name in ["paths.svg", "vibration.svg"] {
        let text = fs::read_to_string(figures.join(name)).unwrap();
        assert!(text.starts_with("<svg"), "{name}");
        assert!(listed.contains(name), "{listed}");
    }
    for name in ["paths.png", "vibration.png"] {
        let bytes = fs::read(figures.join(name)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{name}");
        assert!(listed.contains(name), "{listed}");
    }
    assert_eq!(
        files_under(&figures),
        ["paths.png", "paths.svg", "vibration.png", "vibration.svg"]
    );
    // Bad input: exit code 1 with the file named.
    fs::write(dir.join("iterations.csv"), "method,trial\nbo-ducb,0\n").unwrap();
    let out = uibo()
        .args(["plot", dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("iterations.csv line 1"));
}
