//! Scale calibration of a NeRF asset (`pixtrack nerf calibrate`).
//!
//! A NeRF renders its object's picture a little too small (0.03–0.12 % for the five paper objects, measured in
//! `results/basin_notes.md`: the baked march stops inside the soft surface and draws the texture inward). In RGB the
//! picture's size alone decides the object's distance, so that costs 0.3–2.6 mm along the viewing ray at 0.8 m.
//! The calibration runs the tracker in RGB from the ground truth of calibration views (mesh renders at the working
//! distance and camera, `render_scripts.views --split calib`), takes the median signed error along the viewing ray
//! relative to the distance, `b` (+ = too far), and divides the asset's scale by `1 + b`: a template drawn `s` times
//! the object's size is placed `s` times too far. It repeats that `updates` times and measures once more, so the
//! last round reports the bias left. Only the asset's own data take part (its mesh's renders), never a test video.

use std::path::Path;

use datasets::sequence::{Frame, FrameObject};
use datasets::views::ViewSet;
use geometry::Pose;
use nalgebra::Point3;
use serde::Serialize;
use tracker::align::BakedGridRenderer;
use tracker::nerf::ObjectAsset;

use crate::error::{HarnessError, Result};
use crate::metrics::{ray_errors, rotation_error_deg, translation_error_m};
use crate::pixtrack::{PixTrack, PixTrackConfig, TemplateRenderer};
use crate::run::Mode;

/// Largest bias along the ray (fraction of the distance) a calibration accepts: far beyond any NeRF measured
/// (0.3 % before the half-step march), so a larger one means views of another object, scale or camera.
pub const MAX_BIAS: f64 = 0.02;

/// One measurement of the calibration.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationRound {
    /// Scale the template was drawn at.
    pub scale: f64,
    /// Views refined.
    pub views: usize,
    /// Views whose refinement failed (not in the medians).
    pub failed: usize,
    /// Median signed error along the viewing ray, percent of the distance (+ = too far).
    pub along_ray_pct: f64,
    /// Median translation error, mm.
    pub translation_mm: f64,
    /// Median rotation error, degrees.
    pub rotation_deg: f64,
}

