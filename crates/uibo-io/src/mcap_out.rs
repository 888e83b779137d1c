//! One MCAP file per (method, trial), ready for Foxglove (docs/outputs.md, "MCAP with Foxglove
//! schemas").
//!
//! Messages are JSON with `jsonschema` schemas named as Foxglove's (`foxglove.Grid`, …) so the 3D
//! panel renders them; the schema text is ours, with Foxglove's field names, enums as integers
//! and binary fields as standard base64 (`"contentEncoding": "base64"`). Chunks are compressed
//! with zstd, inline (no compression threads: trials are written in parallel). Everything is in
//! frame `world`, with `z = 0` for the ground.
//!
//! | topic | schema | content |
//! |---|---|---|
//! | `/terrain/true` | `foxglove.Grid` | the true vibration `f` at the cell centres (once, at t = 0), FLOAT32 field `vibration` |
//! | `/gp/posterior` | `foxglove.Grid` | FLOAT32 fields `mean`, `std` (latent posterior at the cell centres) and `acquisition` (what the next target maximises) |
//! | `/robot/true`, `/robot/estimate` | `foxglove.PoseInFrame` | the true pose and the localisation estimate on arrival, heading along the last move |
//! | `/robot/uncertainty` | `foxglove.SceneUpdate` | a flat sphere (ellipse) of radius 2σ along the eigenvectors of the estimate's 2×2 covariance |
//! | `/robot/path_true`, `/robot/path_estimate` | `foxglove.PosesInFrame` | the arrival poses so far, the start first |
//! | `/observations` | `foxglove.PointCloud` | every observation so far at its true location: FLOAT32 `x`, `y`, `z` (0) and `vibration` (the observed value) |
//! | `/planner/target` | `foxglove.SceneUpdate` | the chosen target as a sphere with a text label |
//! | `/metrics` | `uibo.Metrics` (JSON) | per-iteration numbers for the Plot panel |
//!
//! Log time is the simulated time of the event in nanoseconds: the iteration's arrival time
//! ([`uibo_sim::IterationRecord::time`]), or one second per iteration when the robot model gives
//! no time (time 0 after the start). The run is described by the metadata record `uibo.run`
//! (`version`, `method`, `trial`, `seed`) and the attachment `config.toml`.

use std::io::{Seek, Write};
use std::path::Path;

use crate::error::{Error, Result, ResultExt as _};
use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, Compression, WriteOptions, Writer};
use nalgebra::DMatrix;
use serde_json::{Value, json};
use uibo_core::planner::MapCache;
use uibo_sim::config::{McapConfig, PosteriorField};
use uibo_sim::{Domain, IterationView, Terrain};

use crate::atomic::AtomicFile;

/// The frame of every message.
pub(crate) const FRAME: &str = "world";

pub(crate) const GRID: &str = "foxglove.Grid";
const POSE: &str = "foxglove.PoseInFrame";
pub(crate) const POSES: &str = "foxglove.PosesInFrame";
const SCENE: &str = "foxglove.SceneUpdate";
pub(crate) const CLOUD: &str = "foxglove.PointCloud";
const METRICS: &str = "uibo.Metrics";

/// Topic and schema name of every channel, in channel-id order.
const CHANNELS: [(&str, &str); 10] = [
    ("/terrain/true", GRID),
    ("/gp/posterior", GRID),
    ("/robot/true", POSE),
    ("/robot/estimate", POSE),
    ("/robot/uncertainty", SCENE),
    ("/robot/path_true", POSES),
    ("/robot/path_estimate", POSES),
    ("/observations", CLOUD),
    ("/planner/target", SCENE),
    ("/metrics", METRICS),
];
const TERRAIN_TRUE: usize = 0;
const GP_POSTERIOR: usize = 1;
const ROBOT_TRUE: usize = 2;
const ROBOT_ESTIMATE: usize = 3;
const ROBOT_UNCERTAINTY: usize = 4;
const PATH_TRUE: usize = 5;
const PATH_ESTIMATE: usize = 6;
const OBSERVATIONS: usize = 7;
const PLANNER_TARGET: usize = 8;
const METRICS_CHANNEL: usize = 9;

/// foxglove.NumericType FLOAT32.
pub(crate) const FLOAT32: u8 = 7;

/// What the metadata record `uibo.run` and the attachment `config.toml` say about a run.
#[derive(Debug, Clone, Copy)]
pub struct RunMeta<'a> {
    /// The uibo version that wrote the file.
    pub version: &'a str,
    /// The method's name, e.g. `uibo-ducb`.
    pub method: &'a str,
    /// The trial index.
    pub trial: usize,
    /// The experiment's master seed.
    pub seed: u64,
    /// The fully resolved configuration (attached as `config.toml`).
    pub config_toml: &'a str,
}

/// The cell-centre grid the maps are drawn on: `n × n` cells over the domain, row `r` along y,
/// column `c` along x, cell `(r, c)` at row `r·n + c` of `points`.
#[derive(Debug, Clone)]
pub(crate) struct MapGrid {
    n: usize,
    corner: [f64; 2],
    cell: [f64; 2],
    pub(crate) points: DMatrix<f64>,
}

/// Most cells per side of a map grid in MCAP output.
pub const MAX_MAP_CELLS: usize = uibo_sim::config::MAX_MCAP_GRID;

impl MapGrid {
    pub(crate) fn new(domain: &Domain, n: usize) -> Result<Self> {
        if domain.dim() != 2 {
            return Err(Error::invalid(format!(
                "MCAP output draws 2-D maps, but the domain has {} dimensions",
                domain.dim()
            )));
        }
        if !((1..=MAX_MAP_CELLS).contains(&n)) {
            return Err(Error::invalid(format!(
                "the MCAP map needs 1 to {MAX_MAP_CELLS} cells per side, got {n}"
            )));
        }
        let (lower, upper) = (domain.lower(), domain.upper());
        let corner = [lower[0], lower[1]];
        let cell = [
            (upper[0] - lower[0]) / n as f64,
            (upper[1] - lower[1]) / n as f64,
        ];
        let points = DMatrix::from_fn(n * n, 2, |k, q| {
            let index = if q == 0 { k % n } else { k / n };
            corner[q] + (index as f64 + 0.5) * cell[q]
        });
        Ok(MapGrid {
            n,
            corner,
            cell,
            points,
        })
    }

    /// The smaller side of the domain, the scale of markers.
    fn scale(&self) -> f64 {
        (self.cell[0] * self.n as f64).min(self.cell[1] * self.n as f64)
    }

