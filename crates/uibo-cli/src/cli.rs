//! Command-line arguments (clap derive), parsed once in `main`.

use std::path::PathBuf;

use clap::{Parser, Subcommand, ValueEnum};

/// uibo: Bayesian optimisation for safe navigation under localisation uncertainty.
#[derive(Debug, Parser)]
#[command(name = "uibo", version, about, propagate_version = true)]
pub struct Cli {
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// Output formats of `uibo run`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    /// `iterations.csv` and `summary.csv`.
    Csv,
    /// One Foxglove-ready MCAP file per (method, trial).
    Mcap,
}

impl From<Format> for uibo_io::results::Format {
    fn from(f: Format) -> Self {
        match f {
            Format::Csv => uibo_io::results::Format::Csv,
            Format::Mcap => uibo_io::results::Format::Mcap,
        }
    }
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run an experiment (the embedded paper-sim protocol unless --config is given).
    Run(RunArgs),
    /// Combine the folders of the N shards of one run (`uibo run --shard K/N`) into the files
    /// an unsharded run writes.
    Merge(MergeArgs),
    /// Print the summary of a results folder as a markdown table (mean ± std).
    Table {
        /// The results folder (holding summary.csv).
        dir: PathBuf,
    },
    /// Draw the paper's Figure 3 from a results folder: figures/paths.svg and
    /// figures/vibration.svg (and .png versions with --png).
    Plot {
        /// The results folder (holding config.toml and iterations.csv).
        dir: PathBuf,
        /// Also write PNG versions.
        #[arg(long)]
        png: bool,
        /// The trial whose paths figures/paths.svg shows.
        #[arg(long, default_value_t = 0)]
        trial: usize,
    },
    /// Print the channels, schemas, message counts, time range and metadata of an MCAP file.
    Inspect {
        /// The MCAP file.
        file: PathBuf,
    },
    /// Print the default configuration as commented TOML.
    Config,
    /// Build terrain-roughness maps from a ROS 2 bag (MCAP, CDR): IMU vibration estimates paired
    /// with pose estimates, uncertain-input and standard GPs (the paper's section 5.2).
    Replay(ReplayArgs),
    /// Write a ROS 2 bag (MCAP, CDR) of the simulated field robot: IMU, odometry with
    /// covariance, ground truth.
    SimulateBag(SimulateBagArgs),
}

/// Arguments of `uibo simulate-bag`.
#[derive(Debug, Clone, clap::Args)]
pub struct SimulateBagArgs {
    /// Experiment configuration (TOML); default: the embedded experiments/field-bag.toml.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The bag to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Lanes of the lawnmower path.
    #[arg(long, default_value_t = 10)]
    pub lanes: usize,
    /// Drive the lanes along x only (default: along x, then along y).
    #[arg(long)]
    pub single_pass: bool,
    /// Which trial's terrain (and noise streams) of the configuration.
    #[arg(long, default_value_t = 0)]
    pub trial: usize,
    /// Also write the true vibration on a 30 × 30 lattice as a validation CSV.
    #[arg(long)]
    pub validation: Option<PathBuf>,
}

/// The pose message type of `uibo replay --pose-topic`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PoseType {
    /// `nav_msgs/msg/Odometry` (speed from its twist).
    Odometry,
    /// `geometry_msgs/msg/PoseWithCovarianceStamped` (speed from consecutive poses).
    PoseWithCovariance,
}

impl From<PoseType> for uibo_io::replay::PoseType {
    fn from(p: PoseType) -> Self {
        match p {
            PoseType::Odometry => uibo_io::replay::PoseType::Odometry,
            PoseType::PoseWithCovariance => uibo_io::replay::PoseType::PoseWithCovariance,
        }
    }
}

