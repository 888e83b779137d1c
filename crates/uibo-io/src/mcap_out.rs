//! One MCAP file per (method, trial), ready for Foxglove (docs/outputs.md, "MCAP for Foxglove").
//!
//! Every file is written through the Foxglove SDK (the `foxglove` crate): its built-in
//! protobuf schemas (`foxglove.Grid`, `foxglove.PoseInFrame`, …) for everything Foxglove draws,
//! and a schema derived from a Rust struct ([`Metrics`], `metrics.Metrics`) for the numbers the
//! Plot panel reads. Chunks are compressed with zstd, inline (no compression threads: trials
//! are written in parallel). Each file has a [`foxglove::Context`] of its own, so files written
//! at the same time never see each other's channels.
//!
//! Frames: `world` is the ground truth, `map` the frame localisation estimates are in
//! (identical to `world` in the simulation, joined by an identity transform); `base_link`
//! follows the estimated robot (parent `map`) and `base_link_true` the true one (parent
//! `world`). The ground is `z = 0`.
//!
//! | topic | schema | frame | content |
//! |---|---|---|---|
//! | `/terrain/true` | `foxglove.Grid` | `world` | the true vibration `f` at the cell centres (once, at t = 0), FLOAT32 field `vibration` |
//! | `/gp/posterior` | `foxglove.Grid` | `map` | FLOAT32 fields `mean`, `std` (latent posterior at the cell centres) and `acquisition` (what the next target maximises), as `[mcap]` chooses |
//! | `/tf` | `foxglove.FrameTransforms` | | `world → map` (identity), `map → base_link` (estimate), `world → base_link_true` (truth) |
//! | `/robot/true`, `/robot/estimate` | `foxglove.PoseInFrame` | `world`, `map` | the true pose and the localisation estimate on arrival, heading along the last move |
//! | `/robot/uncertainty` | `foxglove.SceneUpdate` | `map` | a flat sphere (ellipse) of diameter 4σ along the eigenvectors of the estimate's 2×2 covariance |
//! | `/robot/path_true`, `/robot/path_estimate` | `foxglove.PosesInFrame` | `world`, `map` | the arrival poses so far, the start first |
//! | `/observations` | `foxglove.PointCloud` | `world` | every observation so far at its true location: FLOAT32 `x`, `y`, `z` (0) and `vibration` (the observed value) |
//! | `/planner/target` | `foxglove.SceneUpdate` | `map` | the chosen target as a sphere with a text label |
//! | `/metrics` | `metrics.Metrics` | | per-iteration numbers for the Plot panel ([`Metrics`]) |
//!
//! Log time (and every message's timestamp) is the simulated time of the event in nanoseconds:
//! the iteration's arrival time ([`uibo_sim::IterationRecord::time`]), or one second per
//! iteration when the robot model gives no time (time 0 after the start). The run is described
//! by the metadata record `uibo.run` (`version`, `method`, `trial`, `seed`) and the attachment
//! `config.toml`.

use std::collections::BTreeMap;
use std::io::{self, Seek, SeekFrom, Write};
use std::path::Path;
use std::sync::Arc;

use crate::error::{Error, Result, ResultExt as _};
use foxglove::bytes::Bytes;
use foxglove::messages::packed_element_field::NumericType;
use foxglove::messages::{
    Color, FrameTransform, FrameTransforms, Grid, PackedElementField, PointCloud, Pose,
    PoseInFrame, PosesInFrame, Quaternion, SceneEntity, SceneEntityDeletion, SceneUpdate,
    SpherePrimitive, TextPrimitive, Timestamp, Vector2, Vector3,
};
use foxglove::{Channel, Context, FoxgloveError, McapCompression, McapWriteOptions};
use nalgebra::DMatrix;
use uibo_core::planner::MapCache;
use uibo_sim::config::{McapConfig, PosteriorField};
use uibo_sim::{Domain, IterationView, Terrain};

use crate::atomic::AtomicFile;
use crate::live::{LiveLink, LiveStream};

/// The ground-truth frame.
pub const WORLD: &str = "world";
/// The frame of localisation estimates, the posterior and the planner (identity to `world`).
pub const MAP: &str = "map";
/// The estimated robot's frame (parent [`MAP`]).
pub const BASE_LINK: &str = "base_link";
/// The true robot's frame (parent [`WORLD`]).
pub const BASE_LINK_TRUE: &str = "base_link_true";

