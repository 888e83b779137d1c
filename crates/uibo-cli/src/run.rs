//! `uibo run`: every (method, trial) of an experiment, in parallel, streamed to disk.
//!
//! Each finished run leaves a part file `DIR/.parts/<method>/trial-<k>.json` (and, with MCAP
//! output, `DIR/mcap/<method>/trial-<k>.mcap` before it), each written atomically. When all are
//! done the parts are combined in (method, trial) order into `iterations.csv` and `summary.csv`
//! and removed. `--resume` reuses the parts an interrupted run left, so it ends with exactly the
//! files an uninterrupted run writes; outputs never depend on `--jobs`.

use std::fs;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, Result, bail};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use uibo_sim::experiment::{REFERENCE_METHOD, SummaryRow, TrialMetrics, summarise};
use uibo_sim::{ExperimentConfig, MethodSpec, TrialResult};

use crate::cli::{Format, RunArgs};
use crate::config_io;
use crate::mcap_out::{RunMeta, TrialMcap};
use crate::output::{num, write_atomic, write_text};
use crate::table;

/// What one finished (method, trial) run contributes to the CSV files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialPart {
    /// The run's metrics (method, trial, RMSE, WRMSE, distance, mean vibration).
    pub metrics: TrialMetrics,
    /// One row per iteration: iteration, target…, true…, estimate…, observation, vibration,
    /// distance.
    pub rows: Vec<Vec<f64>>,
}

impl TrialPart {
    fn from_result(r: &TrialResult) -> Self {
        let rows = r
            .iterations
            .iter()
            .map(|it| {
                let mut row = vec![it.iteration as f64];
                row.extend(&it.target_in_world);
                row.extend(&it.true_in_world);
                row.extend(&it.estimate_in_world);
                row.extend([it.observation, it.vibration, it.distance]);
                row
            })
            .collect();
        TrialPart {
            metrics: TrialMetrics::from(r),
            rows,
        }
    }
}

/// The header of `iterations.csv` for dimension `dim` (`_x`, `_y` in 2-D, `_0…` otherwise).
pub fn iterations_header(dim: usize) -> Vec<String> {
    let axes: Vec<String> = if dim == 2 {
        vec!["x".into(), "y".into()]
    } else {
        (0..dim).map(|q| q.to_string()).collect()
    };
    let mut h: Vec<String> = vec!["method".into(), "trial".into(), "iteration".into()];
    for prefix in ["target", "true", "estimate"] {
        for a in &axes {
            h.push(format!("{prefix}_{a}"));
        }
    }
    h.extend(["observation".into(), "vibration".into(), "distance".into()]);
    h
}

/// The columns of `summary.csv`.
pub const SUMMARY_HEADER: [&str; 12] = [
    "method",
    "trials",
    "rmse_mean",
    "rmse_std",
    "wrmse_mean",
    "wrmse_std",
    "distance_mean",
    "distance_std",
    "relative_vibration_mean",
    "relative_vibration_std",
    "mean_vibration_mean",
    "mean_vibration_std",
];

struct Job {
    spec: MethodSpec,
    trial: usize,
    /// The reference (bo-es) run when it is not among the configured methods: needed for the
    /// relative vibration, but written nowhere else.
    hidden: bool,
}

fn part_path(dir: &Path, method: &str, trial: usize) -> PathBuf {
    dir.join(".parts")
        .join(method)
        .join(format!("trial-{trial}.json"))
}

fn mcap_path(dir: &Path, method: &str, trial: usize) -> PathBuf {
    dir.join("mcap")
        .join(method)
        .join(format!("trial-{trial}.mcap"))
}

fn load_part(path: &Path) -> Option<TrialPart> {
    let text = fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

/// Removes temporary files an interrupted run left behind.
fn remove_temporaries(dir: &Path) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            remove_temporaries(&path);
        } else if entry.file_name().to_string_lossy().contains(".tmp-") {
            let _ = fs::remove_file(&path);
        }
    }
}

