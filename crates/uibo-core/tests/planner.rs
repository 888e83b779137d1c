//! The ask/tell planner at its public API: method and acquisition by name, incremental
//! posterior, relearning policy, determinism, and path-aware safety.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use nalgebra::DMatrix;
use uibo_core::acq_optim::{AcqOptimOptions, maximize};
use uibo_core::acquisition::{Acquisition, Lcb, QueryModel};
use uibo_core::planner::{AcquisitionKind, Method, RelearnPolicy, SparseSwitch};
use uibo_core::safety::SafetyMode;
use uibo_core::sparse::{DEFAULT_SPACING, InducingGrid, SparseGp};
use uibo_core::surrogate::Surrogate;
use uibo_core::{
    Error, Gp, GpParams, Inputs, LearnOptions, Planner, PlannerConfig, SafetyOptions,
    SquaredExponential,
};

fn gp() -> Gp<SquaredExponential> {
    GpParams::new(SquaredExponential::isotropic(2, 0.1, 1.0).unwrap(), 0.1)
        .with_mean(3.0)
        .check()
        .unwrap()
}

fn unit() -> Vec<(f64, f64)> {
    vec![(0.0, 1.0), (0.0, 1.0)]
}

fn terrain(x: &[f64]) -> f64 {
    3.0 + (6.0 * x[0]).sin() * (4.0 * x[1]).cos()
}

/// Drives `steps` iterations: go to the target exactly, observe with localisation variance 0.07².
fn drive(planner: &mut Planner<SquaredExponential>, steps: usize) -> Vec<Vec<f64>> {
    let mut estimate = vec![0.5, 0.5];
    let cov = DMatrix::from_diagonal_element(2, 2, 0.0049);
    let mut targets = Vec::new();
    for _ in 0..steps {
        let s = planner.suggest(&estimate).unwrap();
        assert!(s.safe && s.value.is_finite());
        assert!(s.target.iter().all(|v| (0.0..=1.0).contains(v)));
        planner
            .observe_with_covariance(&s.target, &cov, terrain(&s.target))
            .unwrap();
        estimate = s.target.clone();
        targets.push(s.target);
    }
    targets
}

#[test]
fn planner_is_send_and_sync() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<Planner<SquaredExponential>>();
}

#[test]
fn methods_and_acquisitions_are_chosen_by_name_and_unknown_names_are_errors() {
    for m in ["bo", "ubo", "uibo"] {
        assert_eq!(m.parse::<Method>().unwrap().to_string(), m);
    }
    for a in ["ducb", "es", "ucb", "ei"] {
        assert_eq!(a.parse::<AcquisitionKind>().unwrap().to_string(), a);
    }
    assert_eq!(
        "lcb".parse::<AcquisitionKind>().unwrap(),
        AcquisitionKind::Ucb
    );
    let err = "gp-ucb".parse::<Method>().unwrap_err();
    assert!(matches!(err, Error::UnknownName { ref got, .. } if got == "gp-ucb"));
    // The message lists the accepted names.
    assert_eq!(
        err.to_string(),
        r#"unknown method "gp-ucb"; expected one of bo, ubo, uibo"#
    );
    assert_eq!(
        "pi".parse::<AcquisitionKind>().unwrap_err().to_string(),
        r#"unknown acquisition "pi"; expected one of ducb, es, ucb, lcb, ei"#
    );
    assert!(matches!(
        PlannerConfig::new(gp(), unit()).with_acquisition_name("pi"),
        Err(Error::UnknownName { .. })
    ));
}

#[test]
fn every_method_and_acquisition_drives_a_loop_inside_the_box() {
    for m in ["bo", "ubo", "uibo"] {
        for a in ["ducb", "es", "ucb", "ei"] {
            let config = PlannerConfig::new(gp(), unit())
                .with_method_name(m)
                .unwrap()
                .with_acquisition_name(a)
                .unwrap();
            let mut planner = Planner::new(config).unwrap();
            let targets = drive(&mut planner, 8);
            // the first observation is where the robot stands
            assert_eq!(targets[0], vec![0.5, 0.5]);
            assert_eq!(planner.len(), 8);
        }
    }
}

#[test]
fn first_suggestion_is_the_current_estimate_clipped_to_the_box() {
    let planner = Planner::new(PlannerConfig::new(gp(), unit())).unwrap();
    assert_eq!(planner.suggest(&[1.3, 0.2]).unwrap().target, vec![1.0, 0.2]);
}

