//! A field session (what `uibo-node` writes when it stops): the observations and the map in
//! `uibo replay`'s formats (docs/outputs.md), so that every tool that reads a replay folder
//! reads a session, and `uibo-node --resume` starts again from one.
//!
//! - `observations.csv`: `t, x, y, cov_xx, cov_xy, cov_yy, vibration`;
//! - `map.csv`: `x, y, uncertain_mean, uncertain_std` on a `grid × grid` lattice over the
//!   planner's box, x fastest;
//! - `map.mcap`: `/map`, `/observations`, `/path` as `uibo replay` writes them;
//! - `goals.csv`: one row per goal sent ([`GOAL_COLUMNS`], [`GoalRow`]).
//!
//! Each file is written atomically (a temporary file renamed into place).

use std::fs;
use std::path::Path;

use nalgebra::DMatrix;
use uibo_sim::Domain;

use crate::atomic::write_text;
use crate::error::{Context as _, Error, Result, ResultExt as _, csv_error};
use crate::mcap_out::MapGrid;
use crate::replay::{self, FieldData, FieldMap, FieldObservation, PoseSample};
use crate::results::num;

/// The columns of `observations.csv`.
pub const OBSERVATION_COLUMNS: [&str; 7] =
    ["t", "x", "y", "cov_xx", "cov_xy", "cov_yy", "vibration"];

/// The columns of `goals.csv`.
pub const GOAL_COLUMNS: [&str; 11] = [
    "goal",
    "t",
    "x",
    "y",
    "choice",
    "observations",
    "latency_ms",
    "queued_ms",
    "planning_ms",
    "path_risk",
    "outcome",
];

/// One goal the node sent, as a row of `goals.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalRow {
    /// 1, 2, … in sending order.
    pub goal: u64,
    /// Message time of the pose it was planned from (s).
    pub t: f64,
    /// The target (map frame, m).
    pub x: f64,
    /// The target's y.
    pub y: f64,
    /// How it was chosen (`first`, `acquisition`, `most_uncertain`, `outside_exclusions`).
    pub choice: String,
    /// Observations in the GP it was planned on.
    pub observations: usize,
    /// Wall time from the arrival (or the navigation result) that asked for it to its
    /// publication (ms).
    pub latency_ms: f64,
    /// The part of it spent before the plan started (work in progress, observation updates).
    pub queued_ms: f64,
    /// The part spent planning.
    pub planning_ms: f64,
    /// With path-aware safety, the path risk `max_t (m + β sqrt(v))` (empty otherwise).
    pub path_risk: Option<f64>,
    /// How it ended: `reached`, `timed_out`, `failed`, or `open` when the node stopped first.
    pub outcome: String,
}

/// Writes `goals.csv` ([`GOAL_COLUMNS`]) atomically.
pub fn write_goals(path: &Path, goals: &[GoalRow]) -> Result<()> {
    let mut s = GOAL_COLUMNS.join(",");
    s.push('\n');
    for g in goals {
        let risk = g.path_risk.map(num).unwrap_or_default();
        let row = [
            g.goal.to_string(),
            num(g.t),
            num(g.x),
            num(g.y),
            g.choice.clone(),
            g.observations.to_string(),
            num(g.latency_ms),
            num(g.queued_ms),
            num(g.planning_ms),
            risk,
            g.outcome.clone(),
        ];
        s.push_str(&row.join(","));
        s.push('\n');
    }
    write_text(path, &s)
}

/// The cell centres of the session's map: `grid × grid` cells over `bounds`
/// (`[[x_min, x_max], [y_min, y_max]]`), x fastest.
pub fn map_points(bounds: [[f64; 2]; 2], grid: usize) -> Result<DMatrix<f64>> {
    Ok(map_grid(bounds, grid)?.points)
}

fn map_grid(bounds: [[f64; 2]; 2], grid: usize) -> Result<MapGrid> {
    let domain = Domain::new(&[bounds[0][0], bounds[1][0]], &[bounds[0][1], bounds[1][1]])
        .context("the session map's box")?;
    MapGrid::new(&domain, grid)
}

