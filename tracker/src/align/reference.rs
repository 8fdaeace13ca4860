//! The reference view (a render at the previous pose) and what the optimizer keeps of it.
//!
//! # Contract
//! - [`ReferenceView`] is what any renderer hands over (the NeRF's baked grid, the synthetic test renderer): RGB in
//!   [0, 1], z-depth in metres (0 = no surface), opacity in [0, 1], all over a crop of the full image whose top-left
//!   pixel is full-image pixel `crop_offset`; `k` is the *full-image* camera and `t_cam_obj` the render pose.
//! - [`PreparedReference`] holds, for the object points visible in the render, their reference features at every
//!   pyramid level and their rendered depth. Visibility: the point projects into the crop, the opacity there is at
//!   least `min_opacity`, the rendered depth is valid and within `visibility_tol` of the point's z (z-test).
//!   It depends only on the render, so it is what a reference cache stores. It also keeps each point's distance to
//!   the reference silhouette: features near it see the render's empty background, which a real frame does not
//!   have, so the optimizer can leave such points out (`MaskConfig::silhouette_margin`).

use std::sync::{Arc, OnceLock};

use geometry::{Intrinsics, Pose};
use nalgebra::Point3;

use super::config::MaskConfig;
use crate::features::FeatureExtractor;
use crate::lie::camera::{crop_intrinsics, project, scale_intrinsics};
use crate::lie::ChannelMap;

/// A rendered reference view of one object.
#[derive(Debug, Clone)]
pub struct ReferenceView {
    /// Colour, 3 channels in [0, 1], crop-sized, premultiplied by opacity (black where the object is absent).
    pub rgb: ChannelMap,
    /// z-depth (along the optical axis), metres, 1 channel, 0 where the object is absent.
    pub depth: ChannelMap,
    /// Accumulated opacity in [0, 1], 1 channel.
    pub opacity: ChannelMap,
    /// The full-image camera the view was rendered with.
    pub k: Intrinsics,
    /// The pose the view was rendered at (object → camera).
    pub t_cam_obj: Pose,
    /// Full-image pixel of the crop's top-left pixel, `(x0, y0)`.
    pub crop_offset: [u32; 2],
    /// The visibility and silhouette data the first [`PreparedReference`] of this view computed, shared by its
    /// clones (a cache hit prepares the same view again); empty for a new view (`Default::default()`).
    pub geometry: Arc<OnceLock<ViewGeometry>>,
}

impl ReferenceView {
    /// This view with its colour composited over `frame_rgb` (the full frame): `α·render + (1 − α)·frame`, the
    /// render being premultiplied by its opacity α. Features near the silhouette then see the frame's real
    /// background instead of the renderer's empty one. Pixels of the crop outside the frame keep the render.
    pub fn composited_over(&self, frame_rgb: &ChannelMap) -> ReferenceView {
        let mut out = self.clone();
        let [x0, y0] = self.crop_offset.map(|v| v as usize);
        for y in 0..out.rgb.height {
            for x in 0..out.rgb.width {
                let (fx, fy) = (x + x0, y + y0);
                if fx >= frame_rgb.width || fy >= frame_rgb.height {
                    continue;
                }
                let a = self.opacity.pixel(x, y)[0].clamp(0.0, 1.0);
                let q = frame_rgb.pixel(fx, fy);
                for (p, qv) in out.rgb.pixel_mut(x, y).iter_mut().zip(q) {
                    *p += (1.0 - a) * qv;
                }
            }
        }
        out
    }

    /// The camera of the crop (principal point shifted by the offset, size of the maps).
    pub fn crop_k(&self) -> Intrinsics {
        crop_intrinsics(
            &self.k,
            self.crop_offset[0],
            self.crop_offset[1],
            self.rgb.width as u32,
            self.rgb.height as u32,
        )
    }
}

/// Why a render could not be produced.
#[derive(Debug, thiserror::Error)]
#[error("reference render failed: {0}")]
pub struct RenderError(pub String);

/// Something that renders an object at a pose: the NeRF's baked renderer implements this.
pub trait ReferenceRenderer: Send + Sync {
    /// Renders the object seen by camera `k` at `t_cam_obj` (the renderer chooses the crop).
    fn render(&self, k: &Intrinsics, t_cam_obj: &Pose) -> Result<ReferenceView, RenderError>;
}