/// Every topic of a trial file, in the order its channels are created.
pub const TOPICS: [&str; 11] = [
    "/terrain/true",
    "/gp/posterior",
    "/tf",
    "/robot/true",
    "/robot/estimate",
    "/robot/uncertainty",
    "/robot/path_true",
    "/robot/path_estimate",
    "/observations",
    "/planner/target",
    "/metrics",
];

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

/// The numbers of one iteration on `/metrics` (schema `metrics.Metrics`, derived by the
/// Foxglove SDK), one message per iteration; NaN where a quantity is undefined (no estimate
/// variance, no vibration yet).
#[derive(Debug, Clone, foxglove::Encode)]
pub struct Metrics {
    /// Simulated time of the iteration (the message's log time).
    pub timestamp: Timestamp,
    /// Iteration (0: the first observation at the start).
    pub iteration: u64,
    /// Simulated time on arrival (s).
    pub time: f64,
    /// Cumulative true distance travelled.
    pub distance: f64,
    /// Mean true vibration over the iteration's observations.
    pub vibration: f64,
    /// The last observed vibration.
    pub observation: f64,
    /// Isotropic variance the localisation reported.
    pub estimate_variance: f64,
    /// Distance between the true position and the estimate.
    pub localisation_error: f64,
    /// Observations so far.
    pub observations: u64,
    /// Planner target x.
    pub target_x: f64,
    /// Planner target y.
    pub target_y: f64,
    /// True position x.
    pub true_x: f64,
    /// True position y.
    pub true_y: f64,
    /// Estimated position x.
    pub estimate_x: f64,
    /// Estimated position y.
    pub estimate_y: f64,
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

    /// A `foxglove.Grid` in `frame` with one FLOAT32 field per `(name, values)`, values in
    /// `points` order (cell stride 4 × fields, row stride `n` × cell stride, little-endian).
    pub(crate) fn message(
        &self,
        stamp: u64,
        frame: &str,
        fields: &[(&str, &[f64])],
    ) -> Result<Grid> {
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
        let names: Vec<&str> = fields.iter().map(|(name, _)| *name).collect();
        Ok(Grid {
            timestamp: Some(timestamp(stamp)),
            frame_id: frame.into(),
            pose: Some(pose(self.corner[0], self.corner[1], 0.0, 0.0)),
            column_count: self.n as u32,
            cell_size: Some(Vector2 {
                x: self.cell[0],
                y: self.cell[1],
            }),
            row_stride: (self.n * cell_stride) as u32,
            cell_stride: cell_stride as u32,
            fields: float32_fields(&names),
            data: Bytes::from(data),
        })
    }
}

/// Packed FLOAT32 fields one after the other, from offset 0.
pub(crate) fn float32_fields(names: &[&str]) -> Vec<PackedElementField> {
    names
        .iter()
        .enumerate()
        .map(|(i, name)| PackedElementField {
            name: (*name).into(),
            offset: 4 * i as u32,
            r#type: NumericType::Float32 as i32,
        })
        .collect()
}

/// A `foxglove.PointCloud` in `frame` of FLOAT32 `x`, `y`, `z`, `vibration` per point.
pub(crate) fn vibration_cloud(
    stamp: u64,
    frame: &str,
    points: impl ExactSizeIterator<Item = [f64; 4]>,
) -> PointCloud {
    let mut data = Vec::with_capacity(16 * points.len());
    for point in points {
        for v in point {
            data.extend_from_slice(&(v as f32).to_le_bytes());
        }
    }
    PointCloud {
        timestamp: Some(timestamp(stamp)),
        frame_id: frame.into(),
        pose: Some(pose(0.0, 0.0, 0.0, 0.0)),
        point_stride: 16,
        fields: float32_fields(&["x", "y", "z", "vibration"]),
        data: Bytes::from(data),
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

    fn pose(self) -> Pose {
        pose(self.x, self.y, 0.0, self.yaw)
    }

    /// The transform `parent → child` that puts `child` at this pose.
    fn transform(self, stamp: u64, parent: &str, child: &str) -> FrameTransform {
        let p = self.pose();
        FrameTransform {
            timestamp: Some(timestamp(stamp)),
            parent_frame_id: parent.into(),
            child_frame_id: child.into(),
            translation: p.position,
            rotation: p.orientation,
        }
    }
}

/// A `Write + Seek` sink that keeps the first I/O error it meets: the SDK only logs write
/// errors, so [`SdkFile::close`] reports it from here and the file is never committed.
#[derive(Debug)]
pub(crate) struct Latched<W> {
    inner: W,
    failure: Option<io::Error>,
}

impl<W> Latched<W> {
    fn note<T>(&mut self, result: io::Result<T>) -> io::Result<T> {
        if let Some(first) = &self.failure {
            return Err(io::Error::new(first.kind(), first.to_string()));
        }
        result.map_err(|e| {
            let copy = io::Error::new(e.kind(), e.to_string());
            self.failure = Some(e);
            copy
        })
    }
}

impl<W: Write> Write for Latched<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if self.failure.is_some() {
            return self.note(Ok(0));
        }
        let result = self.inner.write(buf);
        self.note(result)
    }

    fn flush(&mut self) -> io::Result<()> {
        if self.failure.is_some() {
            return self.note(Ok(()));
        }
        let result = self.inner.flush();
        self.note(result)
    }
}

