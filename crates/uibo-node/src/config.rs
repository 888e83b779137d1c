//! `node.toml`: what the node subscribes to, how it estimates vibration, plans and maps. Every
//! section and key has a default ([`NodeConfig::default`], written out in
//! `crates/uibo-node/node.toml`); unknown keys are errors naming the key and line.

use std::path::Path;

use serde::Deserialize;
use uibo_core::planner::{RelearnPolicy, SparseSwitch};
use uibo_core::safety::{SafetyMode, SafetyOptions};
use uibo_core::{Gp, GpParams, LearnOptions, Planner, PlannerConfig, SquaredExponential};
use uibo_sim::vibration::VibrationSettings;

use crate::dds::{Network, Qos};
use crate::error::{NodeError, Result};

/// The embedded default configuration (`crates/uibo-node/node.toml`).
pub const DEFAULT_CONFIG: &str = include_str!("../node.toml");

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NodeConfig {
    /// DDS domain, network and node name.
    pub ros: RosSection,
    /// Topic names and QoS.
    pub topics: TopicsSection,
    /// Frame ids of what the node publishes.
    pub frames: FramesSection,
    /// The vibration estimator and the pairing with poses.
    pub vibration: VibrationSection,
    /// The GP and the planner.
    pub planner: PlannerSection,
    /// Goals: when one is reached, how long it may take.
    pub mission: MissionSection,
    /// The published roughness map.
    pub map: MapSection,
    /// What is written when the node stops.
    pub session: SessionSection,
    /// The Nav2 speed-filter mask.
    pub costmap_filter: CostmapFilterSection,
    /// How goals reach Nav2.
    pub navigation: NavigationSection,
}

/// `[ros]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RosSection {
    /// DDS domain id (`ROS_DOMAIN_ID`).
    pub domain: u16,
    /// `"all"` interfaces, or `"loopback"` only (127.0.0.1, no multicast).
    pub network: Network,
    /// The node's name in the ROS graph.
    pub node_name: String,
}

impl Default for RosSection {
    fn default() -> Self {
        RosSection {
            domain: 0,
            network: Network::All,
            node_name: "uibo".into(),
        }
    }
}

/// The pose message type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PoseKind {
    /// `geometry_msgs/msg/PoseWithCovarianceStamped` (AMCL's `/amcl_pose`).
    PoseWithCovariance,
    /// `nav_msgs/msg/Odometry` (speed from its twist).
    Odometry,
}

impl PoseKind {
    /// The ROS 2 message type.
    pub fn ros_type(self) -> &'static str {
        match self {
            PoseKind::PoseWithCovariance => "geometry_msgs/msg/PoseWithCovarianceStamped",
            PoseKind::Odometry => "nav_msgs/msg/Odometry",
        }
    }
}

/// A subscribed or published topic.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopicSpec {
    /// The ROS 2 topic name.
    pub name: String,
    /// Its QoS.
    pub qos: Qos,
}

/// `[topics]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TopicsSection {
    /// `sensor_msgs/msg/Imu` (sensor-data QoS; the depth is what the reader holds while the
    /// node is busy).
    pub imu: TopicSpec,
    /// The pose estimates.
    pub pose: TopicSpec,
    /// Their message type.
    pub pose_type: PoseKind,
    /// `geometry_msgs/msg/PoseStamped` goals (Nav2's `/goal_pose`).
    pub goal: TopicSpec,
    /// `nav_msgs/msg/OccupancyGrid` of the posterior mean, scaled into 0..100.
    pub map_mean: TopicSpec,
    /// `nav_msgs/msg/OccupancyGrid` of the posterior std, scaled into 0..100.
    pub map_std: TopicSpec,
    /// `std_msgs/msg/String`: the node's state as JSON.
    pub state: TopicSpec,
    /// `std_msgs/msg/String` commands: `start`, `pause`, `resume`, `shutdown`.
    pub control: TopicSpec,
    /// `sensor_msgs/msg/PointCloud2` of every observation (FLOAT32 `x, y, z = 0, vibration`).
    pub observations: TopicSpec,
    /// `diagnostic_msgs/msg/DiagnosticArray`.
    pub diagnostics: TopicSpec,
}

