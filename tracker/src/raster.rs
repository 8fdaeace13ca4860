//! A textured-mesh reference renderer: rasterises the object's mesh at a pose into a crop around its
//! projection, giving the same [`ReferenceView`] the NeRF's baked renderer gives (RGB premultiplied by opacity,
//! z-depth, opacity). It is the "mesh template" — the ablation of the paper's NeRF template, and a way to run the
//! tracker before an object's NeRF exists.
//!
//! # Contract
//! - Pixel centres at integer coordinates (OpenCV); a pixel is covered when its centre lies inside a triangle
//!   (top-left rule not needed: ties go to both triangles, the z-test picks one).
//! - Depth is interpolated perspective-correctly (1/z is affine in screen space), as are the UVs.
//! - Colour = texture at the UV (bilinear; OBJ convention, v = 0 at the image's bottom row), no lighting: the
//!   albedo, matching the `ambient` lighting of the training views. Opacity is 1 on covered pixels, else 0.
//! - The crop is the bounding box of the projected vertices grown by `margin` pixels, clipped to the image.

use crate::align::{ReferenceRenderer, ReferenceView, RenderError};
use crate::lie::ChannelMap;
use geometry::{Intrinsics, Pose};
use nalgebra::Point3;

/// A textured triangle mesh in the object frame.
#[derive(Debug, Clone)]
pub struct MeshRenderer {
    /// Vertex positions, object frame (Y), metres.
    pub positions: Vec<Point3<f64>>,
    /// Per-vertex UVs (empty = untextured: colour 0.5 grey).
    pub uvs: Vec<[f32; 2]>,
    /// Triangles.
    pub triangles: Vec<[u32; 3]>,
    /// Texture, 3 channels in [0, 1].
    pub texture: Option<ChannelMap>,
    /// Pixels added around the projected bounding box.
    pub margin: u32,
}

impl MeshRenderer {
    fn texel(&self, uv: [f64; 2], out: &mut [f64; 3]) {
        match &self.texture {
            Some(t) => {
                let u = uv[0].rem_euclid(1.0) * t.width as f64 - 0.5;
                let v = (1.0 - uv[1].rem_euclid(1.0)) * t.height as f64 - 0.5;
                let u = u.clamp(0.0, (t.width - 1) as f64);
                let v = v.clamp(0.0, (t.height - 1) as f64);
                let mut o = [0.0; 3];
                t.sample(u, v, &mut o);
                *out = o;
            }
            None => *out = [0.5; 3],
        }
    }

    /// Subsamples the vertices on a voxel grid of side `voxel` metres (one vertex per voxel, the first met), for
    /// the alignment points of the mesh template.
    pub fn surface_points(&self, voxel: f64) -> Vec<Point3<f64>> {
        let mut seen = std::collections::HashSet::new();
        self.positions
            .iter()
            .filter(|p| {
                seen.insert((
                    (p.x / voxel).floor() as i64,
                    (p.y / voxel).floor() as i64,
                    (p.z / voxel).floor() as i64,
                ))
            })
            .copied()
            .collect()
    }
}

