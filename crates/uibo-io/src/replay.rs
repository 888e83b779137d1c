//! `uibo replay`: the paper's field pipeline (§5.2, docs/method.md §7) on a recorded ROS 2 bag.
//!
//! 1. The bag is streamed ([`crate::ros2::bag::read_bag`]); IMU samples are fed one by one to
//!    [`uibo_sim::vibration::VibrationEstimator`] (RMS of `linear_acceleration.z − g` over a
//!    sliding window, posted at a rate while the speed is in a band), so memory does not grow
//!    with the IMU message count. The speed is that of the latest pose message: the norm of the
//!    odometry twist's linear velocity, or, when the twist is zero or the pose type has none,
//!    the distance between consecutive pose means over their time difference.
//! 2. Each estimate, stamped with the IMU header time of the sample that posted it, is paired
//!    with the pose mean and the x-y block of the pose covariance (row-major 6×6, top-left 2×2)
//!    linearly interpolated between the bracketing pose messages; estimates outside the pose
//!    time range are dropped. The pair `(u_i, Σ_i, z_i)` is an uncertain-input observation.
//! 3. Two GPs with a squared-exponential kernel (one lengthscale per axis, starting isotropic
//!    at a fifth of the observations' extent) and the GLS-optimal constant mean `m0` are
//!    fitted: the uncertain-input GP on `(u_i, Σ_i)` (expected kernel) and the standard GP on
//!    the means alone. Their hyperparameters `(l_x, l_y, sf, sn)` are learnt by maximising the log
//!    marginal likelihood with COBYLA (the paper's choice), on at most `--learn-max`
//!    observations taken at an even stride; the learnt GP is then fitted on all observations.
//!    Above `--sparse-above` observations both are instead sparse GPs learnt on every
//!    observation ([`fit_sparse`], docs/method.md §10).
//! 4. Outputs (each written atomically): `observations.csv`, `map.csv` (posterior latent mean
//!    and std of both models at the centres of a `grid × grid` lattice over the bounding box of
//!    the observations, padded by 5 %), `map.mcap` (Foxglove: `/map` grid with the four map
//!    fields, `/observations` point cloud, `/path` of pose estimates), and with `--validation`
//!    (CSV `x, y, vibration` measured with precise localisation) `validation.csv`
//!    (`model, rmse, wrmse` of each posterior mean at the validation points, docs/method.md §5).

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use crate::error::{Context as _, Error, Result, ResultExt as _, csv_error};
use nalgebra::DMatrix;
use uibo_core::gp::MeanPolicy;
use uibo_core::learn::LearnReport;
use uibo_core::sparse::{DEFAULT_SPACING, InducingGrid, SparseGp};
use uibo_core::surrogate::{Model, Surrogate};
use uibo_core::{GpParams, Inputs, LearnOptions, Learner, SquaredExponential};
use uibo_sim::Domain;
use uibo_sim::field::FieldPipeline;
use uibo_sim::metrics::{rmse, wrmse};
use uibo_sim::vibration::VibrationSettings;

use crate::atomic::{AtomicFile, write_text};
use crate::live::MapStream;
use crate::mcap_out::{self, MAP, MapGrid, SdkFile};
use crate::results::num;
use crate::ros2::bag::{BagMessage, MessageKind, OnBadMessage, read_bag};
use crate::ros2::cdr::{PoseWithCovariance, Time};
use foxglove::Channel;
use foxglove::messages::{Grid, PointCloud, PosesInFrame};

pub use uibo_sim::field::{FieldObservation, PoseSample, PoseTrack};

/// The pose sample of a ROS pose with covariance at `t`: the mean's x, y and the x-y block of
/// the 6×6 covariance (symmetrised). `uibo-node` pairs with the same.
pub fn pose_sample(t: f64, p: &PoseWithCovariance) -> PoseSample {
    let c = &p.covariance;
    PoseSample {
        t,
        x: p.pose.position.x,
        y: p.pose.position.y,
        cov: [c[0], 0.5 * (c[1] + c[6]), c[7]],
    }
}

/// The speed an odometry message reports: the norm `|v|` of its twist's linear velocity.
/// `uibo-node` uses the same.
pub fn odometry_speed(m: &crate::ros2::cdr::Odometry) -> f64 {
    let l = m.twist.twist.linear;
    (l.x * l.x + l.y * l.y + l.z * l.z).sqrt()
}

/// What reading a bag produced.
#[derive(Debug, Clone, Default)]
pub struct FieldData {
    /// The paired observations in time order.
    pub observations: Vec<FieldObservation>,
    /// The pose track.
    pub track: PoseTrack,
    /// IMU messages read.
    pub imu_messages: u64,
    /// Messages skipped because they did not decode (with `--skip-bad`).
    pub skipped: u64,
    /// Estimates dropped because they fall outside the pose time range.
    pub unpaired: u64,
}

/// The pose message type of the pose topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseType {
    /// `nav_msgs/msg/Odometry` (speed from its twist).
    Odometry,
    /// `geometry_msgs/msg/PoseWithCovarianceStamped` (speed from consecutive poses).
    PoseWithCovariance,
}

impl PoseType {
    /// Every pose type, in the order of their names.
    pub const ALL: [PoseType; 2] = [PoseType::Odometry, PoseType::PoseWithCovariance];

    /// The name on the command line: `odometry`, `pose-with-covariance`.
    pub fn name(self) -> &'static str {
        match self {
            PoseType::Odometry => "odometry",
            PoseType::PoseWithCovariance => "pose-with-covariance",
        }
    }
}

impl std::fmt::Display for PoseType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for PoseType {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        PoseType::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| {
                format!(
                    "unknown pose type {s:?}: expected \"odometry\" or \"pose-with-covariance\""
                )
            })
    }
}

