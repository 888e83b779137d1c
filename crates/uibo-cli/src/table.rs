//! `uibo table`: the summary as a markdown table, paper style (mean ± std per method). The
//! summary is read by [`uibo_io::results::read_summary`].

use uibo_sim::SummaryRow;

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
