//! Overlay pictures: the object model's silhouette contour drawn on a frame at given poses (the ground truth
//! and an estimate), the quickest visual check that a pose — and the frame conventions behind it — is right.
//!
//! The silhouette is the mesh rasterised with pixel centres at integer coordinates (OpenCV convention, the same
//! as `datasets` and `tracker`); its contour is every covered pixel with an uncovered 4-neighbour, drawn
//! `thickness` pixels wide.

use geometry::{Intrinsics, Pose};
use image::{Rgb, RgbImage};
use nalgebra::Point3;

/// Pixels of the mesh's silhouette at `pose` (object frame → camera), row-major `width × height`. Triangles
/// with a vertex behind the near plane (1 cm) are skipped.
pub fn silhouette(positions: &[Point3<f32>], triangles: &[[u32; 3]], pose: &Pose, k: &Intrinsics) -> Vec<bool> {
    let (w, h) = (k.width as usize, k.height as usize);
    let mut mask = vec![false; w * h];
    let proj: Vec<Option<(f64, f64)>> = positions
        .iter()
        .map(|p| {
            let c = pose * Point3::new(p.x as f64, p.y as f64, p.z as f64);
            (c.z > 0.01).then(|| (k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy))
        })
        .collect();
    for t in triangles {
        let (Some(a), Some(b), Some(c)) = (proj[t[0] as usize], proj[t[1] as usize], proj[t[2] as usize]) else {
            continue;
        };
        let area = (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0);
        if area.abs() < 1e-12 {
            continue;
        }
        let x0 = a.0.min(b.0).min(c.0).ceil().max(0.0) as i64;
        let x1 = a.0.max(b.0).max(c.0).floor().min(w as f64 - 1.0) as i64;
        let y0 = a.1.min(b.1).min(c.1).ceil().max(0.0) as i64;
        let y1 = a.1.max(b.1).max(c.1).floor().min(h as f64 - 1.0) as i64;
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (px, py) = (x as f64, y as f64);
                let e0 = ((b.0 - a.0) * (py - a.1) - (b.1 - a.1) * (px - a.0)) / area;
                let e1 = ((c.0 - b.0) * (py - b.1) - (c.1 - b.1) * (px - b.0)) / area;
                let e2 = ((a.0 - c.0) * (py - c.1) - (a.1 - c.1) * (px - c.0)) / area;
                if e0 >= 0.0 && e1 >= 0.0 && e2 >= 0.0 {
                    mask[y as usize * w + x as usize] = true;
                }
            }
        }
    }
    mask
}

/// The contour of `mask`: covered pixels with an uncovered (or out-of-image) 4-neighbour.
pub fn contour(mask: &[bool], width: usize, height: usize) -> Vec<bool> {
    let at = |x: i64, y: i64| {
        x >= 0 && y >= 0 && (x as usize) < width && (y as usize) < height && mask[y as usize * width + x as usize]
    };
    let mut out = vec![false; mask.len()];
    for y in 0..height as i64 {
        for x in 0..width as i64 {
            if at(x, y) && !(at(x - 1, y) && at(x + 1, y) && at(x, y - 1) && at(x, y + 1)) {
                out[y as usize * width + x as usize] = true;
            }
        }
    }
    out
}

/// Draws `edge` pixels onto `img` in `color`, each as a square of side `thickness`.
pub fn draw_edge(img: &mut RgbImage, edge: &[bool], color: [u8; 3], thickness: u32) {
    let (w, h) = img.dimensions();
    let r = thickness.max(1) as i64 / 2;
    for (i, _) in edge.iter().enumerate().filter(|(_, &e)| e) {
        let (x, y) = ((i as u32 % w) as i64, (i as u32 / w) as i64);
        for dy in -r..=r {
            for dx in -r..=r {
                let (xx, yy) = (x + dx, y + dy);
                if xx >= 0 && yy >= 0 && xx < w as i64 && yy < h as i64 {
                    img.put_pixel(xx as u32, yy as u32, Rgb(color));
                }
            }
        }
    }
}

/// Colour of the ground-truth contour (green).
pub const GT_COLOR: [u8; 3] = [40, 230, 40];
/// Colour of the estimated contour (magenta).
pub const EST_COLOR: [u8; 3] = [255, 40, 220];

/// One model to outline: its vertices (object frame), triangles, pose (object → camera) and contour colour.
pub type OverlayItem<'a> = (&'a [Point3<f32>], &'a [[u32; 3]], Pose, [u8; 3]);

/// The frame with each (mesh, pose, colour) silhouette contour drawn on it, 2 px wide.
pub fn overlay(frame: &RgbImage, k: &Intrinsics, items: &[OverlayItem<'_>]) -> RgbImage {
    let mut img = frame.clone();
    for (pos, tris, pose, color) in items {
        let m = silhouette(pos, tris, pose, k);
        let e = contour(&m, k.width as usize, k.height as usize);
        draw_edge(&mut img, &e, *color, 2);
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    fn square() -> (Vec<Point3<f32>>, Vec<[u32; 3]>) {
        // A 10 cm square in the object's z = 0 plane.
        let p = vec![
            Point3::new(-0.05, -0.05, 0.0),
            Point3::new(0.05, -0.05, 0.0),
            Point3::new(0.05, 0.05, 0.0),
            Point3::new(-0.05, 0.05, 0.0),
        ];
        (p, vec![[0, 1, 2], [0, 2, 3]])
    }

    fn cam() -> Intrinsics {
        Intrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: 50.0,
            cy: 40.0,
            width: 100,
            height: 80,
        }
    }

    #[test]
    fn silhouette_covers_the_projected_square_only() {
        let (p, t) = square();
        let pose = geometry::pose_from_rt(Matrix3::identity(), Vector3::new(0.0, 0.0, 1.0));
        let m = silhouette(&p, &t, &pose, &cam());
        // ±0.05 m at 1 m with f = 500 → ±25 px around (50, 40): columns 25..=75, rows 15..=65.
        let n = m.iter().filter(|&&b| b).count();
        assert_eq!(n, 51 * 51);
        assert!(m[40 * 100 + 50] && m[15 * 100 + 25] && m[65 * 100 + 75]);
        assert!(!m[14 * 100 + 50] && !m[40 * 100 + 76]);
        let e = contour(&m, 100, 80);
        assert_eq!(e.iter().filter(|&&b| b).count(), 4 * 50);
        assert!(e[15 * 100 + 50] && !e[40 * 100 + 50]);
    }

    #[test]
    fn overlay_moves_with_the_pose() {
        let (p, t) = square();
        let frame = RgbImage::new(100, 80);
        let at = |x: f64| geometry::pose_from_rt(Matrix3::identity(), Vector3::new(x, 0.0, 1.0));
        let img = overlay(
            &frame,
            &cam(),
            &[(&p, &t, at(0.0), GT_COLOR), (&p, &t, at(0.02), EST_COLOR)],
        );
        // The estimate is 2 cm (10 px) to the right: its left edge is at column 35, the GT's at 25.
        assert_eq!(img.get_pixel(25, 40).0, GT_COLOR);
        assert_eq!(img.get_pixel(35, 40).0, EST_COLOR);
        assert_eq!(img.get_pixel(50, 40).0, [0, 0, 0]);
    }
}
