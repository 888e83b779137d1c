//! `uibo simulate-bag`: a ROS 2 bag (MCAP, CDR) of the simulated field robot, for trying
//! `uibo replay` without a robot and for testing it against a known terrain.
//!
//! The robot is [`uibo_sim::field_robot::FieldRobot`]: a lawnmower over the configured domain,
//! `lanes` lanes along x at `y_k = lower_y + (k + ½)·H/lanes`, alternating direction, joined
//! along y at the ends, then (unless `--single-pass`) the same along y, at the constant
//! `observations.speed`, over trial `trial`'s RKHS terrain of the configuration. This module
//! only turns its samples into ROS 2 messages. Topics:
//!
//! | topic | type | content |
//! |---|---|---|
//! | `/imu/data` | `sensor_msgs/msg/Imu` | at `observations.imu_rate_hz`: `linear_acceleration.z = g + f(x_true)·ε`, `ε ~ N(0, 1)` (the simulator's IMU model, [`uibo_sim::field_robot::imu_vertical_acceleration`], so the RMS over a window estimates `|f|`) |
//! | `/odometry/filtered` | `nav_msgs/msg/Odometry` | at 20 Hz: the localiser's estimate ([`uibo_sim::localisation::Localiser`]: GPS error outside the denied zones, a random walk with growing variance inside) with its variance on the x and y diagonal of the 6×6 covariance; twist = the forward speed |
//! | `/ground_truth/odom` | `nav_msgs/msg/Odometry` | at 20 Hz: the true pose (zero covariance) |
//!
//! Header stamps start at `1.7·10⁹ s` (the log time of each message equals its stamp); the
//! schemas are the ROS 2 `.msg` definitions (`ros2msg`). With `--validation FILE` the true
//! vibration `f` at the centres of a 30 × 30 lattice over the domain is written as
//! `x, y, vibration` (the precise-localisation validation set `uibo replay --validation` reads).

use std::path::{Path, PathBuf};

use crate::error::{Error, Result, ResultExt as _};
use uibo_sim::field_robot::FieldRobot;
use uibo_sim::{Experiment, Terrain};

use crate::atomic::write_text;
use crate::results::num;
use crate::ros2::bag::{BagWriter, MessageKind};
use crate::ros2::cdr::{Header, Imu, Odometry, Quaternion, Time, Vector3};

/// The embedded default configuration (`experiments/field-bag.toml`,
/// [`uibo_sim::presets::FIELD_BAG`]).
pub const DEFAULT_FIELD_CONFIG: &str = uibo_sim::presets::FIELD_BAG;

/// Header stamp of the first message (ns).
const START_NS: u64 = 1_700_000_000_000_000_000;
/// Odometry rate (Hz).
const ODOMETRY_HZ: f64 = 20.0;

/// What was written.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulatedBag {
    /// IMU messages.
    pub imu_messages: usize,
    /// Odometry messages (per odometry topic).
    pub odometry_messages: usize,
    /// Duration (s).
    pub duration: f64,
    /// Path length (m).
    pub length: f64,
}

fn header(ns: u64, frame: &str) -> Header {
    Header {
        stamp: Time::from_nanoseconds(ns),
        frame_id: frame.into(),
    }
}

fn yaw_quaternion(yaw: f64) -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: (0.5 * yaw).sin(),
        w: (0.5 * yaw).cos(),
    }
}

/// What `uibo simulate-bag` writes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SimulateBagOptions {
    /// Experiment configuration (TOML); `None` is the embedded `experiments/field-bag.toml`.
    pub config: Option<PathBuf>,
    /// The bag to write.
    pub out: PathBuf,
    /// Lanes of the lawnmower path.
    pub lanes: usize,
    /// Drive the lanes along x only (default: along x, then along y).
    pub single_pass: bool,
    /// Which trial's terrain (and noise streams) of the configuration.
    pub trial: usize,
    /// Also write the true vibration on a 30 × 30 lattice as a validation CSV.
    pub validation: Option<PathBuf>,
}

impl SimulateBagOptions {
    /// The defaults of `uibo simulate-bag --out out`: 10 lanes both ways, trial 0.
    pub fn new(out: &Path) -> Self {
        SimulateBagOptions {
            config: None,
            out: out.to_path_buf(),
            lanes: 10,
            single_pass: false,
            trial: 0,
            validation: None,
        }
    }
}

/// Resolves the configuration: the file given, or the embedded field-bag one; checked.
pub fn config(args: &SimulateBagOptions) -> Result<Experiment> {
    let config = match &args.config {
        Some(path) => crate::config::load(path)?,
        None => crate::config::parse(DEFAULT_FIELD_CONFIG, "embedded field-bag.toml")?,
    };
    let experiment = crate::config::check(config, "invalid configuration")?;
    check_planar(&experiment)?;
    Ok(experiment)
}

