//! The GP and the planner, on a thread of their own so that neither an observation update nor a
//! plan nor a map ever holds up IMU ingestion: the control loop sends [`Request`]s and reads
//! [`Reply`]s. Pending requests are served plan first, then observations in order, and of
//! several pending map requests only the latest.

use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::DMatrix;
use uibo_core::planner::MapCache;
use uibo_core::{Planner, SquaredExponential};
use uibo_sim::field::FieldObservation;

use crate::config::NodeConfig;
use crate::error::{NodeError, Result};
use crate::mission::{PlanRequest, first_goal};

/// What the control loop asks.
#[derive(Debug, Clone)]
pub enum Request {
    /// Add these observations to the GP.
    Observe(Vec<FieldObservation>),
    /// Plan the next goal (asked at the instant given, for the latency).
    Plan(PlanRequest, Instant),
    /// Compute the maps at message time `t`.
    Map(f64),
    /// Exclude the surroundings of this failed goal (`navigation.exclusion_radius`) from
    /// later goals.
    Exclude([f64; 2]),
}

/// How a planned goal was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Choice {
    /// `mission.first_goal` (or the box's centre): there is no observation yet.
    First,
    /// The acquisition's maximiser.
    Acquisition,
    /// The acquisition chose the robot's own position (nearer than `mission.min_goal_distance`
    /// and the goal tolerance); the cell of the largest posterior std beyond that was taken.
    MostUncertain,
    /// The acquisition's maximiser lies near a goal that failed; the map cell of the largest
    /// acquisition value outside every exclusion (and beyond the tolerance) was taken.
    OutsideExclusions,
}

/// What the brain answers.
#[derive(Debug, Clone)]
pub enum Reply {
    /// The next goal.
    Planned {
        /// The request.
        request: PlanRequest,
        /// Where (map frame).
        target: [f64; 2],
        /// How it was chosen.
        choice: Choice,
        /// With `planner.safety`, the acquisition goal's path risk `max_t (m + β sqrt(v))` and
        /// whether it is below the threshold (`None` without safety, and for the fallback
        /// goals, which are not safety-checked).
        safety: Option<(f64, bool)>,
        /// When it was asked and how long it took.
        timing: PlanTiming,
    },
    /// Planning failed (the next pose asks again).
    PlanFailed(String),
    /// Observations the GP refused (counted, the rest kept).
    Refused {
        /// How many.
        count: usize,
        /// The first error.
        message: String,
    },
    /// The maps.
    Map(MapSnapshot),
    /// Hyperparameters relearnt off the control path and now in use.
    Relearnt {
        /// Observations they were learnt on.
        observations: usize,
        /// The new lengthscales, signal std and noise std.
        params: String,
    },
    /// Relearning failed (the previous hyperparameters stay).
    RelearnFailed(String),
}

/// Where a plan's time went (wall clock), for the goal log: the end-to-end latency is
/// `queued + planning` plus the reply's way back to the control loop and the goal's write.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanTiming {
    /// When the control loop asked.
    pub asked: Instant,
    /// From the request to the start of the plan: the work in progress when it came, and the
    /// observations sent before it (the plan sees them).
    pub queued: Duration,
    /// The plan itself ([`Brain::plan`]).
    pub planning: Duration,
    /// Observations in the GP it was planned on.
    pub observations: usize,
}

/// The posterior on the map's cells.
#[derive(Debug, Clone, PartialEq)]
pub struct MapSnapshot {
    /// Message time the map was asked at (s).
    pub t: f64,
    /// Observations in the GP.
    pub observations: usize,
    /// Cells along x and y.
    pub shape: (usize, usize),
    /// Posterior mean per cell, row-major (x fastest).
    pub mean: Vec<f64>,
    /// Posterior (latent) std per cell.
    pub std: Vec<f64>,
}

/// A relearn running on a copy of the planner.
struct Learning {
    /// The relearnt planner, its scan cache and a map cache already built for the new
    /// hyperparameters (so that neither the next plan nor the next map rebuilds them).
    handle: JoinHandle<std::result::Result<(Planner<SquaredExponential>, MapCache), String>>,
    /// Observations the copy holds.
    upto: usize,
}

