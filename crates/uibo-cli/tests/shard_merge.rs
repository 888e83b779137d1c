//! `uibo run --shard K/N` and `uibo merge`: the merged folder holds the files of an unsharded
//! run, byte for byte; bad merges are refused with the folder, shard or run they concern.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn uibo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_uibo"))
        .args(args)
        .output()
        .unwrap()
}

fn ok(args: &[&str]) -> Output {
    let out = uibo(args);
    assert!(
        out.status.success(),
        "uibo {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn fails(args: &[&str]) -> String {
    let out = uibo(args);
    assert_eq!(out.status.code(), Some(1), "uibo {args:?} should fail");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Three trials of two methods without bo-es, so every shard also runs the hidden reference.
const SMALL: &[&str] = &[
    "--trials",
    "3",
    "--iterations",
    "6",
    "--methods",
    "bo-ducb,uibo-ducb",
    "--quiet",
    "--jobs",
    "2",
];

fn run(out: &Path, extra: &[&str]) {
    let mut args = vec!["run", "--out", out.to_str().unwrap()];
    args.extend_from_slice(SMALL);
    args.extend_from_slice(extra);
    ok(&args);
}

/// Every file under `dir` (relative path, bytes), sorted.
fn tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
    fn walk(base: &Path, dir: &Path, out: &mut Vec<(String, Vec<u8>)>) {
        for e in fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                let name = p.strip_prefix(base).unwrap().display().to_string();
                out.push((name, fs::read(&p).unwrap()));
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

fn names(tree: &[(String, Vec<u8>)]) -> Vec<&str> {
    tree.iter().map(|(n, _)| n.as_str()).collect()
}

fn shard_dirs(base: &Path, count: usize, extra: &[&str]) -> Vec<PathBuf> {
    (1..=count)
        .map(|k| {
            let dir = base.join(format!("shard-{k}"));
            let spec = format!("{k}/{count}");
            let mut args = vec!["--shard", spec.as_str()];
            args.extend_from_slice(extra);
            run(&dir, &args);
            dir
        })
        .collect()
}

fn merge(dirs: &[PathBuf], out: &Path) -> Output {
    let mut args: Vec<&str> = vec!["merge", "--quiet", "--out", out.to_str().unwrap()];
    args.extend(dirs.iter().map(|d| d.to_str().unwrap()));
    uibo(&args)
}

#[test]
fn shards_merged_in_any_order_equal_the_unsharded_run_byte_for_byte() {
    let tmp = tempfile::tempdir().unwrap();
    let whole = tmp.path().join("whole");
    run(&whole, &["--format", "csv,mcap"]);
    let expected = tree(&whole);
    assert!(names(&expected).contains(&"iterations.csv"));
    assert_eq!(
        names(&expected)
            .iter()
            .filter(|n| n.ends_with(".mcap"))
            .count(),
        6
    );

    // Two shards (trials 0 | 1, 2), given to merge in reverse order.
    let mut dirs = shard_dirs(&tmp.path().join("two"), 2, &["--format", "csv,mcap"]);
    let shard_tree = tree(&dirs[0]);
    assert!(names(&shard_tree).contains(&"shard.toml"));
    assert!(!names(&shard_tree).contains(&"iterations.csv"));
    dirs.reverse();
    let merged = tmp.path().join("merged-2");
    assert!(merge(&dirs, &merged).status.success());
    assert_eq!(names(&tree(&merged)), names(&expected));
    for ((name, got), (_, want)) in tree(&merged).iter().zip(&expected) {
        assert!(got == want, "{name} differs from the unsharded run");
    }

    // More shards than trials: one shard is empty, the merge is still exact.
    let dirs = shard_dirs(&tmp.path().join("four"), 4, &["--format", "csv"]);
    assert!(
        tree(&dirs[0]).iter().all(|(n, _)| !n.contains("trial-")),
        "shard 1/4 of 3 trials holds no trial"
    );
    let merged = tmp.path().join("merged-4");
    assert!(merge(&dirs, &merged).status.success());
    for file in ["iterations.csv", "summary.csv", "config.toml"] {
        assert_eq!(
            fs::read(merged.join(file)).unwrap(),
            fs::read(whole.join(file)).unwrap(),
            "{file}"
        );
    }
    assert!(!merged.join("mcap").exists());
}

#[test]
fn a_shard_resumes_and_merge_refuses_incomplete_or_mismatched_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let dirs = shard_dirs(tmp.path(), 3, &["--format", "csv"]);
    let out = tmp.path().join("out");
    let out_s = out.to_str().unwrap();
    let d: Vec<&str> = dirs.iter().map(|p| p.to_str().unwrap()).collect();

    let err = fails(&["merge", "--out", out_s, d[0], d[2]]);
    assert!(err.contains("missing") && err.contains("2/3"), "{err}");
    let err = fails(&["merge", "--out", out_s, d[0], d[1], d[1], d[2]]);
    assert!(err.contains("shard 2/3 is given twice"), "{err}");
    let err = fails(&["merge", "--out", d[0], d[0], d[1], d[2]]);
    assert!(err.contains("one of the shard folders"), "{err}");
    let plain = tmp.path().join("plain");
    run(&plain, &["--format", "csv"]);
    let err = fails(&["merge", "--out", out_s, d[0], plain.to_str().unwrap()]);
    assert!(err.contains("shard folder"), "{err}");

    // A shard of a different configuration.
    let other = tmp.path().join("other");
    run(
        &other,
        &["--format", "csv", "--shard", "2/3", "--seed", "9"],
    );
    let err = fails(&["merge", "--out", out_s, d[0], other.to_str().unwrap(), d[2]]);
    assert!(err.contains("different configurations"), "{err}");

    // An unfinished shard: its missing part is named; --resume completes it.
    let part = dirs[2].join(".parts/uibo-ducb/trial-2.json");
    fs::remove_file(&part).unwrap();
    let err = fails(&["merge", "--out", out_s, d[0], d[1], d[2]]);
    assert!(
        err.contains("uibo-ducb trial 2") && err.contains("finish"),
        "{err}"
    );
    let err = fails(&[
        "run",
        "--out",
        d[2],
        "--trials",
        "3",
        "--iterations",
        "6",
        "--methods",
        "bo-ducb,uibo-ducb",
        "--quiet",
        "--format",
        "csv",
        "--resume",
        "--shard",
        "1/3",
    ]);
    assert!(
        err.contains("shard 3/3") && err.contains("not shard 1/3"),
        "{err}"
    );
    run(&dirs[2], &["--format", "csv", "--resume", "--shard", "3/3"]);
    assert!(part.is_file());
    assert!(merge(&dirs, &out).status.success());
    let whole = tmp.path().join("whole");
    run(&whole, &["--format", "csv"]);
    assert_eq!(
        fs::read(out.join("iterations.csv")).unwrap(),
        fs::read(whole.join("iterations.csv")).unwrap()
    );
}

#[test]
fn set_overrides_a_config_value_and_names_unknown_keys() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("set");
    run(
        &out,
        &[
            "--format",
            "csv",
            "--set",
            "noise.localisation_std=0.12",
            "--set",
            "trials=9",
        ],
    );
    let config = fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(config.contains("localisation_std = 0.12"), "{config}");
    // --trials (a flag) wins over --set trials.
    assert!(config.contains("trials = 3"), "{config}");
    let err = fails(&[
        "run",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--set",
        "noise.localisaton_std=0.1",
    ]);
    assert!(err.contains("localisaton_std"), "{err}");
}
