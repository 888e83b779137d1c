//! One trial: one method on one scenario from a seed (docs/method.md §6).
//!
//! Iteration `t`: the planner chooses `x_t` from the last estimate `x̂_{t-1}`; the robot drives a
//! straight line from its true position to `x_t + e_e` (clipped to the domain); observations are
//! taken on arrival (`z_t = f(x̃_t) + e_n`) or along the path; localisation reports `x̂` with its
//! covariance. UIBO stores `N(x̂, Σ)`; BO and UBO store the point `x̂`. The first observation is
//! taken at the start (iteration 0).

use nalgebra::DMatrix;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};
use uibo_core::arrival::{ArrivalModel, ConstantArrival};
use uibo_core::planner::{Information, RelearnPolicy};
use uibo_core::surrogate::{Model, Surrogate};
use uibo_core::{GpParams, Inputs, LearnOptions, Planner, PlannerConfig, SquaredExponential};

use crate::config::{Experiment, ExperimentConfig, Hyperparameters, ObservationMode};
use crate::domain::Domain;
use crate::error::Result;
use crate::localisation::{Localiser, arrival_model};
use crate::method::{Awareness, MethodSpec};
use crate::metrics;
use crate::seeds::{self, Stream};
use crate::terrain::{RkhsTerrain, Terrain};
use crate::vibration::VibrationEstimator;

/// One observation as the planner received it, with the truth beside it.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Simulated time (s).
    pub time: f64,
    /// Where the robot really was.
    pub true_in_world: Vec<f64>,
    /// Where localisation said it was.
    pub estimate_in_world: Vec<f64>,
    /// The isotropic variance localisation reported.
    pub estimate_variance: f64,
    /// The observed vibration.
    pub value: f64,
    /// The true vibration `f` at the true location.
    pub vibration: f64,
    /// The planner iteration it belongs to.
    pub iteration: usize,
}

/// One planner iteration (iteration 0 is the first observation at the start).
#[derive(Debug, Clone, PartialEq)]
pub struct IterationRecord {
    /// Iteration index.
    pub iteration: usize,
    /// Simulated time at arrival (s).
    pub time: f64,
    /// The planner's target (the start for iteration 0).
    pub target_in_world: Vec<f64>,
    /// The true position on arrival.
    pub true_in_world: Vec<f64>,
    /// The localisation estimate on arrival.
    pub estimate_in_world: Vec<f64>,
    /// Its reported isotropic variance.
    pub estimate_variance: f64,
    /// The last observation taken in this iteration.
    pub observation: f64,
    /// Mean true vibration over this iteration's observations.
    pub vibration: f64,
    /// Cumulative true distance travelled.
    pub distance: f64,
}

/// Everything one trial produced.
#[derive(Debug, Clone)]
pub struct TrialResult {
    /// The method's name.
    pub method: String,
    /// Trial index.
    pub trial: usize,
    /// The start position.
    pub start_in_world: Vec<f64>,
    /// One record per iteration.
    pub iterations: Vec<IterationRecord>,
    /// Every observation.
    pub observations: Vec<Observation>,
    /// RMSE of the final posterior mean on the metric grid.
    pub rmse: f64,
    /// WRMSE of the final posterior mean on the metric grid.
    pub wrmse: f64,
    /// True distance travelled.
    pub distance: f64,
    /// Mean true vibration at the observation locations.
    pub mean_vibration: f64,
    /// The final posterior (on input means for BO and UBO): the exact GP, or the sparse GP
    /// if the trial outgrew it.
    pub posterior: Model<SquaredExponential>,
}

/// The terrain of `trial` (common to every method).
pub fn terrain(experiment: &Experiment, trial: usize) -> Result<RkhsTerrain> {
    let config = experiment.config();
    let t = &config.terrain;
    let mut rng = seeds::rng(config.seed, trial, Stream::Terrain);
    RkhsTerrain::sample(
        experiment.domain(),
        t.lengthscale,
        t.signal_std,
        t.mean,
        t.centres,
        &mut rng,
    )
}

/// The start position of `trial` (common to every method).
pub fn start(experiment: &Experiment, trial: usize) -> Result<Vec<f64>> {
    let domain = experiment.domain();
    let mut rng = seeds::rng(experiment.config().seed, trial, Stream::Start);
    let u: Vec<f64> = (0..domain.dim()).map(|_| rng.random::<f64>()).collect();
    Ok(domain.from_unit(&u))
}