/// The GP, the planner and the map's cache.
pub struct Brain {
    config: NodeConfig,
    planner: Planner<SquaredExponential>,
    cells: DMatrix<f64>,
    map: MapCache,
    observations: Vec<FieldObservation>,
    learning: Option<Learning>,
    learnt_at: usize,
    excluded: Vec<[f64; 2]>,
    last_safety: Option<(f64, bool)>,
}

impl std::fmt::Debug for Brain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Brain")
            .field("observations", &self.planner.len())
            .finish_non_exhaustive()
    }
}

/// The symmetric 2×2 matrix of an x-y covariance `[c_xx, c_xy, c_yy]`.
fn covariance(c: [f64; 3]) -> DMatrix<f64> {
    DMatrix::from_row_slice(2, 2, &[c[0], c[1], c[1], c[2]])
}

/// The centres of the map's cells (row-major, x fastest).
pub fn cell_centres(config: &NodeConfig) -> DMatrix<f64> {
    let (w, h) = config.grid_shape();
    let r = config.map.resolution;
    let [bx, by] = config.planner.bounds;
    DMatrix::from_fn(w * h, 2, |k, c| {
        if c == 0 {
            bx[0] + ((k % w) as f64 + 0.5) * r
        } else {
            by[0] + ((k / w) as f64 + 0.5) * r
        }
    })
}

impl Brain {
    /// A brain with no observations.
    pub fn new(config: NodeConfig) -> Result<Self> {
        let planner = config.planner.planner()?;
        let cells = cell_centres(&config);
        let map = MapCache::new(&cells)?;
        Ok(Brain {
            config,
            planner,
            cells,
            map,
            observations: Vec::new(),
            learning: None,
            learnt_at: 0,
            excluded: Vec::new(),
            last_safety: None,
        })
    }

    /// Every observation the GP holds, in order.
    pub fn observations(&self) -> &[FieldObservation] {
        &self.observations
    }

    /// Starts a relearn on a copy of the planner when `planner.relearn_every` more
    /// observations arrived since the last one (and none is running).
    fn maybe_relearn(&mut self) {
        let every = self.config.planner.relearn_every;
        let n = self.observations.len();
        if every == 0 || self.learning.is_some() || n < self.learnt_at + every {
            return;
        }
        let mut copy = self.planner.clone();
        let cells = self.cells.clone();
        let spawned = std::thread::Builder::new()
            .name("uibo-learn".into())
            .spawn(move || {
                // On one core (a pool of one thread, so every solve in it is sequential): the
                // others stay with the brain's plans and the control loop. The result does not
                // depend on the number of threads.
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(1)
                    .thread_name(|_| "uibo-learn-pool".into())
                    .build()
                    .map_err(|e| e.to_string())?;
                pool.install(|| {
                    copy.relearn().map_err(|e| e.to_string())?;
                    copy.prepare().map_err(|e| e.to_string())?;
                    let mut map = MapCache::new(&cells).map_err(|e| e.to_string())?;
                    let here = [cells[(0, 0)], cells[(0, 1)]];
                    copy.map_values(&here, &mut map, true, false)
                        .map_err(|e| e.to_string())?;
                    Ok((copy, map))
                })
            });
        if let Ok(handle) = spawned {
            self.learning = Some(Learning { handle, upto: n });
            self.learnt_at = n;
        }
    }

    /// Takes a finished relearn: the copy gets the observations that arrived meanwhile and
    /// replaces the planner.
    fn take_relearnt(&mut self) -> Option<Reply> {
        if !self.learning.as_ref()?.handle.is_finished() {
            return None;
        }
        let learning = self.learning.take()?;
        let result = learning
            .handle
            .join()
            .unwrap_or_else(|_| Err("the learning thread panicked".into()));
        let (mut copy, map) = match result {
            Ok(learnt) => learnt,
            Err(e) => return Some(Reply::RelearnFailed(e)),
        };
        for o in &self.observations[learning.upto..] {
            let c = o.pose.cov;
            let cov = covariance(c);
            if let Err(e) = copy.observe_with_covariance(&[o.pose.x, o.pose.y], &cov, o.vibration) {
                return Some(Reply::RelearnFailed(e.to_string()));
            }
        }
        let gp = copy.gp();
        let params = format!(
            "lengthscales {:?}, signal std {:.4}, noise std {:.4}",
            gp.kernel().lengthscales(),
            gp.kernel().signal_std(),
            gp.noise_std()
        );
        self.planner = copy;
        self.map = map;
        Some(Reply::Relearnt {
            observations: learning.upto,
            params,
        })
    }