/// What `uibo replay` reads, how it estimates vibration, and where the maps go. [`Default`]
/// holds the paper's settings (§5.2) with empty topics.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayOptions {
    /// The ROS 2 bag (MCAP storage, CDR messages).
    pub bag: PathBuf,
    /// Topic of the `sensor_msgs/msg/Imu` messages.
    pub imu_topic: String,
    /// Topic of the pose estimates.
    pub pose_topic: String,
    /// Message type of the pose topic.
    pub pose_type: PoseType,
    /// Validation CSV (`x, y, vibration` measured with precise localisation).
    pub validation: Option<PathBuf>,
    /// Output folder.
    pub out: PathBuf,
    /// Skip (and count) messages that do not decode instead of stopping.
    pub skip_bad: bool,
    /// IMU samples in the vibration window.
    pub window: usize,
    /// Vibration posting rate (Hz).
    pub rate_hz: f64,
    /// Lowest speed at which estimates are posted (m/s).
    pub min_speed: f64,
    /// Highest speed at which estimates are posted (m/s).
    pub max_speed: f64,
    /// Gravity subtracted from the vertical acceleration (m/s²).
    pub gravity: f64,
    /// Map cells per side.
    pub grid: usize,
    /// Hyperparameters are learnt on at most this many observations (even stride).
    pub learn_max: usize,
    /// Above this many observations both models are sparse GPs learnt on every observation
    /// ([`fit_sparse`]); at or below it, exact GPs learnt on `learn_max` of them.
    pub sparse_above: usize,
    /// Extra random starts of the hyperparameter search.
    pub restarts: usize,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions {
            bag: PathBuf::new(),
            imu_topic: String::new(),
            pose_topic: String::new(),
            pose_type: PoseType::Odometry,
            validation: None,
            out: PathBuf::from("replay"),
            skip_bad: false,
            window: 100,
            rate_hz: 2.0,
            min_speed: 0.4,
            max_speed: 0.7,
            gravity: 9.80665,
            grid: 50,
            learn_max: 500,
            sparse_above: DEFAULT_SPARSE_ABOVE,
            restarts: 2,
        }
    }
}

/// Streams the bag and pairs vibration estimates with poses (steps 1 and 2 of the
/// [module docs](self)).
pub fn read_field_data(args: &ReplayOptions) -> Result<FieldData> {
    let settings = VibrationSettings {
        window: args.window,
        rate_hz: args.rate_hz,
        min_speed: args.min_speed,
        max_speed: args.max_speed,
        gravity: args.gravity,
    };
    // Pairing waits for the end of the bag: every estimate meets the whole track, whatever
    // order the poses were recorded in.
    let mut pipeline = FieldPipeline::new(settings, f64::INFINITY)
        .context("invalid vibration-estimator settings")?;
    let pose_kind = match args.pose_type {
        PoseType::Odometry => MessageKind::Odometry,
        PoseType::PoseWithCovariance => MessageKind::PoseWithCovarianceStamped,
    };
    if args.imu_topic == args.pose_topic {
        return Err(Error::option(
            "--pose-topic",
            format!("--imu-topic and --pose-topic are both {}", args.imu_topic),
        ));
    }
    let topics: BTreeMap<String, MessageKind> = [
        (args.imu_topic.clone(), MessageKind::Imu),
        (args.pose_topic.clone(), pose_kind),
    ]
    .into_iter()
    .collect();
    let on_bad = if args.skip_bad {
        OnBadMessage::Skip
    } else {
        OnBadMessage::Error
    };
    let mut imu_messages = 0u64;
    let stats = read_bag(&args.bag, &topics, on_bad, |event| {
        match event.message {
            BagMessage::Imu(m) => {
                imu_messages += 1;
                let t = stamp_seconds(m.header.stamp, event.log_time);
                pipeline.push_imu(t, m.linear_acceleration.z);
            }
            BagMessage::Odometry(m) => {
                let t = stamp_seconds(m.header.stamp, event.log_time);
                pipeline.push_pose(pose_sample(t, &m.pose), Some(odometry_speed(&m)));
            }
            BagMessage::PoseWithCovarianceStamped(m) => {
                let t = stamp_seconds(m.header.stamp, event.log_time);
                pipeline.push_pose(pose_sample(t, &m.pose), None);
            }
        }
        Ok(())
    })?;
    let (observations, track, unpaired) = pipeline.finish();
    Ok(FieldData {
        observations,
        track,
        imu_messages,
        skipped: stats.skipped.values().sum(),
        unpaired,
    })
}

/// The header stamp in seconds, or the log time when the stamp is zero.
fn stamp_seconds(stamp: Time, log_time_ns: u64) -> f64 {
    if stamp == Time::default() {
        log_time_ns as f64 * 1e-9
    } else {
        stamp.seconds()
    }
}

/// The default of [`ReplayOptions::sparse_above`]: above 10,000 observations the exact GP's
/// fit (cubic) and map (quadratic) become minutes and gigabytes.
pub const DEFAULT_SPARSE_ABOVE: usize = 10_000;

/// A fitted field model: the exact GP, or the sparse one above
/// [`ReplayOptions::sparse_above`] observations (the planner's [`Model`], read through
/// [`Surrogate`]).
pub type FieldGp = Model<SquaredExponential>;

/// Posterior mean and latent std of a field model at the queries.
fn mean_std(model: &FieldGp, queries: &Inputs) -> uibo_core::Result<(Vec<f64>, Vec<f64>)> {
    let p = Surrogate::predict(model, queries)?;
    Ok((
        p.mean.as_slice().to_vec(),
        p.latent_std().as_slice().to_vec(),
    ))
}

/// A fitted model with its learning report.
#[derive(Debug, Clone)]
pub struct FittedModel {
    /// `uncertain` or `standard`.
    pub name: &'static str,
    /// The GP with the learnt hyperparameters, on every observation.
    pub fitted: FieldGp,
    /// What learning achieved (on the subsample for the exact GP, on every observation for the
    /// sparse one).
    pub report: LearnReport,
}

/// Most extra random starts `uibo replay --restarts` accepts.
pub const MAX_RESTARTS: usize = 1000;