    /// A `foxglove.Grid` with one FLOAT32 field per `(name, values)`, values in `points` order.
    pub(crate) fn message(&self, stamp: u64, fields: &[(&str, &[f64])]) -> Result<Value> {
        let cells = self.n * self.n;
        for (name, values) in fields {
            if values.len() != cells {
                return Err(Error::invalid(format!(
                    "field {name} has {} values for {cells} cells",
                    values.len()
                )));
            }
        }
        let cell_stride = 4 * fields.len();
        let mut data = Vec::with_capacity(cells * cell_stride);
        for k in 0..cells {
            for (_, values) in fields {
                data.extend_from_slice(&(values[k] as f32).to_le_bytes());
            }
        }
        let packed: Vec<Value> = fields
            .iter()
            .enumerate()
            .map(|(i, (name, _))| json!({"name": name, "offset": 4 * i, "type": FLOAT32}))
            .collect();
        Ok(json!({
            "timestamp": timestamp(stamp),
            "frame_id": FRAME,
            "pose": pose(self.corner[0], self.corner[1], 0.0, 0.0),
            "column_count": self.n,
            "cell_size": {"x": self.cell[0], "y": self.cell[1]},
            "row_stride": self.n * cell_stride,
            "cell_stride": cell_stride,
            "fields": packed,
            "data": base64(&data),
        }))
    }
}

/// A pose on the ground: position and heading `yaw` about z.
#[derive(Debug, Clone, Copy)]
struct GroundPose {
    x: f64,
    y: f64,
    yaw: f64,
}

impl GroundPose {
    /// Arrival at `to`, heading along the move from `previous` (or kept when it did not move).
    fn after(previous: Option<GroundPose>, to: [f64; 2]) -> Self {
        let yaw = match previous {
            Some(p) if (to[0] - p.x).hypot(to[1] - p.y) > 1e-12 => (to[1] - p.y).atan2(to[0] - p.x),
            Some(p) => p.yaw,
            None => 0.0,
        };
        GroundPose {
            x: to[0],
            y: to[1],
            yaw,
        }
    }

    fn json(self) -> Value {
        pose(self.x, self.y, 0.0, self.yaw)
    }
}

fn poses_json(path: &[GroundPose]) -> Vec<Value> {
    path.iter().map(|p| p.json()).collect()
}

/// An MCAP file being written for one trial (see the [module docs](self)), into any
/// `Write + Seek` sink: an [`AtomicFile`] (what [`TrialMcap::create`] opens) or an in-memory
/// buffer.
pub struct TrialMcap<W: Write + Seek = AtomicFile> {
    /// What the sink is called in errors (the file's path).
    label: String,
    writer: Writer<W>,
    channel_ids: [u16; CHANNELS.len()],
    sequences: [u32; CHANNELS.len()],
    grid: MapGrid,
    /// What `/gp/posterior` holds and when, its fields in [`PosteriorField::ALL`]'s order.
    mcap: McapConfig,
    /// The final iteration (it always gets a `/gp/posterior` grid).
    last: usize,
    /// The posterior and acquisition at the cell centres, kept up to date incrementally.
    map: MapCache,
    path_true: Vec<GroundPose>,
    path_estimate: Vec<GroundPose>,
    last_time: u64,
}

impl<W: Write + Seek> std::fmt::Debug for TrialMcap<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TrialMcap")
            .field("sink", &self.label)
            .field("messages", &self.sequences.iter().sum::<u32>())
            .finish_non_exhaustive()
    }
}

impl TrialMcap<AtomicFile> {
    /// Opens `path` atomically (it appears when [`finish`](Self::finish) succeeds, complete,
    /// or not at all) and starts the file as [`TrialMcap::start`] does.
    pub fn create(
        path: &Path,
        meta: &RunMeta<'_>,
        terrain: &dyn Terrain,
        domain: &Domain,
        mcap: &McapConfig,
        last: usize,
    ) -> Result<Self> {
        let file = AtomicFile::create(path)?;
        Self::start(
            file,
            path.display().to_string(),
            meta,
            terrain,
            domain,
            mcap,
            last,
        )
    }

    /// Finishes the file (see [`finish_into`](Self::finish_into)), then flushes, fsyncs and
    /// renames it into place.
    pub fn finish(self) -> Result<()> {
        let label = self.label.clone();
        self.finish_into()?
            .commit()
            .map_err(|e| e.context(format!("cannot finish {label}")))
    }
}

impl<W: Write + Seek> TrialMcap<W> {
    /// Starts an MCAP stream in `sink` (named `label` in errors, e.g. the file it becomes) and
    /// writes metadata record `uibo.run` (version, method, trial, seed), attachment
    /// `config.toml`, and `/terrain/true` (foxglove.Grid, FLOAT32 field `vibration` at the
    /// centres of `mcap.grid × mcap.grid` cells over the domain) at t = 0. `/gp/posterior`
    /// holds the fields `mcap.posterior` at the iterations [`McapConfig::posterior_at`]
    /// chooses, `last` being the final iteration (`iterations` of the experiment).
    ///
    /// Errors if the domain or terrain is not 2-D, `mcap.grid` is not in `1..=4096`,
    /// `mcap.every` is 0, or the sink cannot be written.
    pub fn start(
        sink: W,
        label: String,
        meta: &RunMeta<'_>,
        terrain: &dyn Terrain,
        domain: &Domain,
        mcap: &McapConfig,
        last: usize,
    ) -> Result<Self> {
        let grid = MapGrid::new(domain, mcap.grid)?;
        let map = MapCache::new(&grid.points).context("the MCAP map's cell centres")?;
        if mcap.every == 0 {
            return Err(Error::invalid("mcap.every must be at least 1"));
        }
        if terrain.dim() != 2 {
            return Err(Error::invalid(format!(
                "MCAP output draws 2-D maps, but the terrain has {} dimensions",
                terrain.dim()
            )));
        }
        let options = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .compression_threads(0)
            .profile("")
            .library(format!("uibo {}", meta.version));
        let mcap_error = |source| Error::Mcap {
            context: format!("cannot start MCAP file {label}"),
            source,
        };
        let mut writer = options.create(sink).map_err(mcap_error)?;
        let mut channel_ids = [0u16; CHANNELS.len()];
        for (slot, (topic, schema)) in channel_ids.iter_mut().zip(CHANNELS) {
            let text = serde_json::to_vec(&schema_of(schema))
                .map_err(|e| Error::invalid(format!("cannot encode the schema {schema}: {e}")))?;
            let schema_id = writer
                .add_schema(schema, "jsonschema", &text)
                .map_err(mcap_error)?;
            *slot = writer
                .add_channel(schema_id, topic, "json", &Default::default())
                .map_err(mcap_error)?;
        }
        writer
            .write_metadata(&Metadata {
                name: "uibo.run".into(),
                metadata: [
                    ("version", meta.version.to_string()),
                    ("method", meta.method.to_string()),
                    ("trial", meta.trial.to_string()),
                    ("seed", meta.seed.to_string()),
                ]
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
            })
            .map_err(mcap_error)?;
        writer
            .attach(&Attachment {
                log_time: 0,
                create_time: 0,
                name: "config.toml".into(),
                media_type: "application/toml".into(),
                data: meta.config_toml.as_bytes().into(),
            })
            .map_err(mcap_error)?;
        let mut out = TrialMcap {
            label,
            writer,
            channel_ids,
            sequences: [0; CHANNELS.len()],
            grid,
            mcap: McapConfig {
                posterior: PosteriorField::ALL
                    .into_iter()
                    .filter(|f| mcap.posterior.contains(f))
                    .collect(),
                ..mcap.clone()
            },
            last,
            map,
            path_true: Vec::new(),
            path_estimate: Vec::new(),
            last_time: 0,
        };
        let truth: Vec<f64> = (0..out.grid.points.nrows())
            .map(|k| terrain.value(&[out.grid.points[(k, 0)], out.grid.points[(k, 1)]]))
            .collect();
        let message = out.grid.message(0, &[("vibration", &truth)])?;
        out.write(TERRAIN_TRUE, 0, &message)?;
        Ok(out)
    }