#[test]
fn bo_posterior_uses_input_means_and_uibo_posterior_keeps_their_covariances() {
    // Independent reference: a fresh fit on the view of the data each method should see.
    for method in [Method::Bo, Method::Uibo] {
        let mut planner =
            Planner::new(PlannerConfig::new(gp(), unit()).with_method(method)).unwrap();
        drive(&mut planner, 12);
        let (inputs, z) = planner.observations();
        assert!(!inputs.all_points());
        let view = if method == Method::Bo {
            inputs.to_points()
        } else {
            inputs.clone()
        };
        let refit = gp().fit(&view, z).unwrap();
        let q = Inputs::from_points(&DMatrix::from_row_slice(
            3,
            2,
            &[0.1, 0.2, 0.5, 0.5, 0.9, 0.7],
        ))
        .unwrap();
        let a = planner.posterior().unwrap().predict(&q).unwrap();
        let b = refit.predict(&q).unwrap();
        assert!((&a.mean - &b.mean).abs().max() < 1e-9);
        assert!((&a.latent_variance - &b.latent_variance).abs().max() < 1e-9);
    }
}

#[test]
fn ducb_suggestion_is_the_optimum_of_the_same_acquisition_built_by_hand() {
    let mut planner =
        Planner::new(PlannerConfig::new(gp(), unit()).with_method(Method::Bo)).unwrap();
    drive(&mut planner, 6);
    let estimate = [0.3, 0.7];
    let s = planner.suggest(&estimate).unwrap();
    let post = planner.posterior().unwrap();
    let acq = Acquisition::new(post, Lcb { kappa: 10.0 }, QueryModel::Point)
        .unwrap()
        .with_distance(&estimate, 1.0)
        .unwrap();
    let direct = maximize(
        &acq,
        &unit(),
        &[estimate.to_vec()],
        &AcqOptimOptions::default(),
    )
    .unwrap();
    assert_eq!(s.target, direct.x);
    assert!((acq.value(&s.target).unwrap() - s.value).abs() < 1e-12);
}

#[test]
fn same_seed_gives_the_same_run_and_another_seed_a_different_candidate_set() {
    let run = |seed| {
        let mut p = Planner::new(PlannerConfig::new(gp(), unit()).with_seed(seed)).unwrap();
        drive(&mut p, 6)
    };
    assert_eq!(run(4), run(4));
    // Not a strict requirement of the method, but a different shift should change something.
    assert_ne!(run(4), run(5));
}

#[test]
fn relearning_every_n_observations_changes_the_hyperparameters_and_fixed_ones_stay() {
    let options = LearnOptions::for_gp(&gp()).with_restarts(1, 0);
    let config = PlannerConfig::new(gp(), unit()).with_learning(options, RelearnPolicy::Every(5));
    let mut planner = Planner::new(config).unwrap();
    drive(&mut planner, 4);
    assert_eq!(planner.gp().log_params(), gp().log_params());
    drive(&mut planner, 1);
    assert_ne!(planner.gp().log_params(), gp().log_params());
    assert_eq!(
        planner.posterior().unwrap().log_params(),
        planner.gp().log_params()
    );

    let mut fixed = Planner::new(PlannerConfig::new(gp(), unit())).unwrap();
    drive(&mut fixed, 5);
    assert!(fixed.relearn().unwrap().is_none());
    assert_eq!(fixed.gp().log_params(), gp().log_params());
}

#[test]
fn invalid_observations_are_rejected_and_leave_the_planner_unchanged() {
    let mut planner = Planner::new(PlannerConfig::new(gp(), unit())).unwrap();
    planner.observe(&[0.2, 0.2], 3.0).unwrap();
    assert!(matches!(
        planner.observe(&[0.2, 0.2], f64::NAN),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        planner.observe(&[0.2], 3.0),
        Err(Error::DimensionMismatch { .. })
    ));
    let bad = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
    assert!(matches!(
        planner.observe_with_covariance(&[0.2, 0.2], &bad, 3.0),
        Err(Error::NotPositiveSemiDefinite { .. })
    ));
    assert_eq!(planner.len(), 1);
    assert_eq!(planner.posterior().unwrap().len(), 1);
    assert!(matches!(
        Planner::new(PlannerConfig::new(gp(), vec![(0.0, 1.0)])),
        Err(Error::DimensionMismatch { .. })
    ));
}