/// The x-y covariance of an observation as a PSD 2×2 matrix: negative variances clamp to 0 and
/// the correlation to `[-1, 1]` (EKF covariances can be off by rounding).
fn covariance_matrix(cov: [f64; 3]) -> DMatrix<f64> {
    let xx = cov[0].max(0.0);
    let yy = cov[2].max(0.0);
    let bound = (xx * yy).sqrt();
    let xy = cov[1].clamp(-bound, bound);
    DMatrix::from_row_slice(2, 2, &[xx, xy, xy, yy])
}

/// Learns and fits the uncertain-input and standard GPs (step 3 of the [module docs](self)):
/// exact GPs learnt on at most `learn_max` observations, or, above `sparse_above`
/// observations, sparse GPs learnt on all of them ([`fit_sparse`]).
pub fn fit_models(
    observations: &[FieldObservation],
    learn_max: usize,
    sparse_above: usize,
    restarts: usize,
) -> Result<[FittedModel; 2]> {
    if observations.len() < 2 {
        return Err(Error::invalid(format!(
            "only {} vibration estimates were paired with poses; need at least 2 (check the topics, \
         the speed band and the vibration settings)",
            observations.len()
        )));
    }
    if learn_max < 2 {
        return Err(Error::option(
            "--learn-max",
            "--learn-max must be at least 2",
        ));
    }
    let n = observations.len();
    let means = DMatrix::from_fn(n, 2, |i, q| {
        let p = observations[i].pose;
        if q == 0 { p.x } else { p.y }
    });
    let covs: Vec<DMatrix<f64>> = observations
        .iter()
        .map(|o| covariance_matrix(o.pose.cov))
        .collect();
    let targets: Vec<f64> = observations.iter().map(|o| o.vibration).collect();
    let uncertain = Inputs::from_covariances(&means, &covs).context("observation covariances")?;
    let standard = Inputs::from_points(&means).context("observation means")?;
    if n > sparse_above {
        let (u, s) = rayon::join(
            || fit_sparse("uncertain", &uncertain, &targets, restarts),
            || fit_sparse("standard", &standard, &targets, restarts),
        );
        return Ok([u?, s?]);
    }

    let stride = n.div_ceil(learn_max);
    let subset: Vec<usize> = (0..n).step_by(stride).collect();
    let sub_means = DMatrix::from_fn(subset.len(), 2, |i, q| means[(subset[i], q)]);
    let sub_covs: Vec<DMatrix<f64>> = subset.iter().map(|&i| covs[i].clone()).collect();
    let sub_targets: Vec<f64> = subset.iter().map(|&i| targets[i]).collect();
    let sub_uncertain =
        Inputs::from_covariances(&sub_means, &sub_covs).context("observation covariances")?;
    let sub_standard = Inputs::from_points(&sub_means).context("observation means")?;

    let extent = (0..2)
        .map(|q| {
            let col = means.column(q);
            col.max() - col.min()
        })
        .fold(0.0f64, f64::max)
        .max(1e-3);
    let (mean, std) = uibo_sim::metrics::mean_std(&targets);
    let signal = std.max(1e-3);
    let prior_of = || -> uibo_core::Result<_> {
        let kernel = SquaredExponential::isotropic(2, 0.2 * extent, signal)?;
        let prior = GpParams::new(kernel, 0.5 * signal)
            .with_mean(mean)
            .with_mean_policy(MeanPolicy::Optimal)
            .check()?;
        let options = LearnOptions::for_gp(&prior)
            .with_learner(Learner::Cobyla)
            .with_restarts(restarts, 0)
            .bound(&prior, "lengthscale", 1e-3 * extent, 10.0 * extent)?
            .bound(&prior, "signal_std", 1e-3 * signal, 1e2 * signal)?
            .bound(&prior, "noise_std", 1e-4 * signal, 1e2 * signal)?;
        Ok((prior, options))
    };
    let (prior, options) = prior_of().context("the GP prior of the field data")?;
    let mut out = Vec::with_capacity(2);
    for (name, sub_inputs, inputs) in [
        ("uncertain", &sub_uncertain, &uncertain),
        ("standard", &sub_standard, &standard),
    ] {
        let (learnt, report) = prior
            .learn(sub_inputs, &sub_targets, &options)
            .with_context(|| format!("learning the {name} GP's hyperparameters"))?;
        let fitted = learnt
            .gp()
            .fit(inputs, &targets)
            .with_context(|| format!("fitting the {name} GP"))?;
        out.push(FittedModel {
            name,
            fitted: FieldGp::Exact(Box::new(fitted)),
            report,
        });
    }
    let standard_model = out.pop();
    let uncertain_model = out.pop();
    match (uncertain_model, standard_model) {
        (Some(u), Some(s)) => Ok([u, s]),
        _ => Err(Error::invalid("internal: models missing")),
    }
}

/// Rounds of [`fit_sparse`] at most (each may refine the grid).
const SPARSE_ROUNDS: usize = 4;

/// Evaluations of the bound per start in [`fit_sparse`]'s first round, which only has to find
/// the basin the later rounds converge in (on the field bag the random restarts used ~80
/// evaluations each to reach worse optima than the first start; with 40 the learnt
/// hyperparameters are the same).
const FIRST_ROUND_EVALUATIONS: usize = 40;

/// [`fit_sparse`]'s L-BFGS convergence, a step's relative decrease of the bound (SciPy's
/// L-BFGS-B default, as GPy learns; on the field bag the learnt hyperparameters agree with
/// those at `1e-12` to four digits in half the evaluations).
const F_TOLERANCE: f64 = 2.2e-9;

/// Most inducing points [`fit_sparse`] places (each evaluation of the bound refreshes an
/// `M × M` posterior in `O(M³)`).
pub const MAX_INDUCING: usize = 2048;