    /// Logs one finished iteration (call it from the observer of
    /// [`uibo_sim::run_trial_observed`]): the posterior grid, both poses, the uncertainty
    /// ellipse, both paths, the observations so far, the target and the metrics, all at the
    /// iteration's simulated time.
    ///
    /// Errors if a position is not 2-D or not finite, the posterior cannot be evaluated, or the
    /// file cannot be written.
    pub fn iteration(&mut self, view: &IterationView<'_>) -> Result<()> {
        let record = view.record;
        let stamp = self.log_time(record.iteration, record.time)?;
        let true_xy = xy(&record.true_in_world, "true position")?;
        let estimate_xy = xy(&record.estimate_in_world, "estimate")?;
        let target_xy = xy(&record.target_in_world, "target")?;
        let scale = self.grid.scale();

        if view.planner.posterior().is_some() && self.mcap.posterior_at(record.iteration, self.last)
        {
            let context = || format!("the posterior map of iteration {}", record.iteration);
            let wants = |f| self.mcap.posterior.contains(&f);
            let posterior = wants(PosteriorField::Mean) || wants(PosteriorField::Std);
            let acquisition = wants(PosteriorField::Acquisition);
            let mut values = view
                .planner
                .map_values(
                    &record.estimate_in_world,
                    &mut self.map,
                    posterior,
                    acquisition,
                )
                .with_context(context)?;
            let mut columns: Vec<(&str, Vec<f64>)> = Vec::with_capacity(3);
            for field in &self.mcap.posterior {
                let column = match field {
                    PosteriorField::Mean => std::mem::take(&mut values.mean),
                    PosteriorField::Std => {
                        values.variance.iter().map(|v| v.max(0.0).sqrt()).collect()
                    }
                    PosteriorField::Acquisition => std::mem::take(&mut values.acquisition),
                };
                columns.push((field.name(), column));
            }
            let fields: Vec<(&str, &[f64])> =
                columns.iter().map(|(n, v)| (*n, v.as_slice())).collect();
            let message = self.grid.message(stamp, &fields)?;
            self.write(GP_POSTERIOR, stamp, &message)?;
        }

        let true_pose = GroundPose::after(self.path_true.last().copied(), true_xy);
        let estimate_pose = GroundPose::after(self.path_estimate.last().copied(), estimate_xy);
        self.path_true.push(true_pose);
        self.path_estimate.push(estimate_pose);
        for (channel, pose) in [(ROBOT_TRUE, true_pose), (ROBOT_ESTIMATE, estimate_pose)] {
            let message = json!({
                "timestamp": timestamp(stamp),
                "frame_id": FRAME,
                "pose": pose.json(),
            });
            self.write(channel, stamp, &message)?;
        }

        let variance = record.estimate_variance;
        let uncertainty = if variance.is_finite() && variance >= 0.0 {
            let ellipse = Ellipse::two_sigma(&[[variance, 0.0], [0.0, variance]]);
            let sphere = json!({
                "pose": pose(estimate_xy[0], estimate_xy[1], 0.0, ellipse.yaw),
                "size": {"x": ellipse.diameters[0], "y": ellipse.diameters[1], "z": 0.01 * scale},
                "color": color(0.2, 0.5, 1.0, 0.35),
            });
            json!({
                "deletions": [],
                "entities": [entity("estimate_2sigma", stamp, vec![sphere], vec![])],
            })
        } else {
            // No covariance this iteration: remove the previous ellipse.
            json!({
                "deletions": [{"timestamp": timestamp(stamp), "type": 0, "id": "estimate_2sigma"}],
                "entities": [],
            })
        };
        self.write(ROBOT_UNCERTAINTY, stamp, &uncertainty)?;

        let paths = [
            (PATH_TRUE, poses_json(&self.path_true)),
            (PATH_ESTIMATE, poses_json(&self.path_estimate)),
        ];
        for (channel, poses) in paths {
            let message = json!({"timestamp": timestamp(stamp), "frame_id": FRAME, "poses": poses});
            self.write(channel, stamp, &message)?;
        }

        let mut data = Vec::with_capacity(16 * view.observations.len());
        for o in view.observations {
            let p = xy(&o.true_in_world, "observation position")?;
            for v in [p[0], p[1], 0.0, o.value] {
                data.extend_from_slice(&(v as f32).to_le_bytes());
            }
        }
        let fields: Vec<Value> = ["x", "y", "z", "vibration"]
            .iter()
            .enumerate()
            .map(|(i, name)| json!({"name": name, "offset": 4 * i, "type": FLOAT32}))
            .collect();
        let cloud = json!({
            "timestamp": timestamp(stamp),
            "frame_id": FRAME,
            "pose": pose(0.0, 0.0, 0.0, 0.0),
            "point_stride": 16,
            "fields": fields,
            "data": base64(&data),
        });
        self.write(OBSERVATIONS, stamp, &cloud)?;

        let label = if record.iteration == 0 {
            "start".to_string()
        } else {
            format!(
                "target {} ({:.3}, {:.3})",
                record.iteration, target_xy[0], target_xy[1]
            )
        };
        let marker = json!({
            "pose": pose(target_xy[0], target_xy[1], 0.0, 0.0),
            "size": {"x": 0.03 * scale, "y": 0.03 * scale, "z": 0.03 * scale},
            "color": color(1.0, 0.3, 0.1, 0.9),
        });
        let text = json!({
            "pose": pose(target_xy[0], target_xy[1], 0.04 * scale, 0.0),
            "billboard": true,
            "font_size": 14.0,
            "scale_invariant": true,
            "color": color(1.0, 1.0, 1.0, 1.0),
            "text": label,
        });
        let target = json!({
            "deletions": [],
            "entities": [entity("target", stamp, vec![marker], vec![text])],
        });
        self.write(PLANNER_TARGET, stamp, &target)?;

        let localisation_error = (true_xy[0] - estimate_xy[0]).hypot(true_xy[1] - estimate_xy[1]);
        let metrics = json!({
            "timestamp": timestamp(stamp),
            "iteration": record.iteration,
            "time": record.time,
            "distance": record.distance,
            "vibration": record.vibration,
            "observation": record.observation,
            "estimate_variance": record.estimate_variance,
            "localisation_error": localisation_error,
            "observations": view.observations.len(),
            "target_x": target_xy[0],
            "target_y": target_xy[1],
            "true_x": true_xy[0],
            "true_y": true_xy[1],
            "estimate_x": estimate_xy[0],
            "estimate_y": estimate_xy[1],
        });
        self.write(METRICS_CHANNEL, stamp, &metrics)?;
        Ok(())
    }

