//! The simulated field robot whose IMU and odometry streams `uibo simulate-bag` records: it
//! drives a lawnmower (or cross-hatch) over the domain at constant speed, its IMU feels the
//! terrain through the one IMU model of the simulator ([`imu_vertical_acceleration`], the one
//! the trials' field mode uses), and its localiser (GPS error outside the denied zones, a
//! random walk inside) reports an estimate at the odometry rate.
//!
//! Random numbers come from the trial's streams: [`Stream::Localisation`] for the localiser,
//! [`Stream::Observation`] for the IMU noise, drawn in a fixed order per IMU sample.

use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::config::Experiment;
use crate::error::{Result, invalid};
use crate::localisation::Localiser;
use crate::seeds::{self, Stream};
use crate::terrain::{RkhsTerrain, Terrain};

/// The simulator's IMU model: the vertical acceleration `a_z = g + f(x)·ε` felt at a true
/// position where the terrain's vibration is `f(x)`, with `ε ~ N(0, 1)`. The RMS of `a_z − g`
/// over a window estimates `|f(x)|` (the sign of `f` only flips the sign of a symmetric noise).
pub fn imu_vertical_acceleration(gravity: f64, vibration: f64, noise: f64) -> f64 {
    gravity + vibration * noise
}

/// The cross-hatch waypoints: [`lawnmower`] lanes along x, then the same along y starting
/// from the end of the first pass, so every area is seen twice and at different distances into
/// a GPS-denied zone.
pub fn crosshatch(lower: [f64; 2], upper: [f64; 2], lanes: usize) -> Vec<[f64; 2]> {
    let mut points = lawnmower(lower, upper, lanes);
    let swapped = lawnmower([lower[1], lower[0]], [upper[1], upper[0]], lanes);
    let end = points.last().copied().unwrap_or(lower);
    // start the second pass at the corner nearest to where the first ended
    let mut second: Vec<[f64; 2]> = swapped.iter().map(|p| [p[1], p[0]]).collect();
    let near = |p: &[f64; 2]| (p[0] - end[0]).hypot(p[1] - end[1]);
    let first = second.first().map(near).unwrap_or(0.0);
    let last = second.last().map(near).unwrap_or(0.0);
    if last < first {
        second.reverse();
    }
    points.extend(second);
    points
}

/// The lawnmower waypoints over `[lower, upper]` with `lanes` lanes along x, at
/// `y_k = lower_y + (k + ½)·H/lanes`, alternating direction.
pub fn lawnmower(lower: [f64; 2], upper: [f64; 2], lanes: usize) -> Vec<[f64; 2]> {
    let h = (upper[1] - lower[1]) / lanes as f64;
    let mut points = Vec::with_capacity(2 * lanes);
    for k in 0..lanes {
        let y = lower[1] + (k as f64 + 0.5) * h;
        let (a, b) = if k % 2 == 0 {
            (lower[0], upper[0])
        } else {
            (upper[0], lower[0])
        };
        points.push([a, y]);
        points.push([b, y]);
    }
    points
}

/// The position at arc length `s` along the polyline (clamped to its ends) and the heading of
/// its segment.
pub fn along(points: &[[f64; 2]], cumulative: &[f64], s: f64) -> ([f64; 2], f64) {
    let k = cumulative
        .partition_point(|c| *c <= s)
        .clamp(1, points.len().saturating_sub(1).max(1));
    let (a, b) = (points[k - 1], points[k.min(points.len() - 1)]);
    let len = cumulative[k.min(cumulative.len() - 1)] - cumulative[k - 1];
    let u = if len > 0.0 {
        ((s - cumulative[k - 1]) / len).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let p = [a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])];
    (p, (b[1] - a[1]).atan2(b[0] - a[0]))
}

/// A localisation estimate the robot reports: its mean and the variance of each coordinate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimateSample {
    /// The estimated position.
    pub position: [f64; 2],
    /// The variance of each coordinate of the estimate.
    pub variance: f64,
}

/// One IMU sample of the drive, with the odometry reported at the same instant (every
/// [`FieldRobot::odometry_every`]-th sample).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldSample {
    /// Index of the IMU sample.
    pub index: usize,
    /// Time since the start (s).
    pub time: f64,
    /// The true position.
    pub true_position: [f64; 2],
    /// The heading of the segment being driven (rad).
    pub yaw: f64,
    /// The vertical acceleration the IMU measures (m/s²).
    pub vertical_acceleration: f64,
    /// The localisation estimate, on odometry samples.
    pub estimate: Option<EstimateSample>,
}

/// The simulated field robot driving one trial of a configuration (see the
/// [module docs](self)); iterate it for its IMU samples in time order.
#[derive(Debug)]
pub struct FieldRobot {
    terrain: RkhsTerrain,
    points: Vec<[f64; 2]>,
    cumulative: Vec<f64>,
    speed: f64,
    imu_hz: f64,
    gravity: f64,
    imu_count: usize,
    odometry_every: usize,
    loc_rng: ChaCha8Rng,
    imu_rng: ChaCha8Rng,
    localiser: Localiser,
    previous: [f64; 2],
    next: usize,
}