/// The object points visible in a reference, with their reference features and depth.
#[derive(Debug, Clone)]
pub struct PreparedReference {
    /// Render pose.
    pub t_cam_obj: Pose,
    /// Strides of the feature levels, coarse to fine.
    pub strides: Vec<u32>,
    /// Channels per feature.
    pub channels: usize,
    /// Visible points, object frame, metres.
    pub points_obj: Vec<Point3<f64>>,
    /// Per-point base weight w_i (1 unless the caller sets otherwise).
    pub weights: Vec<f64>,
    /// Rendered z-depth at each point's reference pixel, metres.
    pub depth_ref: Vec<f64>,
    /// Unit surface normal at each point, object frame, facing the reference camera, from the rendered depth
    /// around its reference pixel ([`surface_normal`]); NaN where that depth is missing or not smooth.
    pub normals_obj: Vec<[f32; 3]>,
    /// Per level: `channels` reference features per point (NaN-free; see `valid`).
    pub features: Vec<Vec<f32>>,
    /// Per level: whether the point's reference feature could be sampled at that level.
    pub valid: Vec<Vec<bool>>,
    /// Distance (full-resolution pixels, chamfer) from each point's reference pixel to the nearest pixel outside
    /// the object's silhouette (opacity < `min_opacity`).
    pub silhouette_distance: Vec<f32>,
    /// Number of candidate points before the visibility test.
    pub candidates: usize,
}

/// Chamfer (3-4) distance, in pixels, from every pixel to the nearest pixel with `inside = false`; pixels beyond the
/// map count as outside.
pub fn distance_to_outside(inside: &[bool], w: usize, h: usize) -> Vec<f32> {
    let big = f32::MAX / 4.0;
    // A one-pixel frame of "outside" around the map, so that the two sweeps need no bounds tests.
    let pw = w + 2;
    let mut d = vec![0.0f32; pw * (h + 2)];
    for y in 0..h {
        for x in 0..w {
            if inside[y * w + x] {
                d[(y + 1) * pw + x + 1] = big;
            }
        }
    }
    for y in 1..=h {
        for x in 1..=w {
            let i = y * pw + x;
            let m = (d[i - 1] + 3.0)
                .min(d[i - pw] + 3.0)
                .min(d[i - pw - 1] + 4.0)
                .min(d[i - pw + 1] + 4.0);
            d[i] = d[i].min(m);
        }
    }
    for y in (1..=h).rev() {
        for x in (1..=w).rev() {
            let i = y * pw + x;
            let m = (d[i + 1] + 3.0)
                .min(d[i + pw] + 3.0)
                .min(d[i + pw + 1] + 4.0)
                .min(d[i + pw - 1] + 4.0);
            d[i] = d[i].min(m);
        }
    }
    let mut out = Vec::with_capacity(w * h);
    for y in 1..=h {
        out.extend(d[y * pw + 1..y * pw + 1 + w].iter().map(|v| v / 3.0));
    }
    out
}

/// What a preparation derives from a view's geometry alone (opacity, depth, pose) — the visible points, their
/// rendered depth and their distance to the silhouette — kept with the view ([`ReferenceView::geometry`]) so that
/// a view served again by the reference cache is not tested again. Keyed by the point set and the masks it used.
#[derive(Debug, Clone)]
pub struct ViewGeometry {
    key: GeometryKey,
    visible: Vec<Point3<f64>>,
    depth_ref: Vec<f64>,
    normals_obj: Vec<[f32; 3]>,
    silhouette_distance: Vec<f32>,
}

/// Identifies the inputs of a [`ViewGeometry`] besides the view: the point set (address, length, first point) and the
/// visibility masks.
#[derive(Debug, Clone, Copy, PartialEq)]
struct GeometryKey {
    points: (usize, usize, [u64; 3]),
    min_opacity: u64,
    visibility_tol: u64,
}

impl GeometryKey {
    fn of(points_obj: &[Point3<f64>], masks: &MaskConfig) -> Self {
        let first = points_obj
            .first()
            .map_or([0; 3], |p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]);
        GeometryKey {
            points: (points_obj.as_ptr() as usize, points_obj.len(), first),
            min_opacity: masks.min_opacity.to_bits(),
            visibility_tol: masks.visibility_tol.to_bits(),
        }
    }
}

