//! The `uibo-node` binary at the process boundary: configuration in, exit codes and messages
//! out. (Its DDS behaviour is tested against Cyclone DDS in python/tests/test_node.py, which runs
//! this binary; having a test here also makes `cargo test --workspace` build it.)

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

fn node() -> Command {
    Command::new(env!("CARGO_BIN_EXE_uibo-node"))
}

#[test]
fn print_config_prints_the_embedded_file() {
    let out = node().arg("--print-config").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let file = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/node.toml")).unwrap();
    assert_eq!(text, file);
}

#[test]
fn a_bad_configuration_exits_2_naming_the_key_before_touching_the_network() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("node.toml");
    std::fs::write(&path, "[mission]\ngoal_tolerance = -1.0\n").unwrap();
    let out = node().arg("--config").arg(&path).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("mission.goal_tolerance") && err.contains("node.toml"),
        "{err}"
    );
    std::fs::write(
        &path,
        "[topics.imu]\nname = \"/imu\"\nqos = { reliable = true }\n",
    )
    .unwrap();
    let out = node().arg("--config").arg(&path).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("transient_local") || err.contains("missing field"),
        "{err}"
    );
    let out = node()
        .arg("--config")
        .arg(dir.path().join("missing.toml"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8(out.stderr)
            .unwrap()
            .contains("missing.toml")
    );
}

#[test]
fn a_bad_session_to_resume_is_an_error_naming_the_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("node.toml");
    std::fs::write(&config, "[ros]\nnetwork = \"loopback\"\ndomain = 77\n").unwrap();
    std::fs::write(
        dir.path().join("observations.csv"),
        "t,x,y,cov_xx,cov_xy,cov_yy,vibration\n1,2,3,0.1,0,0.1,0.5\n1,2,3,0.1,0,oops,0.5\n",
    )
    .unwrap();
    let out = node()
        .arg("--config")
        .arg(&config)
        .arg("--resume")
        .arg(dir.path())
        .arg("--out")
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("observations.csv") && err.contains("line 3"),
        "{err}"
    );
    assert!(!dir.path().join("out").exists(), "nothing written");
}