impl Default for TopicsSection {
    fn default() -> Self {
        let spec = |name: &str, qos| TopicSpec {
            name: name.into(),
            qos,
        };
        TopicsSection {
            imu: spec("/imu", Qos::sensor_data(2000)),
            pose: spec("/amcl_pose", Qos::latched(10)),
            pose_type: PoseKind::PoseWithCovariance,
            goal: spec("/goal_pose", Qos::reliable(10)),
            map_mean: spec("/uibo/roughness", Qos::latched(1)),
            map_std: spec("/uibo/roughness_std", Qos::latched(1)),
            state: spec("/uibo/state", Qos::latched(1)),
            control: spec("/uibo/control", Qos::reliable(10)),
            observations: spec("/uibo/observations", Qos::latched(1)),
            diagnostics: spec("/diagnostics", Qos::reliable(10)),
        }
    }
}

/// `[frames]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FramesSection {
    /// The frame of the goals and maps.
    pub map: String,
}

impl Default for FramesSection {
    fn default() -> Self {
        FramesSection { map: "map".into() }
    }
}

/// `[vibration]`: the paper's estimator (§5.2) and the pose pairing.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VibrationSection {
    /// IMU samples in the RMS window.
    pub window: usize,
    /// Posting rate (Hz).
    pub rate_hz: f64,
    /// Lowest speed at which estimates are posted (m/s).
    pub min_speed: f64,
    /// Highest speed at which estimates are posted (m/s).
    pub max_speed: f64,
    /// Gravity subtracted from the vertical acceleration (m/s²).
    pub gravity: f64,
    /// An estimate is paired once a pose this much later (s) has arrived.
    pub reorder_window: f64,
    /// A stamp this much earlier than the latest (s) is a jump back: the pipeline resets.
    pub jump_back: f64,
    /// A pose stamp this much later than the latest IMU stamp (s) is from the future: skipped.
    pub future: f64,
}

impl Default for VibrationSection {
    fn default() -> Self {
        let v = VibrationSettings::default();
        VibrationSection {
            window: v.window,
            rate_hz: v.rate_hz,
            min_speed: v.min_speed,
            max_speed: v.max_speed,
            gravity: v.gravity,
            reorder_window: 0.5,
            jump_back: 2.0,
            future: 5.0,
        }
    }
}

impl VibrationSection {
    /// The estimator's settings.
    pub fn settings(&self) -> VibrationSettings {
        VibrationSettings {
            window: self.window,
            rate_hz: self.rate_hz,
            min_speed: self.min_speed,
            max_speed: self.max_speed,
            gravity: self.gravity,
        }
    }
}

/// `[planner]`: the paper's planner (docs/method.md) over a box.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerSection {
    /// The box goals are chosen in, `[[x_min, x_max], [y_min, y_max]]` (map frame, m).
    pub bounds: [[f64; 2]; 2],
    /// `uibo`, `ubo` or `bo`.
    pub method: String,
    /// `ducb`, `ucb`, `ei` or `pi`.
    pub acquisition: String,
    /// UCB exploration weight κ.
    pub kappa: f64,
    /// DUCB distance weight γ.
    pub gamma: f64,
    /// Standard deviation of the query distribution (m): where the robot ends up around a goal.
    pub query_std: f64,
    /// Kernel lengthscale (m).
    pub lengthscale: f64,
    /// Kernel signal std.
    pub signal_std: f64,
    /// Observation noise std.
    pub noise_std: f64,
    /// Prior mean of the roughness.
    pub mean: f64,
    /// Seed of the acquisition optimiser's starts.
    pub seed: u64,
    /// Above this many observations the planner switches to the sparse GP (docs/method.md
    /// §10), memory `O(M²)` instead of `O(n²)`; 0: never.
    pub sparse_above: usize,
    /// The sparse GP's most inducing points `M`.
    pub max_inducing: usize,
    /// Relearn the hyperparameters (maximum marginal likelihood, COBYLA) every this many
    /// observations, on a copy of the planner on a thread of its own; 0: fixed.
    pub relearn_every: usize,
    /// Path-aware safety (docs/method.md): goals whose straight path's upper bound of the
    /// roughness exceeds a threshold are forbidden or penalised; absent: off.
    pub safety: Option<SafetySection>,
}

