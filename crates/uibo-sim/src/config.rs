//! Experiment configuration. Every default is the paper's protocol (docs/method.md §6.1); every
//! choice the paper leaves open is a value here, not a constant in code.
//!
//! The types derive serde with `deny_unknown_fields`, so a TOML or JSON reader rejects unknown
//! keys, wrong types and unknown names (listing the accepted ones) with the key and position;
//! [`ExperimentConfig::check`] then checks every range once, with the dotted key in the error,
//! into the [`Experiment`] that the runners take (a configuration is data; an `Experiment` is a
//! configuration known to be runnable).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::domain::Domain;
use crate::error::{Error, Result, invalid};
use crate::localisation::{LocalisationModel, Zone};
use crate::method::MethodSpec;
use crate::vibration::VibrationSettings;

/// A whole experiment: trials × methods × iterations on one scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExperimentConfig {
    /// Master seed; every random stream is derived from it (see [`crate::seeds`]).
    pub seed: u64,
    /// Number of trials (each with its own terrain and start).
    pub trials: usize,
    /// Planner iterations per trial (after the first observation at the start).
    pub iterations: usize,
    /// Methods, e.g. `bo-ducb`, `uibo-es` (written and read as their names).
    pub methods: Vec<MethodSpec>,
    /// The search domain.
    pub domain: DomainConfig,
    /// The terrain generator.
    pub terrain: TerrainConfig,
    /// Noise levels.
    pub noise: NoiseConfig,
    /// The localisation model.
    pub localisation: LocalisationConfig,
    /// Planner settings.
    pub planner: PlannerConfig,
    /// How and where observations are taken.
    pub observations: ObservationConfig,
    /// Evaluation settings.
    pub metrics: MetricsConfig,
    /// What the MCAP output holds (read by the I/O layer; the simulation ignores it).
    pub mcap: McapConfig,
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        ExperimentConfig {
            seed: 0,
            trials: 30,
            iterations: 100,
            methods: MethodSpec::PAPER.to_vec(),
            domain: DomainConfig::default(),
            terrain: TerrainConfig::default(),
            noise: NoiseConfig::default(),
            localisation: LocalisationConfig::default(),
            planner: PlannerConfig::default(),
            observations: ObservationConfig::default(),
            metrics: MetricsConfig::default(),
            mcap: McapConfig::default(),
        }
    }
}

/// `[domain]`: the box the robot explores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DomainConfig {
    /// Lower corner.
    pub lower: Vec<f64>,
    /// Upper corner.
    pub upper: Vec<f64>,
}

impl Default for DomainConfig {
    fn default() -> Self {
        DomainConfig {
            lower: vec![0.0, 0.0],
            upper: vec![1.0, 1.0],
        }
    }
}

/// `[terrain]`: the paper's random RKHS functions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TerrainConfig {
    /// The generator; only `rkhs` is built in.
    pub kind: TerrainKind,
    /// SE lengthscale of the expansion.
    pub lengthscale: f64,
    /// SE signal std of the expansion.
    pub signal_std: f64,
    /// Constant mean `m0` (keeps vibration positive).
    pub mean: f64,
    /// Number of centres `M`.
    pub centres: usize,
}

impl Default for TerrainConfig {
    fn default() -> Self {
        TerrainConfig {
            kind: TerrainKind::Rkhs,
            lengthscale: 0.1,
            signal_std: 1.0,
            mean: 3.0,
            centres: 100,
        }
    }
}

/// `[noise]`: execution, localisation, observation noise and the query distribution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    /// Execution noise std `σ_e` at the target.
    pub execution_std: f64,
    /// Isotropic localisation noise std `σ_l`.
    pub localisation_std: f64,
    /// Observation noise std `σ_n`.
    pub observation_std: f64,
    /// Query-distribution std `σ_x` (UIBO and UBO).
    pub query_std: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        NoiseConfig {
            execution_std: 0.07,
            localisation_std: 0.07,
            observation_std: 0.1,
            query_std: 0.1,
        }
    }
}