/// The sparse GP of one model learnt on every observation: the expected-kernel model
/// (`uibo_core::sparse`, docs/method.md §10) on a grid over the observations' bounding box
/// (padded by 5 %) every [`DEFAULT_SPACING`] lengthscales, the observations' mean as `m0`, the
/// hyperparameters learnt by L-BFGS on the bound's gradient. The first round starts from the
/// exact GP's starting point (isotropic, a fifth of the extent) with `restarts` extra starts,
/// each given 40 evaluations; every later round rebuilds the grid for the
/// lengthscale learnt so far and continues from there with one start to convergence, until the
/// learnt lengthscale stays above 0.8 of its grid's (at most four rounds; each round's lower
/// bound on the lengthscales is half the grid's). The final model holds every observation on
/// the grid for the learnt lengthscale (at most [`MAX_INDUCING`] points, coarsened evenly to
/// fit), and the report's bound is its bound.
pub fn fit_sparse(
    name: &'static str,
    inputs: &Inputs,
    targets: &[f64],
    restarts: usize,
) -> Result<FittedModel> {
    let n = inputs.len();
    let means = inputs.means();
    let mut bounds = Vec::with_capacity(2);
    let mut extent = 1e-3f64;
    for q in 0..2 {
        let col = means.column(q);
        extent = extent.max(col.max() - col.min());
        bounds.push((col.min(), col.max()));
    }
    let pad = 0.05 * extent;
    let bounds: Vec<(f64, f64)> = bounds
        .iter()
        .map(|&(lo, hi)| (lo - pad, hi + pad))
        .collect();
    let (mean, std) = uibo_sim::metrics::mean_std(targets);
    let signal = std.max(1e-3);
    let mut theta = vec![
        (0.2 * extent).ln(),
        (0.2 * extent).ln(),
        signal.ln(),
        (0.5 * signal).ln(),
    ];
    let mut last = None;
    for round in 0..SPARSE_ROUNDS {
        let ls = [theta[0].exp(), theta[1].exp()];
        let grid = InducingGrid::covering(&bounds, &ls, DEFAULT_SPACING)
            .with_context(|| format!("the {name} sparse GP's inducing grid"))?;
        if grid.len() > MAX_INDUCING {
            break;
        }
        let built = (|| -> uibo_core::Result<_> {
            let kernel = SquaredExponential::new(&ls, theta[2].exp())?;
            let mut model = SparseGp::on_grid(kernel, theta[3].exp(), mean, grid)?;
            model.add_all(inputs, targets)?;
            let mut options = LearnOptions::for_gp(&model)
                .with_restarts(if round == 0 { restarts } else { 0 }, 0)
                .with_f_tolerance(F_TOLERANCE);
            if round == 0 {
                options.max_evaluations = FIRST_ROUND_EVALUATIONS;
            }
            let options = options
                .bound(
                    &model,
                    "lengthscale",
                    (0.5 * ls[0].min(ls[1])).max(1e-3 * extent),
                    10.0 * extent,
                )?
                .bound(&model, "signal_std", 1e-3 * signal, 1e2 * signal)?
                .bound(&model, "noise_std", 1e-4 * signal, 1e2 * signal)?;
            model.learn(&options)
        })()
        .with_context(|| {
            format!("learning the {name} sparse GP's hyperparameters ({n} observations)")
        })?;
        let (model, report) = built;
        let learnt = model.log_params();
        let refine = learnt[0].exp().min(learnt[1].exp()) < 0.8 * ls[0].min(ls[1]);
        theta = learnt;
        last = Some((model, report));
        if round > 0 && !refine {
            break;
        }
    }
    let Some((learnt, mut report)) = last else {
        return Err(Error::invalid(format!(
            "the {name} sparse GP: a grid every {DEFAULT_SPACING} lengthscales over the \
             observations would have more than {MAX_INDUCING} inducing points"
        )));
    };
    let model = (|| -> uibo_core::Result<_> {
        let grid = InducingGrid::covering_at_most(
            &bounds,
            learnt.kernel().lengthscales(),
            DEFAULT_SPACING,
            MAX_INDUCING,
        )?;
        if learnt.grid() == Some(&grid) {
            return Ok(learnt);
        }
        let mut model = SparseGp::on_grid(
            learnt.kernel().clone(),
            learnt.noise_std(),
            learnt.mean(),
            grid,
        )?;
        model.add_all(inputs, targets)?;
        report.log_marginal_likelihood = model.bound()?;
        Ok(model)
    })()
    .with_context(|| format!("the {name} sparse GP on its final grid ({n} observations)"))?;
    Ok(FittedModel {
        name,
        fitted: FieldGp::Sparse(Box::new(model)),
        report,
    })
}

/// Error metrics of one model on the validation set.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidationRow {
    /// `uncertain` or `standard`.
    pub model: String,
    /// RMSE of the posterior mean at the validation points.
    pub rmse: f64,
    /// WRMSE (docs/method.md §5) of the posterior mean at the validation points.
    pub wrmse: f64,
}

/// Reads a validation CSV with columns `x`, `y`, `vibration` (any order, other columns
/// ignored): the points as an `n × 2` matrix and the measured values.
pub fn read_validation(path: &Path) -> Result<(DMatrix<f64>, Vec<f64>)> {
    if path.is_dir() {
        return Err(Error::invalid(format!(
            "validation file {} is a directory, expected a CSV file",
            path.display()
        )));
    }
    let file = fs::File::open(path).io_context("cannot read validation file", path)?;
    read_validation_from(file, path)
}

/// [`read_validation`] on any byte stream; `path` only names the source in errors.
pub fn read_validation_from(
    source: impl std::io::Read,
    path: &Path,
) -> Result<(DMatrix<f64>, Vec<f64>)> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(source);
    let headers = reader
        .headers()
        .map_err(|e| csv_error("cannot read the header row of", path, e))?
        .clone();
    let column = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| Error::malformed(path, Some(1), format!("no column {name:?}")))
    };
    let (cx, cy, cv) = (column("x")?, column("y")?, column("vibration")?);
    let mut xy = Vec::new();
    let mut values = Vec::new();
    for (row, record) in reader.records().enumerate() {
        let record = record.map_err(|e| csv_error("reading", path, e))?;
        let line = Some(row as u64 + 2);
        let field = |c: usize, name: &str| -> Result<f64> {
            let text = record.get(c).unwrap_or("");
            let v: f64 = text.parse().map_err(|_| {
                Error::malformed(path, line, format!("{name} {text:?} is not a number"))
            })?;
            if !v.is_finite() {
                return Err(Error::malformed(
                    path,
                    line,
                    format!("{name} is not finite"),
                ));
            }
            Ok(v)
        };
        xy.push(field(cx, "x")?);
        xy.push(field(cy, "y")?);
        values.push(field(cv, "vibration")?);
    }
    if values.is_empty() {
        return Err(Error::malformed(path, None, "no validation rows"));
    }
    Ok((DMatrix::from_row_slice(values.len(), 2, &xy), values))
}