#[test]
fn every_invalid_setting_is_refused_at_construction_with_its_name() {
    type Edit = Box<dyn Fn(PlannerConfig<SquaredExponential>) -> PlannerConfig<SquaredExponential>>;
    let base = || PlannerConfig::new(gp(), unit());
    let safety = |edit: fn(&mut SafetyOptions)| {
        let mut s = SafetyOptions::forbid(3.0);
        edit(&mut s);
        s
    };
    let cases: Vec<(&str, Edit)> = vec![
        (
            "bounds",
            Box::new(|c| PlannerConfig {
                bounds: vec![],
                ..c
            }),
        ),
        (
            "bounds",
            Box::new(|c| PlannerConfig {
                bounds: vec![(0.0, 1.0); 3],
                ..c
            }),
        ),
        (
            "bounds of coordinate 1",
            Box::new(|c| PlannerConfig {
                bounds: vec![(0.0, 1.0), (1.0, 0.5)],
                ..c
            }),
        ),
        (
            "lower bound",
            Box::new(|c| PlannerConfig {
                bounds: vec![(f64::NAN, 1.0), (0.0, 1.0)],
                ..c
            }),
        ),
        (
            "upper bound",
            Box::new(|c| PlannerConfig {
                bounds: vec![(0.0, 1.0), (0.0, f64::INFINITY)],
                ..c
            }),
        ),
        ("kappa", Box::new(|c| PlannerConfig { kappa: -1.0, ..c })),
        (
            "kappa",
            Box::new(|c| PlannerConfig {
                kappa: f64::NAN,
                ..c
            }),
        ),
        ("gamma", Box::new(|c| PlannerConfig { gamma: -0.5, ..c })),
        (
            "gamma",
            Box::new(|c| PlannerConfig {
                gamma: f64::INFINITY,
                ..c
            }),
        ),
        ("xi", Box::new(|c| PlannerConfig { xi: -0.01, ..c })),
        (
            "query_covariance",
            Box::new(|c| c.with_query_variance(-0.01)),
        ),
        (
            "query_covariance",
            Box::new(|c| c.with_query_variance(f64::NAN)),
        ),
        (
            "query_covariance",
            Box::new(|c| PlannerConfig {
                query_covariance: DMatrix::zeros(3, 3),
                ..c
            }),
        ),
        (
            "query_covariance",
            Box::new(|c| PlannerConfig {
                query_covariance: DMatrix::from_row_slice(2, 2, &[0.01, 0.005, 0.0, 0.01]),
                ..c
            }),
        ),
        (
            "unscented_k",
            Box::new(|c| PlannerConfig {
                unscented_k: -2.0,
                ..c
            }),
        ),
        (
            "unscented_k",
            Box::new(|c| PlannerConfig {
                unscented_k: f64::NAN,
                ..c
            }),
        ),
        (
            "relearn policy",
            Box::new(|c| c.with_learning(LearnOptions::for_gp(&gp()), RelearnPolicy::Every(0))),
        ),
        (
            "max_evaluations",
            Box::new(|c| {
                let learn = LearnOptions {
                    max_evaluations: 0,
                    ..LearnOptions::for_gp(&gp())
                };
                c.with_learning(learn, RelearnPolicy::Never)
            }),
        ),
        (
            "f_tolerance",
            Box::new(|c| {
                let learn = LearnOptions::for_gp(&gp()).with_f_tolerance(f64::NAN);
                c.with_learning(learn, RelearnPolicy::Never)
            }),
        ),
        (
            "hyperparameter bounds",
            Box::new(|c| {
                let learn = LearnOptions {
                    bounds: vec![(0.1, 1.0)],
                    ..LearnOptions::for_gp(&gp())
                };
                c.with_learning(learn, RelearnPolicy::Every(5))
            }),
        ),
        (
            "bounds of hyperparameter 2",
            Box::new(|c| {
                let learn = LearnOptions::for_gp(&gp())
                    .bound(&gp(), "signal_std", 2.0, 1.0)
                    .unwrap();
                c.with_learning(learn, RelearnPolicy::Every(5))
            }),
        ),
        (
            "optimiser candidates",
            Box::new(|c| {
                let mut c = c;
                c.optimiser.candidates = 0;
                c
            }),
        ),
        (
            "gradient_tolerance",
            Box::new(|c| {
                let mut c = c;
                c.optimiser.local.gradient_tolerance = f64::NAN;
                c
            }),
        ),
        (
            "f_tolerance",
            Box::new(|c| {
                let mut c = c;
                c.optimiser.local.f_tolerance = -1e-12;
                c
            }),
        ),
        (
            "safety threshold",
            Box::new(move |c| c.with_safety(safety(|s| s.threshold = f64::NAN))),
        ),
        (
            "safety beta",
            Box::new(move |c| c.with_safety(safety(|s| s.beta = -1.0))),
        ),
        (
            "safety samples",
            Box::new(move |c| c.with_safety(safety(|s| s.samples = 0))),
        ),
        (
            "safety penalty weight",
            Box::new(move |c| {
                c.with_safety(safety(|s| s.mode = SafetyMode::Penalty { weight: -1.0 }))
            }),
        ),
    ];
    for (name, edit) in &cases {
        for method in [Method::Bo, Method::Ubo, Method::Uibo] {
            let config = edit(base().with_method(method));
            let err = config.clone().check().expect_err(name);
            assert!(
                err.to_string().contains(name),
                "{method}: the error for {name} does not name it: {err}"
            );
            assert!(!matches!(err, Error::Numerical { .. }), "{name}: {err}");
            // (compared as text: a NaN value is not equal to itself)
            let again = Planner::new(config).unwrap_err().to_string();
            assert_eq!(again, err.to_string(), "{name}");
        }
    }
    // Every field's default passes, and a checked configuration starts the same planner.
    let checked = base().with_seed(3).check().unwrap();
    assert_eq!(checked.config(), &base().with_seed(3));
    assert_eq!(checked.clone().into_config(), base().with_seed(3));
    let mut a = Planner::from_checked(checked);
    let mut b = Planner::new(base().with_seed(3)).unwrap();
    assert_eq!(drive(&mut a, 6), drive(&mut b, 6));
}