impl<W: Seek> Seek for Latched<W> {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        if self.failure.is_some() {
            return self.note(Ok(0));
        }
        let result = self.inner.seek(pos);
        self.note(result)
    }
}

/// The zstd level of every chunk: level 1 is about as small as the default 3 on these
/// messages (mostly float32 grids) and faster.
const ZSTD_LEVEL: u32 = 1;

/// An MCAP file written through the Foxglove SDK into a [`Context`] of its own: its channels
/// reach this file (and any other sink of the context, such as a live server) only.
pub(crate) struct SdkFile<W: Write + Seek + Send + 'static> {
    pub(crate) context: Arc<Context>,
    handle: foxglove::McapWriterHandle<Latched<W>>,
    label: String,
}

impl<W: Write + Seek + Send + 'static> SdkFile<W> {
    /// Starts the file in `sink` (zstd chunks, compressed on this thread) on `context`.
    pub(crate) fn start(context: Arc<Context>, sink: W, label: String) -> Result<Self> {
        let options = McapWriteOptions::new()
            .compression(Some(McapCompression::Zstd))
            .compression_level(ZSTD_LEVEL)
            .compression_threads(0)
            .profile("");
        let handle = context
            .mcap_writer_with_options(options)
            .create(Latched {
                inner: sink,
                failure: None,
            })
            .map_err(|source| Error::Foxglove {
                context: format!("cannot start MCAP file {label}"),
                source,
            })?;
        Ok(SdkFile {
            context,
            handle,
            label,
        })
    }

    /// Writes the metadata record `name`.
    pub(crate) fn metadata(&self, name: &str, entries: &[(&str, String)]) -> Result<()> {
        let map: BTreeMap<String, String> = entries
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect();
        self.handle
            .write_metadata(name, map)
            .map_err(|source| Error::Foxglove {
                context: format!("cannot write metadata {name} to {}", self.label),
                source,
            })
    }

    /// Attaches `data` as `name` (`media_type`) at time 0.
    pub(crate) fn attach(&self, name: &str, media_type: &str, data: &[u8]) -> Result<()> {
        let attachment = foxglove::McapAttachment {
            log_time: 0,
            create_time: 0,
            name: name.into(),
            media_type: media_type.into(),
            data: data.into(),
        };
        self.handle
            .attach(&attachment)
            .map_err(|source| Error::Foxglove {
                context: format!("cannot attach {name} to {}", self.label),
                source,
            })
    }

    /// Finishes the file (summary, footer) and hands back the sink, or the first error any
    /// write met.
    pub(crate) fn close(self) -> Result<W> {
        let label = self.label;
        let fail = |source| Error::Foxglove {
            context: format!("cannot finish MCAP file {label}"),
            source,
        };
        let latched = self.handle.close().map_err(fail)?;
        match latched.failure {
            Some(e) => Err(fail(FoxgloveError::IoError(e))),
            None => Ok(latched.inner),
        }
    }
}

/// The channels of a trial file.
pub(crate) struct TrialChannels {
    terrain: Channel<Grid>,
    posterior: Channel<Grid>,
    tf: Channel<FrameTransforms>,
    robot_true: Channel<PoseInFrame>,
    robot_estimate: Channel<PoseInFrame>,
    uncertainty: Channel<SceneUpdate>,
    path_true: Channel<PosesInFrame>,
    path_estimate: Channel<PosesInFrame>,
    observations: Channel<PointCloud>,
    target: Channel<SceneUpdate>,
    metrics: Channel<Metrics>,
}