/// Writes the session into `out` (created if needed): the observations, the path `track`
/// (pose estimates, for `map.mcap`'s `/path`), the posterior `mean` and `std` at
/// [`map_points`]`(bounds, grid)`, and the `goals`.
pub fn write_session(
    out: &Path,
    data: &FieldData,
    bounds: [[f64; 2]; 2],
    grid: usize,
    mean: Vec<f64>,
    std: Vec<f64>,
    goals: &[GoalRow],
) -> Result<()> {
    let map_grid = map_grid(bounds, grid)?;
    let cells = map_grid.points.nrows();
    if mean.len() != cells || std.len() != cells {
        return Err(Error::invalid(format!(
            "the session map has {cells} cells but {} means and {} stds",
            mean.len(),
            std.len()
        )));
    }
    let map = FieldMap::new(
        map_grid,
        vec![
            ("uncertain_mean".into(), mean),
            ("uncertain_std".into(), std),
        ],
    );
    fs::create_dir_all(out).io_context("cannot create", out)?;
    replay::write_observations(&out.join("observations.csv"), &data.observations)?;
    replay::write_map_csv(&out.join("map.csv"), &map)?;
    write_goals(&out.join("goals.csv"), goals)?;
    replay::write_map_mcap(&out.join("map.mcap"), &map, data)
}