/// Arguments of `uibo replay`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// The ROS 2 bag (MCAP storage, CDR messages).
    pub bag: PathBuf,
    /// Topic of the `sensor_msgs/msg/Imu` messages.
    #[arg(long)]
    pub imu_topic: String,
    /// Topic of the pose estimates.
    #[arg(long)]
    pub pose_topic: String,
    /// Message type of the pose topic.
    #[arg(long, value_enum, default_value = "odometry")]
    pub pose_type: PoseType,
    /// Validation CSV (`x, y, vibration` measured with precise localisation).
    #[arg(long)]
    pub validation: Option<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "replay")]
    pub out: PathBuf,
    /// No progress on stderr and no table on stdout.
    #[arg(long)]
    pub quiet: bool,
    /// Skip (and count) messages that do not decode instead of stopping.
    #[arg(long)]
    pub skip_bad: bool,
    /// IMU samples in the vibration window.
    #[arg(long, default_value_t = 100)]
    pub window: usize,
    /// Vibration posting rate (Hz).
    #[arg(long, default_value_t = 2.0)]
    pub rate_hz: f64,
    /// Lowest speed at which estimates are posted (m/s).
    #[arg(long, default_value_t = 0.4)]
    pub min_speed: f64,
    /// Highest speed at which estimates are posted (m/s).
    #[arg(long, default_value_t = 0.7)]
    pub max_speed: f64,
    /// Gravity subtracted from the vertical acceleration (m/s²).
    #[arg(long, default_value_t = 9.80665)]
    pub gravity: f64,
    /// Map cells per side.
    #[arg(long, default_value_t = 50)]
    pub grid: usize,
    /// Hyperparameters are learnt on at most this many observations (even stride).
    #[arg(long, default_value_t = 500)]
    pub learn_max: usize,
    /// Above this many observations both maps are sparse GPs learnt on every observation
    /// (inducing points on a grid that tracks the lengthscale; 0: always).
    #[arg(long, default_value_t = uibo_io::replay::DEFAULT_SPARSE_ABOVE)]
    pub sparse_above: usize,
    /// Extra random starts of the hyperparameter search.
    #[arg(long, default_value_t = 2)]
    pub restarts: usize,
    #[command(flatten)]
    pub live: LiveArgs,
}

/// The live view of `uibo run` and `uibo replay` (Foxglove's WebSocket protocol).
#[derive(Debug, Clone, clap::Args)]
pub struct LiveArgs {
    /// Serve a live view for Foxglove ("Open connection") on ADDR while the work runs
    /// (default 127.0.0.1:8765: this machine only; another address only when named).
    #[arg(long, value_name = "ADDR", num_args = 0..=1,
          default_missing_value = uibo_io::live::DEFAULT_ADDRESS)]
    pub live: Option<String>,
    /// Start the work only once a client has connected and subscribed.
    #[arg(long, requires = "live")]
    pub live_wait: bool,
    /// Pace the streamed work at X simulated seconds per wall-clock second (default: as fast
    /// as it runs).
    #[arg(long, value_name = "X", requires = "live")]
    pub live_speed: Option<f64>,
    /// Keep serving after the work ends, until Ctrl-C.
    #[arg(long, requires = "live")]
    pub live_hold: bool,
}

impl SimulateBagArgs {
    /// The library's options.
    pub fn options(&self) -> uibo_io::simulate_bag::SimulateBagOptions {
        uibo_io::simulate_bag::SimulateBagOptions {
            config: self.config.clone(),
            out: self.out.clone(),
            lanes: self.lanes,
            single_pass: self.single_pass,
            trial: self.trial,
            validation: self.validation.clone(),
        }
    }
}

impl ReplayArgs {
    /// The library's options.
    pub fn options(&self) -> uibo_io::replay::ReplayOptions {
        uibo_io::replay::ReplayOptions {
            bag: self.bag.clone(),
            imu_topic: self.imu_topic.clone(),
            pose_topic: self.pose_topic.clone(),
            pose_type: self.pose_type.into(),
            validation: self.validation.clone(),
            out: self.out.clone(),
            skip_bad: self.skip_bad,
            window: self.window,
            rate_hz: self.rate_hz,
            min_speed: self.min_speed,
            max_speed: self.max_speed,
            gravity: self.gravity,
            grid: self.grid,
            learn_max: self.learn_max,
            sparse_above: self.sparse_above,
            restarts: self.restarts,
        }
    }
}

/// Arguments of `uibo run`. Precedence: defaults < --config file < flags.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Experiment configuration (TOML); default: the embedded paper-sim protocol.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Number of trials (overrides the config).
    #[arg(long)]
    pub trials: Option<usize>,
    /// Planner iterations per trial (overrides the config).
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Master seed (overrides the config).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Parallel jobs (default: all cores). Outputs are identical for any value.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Methods, comma separated (overrides the config), e.g. `bo-ducb,uibo-ducb`.
    #[arg(long, value_delimiter = ',')]
    pub methods: Option<Vec<String>>,
    /// Output formats, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "csv,mcap")]
    pub format: Vec<Format>,
    /// Skip trials a previous interrupted run of the same configuration finished.
    #[arg(long)]
    pub resume: bool,
    /// No progress bar and no summary table.
    #[arg(long)]
    pub quiet: bool,
    /// Run only the K-th of N disjoint slices of the trials (1 ≤ K ≤ N), e.g. `--shard
    /// $SLURM_ARRAY_TASK_ID/10`; combine the shard folders with `uibo merge`.
    #[arg(long)]
    pub shard: Option<uibo_io::run::Shard>,
    /// Set a configuration value by its dotted key, after the file and before the other
    /// flags (repeatable), e.g. `--set noise.localisation_std=0.12`. The value is TOML
    /// (`0.12`, `"gps-denied"`, `[0.0, 1.0]`); anything that is not TOML is a string.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    #[command(flatten)]
    pub live: LiveArgs,
    /// With --live: the method whose trial is streamed (default: the first configured).
    #[arg(long, value_name = "NAME", requires = "live")]
    pub live_method: Option<String>,
    /// With --live: the trial that is streamed (default: the first the run has).
    #[arg(long, value_name = "K", requires = "live")]
    pub live_trial: Option<usize>,
}