impl TrialChannels {
    /// The channels of [`TOPICS`] on `context`, in that order.
    pub(crate) fn new(context: &Arc<Context>) -> Self {
        let [
            terrain,
            posterior,
            tf,
            robot_true,
            robot_estimate,
            uncertainty,
            path_true,
            path_estimate,
            observations,
            target,
            metrics,
        ] = TOPICS;
        fn channel<T: foxglove::Encode>(context: &Arc<Context>, topic: &str) -> Channel<T> {
            context.channel_builder(topic).build()
        }
        TrialChannels {
            terrain: channel(context, terrain),
            posterior: channel(context, posterior),
            tf: channel(context, tf),
            robot_true: channel(context, robot_true),
            robot_estimate: channel(context, robot_estimate),
            uncertainty: channel(context, uncertainty),
            path_true: channel(context, path_true),
            path_estimate: channel(context, path_estimate),
            observations: channel(context, observations),
            target: channel(context, target),
            metrics: channel(context, metrics),
        }
    }
}

/// An MCAP file being written for one trial (see the [module docs](self)), into any
/// `Write + Seek` sink: an [`AtomicFile`] (what [`TrialMcap::create`] opens) or an in-memory
/// buffer.
pub struct TrialMcap<W: Write + Seek + Send + 'static = AtomicFile> {
    file: SdkFile<W>,
    channels: TrialChannels,
    /// The live view this trial is streamed to, if any (its channels are `channels`).
    live: Option<LiveLink>,
    messages: u64,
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

impl<W: Write + Seek + Send + 'static> std::fmt::Debug for TrialMcap<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TrialMcap")
            .field("sink", &self.file.label)
            .field("messages", &self.messages)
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
        let label = self.file.label.clone();
        self.finish_into()?
            .commit()
            .map_err(|e| e.context(format!("cannot finish {label}")))
    }
}

