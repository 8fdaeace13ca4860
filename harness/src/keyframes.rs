//! Static keyframes as the reference of the one tracker loop: PixLoc used for tracking as-is, the ablation that
//! tests the paper's central claim (`--ablation static-keyframe`, `--method keyframes`).
//!
//! A [`KeyframeRenderer`] holds the object's training views (a views folder from `render_scripts.views`: RGB on
//! black, mask, z-depth, `K`, `T_cam_obj`), each cropped to its mask's box, as [`ReferenceView`]s. Asked for a
//! reference at a pose, it "renders" nothing: it hands back the stored keyframe whose rotation `R_cam_obj` is
//! nearest (geodesic angle) to the pose's, in that keyframe's own camera and pose. The optimiser handles a
//! reference at another pose and camera ([`tracker::align::PreparedReference`] uses the view's own `k` and
//! `t_cam_obj`), so only the reference changes. The rotation, not the viewing direction alone, picks the keyframe:
//! the features are not invariant to in-plane rotation, so a keyframe with the right roll is the more similar image.
//!
//! The alignment points come from the keyframes too (their depth back-projected into the object frame, one point
//! per voxel), so the method needs nothing but the views.

use crate::error::{HarnessError, Result};
use datasets::views::ViewSet;
use geometry::{Intrinsics, Pose};
use nalgebra::Point3;
use std::collections::BTreeMap;
use std::path::Path;
use tracker::align::{points_from_view, ReferenceRenderer, ReferenceView, RenderError};
use tracker::lie::{pose_distance, ChannelMap};

/// The nearest-keyframe "renderer".
#[derive(Debug, Clone)]
pub struct KeyframeRenderer {
    views: Vec<ReferenceView>,
}

impl KeyframeRenderer {
    /// Keyframes from views already in memory (each in its own camera and pose). Errors when `views` is empty.
    pub fn from_views(views: Vec<ReferenceView>) -> Result<Self> {
        if views.is_empty() {
            return Err(HarnessError::Config("static keyframes: no keyframe".into()));
        }
        Ok(KeyframeRenderer { views })
    }

