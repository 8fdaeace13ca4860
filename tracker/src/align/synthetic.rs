//! An analytic test renderer: a procedurally textured box, ray-cast exactly, with an optional background plane and
//! occluder. It produces frames (RGB, z-depth) and [`ReferenceView`]s, so the optimizer can be tested end to end
//! without a NeRF. Deterministic: everything follows from the seed.
//!
//! Geometry: the box is centred at the object origin with half extents `half_extents` (metres). A camera ray through
//! pixel `(u, v)` is `d = ((u − cx)/fx, (v − cy)/fy, 1)` in the camera frame, so the ray parameter of a hit *is* its
//! z-depth. Colour is averaged over `supersample²` sub-pixel rays; depth comes from the pixel-centre ray (as a
//! sensor would not average across an edge); opacity is the fraction of sub-rays that hit the object.

use geometry::{Intrinsics, Pose};
use nalgebra::{Point3, Vector3};

use super::reference::{ReferenceRenderer, ReferenceView, RenderError};
use crate::lie::camera::project;
use crate::lie::testing::Rng;
use crate::lie::ChannelMap;

/// A sum-of-sinusoids colour texture over ℝ³.
#[derive(Debug, Clone)]
struct Texture {
    /// (wave vector rad/m, phase, amplitude) per colour channel.
    waves: [Vec<(Vector3<f64>, f64, f64)>; 3],
    base: [f64; 3],
}

impl Texture {
    fn new(seed: u64, min_k: f64, max_k: f64) -> Self {
        let mut rng = Rng::new(seed);
        let mut waves: [Vec<(Vector3<f64>, f64, f64)>; 3] = Default::default();
        for w in waves.iter_mut() {
            for _ in 0..5 {
                let k = rng.unit_vector() * rng.uniform(min_k, max_k);
                w.push((k, rng.uniform(0.0, std::f64::consts::TAU), rng.uniform(0.4, 1.0)));
            }
        }
        let base = [rng.uniform(0.3, 0.5), rng.uniform(0.3, 0.5), rng.uniform(0.3, 0.5)];
        Texture { waves, base }
    }

    fn colour(&self, p: &Vector3<f64>) -> [f64; 3] {
        let mut c = [0.0; 3];
        for (ch, out) in c.iter_mut().enumerate() {
            let s: f64 = self.waves[ch].iter().map(|(k, ph, a)| a * (k.dot(p) + ph).sin()).sum();
            *out = self.base[ch] + 0.25 * (0.8 * s).tanh();
        }
        c
    }
}

/// Ray–box intersection (slab method) for a box `[lo, hi]`; the entry parameter if it is positive.
fn ray_box(o: &Vector3<f64>, d: &Vector3<f64>, lo: &Vector3<f64>, hi: &Vector3<f64>) -> Option<f64> {
    let (mut tmin, mut tmax) = (f64::NEG_INFINITY, f64::INFINITY);
    for a in 0..3 {
        if d[a].abs() < 1e-15 {
            if o[a] < lo[a] || o[a] > hi[a] {
                return None;
            }
            continue;
        }
        let t1 = (lo[a] - o[a]) / d[a];
        let t2 = (hi[a] - o[a]) / d[a];
        tmin = tmin.max(t1.min(t2));
        tmax = tmax.min(t1.max(t2));
    }
    (tmax >= tmin && tmin > 0.0).then_some(tmin)
}

/// An axis-aligned box in the *camera* frame that hides what is behind it.
#[derive(Debug, Clone)]
pub struct Occluder {
    /// Minimum corner, camera frame, metres.
    pub min: Vector3<f64>,
    /// Maximum corner, camera frame, metres.
    pub max: Vector3<f64>,
}

/// The synthetic scene.
#[derive(Debug, Clone)]
pub struct SyntheticScene {
    /// Box half extents, metres.
    pub half_extents: Vector3<f64>,
    /// Sub-pixel rays per axis for colour and opacity.
    pub supersample: usize,
    /// Depth (camera z, metres) of a textured background plane in frames; `None` = black, no depth.
    pub background_z: Option<f64>,
    /// An occluder present in frames (never in references).
    pub occluder: Option<Occluder>,
    object: Texture,
    background: Texture,
    occluder_tex: Texture,
}