/// RMSE and WRMSE of each model's posterior mean at the validation points.
pub fn validate(
    models: &[FittedModel],
    points: &DMatrix<f64>,
    truth: &[f64],
) -> Result<Vec<ValidationRow>> {
    let queries = Inputs::from_points(points).context("the validation points")?;
    models
        .iter()
        .map(|m| {
            let (predicted, _) = mean_std(&m.fitted, &queries).with_context(|| {
                format!("predicting the validation points with the {} GP", m.name)
            })?;
            let predicted = predicted.as_slice();
            Ok(ValidationRow {
                model: m.name.to_string(),
                rmse: rmse(predicted, truth),
                wrmse: wrmse(predicted, truth),
            })
        })
        .collect()
}

/// The validation rows as a markdown table like the paper's Table 2.
pub fn validation_table(rows: &[ValidationRow]) -> String {
    let mut s = String::from("| model | RMSE | WRMSE |\n|---|---|---|\n");
    for r in rows {
        let name = match r.model.as_str() {
            "uncertain" => "uncertain-input GP (UIBO)",
            "standard" => "standard GP (BO)",
            other => other,
        };
        s.push_str(&format!("| {name} | {:.4} | {:.4} |\n", r.rmse, r.wrmse));
    }
    s
}

/// What `uibo replay` did.
#[derive(Debug, Clone)]
pub struct ReplayReport {
    /// The bag's field data.
    pub data: FieldData,
    /// The two fitted models (uncertain first).
    pub models: [FittedModel; 2],
    /// The posterior maps of both models on the map lattice.
    pub map: FieldMap,
    /// Validation metrics, when a validation file was given.
    pub validation: Option<Vec<ValidationRow>>,
    /// Wall time of reading the bag (s).
    pub read_seconds: f64,
    /// Wall time of learning and fitting (s).
    pub fit_seconds: f64,
}

/// Runs `uibo replay` (see the [module docs](self)): [`analyse`], then [`write_outputs`] into
/// `args.out`; progress lines (what was read, the learnt hyperparameters, timings) go to `log`.
pub fn replay(args: &ReplayOptions, log: &mut dyn FnMut(&str)) -> Result<ReplayReport> {
    let report = analyse(args, log)?;
    write_outputs(&report, &args.out)?;
    Ok(report)
}

/// Steps 1–3 of the [module docs](self) and the maps and validation metrics of step 4, without
/// writing anything (`args.out` is not read); progress lines go to `log`.
pub fn analyse(args: &ReplayOptions, log: &mut dyn FnMut(&str)) -> Result<ReplayReport> {
    analyse_streamed(args, log, None)
}

/// As [`replay`], streaming to the live view of `live` (`/observations` and `/path` growing
/// as the bag's time passes once the bag is read, then `/map` when the models are fitted; the
/// channels of `map.mcap`); the files are those [`replay`] writes.
pub fn replay_streamed(
    args: &ReplayOptions,
    log: &mut dyn FnMut(&str),
    live: MapStream,
) -> Result<ReplayReport> {
    let report = analyse_streamed(args, log, Some(live))?;
    write_outputs(&report, &args.out)?;
    Ok(report)
}

fn analyse_streamed(
    args: &ReplayOptions,
    log: &mut dyn FnMut(&str),
    mut live: Option<MapStream>,
) -> Result<ReplayReport> {
    // Settings and the validation file are checked first: a bad one is an error before
    // minutes of reading and fitting.
    if args.learn_max < 2 {
        return Err(Error::option(
            "--learn-max",
            "--learn-max must be at least 2",
        ));
    }
    if args.restarts > MAX_RESTARTS {
        return Err(Error::option(
            "--restarts",
            format!(
                "--restarts must be at most {MAX_RESTARTS}, got {}",
                args.restarts
            ),
        ));
    }
    if !((2..=crate::mcap_out::MAX_MAP_CELLS).contains(&args.grid)) {
        return Err(Error::option(
            "--grid",
            format!(
                "--grid needs 2 to {} cells per side, got {}",
                crate::mcap_out::MAX_MAP_CELLS,
                args.grid
            ),
        ));
    }
    let validation_set = args
        .validation
        .as_deref()
        .map(read_validation)
        .transpose()?;
    let started = Instant::now();
    let data = read_field_data(args)?;
    let read_seconds = started.elapsed().as_secs_f64();
    log(&format!(
        "read {} IMU messages and {} poses ({} skipped): {} vibration estimates paired, {} \
         outside the pose time range ({read_seconds:.1} s)",
        data.imu_messages,
        data.track.samples().len(),
        data.skipped,
        data.observations.len(),
        data.unpaired
    ));
    if let Some(live) = &mut live {
        stream_observations(&data, live);
    }
    let fit_start = Instant::now();
    let models = fit_models(
        &data.observations,
        args.learn_max,
        args.sparse_above,
        args.restarts,
    )?;
    let fit_seconds = fit_start.elapsed().as_secs_f64();
    for m in &models {
        let params: Vec<String> = m
            .report
            .names
            .iter()
            .zip(&m.report.params)
            .map(|(n, v)| format!("{n} = {v:.4}"))
            .collect();
        let value = m.report.log_marginal_likelihood;
        let what = match &m.fitted {
            FieldGp::Exact(_) => format!("LML = {value:.2} (subsample)"),
            FieldGp::Sparse(s) => format!(
                "bound = {value:.2} (sparse GP on all {} observations, {} inducing points)",
                s.len(),
                s.inducing_points().nrows()
            ),
        };
        log(&format!(
            "{} GP: {}, mean = {:.4}, {what}",
            m.name,
            params.join(", "),
            m.fitted.mean(),
        ));
    }
    log(&format!("learning and fitting: {fit_seconds:.1} s"));
    let grid = map_grid(&data.observations, args.grid)?;
    let map = predict_map(&models, grid)?;
    if let Some(live) = &mut live {
        live.link.advance(last_stamp(&data));
        live.channels.log_map(&map, &data)?;
    }
    let validation = match validation_set {
        Some((points, truth)) => Some(validate(&models, &points, &truth)?),
        None => None,
    };
    Ok(ReplayReport {
        data,
        models,
        map,
        validation,
        read_seconds,
        fit_seconds,
    })
}

