//! `uibo plot`: the paper's Figure 3 from a results folder.
//!
//! - `DIR/figures/paths.svg` (Figure 3a): for one trial (0 unless `--trial K`), the true path of
//!   each DUCB method (every method when the run has no DUCB method) over the true vibration map
//!   of that trial, regenerated from `DIR/config.toml` and drawn as a heat map with a colour
//!   bar; a marker at every iteration's arrival (where observations are taken in the default
//!   `arrival` mode; in `path` mode the observations in between are not in `iterations.csv`),
//!   the common start as a big X, a legend; with GPS-denied localisation its zones are drawn as
//!   white dashed boxes. Only for 2-D domains.
//! - `DIR/figures/vibration.svg` (Figure 3b): the mean experienced vibration per iteration,
//!   mean ± 1 sample std over trials, one curve and band per method. The `vibration` column of
//!   `iterations.csv` is the true vibration at iteration `t` (the mean over that iteration's
//!   observations); what is plotted is, per trial, its running mean over iterations `0..=t`
//!   (the vibration experienced so far, the paper's curve), then mean ± std over trials.
//!
//! With `--png` each figure is also written as PNG. Every file appears atomically. Text is laid
//! out with the embedded DejaVu Sans, so no system font is needed.

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{Context, Result, anyhow, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use uibo_sim::{Experiment, Terrain};

use uibo_io::atomic::{write_atomic_io, write_text};
use uibo_io::config as config_io;
use uibo_io::results::{Iterations, read_iterations};

/// Size in pixels of `paths.svg` (the map and its colour bar).
pub const PATHS_SIZE: (u32, u32) = (900, 760);
/// Size in pixels of `vibration.svg`.
pub const VIBRATION_SIZE: (u32, u32) = (900, 560);
/// Cells per side of the heat map of the true vibration map.
pub const HEATMAP_CELLS: usize = 60;

/// Colours of the methods, in the order they first appear in `iterations.csv` (ColorBrewer
/// Set1, then repeated).
const PALETTE: [RGBColor; 8] = [
    RGBColor(228, 26, 28),
    RGBColor(55, 126, 184),
    RGBColor(77, 175, 74),
    RGBColor(152, 78, 163),
    RGBColor(255, 127, 0),
    RGBColor(166, 86, 40),
    RGBColor(247, 129, 191),
    RGBColor(153, 153, 153),
];

/// The font all text uses (registered once from the embedded DejaVu Sans).
const FONT: &str = "sans-serif";

/// The running mean `r_t = (v_0 + … + v_t) / (t + 1)` of a trial's per-iteration vibrations:
/// the mean vibration experienced up to iteration `t`.
pub fn running_mean(values: &[f64]) -> Vec<f64> {
    let mut sum = 0.0;
    values
        .iter()
        .enumerate()
        .map(|(t, v)| {
            sum += v;
            sum / (t + 1) as f64
        })
        .collect()
}

/// One curve of Figure 3b: per iteration, the mean and sample std over trials of the running
/// mean experienced vibration (only trials that reached that iteration count).
#[derive(Debug, Clone, PartialEq)]
pub struct VibrationCurve {
    /// Method name.
    pub method: String,
    /// `(mean, std)` per iteration.
    pub points: Vec<(f64, f64)>,
}

/// The curves of Figure 3b, one per method, in the order of `iterations.csv`.
pub fn vibration_curves(data: &Iterations) -> Vec<VibrationCurve> {
    data.methods
        .iter()
        .enumerate()
        .map(|(m, method)| {
            let runs: Vec<Vec<f64>> = data
                .runs
                .iter()
                .filter(|((mi, _), _)| *mi == m)
                .map(|(_, rows)| {
                    running_mean(&rows.iter().map(|r| r.vibration).collect::<Vec<_>>())
                })
                .collect();
            let len = runs.iter().map(Vec::len).max().unwrap_or(0);
            let points = (0..len)
                .map(|t| {
                    let at: Vec<f64> = runs.iter().filter_map(|r| r.get(t).copied()).collect();
                    uibo_sim::metrics::mean_std(&at)
                })
                .collect();
            VibrationCurve {
                method: method.clone(),
                points,
            }
        })
        .collect()
}

/// Writes the figures of the results folder `dir` for trial 0; see [`plot_trial`].
#[cfg(test)]
pub fn plot(dir: &Path, png: bool) -> Result<Vec<PathBuf>> {
    plot_trial(dir, png, 0)
}

/// Writes `DIR/figures/paths.svg` for `trial` (2-D domains only) and `DIR/figures/vibration.svg`
/// (and `.png` versions with `png`) from `DIR/config.toml` and `DIR/iterations.csv`; returns the
/// files written.
pub fn plot_trial(dir: &Path, png: bool, trial: usize) -> Result<Vec<PathBuf>> {
    if dir.exists() && !dir.is_dir() {
        bail!("{} is a file, expected a results folder", dir.display());
    }
    if !dir.is_dir() {
        bail!("results folder {} does not exist", dir.display());
    }
    let config_path = dir.join("config.toml");
    let config = config_io::load(&config_path)?
        .check()
        .with_context(|| format!("{}: invalid configuration", config_path.display()))?;
    let domain = config.domain();
    let data = read_iterations(&dir.join("iterations.csv"), domain.dim())?;
    register_font()?;
    let figures = dir.join("figures");
    fs::create_dir_all(&figures).with_context(|| format!("creating {}", figures.display()))?;
    let mut written = Vec::new();

    if domain.dim() == 2 {
        let fig = paths_figure(&config, &data, trial)?;
        let svg = figures.join("paths.svg");
        write_svg(&svg, PATHS_SIZE, |root| draw_paths(root, &fig))?;
        written.push(svg);
        if png {
            let path = figures.join("paths.png");
            write_png(&path, PATHS_SIZE, |root| draw_paths(root, &fig))?;
            written.push(path);
        }
    }

    let curves = vibration_curves(&data);
    let trials = data
        .runs
        .keys()
        .map(|k| k.1)
        .collect::<std::collections::BTreeSet<_>>()
        .len();
    let svg = figures.join("vibration.svg");
    write_svg(&svg, VIBRATION_SIZE, |root| {
        draw_vibration(root, &curves, trials)
    })?;
    written.push(svg);
    if png {
        let path = figures.join("vibration.png");
        write_png(&path, VIBRATION_SIZE, |root| {
            draw_vibration(root, &curves, trials)
        })?;
        written.push(path);
    }
    Ok(written)
}

fn register_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
    });
    if ok {
        Ok(())
    } else {
        bail!("the embedded DejaVu Sans font could not be loaded")
    }
}