/// One rendered image.
#[derive(Debug, Clone)]
pub struct SyntheticImage {
    /// Colour, 3 channels.
    pub rgb: ChannelMap,
    /// z-depth, metres, 0 where nothing was hit.
    pub depth: ChannelMap,
    /// Fraction of sub-rays that hit the object.
    pub opacity: ChannelMap,
}

enum Hit {
    Object(Vector3<f64>, f64),
    Other([f64; 3], f64),
    None,
}

impl SyntheticScene {
    /// A box of the given half extents with textures drawn from `seed`, a background plane at 1 m, no occluder.
    pub fn new(half_extents: Vector3<f64>, seed: u64) -> Self {
        SyntheticScene {
            half_extents,
            supersample: 2,
            background_z: Some(1.0),
            occluder: None,
            object: Texture::new(seed, 60.0, 250.0),
            background: Texture::new(seed.wrapping_add(1), 40.0, 200.0),
            occluder_tex: Texture::new(seed.wrapping_add(2), 80.0, 300.0),
        }
    }

    fn trace(&self, d_cam: &Vector3<f64>, t_cam_obj: &Pose, object_only: bool) -> Hit {
        let rt = t_cam_obj.rotation.inverse();
        let o_obj = rt * (-t_cam_obj.translation.vector);
        let d_obj = rt * d_cam;
        let mut best = Hit::None;
        let mut best_z = f64::INFINITY;
        if let Some(t) = ray_box(&o_obj, &d_obj, &(-self.half_extents), &self.half_extents) {
            best_z = t;
            best = Hit::Object(o_obj + d_obj * t, t);
        }
        if object_only {
            return best;
        }
        if let Some(occ) = &self.occluder {
            if let Some(t) = ray_box(&Vector3::zeros(), d_cam, &occ.min, &occ.max) {
                if t < best_z {
                    best_z = t;
                    best = Hit::Other(self.occluder_tex.colour(&(d_cam * t)), t);
                }
            }
        }
        if let Some(zb) = self.background_z {
            if zb < best_z {
                best = Hit::Other(self.background.colour(&(d_cam * zb)), zb);
            }
        }
        best
    }

    /// Renders the `w × h` window at full-image pixel `(x0, y0)` of camera `k`; `object_only` leaves out the
    /// background and the occluder (a reference render).
    #[allow(clippy::too_many_arguments)]
    pub fn render_window(
        &self,
        k: &Intrinsics,
        t_cam_obj: &Pose,
        x0: u32,
        y0: u32,
        w: usize,
        h: usize,
        object_only: bool,
    ) -> SyntheticImage {
        let ss = self.supersample.max(1);
        let mut rgb = ChannelMap::zeros(w, h, 3);
        let mut depth = ChannelMap::zeros(w, h, 1);
        let mut opacity = ChannelMap::zeros(w, h, 1);
        let ray = |u: f64, v: f64| Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
        for y in 0..h {
            for x in 0..w {
                let (u, v) = ((x0 as usize + x) as f64, (y0 as usize + y) as f64);
                let mut c = [0.0; 3];
                let mut hits = 0;
                for sy in 0..ss {
                    for sx in 0..ss {
                        let du = (sx as f64 + 0.5) / ss as f64 - 0.5;
                        let dv = (sy as f64 + 0.5) / ss as f64 - 0.5;
                        let col = match self.trace(&ray(u + du, v + dv), t_cam_obj, object_only) {
                            Hit::Object(p, _) => {
                                hits += 1;
                                self.object.colour(&p)
                            }
                            Hit::Other(col, _) => col,
                            Hit::None => [0.0; 3],
                        };
                        (0..3).for_each(|i| c[i] += col[i]);
                    }
                }
                let n = (ss * ss) as f64;
                let px = rgb.pixel_mut(x, y);
                (0..3).for_each(|i| px[i] = (c[i] / n) as f32);
                opacity.pixel_mut(x, y)[0] = (hits as f64 / n) as f32;
                depth.pixel_mut(x, y)[0] = match self.trace(&ray(u, v), t_cam_obj, object_only) {
                    Hit::Object(_, z) | Hit::Other(_, z) => z as f32,
                    Hit::None => 0.0,
                };
            }
        }
        SyntheticImage { rgb, depth, opacity }
    }