/// Observations of a wall of high vibration (7) along x = 0.5, a medium area (3.5) on the left
/// where the robot is, and a smooth low area (1) on the right.
fn walled_planner(method: Method, safety: Option<SafetyOptions>) -> Planner<SquaredExponential> {
    let mut config = PlannerConfig::new(gp(), unit()).with_method(method);
    config.kappa = 1.0;
    config.gamma = 0.5;
    if let Some(s) = safety {
        config = config.with_safety(s);
    }
    let mut planner = Planner::new(config).unwrap();
    let cov = DMatrix::from_diagonal_element(2, 2, 0.0004);
    for i in 0..=20 {
        let y = i as f64 / 20.0;
        for x in [0.45, 0.5, 0.55] {
            planner.observe_with_covariance(&[x, y], &cov, 7.0).unwrap();
        }
        for x in [0.05, 0.15, 0.25, 0.35] {
            planner.observe_with_covariance(&[x, y], &cov, 3.5).unwrap();
        }
        for x in [0.65, 0.75, 0.85, 0.95] {
            planner.observe_with_covariance(&[x, y], &cov, 1.0).unwrap();
        }
    }
    planner
}

#[test]
fn safe_planner_never_routes_through_the_wall_while_plain_ducb_does() {
    // Every straight path from the left (x < 0.45) to a target with x > 0.45 crosses the wall,
    // which spans the whole height of the box. Threshold 6 with β = 2 sits between the medium
    // area (mean ≈ 3.5; its bound is ≈ 5.2 for UIBO, whose query N(x, 0.1² I) keeps the
    // variance of f over the location spread) and the wall (≈ 7).
    for method in [Method::Bo, Method::Ubo, Method::Uibo] {
        let plain = walled_planner(method, None);
        let safe = walled_planner(method, Some(SafetyOptions::forbid(6.0)));
        for estimate in [[0.2, 0.5], [0.1, 0.1], [0.3, 0.9], [0.4, 0.3]] {
            let p = plain.suggest(&estimate).unwrap();
            assert!(
                p.target[0] > 0.55,
                "{method:?}: plain DUCB from {estimate:?} should cross, went to {:?}",
                p.target
            );
            let s = safe.suggest(&estimate).unwrap();
            assert!(
                s.safe && s.risk.unwrap() <= 6.0,
                "{method:?} {estimate:?} {s:?}"
            );
            assert!(
                s.target[0] < 0.45,
                "{method:?}: safe planner from {estimate:?} routed through the wall to {:?}",
                s.target
            );
        }
    }
}