fn check_planar(experiment: &Experiment) -> Result<()> {
    if experiment.domain().dim() != 2 {
        return Err(Error::invalid(format!(
            "simulate-bag needs a 2-D domain, got {} dimensions",
            experiment.domain().dim()
        )));
    }
    Ok(())
}

/// Writes the bag (and the validation CSV) of [`SimulateBagOptions`]; see the [module docs](self).
pub fn simulate_bag(args: &SimulateBagOptions) -> Result<SimulatedBag> {
    if args.lanes < 1 {
        return Err(Error::option("--lanes", "--lanes must be at least 1"));
    }
    simulate_bag_from(&config(args)?, args)
}

/// As [`simulate_bag`], for a configuration already resolved (`args.config` is not read).
pub fn simulate_bag_from(config: &Experiment, args: &SimulateBagOptions) -> Result<SimulatedBag> {
    if args.lanes < 1 {
        return Err(Error::option("--lanes", "--lanes must be at least 1"));
    }
    check_planar(config)?;
    let domain = config.domain();
    let lower = [domain.lower()[0], domain.lower()[1]];
    let upper = [domain.upper()[0], domain.upper()[1]];
    let robot = FieldRobot::new(
        config,
        args.trial,
        args.lanes,
        args.single_pass,
        ODOMETRY_HZ,
    )
    .context("the simulated field robot")?;
    let terrain = robot.terrain().clone();
    let (imu_messages, duration, length, speed) = (
        robot.imu_count(),
        robot.duration(),
        robot.length(),
        robot.speed(),
    );

    let result = (|| -> Result<SimulatedBag> {
        let mut bag = BagWriter::create(&args.out)?;
        let imu_channel = bag.add_topic("/imu/data", MessageKind::Imu)?;
        let odom_channel = bag.add_topic("/odometry/filtered", MessageKind::Odometry)?;
        let truth_channel = bag.add_topic("/ground_truth/odom", MessageKind::Odometry)?;
        let mut odometry_messages = 0;
        for sample in robot {
            let ns = START_NS + (sample.time * 1e9).round() as u64;
            let imu = Imu {
                header: header(ns, "imu_link"),
                orientation: yaw_quaternion(sample.yaw),
                orientation_covariance: diagonal3(1e-4),
                angular_velocity: Vector3::default(),
                angular_velocity_covariance: diagonal3(1e-4),
                linear_acceleration: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: sample.vertical_acceleration,
                },
                linear_acceleration_covariance: diagonal3(1e-2),
            };
            bag.write_imu(imu_channel, &imu)?;
            if let Some(estimate) = sample.estimate {
                let variance = estimate.variance;
                let mut odom = Odometry {
                    header: header(ns, "map"),
                    child_frame_id: "base_link".into(),
                    ..Odometry::default()
                };
                odom.pose.pose.position = Vector3 {
                    x: estimate.position[0],
                    y: estimate.position[1],
                    z: 0.0,
                };
                odom.pose.pose.orientation = yaw_quaternion(sample.yaw);
                odom.pose.covariance = diagonal6([variance, variance, 1e-2, 1e-3, 1e-3, 1e-2]);
                odom.twist.twist.linear.x = speed;
                odom.twist.covariance = diagonal6([1e-3; 6]);
                bag.write_odometry(odom_channel, &odom)?;
                let mut truth = odom.clone();
                truth.pose.pose.position = Vector3 {
                    x: sample.true_position[0],
                    y: sample.true_position[1],
                    z: 0.0,
                };
                truth.pose.covariance = [0.0; 36];
                bag.write_odometry(truth_channel, &truth)?;
                odometry_messages += 1;
            }
        }
        bag.finish()?;
        Ok(SimulatedBag {
            imu_messages,
            odometry_messages,
            duration,
            length,
        })
    })();
    let written = result?;
    if let Some(path) = &args.validation {
        write_validation(path, &terrain, lower, upper)?;
    }
    Ok(written)
}

/// The true vibration at the centres of a 30 × 30 lattice over the domain, `x, y, vibration`.
fn write_validation(
    path: &Path,
    terrain: &dyn Terrain,
    lower: [f64; 2],
    upper: [f64; 2],
) -> Result<()> {
    const N: usize = 30;
    let mut s = String::from("x,y,vibration\n");
    for r in 0..N {
        for c in 0..N {
            let x = lower[0] + (c as f64 + 0.5) * (upper[0] - lower[0]) / N as f64;
            let y = lower[1] + (r as f64 + 0.5) * (upper[1] - lower[1]) / N as f64;
            let f = terrain.value(&[x, y]).abs();
            s.push_str(&format!("{},{},{}\n", num(x), num(y), num(f)));
        }
    }
    write_text(path, &s)
}

fn diagonal3(v: f64) -> [f64; 9] {
    let mut m = [0.0; 9];
    for i in 0..3 {
        m[4 * i] = v;
    }
    m
}

fn diagonal6(d: [f64; 6]) -> [f64; 36] {
    let mut m = [0.0; 36];
    for i in 0..6 {
        m[7 * i] = d[i];
    }
    m
}