/// `[localisation]`: `isotropic` (the paper) or `gps-denied` zones (docs/method.md §6.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalisationConfig {
    /// `isotropic` (std = `noise.localisation_std`) or `gps-denied`.
    pub kind: LocalisationKind,
    /// Error std with a GPS fix (gps-denied).
    pub gps_std: f64,
    /// Variance added per unit distance inside a zone (gps-denied).
    pub growth_per_metre: f64,
    /// Integration step along the path.
    pub step: f64,
    /// GPS-denied rectangles.
    pub zones: Vec<ZoneConfig>,
    /// Ablation: give the uncertain-input GP this constant variance instead of the reported one
    /// (`None`: use what the localiser reports).
    pub constant_variance: Option<f64>,
}

impl Default for LocalisationConfig {
    fn default() -> Self {
        LocalisationConfig {
            kind: LocalisationKind::Isotropic,
            gps_std: 0.02,
            growth_per_metre: 0.01,
            step: 0.01,
            zones: Vec::new(),
            constant_variance: None,
        }
    }
}

/// One GPS-denied rectangle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZoneConfig {
    /// Lower corner.
    pub lower: Vec<f64>,
    /// Upper corner.
    pub upper: Vec<f64>,
}

/// `[planner]`: acquisition weights and GP hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// DUCB/UCB exploration weight `κ`.
    pub kappa: f64,
    /// DUCB distance weight `γ`.
    pub gamma: f64,
    /// `fixed` (the true terrain hyperparameters, as in the paper) or `learnt`.
    pub hyperparameters: Hyperparameters,
    /// With learnt hyperparameters: relearn every this many observations.
    pub relearn_every: usize,
    /// GP lengthscale (`None`: the terrain's).
    pub lengthscale: Option<f64>,
    /// GP signal std (`None`: the terrain's).
    pub signal_std: Option<f64>,
    /// GP noise std (`None`: `noise.observation_std`).
    pub noise_std: Option<f64>,
    /// GP prior mean (`None`: the terrain's mean).
    pub mean: Option<f64>,
    /// Unscented-transform parameter `k`.
    pub unscented_k: f64,
    /// Per-method settings that replace `kappa` or `gamma` for one method of `methods`,
    /// `[planner.methods."uibo-ducb-aware"]` (empty: every method uses the values above).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub methods: BTreeMap<String, MethodSettings>,
}

/// `[planner.methods."<method>"]`: what one method sets differently from `[planner]`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MethodSettings {
    /// `κ` of this method.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kappa: Option<f64>,
    /// `γ` of this method.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gamma: Option<f64>,
}

impl PlannerConfig {
    /// `(κ, γ)` of `method`: its `[planner.methods]` entry, else `kappa` and `gamma`.
    pub fn weights(&self, method: &str) -> (f64, f64) {
        let own = self.methods.get(method);
        (
            own.and_then(|m| m.kappa).unwrap_or(self.kappa),
            own.and_then(|m| m.gamma).unwrap_or(self.gamma),
        )
    }
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            kappa: 10.0,
            gamma: 1.0,
            hyperparameters: Hyperparameters::Fixed,
            relearn_every: 10,
            lengthscale: None,
            signal_std: None,
            noise_std: None,
            mean: None,
            unscented_k: 1.0,
            methods: BTreeMap::new(),
        }
    }
}

/// `[observations]`: on arrival (the paper) or along the path (field mode, docs/method.md §6.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObservationConfig {
    /// `arrival` or `path`.
    pub mode: ObservationMode,
    /// Path mode: distance between observations.
    pub spacing: f64,
    /// Path mode: simulate the IMU and run the vibration estimator instead of observing `f`
    /// plus Gaussian noise.
    pub imu: bool,
    /// Robot speed (distance units per second), for simulated time and the IMU.
    pub speed: f64,
    /// IMU sample rate (Hz) when `imu` is set.
    pub imu_rate_hz: f64,
    /// Vibration-estimator window (samples).
    pub window: usize,
}

impl Default for ObservationConfig {
    fn default() -> Self {
        ObservationConfig {
            mode: ObservationMode::Arrival,
            spacing: 0.05,
            imu: false,
            speed: 0.5,
            imu_rate_hz: 200.0,
            window: 100,
        }
    }
}

/// `[metrics]`: evaluation grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MetricsConfig {
    /// Points per dimension of the evaluation grid `G`.
    pub grid: usize,
}

impl Default for MetricsConfig {
    fn default() -> Self {
        MetricsConfig { grid: 50 }
    }
}