    /// The posterior mean and std at `points` (rows), for the session's map.
    pub fn predict(&mut self, points: &DMatrix<f64>) -> Result<(Vec<f64>, Vec<f64>)> {
        let mut cache = MapCache::new(points)?;
        let here = [points[(0, 0)], points[(0, 1)]];
        let v = self.planner.map_values(&here, &mut cache, true, false)?;
        Ok((
            v.mean,
            v.variance.iter().map(|v| v.max(0.0).sqrt()).collect(),
        ))
    }

    /// Waits for a running relearn, so that a session is written with the final planner.
    pub fn settle(&mut self) -> Option<Reply> {
        while self
            .learning
            .as_ref()
            .is_some_and(|l| !l.handle.is_finished())
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        self.take_relearnt()
    }

    /// The planner.
    pub fn planner(&self) -> &Planner<SquaredExponential> {
        &self.planner
    }

    /// Adds `observations`; returns how many the GP refused and the first reason.
    pub fn observe(&mut self, observations: &[FieldObservation]) -> (usize, Option<String>) {
        let mut refused = (0, None);
        for o in observations {
            let c = o.pose.cov;
            let cov = covariance(c);
            match self
                .planner
                .observe_with_covariance(&[o.pose.x, o.pose.y], &cov, o.vibration)
            {
                Ok(()) => self.observations.push(*o),
                Err(e) => {
                    refused.0 += 1;
                    refused.1.get_or_insert_with(|| e.to_string());
                }
            }
        }
        self.maybe_relearn();
        refused
    }

    /// The next goal from `request.from`.
    pub fn plan(&mut self, request: &PlanRequest) -> Result<([f64; 2], Choice)> {
        let from = request.from;
        self.last_safety = None;
        if self.planner.is_empty() {
            return Ok((
                first_goal(&self.config.mission, &self.config.planner),
                Choice::First,
            ));
        }
        let c = from.cov;
        let cov = covariance(c);
        let s = self
            .planner
            .suggest_with_covariance(&[from.x, from.y], &cov)?;
        let target = [s.target[0], s.target[1]];
        let mission = &self.config.mission;
        let tolerance = mission.goal_tolerance.max(mission.min_goal_distance);
        let away = (target[0] - from.x).hypot(target[1] - from.y) > tolerance;
        if away && self.allowed(target) {
            self.last_safety = s.risk.map(|r| (r, s.safe));
            return Ok((target, Choice::Acquisition));
        }
        let here = [from.x, from.y];
        let (scores, choice) = if away {
            let v = self.planner.map_values(&here, &mut self.map, false, true)?;
            (v.acquisition, Choice::OutsideExclusions)
        } else {
            (self.map(from.t)?.std, Choice::MostUncertain)
        };
        let usable = |k: &usize| {
            let c = [self.cells[(*k, 0)], self.cells[(*k, 1)]];
            (c[0] - from.x).hypot(c[1] - from.y) > tolerance && self.allowed(c)
        };
        let best = (0..scores.len())
            .filter(usable)
            .max_by(|&a, &b| scores[a].total_cmp(&scores[b]))
            .unwrap_or(0);
        Ok(([self.cells[(best, 0)], self.cells[(best, 1)]], choice))
    }

    /// Whether `p` lies outside every excluded disc.
    fn allowed(&self, p: [f64; 2]) -> bool {
        let r = self.config.navigation.exclusion_radius;
        self.excluded
            .iter()
            .all(|e| (p[0] - e[0]).hypot(p[1] - e[1]) > r)
    }

