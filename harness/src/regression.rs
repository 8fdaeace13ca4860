//! The nightly accuracy regression check: today's summaries against a committed baseline, metric by metric,
//! with a tolerance per metric. A metric regresses when it moves the wrong way by more than its tolerance;
//! improvements and new entries are reported, not failed.
//!
//! Entries are keyed by the data they were tracked on: `twin/<method>/<mode>/<object>` (the twin's videos pooled)
//! and `real/<method>/<mode>/<video>/<object>` (one real clip). Real rows have their own tolerances
//! (`tolerances_real`): their errors are tens of millimetres where the twin's are tenths.

use crate::summary::Summary;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write;

/// The metrics the nightly report tracks, their direction and default tolerance.
pub const METRICS: [(&str, bool, f64); 9] = [
    // (name, higher is better, tolerance in the metric's unit)
    ("add_15", true, 0.02),
    ("adds_15", true, 0.02),
    ("auc_add", true, 0.02),
    ("median_add_mm", false, 0.5),
    ("relocalizations", false, 0.0),
    ("jitter_mm", false, 0.3),
    ("median_prj_px", false, 0.3),
    ("median_rot_deg", false, 0.1),
    ("failures", false, 0.0),
];

/// The tolerances of real rows where they differ from [`METRICS`]' (a 20-frame clip: one frame is 0.05 of a
/// fraction; median errors of several millimetres and degrees).
pub const REAL_TOLERANCES: [(&str, f64); 6] = [
    ("add_15", 0.05),
    ("adds_15", 0.05),
    ("auc_add", 0.03),
    ("median_add_mm", 2.0),
    ("median_prj_px", 0.5),
    ("median_rot_deg", 0.3),
];

/// What a summary was tracked on, for its key: `twin` or `real`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Data {
    /// A digital twin (summaries pool an object's videos).
    Twin,
    /// Real frames (one summary per clip).
    Real,
}

/// A summary with the data it was tracked on.
#[derive(Debug, Clone)]
pub struct Tracked {
    /// Twin or real.
    pub data: Data,
    /// The summary.
    pub summary: Summary,
}

/// The value of a tracked metric in a summary.
pub fn metric(s: &Summary, name: &str) -> f64 {
    match name {
        "add_15" => s.add_below[2],
        "adds_15" => s.adds_below[2],
        "auc_add" => s.auc_add,
        "median_add_mm" => s.median_add_mm,
        "relocalizations" => s.relocalizations as f64,
        "jitter_mm" => s.jitter_mm,
        "median_prj_px" => s.median_prj_px.unwrap_or(f64::NAN),
        "median_rot_deg" => s.median_rot_deg,
        "failures" => s.failures as f64,
        _ => f64::NAN,
    }
}

/// `results/baseline.json`: per entry key (module doc), the tracked metrics; and per metric, its tolerance.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Baseline {
    /// When and how the baseline was made.
    pub note: String,
    /// Tolerance per metric (defaults from [`METRICS`] when absent).
    pub tolerances: BTreeMap<String, f64>,
    /// Tolerance per metric of the real rows (defaults from [`REAL_TOLERANCES`], then `tolerances`).
    #[serde(default)]
    pub tolerances_real: BTreeMap<String, f64>,
    /// Entry key → metric → value.
    pub entries: BTreeMap<String, BTreeMap<String, f64>>,
}

/// The entry key of a tracked summary (module doc).
pub fn key(t: &Tracked) -> String {
    let s = &t.summary;
    match (t.data, &s.video) {
        (Data::Real, Some(v)) => format!("real/{}/{}/{v}/{}", s.method, s.mode, s.object),
        (Data::Real, None) => format!("real/{}/{}/{}", s.method, s.mode, s.object),
        (Data::Twin, _) => format!("twin/{}/{}/{}", s.method, s.mode, s.object),
    }
}

impl Baseline {
    /// A baseline holding today's values (metrics a summary cannot give, such as PRJ without a camera, left out),
    /// with the default tolerances.
    pub fn from_summaries(tracked: &[Tracked], note: &str) -> Self {
        let tolerances = METRICS.iter().map(|(n, _, t)| (n.to_string(), *t)).collect();
        let tolerances_real = REAL_TOLERANCES.iter().map(|(n, t)| (n.to_string(), *t)).collect();
        let entries = tracked
            .iter()
            .map(|t| {
                (
                    key(t),
                    METRICS
                        .iter()
                        .map(|(n, _, _)| (n.to_string(), metric(&t.summary, n)))
                        .filter(|(_, v)| v.is_finite())
                        .collect(),
                )
            })
            .collect();
        Baseline {
            note: note.into(),
            tolerances,
            tolerances_real,
            entries,
        }
    }

    /// The tolerance of `metric` for data `data`.
    pub fn tolerance(&self, data: Data, metric: &str, default: f64) -> f64 {
        let real = (data == Data::Real)
            .then(|| {
                self.tolerances_real
                    .get(metric)
                    .copied()
                    .or_else(|| REAL_TOLERANCES.iter().find(|(n, _)| *n == metric).map(|(_, t)| *t))
            })
            .flatten();
        real.or_else(|| self.tolerances.get(metric).copied()).unwrap_or(default)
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

/// Compares today's summaries with the baseline. A metric that is not finite today (an infinite median when most
/// frames failed) regresses against any finite baseline.
pub fn compare(today: &[Tracked], base: &Baseline) -> Vec<Delta> {
    let mut out = Vec::new();
    for t in today {
        let k = key(t);
        for (name, higher_better, default_tol) in METRICS {
            let v = metric(&t.summary, name);
            if v.is_nan() {
                continue;
            }
            let b = base.entries.get(&k).and_then(|m| m.get(name)).copied();
            let tol = base.tolerance(t.data, name, default_tol);
            let regressed = match b {
                Some(b) if higher_better => !(v >= b - tol),
                Some(b) => !(v <= b + tol),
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

/// The dated Markdown report of a comparison; `head` (the lines naming the data, protocol and code behind the runs)
/// goes under the verdict.
pub fn report_md(date: &str, deltas: &[Delta], head: &str) -> String {
    let n_reg = deltas.iter().filter(|d| d.regressed).count();
    let mut out = format!(
        "# Nightly accuracy report — {date}\n\n**{}** ({n_reg} regressed metrics of {}).\n\n{head}\n\n| track | metric | baseline | today | Δ | |\n|---|---|---|---|---|---|\n",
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

    fn s(add15: f64, relocs: usize) -> Tracked {
        Tracked {
            data: Data::Twin,
            summary: crate::summary::test_summary("rgbd", "o", add15, relocs),
        }
    }

    #[test]
    fn real_rows_are_keyed_by_clip_and_have_their_own_tolerances() {
        let mut r = s(0.90, 0);
        r.data = Data::Real;
        r.summary.video = Some("0001".into());
        assert_eq!(key(&r), "real/pixtrack/rgbd/0001/o");
        assert_eq!(key(&s(0.9, 0)), "twin/pixtrack/rgbd/o");
        let base = Baseline::from_summaries(&[r.clone()], "test");
        let mut worse = r.clone();
        worse.summary.add_below[2] = 0.86;
        worse.summary.median_add_mm += 1.5;
        assert!(
            compare(&[worse.clone()], &base).iter().all(|d| !d.regressed),
            "within the real tolerances"
        );
        worse.summary.median_add_mm = f64::INFINITY;
        let d = compare(&[worse], &base);
        let reg: Vec<&str> = d.iter().filter(|d| d.regressed).map(|d| d.metric.as_str()).collect();
        assert_eq!(reg, ["median_add_mm"], "an infinite median regresses");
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