/// `[mcap]`: what each trial's MCAP file holds, so its size is the user's choice. The CSV
/// output does not depend on it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct McapConfig {
    /// Cells per side of the `/terrain/true` and `/gp/posterior` grids (1 to [`MAX_MCAP_GRID`]).
    pub grid: usize,
    /// The fields of the `/gp/posterior` grid, each at most once; empty: no posterior grid.
    pub posterior: Vec<PosteriorField>,
    /// `/gp/posterior` is written at every `every`-th iteration (0 — the start —, k, 2k, …) and
    /// at the last one; every other channel at each iteration.
    pub every: usize,
}

impl Default for McapConfig {
    fn default() -> Self {
        McapConfig {
            // 25 × 25 cells keep the default run's MCAP files near 100 MB and its wall time
            // within 1.5× of CSV-only (README, "Performance"); every iteration is drawn.
            grid: 25,
            posterior: PosteriorField::ALL.to_vec(),
            every: 1,
        }
    }
}

impl McapConfig {
    /// Whether `iteration` (0 is the start, `last` the final iteration) gets a `/gp/posterior`
    /// grid: some field is chosen and `iteration` is a multiple of [`every`](Self::every) or
    /// is the last.
    pub fn posterior_at(&self, iteration: usize, last: usize) -> bool {
        !self.posterior.is_empty()
            && (iteration.is_multiple_of(self.every.max(1)) || iteration >= last)
    }
}

fn finite_nonneg(key: &str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(key, v, "must be finite and ≥ 0"))
    }
}

fn finite_pos(key: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(key, v, "must be finite and > 0"))
    }
}