    /// Excludes the surroundings of the failed goal `target` from later goals.
    pub fn exclude(&mut self, target: [f64; 2]) {
        self.excluded.push(target);
    }

    /// The posterior mean and std on the map's cells.
    pub fn map(&mut self, t: f64) -> Result<MapSnapshot> {
        let here = [self.cells[(0, 0)], self.cells[(0, 1)]];
        let v = self.planner.map_values(&here, &mut self.map, true, false)?;
        Ok(MapSnapshot {
            t,
            observations: self.planner.len(),
            shape: self.config.grid_shape(),
            mean: v.mean,
            std: v.variance.iter().map(|v| v.max(0.0).sqrt()).collect(),
        })
    }

    /// Runs the brain on its own thread until the request channel closes; `wake` (if any) is
    /// called after each reply is sent, so that a control loop blocked in a poll reads it at
    /// once.
    pub fn spawn(
        mut self,
        wake: Option<Box<dyn Fn() + Send>>,
    ) -> Result<(Sender<Request>, Receiver<Reply>, JoinHandle<Brain>)> {
        let (req_tx, req_rx) = mpsc::channel::<Request>();
        let (rep_tx, rep_rx) = mpsc::channel::<Reply>();
        let handle = std::thread::Builder::new()
            .name("uibo-brain".into())
            .spawn(move || {
                let wake = wake.unwrap_or_else(|| Box::new(|| {}));
                self.serve(&req_rx, &rep_tx, wake.as_ref());
                self
            })
            .map_err(|e| NodeError::Thread(e.to_string()))?;
        Ok((req_tx, rep_rx, handle))
    }

    fn serve(&mut self, requests: &Receiver<Request>, replies: &Sender<Reply>, wake: &dyn Fn()) {
        let send = |reply: Reply| {
            let ok = replies.send(reply).is_ok();
            wake();
            ok
        };
        loop {
            if let Some(reply) = self.take_relearnt()
                && !send(reply)
            {
                return;
            }
            let first = match requests.recv_timeout(Duration::from_millis(100)) {
                Ok(r) => r,
                Err(RecvTimeoutError::Timeout) => continue,
                Err(RecvTimeoutError::Disconnected) => return,
            };
            let mut pending = vec![first];
            pending.extend(requests.try_iter());
            let mut map = None;
            let mut plans = Vec::new();
            let mut observations = Vec::new();
            for r in pending {
                match r {
                    Request::Observe(o) => observations.extend(o),
                    Request::Plan(p, at) => plans.push((p, at)),
                    Request::Map(t) => map = Some(t),
                    Request::Exclude(target) => self.exclude(target),
                }
            }
            // Observations made before the plan was asked are in this batch: the plan sees
            // them (the loop sends them first).
            let (refused, message) = self.observe(&observations);
            if refused > 0 {
                send(Reply::Refused {
                    count: refused,
                    message: message.unwrap_or_default(),
                });
            }
            for (request, asked) in plans {
                let started = Instant::now();
                let planned = self.plan(&request);
                let timing = PlanTiming {
                    asked,
                    queued: started.saturating_duration_since(asked),
                    planning: started.elapsed(),
                    observations: self.planner.len(),
                };
                let reply = match planned {
                    Ok((target, choice)) => Reply::Planned {
                        request,
                        target,
                        choice,
                        safety: self.last_safety,
                        timing,
                    },
                    Err(e) => Reply::PlanFailed(e.to_string()),
                };
                if !send(reply) {
                    return;
                }
            }
            if let Some(t) = map {
                let reply = match self.map(t) {
                    Ok(m) => Reply::Map(m),
                    Err(e) => Reply::PlanFailed(format!("map: {e}")),
                };
                if !send(reply) {
                    return;
                }
            }
            // While the robot drives: the next plan then pays only for the observations made
            // after this (an error here is the next plan's to report).
            if !observations.is_empty() {
                let _ = self.planner.prepare();
            }
        }
    }
}

