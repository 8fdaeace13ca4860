//! The NeRF's baked grid as a [`ReferenceRenderer`]: crops to the projected object bounds and converts the
//! [`crate::nerf::Render`] into a [`ReferenceView`], at the asset's calibrated scale.

use geometry::{Intrinsics, Pose};
use nalgebra::Point3;

use super::reference::{ReferenceRenderer, ReferenceView, RenderError};
use crate::lie::camera::{project, MIN_DEPTH};
use crate::lie::ChannelMap;
use crate::nerf::{BakedGrid, Rect, Render};

/// A [`ReferenceView`] from a NeRF render of camera `k` at `t_cam_obj` (colour on black, z-depth, opacity).
pub fn view_from_render(r: &Render, k: &Intrinsics, t_cam_obj: &Pose) -> ReferenceView {
    let (w, h) = (r.crop.width as usize, r.crop.height as usize);
    let rgb = r.rgb.iter().flat_map(|c| c.iter().copied()).collect();
    ReferenceView {
        rgb: ChannelMap::from_vec(w, h, 3, rgb).expect("render colour is crop-sized"),
        depth: ChannelMap::from_vec(w, h, 1, r.depth.clone()).expect("render depth is crop-sized"),
        opacity: ChannelMap::from_vec(w, h, 1, r.opacity.clone()).expect("render opacity is crop-sized"),
        k: *k,
        t_cam_obj: *t_cam_obj,
        crop_offset: [r.crop.x, r.crop.y],
        geometry: Default::default(),
    }
}

/// Renders references from a baked NeRF grid, cropped to the projection of the object's bounding box
/// (object frame, metres) plus `margin` pixels.
///
/// `scale` is the asset's calibrated size factor ([`crate::nerf::Manifest::scale`]): the object it renders is the
/// NeRF's scaled by `scale` about the object origin. A pinhole camera cannot tell `s·p` seen from `(R, t)` from `p`
/// seen from `(R, t/s)` (the camera-frame point is `s·(R p + t/s)`, the same ray), so the grid is rendered at
/// `(R, t/s)` and its z-depth multiplied by `s`; nothing is resampled.
#[derive(Debug)]
pub struct BakedGridRenderer<'a> {
    /// The baked grid.
    pub grid: &'a BakedGrid,
    /// Bounding-box corners of the object, the grid's object frame (before `scale`), metres (e.g. of its surface
    /// points).
    pub bounds_obj: [Point3<f64>; 2],
    /// Crop margin, pixels.
    pub margin: u32,
    /// Size factor of the rendered object against the grid's (1 = as trained).
    pub scale: f64,
}

