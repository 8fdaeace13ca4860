//! `pixtrack demo`: the whole method on an embedded default, with no external data — a procedurally textured
//! box (tracker::nerf::synthetic), its analytic training views, an object NeRF trained and baked on them, a
//! generated smooth trajectory rendered analytically with a gain/bias change and noise, PixTrack with the NeRF
//! template in RGB and RGB-D from a ground-truth start, and a small table.

use crate::error::{HarnessError, Result};
use crate::metrics::PointTree;
use crate::pixtrack::{PixTrack, PixTrackConfig, TemplateRenderer};
use crate::protocol::{run_track, ProtocolConfig};
use crate::records::FrameRecord;
use crate::run::Mode;
use crate::summary::{summarize, Summary};
use datasets::image_io::DepthMap;
use datasets::models::ModelFrame;
use datasets::sequence::{Frame, FrameObject};
use geometry::{pose_from_rt, Intrinsics, Pose};
use nalgebra::{Point3, Rotation3, Vector3};
use tracker::align::BakedGridRenderer;
use tracker::nerf::{synthetic, train, BakeConfig, BakedGrid, PointsConfig, TrainConfig};

/// Settings of the demo (defaults sized for ≤ 10 minutes on 2 cores).
#[derive(Debug, Clone)]
pub struct DemoConfig {
    /// Training views of the box.
    pub views: usize,
    /// Their size, pixels.
    pub view_size: u32,
    /// NeRF training steps.
    pub steps: usize,
    /// Frames of the trajectory.
    pub frames: u32,
    /// Seed of the frame noise.
    pub seed: u64,
}

impl Default for DemoConfig {
    fn default() -> Self {
        DemoConfig {
            views: 64,
            view_size: 96,
            steps: 800,
            frames: 60,
            seed: 7,
        }
    }
}

/// The demo's camera: 320×240, fx ≠ fy, off-centre principal point.
pub const CAMERA: Intrinsics = Intrinsics {
    fx: 410.0,
    fy: 415.0,
    cx: 158.3,
    cy: 121.7,
    width: 320,
    height: 240,
};

/// The ground-truth pose of frame `n` (1-based): the box 0.45 m away, drifting a few centimetres and turning
/// by up to ±20° on smooth sinusoids.
pub fn trajectory(n: u32) -> Pose {
    let t = n as f64 / 30.0;
    let r = Rotation3::from_euler_angles(
        0.35 * (0.9 * t).sin(),
        0.6 + 0.3 * (0.7 * t).sin(),
        0.2 * (1.1 * t).cos(),
    );
    pose_from_rt(
        *r.matrix(),
        Vector3::new(
            0.02 * (0.8 * t).sin(),
            0.01 * (1.3 * t).cos(),
            0.45 + 0.03 * (0.5 * t).sin(),
        ),
    )
}

/// A small deterministic generator for the frame noise.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Renders frame `n`: the box on a grey background, colour gain 0.85 and bias +0.04 against the training
/// views, ±2 levels of noise, and depth with 1 mm noise (0 on the background: no measurement).
pub fn frame(n: u32, rng_seed: u64) -> Frame {
    let gt = trajectory(n);
    let v = synthetic::render_view(&CAMERA, &gt);
    let mut rng = Lcg(rng_seed ^ (n as u64).wrapping_mul(0x9e3779b97f4a7c15));
    let (w, h) = (CAMERA.width, CAMERA.height);
    let mut color = image::RgbImage::new(w, h);
    for (i, px) in color.pixels_mut().enumerate() {
        let a = v.mask[i] as f64 / 255.0;
        for c in 0..3 {
            let obj = v.rgb[3 * i + c] as f64 / 255.0;
            let bg = 0.35 + 0.1 * ((i % w as usize) as f64 / 40.0).sin();
            let val = 0.85 * (a * obj + (1.0 - a) * bg) + 0.04 + (rng.next() - 0.5) * 4.0 / 255.0;
            px.0[c] = (val.clamp(0.0, 1.0) * 255.0).round() as u8;
        }
    }
    let depth = v.depth.as_ref().map(|d| DepthMap {
        width: w,
        height: h,
        data: d
            .iter()
            .map(|z| {
                if *z > 0.0 {
                    z + ((rng.next() - 0.5) * 0.002) as f32
                } else {
                    0.0
                }
            })
            .collect(),
    });
    Frame {
        video: "demo".into(),
        frame: n,
        color,
        depth,
        label: None,
        intrinsics: CAMERA,
        depth_factor: 10000.0,
        objects: vec![FrameObject {
            class_id: 1,
            name: Some("demo_box".into()),
            t_cam_obj: gt,
        }],
        model_frame: ModelFrame::Y,
    }
}