/// The GP prior every method of the experiment shares (the true hyperparameters unless the
/// planner section overrides them).
pub fn gp_params(experiment: &Experiment) -> Result<uibo_core::Gp<SquaredExponential>> {
    let config = experiment.config();
    let dim = experiment.domain().dim();
    let p = &config.planner;
    let kernel = SquaredExponential::isotropic(
        dim,
        p.lengthscale.unwrap_or(config.terrain.lengthscale),
        p.signal_std.unwrap_or(config.terrain.signal_std),
    )?;
    Ok(
        GpParams::new(kernel, p.noise_std.unwrap_or(config.noise.observation_std))
            .with_mean(p.mean.unwrap_or(config.terrain.mean))
            .check()?,
    )
}

/// The planner of `method` in `trial`.
pub fn planner(
    experiment: &Experiment,
    method: MethodSpec,
    trial: usize,
) -> Result<Planner<SquaredExponential>> {
    let config = experiment.config();
    let domain = experiment.domain();
    let gp = gp_params(experiment)?;
    let dim = domain.dim();
    let query_variance = config.noise.query_std * config.noise.query_std;
    // The paper's methods are told one constant Σ_x (through the arrival-model interface, which
    // folds a constant model into Σ_x); the aware ones the localisation model's own predictor.
    let arrival = if method.awareness != Awareness::None {
        arrival_model(
            experiment.localisation_model(),
            dim,
            config.noise.execution_std,
        )
    } else {
        ArrivalModel::new(ConstantArrival::isotropic(dim, query_variance)?)
    };
    let mut pc = PlannerConfig::new(gp.clone(), domain.bounds())
        .with_method(method.method)
        .with_acquisition(method.acquisition)
        .with_query_variance(query_variance)
        .with_arrival(arrival)
        .with_seed(seeds::stream_seed(config.seed, trial, Stream::Planner));
    if method.awareness == Awareness::Full {
        pc = pc.with_information(Information::Reduction);
    }
    (pc.kappa, pc.gamma) = config.planner.weights(&method.name());
    pc.unscented_k = config.planner.unscented_k;
    if config.planner.hyperparameters == Hyperparameters::Learnt {
        let options = LearnOptions::for_gp(&gp).with_restarts(2, 0);
        pc = pc.with_learning(options, RelearnPolicy::Every(config.planner.relearn_every));
    }
    Ok(Planner::new(pc)?)
}

fn normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    StandardNormal.sample(rng)
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// The mutable world of one trial run.
struct World<'a> {
    config: &'a ExperimentConfig,
    terrain: &'a dyn Terrain,
    localiser: Localiser,
    planner: Planner<SquaredExponential>,
    loc_rng: rand_chacha::ChaCha8Rng,
    obs_rng: rand_chacha::ChaCha8Rng,
    imu: Option<VibrationEstimator>,
    true_in_world: Vec<f64>,
    time: f64,
    distance: f64,
    observations: Vec<Observation>,
    estimate_in_world: Vec<f64>,
    /// The variance localisation reported with `estimate_in_world`.
    estimate_variance: f64,
}