impl FieldRobot {
    /// The robot of `trial` of `config` (2-D domain) driving `lanes` lanes along x, and then
    /// (unless `single_pass`) along y, at `observations.speed`, with its IMU at
    /// `observations.imu_rate_hz` and odometry at `odometry_hz`.
    pub fn new(
        experiment: &Experiment,
        trial: usize,
        lanes: usize,
        single_pass: bool,
        odometry_hz: f64,
    ) -> Result<Self> {
        if lanes == 0 {
            return Err(invalid("lanes", 0, "must be at least 1"));
        }
        let config = experiment.config();
        let domain = experiment.domain();
        if domain.dim() != 2 {
            return Err(invalid(
                "domain",
                domain.dim() as f64,
                "the field robot drives a 2-D domain",
            ));
        }
        let terrain = crate::trial::terrain(experiment, trial)?;
        let lower = [domain.lower()[0], domain.lower()[1]];
        let upper = [domain.upper()[0], domain.upper()[1]];
        let points = if single_pass {
            lawnmower(lower, upper, lanes)
        } else {
            crosshatch(lower, upper, lanes)
        };
        let mut cumulative = vec![0.0];
        for w in points.windows(2) {
            let last = cumulative.last().copied().unwrap_or(0.0);
            cumulative.push(last + (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]));
        }
        let length = cumulative.last().copied().unwrap_or(0.0);
        let speed = config.observations.speed;
        let imu_hz = config.observations.imu_rate_hz;
        let duration = length / speed;
        let localiser = Localiser::new(experiment.localisation_model().clone(), 2, &points[0]);
        Ok(FieldRobot {
            terrain,
            previous: points[0],
            points,
            cumulative,
            speed,
            imu_hz,
            gravity: config.vibration_settings().gravity,
            imu_count: (duration * imu_hz).floor() as usize + 1,
            odometry_every: (imu_hz / odometry_hz).round().max(1.0) as usize,
            loc_rng: seeds::rng(config.seed, trial, Stream::Localisation),
            imu_rng: seeds::rng(config.seed, trial, Stream::Observation),
            localiser,
            next: 0,
        })
    }

    /// The terrain the robot drives over.
    pub fn terrain(&self) -> &RkhsTerrain {
        &self.terrain
    }

    /// The length of the drive (m).
    pub fn length(&self) -> f64 {
        self.cumulative.last().copied().unwrap_or(0.0)
    }

    /// The duration of the drive (s).
    pub fn duration(&self) -> f64 {
        self.length() / self.speed
    }

    /// The forward speed (m/s).
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// How many IMU samples the drive has.
    pub fn imu_count(&self) -> usize {
        self.imu_count
    }

    /// Odometry is reported with every this many IMU samples (the first included).
    pub fn odometry_every(&self) -> usize {
        self.odometry_every
    }
}

impl Iterator for FieldRobot {
    type Item = FieldSample;

    fn next(&mut self) -> Option<FieldSample> {
        let k = self.next;
        if k >= self.imu_count {
            return None;
        }
        self.next += 1;
        let time = k as f64 / self.imu_hz;
        let (true_position, yaw) = along(&self.points, &self.cumulative, self.speed * time);
        self.localiser
            .travel(&self.previous, &true_position, &mut self.loc_rng);
        self.previous = true_position;
        let noise: f64 = StandardNormal.sample(&mut self.imu_rng);
        let vertical_acceleration =
            imu_vertical_acceleration(self.gravity, self.terrain.value(&true_position), noise);
        let estimate = k.is_multiple_of(self.odometry_every).then(|| {
            let (position, variance) = self.localiser.estimate(&true_position, &mut self.loc_rng);
            EstimateSample {
                position: [position[0], position[1]],
                variance,
            }
        });
        Some(FieldSample {
            index: k,
            time,
            true_position,
            yaw,
            vertical_acceleration,
            estimate,
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    #[test]
    fn the_lawnmower_alternates_direction_on_evenly_spaced_lanes() {
        let p = lawnmower([0.0, 0.0], [10.0, 4.0], 2);
        assert_eq!(p, vec![[0.0, 1.0], [10.0, 1.0], [10.0, 3.0], [0.0, 3.0]]);
        let cumulative = [0.0, 10.0, 12.0, 22.0];
        assert_eq!(along(&p, &cumulative, 5.0).0, [5.0, 1.0]);
        assert_eq!(along(&p, &cumulative, 11.0).0, [10.0, 2.0]);
        assert_eq!(along(&p, &cumulative, 17.0).0, [5.0, 3.0]);
        assert_eq!(along(&p, &cumulative, 99.0).0, [0.0, 3.0]);
        assert!((along(&p, &cumulative, 17.0).1 - std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn the_imu_feels_the_terrain_at_the_true_position_and_odometry_comes_at_its_rate() {
        let config = crate::ExperimentConfig::default();
        let robot = FieldRobot::new(&config.clone().check().unwrap(), 0, 2, true, 20.0).unwrap();
        let every = robot.odometry_every();
        let count = robot.imu_count();
        assert!(count > 1 && every >= 1);
        let terrain = robot.terrain().clone();
        let gravity = config.vibration_settings().gravity;
        // the IMU noise stream, drawn again: a_z = g + f(x_true)·ε exactly
        let mut rng = seeds::rng(config.seed, 0, Stream::Observation);
        let samples: Vec<FieldSample> = robot.collect();
        assert_eq!(samples.len(), count);
        for s in &samples {
            let eps: f64 = StandardNormal.sample(&mut rng);
            let want = gravity + terrain.value(&s.true_position) * eps;
            assert_eq!(
                s.vertical_acceleration.to_bits(),
                want.to_bits(),
                "sample {}",
                s.index
            );
            assert_eq!(s.estimate.is_some(), s.index.is_multiple_of(every));
        }
    }
}
