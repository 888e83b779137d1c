//! The field pipeline as a streaming state machine, without I/O (docs/method.md §7): time-stamped
//! IMU samples and pose estimates with covariance go in, vibration observations (an estimate
//! paired with the localisation estimate at its stamp) come out. Message stamps drive it, never
//! the wall clock, so a bag replayed offline and the same messages arriving live give the same
//! observations, to the bit.
//!
//! Pairing: an estimate at `t` takes the pose linearly interpolated between the poses that
//! bracket `t` ([`PoseTrack::at`]). It is paired once a pose stamped at least
//! `t + reorder_window` has arrived (poses may arrive out of order by up to the window), or when
//! the stream [finishes](FieldPipeline::finish); an estimate outside the poses' time range is
//! unpaired. Estimates leave in the order they were made.

use std::collections::VecDeque;

use crate::error::{Result, invalid};
use crate::vibration::{VibrationEstimator, VibrationSettings};

/// One localisation estimate: time (s), mean and x-y covariance `[xx, xy, yy]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSample {
    /// Header time (s).
    pub t: f64,
    /// Mean x.
    pub x: f64,
    /// Mean y.
    pub y: f64,
    /// `[cov_xx, cov_xy, cov_yy]`.
    pub cov: [f64; 3],
}

/// The pose estimates in time order, interpolated linearly in mean and covariance.
#[derive(Debug, Clone, Default)]
pub struct PoseTrack {
    samples: Vec<PoseSample>,
}

impl PoseTrack {
    /// A track from samples in any order (sorted by time, stably).
    pub fn new(mut samples: Vec<PoseSample>) -> Self {
        samples.sort_by(|a, b| a.t.total_cmp(&b.t));
        PoseTrack { samples }
    }

    /// The samples in time order.
    pub fn samples(&self) -> &[PoseSample] {
        &self.samples
    }

    /// Inserts `sample` after every sample stamped at or before it (the order
    /// [`PoseTrack::new`]'s stable sort gives).
    pub fn insert(&mut self, sample: PoseSample) {
        let at = self.samples.partition_point(|p| p.t <= sample.t);
        self.samples.insert(at, sample);
    }

    /// Drops the samples before `t` except the last one at or before it (which still brackets
    /// `t`).
    pub fn forget_before(&mut self, t: f64) {
        let k = self.samples.partition_point(|p| p.t <= t);
        if k > 1 {
            self.samples.drain(..k - 1);
        }
    }

    /// The estimate at `t`: `(1 − s)·a + s·b` between the bracketing samples `a`, `b` with
    /// `s = (t − t_a)/(t_b − t_a)`; `None` outside the track's time range.
    pub fn at(&self, t: f64) -> Option<PoseSample> {
        let first = self.samples.first()?;
        let last = self.samples.last()?;
        if !(t >= first.t && t <= last.t) {
            return None;
        }
        let k = self.samples.partition_point(|p| p.t <= t);
        let b = self.samples.get(k).copied().unwrap_or(*last);
        let a = self.samples[k.saturating_sub(1)];
        let dt = b.t - a.t;
        let s = if dt > 0.0 {
            ((t - a.t) / dt).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let lerp = |u: f64, v: f64| u + s * (v - u);
        Some(PoseSample {
            t,
            x: lerp(a.x, b.x),
            y: lerp(a.y, b.y),
            cov: [
                lerp(a.cov[0], b.cov[0]),
                lerp(a.cov[1], b.cov[1]),
                lerp(a.cov[2], b.cov[2]),
            ],
        })
    }
}

/// One vibration observation: an estimate paired with the pose at its time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldObservation {
    /// Time (s, IMU header stamp).
    pub t: f64,
    /// The localisation estimate at `t`.
    pub pose: PoseSample,
    /// The RMS vibration estimate (m/s²).
    pub vibration: f64,
}

/// The streaming field pipeline (see the [module docs](self)).
#[derive(Debug, Clone)]
pub struct FieldPipeline {
    estimator: VibrationEstimator,
    reorder_window: f64,
    track: PoseTrack,
    /// The last pose in arrival order (for the speed from consecutive poses).
    previous: Option<PoseSample>,
    speed: f64,
    latest: f64,
    pending: VecDeque<(f64, f64)>,
    unpaired: u64,
}

