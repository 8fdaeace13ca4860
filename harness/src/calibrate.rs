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

use datasets::views::ViewSet;
use geometry::Pose;
use nalgebra::Point3;
use serde::Serialize;
use tracker::align::BakedGridRenderer;
use tracker::nerf::ObjectAsset;

use crate::error::{HarnessError, Result};
use crate::metrics::{median, ray_errors, rotation_error_deg, translation_error_m};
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
        let frame = set.frame(i)?;
        let gt: Pose = set.pose(i);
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
    let set = ViewSet::open(views_dir)?;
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
    let points = asset.points.points_f64();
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

    /// Writes `views` as a calibration views folder of object `object` (colour and mask PNGs, no depth).
    fn write_views(dir: &Path, object: &str, views: &[tracker::nerf::TrainView]) {
        for sub in ["rgb", "mask"] {
            std::fs::create_dir_all(dir.join(sub)).unwrap();
        }
        let v0 = &views[0];
        let (w, h) = (v0.k.width, v0.k.height);
        let mut frames = Vec::new();
        for (i, v) in views.iter().enumerate() {
            image::RgbImage::from_raw(w, h, v.rgb.clone())
                .unwrap()
                .save(dir.join(format!("rgb/{i:06}.png")))
                .unwrap();
            image::GrayImage::from_raw(w, h, v.mask.clone())
                .unwrap()
                .save(dir.join(format!("mask/{i:06}.png")))
                .unwrap();
            let c2w = v.t_cam_obj.inverse().to_homogeneous()
                * nalgebra::Matrix4::from_diagonal(&[1.0, -1.0, -1.0, 1.0].into());
            let c2w: Vec<Vec<f64>> = (0..4).map(|a| (0..4).map(|b| c2w[(a, b)]).collect()).collect();
            let k = &v.k;
            frames.push(serde_json::json!({
                "file_path": format!("rgb/{i:06}.png"),
                "mask_file_path": format!("mask/{i:06}.png"),
                "transform_matrix": c2w,
                "K": [[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]],
                "T_cam_obj": geometry::pose_to_rows(&v.t_cam_obj),
            }));
        }
        let half = tracker::nerf::synthetic::HALF;
        let k = &v0.k;
        let meta = serde_json::json!({
            "object": object, "model_frame": "Y", "renderer": "analytic", "split": "test",
            "fl_x": k.fx, "fl_y": k.fy, "cx": k.cx + 0.5, "cy": k.cy + 0.5, "w": w, "h": h,
            "background": [0, 0, 0], "aabb_obj": [half.map(|x| -x), half], "frames": frames,
        });
        std::fs::write(dir.join("transforms.json"), meta.to_string()).unwrap();
    }

    /// The whole command on a NeRF of the synthetic box trained here (about 20 s in the dev profile): views of
    /// the analytic box at 3× the training distance, two corrections, the manifest rewritten.
    #[test]
    fn calibrates_a_trained_box_asset_end_to_end() {
        use tracker::nerf::{synthetic, train, BakeConfig, BakedGrid, Manifest, PointsConfig, TrainConfig};
        let train_views = synthetic::views(32, 64, 0.35, 0.0);
        let half = synthetic::HALF;
        let cfg = TrainConfig::tiny();
        let (model, report) = train(&train_views, half.map(|h| -h), half, &cfg, &mut |_| {}).unwrap();
        let bake = BakeConfig {
            brick: 4,
            ..BakeConfig::default()
        };
        let baked = BakedGrid::bake(&model, &bake);
        let pcfg = PointsConfig {
            n_points: 400,
            ..PointsConfig::default()
        };
        let points = tracker::nerf::points::select_points(&baked, &train_views, &pcfg);
        let root = tempfile::tempdir().unwrap();
        let adir = root.path().join("test_box");
        let asset = ObjectAsset {
            manifest: Manifest {
                format_version: tracker::nerf::FORMAT_VERSION,
                object: "test_box".into(),
                mesh_sha256: String::new(),
                aabb_min: half.map(|h| -h),
                aabb_max: half,
                diameter_m: points.diameter(),
                cube: model.cube,
                train_config: cfg,
                bake_config: bake,
                points_config: pcfg,
                train_report: report,
                eval: serde_json::json!({"note": "test"}),
                scale: 1.0,
            },
            model,
            baked,
            points,
        };
        asset.save(&adir).unwrap();
        // 12 views 1.05 m away (3× the training distance) with 3× the training views' focal length, so the box
        // covers as many pixels as in training (about 35 px)
        let k = geometry::Intrinsics {
            fx: 3.0 * 1.9 * 64.0,
            fy: 3.0 * 1.95 * 64.0,
            cx: 38.6,
            cy: 41.2,
            width: 80,
            height: 80,
        };
        let far: Vec<_> = (0..12)
            .map(|i| {
                let y = 1.0 - 2.0 * (i as f64 + 0.9) / 12.0;
                let (r, phi) = ((1.0 - y * y).sqrt(), 2.4 * i as f64 + 0.3);
                let c = [1.05 * r * phi.cos(), 1.05 * y, 1.05 * r * phi.sin()];
                synthetic::render_view(&k, &synthetic::look_at(c))
            })
            .collect();
        let vdir = root.path().join("views_calib");
        write_views(&vdir, "test_box", &far);
        let mut calls = 0;
        let cal = calibrate_scale(&adir, &vdir, 2, 0, &mut |done, total| {
            calls += 1;
            assert!(done <= total && total == 36, "{done}/{total}");
        })
        .unwrap();
        assert_eq!(calls, 36, "one progress call per refined view and round");
        assert_eq!(cal.rounds.len(), 3);
        let (first, last) = (&cal.rounds[0], &cal.rounds[2]);
        eprintln!("box calibration: {:?}", cal.rounds);
        assert!(first.failed == 0 && last.failed == 0, "{:?}", cal.rounds);
        assert!(
            last.along_ray_pct.abs() <= first.along_ray_pct.abs().max(0.005) && last.along_ray_pct.abs() < 0.02,
            "the bias along the ray is not removed: {:?}",
            cal.rounds
        );
        assert!((cal.scale - 1.0).abs() < 0.01 && cal.scale == last.scale);
        // written into the manifest, with the rounds
        let back = ObjectAsset::load(&adir).unwrap().manifest;
        assert_eq!(back.scale, cal.scale);
        assert_eq!(back.eval["calibration"]["rounds"].as_array().unwrap().len(), 3);
        assert_eq!(back.eval["note"], "test", "the other metrics are kept");
        // views of another object are refused, naming the file and field
        let other = root.path().join("views_other");
        write_views(&other, "another_box", &far[..2]);
        let err = calibrate_scale(&adir, &other, 1, 0, &mut |_, _| {})
            .unwrap_err()
            .to_string();
        assert!(err.contains("transforms.json") && err.contains("`object`"), "{err}");
    }
}