/// The calibration's rounds and the scale it settles on.
#[derive(Debug, Clone, Serialize)]
pub struct Calibration {
    /// Measurements, the first at the asset's scale before calibration, the last at `scale`.
    pub rounds: Vec<CalibrationRound>,
    /// The calibrated scale (the last round's).
    pub scale: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Refines from the GT of every view in `idx` with the asset's grid drawn at `scale`; `progress` is called after
/// each view.
fn measure(
    grid: &'static tracker::nerf::BakedGrid,
    points: &[Point3<f64>],
    set: &ViewSet,
    idx: &[usize],
    scale: f64,
    cfg: &PixTrackConfig,
    progress: &mut dyn FnMut(),
) -> Result<CalibrationRound> {
    let renderer = BakedGridRenderer::new(grid, points, 8).with_scale(scale);
    let tracker = PixTrack::new(TemplateRenderer::Nerf(renderer), points.to_vec(), cfg, Mode::Rgb);
    let (mut along, mut dt, mut dr, mut failed) = (Vec::new(), Vec::new(), Vec::new(), 0);
    for &i in idx {
        let img = set.load(i).map_err(|e| HarnessError::Config(e.to_string()))?;
        let gt: Pose = set.pose(i);
        let frame = Frame {
            video: "calibration".into(),
            frame: i as u32,
            color: img.rgb,
            depth: None,
            label: None,
            intrinsics: set.intrinsics(i),
            depth_factor: 1.0,
            objects: vec![FrameObject {
                class_id: 1,
                name: None,
                t_cam_obj: gt,
            }],
            model_frame: datasets::models::ModelFrame::Y,
        };
        let q = tracker.query(&frame);
        match tracker.refine_from(&q, &gt) {
            Ok(r) => {
                let dist_mm = gt.translation.vector.norm() * 1000.0;
                along.push(ray_errors(&r.pose, &gt).along_ray_mm / dist_mm * 100.0);
                dt.push(translation_error_m(&r.pose, &gt) * 1000.0);
                dr.push(rotation_error_deg(&r.pose, &gt));
            }
            Err(_) => failed += 1,
        }
        progress();
    }
    Ok(CalibrationRound {
        scale,
        views: idx.len(),
        failed,
        along_ray_pct: median(along),
        translation_mm: median(dt),
        rotation_deg: median(dr),
    })
}

/// The calibration's loop: measures at `start`, divides the scale by `1 + b` (the measured bias along the ray) and
/// measures again, `updates` times; refuses a bias beyond [`MAX_BIAS`] or a round where most views failed (`what`
/// names the views in the error).
pub fn settle_scale(
    start: f64,
    updates: usize,
    what: &str,
    measure: &mut dyn FnMut(f64) -> Result<CalibrationRound>,
) -> Result<Calibration> {
    let mut rounds = Vec::new();
    let mut scale = start;
    for round in 0..=updates {
        let r = measure(scale)?;
        let b = r.along_ray_pct / 100.0;
        if b.is_nan() || b.abs() > MAX_BIAS || r.failed * 2 > r.views {
            return Err(HarnessError::Config(format!(
                "{what}: refinement from the GT is {:+.2} % along the ray ({} of {} views failed); expected within \
                 ±{} %: are these views of this object at its real size?",
                r.along_ray_pct,
                r.failed,
                r.views,
                MAX_BIAS * 100.0
            )));
        }
        rounds.push(r);
        if round < updates {
            scale /= 1.0 + b;
        }
    }
    Ok(Calibration { rounds, scale })
}

/// Calibrates the scale of the asset in `asset_dir` on the views in `views_dir` (at most `max_views` of them,
/// evenly spaced; 0 = all) with `updates` corrections, and writes it into the asset's manifest (`scale`, and the
/// rounds under `eval.calibration`). `progress(done, total)` is called after each refined view.
pub fn calibrate_scale(
    asset_dir: &Path,
    views_dir: &Path,
    updates: usize,
    max_views: usize,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Calibration> {
    let asset = ObjectAsset::load(asset_dir).map_err(|e| HarnessError::Config(e.to_string()))?;
    let set = ViewSet::open(views_dir).map_err(|e| HarnessError::Config(e.to_string()))?;
    if set.meta.object != asset.manifest.object {
        return Err(HarnessError::Config(format!(
            "{}: field `object` is {}, the asset is of {}",
            views_dir.join("transforms.json").display(),
            set.meta.object,
            asset.manifest.object
        )));
    }
    if !asset.manifest.mesh_sha256.is_empty()
        && !set.meta.mesh_sha256.is_empty()
        && asset.manifest.mesh_sha256 != set.meta.mesh_sha256
    {
        return Err(HarnessError::Config(format!(
            "{}: field `mesh_sha256` differs from the asset's: views of another mesh",
            views_dir.join("transforms.json").display()
        )));
    }
    let n = set.len();
    let idx: Vec<usize> = if max_views == 0 || max_views >= n {
        (0..n).collect()
    } else {
        (0..max_views).map(|k| k * n / max_views).collect()
    };
    if idx.is_empty() {
        return Err(HarnessError::Config(format!("{}: no views", views_dir.display())));
    }
    let points: Vec<Point3<f64>> = asset
        .points
        .points
        .iter()
        .map(|p| Point3::new(p[0], p[1], p[2]))
        .collect();
    let mut manifest = asset.manifest.clone();
    // kept until the process ends (the tracker's template borrows it for 'static)
    let grid: &'static tracker::nerf::BakedGrid = Box::leak(Box::new(asset.baked));
    let cfg = PixTrackConfig {
        cache: None,
        ..Default::default()
    };
    let total = idx.len() * (updates + 1);
    let mut done = 0;
    let cal = settle_scale(
        manifest.scale,
        updates,
        &views_dir.display().to_string(),
        &mut |scale| {
            measure(grid, &points, &set, &idx, scale, &cfg, &mut || {
                done += 1;
                progress(done, total);
            })
        },
    )?;
    let scale = cal.scale;
    manifest.scale = scale;
    if !manifest.eval.is_object() {
        manifest.eval = serde_json::json!({});
    }
    manifest.eval["calibration"] = serde_json::json!({
        "views": views_dir.display().to_string(),
        "rounds": cal.rounds,
        "scale": scale,
    });
    manifest
        .save(asset_dir)
        .map_err(|e| HarnessError::Config(e.to_string()))?;
    Ok(cal)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A template whose picture is `k` times the object's, drawn at scale `s`, is placed `k·s` times too far; a
    /// little curvature stands for what a real refinement adds.
    fn fake(k: f64) -> impl FnMut(f64) -> Result<CalibrationRound> {
        move |s| {
            let b = k * s - 1.0;
            Ok(CalibrationRound {
                scale: s,
                views: 10,
                failed: 0,
                along_ray_pct: 100.0 * (b + 3.0 * b * b),
                translation_mm: b.abs() * 800.0,
                rotation_deg: 0.05,
            })
        }
    }

    #[test]
    fn settles_on_the_inverse_of_the_picture_scale() {
        let k = 0.9989;
        let cal = settle_scale(1.0, 2, "views", &mut fake(k)).unwrap();
        assert_eq!(cal.rounds.len(), 3);
        assert_eq!(cal.rounds[0].scale, 1.0);
        assert!(
            (cal.scale * k - 1.0).abs() < 1e-7,
            "scale {} against {}",
            cal.scale,
            1.0 / k
        );
        assert!(cal.rounds[2].along_ray_pct.abs() < 1e-5, "{:?}", cal.rounds[2]);
        // no update: only the measurement at the start
        let none = settle_scale(1.0, 0, "views", &mut fake(k)).unwrap();
        assert_eq!((none.rounds.len(), none.scale), (1, 1.0));
    }

    #[test]
    fn refuses_views_that_disagree_with_the_asset() {
        let err = settle_scale(1.0, 2, "work/x/views_calib", &mut fake(0.95)).unwrap_err();
        assert!(err.to_string().contains("work/x/views_calib"), "{err}");
        let mut failing = |s: f64| {
            Ok(CalibrationRound {
                scale: s,
                views: 10,
                failed: 6,
                along_ray_pct: 0.0,
                translation_mm: 0.0,
                rotation_deg: 0.0,
            })
        };
        assert!(settle_scale(1.0, 1, "v", &mut failing).is_err());
    }
}