/// Step 4 of the [module docs](self): writes `observations.csv`, `map.csv`, `map.mcap` and,
/// with validation metrics, `validation.csv` into `out` (created if needed), each atomically.
pub fn write_outputs(report: &ReplayReport, out: &Path) -> Result<()> {
    fs::create_dir_all(out).io_context("cannot create", out)?;
    write_observations(&out.join("observations.csv"), &report.data.observations)?;
    write_map_csv(&out.join("map.csv"), &report.map)?;
    write_map_mcap(&out.join("map.mcap"), &report.map, &report.data)?;
    if let Some(rows) = &report.validation {
        let mut csv = String::from("model,rmse,wrmse\n");
        for r in rows {
            csv.push_str(&format!("{},{},{}\n", r.model, num(r.rmse), num(r.wrmse)));
        }
        write_text(&out.join("validation.csv"), &csv)?;
    }
    Ok(())
}

pub(crate) fn write_observations(path: &Path, observations: &[FieldObservation]) -> Result<()> {
    let mut s = String::from("t,x,y,cov_xx,cov_xy,cov_yy,vibration\n");
    for o in observations {
        let p = o.pose;
        let row = [o.t, p.x, p.y, p.cov[0], p.cov[1], p.cov[2], o.vibration].map(num);
        s.push_str(&row.join(","));
        s.push('\n');
    }
    write_text(path, &s)
}

/// The map lattice: `n × n` cells over the observations' bounding box padded by 5 % of its
/// larger side on every side.
fn map_grid(observations: &[FieldObservation], n: usize) -> Result<MapGrid> {
    let mut lower = [f64::INFINITY; 2];
    let mut upper = [f64::NEG_INFINITY; 2];
    for o in observations {
        for (q, v) in [o.pose.x, o.pose.y].into_iter().enumerate() {
            lower[q] = lower[q].min(v);
            upper[q] = upper[q].max(v);
        }
    }
    let side = (upper[0] - lower[0]).max(upper[1] - lower[1]);
    let pad = if side > 0.0 { 0.05 * side } else { 1.0 };
    let domain = Domain::new(
        &[lower[0] - pad, lower[1] - pad],
        &[upper[0] + pad, upper[1] + pad],
    )
    .context("the observations' bounding box")?;
    MapGrid::new(&domain, n)
}

/// The maps of `uibo replay`: per model, the posterior latent mean and std at the centres of the
/// `grid × grid` lattice (`map.csv`'s rows, in its order).
#[derive(Debug, Clone)]
pub struct FieldMap {
    grid: MapGrid,
    /// `(name, values)`: `uncertain_mean`, `uncertain_std`, `standard_mean`, `standard_std`,
    /// one value per cell.
    pub columns: Vec<(String, Vec<f64>)>,
}

impl FieldMap {
    pub(crate) fn new(grid: MapGrid, columns: Vec<(String, Vec<f64>)>) -> Self {
        FieldMap { grid, columns }
    }

    /// The cell centres `(grid², 2)`, x varying fastest.
    pub fn points(&self) -> &DMatrix<f64> {
        &self.grid.points
    }
}

fn predict_map(models: &[FittedModel], grid: MapGrid) -> Result<FieldMap> {
    let queries = Inputs::from_points(&grid.points).context("the map grid")?;
    let mut columns = Vec::new();
    for m in models {
        let (mean, std) = mean_std(&m.fitted, &queries)
            .with_context(|| format!("predicting the map with the {} GP", m.name))?;
        columns.push((format!("{}_mean", m.name), mean));
        columns.push((format!("{}_std", m.name), std));
    }
    Ok(FieldMap { grid, columns })
}

pub(crate) fn write_map_csv(path: &Path, map: &FieldMap) -> Result<()> {
    let grid = &map.grid;
    let mut s = String::from("x,y");
    for (name, _) in &map.columns {
        s.push(',');
        s.push_str(name);
    }
    s.push('\n');
    for k in 0..grid.points.nrows() {
        s.push_str(&num(grid.points[(k, 0)]));
        s.push(',');
        s.push_str(&num(grid.points[(k, 1)]));
        for (_, values) in &map.columns {
            s.push(',');
            s.push_str(&num(values[k]));
        }
        s.push('\n');
    }
    write_text(path, &s)
}

/// The channels of `map.mcap`, on one Foxglove context: a file's, or a live server's.
pub(crate) struct MapChannels {
    map: Channel<Grid>,
    observations: Channel<PointCloud>,
    path: Channel<PosesInFrame>,
}

impl MapChannels {
    pub(crate) fn new(context: &Arc<foxglove::Context>) -> Self {
        MapChannels {
            map: context.channel_builder("/map").build(),
            observations: context.channel_builder("/observations").build(),
            path: context.channel_builder("/path").build(),
        }
    }

