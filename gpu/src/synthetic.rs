//! A baked grid of the procedurally textured box of `tracker::nerf::synthetic`, built analytically (no training):
//! the asset the GPU path's equality tests and benchmark render when no trained NeRF is at hand.
//!
//! Density: raw `s = ln(1/δ) − 3·d/h` (clamped to the code's range), `d` the box's signed distance, `h` a fine
//! cell, `δ` the march step, so that one step at the surface has opacity ≈ 0.63 and the surface is about one cell
//! thick, as a trained NeRF's. Colour: the box texture at the nearest point of the box surface. Bricks whose
//! largest one-step opacity is below 10⁻³ are dropped, as baking drops them, and so are cells deep inside the box.

use nalgebra::Point3;
use tracker::nerf::bake::quantize_s;
use tracker::nerf::field::UnitCube;
use tracker::nerf::{synthetic, BakedGrid, MarchParams};

/// Signed distance (metres) from `p` to the box of half extents `half`.
fn box_sdf(p: [f64; 3], half: [f64; 3]) -> f64 {
    let q = [0, 1, 2].map(|a| p[a].abs() - half[a]);
    let outside = q.iter().map(|v| v.max(0.0).powi(2)).sum::<f64>().sqrt();
    outside + q[0].max(q[1]).max(q[2]).min(0.0)
}

/// The box texture at the point of the box surface nearest `p`.
fn surface_colour(p: [f64; 3], half: [f64; 3]) -> [u8; 3] {
    let axis = (0..3)
        .max_by(|&a, &b| (p[a].abs() - half[a]).total_cmp(&(p[b].abs() - half[b])))
        .unwrap_or(0);
    let sign = if p[axis] >= 0.0 { 1.0 } else { -1.0 };
    let mut q = [0, 1, 2].map(|a| p[a].clamp(-half[a], half[a]));
    q[axis] = sign * half[axis];
    synthetic::texture(q, axis, sign).map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8)
}

/// The box as a grid of `res³` coarse cells with bricks of side `brick`.
pub fn box_grid(res: usize, brick: usize) -> BakedGrid {
    let half = synthetic::HALF;
    let cube = UnitCube::from_aabb(half.map(|h| -h), half, 0.1);
    let fine = (res * brick) as f64;
    let cell = cube.side / fine;
    let march = MarchParams {
        step: (1.0 / (2.0 * fine)) as f32,
        ..MarchParams::default()
    };
    let s_surface = (1.0 / march.step as f64).ln();
    let s1 = brick + 1;
    let mut g = BakedGrid {
        cube,
        res,
        brick,
        march,
        index: vec![-1; res * res * res],
        vertices: Vec::new(),
        accel: Default::default(),
    };
    // a cell whose centre is farther than this from the surface has no vertex the surface reaches (outside), or
    // lies where every ray has stopped (inside, 8 fine cells deep at least): no brick, as baking's `shell` drops them
    let half_diag = 0.5 * 3f64.sqrt() * brick as f64 * cell;
    let mut n = 0;
    for c in 0..res * res * res {
        let ijk = [c % res, (c / res) % res, c / (res * res)];
        let centre = cube.to_obj([0, 1, 2].map(|d| (ijk[d] as f64 + 0.5) / res as f64));
        let d = box_sdf(centre, half);
        if d > half_diag + 4.0 * cell || d < -(half_diag + 8.0 * cell) {
            continue;
        }
        let mut verts = Vec::with_capacity(s1 * s1 * s1);
        let mut max_alpha = 0.0f64;
        for cc in 0..s1 {
            for bb in 0..s1 {
                for aa in 0..s1 {
                    let v = [aa, bb, cc];
                    let x = [0, 1, 2].map(|d| (ijk[d] * brick + v[d]) as f64 / fine);
                    let p = cube.to_obj(x);
                    let s = s_surface - 3.0 * box_sdf(p, half) / cell;
                    let q = quantize_s(s as f32);
                    let sq = tracker::nerf::bake::dequantize_s(q as f32) as f64;
                    max_alpha = max_alpha.max(1.0 - (-(sq.exp()) * march.step as f64).exp());
                    let [r, gg, b] = surface_colour(p, half);
                    verts.push([q, r, gg, b]);
                }
            }
        }
        if max_alpha >= 1e-3 {
            g.index[c] = n;
            n += 1;
            g.vertices.extend_from_slice(&verts);
        }
    }
    g.refresh_accel();
    g
}

/// Alignment points on the box surface: a lattice of `step` metres on each face.
pub fn box_points(step: f64) -> Vec<Point3<f64>> {
    let hf = synthetic::HALF;
    let mut pts = Vec::new();
    for axis in 0..3 {
        let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
        for sign in [-1.0, 1.0] {
            let na = (2.0 * hf[a] / step).round() as i32;
            let nb = (2.0 * hf[b] / step).round() as i32;
            for i in 0..=na {
                for j in 0..=nb {
                    let mut p = [0.0; 3];
                    p[axis] = sign * hf[axis];
                    p[a] = -hf[a] + i as f64 * (2.0 * hf[a] / na as f64);
                    p[b] = -hf[b] + j as f64 * (2.0 * hf[b] / nb as f64);
                    pts.push(Point3::new(p[0], p[1], p[2]));
                }
            }
        }
    }
    pts
}