    /// Finishes the stream: calls the MCAP writer's `finish()` explicitly and checks its result
    /// (its drop would discard errors), and hands back the sink.
    pub fn finish_into(mut self) -> Result<W> {
        self.writer.finish().map_err(|source| Error::Mcap {
            context: format!("cannot finish MCAP file {}", self.label),
            source,
        })?;
        Ok(self.writer.into_inner())
    }

    /// The log time (ns) of an iteration: its simulated time, or one second per iteration when
    /// the model gives no time, never before the previous message.
    fn log_time(&mut self, iteration: usize, time: f64) -> Result<u64> {
        let seconds = if time.is_finite() && time > 0.0 {
            time
        } else {
            iteration as f64
        };
        if seconds >= 1.8e10 {
            return Err(Error::invalid(format!(
                "iteration {iteration}: simulated time {seconds} s does not fit in u64 nanoseconds"
            )));
        }
        let ns = ((seconds * 1e9).round() as u64).max(self.last_time);
        self.last_time = ns;
        Ok(ns)
    }

    fn write(&mut self, channel: usize, log_time: u64, message: &Value) -> Result<()> {
        let data = serde_json::to_vec(message).map_err(|e| {
            Error::invalid(format!(
                "cannot encode a {} message: {e}",
                CHANNELS[channel].0
            ))
        })?;
        let sequence = self.sequences[channel];
        self.sequences[channel] = sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(
                &MessageHeader {
                    channel_id: self.channel_ids[channel],
                    sequence,
                    log_time,
                    publish_time: log_time,
                },
                &data,
            )
            .map_err(|source| Error::Mcap {
                context: format!("cannot write {} to {}", CHANNELS[channel].0, self.label),
                source,
            })
    }
}

/// The first two coordinates of a finite position.
fn xy(v: &[f64], what: &str) -> Result<[f64; 2]> {
    if v.len() < 2 {
        return Err(Error::invalid(format!(
            "the {what} has {} coordinates, MCAP output needs 2",
            v.len()
        )));
    }
    if !(v[0].is_finite() && v[1].is_finite()) {
        return Err(Error::invalid(format!("the {what} {v:?} is not finite")));
    }
    Ok([v[0], v[1]])
}

/// The 2σ ellipse of a 2×2 covariance: diameters along its eigenvectors and the angle of the
/// first (major) one.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Ellipse {
    diameters: [f64; 2],
    yaw: f64,
}

impl Ellipse {
    /// For `Σ = [[a, b], [b, c]]` the eigenvalues are `λ± = (a + c)/2 ± sqrt(((a - c)/2)² + b²)`
    /// and the major axis is at `θ = atan2(2b, a - c) / 2`; the 2σ ellipse has semi-axes
    /// `2 sqrt(λ±)`, so diameters `4 sqrt(λ±)` (negative eigenvalues from rounding clamp to 0).
    fn two_sigma(cov: &[[f64; 2]; 2]) -> Self {
        let (a, b, c) = (cov[0][0], 0.5 * (cov[0][1] + cov[1][0]), cov[1][1]);
        let mid = 0.5 * (a + c);
        let radius = (0.5 * (a - c)).hypot(b);
        let major = (mid + radius).max(0.0);
        let minor = (mid - radius).max(0.0);
        Ellipse {
            diameters: [4.0 * major.sqrt(), 4.0 * minor.sqrt()],
            yaw: 0.5 * (2.0 * b).atan2(a - c),
        }
    }
}

pub(crate) fn timestamp(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// A pose at `(x, y, z)` rotated by `yaw` about z.
pub(crate) fn pose(x: f64, y: f64, z: f64, yaw: f64) -> Value {
    let half = 0.5 * yaw;
    json!({
        "position": {"x": x, "y": y, "z": z},
        "orientation": {"x": 0.0, "y": 0.0, "z": half.sin(), "w": half.cos()},
    })
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

/// A `foxglove.SceneEntity` with spheres and texts only (every primitive list is present, as
/// the schema requires).
fn entity(id: &str, stamp: u64, spheres: Vec<Value>, texts: Vec<Value>) -> Value {
    json!({
        "timestamp": timestamp(stamp),
        "frame_id": FRAME,
        "id": id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": false,
        "metadata": [],
        "arrows": [],
        "cubes": [],
        "spheres": spheres,
        "cylinders": [],
        "lines": [],
        "triangles": [],
        "texts": texts,
        "models": [],
    })
}

/// Standard base64 (RFC 4648, with padding).
pub(crate) fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for (i, shift) in [18, 12, 6, 0].into_iter().enumerate() {
            if i <= chunk.len() {
                out.push(char::from(ALPHABET[((n >> shift) & 63) as usize]));
            } else {
                out.push('=');
            }
        }
    }
    out
}

// ---- schemas: our own text, with Foxglove's names and fields ----

