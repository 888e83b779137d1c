//! The CSV side of a results folder: output formats, the columns of `iterations.csv` and
//! `summary.csv`, number formatting, and reading a summary back.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;
use std::str::FromStr;

use crate::error::{Error, Result, csv_error};
use uibo_sim::SummaryRow;

/// What `uibo run` writes besides `config.toml`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// `iterations.csv` and `summary.csv`.
    Csv,
    /// One Foxglove-ready MCAP file per (method, trial).
    Mcap,
}

impl Format {
    /// Every format, in the order of their names.
    pub const ALL: [Format; 2] = [Format::Csv, Format::Mcap];

    /// The name used on the command line, in Python and in configuration: `csv`, `mcap`.
    pub fn name(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Mcap => "mcap",
        }
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An output format name that is none of [`Format::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown format {given:?}: expected \"csv\" or \"mcap\"")]
pub struct UnknownFormat {
    /// The name given.
    pub given: String,
}

impl FromStr for Format {
    type Err = UnknownFormat;

    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        Format::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| UnknownFormat {
                given: s.to_owned(),
            })
    }
}

/// Formats a float for CSV: the shortest decimal that round-trips, `NaN` for NaN.
pub fn num(v: f64) -> String {
    format!("{v}")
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

/// Reads `DIR/summary.csv`.
pub fn read_summary(dir: &Path) -> Result<Vec<SummaryRow>> {
    if dir.is_file() {
        return Err(Error::invalid(format!(
            "{} is a file, expected a results folder",
            dir.display()
        )));
    }
    let path = dir.join("summary.csv");
    let mut reader = csv::Reader::from_path(&path).map_err(|e| csv_error("opening", &path, e))?;
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| csv_error("reading", &path, e))?
        .iter()
        .map(String::from)
        .collect();
    if header != SUMMARY_HEADER {
        return Err(Error::malformed(
            &path,
            Some(1),
            format!("unexpected header {header:?}; expected {SUMMARY_HEADER:?}"),
        ));
    }
    let mut rows = Vec::new();
    for (i, rec) in reader.records().enumerate() {
        let line = i as u64 + 2;
        let rec = rec.map_err(|e| csv_error("reading", &path, e))?;
        let f = |k: usize| -> Result<f64> {
            rec.get(k).unwrap_or("").parse::<f64>().map_err(|_| {
                Error::malformed(
                    &path,
                    Some(line),
                    format!("column {}: not a number", SUMMARY_HEADER[k]),
                )
            })
        };
        let trials = rec
            .get(1)
            .unwrap_or("")
            .parse::<usize>()
            .map_err(|_| Error::malformed(&path, Some(line), "column trials: not a count"))?;
        rows.push(SummaryRow {
            method: rec.get(0).unwrap_or("").to_string(),
            trials,
            rmse: (f(2)?, f(3)?),
            wrmse: (f(4)?, f(5)?),
            distance: (f(6)?, f(7)?),
            relative_vibration: (f(8)?, f(9)?),
            mean_vibration: (f(10)?, f(11)?),
        });
    }
    Ok(rows)
}

/// One row of `iterations.csv`, as far as the figures need it.
#[derive(Debug, Clone, PartialEq)]
pub struct IterationRow {
    /// The true position on arrival.
    pub true_in_world: Vec<f64>,
    /// The true vibration at this iteration.
    pub vibration: f64,
}

/// `iterations.csv` grouped by run: methods in order of first appearance, and the rows of each
/// (method index, trial) in iteration order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Iterations {
    /// Method names.
    pub methods: Vec<String>,
    /// `(method index, trial)` → rows, iteration `t` at index `t`.
    pub runs: BTreeMap<(usize, usize), Vec<IterationRow>>,
}

/// Reads `DIR/iterations.csv` for a `dim`-dimensional domain: the header must be exactly the
/// one `uibo run` writes, every (method, trial) must list iterations 0, 1, 2, … in order, and
/// every number must parse. Errors name the file and line.
pub fn read_iterations(path: &Path, dim: usize) -> Result<Iterations> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_path(path)
        .map_err(|e| csv_error("opening (was the run made with --format csv?)", path, e))?;
    let expected = iterations_header(dim);
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| csv_error("reading the header of", path, e))?
        .iter()
        .map(String::from)
        .collect();
    if header != expected {
        return Err(Error::malformed(
            path,
            Some(1),
            format!(
                "unexpected header {:?}; expected {:?}",
                header.join(","),
                expected.join(",")
            ),
        ));
    }
    let col = |name: &str| expected.iter().position(|h| h == name).unwrap_or(0);
    let true_start = 3 + dim;
    let vibration_col = col("vibration");
    let mut out = Iterations::default();
    for (i, rec) in reader.records().enumerate() {
        let line = i as u64 + 2;
        let rec = rec.map_err(|e| csv_error("reading", path, e))?;
        let field = |k: usize| rec.get(k).unwrap_or("");
        let number = |k: usize| -> Result<f64> {
            field(k).trim().parse::<f64>().map_err(|_| {
                Error::malformed(
                    path,
                    Some(line),
                    format!("column {}: {:?} is not a number", expected[k], field(k)),
                )
            })
        };
        let count = |k: usize| -> Result<usize> {
            field(k).trim().parse::<usize>().map_err(|_| {
                Error::malformed(
                    path,
                    Some(line),
                    format!(
                        "column {}: {:?} is not a non-negative integer",
                        expected[k],
                        field(k)
                    ),
                )
            })
        };
        let method = field(0).to_string();
        if method.is_empty() {
            return Err(Error::malformed(path, Some(line), "column method: empty"));
        }
        let trial = count(1)?;
        let iteration = count(2)?;
        let true_in_world = (true_start..true_start + dim)
            .map(number)
            .collect::<Result<Vec<f64>>>()?;
        let vibration = number(vibration_col)?;
        let m = match out.methods.iter().position(|n| *n == method) {
            Some(m) => m,
            None => {
                out.methods.push(method.clone());
                out.methods.len() - 1
            }
        };
        let rows = out.runs.entry((m, trial)).or_default();
        if iteration != rows.len() {
            return Err(Error::malformed(
                path,
                Some(line),
                format!(
                    "{method} trial {trial} iteration {iteration}, expected iteration {}",
                    rows.len()
                ),
            ));
        }
        rows.push(IterationRow {
            true_in_world,
            vibration,
        });
    }
    if out.runs.is_empty() {
        return Err(Error::malformed(path, None, "no rows after the header"));
    }
    Ok(out)
}