impl World<'_> {
    /// Observes at the current true position with localisation, and tells the planner.
    fn observe(&mut self, value: f64, iteration: usize) -> Result<()> {
        let (estimate, variance) = self
            .localiser
            .estimate(&self.true_in_world, &mut self.loc_rng);
        let dim = estimate.len();
        let told = self
            .config
            .localisation
            .constant_variance
            .unwrap_or(variance);
        let cov = DMatrix::from_diagonal_element(dim, dim, told);
        self.planner
            .observe_with_covariance(&estimate, &cov, value)?;
        self.estimate_in_world = estimate.clone();
        self.estimate_variance = variance;
        self.observations.push(Observation {
            time: self.time,
            true_in_world: self.true_in_world.clone(),
            estimate_in_world: estimate,
            estimate_variance: variance,
            value,
            vibration: self.terrain.value(&self.true_in_world),
            iteration,
        });
        Ok(())
    }

    fn noisy_value(&mut self) -> f64 {
        self.terrain.value(&self.true_in_world)
            + self.config.noise.observation_std * normal(&mut self.obs_rng)
    }

    /// Drives in a straight line to `to`, observing along the way in path mode.
    fn drive(&mut self, to: &[f64], mode: ObservationMode, iteration: usize) -> Result<()> {
        let from = self.true_in_world.clone();
        let length = dist(&from, to);
        let speed = self.config.observations.speed;
        match mode {
            ObservationMode::Arrival => {
                self.localiser.travel(&from, to, &mut self.loc_rng);
                self.true_in_world = to.to_vec();
                self.distance += length;
                self.time += length / speed;
                let z = self.noisy_value();
                self.observe(z, iteration)?;
            }
            ObservationMode::Path => {
                // Step along the segment: IMU samples at the IMU rate, or observations every
                // `spacing`; an observation always closes the segment so the planner knows
                // where it arrived.
                let step = if self.imu.is_some() {
                    speed / self.config.observations.imu_rate_hz
                } else {
                    self.config.observations.spacing
                };
                let mut cuts: Vec<f64> = (1..)
                    .map(|k| k as f64 * step)
                    .take_while(|d| *d < length - 1e-12)
                    .collect();
                cuts.push(length);
                let mut prev = from.clone();
                for d in cuts {
                    let s = if length > 0.0 { d / length } else { 1.0 };
                    let p: Vec<f64> = from.iter().zip(to).map(|(a, b)| a + s * (b - a)).collect();
                    self.localiser.travel(&prev, &p, &mut self.loc_rng);
                    let moved = dist(&prev, &p);
                    self.distance += moved;
                    self.time += moved / speed;
                    self.true_in_world = p.clone();
                    prev = p;
                    if self.imu.is_some() {
                        let amplitude = self.terrain.value(&self.true_in_world);
                        let accel = crate::field_robot::imu_vertical_acceleration(
                            self.config.vibration_settings().gravity,
                            amplitude,
                            normal(&mut self.obs_rng),
                        );
                        let posted = self
                            .imu
                            .as_mut()
                            .and_then(|imu| imu.push(self.time, accel, speed));
                        if let Some(v) = posted {
                            self.observe(v, iteration)?;
                        }
                    } else {
                        let z = self.noisy_value();
                        self.observe(z, iteration)?;
                    }
                }
                if self.imu.is_some() {
                    // The planner plans from where localisation says the robot arrived.
                    let (estimate, variance) = self
                        .localiser
                        .estimate(&self.true_in_world, &mut self.loc_rng);
                    self.estimate_in_world = estimate;
                    self.estimate_variance = variance;
                }
            }
        }
        Ok(())
    }
}

/// Runs `method` on `trial` of the experiment.
pub fn run_trial(experiment: &Experiment, method: MethodSpec, trial: usize) -> Result<TrialResult> {
    let terrain = terrain(experiment, trial)?;
    let start_in_world = start(experiment, trial)?;
    run_trial_on(experiment, method, trial, &terrain, &start_in_world)
}

/// What an observer sees at the end of each iteration (including iteration 0).
#[derive(Debug)]
pub struct IterationView<'a> {
    /// The iteration just finished.
    pub record: &'a IterationRecord,
    /// Every observation so far.
    pub observations: &'a [Observation],
    /// The planner after this iteration's observations.
    pub planner: &'a Planner<SquaredExponential>,
}

/// The error an iteration observer may return; it stops the trial.
pub type ObserverError = Box<dyn std::error::Error + Send + Sync>;

/// Runs `method` on a given terrain and start (the building block of [`run_trial`]; bring your
/// own [`Terrain`] over the experiment's domain here).
pub fn run_trial_on(
    experiment: &Experiment,
    method: MethodSpec,
    trial: usize,
    terrain: &dyn Terrain,
    start_in_world: &[f64],
) -> Result<TrialResult> {
    run_trial_observed(
        experiment,
        method,
        trial,
        terrain,
        start_in_world,
        &mut |_| Ok(()),
    )
}

