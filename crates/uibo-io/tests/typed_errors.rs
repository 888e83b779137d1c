//! Every failure of `uibo-io` is an `Error` variant that says what it concerns (the file, the
//! configuration key and line, the bag topic and sequence) and keeps its cause as `source`:
//! callers (the Python package, a robot-side program) choose by matching, not by reading text.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::error::Error as _;
use std::io::ErrorKind;
use std::path::Path;

use uibo_io::config;
use uibo_io::{Error, results};

#[test]
fn a_missing_config_file_is_an_io_error_with_its_path_and_the_os_error_as_source() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("missing.toml");
    let err = config::load(&path).unwrap_err();
    match &err {
        Error::Io {
            path: p, source, ..
        } => {
            assert_eq!(p, &path);
            assert_eq!(source.kind(), ErrorKind::NotFound);
        }
        other => panic!("{other:?}"),
    }
    // Display is one layer; the OS error follows as the source, and chain() joins them.
    let source = err.source().expect("a source");
    assert!(source.downcast_ref::<std::io::Error>().is_some());
    assert!(!err.to_string().contains(&source.to_string()));
    assert_eq!(err.chain(), format!("{err}: {source}"));
    assert!(matches!(
        config::load(dir.path()).unwrap_err(),
        Error::IsADirectory { .. }
    ));
}

#[test]
fn unknown_names_in_a_configuration_are_config_errors_listing_the_accepted_names_and_the_line() {
    for (text, bad, accepted) in [
        (
            "seed = 1\n[planner]\nhyperparameters = \"learned\"\n",
            "learned",
            &["fixed", "learnt"][..],
        ),
        (
            "[localisation]\nkind = \"gps\"\n",
            "gps",
            &["isotropic", "gps-denied"][..],
        ),
        (
            "[observations]\nmode = \"arrive\"\n",
            "arrive",
            &["arrival", "path"][..],
        ),
        ("[terrain]\nkind = \"perlin\"\n", "perlin", &["rkhs"][..]),
        (
            "methods = [\"bo-es\", \"uibo-magic\"]\n",
            "uibo-magic",
            &["<bo|ubo|uibo>-<ducb|es|ucb|ei>"][..],
        ),
    ] {
        let err = config::parse(text, "x.toml").unwrap_err();
        let Error::Config {
            origin, message, ..
        } = &err
        else {
            panic!("{text}: {err:?}");
        };
        assert_eq!(origin, "x.toml");
        let line = text.lines().position(|l| l.contains(bad)).unwrap() + 1;
        assert!(message.contains(bad), "{message}");
        assert!(message.contains(&format!("line {line}")), "{message}");
        for name in accepted {
            assert!(message.contains(name), "{text}: {message} lacks {name}");
        }
    }
}

#[test]
fn the_names_round_trip_through_toml_as_the_paper_writes_them() {
    // The serialised form of the typed configuration is the one of the stringly-typed one.
    let c = uibo_sim::ExperimentConfig::default();
    let text = config::to_toml(&c).unwrap();
    for line in [
        "methods = [\"bo-ducb\", \"ubo-ducb\", \"uibo-ducb\", \"bo-es\", \"ubo-es\", \"uibo-es\"]",
        "kind = \"rkhs\"",
        "kind = \"isotropic\"",
        "hyperparameters = \"fixed\"",
        "mode = \"arrival\"",
    ] {
        assert!(text.contains(line), "{line} not in\n{text}");
    }
    assert_eq!(config::parse(&text, "round trip").unwrap(), c);
}

#[test]
fn an_out_of_range_value_is_an_invalid_config_naming_the_key() {
    let err = config::resolve(&config::Overrides {
        set: vec!["noise.execution_std=-1".into()],
        ..Default::default()
    })
    .unwrap_err();
    let Error::InvalidConfig { source, .. } = &err else {
        panic!("{err:?}");
    };
    let uibo_sim::Error::InvalidConfig { key, .. } = source else {
        panic!("{source:?}");
    };
    assert_eq!(key, "noise.execution_std");
    let err = config::apply_set(&uibo_sim::ExperimentConfig::default(), "noise.sd=1").unwrap_err();
    let Error::Config { key, message, .. } = err.root() else {
        panic!("{err:?}");
    };
    assert_eq!(key.as_deref(), Some("noise.sd"));
    assert!(message.contains("sd"), "{message}");
}

#[test]
fn a_malformed_results_file_names_its_path_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let header = results::SUMMARY_HEADER.join(",");
    let good = "bo-es,3,1,0,1,0,1,0,1,0,1,0";
    std::fs::write(
        dir.path().join("summary.csv"),
        format!("{header}\n{good}\nbo-es,x,1,0,1,0,1,0,1,0,1,0\n"),
    )
    .unwrap();
    let err = results::read_summary(dir.path()).unwrap_err();
    match &err {
        Error::Malformed { path, line, .. } => {
            assert_eq!(path, &dir.path().join("summary.csv"));
            assert_eq!(*line, Some(3));
        }
        other => panic!("{other:?}"),
    }
    let missing = results::read_summary(&dir.path().join("nothing")).unwrap_err();
    assert_eq!(
        missing.io_error().map(|e| e.kind()),
        Some(ErrorKind::NotFound),
        "{missing:?}"
    );
}

#[test]
fn a_damaged_mcap_file_is_invalid_mcap_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("garbage.mcap");
    std::fs::write(&path, b"\x89MCAP0\r\nnot really").unwrap();
    let err = uibo_io::inspect::inspect(&path, &mut Vec::new()).unwrap_err();
    assert!(
        matches!(&err, Error::InvalidMcap { path: p, .. } if p == &path),
        "{err:?}"
    );
    assert_eq!(err.path(), Some(path.as_path()));
}

#[test]
fn a_bad_bag_message_names_the_bag_topic_and_sequence() {
    use uibo_io::ros2::bag::{BagWriter, MessageKind, OnBadMessage, read_bag};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bag.mcap");
    let mut w = BagWriter::create(&path).unwrap();
    let imu = w.add_topic("/imu", MessageKind::Imu).unwrap();
    w.write(imu, 1, &[0, 1, 0, 0, 1, 2]).unwrap();
    w.finish().unwrap();
    let topics = [("/imu".to_string(), MessageKind::Imu)].into();
    let err = read_bag(&path, &topics, OnBadMessage::Error, |_| Ok(())).unwrap_err();
    match &err {
        Error::Message {
            path: p,
            topic,
            sequence,
            ..
        } => {
            assert_eq!(p, &path);
            assert_eq!(topic, "/imu");
            assert_eq!(*sequence, 1);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn merging_no_shard_folders_is_an_invalid_argument() {
    assert!(matches!(
        uibo_io::run::merge(&[], Path::new("out")).unwrap_err(),
        Error::Invalid { .. }
    ));
}