fn object(title: Option<&str>, description: &str, properties: Value) -> Value {
    let required: Vec<String> = properties
        .as_object()
        .map(|p| p.keys().cloned().collect())
        .unwrap_or_default();
    let mut schema = json!({
        "type": "object",
        "description": description,
        "properties": properties,
        "required": required,
    });
    if let (Some(t), Some(map)) = (title, schema.as_object_mut()) {
        map.insert("title".into(), json!(t));
    }
    schema
}

fn number(description: &str) -> Value {
    json!({"type": "number", "description": description})
}

fn integer(description: &str, minimum: Option<u64>) -> Value {
    match minimum {
        Some(m) => json!({"type": "integer", "minimum": m, "description": description}),
        None => json!({"type": "integer", "description": description}),
    }
}

fn string(description: &str) -> Value {
    json!({"type": "string", "description": description})
}

fn boolean(description: &str) -> Value {
    json!({"type": "boolean", "description": description})
}

fn bytes(description: &str) -> Value {
    json!({"type": "string", "contentEncoding": "base64", "description": description})
}

fn array(items: Value, description: &str) -> Value {
    json!({"type": "array", "items": items, "description": description})
}

fn time_schema(description: &str) -> Value {
    json!({
        "type": "object",
        "title": "time",
        "description": description,
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
    })
}