    /// Loads every view of a views folder (`transforms.json`, rgb/, mask/, depth/), each cropped to its mask's
    /// bounding box grown by `margin` pixels. Views without depth or with an empty mask are refused, naming the file.
    pub fn load(dir: &Path, margin: u32) -> Result<Self> {
        let set = ViewSet::open(dir)?;
        let mut views = Vec::with_capacity(set.len());
        for i in 0..set.len() {
            let im = set.load(i)?;
            let file = &set.meta.frames[i].file_path;
            let depth = im.depth.ok_or_else(|| {
                HarnessError::Config(format!(
                    "{}: frames[{i}] ({file}) has no depth_file_path: static keyframes need depth",
                    dir.join("transforms.json").display()
                ))
            })?;
            let k = set.intrinsics(i);
            let (w, h) = (k.width as usize, k.height as usize);
            let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0usize, 0usize);
            for (j, m) in im.mask.as_raw().iter().enumerate() {
                if *m > 0 {
                    let (x, y) = (j % w, j / w);
                    x0 = x0.min(x);
                    y0 = y0.min(y);
                    x1 = x1.max(x);
                    y1 = y1.max(y);
                }
            }
            if x0 > x1 {
                return Err(HarnessError::Config(format!(
                    "{}: frames[{i}] ({file}): empty mask",
                    dir.join("transforms.json").display()
                )));
            }
            let m = margin as usize;
            let (x0, y0, x1, y1) = (
                x0.saturating_sub(m),
                y0.saturating_sub(m),
                (x1 + m).min(w - 1),
                (y1 + m).min(h - 1),
            );
            let (cw, ch) = (x1 - x0 + 1, y1 - y0 + 1);
            let mut rgb = ChannelMap::zeros(cw, ch, 3);
            let mut dep = ChannelMap::zeros(cw, ch, 1);
            let mut opa = ChannelMap::zeros(cw, ch, 1);
            for y in 0..ch {
                for x in 0..cw {
                    let (fx, fy) = (x + x0, y + y0);
                    let a = im.mask.as_raw()[fy * w + fx] as f32 / 255.0;
                    let c = im.rgb.get_pixel(fx as u32, fy as u32).0;
                    // views are on black, so the colour is already premultiplied by the mask's coverage
                    for (o, v) in rgb.pixel_mut(x, y).iter_mut().zip(c) {
                        *o = v as f32 / 255.0;
                    }
                    opa.pixel_mut(x, y)[0] = a;
                    dep.pixel_mut(x, y)[0] = if a > 0.0 { depth.data[fy * w + fx] } else { 0.0 };
                }
            }
            views.push(ReferenceView {
                rgb,
                depth: dep,
                opacity: opa,
                k,
                t_cam_obj: set.pose(i),
                crop_offset: [x0 as u32, y0 as u32],
                geometry: Default::default(),
            });
        }
        Self::from_views(views)
    }

    /// Number of keyframes.
    pub fn len(&self) -> usize {
        self.views.len()
    }

    /// Always false (a renderer has at least one keyframe).
    pub fn is_empty(&self) -> bool {
        self.views.is_empty()
    }

    /// The keyframes.
    pub fn views(&self) -> &[ReferenceView] {
        &self.views
    }

    /// Index of the keyframe whose rotation is nearest (geodesic angle) to `t_cam_obj`'s.
    pub fn nearest(&self, t_cam_obj: &Pose) -> usize {
        // log map, not `Rotation3::angle` (whose acos turns a trace a hair above 3 into NaN for equal rotations)
        let angle = |v: &ReferenceView| pose_distance(&v.t_cam_obj, t_cam_obj).1;
        (0..self.views.len())
            .min_by(|&a, &b| angle(&self.views[a]).total_cmp(&angle(&self.views[b])))
            .expect("at least one keyframe")
    }

    /// Alignment points: every `step`-th opaque pixel of every keyframe back-projected into the object frame, one
    /// point (the first seen) per cube of side `voxel` metres.
    pub fn points(&self, voxel: f64, step: usize) -> Vec<Point3<f64>> {
        let mut cells: BTreeMap<[i64; 3], Point3<f64>> = BTreeMap::new();
        for v in &self.views {
            for p in points_from_view(v, step, 0.99) {
                let key = [p.x, p.y, p.z].map(|c| (c / voxel).floor() as i64);
                cells.entry(key).or_insert(p);
            }
        }
        cells.into_values().collect()
    }
}