/// `[planner.safety]`: the upper bound `m + β·sqrt(v)` of the roughness at `samples` points
/// along the path to a candidate goal (under UIBO, path points are Gaussian, blending the
/// pose's covariance into the query distribution's) against `threshold`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetySection {
    /// The threshold `τ` on the path's upper bound.
    pub threshold: f64,
    /// The confidence multiplier `β ≥ 0`.
    pub beta: f64,
    /// Path samples `S ≥ 1`.
    pub samples: usize,
    /// `"forbid"` unsafe goals while a safe one exists, or `"penalty"`.
    pub mode: SafetyModeName,
    /// The penalty weight `w` of `"penalty"` (`w · mean max(0, u − τ)²`).
    pub weight: f64,
}

/// How unsafe goals are treated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SafetyModeName {
    /// Never chosen while a safe candidate exists.
    Forbid,
    /// Scored down.
    Penalty,
}

impl Default for SafetySection {
    fn default() -> Self {
        SafetySection {
            threshold: 0.8,
            beta: 2.0,
            samples: 16,
            mode: SafetyModeName::Forbid,
            weight: 1.0,
        }
    }
}

impl SafetySection {
    /// uibo-core's options.
    pub fn options(&self) -> SafetyOptions {
        SafetyOptions {
            threshold: self.threshold,
            beta: self.beta,
            samples: self.samples,
            mode: match self.mode {
                SafetyModeName::Forbid => SafetyMode::Forbid,
                SafetyModeName::Penalty => SafetyMode::Penalty {
                    weight: self.weight,
                },
            },
        }
    }
}

impl Default for PlannerSection {
    fn default() -> Self {
        PlannerSection {
            bounds: [[0.0, 20.0], [0.0, 20.0]],
            method: "uibo".into(),
            acquisition: "ducb".into(),
            kappa: 2.0,
            gamma: 0.05,
            query_std: 0.5,
            lengthscale: 3.0,
            signal_std: 0.5,
            noise_std: 0.05,
            mean: 0.5,
            seed: 0,
            sparse_above: 3000,
            max_inducing: 1024,
            relearn_every: 0,
            safety: None,
        }
    }
}

impl PlannerSection {
    /// The GP prior.
    pub fn gp(&self) -> Result<Gp<SquaredExponential>> {
        let kernel = SquaredExponential::isotropic(2, self.lengthscale, self.signal_std)?;
        Ok(GpParams::new(kernel, self.noise_std)
            .with_mean(self.mean)
            .check()?)
    }

    /// The planner with no observations.
    pub fn planner(&self) -> Result<Planner<SquaredExponential>> {
        let bounds = vec![
            (self.bounds[0][0], self.bounds[0][1]),
            (self.bounds[1][0], self.bounds[1][1]),
        ];
        let gp = self.gp()?;
        let sparse = (self.sparse_above > 0).then(|| SparseSwitch {
            above: self.sparse_above,
            max_inducing: self.max_inducing,
            ..SparseSwitch::default()
        });
        let mut pc = PlannerConfig::new(gp.clone(), bounds)
            .with_method_name(&self.method)?
            .with_acquisition_name(&self.acquisition)?
            .with_query_std(self.query_std)?
            .with_sparse(sparse)
            .with_seed(self.seed);
        pc.kappa = self.kappa;
        pc.gamma = self.gamma;
        if let Some(safety) = &self.safety {
            pc = pc.with_safety(safety.options());
        }
        if self.relearn_every > 0 {
            // Never inline (RelearnPolicy::Never): the brain relearns a copy off the control
            // path (crate::brain).
            pc = pc.with_learning(
                LearnOptions::for_gp(&gp).with_restarts(2, self.seed),
                RelearnPolicy::Never,
            );
        }
        Ok(Planner::new(pc)?)
    }

