//! `uibo-node`: the ROS 2 node (docs/node.md). `uibo-node --config node.toml` runs it until
//! Ctrl-C, SIGTERM or a `shutdown` command on the control topic.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::Parser;
use uibo_node::config::{DEFAULT_CONFIG, NodeConfig};

/// uibo on the robot: maps terrain roughness from the IMU under localisation uncertainty and
/// sends the next goal (ROS 2 over DDS, no ROS installation needed).
#[derive(Debug, Parser)]
#[command(name = "uibo-node", version)]
struct Args {
    /// The configuration (TOML); the embedded default without it.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Print the default configuration and exit.
    #[arg(long)]
    print_config: bool,
    /// Where the session is written when the node stops (default: `session.out`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Start from a saved session folder (its observations.csv).
    #[arg(long)]
    resume: Option<PathBuf>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    if args.print_config {
        print!("{DEFAULT_CONFIG}");
        return ExitCode::SUCCESS;
    }
    let config = match &args.config {
        Some(path) => NodeConfig::load(path),
        None => NodeConfig::parse(DEFAULT_CONFIG, "<embedded node.toml>"),
    };
    let config = match config {
        Ok(c) => c,
        Err(e) => {
            eprintln!("uibo-node: {e}");
            return ExitCode::from(2);
        }
    };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed)) {
        eprintln!("uibo-node: cannot install the signal handler: {e}");
        return ExitCode::FAILURE;
    }
    let mut run = uibo_node::node::NodeRun::new(config);
    if let Some(out) = args.out {
        run.out = out;
    }
    run.resume = args.resume;
    match uibo_node::node::run(run, stop) {
        Ok(counters) => {
            match serde_json::to_string(&counters) {
                Ok(json) => println!("{json}"),
                Err(e) => eprintln!("uibo-node: {e}"),
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("uibo-node: {e}");
            ExitCode::FAILURE
        }
    }
}
