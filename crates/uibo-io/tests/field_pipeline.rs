//! simulate-bag → replay on the GPS-degraded field scenario (`experiments/field-bag.toml`,
//! trial 0): the replayed map recovers the terrain and the uncertain-input GP beats the
//! standard GP on WRMSE against the true terrain.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use uibo_io::replay::{ReplayOptions, ValidationRow, replay};
use uibo_io::simulate_bag::{SimulateBagOptions, simulate_bag};

/// Simulates trial `trial`'s bag, replays it and returns the validation rows (uncertain,
/// standard) and the std of the true terrain at the validation points.
fn simulate_and_replay(trial: usize) -> (Vec<ValidationRow>, f64) {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("field.mcap");
    let validation = dir.path().join("validation.csv");
    let out = dir.path().join("out");
    let written = simulate_bag(&SimulateBagOptions {
        validation: Some(validation.clone()),
        trial,
        ..SimulateBagOptions::new(&bag)
    })
    .unwrap();
    // cross-hatch of 2 × (10 lanes × 30 m + 9 × 3 m) plus the link, at 0.55 m/s, 200 Hz
    assert!(
        written.length > 654.0 && written.length < 700.0,
        "{written:?}"
    );
    assert!(written.imu_messages > 230_000, "{written:?}");

    let args = ReplayOptions {
        bag: bag.clone(),
        imu_topic: "/imu/data".into(),
        pose_topic: "/odometry/filtered".into(),
        validation: Some(validation.clone()),
        out: out.clone(),
        learn_max: 300,
        restarts: 1,
        ..ReplayOptions::default()
    };
    let report = replay(&args, &mut |_| {}).unwrap();
    // 2 Hz over the whole drive (constant speed, always in the band)
    let expected = (2.0 * written.duration) as usize;
    let got = report.data.observations.len();
    assert!(
        got + 2 >= expected && got <= expected + 1,
        "{got} vs {expected}"
    );
    for name in ["observations.csv", "map.csv", "map.mcap", "validation.csv"] {
        assert!(out.join(name).is_file(), "{name} missing");
    }
    let truth: Vec<f64> = std::fs::read_to_string(&validation)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
        .collect();
    let (_, truth_std) = uibo_sim::metrics::mean_std(&truth);
    let rows = report.validation.unwrap();
    eprintln!("trial {trial}: std(truth) = {truth_std:.4}, {got} estimates, {rows:?}");
    assert_eq!(
        (rows[0].model.as_str(), rows[1].model.as_str()),
        ("uncertain", "standard")
    );
    (rows, truth_std)
}

#[test]
fn simulated_bags_replay_into_maps_that_recover_the_terrain_and_favour_the_uncertain_gp() {
    let mut wrmse = [0.0; 2];
    for trial in 0..2 {
        let (rows, truth_std) = simulate_and_replay(trial);
        // A constant map scores RMSE = std(truth); recovering the terrain means explaining at
        // least 75 % of its variance, RMSE < std(truth)/2 (the estimates carry ≈ 7 % relative
        // noise, the RMS of 100 samples, and up to ~2 m of position error in the zones).
        for row in &rows {
            assert!(
                row.rmse < 0.5 * truth_std,
                "trial {trial}: {} RMSE {} vs std(truth) {truth_std}",
                row.model,
                row.rmse
            );
        }
        wrmse[0] += rows[0].wrmse / 2.0;
        wrmse[1] += rows[1].wrmse / 2.0;
    }
    // Over the two trials (one trial's margin can be small: 0.0601 vs 0.0607 in trial 0).
    assert!(
        wrmse[0] < wrmse[1],
        "mean WRMSE: uncertain {} ≥ standard {}",
        wrmse[0],
        wrmse[1]
    );
}