    /// `/observations` (the first `observations`) and `/path` (the pose estimates up to the
    /// last of them, at most 10 000 at an even stride, heading along the path) at `stamp`.
    fn log_track(&self, observations: &[FieldObservation], track: &PoseTrack, stamp: u64) {
        let points = observations
            .iter()
            .map(|o| [o.pose.x, o.pose.y, 0.0, o.vibration]);
        self.observations
            .log_with_time(&mcap_out::vibration_cloud(stamp, MAP, points), stamp);
        let until = observations.last().map_or(f64::INFINITY, |o| o.t);
        let samples = track.samples();
        let upto = samples.partition_point(|p| p.t <= until);
        let samples = &samples[..upto];
        let stride = samples.len().div_ceil(10_000).max(1);
        let mut poses = Vec::new();
        let mut previous: Option<&PoseSample> = None;
        let mut yaw = 0.0;
        for p in samples.iter().step_by(stride) {
            if let Some(q) = previous
                && (p.x - q.x).hypot(p.y - q.y) > 1e-9
            {
                yaw = (p.y - q.y).atan2(p.x - q.x);
            }
            poses.push(mcap_out::pose(p.x, p.y, 0.0, yaw));
            previous = Some(p);
        }
        let path = PosesInFrame {
            timestamp: Some(mcap_out::timestamp(stamp)),
            frame_id: MAP.into(),
            poses,
        };
        self.path.log_with_time(&path, stamp);
    }

    /// The whole of `map.mcap`: `/map`, then every observation and the whole path, at the
    /// last observation's time.
    fn log_map(&self, map: &FieldMap, data: &FieldData) -> Result<()> {
        let stamp = last_stamp(data);
        let fields: Vec<(&str, &[f64])> = map
            .columns
            .iter()
            .map(|(n, v)| (n.as_str(), v.as_slice()))
            .collect();
        self.map
            .log_with_time(&map.grid.message(stamp, MAP, &fields)?, stamp);
        self.log_track(&data.observations, &data.track, stamp);
        Ok(())
    }
}

/// The log time of the map: the last observation's time in ns (0 without observations).
fn last_stamp(data: &FieldData) -> u64 {
    data.observations.last().map(|o| stamp_of(o.t)).unwrap_or(0)
}

fn stamp_of(t: f64) -> u64 {
    (t.max(0.0) * 1e9) as u64
}

/// `map.mcap`, written through the Foxglove SDK, everything in frame `map`: `/map`
/// (foxglove.Grid, FLOAT32 fields `uncertain_mean`, `uncertain_std`, `standard_mean`,
/// `standard_std`), `/observations` (foxglove.PointCloud: `x`, `y`, `z` = 0, `vibration` at the
/// pose means), `/path` (foxglove.PosesInFrame: the pose estimates, at most 10 000 at an even
/// stride, heading along the path), all at the last observation's time.
pub(crate) fn write_map_mcap(path: &Path, map: &FieldMap, data: &FieldData) -> Result<()> {
    let result = (|| -> Result<()> {
        let file = SdkFile::start(
            foxglove::Context::new(),
            AtomicFile::create(path)?,
            path.display().to_string(),
        )?;
        MapChannels::new(&file.context).log_map(map, data)?;
        file.close()?.commit()
    })();
    result.with_context(|| format!("cannot write {}", path.display()))
}

/// At most this many `/observations` updates while a replay streams its observations live.
const LIVE_UPDATES: usize = 500;

