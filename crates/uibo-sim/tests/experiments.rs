//! The simulator against the paper: Table 1's shape, common random numbers, thread-count
//! independence, and the heteroscedastic-localisation premise.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use uibo_sim::ablation::ablation;
use uibo_sim::config::McapConfig;
use uibo_sim::{ExperimentConfig, MethodSpec, run_experiment, run_trial};

fn row<'a>(r: &'a uibo_sim::ExperimentResult, m: &str) -> &'a uibo_sim::SummaryRow {
    r.summary.iter().find(|s| s.method == m).unwrap()
}

#[test]
fn paper_sim_reproduces_the_shape_of_table_1() {
    // 8 of the paper's 30 trials, full length; the README reports all 30 from `uibo run`.
    let config = ExperimentConfig {
        trials: 8,
        ..ExperimentConfig::default()
    }
    .check()
    .unwrap();
    let r = run_experiment(&config, &|| {}).unwrap();
    let (bo, ubo, uibo) = (
        row(&r, "bo-ducb"),
        row(&r, "ubo-ducb"),
        row(&r, "uibo-ducb"),
    );
    assert!(
        uibo.distance.0 <= 0.7 * bo.distance.0 && uibo.distance.0 <= 0.7 * ubo.distance.0,
        "{uibo:?} {bo:?} {ubo:?}"
    );
    assert!(
        uibo.relative_vibration.0 < bo.relative_vibration.0
            && uibo.relative_vibration.0 < ubo.relative_vibration.0
    );
    let es = ["bo-es", "ubo-es", "uibo-es"].map(|m| row(&r, m));
    for e in &es {
        for d in [bo, ubo, uibo] {
            assert!(
                e.distance.0 > d.distance.0,
                "{} travels {} ≤ {} of {}",
                e.method,
                e.distance.0,
                d.distance.0,
                d.method
            );
        }
    }
    assert!(
        es[2].rmse.0 < es[0].rmse.0 && es[2].rmse.0 < es[1].rmse.0,
        "uibo-es has the lowest ES RMSE"
    );
    assert_eq!(row(&r, "bo-es").relative_vibration, (1.0, 0.0));
}

#[test]
fn every_method_in_a_trial_sees_the_same_terrain_start_and_first_observation() {
    let config = ExperimentConfig {
        iterations: 3,
        ..ExperimentConfig::default()
    }
    .check()
    .unwrap();
    let runs: Vec<_> = config
        .methods()
        .iter()
        .map(|&m| run_trial(&config, m, 2).unwrap())
        .collect();
    for r in &runs[1..] {
        assert_eq!(r.start_in_world, runs[0].start_in_world);
        assert_eq!(r.observations[0], runs[0].observations[0]);
    }
    // and a different trial is a different world
    let other = run_trial(&config, MethodSpec::parse("bo-ducb").unwrap(), 3).unwrap();
    assert_ne!(other.start_in_world, runs[0].start_in_world);
}

#[test]
fn results_do_not_depend_on_the_number_of_threads() {
    let config = ExperimentConfig {
        trials: 3,
        iterations: 15,
        ..ExperimentConfig::default()
    }
    .check()
    .unwrap();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let a = one.install(|| run_experiment(&config, &|| {}).unwrap());
    let b = two.install(|| run_experiment(&config, &|| {}).unwrap());
    assert_eq!(a.summary, b.summary);
    for (x, y) in a.trials.iter().zip(&b.trials) {
        assert_eq!(x.iterations, y.iterations);
    }
}

#[test]
fn per_observation_covariances_beat_a_constant_covariance_and_the_standard_gp_under_gps_denial() {
    // Same observations (uibo-ducb's closed-loop run, field mode) fitted three ways.
    let config: ExperimentConfig = toml::from_str(uibo_sim::presets::GPS_DEGRADED).unwrap();
    let config = config.check().unwrap();
    let trials = 8;
    let spec = MethodSpec::parse("uibo-ducb").unwrap();
    let results: Vec<_> = (0..trials)
        .map(|t| ablation(&config, spec, t).unwrap())
        .collect();
    let mean = |f: &dyn Fn(&uibo_sim::ablation::AblationResult) -> f64| {
        results.iter().map(f).sum::<f64>() / trials as f64
    };
    let (pr, cr, sr) = (
        mean(&|a| a.per_observation.0),
        mean(&|a| a.constant.0),
        mean(&|a| a.standard.0),
    );
    let (pw, cw, sw) = (
        mean(&|a| a.per_observation.1),
        mean(&|a| a.constant.1),
        mean(&|a| a.standard.1),
    );
    assert!(
        pr < cr && pr < sr,
        "RMSE per-observation {pr} constant {cr} standard {sr}"
    );
    assert!(
        pw < cw && pw < sw,
        "WRMSE per-observation {pw} constant {cw} standard {sw}"
    );
}

