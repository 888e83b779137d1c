//! `uibo run`: every (method, trial) of an experiment, in parallel, streamed to disk.
//!
//! A results folder is a [`RunFolder`]. Each finished run leaves a part file
//! `DIR/.parts/<method>/trial-<k>.json` (and, with MCAP output, `DIR/mcap/<method>/trial-<k>.mcap`
//! before it), each written atomically. When all are done the parts are combined in
//! (method, trial) order into `iterations.csv` and `summary.csv` and removed. `--resume` reuses
//! the parts an interrupted run left, so it ends with exactly the files an uninterrupted run
//! writes; outputs never depend on `--jobs`.
//!
//! A sharded run (`--shard K/N`) runs the trials of one [`Shard`], keeps its parts and records
//! the shard in `DIR/shard.toml`; [`merge`] combines the folders of all N shards into the
//! files of an unsharded run, byte for byte.

use std::fs;
use std::io::{Seek, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::Mutex;
use std::time::Instant;

use crate::error::{Context as _, Error, Result, ResultExt as _, csv_error};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use uibo_sim::experiment::{Job, Summariser, SummaryRow, TrialMetrics, jobs};
use uibo_sim::{Experiment, TrialResult};

use crate::atomic::{link_or_copy, write_atomic, write_atomic_io, write_text};
use crate::config;
use crate::live::LiveStream;
use crate::mcap_out::{RunMeta, TrialMcap};
use crate::results::{Format, SUMMARY_HEADER, iterations_header, num};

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

/// The `K`-th of `N` disjoint, contiguous slices of an experiment's trials (`--shard K/N`,
/// `1 ≤ K ≤ N`): trials `⌊(K−1)T/N⌋ .. ⌊KT/N⌋` of `T`. The N slices cover every trial once.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Shard {
    /// K, counted from 1 (a Slurm array `--array=1-N` passes `$SLURM_ARRAY_TASK_ID`).
    pub index: usize,
    /// N.
    pub count: usize,
}

impl Shard {
    /// Shard `index` of `count`; errors unless `1 ≤ index ≤ count`.
    pub fn new(index: usize, count: usize) -> std::result::Result<Self, String> {
        if index == 0 || count == 0 || index > count {
            return Err(format!("shard {index}/{count} is not K/N with 1 ≤ K ≤ N"));
        }
        Ok(Shard { index, count })
    }

    /// The trials of this shard out of `total`.
    pub fn trials(&self, total: usize) -> Range<usize> {
        let cut = |k: usize| ((k as u128 * total as u128) / self.count as u128) as usize;
        cut(self.index - 1)..cut(self.index)
    }
}

impl FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let bad = || format!("shard must be K/N with 1 ≤ K ≤ N, got {s:?}");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = k.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        Shard::new(index, count).map_err(|_| bad())
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The contents of `shard.toml`, which marks a folder as one shard of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ShardFile {
    shard: Shard,
}

fn part_path(dir: &Path, method: &str, trial: usize) -> PathBuf {
    dir.join(".parts")
        .join(method)
        .join(format!("trial-{trial}.json"))
}