impl<W: Write + Seek + Send + 'static> TrialMcap<W> {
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
        Self::start_streamed(sink, label, meta, terrain, domain, mcap, last, None)
    }

    /// As [`start`](Self::start); with `stream`, every message also goes to its live view (on
    /// the same channels, so the file is the one [`start`](Self::start) writes), the trial is
    /// paced as the stream asks, and the server's time follows the messages.
    #[allow(clippy::too_many_arguments)]
    pub fn start_streamed(
        sink: W,
        label: String,
        meta: &RunMeta<'_>,
        terrain: &dyn Terrain,
        domain: &Domain,
        mcap: &McapConfig,
        last: usize,
        stream: Option<LiveStream>,
    ) -> Result<Self> {
        let (grid, map) = Self::check(terrain, domain, mcap)?;
        let (context, channels, link) = match stream {
            Some(LiveStream {
                context,
                channels,
                link,
            }) => (context, channels, Some(link)),
            None => {
                let context = Context::new();
                let channels = TrialChannels::new(&context);
                (context, channels, None)
            }
        };
        let file = SdkFile::start(context, sink, label)?;
        file.metadata(
            "uibo.run",
            &[
                ("version", meta.version.to_string()),
                ("method", meta.method.to_string()),
                ("trial", meta.trial.to_string()),
                ("seed", meta.seed.to_string()),
            ],
        )?;
        file.attach(
            "config.toml",
            "application/toml",
            meta.config_toml.as_bytes(),
        )?;
        let mut out = TrialMcap {
            file,
            channels,
            live: link,
            messages: 0,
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
        let message = out.grid.message(0, WORLD, &[("vibration", &truth)])?;
        if let Some(live) = &mut out.live {
            live.advance(0);
        }
        out.channels.terrain.log_with_time(&message, 0);
        out.messages += 1;
        Ok(out)
    }

    /// The map grid and its caches, after checking the settings and the terrain.
    fn check(
        terrain: &dyn Terrain,
        domain: &Domain,
        mcap: &McapConfig,
    ) -> Result<(MapGrid, MapCache)> {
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
        Ok((grid, map))
    }

    /// Logs one finished iteration (call it from the observer of
    /// [`uibo_sim::run_trial_observed`]): the posterior grid, the transforms, both poses, the
    /// uncertainty ellipse, both paths, the observations so far, the target and the metrics,
    /// all at the iteration's simulated time.
    ///
    /// Errors if a position is not 2-D or not finite, the posterior cannot be evaluated, or the
    /// simulated time does not fit a Foxglove timestamp.
    pub fn iteration(&mut self, view: &IterationView<'_>) -> Result<()> {
        let record = view.record;
        let stamp = self.log_time(record.iteration, record.time)?;
        let true_xy = xy(&record.true_in_world, "true position")?;
        let estimate_xy = xy(&record.estimate_in_world, "estimate")?;
        let target_xy = xy(&record.target_in_world, "target")?;
        let observations = view
            .observations
            .iter()
            .map(|o| {
                xy(&o.true_in_world, "observation position").map(|p| [p[0], p[1], 0.0, o.value])
            })
            .collect::<Result<Vec<_>>>()?;
        let scale = self.grid.scale();
        let ts = Some(timestamp(stamp));
        if let Some(live) = &mut self.live {
            live.advance(stamp);
        }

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
            let message = self.grid.message(stamp, MAP, &fields)?;
            self.channels.posterior.log_with_time(&message, stamp);
            self.messages += 1;
        }

        let true_pose = GroundPose::after(self.path_true.last().copied(), true_xy);
        let estimate_pose = GroundPose::after(self.path_estimate.last().copied(), estimate_xy);
        self.path_true.push(true_pose);
        self.path_estimate.push(estimate_pose);
        let identity = GroundPose {
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
        };
        let transforms = FrameTransforms {
            transforms: vec![
                identity.transform(stamp, WORLD, MAP),
                estimate_pose.transform(stamp, MAP, BASE_LINK),
                true_pose.transform(stamp, WORLD, BASE_LINK_TRUE),
            ],
        };
        self.channels.tf.log_with_time(&transforms, stamp);
        for (channel, frame, pose) in [
            (&self.channels.robot_true, WORLD, true_pose),
            (&self.channels.robot_estimate, MAP, estimate_pose),
        ] {
            let message = PoseInFrame {
                timestamp: ts,
                frame_id: frame.into(),
                pose: Some(pose.pose()),
            };
            channel.log_with_time(&message, stamp);
        }

        let variance = record.estimate_variance;
        let uncertainty = if variance.is_finite() && variance >= 0.0 {
            let ellipse = Ellipse::two_sigma(&[[variance, 0.0], [0.0, variance]]);
            let sphere = SpherePrimitive {
                pose: Some(pose(estimate_xy[0], estimate_xy[1], 0.0, ellipse.yaw)),
                size: Some(Vector3 {
                    x: ellipse.diameters[0],
                    y: ellipse.diameters[1],
                    z: 0.01 * scale,
                }),
                color: Some(color(0.2, 0.5, 1.0, 0.35)),
            };
            SceneUpdate {
                deletions: vec![],
                entities: vec![entity("estimate_2sigma", stamp, vec![sphere], vec![])],
            }
        } else {
            // No covariance this iteration: remove the previous ellipse.
            SceneUpdate {
                deletions: vec![SceneEntityDeletion {
                    timestamp: ts,
                    r#type: 0,
                    id: "estimate_2sigma".into(),
                }],
                entities: vec![],
            }
        };
        self.channels.uncertainty.log_with_time(&uncertainty, stamp);

        for (channel, frame, path) in [
            (&self.channels.path_true, WORLD, &self.path_true),
            (&self.channels.path_estimate, MAP, &self.path_estimate),
        ] {
            let message = PosesInFrame {
                timestamp: ts,
                frame_id: frame.into(),
                poses: path.iter().map(|p| p.pose()).collect(),
            };
            channel.log_with_time(&message, stamp);
        }

        let cloud = vibration_cloud(stamp, WORLD, observations.into_iter());
        self.channels.observations.log_with_time(&cloud, stamp);

        let label = if record.iteration == 0 {
            "start".to_string()
        } else {
            format!(
                "target {} ({:.3}, {:.3})",
                record.iteration, target_xy[0], target_xy[1]
            )
        };
        let marker = SpherePrimitive {
            pose: Some(pose(target_xy[0], target_xy[1], 0.0, 0.0)),
            size: Some(Vector3 {
                x: 0.03 * scale,
                y: 0.03 * scale,
                z: 0.03 * scale,
            }),
            color: Some(color(1.0, 0.3, 0.1, 0.9)),
        };
        let text = TextPrimitive {
            pose: Some(pose(target_xy[0], target_xy[1], 0.04 * scale, 0.0)),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: Some(color(1.0, 1.0, 1.0, 1.0)),
            text: label,
        };
        let target = SceneUpdate {
            deletions: vec![],
            entities: vec![entity("target", stamp, vec![marker], vec![text])],
        };
        self.channels.target.log_with_time(&target, stamp);

        let localisation_error = (true_xy[0] - estimate_xy[0]).hypot(true_xy[1] - estimate_xy[1]);
        let metrics = Metrics {
            timestamp: timestamp(stamp),
            iteration: record.iteration as u64,
            time: record.time,
            distance: record.distance,
            vibration: record.vibration,
            observation: record.observation,
            estimate_variance: record.estimate_variance,
            localisation_error,
            observations: view.observations.len() as u64,
            target_x: target_xy[0],
            target_y: target_xy[1],
            true_x: true_xy[0],
            true_y: true_xy[1],
            estimate_x: estimate_xy[0],
            estimate_y: estimate_xy[1],
        };
        self.channels.metrics.log_with_time(&metrics, stamp);
        self.messages += 10;
        Ok(())
    }

    /// Finishes the stream (summary and footer), reports the first error any write met (the
    /// SDK only logs them), and hands back the sink.
    pub fn finish_into(self) -> Result<W> {
        self.file.close()
    }

    /// The log time (ns) of an iteration: its simulated time, or one second per iteration when
    /// the model gives no time, never before the previous message.
    fn log_time(&mut self, iteration: usize, time: f64) -> Result<u64> {
        let seconds = if time.is_finite() && time > 0.0 {
            time
        } else {
            iteration as f64
        };
        if seconds >= f64::from(u32::MAX) {
            return Err(Error::invalid(format!(
                "iteration {iteration}: simulated time {seconds} s does not fit a Foxglove \
                 timestamp (u32 seconds)"
            )));
        }
        let ns = ((seconds * 1e9).round() as u64).max(self.last_time);
        self.last_time = ns;
        Ok(ns)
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

/// A Foxglove timestamp of `ns` nanoseconds (below 2³² seconds).
pub(crate) fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new(
        (ns / 1_000_000_000).min(u64::from(u32::MAX)) as u32,
        (ns % 1_000_000_000) as u32,
    )
}