#[test]
fn bad_configs_name_the_key() {
    let mut c = ExperimentConfig {
        trials: 0,
        ..ExperimentConfig::default()
    };
    assert!(c.validate().unwrap_err().to_string().contains("trials"));
    c.trials = 1;
    c.noise.execution_std = -1.0;
    assert!(
        c.validate()
            .unwrap_err()
            .to_string()
            .contains("noise.execution_std")
    );
    c.noise.execution_std = 0.1;
    // A method name is checked where it is read (names the key: uibo-io's config tests).
    let unknown = toml::from_str::<ExperimentConfig>("methods = [\"uibo-magic\"]").unwrap_err();
    assert!(
        unknown
            .to_string()
            .contains("unknown method \"uibo-magic\"")
    );
    c.methods = vec!["bo-es".parse().unwrap(), "bo-es".parse().unwrap()];
    assert!(c.validate().unwrap_err().to_string().contains("methods[1]"));
    c.methods = vec!["bo-es".parse().unwrap()];
    c.domain.upper = vec![0.0, 1.0];
    assert!(c.validate().unwrap_err().to_string().contains("domain[0]"));
    c.domain.upper = vec![1.0, 1.0];
    assert!(c.validate().is_ok());
}

/// `[mcap]`: each bad value names its key; unknown fields and keys are refused by name.
#[test]
fn bad_mcap_settings_name_the_key() {
    use uibo_sim::config::PosteriorField;
    let check = |edit: &dyn Fn(&mut ExperimentConfig), key: &str| {
        let mut c = ExperimentConfig::default();
        edit(&mut c);
        let message = c.validate().unwrap_err().to_string();
        assert!(message.contains(key), "{key}: {message}");
    };
    check(&|c| c.mcap.grid = 0, "mcap.grid");
    check(&|c| c.mcap.grid = 4097, "mcap.grid");
    check(&|c| c.mcap.every = 0, "mcap.every");
    check(
        &|c| c.mcap.posterior = vec![PosteriorField::Std, PosteriorField::Std],
        "mcap.posterior[1]",
    );
    let unknown = toml::from_str::<ExperimentConfig>("[mcap]\nposterior = [\"variance\"]")
        .unwrap_err()
        .to_string();
    assert!(
        unknown.contains("variance") && unknown.contains("acquisition"),
        "{unknown}"
    );
    let key = toml::from_str::<ExperimentConfig>("[mcap]\nevery_k = 2")
        .unwrap_err()
        .to_string();
    assert!(key.contains("every_k"), "{key}");
    let ok: ExperimentConfig = toml::from_str("[mcap]\nposterior = []\nevery = 5").unwrap();
    assert!(ok.validate().is_ok());
    assert!(ok.mcap.posterior.is_empty() && ok.mcap.grid == McapConfig::default().grid);
}