/// Reads a session's (or a replay's) `observations.csv`. Errors name the file, line and column
/// of a missing column, a value that is not a finite number, or a covariance that is not
/// positive semi-definite.
pub fn read_observations(path: &Path) -> Result<Vec<FieldObservation>> {
    if path.is_dir() {
        return Err(Error::IsADirectory {
            path: path.to_path_buf(),
            expected: "observations.csv",
        });
    }
    let file = fs::File::open(path).io_context("cannot read", path)?;
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(file);
    let headers = reader
        .headers()
        .map_err(|e| csv_error("cannot read the header row of", path, e))?
        .clone();
    let mut index = [0usize; 7];
    for (k, name) in OBSERVATION_COLUMNS.iter().enumerate() {
        index[k] = headers
            .iter()
            .position(|h| h == *name)
            .ok_or_else(|| Error::malformed(path, Some(1), format!("no column {name:?}")))?;
    }
    let mut out = Vec::new();
    for (row, record) in reader.records().enumerate() {
        let record = record.map_err(|e| csv_error("reading", path, e))?;
        let line = Some(row as u64 + 2);
        let mut v = [0.0; 7];
        for (k, name) in OBSERVATION_COLUMNS.iter().enumerate() {
            let text = record.get(index[k]).unwrap_or("");
            v[k] = text
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    Error::malformed(
                        path,
                        line,
                        format!("{name} {text:?} is not a finite number"),
                    )
                })?;
        }
        let [t, x, y, cxx, cxy, cyy, vibration] = v;
        if cxx < 0.0 || cyy < 0.0 || cxx * cyy - cxy * cxy < -1e-12 * (cxx * cyy).abs() {
            return Err(Error::malformed(
                path,
                line,
                format!(
                    "covariance [[{cxx}, {cxy}], [{cxy}, {cyy}]] is not positive semi-definite"
                ),
            ));
        }
        out.push(FieldObservation {
            t,
            pose: PoseSample {
                t,
                x,
                y,
                cov: [cxx, cxy, cyy],
            },
            vibration,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]
    use super::*;
    use crate::replay::PoseTrack;

    fn observations() -> Vec<FieldObservation> {
        (0..20)
            .map(|k| {
                let t = 0.5 * k as f64 + 0.123_456_789;
                FieldObservation {
                    t,
                    pose: PoseSample {
                        t,
                        x: 0.3 * k as f64,
                        y: 1.0 / 3.0 + 0.1 * k as f64,
                        cov: [0.01 + 1e-3 * k as f64, -0.002, 0.02],
                    },
                    vibration: 0.4 + 0.01 * k as f64,
                }
            })
            .collect()
    }

    /// What is written is read back bit for bit, and the map has the cells it says.
    #[test]
    fn a_session_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let obs = observations();
        let data = FieldData {
            observations: obs.clone(),
            track: PoseTrack::new(obs.iter().map(|o| o.pose).collect()),
            ..FieldData::default()
        };
        let bounds = [[0.0, 6.0], [0.0, 3.0]];
        let points = map_points(bounds, 4).unwrap();
        assert_eq!(points.nrows(), 16);
        assert_eq!((points[(1, 0)], points[(1, 1)]), (2.25, 0.375));
        let mean: Vec<f64> = (0..16).map(|k| 0.1 * k as f64).collect();
        let std = vec![0.2; 16];
        let goals = vec![
            GoalRow {
                goal: 1,
                t: 0.123_456_789,
                x: 10.0,
                y: 10.0,
                choice: "first".into(),
                observations: 0,
                latency_ms: 0.25,
                queued_ms: 0.0,
                planning_ms: 0.125,
                path_risk: None,
                outcome: "reached".into(),
            },
            GoalRow {
                goal: 2,
                t: 9.5,
                x: 1.0 / 3.0,
                y: 2.5,
                choice: "acquisition".into(),
                observations: 20,
                latency_ms: 31.5,
                queued_ms: 2.0,
                planning_ms: 29.0,
                path_risk: Some(0.7),
                outcome: "open".into(),
            },
        ];
        write_session(dir.path(), &data, bounds, 4, mean.clone(), std, &goals).unwrap();
        let back = read_observations(&dir.path().join("observations.csv")).unwrap();
        assert_eq!(back, obs);
        let map = fs::read_to_string(dir.path().join("map.csv")).unwrap();
        let lines: Vec<&str> = map.lines().collect();
        assert_eq!(lines[0], "x,y,uncertain_mean,uncertain_std");
        assert_eq!(lines.len(), 17);
        let row5: Vec<f64> = lines[6].split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(row5, [points[(5, 0)], points[(5, 1)], mean[5], 0.2]);
        assert!(dir.path().join("map.mcap").metadata().unwrap().len() > 0);
        let text = fs::read_to_string(dir.path().join("goals.csv")).unwrap();
        let mut reader = csv::Reader::from_reader(text.as_bytes());
        let header: Vec<String> = reader.headers().unwrap().iter().map(String::from).collect();
        assert_eq!(header, GOAL_COLUMNS);
        let rows: Vec<csv::StringRecord> = reader.records().map(|r| r.unwrap()).collect();
        assert_eq!(rows.len(), 2);
        let second: Vec<&str> = rows[1].iter().collect();
        assert_eq!(second[4], "acquisition");
        assert_eq!(second[3].parse::<f64>().unwrap(), 2.5);
        assert_eq!(second[2].parse::<f64>().unwrap(), 1.0 / 3.0, "round trip");
        assert_eq!(second[9].parse::<f64>().unwrap(), 0.7);
        assert_eq!(&rows[0][9], "", "no risk without safety");
        assert_eq!(&rows[0][10], "reached");
        let e = write_session(
            dir.path(),
            &data,
            bounds,
            4,
            vec![0.0; 3],
            vec![0.0; 16],
            &[],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("16 cells") && e.contains("3 means"), "{e}");
    }

    #[test]
    fn bad_observation_files_name_the_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("observations.csv");
        let head = "t,x,y,cov_xx,cov_xy,cov_yy,vibration\n";
        fs::write(
            &p,
            format!("{head}1,2,3,0.1,0,0.1,0.5\n1,2,3,0.1,0,NaN,0.5\n"),
        )
        .unwrap();
        let e = read_observations(&p).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("cov_yy"), "{e}");
        fs::write(&p, format!("{head}1,2,3,0.1,0.5,0.1,0.5\n")).unwrap();
        let e = read_observations(&p).unwrap_err().to_string();
        assert!(
            e.contains("line 2") && e.contains("positive semi-definite"),
            "{e}"
        );
        fs::write(&p, "t,x,y,vibration\n1,2,3,4\n").unwrap();
        let e = read_observations(&p).unwrap_err().to_string();
        assert!(e.contains("cov_xx"), "{e}");
        fs::write(&p, format!("{head}1,2,3\n")).unwrap();
        assert!(read_observations(&p).is_err(), "a short row");
        assert!(read_observations(dir.path()).is_err(), "a directory");
    }
}