/// Streams the observations of `data` to `live` as the bag's time passes (at most
/// [`LIVE_UPDATES`] updates, paced as the stream asks).
fn stream_observations(data: &FieldData, live: &mut MapStream) {
    let n = data.observations.len();
    let step = n.div_ceil(LIVE_UPDATES).max(1);
    let mut ends: Vec<usize> = (step..=n).step_by(step).collect();
    if ends.last() != Some(&n) && n > 0 {
        ends.push(n);
    }
    for end in ends {
        let stamp = stamp_of(data.observations[end - 1].t);
        live.link.advance(stamp);
        live.channels
            .log_track(&data.observations[..end], &data.track, stamp);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use crate::ros2::bag::BagWriter;
    use crate::ros2::cdr::{self, Endianness, Header, Imu, PoseWithCovarianceStamped, Vector3};

    fn args(bag: &Path, out: &Path) -> ReplayOptions {
        ReplayOptions {
            bag: bag.to_path_buf(),
            imu_topic: "/imu".into(),
            pose_topic: "/pose".into(),
            pose_type: PoseType::PoseWithCovariance,
            out: out.to_path_buf(),
            ..ReplayOptions::default()
        }
    }

    fn replay(args: &ReplayOptions) -> Result<ReplayReport> {
        super::replay(args, &mut |_| {})
    }

    /// 20 s of big-endian IMU at 50 Hz (`a_z − g` alternating ±1, so every RMS is 1) and poses at
    /// 10 Hz along x: 0.5 m/s for 10 s, then 1.0 m/s (outside the band).
    fn write_bag(path: &Path) {
        let mut w = BagWriter::create(path).unwrap();
        let imu = w.add_topic("/imu", MessageKind::Imu).unwrap();
        let pose = w
            .add_topic("/pose", MessageKind::PoseWithCovarianceStamped)
            .unwrap();
        let g = VibrationSettings::default().gravity;
        let mut x = 0.0;
        for k in 0..1000u64 {
            let ns = 1_000_000_000 + k * 20_000_000;
            let t = k as f64 * 0.02;
            if k % 5 == 0 {
                if k > 0 {
                    x += if t <= 10.0 { 0.05 } else { 0.1 };
                }
                let mut m = PoseWithCovarianceStamped {
                    header: Header {
                        stamp: Time::from_nanoseconds(ns),
                        frame_id: "map".into(),
                    },
                    ..Default::default()
                };
                m.pose.pose.position.x = x;
                m.pose.covariance[0] = 0.04 + 0.001 * t;
                m.pose.covariance[7] = 0.09;
                m.pose.covariance[1] = 0.01;
                m.pose.covariance[6] = 0.01;
                w.write(
                    pose,
                    ns,
                    &cdr::encode_pose_with_covariance_stamped(&m, Endianness::Little),
                )
                .unwrap();
            }
            let m = Imu {
                header: Header {
                    stamp: Time::from_nanoseconds(ns),
                    frame_id: "imu".into(),
                },
                linear_acceleration: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: g + if k % 2 == 0 { 1.0 } else { -1.0 },
                },
                ..Default::default()
            };
            w.write(imu, ns, &cdr::encode_imu(&m, Endianness::Big))
                .unwrap();
        }
        w.finish().unwrap();
    }

    #[test]
    fn pose_stamped_bags_gate_on_the_speed_between_poses_and_pair_interpolated_covariances() {
        let dir = tempfile::tempdir().unwrap();
        let bag = dir.path().join("b.mcap");
        write_bag(&bag);
        let a = ReplayOptions {
            window: 10,
            ..args(&bag, &dir.path().join("out"))
        };
        let data = read_field_data(&a).unwrap();
        assert_eq!(data.imu_messages, 1000);
        let obs = &data.observations;
        // 2 Hz from the first full window (t = 0.18 s) while the speed is 0.5 m/s (t ≤ 10 s):
        // posts at 0.18, 0.68, …, 9.68 → 20 estimates; at 1.0 m/s nothing is posted
        assert_eq!(
            obs.len(),
            20,
            "{:?}",
            obs.iter().map(|o| o.t).collect::<Vec<_>>()
        );
        for o in obs {
            assert!((o.vibration - 1.0).abs() < 1e-12);
            let t = o.t - 1.0;
            assert!(t <= 10.0);
            // x = 0.5·t between poses at 10 Hz (linear interpolation is exact)
            assert!(
                (o.pose.x - 0.5 * t).abs() < 1e-9,
                "{} vs {}",
                o.pose.x,
                0.5 * t
            );
            assert!((o.pose.cov[0] - (0.04 + 0.001 * t)).abs() < 1e-12);
            assert_eq!((o.pose.cov[1], o.pose.cov[2]), (0.01, 0.09));
        }
    }

    #[test]
    fn replay_errors_when_no_estimate_is_posted_and_on_a_wrong_pose_type() {
        let dir = tempfile::tempdir().unwrap();
        let bag = dir.path().join("b.mcap");
        write_bag(&bag);
        let out = dir.path().join("out");
        let err = replay(&ReplayOptions {
            min_speed: 5.0,
            max_speed: 6.0,
            ..args(&bag, &out)
        })
        .unwrap_err();
        assert!(
            err.chain().contains("only 0 vibration estimates"),
            "{err:#}"
        );
        let mut a = args(&bag, &out);
        a.pose_type = PoseType::Odometry;
        let err = replay(&a).unwrap_err();
        assert!(
            err.chain()
                .contains("geometry_msgs/msg/PoseWithCovarianceStamped"),
            "{err:#}"
        );
    }

    #[test]
    fn odometry_speed_comes_from_the_twist_and_from_consecutive_poses_when_the_twist_is_zero() {
        // Poses at 10 Hz moving at 0.5 m/s; the twist says 2.0 m/s (outside the band) for the
        // first 5 s and is zero afterwards, so only estimates after 5 s are posted.
        let dir = tempfile::tempdir().unwrap();
        let bag = dir.path().join("o.mcap");
        let mut w = BagWriter::create(&bag).unwrap();
        let imu = w.add_topic("/imu", MessageKind::Imu).unwrap();
        let odom = w.add_topic("/odom", MessageKind::Odometry).unwrap();
        let g = VibrationSettings::default().gravity;
        for k in 0..500u64 {
            let ns = 1_000_000_000 + k * 20_000_000;
            let t = k as f64 * 0.02;
            let header = Header {
                stamp: Time::from_nanoseconds(ns),
                frame_id: "map".into(),
            };
            if k % 5 == 0 {
                let mut m = cdr::Odometry {
                    header: header.clone(),
                    ..Default::default()
                };
                m.pose.pose.position.x = 0.5 * t;
                m.pose.covariance[0] = 0.04;
                m.pose.covariance[7] = 0.04;
                m.twist.twist.linear.x = if t < 5.0 { 2.0 } else { 0.0 };
                w.write_odometry(odom, &m).unwrap();
            }
            let m = Imu {
                header,
                linear_acceleration: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: g + 0.5,
                },
                ..Default::default()
            };
            w.write_imu(imu, &m).unwrap();
        }
        w.finish().unwrap();
        let mut a = ReplayOptions {
            window: 10,
            ..args(&bag, &dir.path().join("out"))
        };
        a.pose_topic = "/odom".into();
        a.pose_type = PoseType::Odometry;
        let data = read_field_data(&a).unwrap();
        let times: Vec<f64> = data.observations.iter().map(|o| o.t - 1.0).collect();
        // first post at the first IMU sample after the twist-free pose at t = 5.0 s, then every
        // 0.5 s up to the last pose at 9.9 s: 5.0, 5.5, …, 9.5 → 10 estimates
        assert_eq!(times.len(), 10, "{times:?}");
        assert!(times[0] >= 5.0 - 1e-9 && times[0] < 5.1, "{times:?}");
        assert!(
            data.observations
                .iter()
                .all(|o| (o.vibration - 0.5).abs() < 1e-12)
        );
    }

    #[test]
    fn the_pose_track_interpolates_linearly_and_is_empty_outside_its_range() {
        let track = PoseTrack::new(vec![
            PoseSample {
                t: 1.0,
                x: 2.0,
                y: 0.0,
                cov: [1.0, 0.0, 1.0],
            },
            PoseSample {
                t: 0.0,
                x: 0.0,
                y: 0.0,
                cov: [0.0, 0.0, 1.0],
            },
        ]);
        let p = track.at(0.25).unwrap();
        assert_eq!((p.x, p.cov[0]), (0.5, 0.25));
        assert_eq!(track.at(1.0).unwrap().x, 2.0);
        assert!(
            track.at(-0.1).is_none() && track.at(1.1).is_none() && track.at(f64::NAN).is_none()
        );
        let m = covariance_matrix([1.0, 5.0, -1.0]);
        assert_eq!(m.as_slice(), &[1.0, 0.0, 0.0, 0.0]);
    }
}
