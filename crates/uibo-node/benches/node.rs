//! The node's speed targets (#16), as benchmarks rather than timed tests:
//!
//! - `ingest/one_simulated_second`: decoding and ingesting one second of a robot's messages
//!   (200 `sensor_msgs/msg/Imu` and 20 `nav_msgs/msg/Odometry`, CDR as they arrive over DDS)
//!   on one core. Target: at most 1/20 s, i.e. ≥ 20× the 200 Hz real-time rate.
//! - `goal/plan_at_2000`: the next goal after an arrival with 2,000 observations in the GP
//!   (the brain's `plan`, DUCB under UIBO on the default 20 m box). Target: ≤ 50 ms (the
//!   control loop adds the encoding and one DDS write, microseconds).
//! - `goal/plan_after_a_40_observation_leg[_prepared]`: the plan on arrival after a leg of 40
//!   observations, with the candidate scan's cache still to catch up on them, and after
//!   `Planner::prepare` did that while the robot drove (what the brain does).
//!
//! `cargo bench -p uibo-node`; the end-to-end figures over DDS (goal latency measured by the
//! node, memory over a 2-hour mission) come from `bench/node_mission.py`.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use uibo_io::ros2::cdr::{
    self, Endianness, Header, Imu, Odometry, PoseWithCovariance, Time, TwistWithCovariance,
};
use uibo_node::brain::Brain;
use uibo_node::config::{NodeConfig, VibrationSection};
use uibo_node::mission::{Ingest, PlanReason, PlanRequest};
use uibo_sim::field::{FieldObservation, PoseSample};

/// One simulated second starting at `t0`: 200 IMU and 20 odometry messages, in stamp order.
fn one_second(t0: f64) -> Vec<(bool, Vec<u8>)> {
    let mut out = Vec::new();
    for k in 0..200 {
        let t = t0 + 0.005 * k as f64;
        let header = Header {
            stamp: Time::from_nanoseconds((t * 1e9) as u64),
            frame_id: "imu_link".into(),
        };
        if k % 10 == 0 {
            let mut pose = PoseWithCovariance {
                pose: Default::default(),
                covariance: [0.0; 36],
            };
            pose.pose.position.x = 0.55 * t;
            pose.covariance[0] = 0.01;
            pose.covariance[7] = 0.01;
            let mut twist = TwistWithCovariance::default();
            twist.twist.linear.x = 0.55;
            let m = Odometry {
                header: Header {
                    frame_id: "map".into(),
                    ..header.clone()
                },
                child_frame_id: "base_link".into(),
                pose,
                twist,
            };
            out.push((false, cdr::encode_odometry(&m, Endianness::Little)));
        }
        let mut m = Imu {
            header,
            ..Imu::default()
        };
        m.linear_acceleration.z = 9.80665 + 0.3 * (k as f64 * 1.7).sin();
        out.push((true, cdr::encode_imu(&m, Endianness::Little)));
    }
    out
}

fn ingest(c: &mut Criterion) {
    let messages = one_second(1000.0);
    let mut group = c.benchmark_group("ingest");
    group.bench_function("one_simulated_second", |b| {
        b.iter_batched(
            || Ingest::new(VibrationSection::default()).unwrap(),
            |mut ingest| {
                let mut observations = 0;
                for (is_imu, raw) in &messages {
                    if *is_imu {
                        let m = cdr::decode_imu(raw).unwrap();
                        let _ =
                            ingest.imu("/imu", m.header.stamp.seconds(), m.linear_acceleration.z);
                    } else {
                        let m = cdr::decode_odometry(raw).unwrap();
                        let sample =
                            uibo_io::replay::pose_sample(m.header.stamp.seconds(), &m.pose);
                        let speed = uibo_io::replay::odometry_speed(&m);
                        observations += ingest.pose("/odom", sample, Some(speed)).unwrap().0.len();
                    }
                }
                black_box(observations)
            },
            criterion::BatchSize::SmallInput,
        );
    });
    group.finish();
}

/// Observation `k` of a lawnmower-like track over the 20 m box, 0.55 m apart.
fn lawnmower(k: usize) -> FieldObservation {
    let s = 0.55 * k as f64;
    let lane = (s / 20.0).floor();
    let along = s - 20.0 * lane;
    let x = if lane as i64 % 2 == 0 {
        along
    } else {
        20.0 - along
    };
    let y = (0.4 * lane) % 20.0;
    FieldObservation {
        t: 0.5 * k as f64,
        pose: PoseSample {
            t: 0.5 * k as f64,
            x,
            y,
            cov: [0.02, 0.0, 0.02],
        },
        vibration: 0.5 + 0.3 * (0.3 * x).sin() * (0.2 * y).cos(),
    }
}

fn goal(c: &mut Criterion) {
    let config = NodeConfig::default();
    let mut brain = Brain::new(config).unwrap();
    let observations: Vec<FieldObservation> = (0..2000).map(lawnmower).collect();
    assert_eq!(brain.observe(&observations).0, 0);
    let last = observations.last().unwrap().pose;
    let request = PlanRequest {
        from: last,
        reason: PlanReason::Start,
    };
    let mut group = c.benchmark_group("goal");
    group.sample_size(10);
    group.bench_function("plan_at_2000", |b| {
        b.iter(|| black_box(brain.plan(&request).unwrap()))
    });
    // A leg of 40 observations between two goals: planned on arrival with the candidate
    // scan still to catch up (O(40 n q)), or after the brain prepared it while driving.
    let leg: Vec<FieldObservation> = (2000..2040).map(lawnmower).collect();
    let from = leg.last().unwrap().pose;
    let cov = nalgebra::DMatrix::from_row_slice(2, 2, &[0.02, 0.0, 0.0, 0.02]);
    for prepared in [false, true] {
        let name = if prepared {
            "plan_after_a_40_observation_leg_prepared"
        } else {
            "plan_after_a_40_observation_leg"
        };
        group.bench_function(name, |b| {
            b.iter_batched(
                || {
                    let mut planner = brain.planner().clone();
                    for o in &leg {
                        let c = o.pose.cov;
                        let cov =
                            nalgebra::DMatrix::from_row_slice(2, 2, &[c[0], c[1], c[1], c[2]]);
                        planner
                            .observe_with_covariance(&[o.pose.x, o.pose.y], &cov, o.vibration)
                            .unwrap();
                    }
                    if prepared {
                        planner.prepare().unwrap();
                    }
                    planner
                },
                |planner| {
                    black_box(
                        planner
                            .suggest_with_covariance(&[from.x, from.y], &cov)
                            .unwrap(),
                    )
                },
                criterion::BatchSize::LargeInput,
            );
        });
    }
    group.finish();
}

criterion_group!(benches, ingest, goal);
criterion_main!(benches);