impl ReferenceRenderer for MeshRenderer {
    fn render(&self, k: &Intrinsics, t_cam_obj: &Pose) -> Result<ReferenceView, RenderError> {
        let pc: Vec<Point3<f64>> = self.positions.iter().map(|p| t_cam_obj * p).collect();
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for p in &pc {
            if p.z <= 1e-3 {
                return Err(RenderError("the object reaches behind the camera".into()));
            }
            let u = [k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy];
            for a in 0..2 {
                lo[a] = lo[a].min(u[a]);
                hi[a] = hi[a].max(u[a]);
            }
        }
        let m = self.margin as f64;
        let x0 = (lo[0] - m).floor().max(0.0) as i64;
        let y0 = (lo[1] - m).floor().max(0.0) as i64;
        let x1 = (hi[0] + m).ceil().min(k.width as f64 - 1.0) as i64;
        let y1 = (hi[1] + m).ceil().min(k.height as f64 - 1.0) as i64;
        if x1 < x0 || y1 < y0 {
            return Err(RenderError("the object projects outside the image".into()));
        }
        let (w, h) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
        let mut rgb = ChannelMap::zeros(w, h, 3);
        let mut depth = ChannelMap::zeros(w, h, 1);
        let mut opacity = ChannelMap::zeros(w, h, 1);
        let mut zbuf = vec![f64::INFINITY; w * h];
        let mut tri_uv: Vec<(usize, [f64; 3], usize)> = vec![(usize::MAX, [0.0; 3], 0); w * h];
        let proj: Vec<[f64; 2]> = pc
            .iter()
            .map(|p| [k.fx * p.x / p.z + k.cx - x0 as f64, k.fy * p.y / p.z + k.cy - y0 as f64])
            .collect();
        for (ti, t) in self.triangles.iter().enumerate() {
            let [a, b, c] = t.map(|i| i as usize);
            let (pa, pb, pcx) = (proj[a], proj[b], proj[c]);
            let area = (pb[0] - pa[0]) * (pcx[1] - pa[1]) - (pcx[0] - pa[0]) * (pb[1] - pa[1]);
            if area.abs() < 1e-12 {
                continue;
            }
            let bx0 = pa[0].min(pb[0]).min(pcx[0]).ceil().max(0.0) as usize;
            let by0 = pa[1].min(pb[1]).min(pcx[1]).ceil().max(0.0) as usize;
            let bx1 = (pa[0].max(pb[0]).max(pcx[0]).floor() as i64).min(w as i64 - 1);
            let by1 = (pa[1].max(pb[1]).max(pcx[1]).floor() as i64).min(h as i64 - 1);
            if bx1 < 0 || by1 < 0 {
                continue;
            }
            let (iza, izb, izc) = (1.0 / pc[a].z, 1.0 / pc[b].z, 1.0 / pc[c].z);
            for y in by0..=by1 as usize {
                for x in bx0..=bx1 as usize {
                    let (px, py) = (x as f64, y as f64);
                    let e =
                        |p: [f64; 2], q: [f64; 2]| ((q[0] - p[0]) * (py - p[1]) - (px - p[0]) * (q[1] - p[1])) / area;
                    let (wa, wb, wc) = (e(pb, pcx), e(pcx, pa), e(pa, pb));
                    if wa < 0.0 || wb < 0.0 || wc < 0.0 {
                        continue;
                    }
                    let iz = wa * iza + wb * izb + wc * izc;
                    let z = 1.0 / iz;
                    let i = y * w + x;
                    if z < zbuf[i] {
                        zbuf[i] = z;
                        // perspective-correct barycentrics, kept for the shading pass
                        tri_uv[i] = (ti, [wa * iza / iz, wb * izb / iz, wc * izc / iz], 1);
                    }
                }
            }
        }
        let mut col = [0.0; 3];
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let (ti, bary, hit) = tri_uv[i];
                if hit == 0 {
                    continue;
                }
                let t = self.triangles[ti].map(|v| v as usize);
                if self.uvs.len() == self.positions.len() {
                    let uv = [0, 1].map(|d| (0..3).map(|j| bary[j] * self.uvs[t[j]][d] as f64).sum::<f64>());
                    self.texel(uv, &mut col);
                } else {
                    col = [0.5; 3];
                }
                let px = rgb.pixel_mut(x, y);
                for c in 0..3 {
                    px[c] = col[c] as f32;
                }
                depth.pixel_mut(x, y)[0] = zbuf[i] as f32;
                opacity.pixel_mut(x, y)[0] = 1.0;
            }
        }
        Ok(ReferenceView {
            rgb,
            depth,
            opacity,
            k: *k,
            t_cam_obj: *t_cam_obj,
            crop_offset: [x0 as u32, y0 as u32],
            geometry: Default::default(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::pose_from_rt;
    use nalgebra::{Matrix3, Vector3};

    /// A 10 cm square facing the camera at 1 m, two triangles, UV-mapped onto a 2×2 texture.
    fn square() -> MeshRenderer {
        let s = 0.05;
        let tex = ChannelMap::from_vec(
            2,
            2,
            3,
            vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0],
        )
        .unwrap();
        MeshRenderer {
            positions: vec![
                Point3::new(-s, -s, 0.0),
                Point3::new(s, -s, 0.0),
                Point3::new(s, s, 0.0),
                Point3::new(-s, s, 0.0),
            ],
            uvs: vec![[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            texture: Some(tex),
            margin: 2,
        }
    }

    #[test]
    fn square_lands_where_k_puts_it_with_exact_depth_and_texture_orientation() {
        let k = Intrinsics {
            fx: 500.0,
            fy: 520.0,
            cx: 100.3,
            cy: 80.7,
            width: 200,
            height: 160,
        };
        let pose = pose_from_rt(Matrix3::identity(), Vector3::new(0.0, 0.0, 1.0));
        let v = square().render(&k, &pose).unwrap();
        // corners project to cx ± 25 px, cy ± 26 px
        let [x0, y0] = v.crop_offset;
        assert_eq!(
            (x0, y0),
            (
                (100.3f64 - 25.0 - 2.0).floor() as u32,
                (80.7f64 - 26.0 - 2.0).floor() as u32
            )
        );
        let covered: usize = v.opacity.data.iter().filter(|o| **o > 0.5).count();
        // pixel centres inside [75.3, 125.3] × [54.7, 106.7]: 50 × 52
        assert_eq!(covered, 50 * 52);
        let at = |u: usize, vv: usize| {
            (
                v.rgb.pixel(u - x0 as usize, vv - y0 as usize).to_vec(),
                v.depth.pixel(u - x0 as usize, vv - y0 as usize)[0],
            )
        };
        let (c, z) = at(100, 80);
        assert!((z - 1.0).abs() < 1e-6);
        assert!(c.iter().all(|x| (0.0..=1.0).contains(x)));
        // y points down, so vertex 0 (−s, −s) is the image's top-left corner; its uv (0, 1) is the texture's
        // top-left texel (OBJ: v = 1 is the top row), red
        let (tl, _) = at(77, 56);
        assert!(tl[0] > 0.8 && tl[1] < 0.2 && tl[2] < 0.2, "{tl:?}");
        let (br, _) = at(123, 105);
        assert!(br.iter().all(|x| *x > 0.8), "bottom-right is the white texel: {br:?}");
        assert_eq!(v.opacity.pixel(0, 0)[0], 0.0);
    }

    #[test]
    fn tilted_plane_depth_is_perspective_correct() {
        let k = Intrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: 100.0,
            cy: 80.0,
            width: 200,
            height: 160,
        };
        let a = 0.5f64; // rotate about y
        let r = Matrix3::new(a.cos(), 0.0, a.sin(), 0.0, 1.0, 0.0, -a.sin(), 0.0, a.cos());
        let pose = pose_from_rt(r, Vector3::new(0.0, 0.0, 1.0));
        let v = square().render(&k, &pose).unwrap();
        // the plane through (0,0,1) with normal r·z: n·(X − c) = 0; the ray of pixel (u, v) hits it at z below
        let n = r * Vector3::z();
        for (u, vv) in [(95usize, 80usize), (110, 70), (90, 90)] {
            let d = Vector3::new((u as f64 - 100.0) / 500.0, (vv as f64 - 80.0) / 500.0, 1.0);
            let z = n.dot(&Vector3::new(0.0, 0.0, 1.0)) / n.dot(&d);
            let got = v
                .depth
                .pixel(u - v.crop_offset[0] as usize, vv - v.crop_offset[1] as usize)[0] as f64;
            assert!((got - z).abs() < 1e-5, "pixel ({u},{vv}): {got} vs {z}");
        }
    }
}
