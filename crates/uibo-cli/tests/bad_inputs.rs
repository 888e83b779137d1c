//! Bad input at the `uibo` command line, one class per test (the inventory is
//! `docs/inputs.md`): every case exits 1 (a runtime error, with the message on stderr naming
//! the flag, key, file or row) or 2 (a usage error from clap), never panics (101) or aborts.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fs;
use std::path::Path;
use std::process::Command;

/// Runs `uibo args…`; returns the exit code and stderr.
fn uibo(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_uibo"))
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let code = out.status.code().unwrap_or(-1);
    assert!(
        !stderr.contains("panicked"),
        "uibo {args:?} panicked: {stderr}"
    );
    (code, stderr)
}

/// Asserts exit code 1 and that stderr holds every one of `needles`.
fn fails_naming(args: &[&str], needles: &[&str]) {
    let (code, stderr) = uibo(args);
    assert_eq!(code, 1, "uibo {args:?}: {stderr}");
    for n in needles {
        assert!(stderr.contains(n), "uibo {args:?}: {n:?} not in {stderr}");
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `uibo run` with the configuration file `text`, into `out`.
fn run_config(dir: &Path, name: &str, text: &[u8], needles: &[&str]) {
    let path = dir.join(name);
    fs::write(&path, text).unwrap();
    let out = dir.join(format!("{name}.out"));
    fails_naming(
        &["run", "--config", s(&path), "--out", s(&out), "--quiet"],
        needles,
    );
}

#[test]
fn run_config_files_that_are_missing_directories_or_not_text_name_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("o");
    fails_naming(
        &["run", "--config", s(tmp.path()), "--out", s(&out)],
        &["is a directory, expected a TOML file"],
    );
    fails_naming(
        &[
            "run",
            "--config",
            s(&tmp.path().join("missing.toml")),
            "--out",
            s(&out),
        ],
        &["reading config", "missing.toml"],
    );
    run_config(
        tmp.path(),
        "binary.toml",
        &[0xff, 0xfe, 0x00, 0x9f, b'\n'],
        &["reading config", "binary.toml", "UTF-8"],
    );
    run_config(
        tmp.path(),
        "truncated.toml",
        b"trials = 2\n[noise\n",
        &["truncated.toml", "line 2"],
    );
}

#[test]
fn run_config_values_of_the_wrong_type_or_out_of_range_name_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    run_config(
        dir,
        "type.toml",
        b"trials = \"many\"\n",
        &["type.toml", "trials"],
    );
    run_config(
        dir,
        "array.toml",
        b"[domain]\nlower = 0.0\n",
        &["array.toml", "lower"],
    );
    run_config(
        dir,
        "unknown.toml",
        b"[metrics]\ngird = 50\n",
        &["unknown.toml", "gird", "line 2"],
    );
    run_config(
        dir,
        "nan.toml",
        b"[noise]\nexecution_std = nan\n",
        &["invalid config value noise.execution_std = NaN"],
    );
    run_config(
        dir,
        "inf.toml",
        b"[terrain]\nlengthscale = inf\n",
        &["terrain.lengthscale = inf"],
    );
    run_config(
        dir,
        "negative.toml",
        b"[noise]\nlocalisation_std = -0.1\n",
        &[
            "noise.localisation_std = -0.1",
            "must be finite and \u{2265} 0",
        ],
    );
    run_config(
        dir,
        "empty-domain.toml",
        b"[domain]\nlower = [0.0, 0.5]\nupper = [1.0, 0.5]\n",
        &["domain[1]", "empty or degenerate"],
    );
    run_config(
        dir,
        "no-dimension.toml",
        b"[domain]\nlower = []\nupper = []\n",
        &["domain.lower", "at least one dimension"],
    );
    run_config(
        dir,
        "dimension.toml",
        b"[domain]\nlower = [0.0, 0.0]\nupper = [1.0]\n",
        &["domain.upper", "has 1 entries but domain.lower has 2"],
    );
    run_config(
        dir,
        "zone.toml",
        b"[localisation]\nkind = \"gps-denied\"\nzones = [{ lower = [0.0], upper = [1.0] }]\n",
        &["localisation.zones[0]", "dimension"],
    );
    run_config(
        dir,
        "methods.toml",
        b"methods = []\n",
        &["methods", "at least one method"],
    );
    run_config(
        dir,
        "grid.toml",
        b"[metrics]\ngrid = 1\n",
        &["metrics.grid = 1"],
    );
}