/// Where the MCAP file of (method, trial) lives in a results folder.
pub fn mcap_path(dir: &Path, method: &str, trial: usize) -> PathBuf {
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

/// Runs one job. With `mcap = Some(path)` (ignored for hidden jobs) the trial is also written
/// to that MCAP file, atomically: it appears complete or not at all.
pub fn execute(
    experiment: &Experiment,
    config_toml: &str,
    job: &Job,
    mcap: Option<&Path>,
) -> Result<TrialPart> {
    execute_streamed(experiment, config_toml, job, mcap, None)
}

/// As [`execute`], also streaming the trial to the live view of `stream` when given (the MCAP
/// file, if any, is the one [`execute`] writes; without one the messages only go live).
pub fn execute_streamed(
    experiment: &Experiment,
    config_toml: &str,
    job: &Job,
    mcap: Option<&Path>,
    stream: Option<LiveStream>,
) -> Result<TrialPart> {
    match (mcap.filter(|_| !job.hidden), stream) {
        (Some(path), stream) => {
            let file = crate::atomic::AtomicFile::create(path)?;
            let label = path.display().to_string();
            let (part, file) =
                execute_inner(experiment, config_toml, job, Some((file, label)), stream)?;
            if let Some(file) = file {
                file.commit()?;
            }
            Ok(part)
        }
        (None, Some(stream)) => {
            let sink = (
                std::io::Cursor::new(Vec::new()),
                "the live view".to_string(),
            );
            Ok(execute_inner(experiment, config_toml, job, Some(sink), Some(stream))?.0)
        }
        (None, None) => Ok(execute_inner::<std::io::Cursor<Vec<u8>>>(
            experiment,
            config_toml,
            job,
            None,
            None,
        )?
        .0),
    }
}

/// Runs one job, writing its MCAP file (for a visible job) into the sink of `sink = (sink,
/// label)` (the label names it in errors), which is handed back finished: a file, or an
/// in-memory buffer whose bytes are exactly those [`execute`] writes.
pub fn execute_into<W: Write + Seek + Send + 'static>(
    experiment: &Experiment,
    config_toml: &str,
    job: &Job,
    sink: Option<(W, String)>,
) -> Result<(TrialPart, Option<W>)> {
    execute_inner(experiment, config_toml, job, sink, None)
}

fn execute_inner<W: Write + Seek + Send + 'static>(
    experiment: &Experiment,
    config_toml: &str,
    job: &Job,
    sink: Option<(W, String)>,
    stream: Option<LiveStream>,
) -> Result<(TrialPart, Option<W>)> {
    let config = experiment.config();
    let name = job.spec.name();
    let domain = experiment.domain();
    let context = || format!("{name} trial {}", job.trial);
    let terrain = uibo_sim::trial::terrain(experiment, job.trial).with_context(context)?;
    let start = uibo_sim::trial::start(experiment, job.trial).with_context(context)?;
    let (result, sink) = match sink.filter(|_| !job.hidden) {
        Some((sink, label)) => {
            let meta = RunMeta {
                version: env!("CARGO_PKG_VERSION"),
                method: &name,
                trial: job.trial,
                seed: config.seed,
                config_toml,
            };
            let mut writer = TrialMcap::start_streamed(
                sink,
                label,
                &meta,
                &terrain,
                domain,
                &config.mcap,
                config.iterations,
                stream,
            )?;
            // The writer's error is kept whole here; the simulation only learns that its
            // observer failed.
            let mut failure: Option<Error> = None;
            let outcome = uibo_sim::run_trial_observed(
                experiment,
                job.spec,
                job.trial,
                &terrain,
                &start,
                &mut |view| {
                    writer.iteration(view).map_err(|e| {
                        let message = e.chain();
                        failure = Some(e);
                        message.into()
                    })
                },
            );
            let result = match (outcome, failure) {
                (Ok(result), _) => result,
                (Err(_), Some(e)) => return Err(e.context(context())),
                (Err(e), None) => return Err(e).with_context(context),
            };
            (result, Some(writer.finish_into()?))
        }
        None => (
            uibo_sim::trial::run_trial_on(experiment, job.spec, job.trial, &terrain, &start)
                .with_context(context)?,
            None,
        ),
    };
    Ok((TrialPart::from_result(&result), sink))
}

/// A results folder being filled: the resolved configuration, the jobs it holds, and where
/// their parts and MCAP files go.
#[derive(Debug)]
pub struct RunFolder {
    dir: PathBuf,
    experiment: Experiment,
    config_toml: String,
    jobs: Vec<Job>,
    csv: bool,
    mcap: bool,
    shard: Option<Shard>,
}