impl<'a> BakedGridRenderer<'a> {
    /// A renderer whose crop bounds are the bounding box of `points_obj`, at scale 1 ([`Self::with_scale`]).
    pub fn new(grid: &'a BakedGrid, points_obj: &[Point3<f64>], margin: u32) -> Self {
        let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let mut hi = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in points_obj {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        BakedGridRenderer {
            grid,
            bounds_obj: [lo, hi],
            margin,
            scale: 1.0,
        }
    }

    /// This renderer drawing the grid's object scaled by `scale` about the object origin (colour, opacity and
    /// z-depth alike; the crop follows).
    pub fn with_scale(mut self, scale: f64) -> Self {
        self.scale = scale;
        self
    }
}

/// The crop covering the projection of the box `bounds` at `t_cam_obj`, grown by `margin` and clipped.
pub fn crop_of_box(k: &Intrinsics, t_cam_obj: &Pose, bounds: &[Point3<f64>; 2], margin: u32) -> Option<Rect> {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for i in 0..8 {
        let c = Point3::new(bounds[i & 1].x, bounds[(i >> 1) & 1].y, bounds[(i >> 2) & 1].z);
        let p = t_cam_obj * c;
        if p.z <= MIN_DEPTH {
            return None;
        }
        let px = project(k, &p)?;
        for a in 0..2 {
            lo[a] = lo[a].min(px[a]);
            hi[a] = hi[a].max(px[a]);
        }
    }
    let m = margin as f64;
    let x0 = (lo[0] - m).floor().max(0.0);
    let y0 = (lo[1] - m).floor().max(0.0);
    let x1 = (hi[0] + m).ceil().min(k.width as f64 - 1.0);
    let y1 = (hi[1] + m).ceil().min(k.height as f64 - 1.0);
    (x1 >= x0 + 1.0 && y1 >= y0 + 1.0).then(|| Rect {
        x: x0 as u32,
        y: y0 as u32,
        width: (x1 - x0) as u32 + 1,
        height: (y1 - y0) as u32 + 1,
    })
}

impl ReferenceRenderer for BakedGridRenderer<'_> {
    fn render(&self, k: &Intrinsics, t_cam_obj: &Pose) -> Result<ReferenceView, RenderError> {
        let s = self.scale;
        let in_grid = if s == 1.0 {
            *t_cam_obj
        } else {
            Pose::from_parts((t_cam_obj.translation.vector / s).into(), t_cam_obj.rotation)
        };
        let crop = crop_of_box(k, &in_grid, &self.bounds_obj, self.margin)
            .ok_or_else(|| RenderError("the object is behind the camera or outside the image".into()))?;
        let mut r = self.grid.render(k, &in_grid, crop);
        if s != 1.0 {
            for z in &mut r.depth {
                *z *= s as f32;
            }
        }
        Ok(view_from_render(&r, k, t_cam_obj))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    #[test]
    fn render_converts_to_view_and_crop_covers_the_box() {
        let r = Render {
            crop: Rect {
                x: 5,
                y: 7,
                width: 3,
                height: 2,
            },
            rgb: (0..6).map(|i| [i as f32 * 0.1, 0.0, 1.0]).collect(),
            depth: vec![0.5; 6],
            opacity: vec![1.0; 6],
        };
        let k = Intrinsics {
            fx: 100.0,
            fy: 110.0,
            cx: 20.5,
            cy: 15.5,
            width: 40,
            height: 30,
        };
        let pose = Pose::from_parts(Translation3::new(0.0, 0.0, 0.5), nalgebra::Rotation3::identity());
        let v = view_from_render(&r, &k, &pose);
        assert_eq!((v.rgb.width, v.rgb.height, v.crop_offset), (3, 2, [5, 7]));
        assert_eq!(v.rgb.pixel(1, 1), &[0.4, 0.0, 1.0]);
        let b = [Point3::new(-0.01, -0.01, -0.01), Point3::new(0.01, 0.01, 0.01)];
        let c = crop_of_box(&k, &pose, &b, 2).unwrap();
        // Corners project to 20.5 ± 100·0.01/0.49 ≈ ±2.04 px (nearest face), so the crop spans about 18–23 + margin.
        assert!(c.x <= 16 && c.x + c.width >= 25 && c.y <= 11 && c.y + c.height >= 20);
        let behind = Pose::from_parts(Translation3::new(0.0, 0.0, -0.5), nalgebra::Rotation3::identity());
        assert!(crop_of_box(&k, &behind, &b, 2).is_none());
    }

    /// The sphere grid of the march tests: radius 0.3 of its 0.2 m cube, 60 mm, centred on the object origin.
    #[test]
    fn scaled_render_draws_the_scaled_object() {
        let grid = crate::nerf::baked_march::tests::sphere_grid(8, 4);
        let k = Intrinsics {
            fx: 300.0,
            fy: 320.0,
            cx: 80.3,
            cy: 74.8,
            width: 160,
            height: 150,
        };
        let pose = Pose::from_parts(Translation3::new(0.004, -0.003, 0.5), nalgebra::Rotation3::identity());
        let bounds = [Point3::new(-0.06, -0.06, -0.06), Point3::new(0.06, 0.06, 0.06)];
        let measure = |s: f64| {
            let r = BakedGridRenderer::new(&grid, &bounds, 4).with_scale(s);
            let v = r.render(&k, &pose).unwrap();
            // the depth at the pixel of the sphere's centre, and the silhouette's area (opacity ≥ 0.5) in pixels
            let c = project(&k, &Point3::new(0.004, -0.003, 0.5)).unwrap();
            let (x, y) = (
                c[0].round() as usize - v.crop_offset[0] as usize,
                c[1].round() as usize - v.crop_offset[1] as usize,
            );
            let area = v.opacity.data.iter().filter(|&&a| a >= 0.5).count() as f64;
            assert_eq!(v.t_cam_obj, pose, "the view keeps the pose it was asked for");
            (v.depth.pixel(x, y)[0] as f64, area)
        };
        let (z1, a1) = measure(1.0);
        let (z2, a2) = measure(1.1);
        // the sphere's front at scale 1 gives its rendered radius ρ (the density's soft edge puts it a little
        // inside 60 mm); at scale 1.1 the front is at 0.5 − 1.1 ρ, to within a fraction of the march step (0.4 mm)
        let rho = 0.5 - z1;
        assert!((rho - 0.06).abs() < 0.008, "scale 1: centre depth {z1}");
        assert!(
            (z2 - (0.5 - 1.1 * rho)).abs() < 3e-4,
            "scale 1.1: centre depth {z2}, radius {rho}"
        );
        // the silhouette of a sphere of radius ρ at distance d covers π f_x f_y ρ²/(d² − ρ²) pixels
        let expect = |rho: f64| (rho * rho / (0.25 - rho * rho)) * std::f64::consts::PI * 300.0 * 320.0;
        let ratio = a2 / a1;
        let want = expect(1.1 * rho) / expect(rho);
        assert!((ratio / want - 1.0).abs() < 0.03, "area ratio {ratio} against {want}");
    }
}