impl ViewGeometry {
    /// Visibility (projection into the crop, opacity, z-test) and silhouette distances of `points_obj` in `view`.
    fn compute(view: &ReferenceView, points_obj: &[Point3<f64>], masks: &MaskConfig) -> Self {
        let kc = view.crop_k();
        let mut visible = Vec::new();
        let mut depth_ref = Vec::new();
        let mut normals_obj = Vec::new();
        let r_obj_cam = view.t_cam_obj.rotation.inverse();
        let mut o = [0.0];
        for p in points_obj {
            let p_cam = view.t_cam_obj * p;
            let Some(px) = project(&kc, &p_cam) else {
                continue;
            };
            if !view.opacity.sample(px.x, px.y, &mut o) || o[0] < masks.min_opacity {
                continue;
            }
            let Some((d, _)) = view.depth.sample_depth(px.x, px.y, masks.visibility_tol) else {
                continue;
            };
            if (d - p_cam.z).abs() > masks.visibility_tol {
                continue;
            }
            visible.push(*p);
            depth_ref.push(d);
            normals_obj.push(
                match surface_normal(&view.depth, &kc, px.x, px.y, masks.visibility_tol) {
                    Some(n) => {
                        let n = r_obj_cam * n;
                        [n.x as f32, n.y as f32, n.z as f32]
                    }
                    None => [f32::NAN; 3],
                },
            );
        }
        let inside: Vec<bool> = view
            .opacity
            .data
            .iter()
            .map(|&o| o as f64 >= masks.min_opacity)
            .collect();
        let dist = distance_to_outside(&inside, view.opacity.width, view.opacity.height);
        let silhouette_distance = visible
            .iter()
            .map(|p| {
                let px = project(&kc, &(view.t_cam_obj * p)).expect("visible points project");
                let (x, y) = (px.x.round() as usize, px.y.round() as usize);
                dist[y.min(view.opacity.height - 1) * view.opacity.width + x.min(view.opacity.width - 1)]
            })
            .collect();
        ViewGeometry {
            key: GeometryKey::of(points_obj, masks),
            visible,
            depth_ref,
            normals_obj,
            silhouette_distance,
        }
    }
}

/// Half-width, in pixels, of the central differences of [`surface_normal`].
const NORMAL_STEP_PX: f64 = 1.5;

/// The unit normal (camera frame, facing the camera) of the surface that `depth` (z-depth, camera `k`) shows at
/// pixel `(u, v)`: the cross product of central differences of the back-projected depth at ±[`NORMAL_STEP_PX`]
/// along each image axis. `None` when a sample is missing or differs from the centre's depth by more than
/// `max_jump` per pixel of step (a depth edge, not a surface).
pub fn surface_normal(
    depth: &ChannelMap,
    k: &Intrinsics,
    u: f64,
    v: f64,
    max_jump: f64,
) -> Option<nalgebra::Vector3<f64>> {
    let h = NORMAL_STEP_PX;
    let (z0, _) = depth.sample_depth(u, v, f64::INFINITY)?;
    let at = |du: f64, dv: f64| -> Option<Point3<f64>> {
        let (z, _) = depth.sample_depth(u + du, v + dv, f64::INFINITY)?;
        ((z - z0).abs() <= max_jump * h).then(|| k.backproject(u + du, v + dv, z))
    };
    let tu = at(h, 0.0)? - at(-h, 0.0)?;
    let tv = at(0.0, h)? - at(0.0, -h)?;
    facing_normal(&tu, &tv, k, u, v)
}

/// The unit normal of the surface spanned by the tangents `tu`, `tv` at pixel `(u, v)` of camera `k`, turned to
/// face the camera (against the ray to the surface); `None` when the tangents are degenerate.
pub(crate) fn facing_normal(
    tu: &nalgebra::Vector3<f64>,
    tv: &nalgebra::Vector3<f64>,
    k: &Intrinsics,
    u: f64,
    v: f64,
) -> Option<nalgebra::Vector3<f64>> {
    let n = tu.cross(tv);
    let len = n.norm();
    if len.is_nan() || len <= 0.0 {
        return None;
    }
    let n = n / len;
    let ray = k.backproject(u, v, 1.0).coords;
    Some(if n.dot(&ray) > 0.0 { -n } else { n })
}

impl PreparedReference {
    /// Selects the visible points among `points_obj` and samples the reference features at every level.
    pub fn new(
        view: &ReferenceView,
        points_obj: &[Point3<f64>],
        extractor: &dyn FeatureExtractor,
        masks: &MaskConfig,
    ) -> Self {
        let key = GeometryKey::of(points_obj, masks);
        let other_points;
        let geo = match view.geometry.get().filter(|g| g.key == key) {
            Some(g) => g,
            // the first preparation of a view keeps its geometry for the next ones (cache hits); a view that
            // already keeps another point set's gets this one computed and handed back
            None => match view.geometry.set(ViewGeometry::compute(view, points_obj, masks)) {
                Ok(()) => view.geometry.get().expect("just set"),
                Err(g) => {
                    other_points = g;
                    &other_points
                }
            },
        };
        let (visible, depth_ref, normals_obj, silhouette_distance) = (
            geo.visible.clone(),
            geo.depth_ref.clone(),
            geo.normals_obj.clone(),
            geo.silhouette_distance.clone(),
        );
        let kc = view.crop_k();
        let pyramid = extractor.extract(&view.rgb);
        let channels = extractor.channels();
        let mut features = Vec::new();
        let mut valid = Vec::new();
        let mut buf = vec![0.0f64; channels];
        for level in &pyramid.levels {
            let kl = scale_intrinsics(&kc, level.stride);
            let mut f = vec![0.0f32; visible.len() * channels];
            let mut ok = vec![false; visible.len()];
            for (i, p) in visible.iter().enumerate() {
                let Some(px) = project(&kl, &(view.t_cam_obj * p)) else {
                    continue;
                };
                if level.map.sample(px.x, px.y, &mut buf) {
                    ok[i] = true;
                    for (d, s) in f[i * channels..(i + 1) * channels].iter_mut().zip(&buf) {
                        *d = *s as f32;
                    }
                }
            }
            features.push(f);
            valid.push(ok);
        }
        PreparedReference {
            t_cam_obj: view.t_cam_obj,
            strides: pyramid.levels.iter().map(|l| l.stride).collect(),
            channels,
            weights: vec![1.0; visible.len()],
            points_obj: visible,
            depth_ref,
            normals_obj,
            features,
            valid,
            silhouette_distance,
            candidates: points_obj.len(),
        }
    }
}

