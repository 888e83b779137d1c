//! Faults while writing: an unwritable output folder and a full disk give a clear error (exit
//! 1, the file named), leave no temporary or half-written file, and never touch files an
//! earlier run completed. A full disk is simulated with a file-size limit (`ulimit -f`, with
//! SIGXFSZ ignored so writes fail with EFBIG the way they fail with ENOSPC on a full disk).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fs;
use std::path::Path;
use std::process::{Command, Output};

const SMALL: &[&str] = &[
    "--trials",
    "2",
    "--iterations",
    "6",
    "--methods",
    "bo-ducb,uibo-ducb",
    // 64 × 64 maps: every MCAP file is well above the 64 KiB "disk" below.
    "--set",
    "mcap.grid=64",
    "--quiet",
];

fn uibo_run(out: &Path, extra: &[&str], file_limit_kib: Option<u64>) -> Output {
    let mut args: Vec<String> = vec![
        env!("CARGO_BIN_EXE_uibo").into(),
        "run".into(),
        "--out".into(),
        out.to_str().unwrap().into(),
    ];
    args.extend(SMALL.iter().chain(extra).map(|s| s.to_string()));
    match file_limit_kib {
        None => Command::new(&args[0]).args(&args[1..]).output().unwrap(),
        Some(kib) => Command::new("bash")
            .arg("-c")
            .arg(format!("trap '' XFSZ; ulimit -f {kib}; exec \"$@\""))
            .arg("bash")
            .args(&args)
            .output()
            .unwrap(),
    }
}

fn files(dir: &Path) -> Vec<String> {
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
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

#[test]
fn an_unwritable_output_folder_is_a_clear_error() {
    // /proc refuses new entries even to root (permissions would not stop root).
    let out = uibo_run(Path::new("/proc/uibo-results"), &[], None);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("creating output folder /proc/uibo-results"),
        "{err}"
    );
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("a-file");
    fs::write(&file, "x").unwrap();
    let out = uibo_run(&file.join("results"), &[], None);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("a-file/results"), "{err}");
}

#[test]
fn a_full_disk_fails_cleanly_and_keeps_the_files_already_complete() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("results");
    // A first run completes its CSV files.
    let ok = uibo_run(&out, &["--format", "csv"], None);
    assert!(ok.status.success());
    let csv_before = fs::read(out.join("iterations.csv")).unwrap();
    let summary_before = fs::read(out.join("summary.csv")).unwrap();

    // The same run with MCAP output on a disk that takes no file above 64 KiB (each MCAP
    // file here is larger): an error naming the file and the cause, exit 1.
    let full = uibo_run(&out, &["--format", "csv,mcap", "--resume"], Some(64));
    assert_eq!(
        full.status.code(),
        Some(1),
        "a write failure must fail the run"
    );
    let err = String::from_utf8_lossy(&full.stderr);
    assert!(err.contains(".mcap") && err.contains("too large"), "{err}");
    // The files the first run completed are untouched; nothing half-written is left.
    assert_eq!(fs::read(out.join("iterations.csv")).unwrap(), csv_before);
    assert_eq!(fs::read(out.join("summary.csv")).unwrap(), summary_before);
    let left = files(&out);
    assert!(
        left.iter()
            .all(|f| !f.contains(".tmp-") && !f.ends_with(".mcap")),
        "{left:?}"
    );

    // With space again, --resume finishes and equals a clean run.
    let resumed = uibo_run(&out, &["--format", "csv,mcap", "--resume"], None);
    assert!(resumed.status.success());
    let clean = tmp.path().join("clean");
    assert!(
        uibo_run(&clean, &["--format", "csv,mcap"], None)
            .status
            .success()
    );
    assert_eq!(files(&out), files(&clean));
    for f in files(&clean) {
        assert_eq!(
            fs::read(out.join(&f)).unwrap(),
            fs::read(clean.join(&f)).unwrap(),
            "{f}"
        );
    }
}