#[test]
fn run_flags_out_of_range_name_the_flag_or_key() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("o");
    let run = |extra: &[&str], needles: &[&str]| {
        let mut args = vec!["run", "--out", s(&out), "--quiet"];
        args.extend_from_slice(extra);
        fails_naming(&args, needles);
    };
    run(&["--trials", "0"], &["trials = 0", "must be \u{2265} 1"]);
    run(&["--methods", "bo-pi"], &["methods[0]", "\"bo-pi\""]);
    run(
        &["--methods", "bo-es,bo-es"],
        &["methods[1]", "listed twice"],
    );
    run(
        &["--trials", "1", "--iterations", "1", "--jobs", "0"],
        &["--jobs must be \u{2265} 1"],
    );
    run(
        &["--set", "noise.execution_std=-1"],
        &["noise.execution_std = -1"],
    );
    run(&["--set", "noise.execution_std"], &["expected KEY=VALUE"]);
    run(
        &["--set", "noise.nonsense=1"],
        &["--set noise.nonsense=1", "nonsense"],
    );
    run(&["--set", "trials=\"x\""], &["--set trials=\"x\""]);
    // usage errors: wrong types and values clap can check itself
    for extra in [
        &["--trials", "-1"][..],
        &["--trials", "1.5"],
        &["--seed", "-1"],
        &["--jobs", "many"],
        &["--format", "xml"],
        &["--shard", "3/2"],
        &["--no-such-flag"],
    ] {
        let mut args = vec!["run", "--out", s(&out)];
        args.extend_from_slice(extra);
        let (code, stderr) = uibo(&args);
        assert_eq!(code, 2, "uibo {args:?}: {stderr}");
    }
}

#[test]
fn inspect_and_table_and_plot_name_the_missing_or_wrong_file() {
    let tmp = tempfile::tempdir().unwrap();
    fails_naming(
        &["inspect", s(tmp.path())],
        &["is a directory, expected an MCAP file"],
    );
    fails_naming(
        &["inspect", s(&tmp.path().join("missing.mcap"))],
        &["cannot read", "missing.mcap"],
    );
    let garbage = tmp.path().join("garbage.mcap");
    fs::write(
        &garbage,
        b"\x89MCAP0\r\n\x01\xff\xff\xff\xff\xff\xff\xff\x7f",
    )
    .unwrap();
    fails_naming(
        &["inspect", s(&garbage)],
        &["garbage.mcap is not a valid MCAP file"],
    );
    fails_naming(&["table", s(tmp.path())], &["summary.csv"]);
    fs::write(tmp.path().join("summary.csv"), b"method,rmse\nbo,1\n").unwrap();
    fails_naming(
        &["table", s(tmp.path())],
        &["summary.csv", "unexpected header"],
    );
    fails_naming(&["plot", s(tmp.path())], &["config.toml"]);
}

/// `uibo replay` flags and files: the settings and the validation file are checked before the
/// bag is read.
#[test]
fn replay_bad_bags_settings_and_validation_files_name_what_is_wrong() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let out = dir.join("o");
    let replay = |bag: &Path, extra: &[&str], needles: &[&str]| {
        let mut args = vec![
            "replay",
            s(bag),
            "--imu-topic",
            "/imu",
            "--pose-topic",
            "/odom",
            "--out",
            s(&out),
            "--quiet",
        ];
        args.extend_from_slice(extra);
        fails_naming(&args, needles);
    };
    let missing = dir.join("missing.mcap");
    replay(&missing, &[], &["cannot open bag", "missing.mcap"]);
    replay(dir, &[], &["is a directory, expected an MCAP bag file"]);
    let garbage = dir.join("garbage.mcap");
    fs::write(&garbage, b"this is not an MCAP file").unwrap();
    replay(&garbage, &[], &["cannot read MCAP bag", "garbage.mcap"]);
    fs::write(&garbage, b"").unwrap();
    replay(&garbage, &[], &["cannot read MCAP bag", "garbage.mcap"]);

    replay(&missing, &["--window", "0"], &["vibration.window = 0"]);
    replay(
        &missing,
        &["--rate-hz", "nan"],
        &["vibration.rate_hz = NaN"],
    );
    replay(&missing, &["--rate-hz=-2"], &["vibration.rate_hz = -2"]);
    replay(
        &missing,
        &["--min-speed", "1", "--max-speed", "0.5"],
        &["vibration.max_speed", "min_speed"],
    );
    replay(
        &missing,
        &["--gravity", "inf"],
        &["vibration.gravity = inf"],
    );
    fails_naming(
        &[
            "replay",
            s(&missing),
            "--imu-topic",
            "/imu",
            "--pose-topic",
            "/imu",
        ],
        &["--imu-topic and --pose-topic are both /imu"],
    );

    let validation = |name: &str, text: &[u8], needles: &[&str]| {
        let path = dir.join(name);
        fs::write(&path, text).unwrap();
        replay(&missing, &["--validation", s(&path)], needles);
    };
    validation(
        "v1.csv",
        b"x,y\n0,0\n",
        &["v1.csv", "no column \"vibration\""],
    );
    validation(
        "v2.csv",
        b"x,y,vibration\n",
        &["v2.csv", "no validation rows"],
    );
    validation(
        "v3.csv",
        b"x,y,vibration\n0,0,1\n0,nan,1\n",
        &["v3.csv line 3: y is not finite"],
    );
    validation("v4.csv", b"x,y,vibration\n0,0,1\n0,0\n", &["v4.csv line 3"]);
    validation(
        "v5.csv",
        b"x,y,vibration\n0,0,rough\n",
        &["v5.csv line 2: vibration \"rough\" is not a number"],
    );
    validation("v6.csv", b"", &["v6.csv", "no column \"x\""]);
    validation("v7.csv", &[0xff, 0xfe, b',', b'\n'], &["v7.csv"]);
    replay(
        &missing,
        &["--validation", s(dir)],
        &["is a directory, expected a CSV file"],
    );
    replay(
        &missing,
        &["--validation", s(&dir.join("nope.csv"))],
        &["cannot read validation file", "nope.csv"],
    );
}