impl RunArgs {
    /// Where the configuration comes from and what the flags change on top of it.
    pub fn overrides(&self) -> uibo_io::config::Overrides {
        uibo_io::config::Overrides {
            config: self.config.clone(),
            set: self.set.clone(),
            trials: self.trials,
            iterations: self.iterations,
            seed: self.seed,
            methods: self.methods.clone(),
        }
    }

    /// How the resolved configuration is run.
    pub fn options(&self) -> uibo_io::run::RunOptions {
        uibo_io::run::RunOptions {
            out: self.out.clone(),
            formats: self.format.iter().map(|&f| f.into()).collect(),
            resume: self.resume,
            shard: self.shard,
            jobs: self.jobs,
        }
    }
}

/// Arguments of `uibo merge`.
#[derive(Debug, Clone, clap::Args)]
pub struct MergeArgs {
    /// The shard folders (any order), one per shard of the run.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// The folder that receives the merged results.
    #[arg(long)]
    pub out: PathBuf,
    /// No summary table.
    #[arg(long)]
    pub quiet: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_without_arguments_uses_the_defaults() {
        let cli = Cli::try_parse_from(["uibo", "run"]).unwrap();
        let Command::Run(args) = cli.command else {
            panic!("not run")
        };
        assert!(args.config.is_none());
        assert_eq!(args.out, PathBuf::from("results"));
        assert_eq!(args.format, vec![Format::Csv, Format::Mcap]);
        assert!(!args.resume && !args.quiet && args.trials.is_none());
        assert!(args.live.live.is_none());
    }

    #[test]
    fn live_defaults_to_loopback_and_its_options_need_it() {
        let parse = |extra: &[&str]| {
            let mut argv = vec!["uibo", "run"];
            argv.extend_from_slice(extra);
            Cli::try_parse_from(argv).map(|cli| match cli.command {
                Command::Run(a) => a,
                _ => panic!("not run"),
            })
        };
        let a = parse(&["--live"]).unwrap();
        assert_eq!(a.live.live.as_deref(), Some("127.0.0.1:8765"));
        let a = parse(&[
            "--live",
            "0.0.0.0:9000",
            "--live-wait",
            "--live-speed",
            "2.5",
        ])
        .unwrap();
        assert_eq!(a.live.live.as_deref(), Some("0.0.0.0:9000"));
        assert!(a.live.live_wait && !a.live.live_hold);
        assert_eq!(a.live.live_speed, Some(2.5));
        for alone in [
            &["--live-wait"][..],
            &["--live-hold"],
            &["--live-speed", "2"],
            &["--live-trial", "1"],
        ] {
            assert!(parse(alone).is_err(), "{alone:?} without --live");
        }
    }

    #[test]
    fn run_flags_are_parsed_with_comma_lists() {
        let cli = Cli::try_parse_from([
            "uibo",
            "run",
            "--config",
            "a.toml",
            "--out",
            "o",
            "--trials",
            "3",
            "--iterations",
            "7",
            "--seed",
            "9",
            "--jobs",
            "2",
            "--methods",
            "bo-ducb,uibo-es",
            "--format",
            "csv",
            "--resume",
            "--quiet",
        ])
        .unwrap();
        let Command::Run(a) = cli.command else {
            panic!("not run")
        };
        assert_eq!(a.config, Some(PathBuf::from("a.toml")));
        assert_eq!(
            (a.trials, a.iterations, a.seed, a.jobs),
            (Some(3), Some(7), Some(9), Some(2))
        );
        assert_eq!(
            a.methods,
            Some(vec!["bo-ducb".to_string(), "uibo-es".to_string()])
        );
        assert_eq!(a.format, vec![Format::Csv]);
        assert!(a.resume && a.quiet);
    }