fn drawing<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing the figure: {e}")
}

fn colour(method: usize) -> RGBColor {
    PALETTE[method % PALETTE.len()]
}

fn label(method: &str) -> String {
    method.to_uppercase()
}

/// Everything Figure 3a draws.
struct PathsFigure {
    trial: usize,
    x: (f64, f64),
    y: (f64, f64),
    /// `HEATMAP_CELLS²` values, first coordinate fastest.
    cells: Vec<f64>,
    range: (f64, f64),
    start: (f64, f64),
    paths: Vec<TruePath>,
    /// GPS-denied zones `(lower, upper)` in the first two coordinates.
    zones: Vec<((f64, f64), (f64, f64))>,
}

/// Whether `method` is a DUCB method (the paper's or a localisation-aware one).
fn is_ducb(method: &str) -> bool {
    uibo_sim::MethodSpec::parse(method)
        .is_ok_and(|m| m.acquisition == uibo_core::planner::AcquisitionKind::Ducb)
}

/// One method's true path in the trial of Figure 3a.
struct TruePath {
    /// Index of the method (its colour).
    method: usize,
    name: String,
    /// True positions on arrival, iteration by iteration.
    points: Vec<(f64, f64)>,
}

fn paths_figure(config: &Experiment, data: &Iterations, trial: usize) -> Result<PathsFigure> {
    let domain = config.domain();
    let (x, y) = match domain.bounds()[..] {
        [x, y] => (x, y),
        _ => bail!("the paths figure needs a 2-D domain"),
    };
    let any_ducb = data.methods.iter().any(|m| is_ducb(m));
    let mut paths = Vec::new();
    for (m, name) in data.methods.iter().enumerate() {
        if any_ducb && !is_ducb(name) {
            continue;
        }
        if let Some(rows) = data.runs.get(&(m, trial)) {
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .map(|r| (r.true_in_world[0], r.true_in_world[1]))
                .collect();
            paths.push(TruePath {
                method: m,
                name: name.clone(),
                points: pts,
            });
        }
    }
    if paths.is_empty() {
        let trials: std::collections::BTreeSet<usize> = data.runs.keys().map(|k| k.1).collect();
        bail!(
            "trial {trial} is not in iterations.csv (trials there: {})",
            trials
                .iter()
                .map(|t| t.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let start = uibo_sim::trial::start(config, trial)?;
    let start = (start[0], start[1]);
    for TruePath { name, points, .. } in &paths {
        let Some(&first) = points.first() else {
            continue;
        };
        let scale = (x.1 - x.0).abs().max((y.1 - y.0).abs()).max(1e-300);
        if ((first.0 - start.0).abs().max((first.1 - start.1).abs())) > 1e-9 * scale {
            bail!(
                "{name} trial {trial} starts at ({}, {}) in iterations.csv but config.toml puts the start at ({}, {}): the folder's config.toml is not the one of this run",
                first.0,
                first.1,
                start.0,
                start.1
            );
        }
    }
    let terrain = uibo_sim::trial::terrain(config, trial)?;
    let n = HEATMAP_CELLS;
    let mut cells = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let px = x.0 + (x.1 - x.0) * (i as f64 + 0.5) / n as f64;
            let py = y.0 + (y.1 - y.0) * (j as f64 + 0.5) / n as f64;
            cells.push(terrain.value(&[px, py]));
        }
    }
    let lo = cells.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = cells.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !(lo.is_finite() && hi.is_finite()) {
        bail!("trial {trial}: the regenerated terrain is not finite");
    }
    let range = if hi > lo {
        (lo, hi)
    } else {
        (lo - 0.5, lo + 0.5)
    };
    let zones = match config.localisation_model() {
        uibo_sim::localisation::LocalisationModel::GpsDenied { zones, .. } => zones
            .iter()
            .map(|z| ((z.lower[0], z.lower[1]), (z.upper[0], z.upper[1])))
            .collect(),
        uibo_sim::localisation::LocalisationModel::Isotropic { .. } => Vec::new(),
    };
    Ok(PathsFigure {
        trial,
        x,
        y,
        cells,
        range,
        start,
        paths,
        zones,
    })
}

fn heat(v: f64, (lo, hi): (f64, f64)) -> RGBColor {
    ViridisRGB::get_color_normalized(v.clamp(lo, hi), lo, hi)
}

fn draw_paths<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, fig: &PathsFigure) -> Result<()> {
    root.fill(&WHITE).map_err(drawing)?;
    let (w, _) = root.dim_in_pixel();
    let (main, bar) = root.split_horizontally(w.saturating_sub(120));
    let mut chart = ChartBuilder::on(&main)
        .caption(
            format!(
                "Trial {}: true paths over the true vibration map",
                fig.trial
            ),
            (FONT, 20),
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(fig.x.0..fig.x.1, fig.y.0..fig.y.1)
        .map_err(drawing)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x")
        .y_desc("y")
        .label_style((FONT, 14))
        .draw()
        .map_err(drawing)?;

    let n = HEATMAP_CELLS;
    let (dx, dy) = (
        (fig.x.1 - fig.x.0) / n as f64,
        (fig.y.1 - fig.y.0) / n as f64,
    );
    chart
        .draw_series(fig.cells.iter().enumerate().map(|(k, v)| {
            let (i, j) = ((k % n) as f64, (k / n) as f64);
            let a = (fig.x.0 + i * dx, fig.y.0 + j * dy);
            let b = (fig.x.0 + (i + 1.0) * dx, fig.y.0 + (j + 1.0) * dy);
            Rectangle::new([a, b], heat(*v, fig.range).filled())
        }))
        .map_err(drawing)?;

    for (k, &(lo, hi)) in fig.zones.iter().enumerate() {
        let outline = [
            (lo.0, lo.1),
            (hi.0, lo.1),
            (hi.0, hi.1),
            (lo.0, hi.1),
            (lo.0, lo.1),
        ];
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [lo, hi],
                WHITE.mix(0.18).filled(),
            )))
            .map_err(drawing)?;
        let series = chart
            .draw_series(DashedLineSeries::new(outline, 8, 5, WHITE.stroke_width(2)))
            .map_err(drawing)?;
        if k == 0 {
            series.label("GPS-denied zone").legend(|(x, y)| {
                Rectangle::new(
                    [(x, y - 5), (x + 20, y + 5)],
                    BLACK.mix(0.4).stroke_width(1),
                )
            });
        }
    }

    for TruePath {
        method,
        name,
        points: pts,
    } in &fig.paths
    {
        let c = colour(*method);
        // Segment by segment: the bitmap backend joins a wide polyline with mitre joins, which
        // spike far out of the chart where a path turns back on itself (many short moves).
        let segments = |style: ShapeStyle| {
            pts.windows(2)
                .map(move |w| PathElement::new(vec![w[0], w[1]], style))
        };
        // A white halo keeps every colour readable over any part of the map.
        chart
            .draw_series(segments(WHITE.stroke_width(5)))
            .map_err(drawing)?;
        chart
            .draw_series(segments(c.stroke_width(2)))
            .map_err(drawing)?
            .label(label(name))
            .legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (20, 0)], c.stroke_width(2))
                    + Circle::new((10, 0), 4, c.filled())
            });
        chart
            .draw_series(pts.iter().map(|p| {
                EmptyElement::at(*p)
                    + Circle::new((0, 0), 5, WHITE.filled())
                    + Circle::new((0, 0), 4, c.filled())
            }))
            .map_err(drawing)?;
    }
    chart
        .draw_series(std::iter::once(
            EmptyElement::at(fig.start)
                + Cross::new((0, 0), 12, WHITE.stroke_width(7))
                + Cross::new((0, 0), 12, BLACK.stroke_width(4)),
        ))
        .map_err(drawing)?
        .label("start")
        .legend(|(x, y)| Cross::new((x + 10, y), 6, BLACK.stroke_width(3)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 14))
        .draw()
        .map_err(drawing)?;

    // Colour bar.
    let (lo, hi) = fig.range;
    let mut cb = ChartBuilder::on(&bar)
        .margin_top(44)
        .margin_bottom(57)
        .margin_right(8)
        .right_y_label_area_size(70)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(drawing)?;
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc("true vibration")
        .label_style((FONT, 13))
        .draw()
        .map_err(drawing)?;
    let steps = 100;
    cb.draw_series((0..steps).map(|k| {
        let a = lo + (hi - lo) * k as f64 / steps as f64;
        let b = lo + (hi - lo) * (k + 1) as f64 / steps as f64;
        Rectangle::new(
            [(0.0, a), (1.0, b)],
            heat(0.5 * (a + b), fig.range).filled(),
        )
    }))
    .map_err(drawing)?;
    root.present().map_err(drawing)?;
    Ok(())
}