    /// A full frame (background and occluder included).
    pub fn frame(&self, k: &Intrinsics, t_cam_obj: &Pose) -> SyntheticImage {
        self.render_window(k, t_cam_obj, 0, 0, k.width as usize, k.height as usize, false)
    }

    /// A reference view: the object alone over black, cropped to its projected box plus `margin` pixels.
    pub fn reference(&self, k: &Intrinsics, t_cam_obj: &Pose, margin: u32) -> ReferenceView {
        let h = self.half_extents;
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for i in 0..8 {
            let c = Point3::new(
                if i & 1 == 0 { -h.x } else { h.x },
                if i & 2 == 0 { -h.y } else { h.y },
                if i & 4 == 0 { -h.z } else { h.z },
            );
            if let Some(px) = project(k, &(t_cam_obj * c)) {
                for a in 0..2 {
                    lo[a] = lo[a].min(px[a]);
                    hi[a] = hi[a].max(px[a]);
                }
            }
        }
        let clamp = |v: f64, n: u32| v.clamp(0.0, (n - 1) as f64) as u32;
        let m = margin as f64;
        let (x0, y0) = (clamp(lo[0] - m, k.width), clamp(lo[1] - m, k.height));
        let (x1, y1) = (clamp(hi[0] + m, k.width), clamp(hi[1] + m, k.height));
        let (w, hh) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
        let img = self.render_window(k, t_cam_obj, x0, y0, w, hh, true);
        ReferenceView {
            rgb: img.rgb,
            depth: img.depth,
            opacity: img.opacity,
            k: *k,
            t_cam_obj: *t_cam_obj,
            crop_offset: [x0, y0],
            geometry: Default::default(),
        }
    }

    /// Points on the box surface on a grid of the given spacing (metres), object frame.
    pub fn surface_points(&self, spacing: f64) -> Vec<Point3<f64>> {
        let h = self.half_extents;
        let mut pts = Vec::new();
        for axis in 0..3 {
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            let na = (2.0 * h[a] / spacing).floor() as usize;
            let nb = (2.0 * h[b] / spacing).floor() as usize;
            for sign in [-1.0, 1.0] {
                for i in 0..na {
                    for j in 0..nb {
                        let mut p = Vector3::zeros();
                        p[axis] = sign * h[axis];
                        p[a] = -h[a] + (i as f64 + 0.5) * 2.0 * h[a] / na as f64;
                        p[b] = -h[b] + (j as f64 + 0.5) * 2.0 * h[b] / nb as f64;
                        pts.push(Point3::from(p));
                    }
                }
            }
        }
        pts
    }
}

impl ReferenceRenderer for SyntheticScene {
    fn render(&self, k: &Intrinsics, t_cam_obj: &Pose) -> Result<ReferenceView, RenderError> {
        Ok(self.reference(k, t_cam_obj, 12))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Translation3};

    #[test]
    fn depth_is_z_and_reference_matches_frame() {
        let k = Intrinsics {
            fx: 300.0,
            fy: 310.0,
            cx: 80.3,
            cy: 60.7,
            width: 160,
            height: 120,
        };
        let scene = SyntheticScene::new(Vector3::new(0.05, 0.04, 0.03), 3);
        let pose = Pose::from_parts(Translation3::new(0.0, 0.0, 0.5), Rotation3::identity());
        let f = scene.frame(&k, &pose);
        // The front face is at z = 0.5 − 0.03 everywhere it is seen; the background at 1 m.
        let (u, v) = (80usize, 60usize);
        assert!((f.depth.pixel(u, v)[0] - 0.47).abs() < 1e-6);
        assert!((f.depth.pixel(2, 2)[0] - 1.0).abs() < 1e-6);
        let r = scene.reference(&k, &pose, 4);
        let (x, y) = (u - r.crop_offset[0] as usize, v - r.crop_offset[1] as usize);
        assert_eq!(r.rgb.pixel(x, y), f.rgb.pixel(u, v));
        assert_eq!(r.opacity.pixel(x, y)[0], 1.0);
        assert_eq!(r.opacity.pixel(0, 0)[0], 0.0);
        assert_eq!(r.depth.pixel(0, 0)[0], 0.0);
    }
}
