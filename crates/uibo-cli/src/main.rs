//! The `uibo` binary: parses arguments and maps every error to an exit code in one place
//! (0 success, 1 error with its context on stderr, 2 usage error).

use std::process::ExitCode;

use clap::Parser;
use uibo_cli::cli::{Cli, Command};

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match dispatch(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn dispatch(command: Command) -> anyhow::Result<()> {
    use std::io::Write;
    match command {
        Command::Run(args) => uibo_cli::run::run(&args).map(|_| ()),
        Command::Merge(args) => uibo_cli::run::merge(&args).map(|_| ()),
        Command::Table { dir } => {
            let rows = uibo_cli::table::read_summary(&dir)?;
            std::io::stdout().write_all(uibo_cli::table::markdown(&rows).as_bytes())?;
            Ok(())
        }
        Command::Plot { dir, png, trial } => {
            let mut out = std::io::stdout().lock();
            for path in uibo_cli::plot::plot_trial(&dir, png, trial)? {
                writeln!(out, "{}", path.display())?;
            }
            Ok(())
        }
        Command::Inspect { file } => {
            uibo_cli::inspect::inspect(&file, &mut std::io::stdout().lock())
        }
        Command::Replay(args) => {
            let report = uibo_cli::replay::replay(&args)?;
            if let (Some(rows), false) = (&report.validation, args.quiet) {
                std::io::stdout().write_all(uibo_cli::replay::validation_table(rows).as_bytes())?;
            }
            Ok(())
        }
        Command::SimulateBag(args) => {
            let bag = uibo_cli::simulate_bag::simulate_bag(&args)?;
            eprintln!(
                "wrote {}: {} IMU and {} odometry messages, {:.0} s, {:.0} m",
                args.out.display(),
                bag.imu_messages,
                bag.odometry_messages,
                bag.duration,
                bag.length
            );
            Ok(())
        }
        Command::Config => {
            std::io::stdout().write_all(uibo_cli::config_io::DEFAULT_CONFIG.as_bytes())?;
            Ok(())
        }
    }
}