fn duration_schema(description: &str) -> Value {
    json!({
        "type": "object",
        "title": "duration",
        "description": description,
        "properties": {
            "sec": {"type": "integer"},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
    })
}

fn vector3_schema(description: &str) -> Value {
    object(
        Some("foxglove.Vector3"),
        description,
        json!({"x": number("x coordinate"), "y": number("y coordinate"), "z": number("z coordinate")}),
    )
}

fn point3_schema(description: &str) -> Value {
    object(
        Some("foxglove.Point3"),
        description,
        json!({"x": number("x coordinate"), "y": number("y coordinate"), "z": number("z coordinate")}),
    )
}

fn pose_schema(description: &str) -> Value {
    object(
        Some("foxglove.Pose"),
        description,
        json!({
            "position": vector3_schema("Point denoting position in 3D space"),
            "orientation": object(
                Some("foxglove.Quaternion"),
                "Quaternion denoting orientation in 3D space",
                json!({
                    "x": number("x value"),
                    "y": number("y value"),
                    "z": number("z value"),
                    "w": number("w value"),
                }),
            ),
        }),
    )
}

fn color_schema(description: &str) -> Value {
    object(
        Some("foxglove.Color"),
        description,
        json!({
            "r": number("Red value between 0 and 1"),
            "g": number("Green value between 0 and 1"),
            "b": number("Blue value between 0 and 1"),
            "a": number("Alpha value between 0 and 1"),
        }),
    )
}

fn enumeration(title: &str, description: &str, values: &[(&str, u8)]) -> Value {
    let one_of: Vec<Value> = values
        .iter()
        .map(|(name, code)| json!({"title": name, "const": code}))
        .collect();
    json!({"title": title, "description": description, "oneOf": one_of})
}

fn packed_field_schema() -> Value {
    object(
        Some("foxglove.PackedElementField"),
        "A field present within each element in a byte array of packed elements",
        json!({
            "name": string("Name of the field"),
            "offset": integer("Byte offset from start of data buffer", Some(0)),
            "type": enumeration(
                "foxglove.NumericType",
                "Type of data in the field; integers are little-endian",
                &[
                    ("UNKNOWN", 0),
                    ("UINT8", 1),
                    ("INT8", 2),
                    ("UINT16", 3),
                    ("INT16", 4),
                    ("UINT32", 5),
                    ("INT32", 6),
                    ("FLOAT32", 7),
                    ("FLOAT64", 8),
                ],
            ),
        }),
    )
}

fn grid_schema() -> Value {
    object(
        Some(GRID),
        "A 2D grid of data",
        json!({
            "timestamp": time_schema("Timestamp of grid"),
            "frame_id": string("Frame of reference"),
            "pose": pose_schema("Origin of grid's corner relative to frame of reference"),
            "column_count": integer("Number of grid columns", Some(0)),
            "cell_size": object(
                Some("foxglove.Vector2"),
                "Size of single grid cell along x and y axes, relative to `pose`",
                json!({"x": number("x coordinate length"), "y": number("y coordinate length")}),
            ),
            "row_stride": integer("Number of bytes between rows in `data`", Some(0)),
            "cell_stride": integer("Number of bytes between cells within a row in `data`", Some(0)),
            "fields": array(packed_field_schema(), "Fields in `data`"),
            "data": bytes("Grid cell data, row-major (y-major)"),
        }),
    )
}

fn pose_in_frame_schema() -> Value {
    object(
        Some(POSE),
        "A timestamped pose for an object or reference frame in 3D space",
        json!({
            "timestamp": time_schema("Timestamp of pose"),
            "frame_id": string("Frame of reference for pose position and orientation"),
            "pose": pose_schema("Pose in 3D space"),
        }),
    )
}

fn poses_in_frame_schema() -> Value {
    object(
        Some(POSES),
        "An array of timestamped poses for an object or reference frame in 3D space",
        json!({
            "timestamp": time_schema("Timestamp of pose"),
            "frame_id": string("Frame of reference for pose position and orientation"),
            "poses": array(pose_schema("A pose"), "Poses in 3D space"),
        }),
    )
}

fn point_cloud_schema() -> Value {
    object(
        Some(CLOUD),
        "A collection of N-dimensional points, which may contain additional fields",
        json!({
            "timestamp": time_schema("Timestamp of point cloud"),
            "frame_id": string("Frame of reference"),
            "pose": pose_schema("The origin of the point cloud relative to the frame of reference"),
            "point_stride": integer("Number of bytes between points in the `data`", Some(0)),
            "fields": array(packed_field_schema(), "Fields in `data`"),
            "data": bytes("Point data, interpreted using `fields`"),
        }),
    )
}

fn scene_update_schema() -> Value {
    let posed = |title: &str, description: &str, mut extra: Value| {
        if let Some(map) = extra.as_object_mut() {
            map.insert(
                "pose".into(),
                pose_schema("Position of the primitive's centre and its orientation"),
            );
        }
        array(object(Some(title), description, extra), description)
    };
    let points = || array(point3_schema("A point"), "Vertices");
    let colors = || array(color_schema("A colour"), "Per-vertex colours");
    let indices = || {
        array(
            json!({"type": "integer", "minimum": 0}),
            "Indices into `points` and `colors`",
        )
    };
    let entity = object(
        Some("foxglove.SceneEntity"),
        "A visual element in a 3D scene",
        json!({
            "timestamp": time_schema("Timestamp of the entity"),
            "frame_id": string("Frame of reference"),
            "id": string("Identifier for the entity, unique within its topic"),
            "lifetime": duration_schema("How long the entity stays visible (0: until replaced)"),
            "frame_locked": boolean("Whether the entity moves with its frame"),
            "metadata": array(
                object(
                    Some("foxglove.KeyValuePair"),
                    "Additional user-provided metadata",
                    json!({"key": string("Key"), "value": string("Value")}),
                ),
                "Additional user-provided metadata",
            ),
            "arrows": posed("foxglove.ArrowPrimitive", "Arrow primitives", json!({
                "shaft_length": number("Length of the arrow shaft"),
                "shaft_diameter": number("Diameter of the arrow shaft"),
                "head_length": number("Length of the arrow head"),
                "head_diameter": number("Diameter of the arrow head"),
                "color": color_schema("Color of the arrow"),
            })),
            "cubes": posed("foxglove.CubePrimitive", "Cube primitives", json!({
                "size": vector3_schema("Size of the cube along each axis"),
                "color": color_schema("Color of the cube"),
            })),
            "spheres": posed("foxglove.SpherePrimitive", "Sphere primitives", json!({
                "size": vector3_schema("Size (diameter) of the sphere along each axis"),
                "color": color_schema("Color of the sphere"),
            })),
            "cylinders": posed("foxglove.CylinderPrimitive", "Cylinder primitives", json!({
                "size": vector3_schema("Size of the cylinder's bounding box"),
                "bottom_scale": number("0-1, ratio of the bottom diameter to size.x/size.y"),
                "top_scale": number("0-1, ratio of the top diameter to size.x/size.y"),
                "color": color_schema("Color of the cylinder"),
            })),
            "lines": posed("foxglove.LinePrimitive", "Line primitives", json!({
                "type": enumeration(
                    "foxglove.LineType",
                    "Drawing primitive to use for lines",
                    &[("LINE_STRIP", 0), ("LINE_LOOP", 1), ("LINE_LIST", 2)],
                ),
                "thickness": number("Width of the line"),
                "scale_invariant": boolean("Whether `thickness` is in pixels"),
                "points": points(),
                "color": color_schema("Solid color of the line"),
                "colors": colors(),
                "indices": indices(),
            })),
            "triangles": posed("foxglove.TriangleListPrimitive", "Triangle list primitives", json!({
                "points": points(),
                "color": color_schema("Solid color of the triangles"),
                "colors": colors(),
                "indices": indices(),
            })),
            "texts": posed("foxglove.TextPrimitive", "Text primitives", json!({
                "billboard": boolean("Whether the text always faces the camera"),
                "font_size": number("Font size (height of one line of text)"),
                "scale_invariant": boolean("Whether `font_size` is in pixels"),
                "color": color_schema("Color of the text"),
                "text": string("Text"),
            })),
            "models": posed("foxglove.ModelPrimitive", "Model primitives", json!({
                "scale": vector3_schema("Scale factor along each axis"),
                "color": color_schema("Solid color of the model"),
                "override_color": boolean("Whether `color` overrides the model's own"),
                "url": string("URL of the model"),
                "media_type": string("Media type of embedded model data"),
                "data": bytes("Embedded model data"),
            })),
        }),
    );
    let deletion = object(
        Some("foxglove.SceneEntityDeletion"),
        "Command to remove previously published entities",
        json!({
            "timestamp": time_schema("Timestamp of the deletion"),
            "type": enumeration(
                "foxglove.SceneEntityDeletionType",
                "Which entities to delete",
                &[("MATCHING_ID", 0), ("ALL", 1)],
            ),
            "id": string("Identifier of the entity to delete (MATCHING_ID)"),
        }),
    );
    object(
        Some(SCENE),
        "An update to the entities displayed in a 3D scene",
        json!({
            "deletions": array(deletion, "Scene entities to delete"),
            "entities": array(entity, "Scene entities to add or replace"),
        }),
    )
}

fn metrics_schema() -> Value {
    let nullable = |d: &str| json!({"type": ["number", "null"], "description": d});
    object(
        Some(METRICS),
        "Per-iteration numbers of a uibo trial (null where undefined)",
        json!({
            "timestamp": time_schema("Simulated time of the iteration"),
            "iteration": integer("Iteration (0: the first observation at the start)", Some(0)),
            "time": nullable("Simulated time on arrival (s)"),
            "distance": nullable("Cumulative true distance travelled"),
            "vibration": nullable("Mean true vibration over the iteration's observations"),
            "observation": nullable("The last observed vibration"),
            "estimate_variance": nullable("Isotropic variance localisation reported"),
            "localisation_error": nullable("Distance between the true position and the estimate"),
            "observations": integer("Observations so far", Some(0)),
            "target_x": nullable("Planner target x"),
            "target_y": nullable("Planner target y"),
            "true_x": nullable("True position x"),
            "true_y": nullable("True position y"),
            "estimate_x": nullable("Estimated position x"),
            "estimate_y": nullable("Estimated position y"),
        }),
    )
}

pub(crate) fn schema_of(name: &str) -> Value {
    let mut schema = match name {
        GRID => grid_schema(),
        POSE => pose_in_frame_schema(),
        POSES => poses_in_frame_schema(),
        SCENE => scene_update_schema(),
        CLOUD => point_cloud_schema(),
        _ => metrics_schema(),
    };
    if let Some(map) = schema.as_object_mut() {
        map.insert(
            "$schema".into(),
            json!("https://json-schema.org/draft/2020-12/schema"),
        );
    }
    schema
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use std::collections::BTreeMap;
    use std::path::PathBuf;
    use uibo_core::Inputs;
    use uibo_core::surrogate::Surrogate;
    use uibo_sim::{ExperimentConfig, MethodSpec, run_trial_observed, trial};

    /// Runs a short trial and writes it to `dir/trial.mcap`; returns the path and the number of
    /// iterations (including iteration 0).
    fn write_trial(dir: &Path, iterations: usize, grid: usize) -> (PathBuf, usize) {
        let mcap = McapConfig {
            grid,
            ..McapConfig::default()
        };
        write_trial_with(dir, iterations, &mcap, usize::MAX, &mut |_| {})
    }

    /// As [`write_trial`] with the `[mcap]` settings `mcap` and final iteration `last`, calling
    /// `watch` with each iteration before it is written.
    fn write_trial_with(
        dir: &Path,
        iterations: usize,
        mcap: &McapConfig,
        last: usize,
        watch: &mut dyn FnMut(&IterationView<'_>),
    ) -> (PathBuf, usize) {
        let config = ExperimentConfig {
            trials: 1,
            iterations,
            ..Default::default()
        }
        .check()
        .unwrap();
        let spec = MethodSpec::parse("uibo-ducb").unwrap();
        let domain = config.domain().clone();
        let terrain = trial::terrain(&config, 0).unwrap();
        let start = trial::start(&config, 0).unwrap();
        let path = dir.join("trial.mcap");
        let meta = RunMeta {
            version: "0.1.0-test",
            method: "uibo-ducb",
            trial: 0,
            seed: config.config().seed,
            config_toml: "iterations = 3\n",
        };
        let mut out = TrialMcap::create(&path, &meta, &terrain, &domain, mcap, last).unwrap();
        let result = run_trial_observed(&config, spec, 0, &terrain, &start, &mut |view| {
            watch(view);
            out.iteration(view).map_err(|e| e.chain().into())
        })
        .unwrap();
        out.finish().unwrap();
        (path, result.iterations.len())
    }

    fn decode_base64(s: &str) -> Vec<u8> {
        let value = |c: u8| -> u32 {
            match c {
                b'A'..=b'Z' => u32::from(c - b'A'),
                b'a'..=b'z' => u32::from(c - b'a') + 26,
                b'0'..=b'9' => u32::from(c - b'0') + 52,
                b'+' => 62,
                b'/' => 63,
                _ => panic!("not base64: {c}"),
            }
        };
        let mut out = Vec::new();
        for chunk in s.as_bytes().chunks(4) {
            let pad = chunk.iter().filter(|&&c| c == b'=').count();
            let n = chunk
                .iter()
                .map(|&c| if c == b'=' { 0 } else { value(c) })
                .fold(0u32, |acc, v| (acc << 6) | v);
            out.extend_from_slice(&n.to_be_bytes()[1..4 - pad]);
        }
        out
    }

    #[test]
    fn base64_matches_the_rfc_4648_test_vectors() {
        // RFC 4648 §10.
        for (plain, encoded) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(plain.as_bytes()), encoded);
            assert_eq!(decode_base64(encoded), plain.as_bytes());
        }
        let all: Vec<u8> = (0..=255).collect();
        assert_eq!(decode_base64(&base64(&all)), all);
    }

    #[test]
    fn two_sigma_ellipse_follows_the_eigenvectors_of_a_rotated_covariance() {
        // Σ = R(30°) diag(4, 1) R(30°)ᵀ: σ = 2 and 1, so 2σ diameters 8 and 4, major axis at 30°.
        let t = 30f64.to_radians();
        let (c, s) = (t.cos(), t.sin());
        let cov = [
            [4.0 * c * c + s * s, 3.0 * c * s],
            [3.0 * c * s, 4.0 * s * s + c * c],
        ];
        let e = Ellipse::two_sigma(&cov);
        assert!((e.diameters[0] - 8.0).abs() < 1e-12, "{e:?}");
        assert!((e.diameters[1] - 4.0).abs() < 1e-12, "{e:?}");
        assert!((e.yaw - t).abs() < 1e-12, "{e:?}");
        // Isotropic: a circle of diameter 4σ, no rotation.
        let e = Ellipse::two_sigma(&[[0.01, 0.0], [0.0, 0.01]]);
        assert!((e.diameters[0] - 0.4).abs() < 1e-12 && (e.diameters[1] - 0.4).abs() < 1e-12);
        assert_eq!(e.yaw, 0.0);
    }

    #[test]
    fn cell_centres_are_row_major_along_y_from_the_domain_corner() {
        let domain = Domain::new(&[-1.0, 2.0], &[1.0, 3.0]).unwrap();
        let g = MapGrid::new(&domain, 4).unwrap();
        assert_eq!(g.cell, [0.5, 0.25]);
        // Row 1 (y), column 2 (x) is point 1·4 + 2 = 6, centred at (-1 + 2.5·0.5, 2 + 1.5·0.25).
        assert_eq!((g.points[(6, 0)], g.points[(6, 1)]), (0.25, 2.375));
        assert!(MapGrid::new(&Domain::new(&[0.0], &[1.0]).unwrap(), 4).is_err());
        assert!(MapGrid::new(&domain, 0).is_err());
    }

    #[test]
    fn a_short_trial_reads_back_with_every_channel_metadata_and_attachment() {
        let dir = tempfile::tempdir().unwrap();
        let (path, iterations) = write_trial(dir.path(), 3, 7);
        assert_eq!(iterations, 4, "the start plus 3 planner iterations");
        let bytes = std::fs::read(&path).unwrap();

        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let stats = summary.stats.as_ref().unwrap();
        // 1 terrain grid + 10 messages per iteration on the other 9 channels... minus none.
        assert_eq!(stats.channel_count, 10);
        assert_eq!(stats.message_count, 1 + 9 * iterations as u64);
        assert_eq!(stats.metadata_count, 1);
        assert_eq!(stats.attachment_count, 1);
        assert_eq!(stats.message_start_time, 0);
        assert!(stats.message_end_time > 0, "simulated time advances");
        for index in &summary.chunk_indexes {
            assert_eq!(index.compression, "zstd");
        }

        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        let mut last_time = 0;
        let options = mcap::read::Options::ValidateChunkCrcs.into();
        for message in mcap::MessageStream::new_with_options(&bytes, options).unwrap() {
            let message = message.unwrap();
            let topic = message.channel.topic.clone();
            let schema = message.channel.schema.as_ref().unwrap();
            assert_eq!(schema.encoding, "jsonschema");
            assert_eq!(message.channel.message_encoding, "json");
            assert!(message.log_time >= last_time, "log times never go back");
            last_time = message.log_time;
            let value: Value = serde_json::from_slice(&message.data).unwrap();
            if schema.name == GRID {
                let data = decode_base64(value["data"].as_str().unwrap());
                let row_stride = value["row_stride"].as_u64().unwrap() as usize;
                let cell_stride = value["cell_stride"].as_u64().unwrap() as usize;
                let fields = value["fields"].as_array().unwrap().len();
                assert_eq!(cell_stride, 4 * fields);
                assert_eq!(row_stride, 7 * cell_stride, "column_count 7");
                assert_eq!(
                    data.len(),
                    7 * row_stride,
                    "rows = len(data) / row_stride = 7"
                );
                let first = f32::from_le_bytes(data[0..4].try_into().unwrap());
                assert!(first.is_finite());
            }
            if topic == "/observations" {
                let data = decode_base64(value["data"].as_str().unwrap());
                let n = counts.get("/observations").copied().unwrap_or(0) + 1;
                assert_eq!(
                    data.len(),
                    16 * n,
                    "one observation per iteration on arrival"
                );
            }
            if topic == "/robot/path_true" {
                let n = counts.get(&topic).copied().unwrap_or(0) + 1;
                assert_eq!(value["poses"].as_array().unwrap().len(), n);
            }
            *counts.entry(topic).or_default() += 1;
        }
        let expected: BTreeMap<String, usize> = CHANNELS
            .iter()
            .map(|(topic, _)| {
                let n = if *topic == "/terrain/true" {
                    1
                } else {
                    iterations
                };
                (topic.to_string(), n)
            })
            .collect();
        assert_eq!(counts, expected);

        let index = &summary.metadata_indexes[0];
        let run = mcap::read::metadata(&bytes, index).unwrap();
        assert_eq!(run.name, "uibo.run");
        assert_eq!(run.metadata["method"], "uibo-ducb");
        assert_eq!(run.metadata["trial"], "0");
        assert_eq!(run.metadata["version"], "0.1.0-test");
        let attachment = mcap::read::attachment(&bytes, &summary.attachment_indexes[0]).unwrap();
        assert_eq!(attachment.name, "config.toml");
        assert_eq!(&*attachment.data, b"iterations = 3\n");
    }

    /// `[mcap]` chooses the posterior grid's fields (stored mean, std, acquisition whatever the
    /// order they are listed in) and iterations (every k-th and the last); the cells hold the
    /// posterior at the cell centres, computed here from the domain.
    #[test]
    fn mcap_settings_choose_the_posterior_fields_and_iterations() {
        let n = 5;
        let centres = DMatrix::from_fn(n * n, 2, |k, q| {
            let i = if q == 0 { k % n } else { k / n };
            (i as f64 + 0.5) / n as f64
        });
        for (posterior, every, iterations) in [
            (
                vec![PosteriorField::Std, PosteriorField::Mean],
                3,
                vec![0, 3, 6, 7],
            ),
            (vec![], 1, vec![]),
        ] {
            let dir = tempfile::tempdir().unwrap();
            let mcap = McapConfig {
                grid: n,
                posterior: posterior.clone(),
                every,
            };
            let mut expected: BTreeMap<u64, (Vec<f64>, Vec<f64>)> = BTreeMap::new();
            let (path, _) = write_trial_with(dir.path(), 7, &mcap, 7, &mut |view| {
                let p = view.planner.posterior().unwrap();
                let pred = p.predict(&Inputs::from_points(&centres).unwrap()).unwrap();
                let std = pred.latent_std().iter().copied().collect();
                expected.insert(
                    view.record.iteration as u64,
                    (pred.mean.as_slice().to_vec(), std),
                );
            });
            let bytes = std::fs::read(&path).unwrap();
            let mut seen = Vec::new();
            for message in mcap::MessageStream::new(&bytes).unwrap() {
                let message = message.unwrap();
                if message.channel.topic != "/gp/posterior" {
                    continue;
                }
                let value: Value = serde_json::from_slice(&message.data).unwrap();
                let names: Vec<&str> = value["fields"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|f| f["name"].as_str().unwrap())
                    .collect();
                assert_eq!(names, ["mean", "std"]);
                let data = decode_base64(value["data"].as_str().unwrap());
                assert_eq!(value["cell_stride"], 8);
                let iteration = iterations[seen.len()];
                let (mean, std) = &expected[&(iteration as u64)];
                for k in 0..n * n {
                    let cell = |f: usize| {
                        let at = 8 * k + 4 * f;
                        f64::from(f32::from_le_bytes(data[at..at + 4].try_into().unwrap()))
                    };
                    assert!((cell(0) - mean[k]).abs() <= 1e-6 * mean[k].abs().max(1.0));
                    assert!((cell(1) - std[k]).abs() <= 1e-6 * std[k].abs().max(1.0));
                }
                seen.push(iteration);
            }
            assert_eq!(seen, iterations, "{posterior:?} every {every}");
        }
    }

    #[test]
    fn the_same_trial_writes_byte_identical_files() {
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let (pa, _) = write_trial(a.path(), 2, 5);
        let (pb, _) = write_trial(b.path(), 2, 5);
        assert_eq!(std::fs::read(pa).unwrap(), std::fs::read(pb).unwrap());
    }

    #[test]
    fn log_time_falls_back_to_one_second_per_iteration_without_simulated_time() {
        let dir = tempfile::tempdir().unwrap();
        let config = ExperimentConfig::default().check().unwrap();
        let terrain = trial::terrain(&config, 0).unwrap();
        let meta = RunMeta {
            version: "0",
            method: "m",
            trial: 0,
            seed: 0,
            config_toml: "",
        };
        let path = dir.path().join("t.mcap");
        let mcap = McapConfig {
            grid: 3,
            ..McapConfig::default()
        };
        let mut out = TrialMcap::create(
            &path,
            &meta,
            &terrain,
            &Domain::unit_square(),
            &mcap,
            usize::MAX,
        )
        .unwrap();
        assert_eq!(out.log_time(0, 0.0).unwrap(), 0);
        assert_eq!(out.log_time(1, 2.5).unwrap(), 2_500_000_000);
        assert_eq!(out.log_time(3, 0.0).unwrap(), 3_000_000_000);
        assert_eq!(
            out.log_time(4, 1.0).unwrap(),
            3_000_000_000,
            "never before the previous message"
        );
        assert!(out.log_time(5, 1e300).is_err());
        out.finish().unwrap();
    }

    #[test]
    fn schemas_require_every_field_they_describe_and_carry_foxglove_names() {
        for (_, name) in CHANNELS {
            let schema = schema_of(name);
            assert_eq!(schema["title"], name);
            let props = schema["properties"].as_object().unwrap();
            let required = schema["required"].as_array().unwrap();
            assert_eq!(props.len(), required.len(), "{name}");
        }
        let grid = grid_schema();
        assert_eq!(grid["properties"]["data"]["contentEncoding"], "base64");
        let float32 = &grid["properties"]["fields"]["items"]["properties"]["type"]["oneOf"][7];
        assert_eq!(float32["title"], "FLOAT32");
        assert_eq!(float32["const"], 7);
    }
}