    /// Whether `p` lies in the box.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        (0..2).all(|k| p[k] >= self.bounds[k][0] && p[k] <= self.bounds[k][1])
    }
}

/// `[mission]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MissionSection {
    /// A goal is reached within this distance (m) of the pose estimate.
    pub goal_tolerance: f64,
    /// A goal not reached after this long (s of message time) is abandoned and recorded.
    pub goal_timeout: f64,
    /// The first goal, before there is any observation; the centre of the box by default.
    pub first_goal: Option<[f64; 2]>,
    /// Stop sending goals after this many (0: no limit).
    pub max_goals: usize,
    /// Wait for a `start` command before sending the first goal (the map is made meanwhile).
    pub start_paused: bool,
    /// A planned goal nearer than this (m, and than `goal_tolerance`) to the robot is replaced
    /// (docs/node.md): standing still posts no estimate, so it would teach the GP nothing.
    pub min_goal_distance: f64,
}

impl Default for MissionSection {
    fn default() -> Self {
        MissionSection {
            goal_tolerance: 0.5,
            goal_timeout: 120.0,
            first_goal: None,
            max_goals: 0,
            start_paused: false,
            min_goal_distance: 1.0,
        }
    }
}

/// `[map]`: the published grids.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapSection {
    /// Cell size (m).
    pub resolution: f64,
    /// Time between map publications (s of message time).
    pub period: f64,
    /// Roughness mapped to 0 and 100 in the mean grid (clamped outside).
    pub mean_range: [f64; 2],
    /// Std mapped to 0 and 100 in the std grid (clamped outside).
    pub std_range: [f64; 2],
}

impl Default for MapSection {
    fn default() -> Self {
        MapSection {
            resolution: 0.5,
            period: 2.0,
            mean_range: [0.0, 1.0],
            std_range: [0.0, 0.5],
        }
    }
}

/// `[costmap_filter]`: the roughness as a Nav2 speed-filter mask (`nav2_msgs/msg/
/// CostmapFilterInfo` type 1, speed limit in percent = `100 − mask value`), so that Nav2 slows
/// down on rough ground: a cell whose posterior mean roughness `r` is at most `smooth` has
/// value 0 (no limit), one at `rough` or more `100 − min_speed_percent`, linear in between.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostmapFilterSection {
    /// Publish the mask and its info.
    pub enabled: bool,
    /// The `CostmapFilterInfo` topic (Nav2's `filter_info_topic`; latched).
    pub info_topic: String,
    /// The mask's `OccupancyGrid` topic (latched).
    pub mask_topic: String,
    /// Roughness at or below which there is no limit.
    pub smooth: f64,
    /// Roughness at or above which the limit is `min_speed_percent`.
    pub rough: f64,
    /// The slowest speed, in percent of Nav2's maximum, in `(0, 100]`.
    pub min_speed_percent: f64,
}

impl Default for CostmapFilterSection {
    fn default() -> Self {
        CostmapFilterSection {
            enabled: false,
            info_topic: "/uibo/costmap_filter_info".into(),
            mask_topic: "/uibo/speed_mask".into(),
            smooth: 0.4,
            rough: 0.8,
            min_speed_percent: 30.0,
        }
    }
}

impl CostmapFilterSection {
    /// The mask value of roughness `r` (see the section's docs); NaN is unknown (`-1`).
    pub fn mask_value(&self, r: f64) -> i8 {
        if r.is_nan() {
            return -1;
        }
        let u = ((r - self.smooth) / (self.rough - self.smooth)).clamp(0.0, 1.0);
        ((100.0 - self.min_speed_percent) * u).round() as i8
    }
}

/// How goals are sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GoalMode {
    /// `geometry_msgs/msg/PoseStamped` on `topics.goal` (Nav2's `/goal_pose`).
    GoalTopic,
    /// The `nav2_msgs/action/NavigateToPose` action (result and feedback read).
    Action,
}

/// The RMW's mapping of services onto DDS (the action's goal and result services).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ServiceMappingName {
    /// `rmw_cyclonedds_cpp`'s.
    Cyclone,
    /// The RPC-over-DDS "enhanced" mapping (`rmw_fastrtps_cpp`).
    Enhanced,
    /// The RPC-over-DDS "basic" mapping.
    Basic,
}