/// Defines a configuration enum written as a kebab-case name: serde (unknown names are errors
/// listing the accepted ones), `FromStr`, `Display` and the list of names.
macro_rules! named_enum {
    ($(#[$meta:meta])* $name:ident { $($(#[$vmeta:meta])* $variant:ident = $text:literal,)+ }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
        pub enum $name {
            $($(#[$vmeta])* #[serde(rename = $text)] $variant,)+
        }

        impl $name {
            /// Every accepted name, in declaration order.
            pub const NAMES: &'static [&'static str] = &[$($text),+];

            /// The name as written in a configuration.
            pub fn name(self) -> &'static str {
                match self {
                    $($name::$variant => $text,)+
                }
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl std::str::FromStr for $name {
            type Err = Error;

            fn from_str(s: &str) -> Result<Self> {
                match s {
                    $($text => Ok($name::$variant),)+
                    other => Err(Error::UnknownName {
                        what: stringify!($name),
                        name: other.to_owned(),
                        expected: Self::NAMES,
                    }),
                }
            }
        }
    };
}

named_enum! {
    /// `terrain.kind`: the terrain generator.
    TerrainKind {
        /// The paper's random RKHS functions (docs/method.md §6.1).
        Rkhs = "rkhs",
    }
}

named_enum! {
    /// `localisation.kind`: how localisation error behaves.
    LocalisationKind {
        /// A constant isotropic std, `noise.localisation_std` (the paper's simulation).
        Isotropic = "isotropic",
        /// GPS-denied zones in which the error grows with distance (docs/method.md §6.2).
        GpsDenied = "gps-denied",
    }
}

named_enum! {
    /// `planner.hyperparameters`: where the GP's hyperparameters come from.
    Hyperparameters {
        /// The true terrain hyperparameters (the paper's protocol).
        Fixed = "fixed",
        /// Learnt by maximum likelihood every `planner.relearn_every` observations.
        Learnt = "learnt",
    }
}

named_enum! {
    /// An entry of `mcap.posterior`: a field of the `/gp/posterior` grid.
    PosteriorField {
        /// The posterior mean.
        Mean = "mean",
        /// The latent posterior std.
        Std = "std",
        /// The acquisition value the next target maximises.
        Acquisition = "acquisition",
    }
}

impl PosteriorField {
    /// Every field, in the order the grid stores them.
    pub const ALL: [PosteriorField; 3] = [
        PosteriorField::Mean,
        PosteriorField::Std,
        PosteriorField::Acquisition,
    ];
}

named_enum! {
    /// `observations.mode`: whether observations are taken on arrival or along the path.
    ObservationMode {
        /// One observation at each target (the paper's simulation).
        Arrival = "arrival",
        /// Observations every `spacing` along the path (the field robot).
        Path = "path",
    }
}

/// Most trials one configuration may hold.
pub const MAX_TRIALS: usize = 1_000_000;
/// Most planner iterations per trial.
pub const MAX_ITERATIONS: usize = 20_000;
/// Most RKHS terrain centres.
pub const MAX_CENTRES: usize = 10_000;
/// Largest metrics grid side.
pub const MAX_GRID: usize = 2_000;
/// Largest MCAP map side (`mcap.grid`).
pub const MAX_MCAP_GRID: usize = 4096;
/// Longest vibration-estimator window (samples).
pub const MAX_WINDOW: usize = 10_000_000;

impl ExperimentConfig {
    /// Checks every value once and returns the runnable [`Experiment`]; errors name the dotted
    /// key (e.g. `noise.execution_std`, `methods[2]`).
    pub fn check(self) -> Result<Experiment> {
        let (domain, localisation) = self.checked_parts()?;
        Ok(Experiment {
            config: self,
            domain,
            localisation,
        })
    }

    /// As [`check`](Self::check) without keeping the result.
    pub fn validate(&self) -> Result<()> {
        self.checked_parts().map(drop)
    }

    /// The checks of [`check`](Self::check), and the parts an [`Experiment`] keeps.
    fn checked_parts(&self) -> Result<(Domain, LocalisationModel)> {
        if self.trials == 0 {
            return Err(invalid("trials", 0, "must be ≥ 1"));
        }
        // Upper bounds: a typo such as 10¹² must fail here, not exhaust memory or time later.
        for (key, value, max, why) in [
            (
                "trials",
                self.trials,
                MAX_TRIALS,
                "split larger sweeps with --shard",
            ),
            (
                "iterations",
                self.iterations,
                MAX_ITERATIONS,
                "the GP of n observations holds an n × n factor",
            ),
            (
                "terrain.centres",
                self.terrain.centres,
                MAX_CENTRES,
                "sampling the terrain factors a centres × centres Gram matrix",
            ),
            (
                "metrics.grid",
                self.metrics.grid,
                MAX_GRID,
                "the metrics predict at grid² points per trial",
            ),
            (
                "observations.window",
                self.observations.window,
                MAX_WINDOW,
                "a window longer than hours of IMU samples",
            ),
        ] {
            if value > max {
                return Err(invalid(key, value, &format!("must be ≤ {max} ({why})")));
            }
        }
        if self.methods.is_empty() {
            return Err(invalid("methods", "[]", "needs at least one method"));
        }
        for (i, m) in self.methods.iter().enumerate() {
            if self.methods[..i].contains(m) {
                return Err(invalid(
                    &format!("methods[{i}]"),
                    format!("{:?}", m.name()),
                    "is listed twice",
                ));
            }
        }
        let domain = self.domain()?;
        finite_pos("terrain.lengthscale", self.terrain.lengthscale)?;
        finite_pos("terrain.signal_std", self.terrain.signal_std)?;
        if !self.terrain.mean.is_finite() {
            return Err(invalid("terrain.mean", self.terrain.mean, "must be finite"));
        }
        if self.terrain.centres == 0 {
            return Err(invalid("terrain.centres", 0, "must be ≥ 1"));
        }
        finite_nonneg("noise.execution_std", self.noise.execution_std)?;
        finite_nonneg("noise.localisation_std", self.noise.localisation_std)?;
        finite_pos("noise.observation_std", self.noise.observation_std)?;
        finite_nonneg("noise.query_std", self.noise.query_std)?;
        let localisation = self.localisation_model();
        localisation.validate(domain.dim())?;
        if let Some(v) = self.localisation.constant_variance {
            finite_nonneg("localisation.constant_variance", v)?;
        }
        finite_nonneg("planner.kappa", self.planner.kappa)?;
        finite_nonneg("planner.gamma", self.planner.gamma)?;
        for (name, own) in &self.planner.methods {
            let key = format!("planner.methods.{name}");
            if !self.methods.iter().any(|m| m.name() == *name) {
                return Err(invalid(
                    &key,
                    format!("{name:?}"),
                    "is not one of `methods`",
                ));
            }
            if let Some(k) = own.kappa {
                finite_nonneg(&format!("{key}.kappa"), k)?;
            }
            if let Some(g) = own.gamma {
                finite_nonneg(&format!("{key}.gamma"), g)?;
            }
        }
        if self.planner.relearn_every == 0 {
            return Err(invalid("planner.relearn_every", 0, "must be ≥ 1"));
        }
        for (key, v) in [
            ("planner.lengthscale", self.planner.lengthscale),
            ("planner.signal_std", self.planner.signal_std),
            ("planner.noise_std", self.planner.noise_std),
        ] {
            if let Some(v) = v {
                finite_pos(key, v)?;
            }
        }
        if let Some(m) = self.planner.mean
            && !m.is_finite()
        {
            return Err(invalid("planner.mean", m, "must be finite"));
        }
        if !(self.planner.unscented_k.is_finite()
            && self.planner.unscented_k > -(domain.dim() as f64))
        {
            return Err(invalid(
                "planner.unscented_k",
                self.planner.unscented_k,
                "need finite k > -D",
            ));
        }
        finite_pos("observations.spacing", self.observations.spacing)?;
        finite_pos("observations.speed", self.observations.speed)?;
        finite_pos("observations.imu_rate_hz", self.observations.imu_rate_hz)?;
        if self.observations.window == 0 {
            return Err(invalid("observations.window", 0, "must be ≥ 1"));
        }
        if self.metrics.grid < 2 {
            return Err(invalid("metrics.grid", self.metrics.grid, "must be ≥ 2"));
        }
        if !(1..=MAX_MCAP_GRID).contains(&self.mcap.grid) {
            return Err(invalid(
                "mcap.grid",
                self.mcap.grid,
                &format!("must be 1 to {MAX_MCAP_GRID} cells per side"),
            ));
        }
        if self.mcap.every == 0 {
            return Err(invalid("mcap.every", 0, "must be ≥ 1"));
        }
        for (i, f) in self.mcap.posterior.iter().enumerate() {
            if self.mcap.posterior[..i].contains(f) {
                return Err(invalid(
                    &format!("mcap.posterior[{i}]"),
                    format!("{:?}", f.name()),
                    "is listed twice",
                ));
            }
        }
        Ok((domain, localisation))
    }

    /// The search domain.
    pub fn domain(&self) -> Result<Domain> {
        Domain::new(&self.domain.lower, &self.domain.upper)
    }

    /// The localisation model `localisation` describes.
    pub fn localisation_model(&self) -> LocalisationModel {
        match self.localisation.kind {
            LocalisationKind::Isotropic => LocalisationModel::Isotropic {
                std: self.noise.localisation_std,
            },
            LocalisationKind::GpsDenied => LocalisationModel::GpsDenied {
                gps_std: self.localisation.gps_std,
                growth_per_metre: self.localisation.growth_per_metre,
                step: self.localisation.step,
                zones: self
                    .localisation
                    .zones
                    .iter()
                    .map(|z| Zone {
                        lower: z.lower.clone(),
                        upper: z.upper.clone(),
                    })
                    .collect(),
            },
        }
    }

    /// The vibration-estimator settings of the simulated IMU.
    pub fn vibration_settings(&self) -> VibrationSettings {
        VibrationSettings {
            window: self.observations.window,
            ..VibrationSettings::default()
        }
    }
}

/// A configuration checked once by [`ExperimentConfig::check`]: every value in range, the
/// domain and localisation model built. The runners ([`crate::run_trial`],
/// [`crate::run_experiment`]) take this, so nothing is validated twice or fails late.
#[derive(Debug, Clone, PartialEq)]
pub struct Experiment {
    config: ExperimentConfig,
    domain: Domain,
    localisation: LocalisationModel,
}

impl Experiment {
    /// The configuration it was checked from.
    pub fn config(&self) -> &ExperimentConfig {
        &self.config
    }

    /// The search domain.
    pub fn domain(&self) -> &Domain {
        &self.domain
    }

    /// The methods, in configured order.
    pub fn methods(&self) -> &[MethodSpec] {
        &self.config.methods
    }

    /// The localisation model.
    pub fn localisation_model(&self) -> &LocalisationModel {
        &self.localisation
    }

    /// The configuration back, e.g. to change it and check again.
    pub fn into_config(self) -> ExperimentConfig {
        self.config
    }
}

impl TryFrom<ExperimentConfig> for Experiment {
    type Error = Error;

    fn try_from(config: ExperimentConfig) -> Result<Self> {
        config.check()
    }
}
