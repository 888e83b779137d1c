//! The inputs saved in `fuzz/known-oom/` (garbled string lengths that made the `mcap` crate's
//! parser reserve gigabytes and abort where the allocation fails) are typed errors naming the
//! record and field, under an address-space limit of 1 GB (`ulimit -v 1000000`), for both
//! `uibo inspect` and `uibo replay`; a valid file still reads under the same limit.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `uibo ARGS` under `ulimit -v 1000000` (kB).
fn limited(args: &[&str]) -> Output {
    let mut script = String::from("ulimit -v 1000000 && exec \"$0\"");
    for i in 1..=args.len() {
        script.push_str(&format!(" \"${i}\""));
    }
    Command::new("sh")
        .arg("-c")
        .arg(script)
        .arg(env!("CARGO_BIN_EXE_uibo"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn the_known_oom_inputs_are_typed_errors_under_a_one_gigabyte_limit() {
    let valid = repo().join("fuzz/seeds/inspect/zstd.mcap");
    let ok = limited(&["inspect", valid.to_str().unwrap()]);
    assert!(
        ok.status.success(),
        "a valid file must read under the limit: {}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let dir = repo().join("fuzz/known-oom");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert_eq!(files.len(), 2, "{files:?}");
    let out = tempfile::tempdir().unwrap();
    for file in &files {
        let f = file.to_str().unwrap();
        let inspect = limited(&["inspect", f]);
        let err = String::from_utf8_lossy(&inspect.stderr);
        assert_eq!(inspect.status.code(), Some(1), "inspect {f}: {err}");
        assert!(
            err.contains("declares") && err.contains("opcode"),
            "inspect {f}: {err}"
        );
        let replay = limited(&[
            "replay",
            f,
            "--imu-topic",
            "/imu/data",
            "--pose-topic",
            "/odometry/filtered",
            "--out",
            out.path().join("replay").to_str().unwrap(),
            "--quiet",
        ]);
        let err = String::from_utf8_lossy(&replay.stderr);
        assert_eq!(replay.status.code(), Some(1), "replay {f}: {err}");
        assert!(err.contains("cannot read MCAP bag"), "replay {f}: {err}");
        assert!(!err.contains("memory allocation"), "replay {f}: {err}");
    }
}