impl RunFolder {
    /// Prepares `dir` for a run of `experiment` (creating it, writing `config.toml`, and
    /// `shard.toml` for a shard). Without `resume` earlier parts are discarded; with it the
    /// folder must hold the same configuration (and shard).
    pub fn prepare(
        dir: &Path,
        experiment: Experiment,
        formats: &[Format],
        resume: bool,
        shard: Option<Shard>,
    ) -> Result<Self> {
        let config_toml = config::to_toml(experiment.config())?;
        if dir.exists() && !dir.is_dir() {
            return Err(Error::invalid(format!(
                "output {} exists and is not a directory",
                dir.display()
            )));
        }
        fs::create_dir_all(dir).io_context("creating output folder", dir)?;
        let config_path = dir.join("config.toml");
        let shard_path = dir.join("shard.toml");
        if resume {
            if let Ok(previous) = fs::read_to_string(&config_path)
                && previous != config_toml
            {
                return Err(Error::invalid(format!(
                    "--resume: {} holds a different configuration; run without --resume or pick another --out",
                    config_path.display()
                )));
            }
            let previous = fs::read_to_string(&shard_path)
                .ok()
                .map(|t| read_shard_file(&t, &shard_path))
                .transpose()?;
            if config_path.exists() && previous != shard {
                let name = |s: Option<Shard>| {
                    s.map_or("an unsharded run".into(), |s| format!("shard {s}"))
                };
                return Err(Error::invalid(format!(
                    "--resume: {} holds {}, not {}",
                    dir.display(),
                    name(previous),
                    name(shard)
                )));
            }
        } else {
            let _ = fs::remove_dir_all(dir.join(".parts"));
        }
        remove_temporaries(dir);
        let trials = match shard {
            Some(s) => s.trials(experiment.config().trials),
            None => 0..experiment.config().trials,
        };
        let jobs = jobs(&experiment, trials);
        let mcap = formats.contains(&Format::Mcap);
        for job in &jobs {
            let name = job.spec.name();
            fs::create_dir_all(dir.join(".parts").join(&name))
                .io_context("creating", &dir.join(".parts"))?;
            if mcap && !job.hidden {
                fs::create_dir_all(dir.join("mcap").join(&name))
                    .io_context("creating", &dir.join("mcap"))?;
            }
        }
        write_text(&config_path, &config_toml)?;
        match shard {
            Some(s) => {
                let text = toml::to_string(&ShardFile { shard: s })
                    .map_err(|e| Error::invalid(format!("cannot serialise shard {s}: {e}")))?;
                write_text(&shard_path, &text)?;
            }
            None => {
                if shard_path.exists() {
                    fs::remove_file(&shard_path).io_context("removing", &shard_path)?;
                }
            }
        }
        Ok(RunFolder {
            dir: dir.to_path_buf(),
            experiment,
            config_toml,
            jobs,
            csv: formats.contains(&Format::Csv),
            mcap,
            shard,
        })
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The resolved, checked configuration.
    pub fn experiment(&self) -> &Experiment {
        &self.experiment
    }

    /// The resolved configuration as written to `config.toml`.
    pub fn config_toml(&self) -> &str {
        &self.config_toml
    }

    /// Every job of the folder, in output order.
    pub fn jobs(&self) -> &[Job] {
        &self.jobs
    }

    /// Whether MCAP files are written.
    pub fn writes_mcap(&self) -> bool {
        self.mcap
    }

    /// Whether `job` is complete: its part is stored (and its MCAP file, when written).
    pub fn is_done(&self, job: &Job) -> bool {
        let name = job.spec.name();
        load_part(&part_path(&self.dir, &name, job.trial)).is_some()
            && (job.hidden || !self.mcap || mcap_path(&self.dir, &name, job.trial).is_file())
    }

    /// The MCAP file `job` writes to, if any.
    pub fn mcap_file(&self, job: &Job) -> Option<PathBuf> {
        (self.mcap && !job.hidden).then(|| mcap_path(&self.dir, &job.spec.name(), job.trial))
    }

    /// Runs `job` (writing its MCAP file) and stores its part.
    pub fn run_job(&self, job: &Job) -> Result<()> {
        self.run_job_streamed(job, None)
    }

    /// As [`run_job`](Self::run_job), also streaming the trial to `stream` when given.
    pub fn run_job_streamed(&self, job: &Job, stream: Option<LiveStream>) -> Result<()> {
        let mcap = self.mcap_file(job);
        let part = execute_streamed(
            &self.experiment,
            &self.config_toml,
            job,
            mcap.as_deref(),
            stream,
        )?;
        self.store(job, &part, None)
    }

    /// Stores a job's result computed elsewhere: its MCAP bytes first (when given), then its
    /// part, each atomically.
    pub fn store(&self, job: &Job, part: &TrialPart, mcap: Option<&[u8]>) -> Result<()> {
        let name = job.spec.name();
        if part.metrics.method != name || part.metrics.trial != job.trial {
            return Err(Error::invalid(format!(
                "a part of {} trial {} was given for {name} trial {}",
                part.metrics.method, part.metrics.trial, job.trial
            )));
        }
        if let (Some(bytes), Some(path)) = (mcap, self.mcap_file(job)) {
            write_atomic_io(&path, |w| w.write_all(bytes))?;
        }
        write_text(
            &part_path(&self.dir, &name, job.trial),
            &serde_json::to_string(part).map_err(|e| {
                Error::invalid(format!(
                    "cannot serialise the part of {name} trial {}: {e}",
                    job.trial
                ))
            })?,
        )
    }

    /// Combines the stored parts. For an unsharded run: writes `iterations.csv` and
    /// `summary.csv` (with CSV output), removes the parts and returns the summary. A shard
    /// keeps its parts for [`merge`] and returns the summary of its own trials.
    pub fn finish(&self) -> Result<Vec<SummaryRow>> {
        let load = |job: &Job| read_part(&part_path(&self.dir, &job.spec.name(), job.trial));
        let summary = write_results(
            &self.dir,
            &self.experiment,
            &self.jobs,
            &load,
            self.csv && self.shard.is_none(),
        )?;
        if self.shard.is_none() {
            fs::remove_dir_all(self.dir.join(".parts"))
                .io_context("removing", &self.dir.join(".parts"))?;
        }
        Ok(summary)
    }
}

fn read_part(path: &Path) -> Result<TrialPart> {
    let text = fs::read_to_string(path).io_context("reading", path)?;
    serde_json::from_str(&text)
        .map_err(|e| Error::malformed(path, Some(e.line() as u64), format!("not a part: {e}")))
}

fn read_shard_file(text: &str, path: &Path) -> Result<Shard> {
    let file: ShardFile =
        toml::from_str(text).map_err(|e| Error::malformed(path, None, e.to_string()))?;
    Shard::new(file.shard.index, file.shard.count).map_err(|e| Error::malformed(path, None, e))
}

/// The summary of the jobs' parts, each read by `load` in job order; with `csv`, also
/// `iterations.csv` (streamed: one part in memory at a time) and `summary.csv` in `dir`.
fn write_results(
    dir: &Path,
    experiment: &Experiment,
    jobs: &[Job],
    load: &dyn Fn(&Job) -> Result<TrialPart>,
    csv: bool,
) -> Result<Vec<SummaryRow>> {
    let mut summariser = Summariser::new(experiment);
    let iterations = dir.join("iterations.csv");
    let mut consume = |mut rows: Option<&mut csv::Writer<&mut dyn Write>>| -> Result<()> {
        for job in jobs {
            let part = load(job)?;
            if !job.hidden
                && let Some(writer) = rows.as_deref_mut()
            {
                write_rows(writer, &part).map_err(|e| csv_error("writing", &iterations, e))?;
            }
            summariser.add(job, part.metrics);
        }
        Ok(())
    };
    if csv {
        let dim = experiment.domain().dim();
        write_atomic(&iterations, |w| {
            let mut writer = csv::Writer::from_writer(w);
            writer
                .write_record(iterations_header(dim))
                .map_err(|e| csv_error("writing", &iterations, e))?;
            consume(Some(&mut writer))?;
            writer.flush().io_context("writing", &iterations)
        })?;
    } else {
        consume(None)?;
    }
    let summary = summariser.finish().rows;
    if csv {
        write_summary(&dir.join("summary.csv"), &summary)?;
    }
    Ok(summary)
}

/// How to run a resolved configuration into a results folder.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    /// The results folder.
    pub out: PathBuf,
    /// What to write besides `config.toml`.
    pub formats: Vec<Format>,
    /// Reuse the parts an interrupted run of the same configuration (and shard) left.
    pub resume: bool,
    /// Run only this slice of the trials.
    pub shard: Option<Shard>,
    /// Parallel jobs; `None` is one per core. Outputs are identical for any value.
    pub jobs: Option<usize>,
}

