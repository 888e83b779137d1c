//! `uibo table`: the summary as a markdown table, paper style (mean ± std per method).

use std::path::Path;

use anyhow::{Context, Result, bail};
use uibo_sim::SummaryRow;

use crate::run::SUMMARY_HEADER;

/// The markdown table of a summary, with the paper's columns and mean vibration.
pub fn markdown(summary: &[SummaryRow]) -> String {
    let mut s = String::from(
        "| Method | RMSE | WRMSE | Distance travelled | Relative vibration | Mean vibration |\n|---|---|---|---|---|---|\n",
    );
    for r in summary {
        let pm = |(m, sd): (f64, f64)| format!("{m:.2} ± {sd:.2}");
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            r.method.to_uppercase(),
            pm(r.rmse),
            pm(r.wrmse),
            pm(r.distance),
            pm(r.relative_vibration),
            pm(r.mean_vibration)
        ));
    }
    s
}

/// Reads `DIR/summary.csv`.
pub fn read_summary(dir: &Path) -> Result<Vec<SummaryRow>> {
    if dir.is_file() {
        anyhow::bail!("{} is a file, expected a results folder", dir.display());
    }
    let path = dir.join("summary.csv");
    let mut reader =
        csv::Reader::from_path(&path).with_context(|| format!("opening {}", path.display()))?;
    let header: Vec<String> = reader
        .headers()
        .with_context(|| format!("reading {}", path.display()))?
        .iter()
        .map(String::from)
        .collect();
    if header != SUMMARY_HEADER {
        bail!(
            "{}: unexpected header {:?}; expected {:?}",
            path.display(),
            header,
            SUMMARY_HEADER
        );
    }
    let mut rows = Vec::new();
    for (i, rec) in reader.records().enumerate() {
        let line = i + 2;
        let rec = rec.with_context(|| format!("{} line {line}", path.display()))?;
        let f = |k: usize| -> Result<f64> {
            rec.get(k).unwrap_or("").parse::<f64>().with_context(|| {
                format!(
                    "{} line {line}, column {}: not a number",
                    path.display(),
                    SUMMARY_HEADER[k]
                )
            })
        };
        let trials = rec.get(1).unwrap_or("").parse::<usize>().with_context(|| {
            format!("{} line {line}, column trials: not a count", path.display())
        })?;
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
