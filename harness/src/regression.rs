//! The nightly accuracy regression check: today's summaries against a committed baseline, metric by metric,
//! with a tolerance per metric. A metric regresses when it moves the wrong way by more than its tolerance;
//! improvements and new entries are reported, not failed.

use crate::summary::Summary;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write;

/// The metrics the nightly report tracks, their direction and default tolerance.
pub const METRICS: [(&str, bool, f64); 6] = [
    // (name, higher is better, tolerance in the metric's unit)
    ("add_15", true, 0.02),
    ("adds_15", true, 0.02),
    ("auc_add", true, 0.02),
    ("median_add_mm", false, 0.5),
    ("relocalizations", false, 0.0),
    ("jitter_mm", false, 0.3),
];

/// The value of a tracked metric in a summary.
pub fn metric(s: &Summary, name: &str) -> f64 {
    match name {
        "add_15" => s.add_below[2],
        "adds_15" => s.adds_below[2],
        "auc_add" => s.auc_add,
        "median_add_mm" => s.median_add_mm,
        "relocalizations" => s.relocalizations as f64,
        "jitter_mm" => s.jitter_mm,
        _ => f64::NAN,
    }
}

/// `results/baseline.json`: per `method/mode/object`, the tracked metrics; and per metric, its tolerance.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Baseline {
    /// When and how the baseline was made.
    pub note: String,
    /// Tolerance per metric (defaults from [`METRICS`] when absent).
    pub tolerances: BTreeMap<String, f64>,
    /// `"method/mode/object"` → metric → value.
    pub entries: BTreeMap<String, BTreeMap<String, f64>>,
}

fn key(s: &Summary) -> String {
    format!("{}/{}/{}", s.method, s.mode, s.object)
}

impl Baseline {
    /// A baseline holding today's values, with the default tolerances.
    pub fn from_summaries(summaries: &[Summary], note: &str) -> Self {
        let tolerances = METRICS.iter().map(|(n, _, t)| (n.to_string(), *t)).collect();
        let entries = summaries
            .iter()
            .map(|s| {
                (
                    key(s),
                    METRICS.iter().map(|(n, _, _)| (n.to_string(), metric(s, n))).collect(),
                )
            })
            .collect();
        Baseline {
            note: note.into(),
            tolerances,
            entries,
        }
    }
}

/// One compared metric.
#[derive(Debug, Clone, Serialize)]
pub struct Delta {
    /// `method/mode/object`.
    pub key: String,
    /// Metric name.
    pub metric: String,
    /// Baseline value (None: new entry).
    pub baseline: Option<f64>,
    /// Today's value.
    pub today: f64,
    /// Regressed beyond its tolerance.
    pub regressed: bool,
}

/// Compares today's summaries with the baseline.
pub fn compare(today: &[Summary], base: &Baseline) -> Vec<Delta> {
    let mut out = Vec::new();
    for s in today {
        let k = key(s);
        for (name, higher_better, default_tol) in METRICS {
            let v = metric(s, name);
            let b = base.entries.get(&k).and_then(|m| m.get(name)).copied();
            let tol = base.tolerances.get(name).copied().unwrap_or(default_tol);
            let regressed = match b {
                Some(b) if higher_better => v < b - tol,
                Some(b) => v > b + tol,
                None => false,
            };
            out.push(Delta {
                key: k.clone(),
                metric: name.into(),
                baseline: b,
                today: v,
                regressed,
            });
        }
    }
    out
}

/// The dated Markdown report of a comparison; `code` (a line naming the code behind the runs) goes under the verdict.
pub fn report_md(date: &str, deltas: &[Delta], code: &str) -> String {
    let n_reg = deltas.iter().filter(|d| d.regressed).count();
    let mut out = format!(
        "# Nightly accuracy report — {date}\n\n**{}** ({n_reg} regressed metrics of {}).\n\n{code}\n\n| track | metric | baseline | today | Δ | |\n|---|---|---|---|---|---|\n",
        if n_reg == 0 { "PASS" } else { "REGRESSION" },
        deltas.len()
    );
    for d in deltas {
        let (b, delta) = match d.baseline {
            Some(b) => (format!("{b:.3}"), format!("{:+.3}", d.today - b)),
            None => ("new".into(), "".into()),
        };
        let _ = writeln!(
            out,
            "| {} | {} | {b} | {:.3} | {delta} | {} |",
            d.key,
            d.metric,
            d.today,
            if d.regressed { "**regressed**" } else { "" }
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(add15: f64, relocs: usize) -> Summary {
        crate::summary::test_summary("rgbd", "o", add15, relocs)
    }

    #[test]
    fn regressions_beyond_tolerance_only() {
        let base = Baseline::from_summaries(&[s(0.90, 1)], "test");
        assert!(
            compare(&[s(0.89, 1)], &base).iter().all(|d| !d.regressed),
            "within 0.02"
        );
        let d = compare(&[s(0.85, 2)], &base);
        let reg: Vec<&str> = d.iter().filter(|d| d.regressed).map(|d| d.metric.as_str()).collect();
        assert_eq!(reg, ["add_15", "adds_15", "relocalizations"]);
        assert!(report_md("2026-12-14", &d, "Code: x.").contains("REGRESSION"));
        assert!(
            compare(&[s(0.99, 0)], &base).iter().all(|d| !d.regressed),
            "improvements pass"
        );
    }
}