fn draw_vibration<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    curves: &[VibrationCurve],
    trials: usize,
) -> Result<()> {
    root.fill(&WHITE).map_err(drawing)?;
    let len = curves.iter().map(|c| c.points.len()).max().unwrap_or(0);
    let finite = |v: f64| v.is_finite().then_some(v);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (m, s) in curves.iter().flat_map(|c| &c.points) {
        if let (Some(m), Some(s)) = (finite(*m), finite(*s)) {
            lo = lo.min(m - s);
            hi = hi.max(m + s);
        }
    }
    if !(lo.is_finite() && hi.is_finite()) {
        (lo, hi) = (0.0, 1.0);
    }
    let pad = if hi > lo { 0.05 * (hi - lo) } else { 0.5 };
    let x_max = (len.saturating_sub(1)).max(1) as f64;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("Mean experienced vibration (mean ± 1 std over {trials} trials)"),
            (FONT, 20),
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..x_max, (lo - pad)..(hi + pad))
        .map_err(drawing)?;
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .bold_line_style(RGBColor(225, 225, 225))
        .x_labels(12)
        .x_label_formatter(&|t| {
            // Iterations are integers: no label at fractional ticks of short runs.
            if (t - t.round()).abs() < 1e-9 {
                format!("{:.0}", t.round())
            } else {
                String::new()
            }
        })
        .x_desc("iteration")
        .y_desc("mean experienced vibration")
        .label_style((FONT, 14))
        .draw()
        .map_err(drawing)?;
    for (m, curve) in curves.iter().enumerate() {
        let c = colour(m);
        let ok: Vec<(f64, f64, f64)> = curve
            .points
            .iter()
            .enumerate()
            .filter(|(_, (mean, sd))| mean.is_finite() && sd.is_finite())
            .map(|(t, (mean, sd))| (t as f64, *mean, *sd))
            .collect();
        let band: Vec<(f64, f64)> = ok
            .iter()
            .map(|(t, mean, sd)| (*t, mean + sd))
            .chain(ok.iter().rev().map(|(t, mean, sd)| (*t, mean - sd)))
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(band, c.mix(0.18).filled())))
            .map_err(drawing)?;
        chart
            .draw_series(LineSeries::new(
                ok.iter().map(|(t, mean, _)| (*t, *mean)),
                c.stroke_width(2),
            ))
            .map_err(drawing)?
            .label(label(&curve.method))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 14))
        .draw()
        .map_err(drawing)?;
    root.present().map_err(drawing)?;
    Ok(())
}