/// What [`run`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct RunReport {
    /// The summary, one row per configured method.
    pub summary: Vec<SummaryRow>,
    /// Every (method, trial) run of the folder, hidden reference runs included.
    pub runs: usize,
    /// The threads the runs were spread over.
    pub threads: usize,
    /// Wall time in seconds.
    pub seconds: f64,
}

/// Runs every job of `experiment` into `options.out` in parallel and combines the results (see the
/// [module docs](self)). `progress(done, total)` is called once before the first job (with the
/// jobs a resumed folder already holds) and after each finished job, from any thread.
pub fn run(
    experiment: Experiment,
    options: &RunOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<RunReport> {
    run_with(experiment, options, None, progress)
}

/// The (method, trial) of a run that is streamed to a live view, and its stream.
#[derive(Debug)]
pub struct LiveRun {
    method: String,
    trial: usize,
    stream: Mutex<Option<LiveStream>>,
}

impl LiveRun {
    /// Streams `method`'s trial `trial` to `stream`.
    pub fn new(method: impl Into<String>, trial: usize, stream: LiveStream) -> Self {
        LiveRun {
            method: method.into(),
            trial,
            stream: Mutex::new(Some(stream)),
        }
    }
}

/// As [`run`], streaming the (method, trial) of `live` to its live view: that job runs first
/// (it is paced if the stream asks; the others never are) and writes the files it writes
/// without a live view. A resumed run whose streamed job is already done streams nothing.
///
/// Errors before any work if `live` names a method the configuration does not run or a trial
/// outside its trials (or its shard).
pub fn run_with(
    experiment: Experiment,
    options: &RunOptions,
    live: Option<&LiveRun>,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<RunReport> {
    let started = Instant::now();
    let folder = RunFolder::prepare(
        &options.out,
        experiment,
        &options.formats,
        options.resume,
        options.shard,
    )?;
    let mut todo: Vec<&Job> = folder
        .jobs()
        .iter()
        .filter(|job| !(options.resume && folder.is_done(job)))
        .collect();
    let is_live = |job: &Job| {
        live.is_some_and(|l| !job.hidden && job.trial == l.trial && job.spec.name() == l.method)
    };
    if let Some(l) = live {
        if !folder.jobs().iter().any(&is_live) {
            let methods: Vec<String> = folder
                .jobs()
                .iter()
                .filter(|j| !j.hidden)
                .map(|j| j.spec.name())
                .collect::<std::collections::BTreeSet<_>>()
                .into_iter()
                .collect();
            let trials: Vec<usize> = folder.jobs().iter().map(|j| j.trial).collect();
            let (low, high) = (
                trials.iter().min().copied().unwrap_or(0),
                trials.iter().max().copied().unwrap_or(0),
            );
            return Err(Error::option(
                "--live-trial",
                format!(
                    "no run of {} trial {} to stream: this run has the methods {} and trials {low} to {high}",
                    l.method,
                    l.trial,
                    methods.join(", ")
                ),
            ));
        }
        // The streamed job first, so the viewer sees it from the start.
        todo.sort_by_key(|job| !is_live(job));
    }
    let total = folder.jobs().len();
    let done = std::sync::atomic::AtomicUsize::new(total - todo.len());
    progress(total - todo.len(), total);
    let threads = options.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if threads == 0 {
        return Err(Error::option("--jobs", "--jobs must be ≥ 1"));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::invalid(format!("cannot start {threads} threads: {e}")))?;
    let first_error: Mutex<Option<Error>> = Mutex::new(None);
    pool.install(|| {
        todo.par_iter().for_each(|job| {
            if first_error.lock().map(|e| e.is_some()).unwrap_or(true) {
                return;
            }
            let stream = live
                .filter(|_| is_live(job))
                .and_then(|l| l.stream.lock().ok().and_then(|mut s| s.take()));
            let result = folder.run_job_streamed(job, stream);
            progress(
                done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1,
                total,
            );
            if let Err(e) = result
                && let Ok(mut slot) = first_error.lock()
                && slot.is_none()
            {
                *slot = Some(e);
            }
        })
    });
    if let Some(e) = first_error.into_inner().ok().flatten() {
        return Err(e);
    }
    let summary = folder.finish()?;
    Ok(RunReport {
        summary,
        runs: total,
        threads,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// What [`merge`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct MergeReport {
    /// The summary of the whole run.
    pub summary: Vec<SummaryRow>,
    /// How many shards were combined.
    pub shards: usize,
    /// Every (method, trial) run, hidden reference runs included.
    pub runs: usize,
    /// MCAP files linked (or copied) into the output.
    pub mcap_files: usize,
}

/// `uibo merge`: combines the folders `dirs` of the N shards of one run into `out`, which then
/// holds exactly the files an unsharded run writes (`config.toml`, `iterations.csv`,
/// `summary.csv` and the MCAP files the shards wrote). The shard folders are left as they are.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<MergeReport> {
    if dirs.is_empty() {
        return Err(Error::invalid("merge needs at least one shard folder"));
    }
    let out_canonical = fs::canonicalize(out).ok();
    let mut config_toml: Option<(String, &Path)> = None;
    let mut shards: Vec<(Shard, &Path)> = Vec::new();
    for dir in dirs {
        if !dir.is_dir() {
            return Err(Error::invalid(format!("{} is not a folder", dir.display())));
        }
        if out_canonical.is_some() && fs::canonicalize(dir).ok() == out_canonical {
            return Err(Error::invalid(format!(
                "--out {} is one of the shard folders; pick a new folder",
                out.display()
            )));
        }
        let config_path = dir.join("config.toml");
        let text = fs::read_to_string(&config_path).io_context("reading", &config_path)?;
        match &config_toml {
            None => config_toml = Some((text, dir)),
            Some((first, first_dir)) if *first != text => {
                return Err(Error::invalid(format!(
                    "{} and {} hold different configurations: shards of one run share config.toml",
                    first_dir.display(),
                    config_path.display()
                )));
            }
            Some(_) => {}
        }
        let shard_path = dir.join("shard.toml");
        let text = fs::read_to_string(&shard_path).io_context(
            &format!("reading (is {} a shard folder?)", dir.display()),
            &shard_path,
        )?;
        shards.push((read_shard_file(&text, &shard_path)?, dir));
    }
    let Some((config_toml, first_dir)) = config_toml else {
        return Err(Error::invalid("merge needs at least one shard folder"));
    };
    let config_origin = first_dir.join("config.toml").display().to_string();
    let experiment = config::check(
        config::parse(&config_toml, &config_origin)?,
        &format!("{config_origin}: invalid configuration"),
    )?;
    let trials = experiment.config().trials;
    let count = shards[0].0.count;
    let mut owner: Vec<Option<&Path>> = vec![None; count];
    for (s, dir) in &shards {
        if s.count != count {
            return Err(Error::invalid(format!(
                "{} is shard {s} but {} is shard {}: all shards must share N",
                dir.display(),
                shards[0].1.display(),
                shards[0].0
            )));
        }
        if let Some(other) = owner[s.index - 1] {
            return Err(Error::invalid(format!(
                "shard {s} is given twice: {} and {}",
                other.display(),
                dir.display()
            )));
        }
        owner[s.index - 1] = Some(dir);
    }
    let missing: Vec<String> = (1..=count)
        .filter(|k| owner[k - 1].is_none())
        .map(|k| format!("{k}/{count}"))
        .collect();
    if !missing.is_empty() {
        return Err(Error::invalid(format!(
            "missing shard folders for shard {}",
            missing.join(", ")
        )));
    }
    let shard_of = |trial: usize| -> Option<&Path> {
        (1..=count).find_map(|k| {
            Shard { index: k, count }
                .trials(trials)
                .contains(&trial)
                .then(|| owner[k - 1])
                .flatten()
        })
    };
    let all_jobs = jobs(&experiment, 0..trials);
    // Every part must exist before anything is written; they are read (one at a time) while
    // iterations.csv is written.
    let mut mcaps: Vec<(PathBuf, PathBuf)> = Vec::new();
    for job in &all_jobs {
        let name = job.spec.name();
        let dir = shard_of(job.trial)
            .ok_or_else(|| Error::invalid(format!("trial {} belongs to no shard", job.trial)))?;
        let path = part_path(dir, &name, job.trial);
        if !path.is_file() {
            return Err(Error::invalid(format!(
                "{} lacks {name} trial {} ({}): did that shard finish?",
                dir.display(),
                job.trial,
                path.display()
            )));
        }
        let mcap = mcap_path(dir, &name, job.trial);
        if !job.hidden && mcap.is_file() {
            mcaps.push((mcap, mcap_path(out, &name, job.trial)));
        }
    }
    let load = |job: &Job| -> Result<TrialPart> {
        let dir = shard_of(job.trial)
            .ok_or_else(|| Error::invalid(format!("trial {} belongs to no shard", job.trial)))?;
        read_part(&part_path(dir, &job.spec.name(), job.trial))
    };
    if out.exists() && !out.is_dir() {
        return Err(Error::invalid(format!(
            "output {} exists and is not a directory",
            out.display()
        )));
    }
    fs::create_dir_all(out).io_context("creating output folder", out)?;
    for (from, to) in &mcaps {
        if let Some(parent) = to.parent() {
            fs::create_dir_all(parent).io_context("creating", parent)?;
        }
        link_or_copy(from, to)?;
    }
    write_text(&out.join("config.toml"), &config_toml)?;
    let summary = write_results(out, &experiment, &all_jobs, &load, true)?;
    Ok(MergeReport {
        summary,
        shards: count,
        runs: all_jobs.len(),
        mcap_files: mcaps.len(),
    })
}

fn write_rows(writer: &mut csv::Writer<&mut dyn Write>, part: &TrialPart) -> csv::Result<()> {
    for row in &part.rows {
        let mut rec = vec![
            part.metrics.method.clone(),
            part.metrics.trial.to_string(),
            format!("{}", row.first().copied().unwrap_or(f64::NAN) as usize),
        ];
        rec.extend(row.iter().skip(1).map(|v| num(*v)));
        writer.write_record(&rec)?;
    }
    Ok(())
}

fn write_summary(path: &Path, summary: &[SummaryRow]) -> Result<()> {
    write_atomic(path, |w| {
        let mut csv = csv::Writer::from_writer(w);
        let bad = |e| csv_error("writing", path, e);
        csv.write_record(SUMMARY_HEADER).map_err(bad)?;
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
            csv.write_record(&rec).map_err(bad)?;
        }
        csv.flush().io_context("writing", path)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_reject_bad_specs() {
        assert_eq!("2/5".parse::<Shard>(), Ok(Shard { index: 2, count: 5 }));
        for bad in ["0/3", "4/3", "1/0", "3", "a/b", "1/2/3", ""] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn the_shards_of_a_run_cover_every_trial_exactly_once() {
        for total in [0usize, 1, 2, 7, 30, 31] {
            for count in 1..=9 {
                let mut seen = vec![0; total];
                for index in 1..=count {
                    let range = Shard { index, count }.trials(total);
                    assert!(range.len() <= total.div_ceil(count));
                    for t in range {
                        seen[t] += 1;
                    }
                }
                assert!(
                    seen.iter().all(|&c| c == 1),
                    "{total} trials, {count} shards"
                );
            }
        }
    }
}
