//! Degenerate experiment domains are refused with the axis named, before any trial runs.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use uibo_sim::{Domain, ExperimentConfig};

#[test]
fn empty_flat_inverted_and_infinite_domains_are_typed_errors_naming_the_axis() {
    for (lower, upper, named) in [
        (vec![], vec![], "domain.lower"),
        (vec![0.0, 0.0], vec![1.0], "domain.upper"),
        (vec![0.0, 0.5], vec![1.0, 0.5], "domain[1]"),
        (vec![1.0, 0.0], vec![0.0, 1.0], "domain[0]"),
        (vec![0.0, 0.0], vec![f64::INFINITY, 1.0], "domain[0]"),
        (vec![0.0, f64::NAN], vec![1.0, 1.0], "domain[1]"),
    ] {
        let err = Domain::new(&lower, &upper).unwrap_err().to_string();
        assert!(err.contains(named), "{lower:?}..{upper:?}: {err}");
        let mut config = ExperimentConfig::default();
        config.domain.lower = lower.clone();
        config.domain.upper = upper.clone();
        let err = config.validate().unwrap_err().to_string();
        assert!(err.contains(named), "validate {lower:?}..{upper:?}: {err}");
    }
}