fn run_job(
    config: &ExperimentConfig,
    config_toml: &str,
    dir: &Path,
    job: &Job,
    mcap: bool,
) -> Result<TrialPart> {
    let name = job.spec.name();
    let domain = config.domain()?;
    let terrain = uibo_sim::trial::terrain(config, job.trial)?;
    let start = uibo_sim::trial::start(config, job.trial)?;
    let context = || format!("{name} trial {}", job.trial);
    let result = if mcap && !job.hidden {
        let path = mcap_path(dir, &name, job.trial);
        let tmp = crate::output::temporary_path(&path);
        let meta = RunMeta {
            version: env!("CARGO_PKG_VERSION"),
            method: &name,
            trial: job.trial,
            seed: config.seed,
            config_toml,
        };
        let mut writer = TrialMcap::create(&tmp, &meta, &terrain, &domain, config.metrics.grid)
            .with_context(|| format!("creating {}", tmp.display()))?;
        let result = uibo_sim::run_trial_observed(
            config,
            job.spec,
            job.trial,
            &terrain,
            &domain,
            &start,
            &mut |view| writer.iteration(view).map_err(|e| format!("{e:#}").into()),
        );
        match result {
            Ok(r) => {
                writer
                    .finish()
                    .with_context(|| format!("finishing {}", tmp.display()))?;
                fs::rename(&tmp, &path).with_context(|| format!("renaming {}", tmp.display()))?;
                r
            }
            Err(e) => {
                drop(writer);
                let _ = fs::remove_file(&tmp);
                return Err(e).with_context(context);
            }
        }
    } else {
        uibo_sim::trial::run_trial_on(config, job.spec, job.trial, &terrain, &domain, &start)
            .with_context(context)?
    };
    let part = TrialPart::from_result(&result);
    let path = part_path(dir, &name, job.trial);
    let text = serde_json::to_string(&part)?;
    write_text(&path, &text)?;
    Ok(part)
}