impl FieldPipeline {
    /// A pipeline with the estimator `settings`, pairing estimates once poses
    /// `reorder_window` seconds past them have arrived (0 for poses in stamp order; `∞` pairs
    /// everything at [`finish`](Self::finish), against the whole track, as an offline replay
    /// of any bag would).
    ///
    /// Errors on invalid settings or a negative or NaN window.
    pub fn new(settings: VibrationSettings, reorder_window: f64) -> Result<Self> {
        if reorder_window.is_nan() || reorder_window < 0.0 {
            return Err(invalid("reorder_window", reorder_window, "must be ≥ 0"));
        }
        Ok(FieldPipeline {
            estimator: VibrationEstimator::new(settings)?,
            reorder_window,
            track: PoseTrack::default(),
            previous: None,
            speed: f64::NAN,
            latest: f64::NEG_INFINITY,
            pending: VecDeque::new(),
            unpaired: 0,
        })
    }

    /// One IMU sample: vertical acceleration `accel_z` (m/s²) at `t` (s). Returns the
    /// vibration estimate it posts, if any (paired later, when the poses allow).
    pub fn push_imu(&mut self, t: f64, accel_z: f64) -> Option<f64> {
        let v = self.estimator.push(t, accel_z, self.speed)?;
        self.pending.push_back((t, v));
        Some(v)
    }

    /// One pose estimate, with the speed it reports (an odometry twist; `None` or 0: the speed
    /// from the previous pose, kept when that has no positive time step). Returns the
    /// observations it completes, in estimate order.
    pub fn push_pose(&mut self, sample: PoseSample, twist: Option<f64>) -> Vec<FieldObservation> {
        self.speed = match twist {
            Some(s) if s > 0.0 => s,
            _ => pose_speed(self.previous.as_ref(), &sample).unwrap_or(self.speed),
        };
        self.previous = Some(sample);
        self.track.insert(sample);
        self.latest = self.latest.max(sample.t);
        let mut out = Vec::new();
        while let Some(&(t, _)) = self.pending.front() {
            if t + self.reorder_window > self.latest {
                break;
            }
            self.pair_front(&mut out);
        }
        out
    }

    fn pair_front(&mut self, out: &mut Vec<FieldObservation>) {
        if let Some((t, vibration)) = self.pending.pop_front() {
            match self.track.at(t) {
                Some(pose) => out.push(FieldObservation { t, pose, vibration }),
                None => self.unpaired += 1,
            }
        }
    }

    /// Forgets the poses before `t`, keeping the last one at or before it (so an estimate at
    /// `t` or later still finds its bracket): a live pipeline calls this with a horizon behind
    /// the latest stamp to keep its memory flat.
    pub fn forget_before(&mut self, t: f64) {
        self.track.forget_before(t);
    }

    /// The latest pose stamp so far (`-∞` before the first pose).
    pub fn latest(&self) -> f64 {
        self.latest
    }

    /// Estimates outside the poses' time range so far.
    pub fn unpaired(&self) -> u64 {
        self.unpaired
    }

    /// The poses so far, in time order.
    pub fn track(&self) -> &PoseTrack {
        &self.track
    }

    /// Ends the stream: pairs every estimate still waiting and returns those observations,
    /// the track and the number of unpaired estimates.
    pub fn finish(mut self) -> (Vec<FieldObservation>, PoseTrack, u64) {
        let mut out = Vec::new();
        while !self.pending.is_empty() {
            self.pair_front(&mut out);
        }
        (out, self.track, self.unpaired)
    }
}