#[test]
fn when_no_path_is_safe_the_least_risky_target_is_returned_and_flagged() {
    let planner = walled_planner(Method::Bo, Some(SafetyOptions::forbid(0.0)));
    let s = planner.suggest(&[0.2, 0.5]).unwrap();
    assert!(!s.safe);
    let risk = s.risk.unwrap();
    assert!(risk > 0.0);
    // the least risky path stays out of the wall: its risk is well below the wall's 7
    assert!(risk < 5.0 && s.target[0] < 0.45, "{s:?}");
}

fn sparse_above(above: usize) -> Option<SparseSwitch> {
    Some(SparseSwitch {
        above,
        ..SparseSwitch::default()
    })
}

/// Independent reference: the sparse GP built by hand from the planner's observations on the
/// grid the switch documents; the suggestion is the optimum of the same acquisition on it.
#[test]
fn above_the_sparse_threshold_the_planner_reads_a_sparse_gp_of_every_observation() {
    let config = PlannerConfig::new(gp(), unit())
        .with_method(Method::Bo)
        .with_sparse(sparse_above(20));
    let mut planner = Planner::new(config).unwrap();
    drive(&mut planner, 20);
    assert!(planner.posterior().unwrap().exact().is_some());
    drive(&mut planner, 15);
    let sparse = planner
        .posterior()
        .unwrap()
        .sparse()
        .expect("sparse above 20 observations");
    assert_eq!(sparse.len(), 35);
    let (inputs, z) = planner.observations();
    let grid = InducingGrid::covering(&unit(), &[0.1, 0.1], DEFAULT_SPACING).unwrap();
    let kernel = SquaredExponential::isotropic(2, 0.1, 1.0).unwrap();
    let mut by_hand = SparseGp::on_grid(kernel, 0.1, 3.0, grid).unwrap();
    by_hand.add_all(&inputs.to_points(), z).unwrap();
    let q = Inputs::from_points(&DMatrix::from_row_slice(
        3,
        2,
        &[0.1, 0.2, 0.5, 0.5, 0.9, 0.7],
    ))
    .unwrap();
    let a = Surrogate::predict(sparse, &q).unwrap();
    let b = Surrogate::predict(&by_hand, &q).unwrap();
    assert!((&a.mean - &b.mean).abs().max() < 1e-12);
    assert!((&a.latent_variance - &b.latent_variance).abs().max() < 1e-12);

    let estimate = [0.3, 0.7];
    let s = planner.suggest(&estimate).unwrap();
    let acq = Acquisition::new(&by_hand, Lcb { kappa: 10.0 }, QueryModel::Point)
        .unwrap()
        .with_distance(&estimate, 1.0)
        .unwrap();
    let direct = maximize(
        &acq,
        &unit(),
        &[estimate.to_vec()],
        &AcqOptimOptions::default(),
    )
    .unwrap();
    assert!(
        s.target
            .iter()
            .zip(&direct.x)
            .all(|(a, b)| (a - b).abs() < 1e-9),
        "{:?} vs {:?}",
        s.target,
        direct.x
    );
    assert!((acq.value(&s.target).unwrap() - s.value).abs() < 1e-9);
}

#[test]
fn relearning_the_sparse_gp_raises_its_bound_and_the_grid_follows_the_lengthscale() {
    let options = LearnOptions::for_gp(&gp()).with_restarts(1, 0);
    let config = PlannerConfig::new(gp(), unit())
        .with_sparse(sparse_above(20))
        .with_learning(options, RelearnPolicy::Never);
    let mut planner = Planner::new(config).unwrap();
    drive(&mut planner, 40);
    let before = planner
        .posterior()
        .unwrap()
        .sparse()
        .unwrap()
        .bound()
        .unwrap();
    let report = planner.relearn().unwrap().expect("learning is on");
    assert!(
        report.log_marginal_likelihood > before,
        "{} vs {before}",
        report.log_marginal_likelihood
    );
    let after = planner.posterior().unwrap().sparse().expect("still sparse");
    assert_eq!(after.len(), 40);
    assert_eq!(after.log_params(), planner.gp().log_params());
    assert_ne!(planner.gp().log_params(), gp().log_params());
    let ls = planner.gp().kernel().lengthscales().to_vec();
    let expected = InducingGrid::covering_at_most(&unit(), &ls, DEFAULT_SPACING, 2048).unwrap();
    assert_eq!(after.grid(), Some(&expected));
    // And planning goes on from the relearnt sparse GP.
    drive(&mut planner, 2);
    assert_eq!(planner.posterior().unwrap().len(), 42);
}

