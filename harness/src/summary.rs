//! Aggregates per-frame records into the numbers of the tables: accuracy at fractions of the diameter, AUC,
//! relocalisations, jitter and speed, per (method, mode, object).
//!
//! A failed frame is a failure in every accuracy figure (its error counts as infinite), and every frame is in
//! the denominator. Jitter is computed over runs of consecutive frame numbers that no relocalisation breaks.

use crate::metrics::{auc, fraction_below, median, pooled_jitter, PRJ_AUC_MAX_PX};
use crate::protocol::Status;
use crate::records::{pose_from_field, FrameRecord};
use serde::Serialize;

/// Fractions of the diameter reported for ADD and ADD-S.
pub const THRESHOLDS: [f64; 4] = [0.05, 0.10, 0.15, 0.20];

/// The summary of one (method, mode, object), or of one (method, mode, video, object) for the per-clip tables.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Summary {
    /// Method.
    pub method: String,
    /// `rgb` / `rgbd`.
    pub mode: String,
    /// Object name.
    pub object: String,
    /// The video, for a per-clip summary; `None` when the object's videos are pooled.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub video: Option<String>,
    /// Object diameter, millimetres.
    pub diameter_mm: f64,
    /// Whether the object is scored by ADD-S where a table reports ADD(-S) ([`datasets::models::YCBV_SYMMETRIC`]).
    pub symmetric: bool,
    /// Frames (the denominator).
    pub frames: usize,
    /// Frames marked failed.
    pub failures: usize,
    /// Of those, frames the tracker could not refine (failed with a reason of its own, not by the thresholds).
    pub tracker_failures: usize,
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
    /// Median rotation error, degrees (failed frames count as infinite).
    pub median_rot_deg: f64,
    /// Median PRJ, pixels (failed frames count as infinite); `None` when a row has no PRJ.
    pub median_prj_px: Option<f64>,
    /// AUC of PRJ over 0–10 px, 0–1 (failed frames count as infinite); `None` when a row has no PRJ.
    pub auc_prj: Option<f64>,
    /// Median translation error along the viewing ray, mm, signed (+ = too far; failed frames left out).
    pub median_along_ray_mm: f64,
    /// Median translation error across the viewing ray, mm (failed frames left out).
    pub median_across_ray_mm: f64,
    /// Frames per second: frames / total step time.
    pub fps: f64,
    /// Cache hit rate, 0–1.
    pub cache_hit_rate: f64,
}

impl Summary {
    /// Fraction of frames below 5, 10, 15, 20 % of the diameter by ADD(-S): ADD-S for a symmetric object, ADD
    /// otherwise.
    pub fn add_or_adds_below(&self) -> [f64; 4] {
        if self.symmetric {
            self.adds_below
        } else {
            self.add_below
        }
    }
    /// AUC by ADD(-S).
    pub fn auc_add_or_adds(&self) -> f64 {
        if self.symmetric {
            self.auc_adds
        } else {
            self.auc_add
        }
    }
}

/// Summarises records (any order) grouped by (method, mode, object), each object's videos pooled. `diameter_mm`
/// gives each object's diameter; objects it does not know are skipped.
pub fn summarize(records: &[FrameRecord], diameter_mm: &dyn Fn(&str) -> Option<f64>) -> Vec<Summary> {
    let groups = crate::records::group_by(records, |r| (r.method.clone(), r.mode.clone(), r.object.clone()));
    groups
        .into_iter()
        .filter_map(|((method, mode, object), rows)| {
            let d = diameter_mm(&object)?;
            Some(summarize_rows(method, mode, object, None, rows, d))
        })
        .collect()
}

/// Summarises records grouped by (method, mode, video, object): one summary per clip and object, as the per-clip
/// tables show them.
pub fn summarize_clips(records: &[FrameRecord], diameter_mm: &dyn Fn(&str) -> Option<f64>) -> Vec<Summary> {
    let groups = crate::records::group_by(records, |r| {
        (r.method.clone(), r.mode.clone(), r.video.clone(), r.object.clone())
    });
    groups
        .into_iter()
        .filter_map(|((method, mode, video, object), rows)| {
            let d = diameter_mm(&object)?;
            Some(summarize_rows(method, mode, object, Some(video), rows, d))
        })
        .collect()
}

fn summarize_rows(
    method: String,
    mode: String,
    object: String,
    video: Option<String>,
    mut rows: Vec<&FrameRecord>,
    d: f64,
) -> Summary {
    rows.sort_by(|a, b| (a.video.as_str(), a.frame).cmp(&(b.video.as_str(), b.frame)));
    let failed = |r: &FrameRecord| r.status == Status::Failed;
    // a failed frame's error counts as infinite in every accuracy figure
    let errors = |f: &dyn Fn(&FrameRecord) -> f64| -> Vec<f64> {
        rows.iter()
            .map(|r| if failed(r) { f64::INFINITY } else { f(r) })
            .collect()
    };
    let add = errors(&|r| r.add_mm);
    let adds = errors(&|r| r.adds_mm);
    let rot = errors(&|r| r.rot_err_deg);
    let prj: Option<Vec<f64>> = rows
        .iter()
        .map(|r| if failed(r) { Some(f64::INFINITY) } else { r.prj_px })
        .collect();
    let add_m: Vec<f64> = add.iter().map(|v| v / 1000.0).collect();
    let adds_m: Vec<f64> = adds.iter().map(|v| v / 1000.0).collect();
    let ok_rows = || rows.iter().filter(|r| !failed(r));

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
    Summary {
        symmetric: datasets::models::is_symmetric(&object),
        method,
        mode,
        object,
        video,
        diameter_mm: d,
        frames: n,
        failures: rows.iter().filter(|r| failed(r)).count(),
        tracker_failures: rows
            .iter()
            .filter(|r| failed(r) && !r.reason.is_empty() && r.reason != crate::protocol::REASON_THRESHOLDS)
            .count(),
        relocalizations: rows.iter().filter(|r| r.relocalized).count(),
        add_below: THRESHOLDS.map(|t| fraction_below(&add, t * d)),
        adds_below: THRESHOLDS.map(|t| fraction_below(&adds, t * d)),
        auc_add: auc(&add_m, 0.1),
        auc_adds: auc(&adds_m, 0.1),
        jitter_mm,
        jitter_deg,
        median_add_mm: median(add),
        median_rot_deg: median(rot),
        median_prj_px: prj.as_ref().map(|p| median(p.iter().copied())),
        auc_prj: prj.as_ref().map(|p| auc(p, PRJ_AUC_MAX_PX)),
        median_along_ray_mm: median(ok_rows().filter_map(|r| r.along_ray_mm)),
        median_across_ray_mm: median(ok_rows().filter_map(|r| r.across_ray_mm)),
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
    }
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
        ..Default::default()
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