/// A pose at `(x, y, z)` rotated by `yaw` about z.
pub(crate) fn pose(x: f64, y: f64, z: f64, yaw: f64) -> Pose {
    let half = 0.5 * yaw;
    Pose {
        position: Some(Vector3 { x, y, z }),
        orientation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: half.sin(),
            w: half.cos(),
        }),
    }
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

/// A `foxglove.SceneEntity` in `map` with spheres and texts only, kept until replaced.
fn entity(
    id: &str,
    stamp: u64,
    spheres: Vec<SpherePrimitive>,
    texts: Vec<TextPrimitive>,
) -> SceneEntity {
    SceneEntity {
        timestamp: Some(timestamp(stamp)),
        frame_id: MAP.into(),
        id: id.into(),
        spheres,
        texts,
        ..Default::default()
    }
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

    /// Every message of an MCAP file as (topic, schema name, encoding, log time, data), chunk
    /// CRCs checked.
    fn messages(bytes: &[u8]) -> Vec<(String, String, String, u64, Vec<u8>)> {
        let options = mcap::read::Options::ValidateChunkCrcs.into();
        mcap::MessageStream::new_with_options(bytes, options)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                let schema = m.channel.schema.as_ref().unwrap();
                assert_eq!(schema.encoding, "protobuf", "{}", m.channel.topic);
                (
                    m.channel.topic.clone(),
                    schema.name.clone(),
                    m.channel.message_encoding.clone(),
                    m.log_time,
                    m.data.to_vec(),
                )
            })
            .collect()
    }

    /// Metadata for files written by hand in these tests.
    const BARE_META: RunMeta<'static> = RunMeta {
        version: "0",
        method: "m",
        trial: 0,
        seed: 0,
        config_toml: "",
    };

    /// Trial 0's terrain of the default experiment.
    fn default_terrain() -> uibo_sim::terrain::RkhsTerrain {
        let config = ExperimentConfig::default().check().unwrap();
        trial::terrain(&config, 0).unwrap()
    }

    fn decode<T: foxglove::Decode>(data: &[u8]) -> T {
        T::decode(data).unwrap()
    }

    fn stamp_ns(t: &Option<Timestamp>) -> u64 {
        t.as_ref().unwrap().total_nanos()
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
        // 1 terrain grid + one message per iteration on each of the other 10 channels.
        assert_eq!(stats.channel_count as usize, TOPICS.len());
        assert_eq!(stats.message_count, 1 + 10 * iterations as u64);
        assert_eq!(stats.metadata_count, 1);
        assert_eq!(stats.attachment_count, 1);
        assert_eq!(stats.message_start_time, 0);
        assert!(stats.message_end_time > 0, "simulated time advances");
        for index in &summary.chunk_indexes {
            assert_eq!(index.compression, "zstd");
        }

        let expected_schema: BTreeMap<&str, &str> = TOPICS
            .iter()
            .copied()
            .zip([
                "foxglove.Grid",
                "foxglove.Grid",
                "foxglove.FrameTransforms",
                "foxglove.PoseInFrame",
                "foxglove.PoseInFrame",
                "foxglove.SceneUpdate",
                "foxglove.PosesInFrame",
                "foxglove.PosesInFrame",
                "foxglove.PointCloud",
                "foxglove.SceneUpdate",
                "metrics.Metrics",
            ])
            .collect();
        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        let mut last_time = 0;
        let mut estimates = Vec::new();
        let mut base_links = Vec::new();
        for (topic, schema, encoding, log_time, data) in messages(&bytes) {
            assert_eq!(schema, expected_schema[topic.as_str()], "{topic}");
            assert_eq!(encoding, "protobuf");
            assert!(log_time >= last_time, "log times never go back");
            last_time = log_time;
            let n = counts.get(&topic).copied().unwrap_or(0) + 1;
            match topic.as_str() {
                "/terrain/true" | "/gp/posterior" => {
                    let grid: Grid = decode(&data);
                    assert_eq!(stamp_ns(&grid.timestamp), log_time);
                    let fields = grid.fields.len();
                    assert_eq!(grid.cell_stride as usize, 4 * fields);
                    assert_eq!(grid.column_count, 7);
                    assert_eq!(grid.row_stride, 7 * grid.cell_stride, "column_count 7");
                    assert_eq!(grid.data.len(), 7 * grid.row_stride as usize, "7 rows");
                    let frame = if topic == "/terrain/true" { WORLD } else { MAP };
                    assert_eq!(grid.frame_id, frame);
                    let first = f32::from_le_bytes(grid.data[0..4].try_into().unwrap());
                    assert!(first.is_finite());
                }
                "/observations" => {
                    let cloud: PointCloud = decode(&data);
                    assert_eq!(cloud.data.len(), 16 * n, "one observation per iteration");
                }
                "/robot/path_true" => {
                    let path: PosesInFrame = decode(&data);
                    assert_eq!(path.poses.len(), n);
                    assert_eq!(path.frame_id, WORLD);
                }
                "/robot/estimate" => {
                    let pose: PoseInFrame = decode(&data);
                    assert_eq!(pose.frame_id, MAP);
                    estimates.push(pose.pose.unwrap().position.unwrap());
                }
                "/tf" => {
                    let tf: FrameTransforms = decode(&data);
                    let edges: Vec<(&str, &str)> = tf
                        .transforms
                        .iter()
                        .map(|t| (t.parent_frame_id.as_str(), t.child_frame_id.as_str()))
                        .collect();
                    assert_eq!(
                        edges,
                        [(WORLD, MAP), (MAP, BASE_LINK), (WORLD, BASE_LINK_TRUE)]
                    );
                    let at = tf.transforms[1].translation.unwrap();
                    base_links.push((at.x, at.y));
                }
                "/metrics" => {
                    let m: Metrics = decode_metrics(&data);
                    assert_eq!(m.iteration as usize, n - 1);
                    assert_eq!(m.observations as usize, n);
                    assert_eq!(m.timestamp.total_nanos(), log_time);
                    let last = estimates.last().unwrap();
                    assert_eq!((m.estimate_x, m.estimate_y), (last.x, last.y));
                }
                _ => {}
            }
            *counts.entry(topic).or_default() += 1;
        }
        let expected: BTreeMap<String, usize> = TOPICS
            .iter()
            .map(|topic| {
                let n = if *topic == "/terrain/true" {
                    1
                } else {
                    iterations
                };
                (topic.to_string(), n)
            })
            .collect();
        assert_eq!(counts, expected);
        let estimates: Vec<(f64, f64)> = estimates.iter().map(|p| (p.x, p.y)).collect();
        assert_eq!(base_links, estimates, "base_link follows the estimate");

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

    /// The derived `metrics.Metrics` schema numbers its fields 1, 2, … in declaration order
    /// (proto3 wire format: a varint key `field << 3 | wire type`); decoded by hand here so the
    /// test does not trust the encoder it checks.
    fn decode_metrics(data: &[u8]) -> Metrics {
        let (ints, floats, nested) = wire_fields(data);
        let (sec, _, _) = wire_fields(&nested[&1]);
        let stamp = Timestamp::new(ints_or_zero(&sec, 1) as u32, ints_or_zero(&sec, 2) as u32);
        let f = |k: u64| floats.get(&k).copied().unwrap_or(0.0);
        Metrics {
            timestamp: stamp,
            iteration: ints_or_zero(&ints, 2),
            time: f(3),
            distance: f(4),
            vibration: f(5),
            observation: f(6),
            estimate_variance: f(7),
            localisation_error: f(8),
            observations: ints_or_zero(&ints, 9),
            target_x: f(10),
            target_y: f(11),
            true_x: f(12),
            true_y: f(13),
            estimate_x: f(14),
            estimate_y: f(15),
        }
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
                let grid: Grid = decode(&message.data);
                let names: Vec<&str> = grid.fields.iter().map(|f| f.name.as_str()).collect();
                assert_eq!(names, ["mean", "std"]);
                let data = grid.data;
                assert_eq!(grid.cell_stride, 8);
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
        let terrain = default_terrain();
        let meta = BARE_META;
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
        assert!(out.log_time(6, 4.3e9).is_err(), "beyond u32 seconds");
        out.finish().unwrap();
    }

    type WireFields = (
        BTreeMap<u64, u64>,
        BTreeMap<u64, f64>,
        BTreeMap<u64, Vec<u8>>,
    );

    /// The varint, 64-bit and length-delimited fields of a protobuf message by field number.
    fn wire_fields(data: &[u8]) -> WireFields {
        let mut at = 0;
        let varint = |at: &mut usize| {
            let mut v = 0u64;
            for shift in (0..64).step_by(7) {
                let b = data[*at];
                *at += 1;
                v |= u64::from(b & 0x7f) << shift;
                if b & 0x80 == 0 {
                    break;
                }
            }
            v
        };
        let (mut ints, mut floats, mut nested) = WireFields::default();
        while at < data.len() {
            let key = varint(&mut at);
            let (field, wire) = (key >> 3, key & 7);
            match wire {
                0 => {
                    ints.insert(field, varint(&mut at));
                }
                1 => {
                    let v = f64::from_le_bytes(data[at..at + 8].try_into().unwrap());
                    floats.insert(field, v);
                    at += 8;
                }
                2 => {
                    let len = varint(&mut at) as usize;
                    nested.insert(field, data[at..at + len].to_vec());
                    at += len;
                }
                _ => panic!("unexpected wire type {wire}"),
            }
        }
        (ints, floats, nested)
    }

    fn ints_or_zero(ints: &BTreeMap<u64, u64>, field: u64) -> u64 {
        ints.get(&field).copied().unwrap_or(0)
    }

    /// A sink that fails every write after `budget` bytes.
    #[derive(Debug)]
    struct Failing {
        inner: std::io::Cursor<Vec<u8>>,
        budget: usize,
    }

    impl Write for Failing {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            if self.inner.get_ref().len() + buf.len() > self.budget {
                return Err(io::Error::new(io::ErrorKind::StorageFull, "disk full"));
            }
            self.inner.write(buf)
        }

        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    impl Seek for Failing {
        fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
            self.inner.seek(pos)
        }
    }

    /// The SDK only logs a failed write; finishing the file must still report it (and so the
    /// run never commits a damaged file).
    #[test]
    fn a_write_that_fails_mid_file_is_reported_when_the_file_finishes() {
        let terrain = default_terrain();
        let meta = BARE_META;
        let mcap = McapConfig {
            grid: 64,
            ..McapConfig::default()
        };
        let sink = Failing {
            inner: std::io::Cursor::new(Vec::new()),
            budget: 2000,
        };
        let label = "full.mcap".to_string();
        let out = TrialMcap::start(
            sink,
            label,
            &meta,
            &terrain,
            &Domain::unit_square(),
            &mcap,
            usize::MAX,
        );
        let e = match out {
            Ok(out) => out.finish_into().unwrap_err(),
            Err(e) => e,
        };
        assert!(e.chain().contains("full.mcap"), "{}", e.chain());
        assert_eq!(
            e.io_error().map(io::Error::kind),
            Some(io::ErrorKind::StorageFull),
            "{}",
            e.chain()
        );
    }

    /// Each file has a context of its own: files written at the same time on other threads
    /// are byte for byte the files written alone.
    #[test]
    fn files_written_in_parallel_equal_files_written_alone() {
        let dir = tempfile::tempdir().unwrap();
        let (alone, _) = write_trial(dir.path(), 2, 5);
        let alone = std::fs::read(alone).unwrap();
        let files: Vec<Vec<u8>> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..3)
                .map(|_| {
                    scope.spawn(|| {
                        let d = tempfile::tempdir().unwrap();
                        let (p, _) = write_trial(d.path(), 2, 5);
                        std::fs::read(p).unwrap()
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for file in files {
            assert_eq!(file, alone);
        }
    }
}