impl ReferenceRenderer for KeyframeRenderer {
    /// The nearest keyframe, in its own camera and pose (`k` is not used).
    fn render(&self, _k: &Intrinsics, t_cam_obj: &Pose) -> std::result::Result<ReferenceView, RenderError> {
        Ok(self.views[self.nearest(t_cam_obj)].clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pixtrack::{Ablation, PixTrack, PixTrackConfig, TemplateRenderer};
    use crate::protocol::TrackStep;
    use crate::run::Mode;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    use tracker::align::synthetic::SyntheticScene;

    fn k(w: u32, h: u32, f: f64) -> Intrinsics {
        Intrinsics {
            fx: f,
            fy: f * 1.01,
            cx: w as f64 / 2.0 - 0.7,
            cy: h as f64 / 2.0 + 0.4,
            width: w,
            height: h,
        }
    }

    fn pose(axis: Vector3<f64>, deg: f64, t: Vector3<f64>) -> Pose {
        Pose::from_parts(
            Translation3::from(t),
            UnitQuaternion::from_scaled_axis(axis.normalize() * deg.to_radians()).to_rotation_matrix(),
        )
    }

    /// Keyframes of the synthetic box every 15° about y, at 0.35 m in a 128² camera (like the training views).
    fn keyframes(scene: &SyntheticScene) -> KeyframeRenderer {
        let kk = k(128, 128, 230.0);
        let base = pose(Vector3::new(1.0, 0.0, 0.0), 25.0, Vector3::zeros());
        let views = (0..24)
            .map(|i| {
                let r = pose(Vector3::y(), 15.0 * i as f64, Vector3::zeros()) * base;
                let p = Pose::from_parts(Translation3::new(0.0, 0.0, 0.35), r.rotation);
                scene.reference(&kk, &p, 6)
            })
            .collect();
        KeyframeRenderer::from_views(views).unwrap()
    }

    #[test]
    fn nearest_is_by_rotation_and_ignores_translation() {
        let scene = SyntheticScene::new(Vector3::new(0.04, 0.03, 0.025), 5);
        let kf = keyframes(&scene);
        let r5 = kf.views()[5].t_cam_obj.rotation;
        let q = Pose::from_parts(Translation3::new(0.1, -0.05, 0.9), r5);
        assert_eq!(kf.nearest(&q), 5);
        let near6 = pose(Vector3::y(), 6.0, Vector3::zeros()).rotation * r5;
        assert_eq!(
            kf.nearest(&Pose::from_parts(Translation3::new(0.0, 0.0, 0.6), near6)),
            5
        );
        let near6b = pose(Vector3::y(), 9.0, Vector3::zeros()).rotation * r5;
        assert_eq!(
            kf.nearest(&Pose::from_parts(Translation3::new(0.0, 0.0, 0.6), near6b)),
            6
        );
        // every keyframe point lies on the box surface
        let h = scene.half_extents;
        let pts = kf.points(0.004, 2);
        assert!(pts.len() > 100, "{} points", pts.len());
        for p in &pts {
            let d = (0..3).map(|a| (p[a].abs() - h[a]).abs()).fold(f64::MAX, f64::min);
            assert!(d < 2e-3, "{p:?} is {d} m off the surface");
        }
    }

    #[test]
    fn tracks_from_a_static_keyframe_at_another_pose_and_camera() {
        let scene = SyntheticScene::new(Vector3::new(0.04, 0.03, 0.025), 5);
        let kf = keyframes(&scene);
        let points = kf.points(0.004, 2);
        let qk = k(200, 160, 420.0);
        // the truth: 5° off keyframe 3's rotation, at 0.6 m, off-centre; start 6 mm / 2° off it
        let r = pose(Vector3::new(0.3, 1.0, 0.2), 5.0, Vector3::zeros()).rotation * kf.views()[3].t_cam_obj.rotation;
        let gt = Pose::from_parts(Translation3::new(0.01, -0.008, 0.6), r);
        let start = pose(Vector3::new(1.0, -0.5, 0.3), 2.0, Vector3::new(0.004, -0.003, 0.003)) * gt;
        let img = scene.frame(&qk, &gt);
        let frame = datasets::sequence::Frame {
            video: "syn".into(),
            frame: 1,
            color: image::RgbImage::from_fn(qk.width, qk.height, |x, y| {
                let p = img.rgb.pixel(x as usize, y as usize);
                image::Rgb([0, 1, 2].map(|c| (p[c].clamp(0.0, 1.0) * 255.0).round() as u8))
            }),
            depth: None,
            label: None,
            intrinsics: qk,
            depth_factor: 10000.0,
            objects: vec![],
            model_frame: datasets::models::ModelFrame::Y,
        };
        let mut cfg = PixTrackConfig::default();
        Ablation::StaticKeyframe.apply(&mut cfg);
        let mut t = PixTrack::new(TemplateRenderer::Keyframes(kf), points.clone(), &cfg, Mode::Rgb);
        t.reset(&start);
        let (est, info) = t.step(&frame).unwrap();
        let err = |p: &Pose| crate::metrics::add(p, &gt, &points) * 1000.0;
        assert!(info.iterations > 0);
        assert!(
            err(&est) < 0.4 * err(&start) && err(&est) < 3.0,
            "ADD {:.2} mm from {:.2} mm",
            err(&est),
            err(&start)
        );
    }
}