/// As [`run_trial_on`], calling `observer` at the end of every iteration (for example to log the
/// posterior while the trial runs). An observer error stops the trial.
pub fn run_trial_observed(
    experiment: &Experiment,
    method: MethodSpec,
    trial: usize,
    terrain: &dyn Terrain,
    start_in_world: &[f64],
    observer: &mut dyn FnMut(&IterationView<'_>) -> std::result::Result<(), ObserverError>,
) -> Result<TrialResult> {
    let config = experiment.config();
    let domain = experiment.domain();
    let mode = config.observations.mode;
    let imu = if mode == ObservationMode::Path && config.observations.imu {
        Some(VibrationEstimator::new(config.vibration_settings())?)
    } else {
        None
    };
    let mut exec_rng = seeds::rng(config.seed, trial, Stream::Execution);
    let mut world = World {
        config,
        terrain,
        localiser: Localiser::new(
            experiment.localisation_model().clone(),
            domain.dim(),
            start_in_world,
        ),
        planner: planner(experiment, method, trial)?,
        loc_rng: seeds::rng(config.seed, trial, Stream::Localisation),
        obs_rng: seeds::rng(config.seed, trial, Stream::Observation),
        imu,
        true_in_world: start_in_world.to_vec(),
        time: 0.0,
        distance: 0.0,
        observations: Vec::new(),
        estimate_in_world: start_in_world.to_vec(),
        estimate_variance: 0.0,
    };
    let z0 = world.noisy_value();
    world.observe(z0, 0)?;
    let mut iterations = Vec::with_capacity(config.iterations + 1);
    let record = |world: &World<'_>, iteration: usize, target: Vec<f64>, first: usize| {
        let last = world.observations.last();
        let obs = &world.observations[first.min(world.observations.len())..];
        let vibration = if obs.is_empty() {
            world.terrain.value(&world.true_in_world)
        } else {
            obs.iter().map(|o| o.vibration).sum::<f64>() / obs.len() as f64
        };
        IterationRecord {
            iteration,
            time: world.time,
            target_in_world: target,
            true_in_world: world.true_in_world.clone(),
            estimate_in_world: world.estimate_in_world.clone(),
            estimate_variance: last.map(|o| o.estimate_variance).unwrap_or(f64::NAN),
            observation: last.map(|o| o.value).unwrap_or(f64::NAN),
            vibration,
            distance: world.distance,
        }
    };
    let notify = |world: &World<'_>,
                  rec: &IterationRecord,
                  observer: &mut dyn FnMut(
        &IterationView<'_>,
    ) -> std::result::Result<(), ObserverError>| {
        observer(&IterationView {
            record: rec,
            observations: &world.observations,
            planner: &world.planner,
        })
        .map_err(|e| crate::error::Error::Observer(e.to_string()))
    };
    iterations.push(record(&world, 0, start_in_world.to_vec(), 0));
    notify(&world, &iterations[0], observer)?;
    for t in 1..=config.iterations {
        // The planner is told the estimate's covariance; an arrival model predicts the
        // localisation on arrival from it (the paper's methods do not read it).
        let dim = world.estimate_in_world.len();
        let cov = DMatrix::from_diagonal_element(dim, dim, world.estimate_variance);
        let suggestion = world
            .planner
            .suggest_with_covariance(&world.estimate_in_world, &cov)?;
        let mut executed: Vec<f64> = suggestion
            .target
            .iter()
            .map(|x| x + config.noise.execution_std * normal(&mut exec_rng))
            .collect();
        domain.clip(&mut executed);
        let first = world.observations.len();
        world.drive(&executed, mode, t)?;
        iterations.push(record(&world, t, suggestion.target, first));
        notify(&world, &iterations[t], observer)?;
    }
    let posterior = world
        .planner
        .posterior()
        .cloned()
        .ok_or_else(|| uibo_core::Error::Empty {
            what: "planner observations".into(),
        })?;
    let (rmse, wrmse) = evaluate(&posterior, terrain, domain, config.metrics.grid)?;
    let mean_vibration = world.observations.iter().map(|o| o.vibration).sum::<f64>()
        / world.observations.len() as f64;
    Ok(TrialResult {
        method: method.name(),
        trial,
        start_in_world: start_in_world.to_vec(),
        iterations,
        observations: world.observations,
        rmse,
        wrmse,
        distance: world.distance,
        mean_vibration,
        posterior,
    })
}

/// RMSE and WRMSE of a posterior mean at deterministic grid points against the terrain.
pub fn evaluate<P: Surrogate + ?Sized>(
    posterior: &P,
    terrain: &dyn Terrain,
    domain: &Domain,
    grid: usize,
) -> Result<(f64, f64)> {
    let pts = domain.grid(grid);
    let dim = domain.dim();
    let flat: Vec<f64> = pts.iter().flatten().copied().collect();
    let queries = Inputs::from_points(&DMatrix::from_row_slice(pts.len(), dim, &flat))?;
    let pred = posterior.predict(&queries)?;
    let truth: Vec<f64> = pts.iter().map(|p| terrain.value(p)).collect();
    let mean = pred.mean.as_slice();
    Ok((metrics::rmse(mean, &truth), metrics::wrmse(mean, &truth)))
}