/// `[navigation]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NavigationSection {
    /// `"goal-topic"` or `"action"`.
    pub mode: GoalMode,
    /// The NavigateToPose action's name.
    pub action: String,
    /// The mapping of the Nav2 side's RMW.
    pub service_mapping: ServiceMappingName,
    /// The behaviour tree asked for (empty: Nav2's default).
    pub behavior_tree: String,
    /// Wall seconds the action server has to accept a goal before it counts as failed.
    pub accept_timeout: f64,
    /// A failed goal's surroundings (m) are excluded from later goals.
    pub exclusion_radius: f64,
}

impl Default for NavigationSection {
    fn default() -> Self {
        NavigationSection {
            mode: GoalMode::GoalTopic,
            action: "/navigate_to_pose".into(),
            service_mapping: ServiceMappingName::Cyclone,
            behavior_tree: String::new(),
            accept_timeout: 5.0,
            exclusion_radius: 1.0,
        }
    }
}

/// `[session]`: written when the node stops (docs/node.md), read by `--resume`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SessionSection {
    /// The folder (`observations.csv`, `map.csv`, `map.mcap`); `--out` overrides it.
    pub out: std::path::PathBuf,
    /// Cells per side of the session's map.
    pub grid: usize,
    /// The path in `map.mcap` keeps a pose every this many metres.
    pub path_spacing: f64,
}

impl Default for SessionSection {
    fn default() -> Self {
        SessionSection {
            out: "uibo-session".into(),
            grid: 50,
            path_spacing: 0.25,
        }
    }
}

impl NodeConfig {
    /// Parses `text` (from `origin`, for messages) and checks the values.
    pub fn parse(text: &str, origin: &str) -> Result<Self> {
        let config: NodeConfig = toml::from_str(text).map_err(|e| NodeError::Config {
            path: origin.into(),
            message: e.to_string(),
        })?;
        config.check(origin)?;
        Ok(config)
    }

