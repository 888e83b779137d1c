//! The `uibo` binary: parses arguments, calls the `uibo-io` library and maps every error to an
//! exit code in one place (0 success, 1 error with its context on stderr, 2 usage error).
//! Progress bars, tables, figures and messages are this binary's; the library prints nothing.

mod cli;
mod plot;
mod table;

use std::io::{IsTerminal, Write};
use std::process::ExitCode;

use clap::Parser;

use cli::{Cli, Command};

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

/// A progress bar on stderr, when it is a terminal and not `quiet`.
fn progress_bar(quiet: bool) -> Option<indicatif::ProgressBar> {
    (!quiet && std::io::stderr().is_terminal()).then(|| {
        let bar = indicatif::ProgressBar::new(0);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} runs  {elapsed_precise} elapsed, ETA {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar
    })
}

/// Binds the live view before any work (a taken port is an error naming the address).
fn start_live(address: &str, name: &str, quiet: bool) -> anyhow::Result<uibo_io::live::LiveServer> {
    let server = uibo_io::live::LiveServer::bind(address, name, "--live")?;
    if !quiet {
        eprintln!(
            "live view on ws://{} (Foxglove: Open connection)",
            server.address()
        );
    }
    Ok(server)
}

fn wait_for_client(server: &uibo_io::live::LiveServer, live: &cli::LiveArgs, quiet: bool) {
    if live.live_wait {
        if !quiet {
            eprintln!("waiting for a client on ws://{} ...", server.address());
        }
        server.wait_for_subscriber();
    }
}

/// Ends the live view: at once, or with `--live-hold` (after work that succeeded) only when
/// the process is interrupted.
fn finish_live(server: uibo_io::live::LiveServer, live: &cli::LiveArgs, quiet: bool, ok: bool) {
    if live.live_hold && ok {
        if !quiet {
            eprintln!("done; still serving ws://{} until Ctrl-C", server.address());
        }
        loop {
            std::thread::sleep(std::time::Duration::from_secs(3600));
        }
    }
    server.stop();
}

fn run(args: &cli::RunArgs) -> anyhow::Result<()> {
    let config = uibo_io::config::resolve(&args.overrides())?;
    let (trials, iterations, methods) = (
        config.config().trials,
        config.config().iterations,
        config.methods().len(),
    );
    let live = match &args.live.live {
        Some(address) => {
            let server = start_live(address, "uibo run", args.quiet)?;
            let method = match &args.live_method {
                Some(m) => m.clone(),
                None => config
                    .methods()
                    .first()
                    .map(|m| m.name())
                    .unwrap_or_default(),
            };
            let trial = args
                .live_trial
                .or_else(|| args.shard.map(|s| s.trials(trials).start))
                .unwrap_or(0);
            let stream = server.stream(args.live.live_speed)?;
            let live = uibo_io::run::LiveRun::new(method, trial, stream);
            wait_for_client(&server, &args.live, args.quiet);
            Some((server, live))
        }
        None => None,
    };
    let bar = progress_bar(args.quiet);
    let outcome = uibo_io::run::run_with(
        config,
        &args.options(),
        live.as_ref().map(|(_, l)| l),
        &|done, total| {
            if let Some(bar) = &bar {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
            }
        },
    );
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    if let Some((server, _)) = live {
        finish_live(server, &args.live, args.quiet, outcome.is_ok());
    }
    let report = outcome?;
    if args.quiet {
        return Ok(());
    }
    let (runs, threads, seconds) = (report.runs, report.threads, report.seconds);
    match args.shard {
        None => {
            std::io::stdout()
                .lock()
                .write_all(table::markdown(&report.summary).as_bytes())?;
            eprintln!(
                "{runs} runs ({trials} trials × {methods} methods × {iterations} iterations) in {seconds:.1} s wall with {threads} jobs; results in {}",
                args.out.display()
            );
        }
        Some(s) => eprintln!(
            "shard {s}: {runs} runs (trials {:?} of {trials}) in {seconds:.1} s wall with {threads} jobs; combine the shard folders with `uibo merge`",
            s.trials(trials),
        ),
    }
    Ok(())
}

fn dispatch(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Run(args) => run(&args),
        Command::Merge(args) => {
            let report = uibo_io::run::merge(&args.dirs, &args.out)?;
            if !args.quiet {
                std::io::stdout()
                    .lock()
                    .write_all(table::markdown(&report.summary).as_bytes())?;
                eprintln!(
                    "merged {} shards ({} runs, {} MCAP files) into {}",
                    report.shards,
                    report.runs,
                    report.mcap_files,
                    args.out.display()
                );
            }
            Ok(())
        }
        Command::Table { dir } => {
            let rows = uibo_io::results::read_summary(&dir)?;
            std::io::stdout().write_all(table::markdown(&rows).as_bytes())?;
            Ok(())
        }
        Command::Plot { dir, png, trial } => {
            let mut out = std::io::stdout().lock();
            for path in plot::plot_trial(&dir, png, trial)? {
                writeln!(out, "{}", path.display())?;
            }
            Ok(())
        }
        Command::Inspect { file } => Ok(uibo_io::inspect::inspect(
            &file,
            &mut std::io::stdout().lock(),
        )?),
        Command::Replay(args) => {
            let quiet = args.quiet;
            let mut log = |line: &str| {
                if !quiet {
                    eprintln!("{line}");
                }
            };
            let report = match &args.live.live {
                Some(address) => {
                    let server = start_live(address, "uibo replay", quiet)?;
                    let stream = server.map_stream(args.live.live_speed)?;
                    wait_for_client(&server, &args.live, quiet);
                    let outcome =
                        uibo_io::replay::replay_streamed(&args.options(), &mut log, stream);
                    finish_live(server, &args.live, quiet, outcome.is_ok());
                    outcome?
                }
                None => uibo_io::replay::replay(&args.options(), &mut log)?,
            };
            if let (Some(rows), false) = (&report.validation, quiet) {
                std::io::stdout().write_all(uibo_io::replay::validation_table(rows).as_bytes())?;
            }
            Ok(())
        }
        Command::SimulateBag(args) => {
            let bag = uibo_io::simulate_bag::simulate_bag(&args.options())?;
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
            std::io::stdout().write_all(uibo_io::config::DEFAULT_CONFIG.as_bytes())?;
            Ok(())
        }
    }
}