fn write_svg(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(DrawingArea<SVGBackend, Shift>) -> Result<()>,
) -> Result<()> {
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        draw(root).with_context(|| format!("drawing {}", path.display()))?;
    }
    Ok(write_text(path, &text)?)
}

fn write_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(DrawingArea<BitMapBackend, Shift>) -> Result<()>,
) -> Result<()> {
    let (w, h) = size;
    let mut rgb = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        draw(root).with_context(|| format!("drawing {}", path.display()))?;
    }
    let mut bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut bytes, w, h);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder
            .write_header()
            .with_context(|| format!("encoding {}", path.display()))?;
        writer
            .write_image_data(&rgb)
            .with_context(|| format!("encoding {}", path.display()))?;
        writer
            .finish()
            .with_context(|| format!("encoding {}", path.display()))?;
    }
    Ok(write_atomic_io(path, |w| w.write_all(&bytes))?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use uibo_io::results::{Format, IterationRow};

    fn tiny_run(out: &Path, methods: &[&str]) {
        let config = config_io::resolve(&config_io::Overrides {
            trials: Some(2),
            iterations: Some(4),
            seed: Some(3),
            methods: Some(methods.iter().map(|m| m.to_string()).collect()),
            ..Default::default()
        })
        .unwrap();
        let options = uibo_io::run::RunOptions {
            out: out.to_path_buf(),
            formats: vec![Format::Csv],
            resume: false,
            shard: None,
            jobs: Some(1),
        };
        uibo_io::run::run(config, &options, &|_, _| {}).unwrap();
    }

    /// A folder with the default config and a hand-written `iterations.csv`.
    fn hand_folder(csv: &str) -> tempfile::TempDir {
        let tmp = tempfile::tempdir().unwrap();
        let config = config_io::to_toml(&uibo_sim::ExperimentConfig::default()).unwrap();
        fs::write(tmp.path().join("config.toml"), config).unwrap();
        fs::write(tmp.path().join("iterations.csv"), csv).unwrap();
        tmp
    }

    const HEADER: &str = "method,trial,iteration,target_x,target_y,true_x,true_y,estimate_x,estimate_y,observation,vibration,distance";

    fn err(dir: &Path) -> String {
        format!("{:#}", plot(dir, false).unwrap_err())
    }

    #[test]
    fn paths_of_a_gps_denied_run_draw_the_zones_and_the_aware_ducb_method() {
        let tmp = tempfile::tempdir().unwrap();
        let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let config = config_io::resolve(&config_io::Overrides {
            config: Some(repo.join("experiments/gps-degraded.toml")),
            trials: Some(1),
            iterations: Some(3),
            methods: Some(vec![
                "uibo-ducb".into(),
                "uibo-ducb-aware".into(),
                "uibo-es-aware".into(),
            ]),
            ..Default::default()
        })
        .unwrap();
        let zones = match config.localisation_model() {
            uibo_sim::localisation::LocalisationModel::GpsDenied { zones, .. } => zones.clone(),
            other => panic!("gps-degraded.toml is not GPS-denied: {other:?}"),
        };
        let options = uibo_io::run::RunOptions {
            out: tmp.path().to_path_buf(),
            formats: vec![Format::Csv],
            resume: false,
            shard: None,
            jobs: Some(1),
        };
        uibo_io::run::run(config.clone(), &options, &|_, _| {}).unwrap();
        let data = read_iterations(&tmp.path().join("iterations.csv"), 2).unwrap();
        let fig = paths_figure(&config, &data, 0).unwrap();
        let drawn: Vec<_> = fig
            .zones
            .iter()
            .map(|&(lo, hi)| (vec![lo.0, lo.1], vec![hi.0, hi.1]))
            .collect();
        let want: Vec<_> = zones
            .iter()
            .map(|z| (z.lower.clone(), z.upper.clone()))
            .collect();
        assert_eq!(drawn, want);
        let names: Vec<&str> = fig.paths.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(
            names,
            ["uibo-ducb", "uibo-ducb-aware"],
            "the DUCB methods only"
        );
        plot(tmp.path(), false).unwrap();
        let svg = fs::read_to_string(tmp.path().join("figures/paths.svg")).unwrap();
        assert!(svg.contains("GPS-denied zone") && svg.contains("UIBO-DUCB-AWARE"));
    }

    #[test]
    fn svgs_have_a_curve_per_method_and_pngs_are_png() {
        let tmp = tempfile::tempdir().unwrap();
        let methods = ["bo-ducb", "uibo-ducb", "uibo-es"];
        tiny_run(tmp.path(), &methods);
        let written = plot(tmp.path(), false).unwrap();
        let figures = tmp.path().join("figures");
        assert_eq!(
            written,
            vec![figures.join("paths.svg"), figures.join("vibration.svg")]
        );
        let paths = fs::read_to_string(figures.join("paths.svg")).unwrap();
        let vibration = fs::read_to_string(figures.join("vibration.svg")).unwrap();
        for svg in [&paths, &vibration] {
            assert!(svg.starts_with("<svg"), "{}", &svg[..60.min(svg.len())]);
            assert!(svg.trim_end().ends_with("</svg>"));
        }
        // Paths: the DUCB methods only, each a halo and a line; the ES method is not drawn.
        assert!(paths.contains("BO-DUCB") && paths.contains("UIBO-DUCB"));
        assert!(!paths.contains("UIBO-ES") && paths.contains("start"));
        assert!(paths.matches("<polyline").count() >= 4);
        assert!(paths.matches("<rect").count() >= HEATMAP_CELLS * HEATMAP_CELLS);
        // Vibration: a band (polygon) and a line per method.
        for m in methods {
            assert!(vibration.contains(&m.to_uppercase()), "{m}");
        }
        assert!(vibration.matches("<polyline").count() >= methods.len());
        assert!(vibration.matches("<polygon").count() >= methods.len());
        assert!(!figures.join("paths.png").exists());

        let written = plot_trial(tmp.path(), true, 1).unwrap();
        assert_eq!(written.len(), 4);
        for name in ["paths.png", "vibration.png"] {
            let bytes = fs::read(figures.join(name)).unwrap();
            assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{name}");
        }
        // No temporary files left behind.
        for e in fs::read_dir(&figures).unwrap().flatten() {
            assert!(!e.file_name().to_string_lossy().contains(".tmp-"));
        }
        let e = format!("{:#}", plot_trial(tmp.path(), false, 7).unwrap_err());
        assert!(e.contains("trial 7") && e.contains("0, 1"), "{e}");
    }

    #[test]
    fn running_mean_and_curves_are_over_trials() {
        assert_eq!(running_mean(&[2.0, 4.0, 0.0]), vec![2.0, 3.0, 2.0]);
        let row = |v: f64| IterationRow {
            true_in_world: vec![0.0, 0.0],
            vibration: v,
        };
        let mut data = Iterations {
            methods: vec!["a".into()],
            ..Default::default()
        };
        data.runs.insert((0, 0), vec![row(1.0), row(3.0)]);
        data.runs.insert((0, 1), vec![row(3.0), row(5.0)]);
        let c = vibration_curves(&data);
        assert_eq!(c.len(), 1);
        // Running means: trial 0 → 1, 2; trial 1 → 3, 4. Mean 2, 3; sample std √2, √2.
        let s = 2f64.sqrt();
        assert_eq!(c[0].points, vec![(2.0, s), (3.0, s)]);
    }

    #[test]
    fn a_hand_written_csv_is_read_by_run() {
        let csv = format!(
            "{HEADER}\nbo-ducb,0,0,0.5,0.5,0.5,0.5,0.5,0.5,3,3.1,0\nbo-ducb,0,1,0.6,0.6,0.61,0.6,0.6,0.6,2,2.5,0.1\nuibo-ducb,0,0,0.5,0.5,0.5,0.5,0.5,0.5,3,3.1,0\n"
        );
        let tmp = hand_folder(&csv);
        let data = read_iterations(&tmp.path().join("iterations.csv"), 2).unwrap();
        assert_eq!(data.methods, vec!["bo-ducb", "uibo-ducb"]);
        assert_eq!(data.runs[&(0, 0)].len(), 2);
        assert_eq!(data.runs[&(0, 0)][1].true_in_world, vec![0.61, 0.6]);
        assert_eq!(data.runs[&(0, 0)][1].vibration, 2.5);
        // The start in that CSV is not the config's start for trial 0.
        let e = err(tmp.path());
        assert!(e.contains("config.toml"), "{e}");
    }

    #[test]
    fn bad_input_is_an_error_naming_the_file_and_line() {
        let tmp = tempfile::tempdir().unwrap();
        let missing = tmp.path().join("nope");
        assert!(err(&missing).contains("nope"));

        let good = "bo-ducb,0,0,0.5,0.5,0.5,0.5,0.5,0.5,3,3.1,0";
        let cases = [
            // garbled number
            (
                format!("{HEADER}\n{good}\nbo-ducb,0,1,0.6,0.6,x!,0.6,0.6,0.6,2,2.5,0.1\n"),
                "line 3",
            ),
            // truncated last line
            (format!("{HEADER}\n{good}\nbo-ducb,0,1,0.6,0.6"), "line 3"),
            // iterations out of order
            (
                format!("{HEADER}\n{good}\nbo-ducb,0,2,0.6,0.6,0.6,0.6,0.6,0.6,2,2.5,0.1\n"),
                "line 3",
            ),
            // negative trial
            (
                format!("{HEADER}\n{good}\nbo-ducb,-1,0,0.6,0.6,0.6,0.6,0.6,0.6,2,2.5,0.1\n"),
                "line 3",
            ),
            // wrong header
            (format!("method,trial,iteration\n{good}\n"), "line 1"),
            // header only
            (format!("{HEADER}\n"), "no rows"),
            // empty file
            (String::new(), "line 1"),
        ];
        for (csv, want) in cases {
            let dir = hand_folder(&csv);
            let e = err(dir.path());
            assert!(
                e.contains("iterations.csv") && e.contains(want),
                "{want}: {e}"
            );
        }

        // No iterations.csv (an MCAP-only run), and no config.toml.
        let dir = hand_folder("");
        fs::remove_file(dir.path().join("iterations.csv")).unwrap();
        assert!(err(dir.path()).contains("iterations.csv"));
        fs::remove_file(dir.path().join("config.toml")).unwrap();
        assert!(err(dir.path()).contains("config.toml"));
        // A garbled config.toml.
        fs::write(dir.path().join("config.toml"), "trials = [").unwrap();
        assert!(err(dir.path()).contains("config.toml"));
    }
}