#[test]
fn a_bad_sparse_switch_is_refused_by_name() {
    for (switch, name) in [
        (
            SparseSwitch {
                above: 0,
                ..SparseSwitch::default()
            },
            "sparse above",
        ),
        (
            SparseSwitch {
                spacing: -1.0,
                ..SparseSwitch::default()
            },
            "sparse spacing",
        ),
        (
            SparseSwitch {
                max_inducing: 0,
                ..SparseSwitch::default()
            },
            "sparse max_inducing",
        ),
        (
            SparseSwitch {
                truncation: 1.0,
                ..SparseSwitch::default()
            },
            "sparse truncation",
        ),
    ] {
        let err = PlannerConfig::new(gp(), unit())
            .with_sparse(Some(switch))
            .check()
            .unwrap_err();
        assert!(err.to_string().contains(name), "{name}: {err}");
    }
}

/// `Planner::map_values` from its incremental caches equals predicting the posterior afresh
/// and `Planner::acquisition_values` at every step: for each method, through relearning (the
/// caches are rebuilt for new hyperparameters) and past the switch to the sparse GP.
#[test]
fn map_values_from_the_caches_equal_fresh_predictions_at_every_step() {
    use uibo_core::planner::MapCache;
    let points = DMatrix::from_fn(49, 2, |k, q| {
        let i = if q == 0 { k % 7 } else { k / 7 };
        (i as f64 + 0.5) / 7.0
    });
    let close = |a: &[f64], b: &[f64], what: &str| {
        assert_eq!(a.len(), b.len(), "{what}");
        for (x, y) in a.iter().zip(b) {
            assert!(
                (x - y).abs() <= 1e-9 * y.abs().max(1.0),
                "{what}: {x} vs {y}"
            );
        }
    };
    for (method, acquisition) in [
        ("bo", "ducb"),
        ("ubo", "es"),
        ("uibo", "ducb"),
        ("uibo", "ei"),
    ] {
        let options = LearnOptions::for_gp(&gp()).with_restarts(0, 0);
        let config = PlannerConfig::new(gp(), unit())
            .with_method_name(method)
            .unwrap()
            .with_acquisition_name(acquisition)
            .unwrap()
            .with_learning(options, RelearnPolicy::Every(4))
            .with_sparse(sparse_above(9));
        let mut planner = Planner::new(config).unwrap();
        let mut map = MapCache::new(&points).unwrap();
        let before = planner
            .map_values(&[0.5, 0.5], &mut map, true, true)
            .unwrap();
        assert!(before.mean.iter().all(|&m| m == 3.0));
        assert!(before.variance.iter().all(|&v| (v - 1.0).abs() < 1e-12));
        assert!(before.acquisition.iter().all(|&a| a == 0.0));
        let mut estimate = vec![0.5, 0.5];
        let cov = DMatrix::from_diagonal_element(2, 2, 0.0049);
        for step in 0..12 {
            let s = planner.suggest(&estimate).unwrap();
            planner
                .observe_with_covariance(&s.target, &cov, terrain(&s.target))
                .unwrap();
            estimate = s.target.clone();
            let what = format!("{method}-{acquisition} step {step}");
            let got = planner.map_values(&estimate, &mut map, true, true).unwrap();
            let fresh = planner
                .posterior()
                .unwrap()
                .predict(&Inputs::from_points(&points).unwrap())
                .unwrap();
            close(&got.mean, fresh.mean.as_slice(), &what);
            close(&got.variance, fresh.latent_variance.as_slice(), &what);
            let acq = planner.acquisition_values(&estimate, &points).unwrap();
            close(&got.acquisition, &acq, &what);
            let only = planner
                .map_values(&estimate, &mut map, false, true)
                .unwrap();
            assert!(only.mean.is_empty() && only.variance.is_empty());
            assert_eq!(only.acquisition, got.acquisition);
        }
        assert!(planner.posterior().unwrap().sparse().is_some());
    }
}
