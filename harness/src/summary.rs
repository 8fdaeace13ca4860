//! Aggregates per-frame records into the numbers of the tables: accuracy at fractions of the diameter, AUC,
//! relocalisations, jitter and speed, per (method, mode, object).
//!
//! A failed frame is a failure in every accuracy figure (its error counts as infinite), and every frame is in
//! the denominator. Jitter is computed over runs of consecutive frame numbers that no relocalisation breaks.

use crate::metrics::{auc, fraction_below, pooled_jitter};
use crate::protocol::Status;
use crate::records::{pose_from_field, FrameRecord};
use serde::Serialize;

/// Fractions of the diameter reported for ADD and ADD-S.
pub const THRESHOLDS: [f64; 4] = [0.05, 0.10, 0.15, 0.20];

/// The summary of one (method, mode, object).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Method.
    pub method: String,
    /// `rgb` / `rgbd`.
    pub mode: String,
    /// Object name.
    pub object: String,
    /// Object diameter, millimetres.
    pub diameter_mm: f64,
    /// Frames (the denominator).
    pub frames: usize,
    /// Frames marked failed.
    pub failures: usize,
    /// Oracle relocalisations.
    pub relocalizations: usize,
    /// Fraction of frames with ADD below 5, 10, 15, 20 % of the diameter.
    pub add_below: [f64; 4],
    /// Fraction of frames with ADD-S below 5, 10, 15, 20 % of the diameter.
    pub adds_below: [f64; 4],
    /// AUC of ADD over 0–10 cm (VOCap), 0–1.
    pub auc_add: f64,
    /// AUC of ADD-S over 0–10 cm (VOCap), 0–1.
    pub auc_adds: f64,
    /// Jitter of the translation error, mm (RMS second difference).
    pub jitter_mm: f64,
    /// Jitter of the rotation error, degrees.
    pub jitter_deg: f64,
    /// Median ADD, mm (failed frames count as infinite).
    pub median_add_mm: f64,
    /// Frames per second: frames / total step time.
    pub fps: f64,
    /// Cache hit rate, 0–1.
    pub cache_hit_rate: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[(v.len() - 1) / 2]
}

/// Summarises records (any order) grouped by (method, mode, object). `diameter_mm` gives each object's
/// diameter; objects it does not know are skipped.
pub fn summarize(records: &[FrameRecord], diameter_mm: &dyn Fn(&str) -> Option<f64>) -> Vec<Summary> {
    let groups = crate::records::group_by(records, |r| (r.method.clone(), r.mode.clone(), r.object.clone()));
    let mut out = Vec::new();
    for ((method, mode, object), mut rows) in groups {
        let Some(d) = diameter_mm(&object) else { continue };
        rows.sort_by(|a, b| (a.video.as_str(), a.frame).cmp(&(b.video.as_str(), b.frame)));
        let failed = |r: &FrameRecord| r.status == Status::Failed;
        let add: Vec<f64> = rows
            .iter()
            .map(|r| if failed(r) { f64::INFINITY } else { r.add_mm })
            .collect();
        let adds: Vec<f64> = rows
            .iter()
            .map(|r| if failed(r) { f64::INFINITY } else { r.adds_mm })
            .collect();
        let add_m: Vec<f64> = add.iter().map(|v| v / 1000.0).collect();
        let adds_m: Vec<f64> = adds.iter().map(|v| v / 1000.0).collect();

        // jitter over unbroken runs of consecutive frames of one video
        let mut runs: Vec<Vec<_>> = Vec::new();
        let mut prev: Option<(&str, u32)> = None;
        for r in &rows {
            let contiguous = prev.is_some_and(|(v, f)| v == r.video && f + 1 == r.frame) && !r.relocalized;
            if !contiguous {
                runs.push(Vec::new());
            }
            prev = Some((r.video.as_str(), r.frame));
            if let (Some(est), Some(gt)) = (pose_from_field(&r.est), pose_from_field(&r.gt)) {
                runs.last_mut()
                    .expect("a run")
                    .push(crate::metrics::error_vectors(&est, &gt));
            }
        }
        let (jitter_mm, jitter_deg) = pooled_jitter(&runs);
        let total_ms: f64 = rows.iter().map(|r| r.ms_total).sum();
        let n = rows.len();
        out.push(Summary {
            method,
            mode,
            object,
            diameter_mm: d,
            frames: n,
            failures: rows.iter().filter(|r| failed(r)).count(),
            relocalizations: rows.iter().filter(|r| r.relocalized).count(),
            add_below: THRESHOLDS.map(|t| fraction_below(&add, t * d)),
            adds_below: THRESHOLDS.map(|t| fraction_below(&adds, t * d)),
            auc_add: auc(&add_m, 0.1),
            auc_adds: auc(&adds_m, 0.1),
            jitter_mm,
            jitter_deg,
            median_add_mm: median(add),
            fps: if total_ms > 0.0 {
                n as f64 / (total_ms / 1000.0)
            } else {
                0.0
            },
            cache_hit_rate: if n > 0 {
                rows.iter().filter(|r| r.cache_hit).count() as f64 / n as f64
            } else {
                0.0
            },
        });
    }
    out
}