    #[test]
    fn plot_takes_a_folder_png_and_trial() {
        let cli = Cli::try_parse_from(["uibo", "plot", "out"]).unwrap();
        let Command::Plot { dir, png, trial } = cli.command else {
            panic!("not plot")
        };
        assert_eq!((dir, png, trial), (PathBuf::from("out"), false, 0));
        let cli = Cli::try_parse_from(["uibo", "plot", "o", "--png", "--trial", "4"]).unwrap();
        let Command::Plot { dir, png, trial } = cli.command else {
            panic!("not plot")
        };
        assert_eq!((dir, png, trial), (PathBuf::from("o"), true, 4));
        assert!(Cli::try_parse_from(["uibo", "plot"]).is_err());
        assert!(Cli::try_parse_from(["uibo", "plot", "o", "--trial", "-1"]).is_err());
    }

    #[test]
    fn replay_takes_a_bag_topics_and_defaults_to_the_paper_settings() {
        let cli = Cli::try_parse_from([
            "uibo",
            "replay",
            "b.mcap",
            "--imu-topic",
            "/imu",
            "--pose-topic",
            "/odom",
        ])
        .unwrap();
        let Command::Replay(a) = cli.command else {
            panic!("not replay")
        };
        assert_eq!(a.bag, PathBuf::from("b.mcap"));
        assert_eq!(
            (a.imu_topic.as_str(), a.pose_topic.as_str()),
            ("/imu", "/odom")
        );
        assert_eq!(a.pose_type, PoseType::Odometry);
        assert_eq!(
            (a.window, a.rate_hz, a.min_speed, a.max_speed),
            (100, 2.0, 0.4, 0.7)
        );
        assert_eq!(a.out, PathBuf::from("replay"));
        assert!(a.validation.is_none() && !a.quiet && !a.skip_bad);
        let cli = Cli::try_parse_from([
            "uibo",
            "replay",
            "b.mcap",
            "--imu-topic",
            "/imu",
            "--pose-topic",
            "/pose",
            "--pose-type",
            "pose-with-covariance",
            "--validation",
            "v.csv",
            "--out",
            "o",
            "--quiet",
        ])
        .unwrap();
        let Command::Replay(a) = cli.command else {
            panic!("not replay")
        };
        assert_eq!(a.pose_type, PoseType::PoseWithCovariance);
        assert_eq!(a.validation, Some(PathBuf::from("v.csv")));
        assert!(a.quiet);
        assert!(Cli::try_parse_from(["uibo", "replay", "b.mcap", "--imu-topic", "/i"]).is_err());
        assert!(
            Cli::try_parse_from([
                "uibo",
                "replay",
                "b",
                "--imu-topic",
                "/i",
                "--pose-topic",
                "/p",
                "--pose-type",
                "gps"
            ])
            .is_err()
        );
    }

    #[test]
    fn simulate_bag_needs_an_output_and_takes_config_lanes_trial_validation() {
        assert!(Cli::try_parse_from(["uibo", "simulate-bag"]).is_err());
        let cli = Cli::try_parse_from(["uibo", "simulate-bag", "--out", "b.mcap"]).unwrap();
        let Command::SimulateBag(a) = cli.command else {
            panic!("not simulate-bag")
        };
        assert_eq!((a.out, a.lanes, a.trial), (PathBuf::from("b.mcap"), 10, 0));
        assert!(a.config.is_none() && a.validation.is_none() && !a.single_pass);
        let cli = Cli::try_parse_from([
            "uibo",
            "simulate-bag",
            "--single-pass",
            "--config",
            "c.toml",
            "--out",
            "b.mcap",
            "--lanes",
            "3",
            "--trial",
            "2",
            "--validation",
            "v.csv",
        ])
        .unwrap();
        let Command::SimulateBag(a) = cli.command else {
            panic!("not simulate-bag")
        };
        assert_eq!((a.lanes, a.trial, a.single_pass), (3, 2, true));
        assert_eq!(a.config, Some(PathBuf::from("c.toml")));
        assert_eq!(a.validation, Some(PathBuf::from("v.csv")));
    }

    #[test]
    fn bad_usage_is_a_clap_error() {
        assert!(Cli::try_parse_from(["uibo", "run", "--trials", "many"]).is_err());
        assert!(Cli::try_parse_from(["uibo", "run", "--format", "xml"]).is_err());
        assert!(Cli::try_parse_from(["uibo", "frobnicate"]).is_err());
        assert!(Cli::try_parse_from(["uibo", "table"]).is_err());
    }
}