/// `|u_b − u_a| / (t_b − t_a)` for consecutive poses (`None` without a positive time step).
fn pose_speed(previous: Option<&PoseSample>, current: &PoseSample) -> Option<f64> {
    let p = previous?;
    let dt = current.t - p.t;
    (dt > 0.0).then(|| (current.x - p.x).hypot(current.y - p.y) / dt)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    fn pose(t: f64, x: f64) -> PoseSample {
        PoseSample {
            t,
            x,
            y: 0.5 * x,
            cov: [0.01 + t, 0.0, 0.02],
        }
    }

    /// A pipeline fed in one go equals the batch computation it replaces: every estimate
    /// (made with the speed of the poses before it) paired against the whole sorted track.
    #[test]
    fn streaming_equals_pairing_against_the_whole_track() {
        let settings = VibrationSettings {
            window: 10,
            rate_hz: 5.0,
            ..VibrationSettings::default()
        };
        let mut pipeline = FieldPipeline::new(settings.clone(), 0.0).unwrap();
        let mut reference = VibrationEstimator::new(settings).unwrap();
        let (mut streamed, mut estimates, mut poses) = (Vec::new(), Vec::new(), Vec::new());
        let mut speed = f64::NAN;
        for k in 0..2000 {
            let t = 0.3 + 0.005 * k as f64;
            let az = 9.8 + (k as f64 * 0.37).sin();
            if let Some(v) = reference.push(t, az, speed) {
                estimates.push((t, v));
            }
            assert_eq!(
                pipeline.push_imu(t, az).is_some(),
                estimates.last().map(|e| e.0) == Some(t)
            );
            if k % 10 == 0 {
                let p = pose(t + 0.001, 0.55 * t);
                speed = pose_speed(poses.last(), &p).unwrap_or(speed);
                poses.push(p);
                streamed.extend(pipeline.push_pose(p, None));
            }
        }
        let (rest, track, unpaired) = pipeline.finish();
        streamed.extend(rest);
        let whole = PoseTrack::new(poses);
        let batch: Vec<FieldObservation> = estimates
            .iter()
            .filter_map(|&(t, vibration)| {
                whole
                    .at(t)
                    .map(|pose| FieldObservation { t, pose, vibration })
            })
            .collect();
        assert!(batch.len() > 30, "{} observations", batch.len());
        assert_eq!(streamed, batch, "bit for bit");
        assert_eq!(unpaired as usize, estimates.len() - batch.len());
        assert_eq!(track.samples(), whole.samples());
    }

    /// Poses out of order within the window pair as if they had arrived in order.
    #[test]
    fn poses_reordered_within_the_window_pair_as_in_order() {
        let settings = VibrationSettings {
            window: 4,
            rate_hz: 10.0,
            min_speed: 0.0,
            max_speed: 10.0,
            ..VibrationSettings::default()
        };
        let run = |order: &[usize]| {
            let mut p = FieldPipeline::new(settings.clone(), 0.5).unwrap();
            let poses: Vec<PoseSample> = (0..40)
                .map(|k| pose(0.1 * k as f64, 0.05 * k as f64))
                .collect();
            let mut out = Vec::new();
            for (k, &j) in order.iter().enumerate() {
                let t = 0.1 * k as f64;
                for i in 0..5 {
                    p.push_imu(t + 0.02 * i as f64, 9.9 + 0.1 * i as f64);
                }
                out.extend(p.push_pose(poses[j], Some(0.5)));
            }
            let (rest, _, unpaired) = p.finish();
            out.extend(rest);
            (out, unpaired)
        };
        let in_order: Vec<usize> = (0..40).collect();
        // swap neighbours: each pose at most 0.1 s late
        let mut swapped = in_order.clone();
        for k in (0..38).step_by(2) {
            swapped.swap(k, k + 1);
        }
        let (a, ua) = run(&in_order);
        let (b, ub) = run(&swapped);
        assert!(!a.is_empty());
        assert_eq!(a, b);
        assert_eq!(ua, ub);
    }

    /// Forgetting poses behind a horizon keeps the bracket of every later time: the track
    /// interpolates there exactly as the whole track does, and holds no sample it does not need.
    #[test]
    fn forgetting_old_poses_keeps_later_interpolation() {
        let poses: Vec<PoseSample> = (0..100)
            .map(|k| pose(0.1 * k as f64, 0.3 * k as f64))
            .collect();
        let whole = PoseTrack::new(poses.clone());
        let mut kept = PoseTrack::new(poses);
        kept.forget_before(5.05);
        assert_eq!(kept.samples().len(), 50, "samples from t = 5.0 on");
        assert_eq!(kept.samples()[0].t, whole.samples()[50].t);
        for k in 0..=490 {
            let t = 5.05 + 0.01 * k as f64;
            assert_eq!(kept.at(t), whole.at(t), "t = {t}");
        }
        assert_eq!(kept.at(4.9), None);
        kept.forget_before(-1.0);
        assert_eq!(
            kept.samples().len(),
            50,
            "nothing before the first sample to drop"
        );
    }

    #[test]
    fn a_bad_window_is_an_error_naming_it() {
        let e = FieldPipeline::new(VibrationSettings::default(), -1.0).unwrap_err();
        assert!(e.to_string().contains("reorder_window"), "{e}");
        assert!(FieldPipeline::new(VibrationSettings::default(), f64::NAN).is_err());
        assert!(FieldPipeline::new(VibrationSettings::default(), f64::INFINITY).is_ok());
    }
}
