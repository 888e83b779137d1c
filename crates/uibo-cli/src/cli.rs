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

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run an experiment (the embedded paper-sim protocol unless --config is given).
    Run(RunArgs),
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
    fn bad_usage_is_a_clap_error() {
        assert!(Cli::try_parse_from(["uibo", "run", "--trials", "many"]).is_err());
        assert!(Cli::try_parse_from(["uibo", "run", "--format", "xml"]).is_err());
        assert!(Cli::try_parse_from(["uibo", "frobnicate"]).is_err());
        assert!(Cli::try_parse_from(["uibo", "table"]).is_err());
    }
}
