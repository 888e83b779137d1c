//! The vibration estimator of the field robot (docs/method.md §7): RMS of vertical linear
//! acceleration with gravity removed, over a sliding window of IMU samples, posted at a fixed
//! rate only while the speed is within a band. The field pipeline and the simulated IMU share it.

use std::collections::VecDeque;

use crate::error::{Result, invalid};

/// Settings of the vibration estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct VibrationSettings {
    /// Number of IMU samples in the sliding window (paper: 100).
    pub window: usize,
    /// Posting rate in Hz (paper: 2).
    pub rate_hz: f64,
    /// Lowest speed at which estimates are posted (m/s; paper: 0.4).
    pub min_speed: f64,
    /// Highest speed at which estimates are posted (m/s; paper: 0.7).
    pub max_speed: f64,
    /// Gravity subtracted from the vertical acceleration (m/s²).
    pub gravity: f64,
}

impl Default for VibrationSettings {
    fn default() -> Self {
        VibrationSettings {
            window: 100,
            rate_hz: 2.0,
            min_speed: 0.4,
            max_speed: 0.7,
            gravity: 9.80665,
        }
    }
}

impl VibrationSettings {
    /// Checks the settings.
    pub fn validate(&self) -> Result<()> {
        if self.window == 0 {
            return Err(invalid("vibration.window", 0, "must be ≥ 1"));
        }
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return Err(invalid(
                "vibration.rate_hz",
                self.rate_hz,
                "must be finite and > 0",
            ));
        }
        if !(self.min_speed.is_finite()
            && self.max_speed.is_finite()
            && self.min_speed <= self.max_speed)
        {
            return Err(invalid(
                "vibration.max_speed",
                self.max_speed,
                "need finite min_speed ≤ max_speed",
            ));
        }
        if !self.gravity.is_finite() {
            return Err(invalid("vibration.gravity", self.gravity, "must be finite"));
        }
        Ok(())
    }
}

/// A streaming vibration estimator; memory is bounded by the window.
#[derive(Debug, Clone)]
pub struct VibrationEstimator {
    settings: VibrationSettings,
    samples: VecDeque<f64>,
    last_post: Option<f64>,
}

impl VibrationEstimator {
    /// A new estimator (settings validated).
    pub fn new(settings: VibrationSettings) -> Result<Self> {
        settings.validate()?;
        // The window grows as samples arrive; a huge window (a typo, a fuzzer) must not
        // reserve its whole size up front.
        let cap = settings.window.min(1 << 16);
        Ok(VibrationEstimator {
            settings,
            samples: VecDeque::with_capacity(cap),
            last_post: None,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &VibrationSettings {
        &self.settings
    }

    /// Feeds one IMU sample: time `t` (s), vertical acceleration `accel_z` (m/s², gravity
    /// included) and the current speed (m/s). Returns the estimate
    /// `sqrt(mean over the window of (a_z - g)²)` when one is posted: the window is full, at
    /// least `1/rate_hz` has passed since the last post, and the speed is in the band.
    pub fn push(&mut self, t: f64, accel_z: f64, speed: f64) -> Option<f64> {
        if self.samples.len() == self.settings.window {
            self.samples.pop_front();
        }
        self.samples.push_back(accel_z - self.settings.gravity);
        if self.samples.len() < self.settings.window {
            return None;
        }
        let due = self
            .last_post
            .is_none_or(|last| t - last >= 1.0 / self.settings.rate_hz - 1e-9);
        let in_band = (self.settings.min_speed..=self.settings.max_speed).contains(&speed);
        if !(due && in_band) {
            return None;
        }
        self.last_post = Some(t);
        let mean_sq = self.samples.iter().map(|a| a * a).sum::<f64>() / self.samples.len() as f64;
        Some(mean_sq.sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn estimates_are_the_rms_of_the_last_window_posted_at_the_rate_and_speed_band() {
        let settings = VibrationSettings {
            window: 4,
            rate_hz: 2.0,
            ..VibrationSettings::default()
        };
        let g = settings.gravity;
        let mut est = VibrationEstimator::new(settings).unwrap();
        let mut posts = Vec::new();
        // 10 Hz samples with a_z - g cycling 1, -2, 3, -4; speed 0.5 except a slow stretch
        for k in 0..30 {
            let t = k as f64 * 0.1;
            let a = [1.0, -2.0, 3.0, -4.0][k % 4];
            let speed = if (10..16).contains(&k) { 0.2 } else { 0.5 };
            if let Some(v) = est.push(t, g + a, speed) {
                posts.push((k, v));
            }
        }
        let rms = ((1.0 + 4.0 + 9.0 + 16.0) / 4.0f64).sqrt();
        assert!(posts.iter().all(|(_, v)| (v - rms).abs() < 1e-12));
        let ks: Vec<usize> = posts.iter().map(|(k, _)| *k).collect();
        // first full window at k = 3, then every 5 samples (0.5 s), skipping the slow stretch
        assert_eq!(ks, vec![3, 8, 16, 21, 26]);
    }
}