/// Runs the experiment and writes the outputs; returns the summary.
pub fn run(args: &RunArgs) -> Result<Vec<SummaryRow>> {
    let started = std::time::Instant::now();
    let config = config_io::resolve(args)?;
    let config_toml = config_io::to_toml(&config)?;
    let dir = &args.out;
    if dir.exists() && !dir.is_dir() {
        bail!("output {} exists and is not a directory", dir.display());
    }
    fs::create_dir_all(dir).with_context(|| format!("creating output folder {}", dir.display()))?;
    let config_path = dir.join("config.toml");
    if args.resume {
        if let Ok(previous) = fs::read_to_string(&config_path)
            && previous != config_toml
        {
            bail!(
                "--resume: {} holds a different configuration; run without --resume or pick another --out",
                config_path.display()
            );
        }
    } else {
        let _ = fs::remove_dir_all(dir.join(".parts"));
    }
    remove_temporaries(dir);
    let csv = args.format.contains(&Format::Csv);
    let mcap = args.format.contains(&Format::Mcap);
    let methods = config.method_specs()?;
    let mut jobs: Vec<Job> = Vec::new();
    for &spec in &methods {
        for trial in 0..config.trials {
            jobs.push(Job {
                spec,
                trial,
                hidden: false,
            });
        }
    }
    if !config.methods.iter().any(|m| m == REFERENCE_METHOD) {
        let spec = MethodSpec::parse(REFERENCE_METHOD)?;
        for trial in 0..config.trials {
            jobs.push(Job {
                spec,
                trial,
                hidden: true,
            });
        }
    }
    for job in &jobs {
        fs::create_dir_all(part_path(dir, &job.spec.name(), 0).parent().unwrap_or(dir))?;
        if mcap && !job.hidden {
            fs::create_dir_all(mcap_path(dir, &job.spec.name(), 0).parent().unwrap_or(dir))?;
        }
    }
    write_text(&config_path, &config_toml)?;

    let progress = if !args.quiet && std::io::stderr().is_terminal() {
        let bar = indicatif::ProgressBar::new(jobs.len() as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} runs  {elapsed_precise} elapsed, ETA {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(bar)
    } else {
        None
    };
    let threads = args.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if threads == 0 {
        bail!("--jobs must be ≥ 1");
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("starting the thread pool")?;
    let first_error: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    let parts: Vec<Option<TrialPart>> = pool.install(|| {
        jobs.par_iter()
            .map(|job| {
                if first_error.lock().map(|e| e.is_some()).unwrap_or(true) {
                    return None;
                }
                let name = job.spec.name();
                let done = args
                    .resume
                    .then(|| load_part(&part_path(dir, &name, job.trial)))
                    .flatten();
                let done = done
                    .filter(|_| job.hidden || !mcap || mcap_path(dir, &name, job.trial).is_file());
                let part = match done {
                    Some(p) => Ok(p),
                    None => run_job(&config, &config_toml, dir, job, mcap),
                };
                if let Some(bar) = &progress {
                    bar.inc(1);
                }
                match part {
                    Ok(p) => Some(p),
                    Err(e) => {
                        if let Ok(mut slot) = first_error.lock()
                            && slot.is_none()
                        {
                            *slot = Some(e);
                        }
                        None
                    }
                }
            })
            .collect()
    });
    if let Some(bar) = &progress {
        bar.finish_and_clear();
    }
    if let Some(e) = first_error.into_inner().ok().flatten() {
        return Err(e);
    }
    let parts: Vec<TrialPart> = parts.into_iter().flatten().collect();
    let (visible, hidden): (Vec<(&Job, &TrialPart)>, Vec<_>) =
        jobs.iter().zip(&parts).partition(|(j, _)| !j.hidden);
    let mut reference = vec![f64::NAN; config.trials];
    for (job, part) in visible.iter().chain(hidden.iter()) {
        if job.spec.name() == REFERENCE_METHOD {
            reference[job.trial] = part.metrics.mean_vibration;
        }
    }
    let summary = summary_rows(
        &methods,
        &visible
            .iter()
            .map(|(_, p)| (*p).clone())
            .collect::<Vec<_>>(),
        &reference,
    );
    if csv {
        write_iterations(
            &dir.join("iterations.csv"),
            config.domain()?.dim(),
            visible.iter().map(|(_, p)| *p),
        )?;
        write_summary(&dir.join("summary.csv"), &summary)?;
    }
    fs::remove_dir_all(dir.join(".parts"))
        .with_context(|| format!("removing {}", dir.join(".parts").display()))?;
    if !args.quiet {
        let mut out = std::io::stdout().lock();
        out.write_all(table::markdown(&summary).as_bytes())?;
        eprintln!(
            "{} runs ({} trials × {} methods × {} iterations) in {:.1} s wall with {threads} jobs; results in {}",
            jobs.len(),
            config.trials,
            methods.len(),
            config.iterations,
            started.elapsed().as_secs_f64(),
            dir.display()
        );
    }
    Ok(summary)
}

fn summary_rows(methods: &[MethodSpec], parts: &[TrialPart], reference: &[f64]) -> Vec<SummaryRow> {
    let metrics: Vec<TrialMetrics> = parts.iter().map(|p| p.metrics.clone()).collect();
    let rel: Vec<f64> = metrics
        .iter()
        .map(|m| m.mean_vibration / reference[m.trial])
        .collect();
    summarise(methods, &metrics, &rel)
}

fn write_iterations<'a>(
    path: &Path,
    dim: usize,
    parts: impl Iterator<Item = &'a TrialPart>,
) -> Result<()> {
    let parts: Vec<&TrialPart> = parts.collect();
    write_atomic(path, |w| {
        let mut csv = csv::Writer::from_writer(w);
        csv.write_record(iterations_header(dim))?;
        for p in &parts {
            for row in &p.rows {
                let mut rec = vec![
                    p.metrics.method.clone(),
                    p.metrics.trial.to_string(),
                    format!("{}", row[0] as usize),
                ];
                rec.extend(row[1..].iter().map(|v| num(*v)));
                csv.write_record(&rec)?;
            }
        }
        csv.flush()?;
        Ok(())
    })
}

fn write_summary(path: &Path, summary: &[SummaryRow]) -> Result<()> {
    write_atomic(path, |w| {
        let mut csv = csv::Writer::from_writer(w);
        csv.write_record(SUMMARY_HEADER)?;
        for r in summary {
            let mut rec = vec![r.method.clone(), r.trials.to_string()];
            for (m, s) in [
                r.rmse,
                r.wrmse,
                r.distance,
                r.relative_vibration,
                r.mean_vibration,
            ] {
                rec.push(num(m));
                rec.push(num(s));
            }
            csv.write_record(&rec)?;
        }
        csv.flush()?;
        Ok(())
    })
}