/// Reads and merges the per-frame CSVs of runs (or shards) and summarises them with the BOP diameters of
/// `frames` (`model_frames.json`).
pub fn summarize_csvs(
    csvs: &[std::path::PathBuf],
    frames: &datasets::models::ModelFrames,
) -> crate::error::Result<(Vec<FrameRecord>, Vec<Summary>)> {
    let mut records = Vec::new();
    for p in csvs {
        records.extend(crate::records::read_records(p)?);
    }
    let summaries = summarize(&records, &|o| frames.get(o).ok().map(|x| x.bop_diameter_mm));
    Ok((records, summaries))
}

/// A summary for tests of the code that consumes summaries: `add15` is the ADD and ADD-S fraction below 15 %.
#[cfg(test)]
pub(crate) fn test_summary(mode: &str, object: &str, add15: f64, relocalizations: usize) -> Summary {
    Summary {
        method: "pixtrack".into(),
        mode: mode.into(),
        object: object.into(),
        diameter_mm: 100.0,
        frames: 10,
        failures: 0,
        relocalizations,
        add_below: [0.0, 0.0, add15, 1.0],
        adds_below: [0.0, 0.0, add15, 1.0],
        auc_add: 0.9,
        auc_adds: 0.9,
        jitter_mm: 0.2,
        jitter_deg: 0.0,
        median_add_mm: 1.0,
        fps: 10.0,
        cache_hit_rate: 0.5,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::records::pose_to_field;
    use geometry::pose_from_rt;
    use nalgebra::{Matrix3, Vector3};

    fn rec(frame: u32, add_mm: f64, status: Status, x_mm: f64) -> FrameRecord {
        let gt = pose_from_rt(Matrix3::identity(), Vector3::new(0.0, 0.0, 1.0));
        let est = pose_from_rt(Matrix3::identity(), Vector3::new(x_mm / 1000.0, 0.0, 1.0));
        FrameRecord {
            method: "m".into(),
            mode: "rgb".into(),
            video: "0050".into(),
            frame,
            object: "o".into(),
            status,
            relocalized: false,
            add_mm,
            adds_mm: add_mm,
            rot_err_deg: 0.0,
            trans_err_mm: x_mm,
            cache_hit: frame % 2 == 0,
            iterations: 3,
            ms_render: 0.0,
            ms_features: 0.0,
            ms_optimize: 0.0,
            ms_total: 10.0,
            est: pose_to_field(&est),
            gt: pose_to_field(&gt),
            reason: if status == Status::Failed {
                crate::protocol::REASON_THRESHOLDS.into()
            } else {
                String::new()
            },
            prj_px: Some(x_mm),
            along_ray_mm: Some(0.0),
            across_ray_mm: Some(x_mm),
        }
    }

    #[test]
    fn failed_frames_stay_in_the_denominator() {
        // diameter 100 mm → 15 % = 15 mm, 20 % = 20 mm
        let rows = vec![
            rec(1, 10.0, Status::Ok, 1.0),
            rec(2, 18.0, Status::Ok, -1.0),
            rec(3, 1.0, Status::Failed, 1.0), // small ADD but failed: not a success
            rec(4, 30.0, Status::Ok, -1.0),
        ];
        let s = &summarize(&rows, &|_| Some(100.0))[0];
        assert_eq!((s.frames, s.failures), (4, 1));
        assert_eq!(s.add_below[2], 0.25);
        assert_eq!(s.add_below[3], 0.5);
        assert!((s.fps - 100.0).abs() < 1e-9);
        assert_eq!(s.cache_hit_rate, 0.5);
        // alternating ±1 mm error: second difference 4 mm
        assert!((s.jitter_mm - 4.0).abs() < 1e-6, "{}", s.jitter_mm);
        assert!(summarize(&rows, &|_| None).is_empty());
    }
}