#[test]
fn simulate_bag_flags_out_of_range_name_the_flag() {
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("b.mcap");
    fails_naming(
        &["simulate-bag", "--out", s(&bag), "--lanes", "0"],
        &["--lanes must be at least 1"],
    );
    fails_naming(
        &["simulate-bag", "--out", s(&bag), "--config", s(tmp.path())],
        &["is a directory, expected a TOML file"],
    );
}

/// `VibrationEstimator::new` used to preallocate `window` samples, so `--window
/// 18446744073709551615` panicked with "capacity overflow" (exit 101) and `--window
/// 1099511627776` aborted on a failed 8 TiB allocation (exit 134).
#[test]
fn replay_a_huge_window_is_an_error_or_runs_but_never_crashes() {
    for window in ["18446744073709551615", "1099511627776"] {
        let (code, stderr) = uibo(&[
            "replay",
            "missing.mcap",
            "--imu-topic",
            "/imu",
            "--pose-topic",
            "/odom",
            "--window",
            window,
        ]);
        assert_eq!(code, 1, "--window {window}: {stderr}");
    }
}

#[test]
fn a_file_where_a_folder_is_expected_and_out_of_range_replay_settings_are_named_up_front() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("summary.csv");
    fs::write(&file, "method,trials\n").unwrap();
    for command in ["table", "plot"] {
        let (code, stderr) = uibo(&[command, file.to_str().unwrap()]);
        assert_eq!(code, 1, "{command}: {stderr}");
        assert!(
            stderr.contains("is a file, expected a results folder"),
            "{command}: {stderr}"
        );
    }
    let run = tmp.path().join("run");
    let (code, stderr) = uibo(&[
        "run",
        "--out",
        run.to_str().unwrap(),
        "--trials",
        "1",
        "--iterations",
        "2",
        "--quiet",
        "--format",
        "csv",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let (code, stderr) = uibo(&["plot", run.to_str().unwrap(), "--trial", "5"]);
    assert_eq!(code, 1);
    assert!(
        stderr.contains("trial 5 is not in iterations.csv (trials there: 0)"),
        "{stderr}"
    );
    // Replay settings are checked before the bag is opened (the bag here does not exist).
    for (flag, value, named) in [
        ("--learn-max", "1", "--learn-max must be at least 2"),
        (
            "--restarts",
            "100000000000",
            "--restarts must be at most 1000",
        ),
        ("--grid", "0", "--grid needs 2 to 4096"),
        ("--grid", "1", "--grid needs 2 to 4096"),
        ("--grid", "5000", "--grid needs 2 to 4096"),
    ] {
        let (code, stderr) = uibo(&[
            "replay",
            "missing.mcap",
            "--imu-topic",
            "/imu",
            "--pose-topic",
            "/odom",
            flag,
            value,
        ]);
        assert_eq!(code, 1, "{flag} {value}: {stderr}");
        assert!(stderr.contains(named), "{flag} {value}: {stderr}");
    }
}
