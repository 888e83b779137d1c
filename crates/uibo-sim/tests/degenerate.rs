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

#[test]
fn counts_past_their_bounds_are_refused_naming_the_key_and_the_bound() {
    use uibo_sim::config::{MAX_CENTRES, MAX_GRID, MAX_ITERATIONS, MAX_TRIALS, MAX_WINDOW};
    type Set = fn(&mut ExperimentConfig, usize);
    let cases: [(&str, usize, Set); 5] = [
        ("trials", MAX_TRIALS, |c, v| c.trials = v),
        ("iterations", MAX_ITERATIONS, |c, v| c.iterations = v),
        ("terrain.centres", MAX_CENTRES, |c, v| c.terrain.centres = v),
        ("metrics.grid", MAX_GRID, |c, v| c.metrics.grid = v),
        ("observations.window", MAX_WINDOW, |c, v| {
            c.observations.window = v
        }),
    ];
    for (key, max, set) in cases {
        let mut config = ExperimentConfig::default();
        set(&mut config, max);
        config.validate().unwrap();
        for too_many in [max + 1, usize::MAX] {
            set(&mut config, too_many);
            let err = config.validate().unwrap_err().to_string();
            assert!(
                err.contains(key) && err.contains(&format!("≤ {max}")),
                "{err}"
            );
        }
    }
}