/// Object points back-projected from every `step`-th pixel of the reference where it is opaque and has depth:
/// a point set for objects whose asset carries none.
pub fn points_from_view(view: &ReferenceView, step: usize, min_opacity: f64) -> Vec<Point3<f64>> {
    let kc = view.crop_k();
    let inv = view.t_cam_obj.inverse();
    let mut pts = Vec::new();
    for y in (0..view.depth.height).step_by(step.max(1)) {
        for x in (0..view.depth.width).step_by(step.max(1)) {
            let z = view.depth.pixel(x, y)[0] as f64;
            if z > 0.0 && view.opacity.pixel(x, y)[0] as f64 >= min_opacity {
                pts.push(inv * kc.backproject(x as f64, y as f64, z));
            }
        }
    }
    pts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_view_prepared_again_reuses_its_geometry_and_other_points_recompute_it() {
        use crate::align::synthetic::SyntheticScene;
        use crate::features::GradientExtractor;
        use nalgebra::{Translation3, Vector3};
        let k = Intrinsics {
            fx: 200.0,
            fy: 210.0,
            cx: 40.3,
            cy: 30.7,
            width: 80,
            height: 60,
        };
        let pose = Pose::from_parts(
            Translation3::new(0.002, -0.001, 0.5),
            crate::lie::exp_so3(&Vector3::new(0.1, 0.3, -0.2)),
        );
        let view = SyntheticScene::new(Vector3::new(0.03, 0.02, 0.02), 1).reference(&k, &pose, 2);
        let (ext, masks) = (GradientExtractor::default(), MaskConfig::default());
        let points = points_from_view(&view, 2, 0.5);
        assert!(view.geometry.get().is_none());
        let first = PreparedReference::new(&view, &points, &ext, &masks);
        assert!(
            view.geometry.get().is_some(),
            "the first preparation keeps its geometry"
        );
        // A clone (what a cache hit hands out) shares it and prepares the same points.
        let again = PreparedReference::new(&view.clone(), &points, &ext, &masks);
        assert_eq!(again.points_obj, first.points_obj);
        assert_eq!(again.silhouette_distance, first.silhouette_distance);
        assert_eq!(again.depth_ref, first.depth_ref);
        // Another point set does not take the stored geometry: same result as on a fresh view.
        let half = &points[..points.len() / 2];
        let mut fresh = view.clone();
        fresh.geometry = Default::default();
        let a = PreparedReference::new(&view, half, &ext, &masks);
        let b = PreparedReference::new(&fresh, half, &ext, &masks);
        assert_eq!(a.points_obj, b.points_obj);
        assert!(a.points_obj.len() < first.points_obj.len());
        assert_eq!(a.silhouette_distance, b.silhouette_distance);
    }

    #[test]
    fn distance_to_outside_counts_steps_to_the_nearest_outside_pixel() {
        // All inside: the map's surroundings are the outside.
        let (w, h) = (9, 7);
        let d = distance_to_outside(&vec![true; w * h], w, h);
        assert_eq!(d[0], 1.0);
        assert_eq!(d[3 * w + 4], 4.0, "centre row 3: four steps to the row above the map");
        // One outside pixel in the middle of a large inside region: axis neighbours 1, diagonal 4/3.
        let (w, h) = (21, 21);
        let mut inside = vec![true; w * h];
        inside[10 * w + 10] = false;
        let d = distance_to_outside(&inside, w, h);
        assert_eq!(d[10 * w + 10], 0.0);
        assert_eq!(d[10 * w + 11], 1.0);
        assert!((d[11 * w + 11] - 4.0 / 3.0).abs() < 1e-6);
        assert_eq!(d[10 * w + 13], 3.0);
    }
}