/// A value scaled into an occupancy cell: `round(100 (v − lo)/(hi − lo))` clamped to
/// `0..=100`; NaN is unknown (`-1`).
pub fn occupancy(v: f64, [lo, hi]: [f64; 2]) -> i8 {
    if v.is_nan() {
        return -1;
    }
    (100.0 * (v - lo) / (hi - lo)).round().clamp(0.0, 100.0) as i8
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::PlanReason;
    use uibo_sim::field::PoseSample;

    #[test]
    fn occupancy_scales_and_clamps() {
        assert_eq!(occupancy(0.0, [0.0, 1.0]), 0);
        assert_eq!(occupancy(0.504, [0.0, 1.0]), 50);
        assert_eq!(occupancy(0.506, [0.0, 1.0]), 51);
        assert_eq!(occupancy(2.0, [0.0, 1.0]), 100);
        assert_eq!(occupancy(-2.0, [0.0, 1.0]), 0);
        assert_eq!(occupancy(f64::NAN, [0.0, 1.0]), -1);
        assert_eq!(occupancy(1.5, [1.0, 2.0]), 50);
    }

    #[test]
    fn cells_cover_the_box_row_major() {
        let config = NodeConfig::parse(
            "[planner]\nbounds = [[-1, 2], [0, 1]]\n[map]\nresolution = 0.5\n",
            "t",
        )
        .unwrap();
        assert_eq!(config.grid_shape(), (6, 2));
        let c = cell_centres(&config);
        assert_eq!(c.nrows(), 12);
        assert_eq!((c[(0, 0)], c[(0, 1)]), (-0.75, 0.25));
        assert_eq!((c[(5, 0)], c[(5, 1)]), (1.75, 0.25));
        assert_eq!((c[(6, 0)], c[(6, 1)]), (-0.75, 0.75));
    }

    /// The map is the planner's posterior: at an observed cell the mean is near the value and
    /// the std small; far away the prior.
    #[test]
    fn the_map_is_the_posterior_and_plans_stay_in_the_box() {
        let config = NodeConfig::default();
        let mut brain = Brain::new(config.clone()).unwrap();
        let from = PoseSample {
            t: 0.0,
            x: 1.0,
            y: 1.0,
            cov: [0.01, 0.0, 0.01],
        };
        let request = PlanRequest {
            from,
            reason: PlanReason::Start,
        };
        let (first, choice) = brain.plan(&request).unwrap();
        assert_eq!((first, choice), ([10.0, 10.0], Choice::First));
        let obs: Vec<FieldObservation> = (0..40)
            .map(|k| FieldObservation {
                t: k as f64,
                pose: PoseSample {
                    t: k as f64,
                    x: 1.25 + 0.01 * k as f64,
                    y: 1.25,
                    cov: [0.01, 0.0, 0.01],
                },
                vibration: 0.9,
            })
            .collect();
        assert_eq!(brain.observe(&obs).0, 0);
        let m = brain.map(5.0).unwrap();
        let w = m.shape.0;
        let near = 2 * w + 2; // the cell centred at (1.25, 1.25)
        assert!((m.mean[near] - 0.9).abs() < 0.05, "{}", m.mean[near]);
        assert!(m.std[near] < 0.1, "{}", m.std[near]);
        let far = m.mean.len() - 1;
        assert!((m.mean[far] - config.planner.mean).abs() < 1e-3);
        assert!((m.std[far] - config.planner.signal_std).abs() < 1e-3);
        for _ in 0..3 {
            let (g, _) = brain.plan(&request).unwrap();
            assert!(config.planner.contains(g), "{g:?}");
        }
    }

    fn observation(k: usize) -> FieldObservation {
        let x = 0.5 + 0.37 * (k % 23) as f64;
        let y = 0.5 + 0.41 * (k % 19) as f64;
        FieldObservation {
            t: k as f64,
            pose: PoseSample {
                t: k as f64,
                x,
                y,
                cov: [0.01, 0.0, 0.01],
            },
            vibration: 0.5 + 0.3 * (0.4 * x).sin() * (0.3 * y).cos(),
        }
    }

    /// Relearning runs on a copy: the planner keeps taking observations meanwhile, and the
    /// relearnt planner that replaces it holds all of them, with new hyperparameters.
    #[test]
    fn relearning_happens_on_a_copy_and_keeps_every_observation() {
        let mut config = NodeConfig::default();
        config.planner.relearn_every = 30;
        config.planner.lengthscale = 0.3; // far from the data's
        let mut brain = Brain::new(config.clone()).unwrap();
        let before = brain.planner().gp().kernel().lengthscales().to_vec();
        let obs: Vec<FieldObservation> = (0..45).map(observation).collect();
        assert_eq!(brain.observe(&obs[..30]).0, 0);
        assert!(brain.learning.is_some(), "started after 30");
        // observations keep arriving while it learns
        assert_eq!(brain.observe(&obs[30..]).0, 0);
        assert_eq!(brain.planner().gp().kernel().lengthscales(), &before[..]);
        match brain.settle() {
            Some(Reply::Relearnt { observations, .. }) => assert_eq!(observations, 30),
            other => panic!("{other:?}"),
        }
        assert_eq!(
            brain.planner().len(),
            45,
            "the 15 made meanwhile were added"
        );
        assert_eq!(brain.observations().len(), 45);
        let after = brain.planner().gp().kernel().lengthscales().to_vec();
        assert!(after[0] > 2.0 * before[0], "{before:?} -> {after:?}");
        // the swapped planner's posterior is a fit of the new prior on all 45
        let (inputs, targets) = brain.planner().observations();
        let fitted = brain.planner().gp().fit(inputs, targets).unwrap();
        let m = brain.map(0.0).unwrap();
        let cells = uibo_core::Inputs::from_points(&brain.cells).unwrap();
        let p = fitted.predict(&cells).unwrap();
        for (a, b) in m.mean.iter().zip(p.mean.iter()) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
        // no second relearn before 30 more
        assert!(brain.learning.is_none());
        brain.observe(&(45..59).map(observation).collect::<Vec<_>>());
        assert!(brain.learning.is_none(), "59 < 30 + 30");
        brain.observe(&[observation(59)]);
        assert!(brain.learning.is_some(), "60 = 30 + 30");
    }

    /// A goal near a failed one is never planned: the acquisition's maximiser there is
    /// replaced by the best cell outside every exclusion.
    #[test]
    fn excluded_targets_are_not_planned_again() {
        let config = NodeConfig::default();
        let mut brain = Brain::new(config.clone()).unwrap();
        let obs: Vec<FieldObservation> = (0..40).map(observation).collect();
        brain.observe(&obs);
        let request = PlanRequest {
            from: PoseSample {
                t: 50.0,
                x: 5.0,
                y: 5.0,
                cov: [0.01, 0.0, 0.01],
            },
            reason: PlanReason::Start,
        };
        let (first, choice) = brain.plan(&request).unwrap();
        assert_eq!(choice, Choice::Acquisition);
        brain.exclude(first);
        let (second, choice) = brain.plan(&request).unwrap();
        let r = config.navigation.exclusion_radius;
        assert!((second[0] - first[0]).hypot(second[1] - first[1]) > r);
        assert_eq!(choice, Choice::OutsideExclusions);
        // it is the best allowed cell by the acquisition
        let v = brain
            .planner
            .map_values(&[5.0, 5.0], &mut brain.map, false, true)
            .unwrap();
        let best_allowed = (0..v.acquisition.len())
            .filter(|&k| {
                let c = [brain.cells[(k, 0)], brain.cells[(k, 1)]];
                (c[0] - first[0]).hypot(c[1] - first[1]) > r
                    && (c[0] - 5.0).hypot(c[1] - 5.0)
                        > config
                            .mission
                            .goal_tolerance
                            .max(config.mission.min_goal_distance)
            })
            .max_by(|&a, &b| v.acquisition[a].total_cmp(&v.acquisition[b]))
            .unwrap();
        assert_eq!(
            second,
            [
                brain.cells[(best_allowed, 0)],
                brain.cells[(best_allowed, 1)]
            ]
        );
    }
}