#[test]
fn a_method_of_its_own_kappa_plans_as_that_kappa_for_every_method_would() {
    // `[planner.methods."bo-ducb"] kappa = 3` against `planner.kappa = 3` for all: bo-ducb's
    // trial is the same; uibo-ducb keeps the file's κ.
    let base = ExperimentConfig {
        trials: 2,
        iterations: 5,
        methods: vec!["bo-ducb".parse().unwrap(), "uibo-ducb".parse().unwrap()],
        ..ExperimentConfig::default()
    };
    let mut own = base.clone();
    own.planner.methods.insert(
        "bo-ducb".into(),
        uibo_sim::config::MethodSettings {
            kappa: Some(3.0),
            gamma: None,
        },
    );
    let mut all = base.clone();
    all.planner.kappa = 3.0;
    let (base, own, all) = (
        base.check().unwrap(),
        own.check().unwrap(),
        all.check().unwrap(),
    );
    let bo = MethodSpec::parse("bo-ducb").unwrap();
    let uibo = MethodSpec::parse("uibo-ducb").unwrap();
    for t in 0..2 {
        let mine = run_trial(&own, bo, t).unwrap();
        assert_eq!(mine.iterations, run_trial(&all, bo, t).unwrap().iterations);
        assert_ne!(mine.iterations, run_trial(&base, bo, t).unwrap().iterations);
        assert_eq!(
            run_trial(&own, uibo, t).unwrap().iterations,
            run_trial(&base, uibo, t).unwrap().iterations
        );
    }
    // An entry for a method the experiment does not run, or a bad value, names its key.
    let mut stray = ExperimentConfig::default();
    stray
        .planner
        .methods
        .insert("uibo-ducb-aware".into(), Default::default());
    let e = stray.validate().unwrap_err().to_string();
    assert!(
        e.contains("planner.methods.uibo-ducb-aware") && e.contains("not one of"),
        "{e}"
    );
    let mut negative = ExperimentConfig::default();
    negative.planner.methods.insert(
        "uibo-es".into(),
        uibo_sim::config::MethodSettings {
            kappa: None,
            gamma: Some(-1.0),
        },
    );
    let e = negative.validate().unwrap_err().to_string();
    assert!(e.contains("planner.methods.uibo-es.gamma"), "{e}");
    let typo = toml::from_str::<ExperimentConfig>("[planner.methods.\"bo-ducb\"]\nkapa = 3.0\n")
        .unwrap_err()
        .to_string();
    assert!(typo.contains("kapa"), "{typo}");
}

#[test]
fn the_aware_methods_run_on_both_gps_layouts() {
    for text in [
        uibo_sim::presets::GPS_DEGRADED,
        uibo_sim::presets::GPS_CANYON,
    ] {
        let mut config: ExperimentConfig = toml::from_str(text).unwrap();
        config.trials = 1;
        config.iterations = 4;
        config.methods = ["uibo-ducb-aware", "uibo-ducb-arrival", "uibo-es-aware"]
            .iter()
            .map(|m| m.parse().unwrap())
            .collect();
        config.planner.methods.clear();
        let config = config.check().unwrap();
        let r = run_experiment(&config, &|| {}).unwrap();
        assert_eq!(r.summary.len(), 3);
        for row in &r.summary {
            assert!(row.rmse.0.is_finite() && row.distance.0 > 0.0, "{row:?}");
        }
    }
}

#[test]
fn field_mode_with_a_simulated_imu_posts_estimates_that_track_the_terrain() {
    // Path mode through the IMU and the vibration estimator, at field scale (a 30 m square,
    // terrain lengthscale 3 m, 0.5 m/s inside the estimator's speed band): each posted value is
    // the RMS of 100 samples of f(p)·N(0, 1) over the last 0.25 m, so it estimates f with a
    // relative error of about 1/sqrt(200) ≈ 7% plus the variation of f over the window.
    // (On the unit square of paper-sim the same window spans 2.5 lengthscales and smears f.)
    let mut config = ExperimentConfig {
        iterations: 10,
        ..ExperimentConfig::default()
    };
    config.domain.upper = vec![30.0, 30.0];
    config.terrain.lengthscale = 3.0;
    config.noise.execution_std = 0.5;
    config.noise.localisation_std = 0.5;
    config.noise.query_std = 1.0;
    config.metrics.grid = 20;
    config.observations.mode = uibo_sim::config::ObservationMode::Path;
    config.observations.imu = true;
    let config = config.check().unwrap();
    let r = run_trial(&config, MethodSpec::parse("uibo-ducb").unwrap(), 0).unwrap();
    let posted = &r.observations[1..]; // the first observation is the plain one at the start
    assert!(posted.len() >= 5, "{} estimates posted", posted.len());
    let rel: Vec<f64> = posted
        .iter()
        .map(|o| (o.value - o.vibration).abs() / o.vibration)
        .collect();
    let mean_rel = rel.iter().sum::<f64>() / rel.len() as f64;
    assert!(mean_rel < 0.25, "mean relative error {mean_rel}");
    // consecutive posts are 1/rate_hz = 0.5 s apart in simulated time (or more, across stops)
    for w in posted.windows(2) {
        assert!(w[1].time - w[0].time >= 0.5 - 1e-9);
    }
}