/// Points on the box surface for ADD / ADD-S (a 5 mm lattice on each face).
pub fn box_points() -> Vec<Point3<f64>> {
    let hf = synthetic::HALF;
    let mut pts = Vec::new();
    let step = 0.005;
    for axis in 0..3 {
        let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
        for sign in [-1.0, 1.0] {
            let na = (2.0 * hf[a] / step) as i32;
            let nb = (2.0 * hf[b] / step) as i32;
            for i in 0..=na {
                for j in 0..=nb {
                    let mut p = [0.0; 3];
                    p[axis] = sign * hf[axis];
                    p[a] = -hf[a] + i as f64 * step;
                    p[b] = -hf[b] + j as f64 * step;
                    pts.push(Point3::new(p[0], p[1], p[2]));
                }
            }
        }
    }
    pts
}

/// What the demo produced.
pub struct DemoResult {
    /// PSNR of the last training batch, dB.
    pub train_psnr_db: f64,
    /// Training wall time, seconds.
    pub train_seconds: f64,
    /// Per-mode summaries.
    pub summaries: Vec<Summary>,
    /// Every scored frame.
    pub records: Vec<FrameRecord>,
}

/// Runs the demo; `log` receives progress lines.
pub fn run_demo(cfg: &DemoConfig, log: &mut dyn FnMut(&str)) -> Result<DemoResult> {
    log(&format!(
        "rendering {} training views of the procedural box ({}²)",
        cfg.views, cfg.view_size
    ));
    let views = synthetic::views(cfg.views, cfg.view_size, 0.3, 0.0);
    let hf = synthetic::HALF;
    let tcfg = TrainConfig {
        steps: cfg.steps,
        ..TrainConfig::default()
    };
    log(&format!("training the object NeRF ({} steps)", tcfg.steps));
    let t0 = std::time::Instant::now();
    let mut last_log = 0;
    let (model, report) = train(&views, hf.map(|h| -h), hf, &tcfg, &mut |p| {
        if p.step >= last_log + 200 || p.step == p.steps {
            last_log = p.step;
            log(&format!("  step {}/{}: batch PSNR {:.1} dB", p.step, p.steps, p.psnr));
        }
    })
    .map_err(|e| HarnessError::Config(format!("demo NeRF training: {e}")))?;
    let train_seconds = t0.elapsed().as_secs_f64();
    let baked = BakedGrid::bake(&model, &BakeConfig::default());
    let pts = tracker::nerf::points::select_points(&baked, &views, &PointsConfig::default());
    let points: Vec<Point3<f64>> = pts.points_f64();
    log(&format!(
        "baked {} bricks, {} surface points; tracking {} frames",
        baked.n_bricks(),
        points.len(),
        cfg.frames
    ));
    let grid: &'static BakedGrid = Box::leak(Box::new(baked));
    let eval_pts = box_points();
    let tree = PointTree::new(&eval_pts);
    let mut records = Vec::new();
    for mode in [Mode::Rgb, Mode::Rgbd] {
        let template = TemplateRenderer::Nerf(BakedGridRenderer::new(grid, &points, 8));
        let mut tracker = PixTrack::new(template, points.clone(), &PixTrackConfig::default(), mode);
        let frames = (1..=cfg.frames).map(|n| {
            let mut f = frame(n, cfg.seed);
            if mode == Mode::Rgb {
                f.depth = None;
            }
            (n, f, trajectory(n))
        });
        run_track(&mut tracker, frames, &tree, &ProtocolConfig::default(), None, |s| {
            records.push(FrameRecord::from_scored(
                "pixtrack",
                mode.as_str(),
                "demo",
                "demo_box",
                s,
            ));
        })?;
    }
    let diameter_mm = 2000.0 * (hf[0] * hf[0] + hf[1] * hf[1] + hf[2] * hf[2]).sqrt();
    let summaries = summarize(&records, &|_| Some(diameter_mm));
    Ok(DemoResult {
        train_psnr_db: report.final_batch_psnr as f64,
        train_seconds,
        summaries,
        records,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_demo_runs_end_to_end_and_tracks_in_rgbd() {
        let cfg = DemoConfig {
            views: 24,
            view_size: 48,
            steps: 200,
            frames: 6,
            seed: 1,
        };
        let r = run_demo(&cfg, &mut |_| {}).unwrap();
        // The NeRF really trained (at 100 steps its occupancy emptied, which training now refuses, and the
        // tracking check below passed all the same).
        assert!(r.train_psnr_db > 15.0, "batch PSNR {:.1} dB", r.train_psnr_db);
        assert_eq!(r.records.len(), 12, "6 frames in each mode");
        let rgbd = r.summaries.iter().find(|s| s.mode == "rgbd").unwrap();
        // even a 100-step NeRF keeps RGB-D tracking within 10 % of the 14 cm diagonal
        assert_eq!(rgbd.add_below[1], 1.0, "{:?}", rgbd);
    }
}