    /// Reads and checks `path`.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| NodeError::Config {
            path: path.display().to_string(),
            message: format!("cannot read: {e}"),
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    fn check(&self, origin: &str) -> Result<()> {
        let bad = |key: &str, why: &str| {
            Err(NodeError::Config {
                path: origin.into(),
                message: format!("{key}: {why}"),
            })
        };
        for (k, axis) in ["x", "y"].iter().enumerate() {
            let [lo, hi] = self.planner.bounds[k];
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return bad(
                    "planner.bounds",
                    &format!("the {axis} interval [{lo}, {hi}] is not finite and increasing"),
                );
            }
        }
        let positive = [
            ("map.resolution", self.map.resolution),
            ("map.period", self.map.period),
            ("mission.goal_tolerance", self.mission.goal_tolerance),
            ("mission.goal_timeout", self.mission.goal_timeout),
            ("mission.min_goal_distance", self.mission.min_goal_distance),
            ("vibration.rate_hz", self.vibration.rate_hz),
            ("vibration.jump_back", self.vibration.jump_back),
            ("vibration.future", self.vibration.future),
            ("session.path_spacing", self.session.path_spacing),
            ("navigation.accept_timeout", self.navigation.accept_timeout),
            (
                "navigation.exclusion_radius",
                self.navigation.exclusion_radius,
            ),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(key, &format!("must be positive and finite, got {v}"));
            }
        }
        if !(self.vibration.reorder_window.is_finite() && self.vibration.reorder_window >= 0.0) {
            return bad("vibration.reorder_window", "must be finite and >= 0");
        }
        for (key, [lo, hi]) in [
            ("map.mean_range", self.map.mean_range),
            ("map.std_range", self.map.std_range),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return bad(key, &format!("[{lo}, {hi}] is not finite and increasing"));
            }
        }
        if let Some(g) = self.mission.first_goal
            && !self.planner.contains(g)
        {
            return bad("mission.first_goal", "lies outside planner.bounds");
        }
        let f = &self.costmap_filter;
        if !(f.smooth.is_finite() && f.rough.is_finite() && f.smooth < f.rough) {
            return bad(
                "costmap_filter.smooth",
                &format!(
                    "smooth {} must be finite and below rough {}",
                    f.smooth, f.rough
                ),
            );
        }
        if !(f.min_speed_percent > 0.0 && f.min_speed_percent <= 100.0) {
            return bad(
                "costmap_filter.min_speed_percent",
                &format!("must be in (0, 100], got {}", f.min_speed_percent),
            );
        }
        if !(1..=uibo_io::mcap_out::MAX_MAP_CELLS).contains(&self.session.grid) {
            return bad(
                "session.grid",
                &format!("must be 1 to {}", uibo_io::mcap_out::MAX_MAP_CELLS),
            );
        }
        let cells = self.grid_shape();
        if cells.0 * cells.1 > 4_000_000 {
            return bad(
                "map.resolution",
                &format!("{} x {} cells is too many", cells.0, cells.1),
            );
        }
        // The planner's own checks (method, acquisition, kernel values).
        self.planner.planner().map_err(|e| NodeError::Config {
            path: origin.into(),
            message: format!("planner: {e}"),
        })?;
        uibo_sim::field::FieldPipeline::new(self.vibration.settings(), 0.0).map_err(|e| {
            NodeError::Config {
                path: origin.into(),
                message: format!("vibration: {e}"),
            }
        })?;
        Ok(())
    }

    /// Map cells along x and y: the box divided by the resolution, rounded up.
    pub fn grid_shape(&self) -> (usize, usize) {
        let b = self.planner.bounds;
        let n = |k: usize| ((b[k][1] - b[k][0]) / self.map.resolution).ceil().max(1.0) as usize;
        (n(0), n(1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_file_is_the_default() {
        let parsed = NodeConfig::parse(DEFAULT_CONFIG, "node.toml").unwrap();
        assert_eq!(parsed, NodeConfig::default());
    }

    #[test]
    fn unknown_keys_are_named() {
        let e = NodeConfig::parse("[mission]\ngoal_tolerence = 1.0\n", "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("goal_tolerence") && e.contains("t.toml"), "{e}");
    }

    #[test]
    fn safety_is_off_unless_its_table_is_given_and_checked_by_the_planner() {
        assert_eq!(NodeConfig::default().planner.safety, None);
        let c = NodeConfig::parse("[planner.safety]\nthreshold = 0.7\n", "t.toml").unwrap();
        let s = c.planner.safety.clone().unwrap();
        assert_eq!((s.threshold, s.beta, s.samples), (0.7, 2.0, 16));
        assert!(c.planner.planner().unwrap().config().safety.is_some());
        let e = NodeConfig::parse("[planner.safety]\nbeta = -1\n", "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("beta"), "{e}");
    }

    #[test]
    fn the_speed_mask_is_linear_between_smooth_and_rough() {
        let f = CostmapFilterSection::default();
        assert_eq!(f.mask_value(0.1), 0);
        assert_eq!(f.mask_value(0.4), 0);
        assert_eq!(f.mask_value(0.6), 35);
        assert_eq!(f.mask_value(0.8), 70);
        assert_eq!(f.mask_value(3.0), 70);
        assert_eq!(f.mask_value(f64::NAN), -1);
    }

    #[test]
    fn bad_values_are_named() {
        let e = NodeConfig::parse("[planner]\nbounds = [[0, 1], [3, 2]]\n", "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("planner.bounds") && e.contains("y"), "{e}");
        let e = NodeConfig::parse("[planner]\nmethod = \"nope\"\n", "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("planner") && e.contains("nope"), "{e}");
        let e = NodeConfig::parse("[map]\nresolution = -1\n", "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("map.resolution"), "{e}");
        let e = NodeConfig::parse("[costmap_filter]\nsmooth = 1.0\nrough = 0.5\n", "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("costmap_filter.smooth"), "{e}");
        let e = NodeConfig::parse("[costmap_filter]\nmin_speed_percent = 0\n", "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("min_speed_percent"), "{e}");
    }
}
