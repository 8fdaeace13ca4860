//! The object's 3D points for alignment: well-textured training pixels lifted to the NeRF's surface.
//!
//! ## Contract
//! For each training view, the baked grid renders the mask box; a pixel is a candidate when its opacity is at
//! least `min_opacity` and the training image's luma gradient (central differences, `[0,1]` units per pixel)
//! is at least `min_gradient`. It is lifted to `p_obj = T_cam_obj⁻¹ · backproject(u, v, Z)`: `Z` is the training
//! view's own depth when the view has one (`lift_with_view_depth`; the pixel is dropped when that depth is missing
//! or more than `max_view_depth_gap_m` from the NeRF's), else the NeRF's rendered z-depth. The NeRF's mean
//! termination depth lies behind the surface (measured on 004_sugar_box: points lifted with it sat 0.3 mm inside
//! the mesh, median, 1.0 mm at p10, and RGB-D tracking inherited that as a 0.5 mm, 0.2° bias); the views' depth is
//! the renderer's exact surface. A point is kept only when the grid's opacity over one step at the NeRF-lifted
//! depth, `1 − exp(−σ(p)δ)`, reaches `min_surface_alpha` (the density confirms a surface). Candidates are de-duplicated on a voxel grid of edge
//! `voxel_m` (the best-textured per voxel, ties to the first), then `n_points` are chosen by farthest-point
//! sampling (seeded with the best-textured point), so that they spread over the surface; when too few textured
//! voxels exist the rest are filled from untextured surface voxels, again by farthest-point sampling. Normals are
//! `−∇s / ‖∇s‖` of the grid's raw density by central differences (outward). Deterministic.

use super::bake::BakedGrid;
use super::data::TrainView;
use super::rays::RayCaster;
use super::render::{march, Radiance};
use nalgebra::Point3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// How to pick the points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PointsConfig {
    /// Number of points to keep.
    pub n_points: usize,
    /// Smallest rendered opacity of a candidate pixel.
    pub min_opacity: f32,
    /// Smallest luma gradient magnitude of a "well-textured" pixel.
    pub min_gradient: f32,
    /// Smallest one-step opacity of the density at the lifted point.
    pub min_surface_alpha: f32,
    /// Largest standard deviation of the ray's termination depth `√(Σw z²/A − Z²)`, metres (rejects pixels
    /// that straddle an edge or see a soft, unconverged surface).
    pub max_depth_std_m: f64,
    /// De-duplication voxel edge, metres.
    pub voxel_m: f64,
    /// Lift with the training view's depth where the view has one (else the NeRF's rendered depth).
    #[serde(default = "lift_with_view_depth_default")]
    pub lift_with_view_depth: bool,
    /// Largest disagreement between a view's depth and the NeRF's rendered depth of a lifted pixel, metres.
    #[serde(default = "max_view_depth_gap_default")]
    pub max_view_depth_gap_m: f64,
}

/// Manifests written before the field lifted with the NeRF's depth.
fn lift_with_view_depth_default() -> bool {
    false
}

fn max_view_depth_gap_default() -> f64 {
    0.003
}

impl Default for PointsConfig {
    fn default() -> Self {
        PointsConfig {
            n_points: 8000,
            min_opacity: 0.99,
            min_gradient: 0.04,
            min_surface_alpha: 0.05,
            max_depth_std_m: 0.001,
            voxel_m: 0.002,
            lift_with_view_depth: true,
            max_view_depth_gap_m: max_view_depth_gap_default(),
        }
    }
}

/// Surface points with outward normals, object frame, metres.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectPoints {
    /// Points, metres.
    pub points: Vec<[f64; 3]>,
    /// Unit outward normals (zero where the density gradient vanished).
    pub normals: Vec<[f64; 3]>,
    /// Texture score (luma gradient) of each point.
    pub scores: Vec<f32>,
}

impl ObjectPoints {
    /// The points as `nalgebra` points (object frame, metres).
    pub fn points_f64(&self) -> Vec<nalgebra::Point3<f64>> {
        self.points
            .iter()
            .map(|p| nalgebra::Point3::new(p[0], p[1], p[2]))
            .collect()
    }

    /// The largest distance between two points, metres (0 for fewer than two).
    pub fn diameter(&self) -> f64 {
        let p = &self.points;
        (0..p.len())
            .into_par_iter()
            .map(|i| {
                p[i + 1..]
                    .iter()
                    .map(|q| ((p[i][0] - q[0]).powi(2) + (p[i][1] - q[1]).powi(2) + (p[i][2] - q[2]).powi(2)).sqrt())
                    .fold(0.0, f64::max)
            })
            .reduce(|| 0.0, f64::max)
    }
}

/// Lifts, filters, de-duplicates and spreads the points (see the module contract).
pub fn select_points(grid: &BakedGrid, views: &[TrainView], cfg: &PointsConfig) -> ObjectPoints {
    let step = grid.march.step;
    let per_view: Vec<Vec<([f64; 3], f32)>> = views
        .par_iter()
        .map(|v| {
            let Some(crop) = v.mask_rect(2) else { return Vec::new() };
            let caster = RayCaster::new(&v.k, &v.t_cam_obj, &grid.cube);
            let (w, h) = (v.width(), v.height());
            let luma = |x: usize, y: usize| {
                let p = 3 * (y * w + x);
                (v.rgb[p] as f32 + v.rgb[p + 1] as f32 + v.rgb[p + 2] as f32) / (3.0 * 255.0)
            };
            let inv = v.t_cam_obj.inverse();
            let mut out = Vec::new();
            for i in 0..crop.area() {
                let (x, y) = (
                    crop.x as usize + i % crop.width as usize,
                    crop.y as usize + i / crop.width as usize,
                );
                if v.mask[y * w + x] == 0 || x == 0 || y == 0 || x + 1 >= w || y + 1 >= h {
                    continue;
                }
                let (a, z, z_std) = termination(grid, &caster, x, y);
                if a < cfg.min_opacity || z <= 0.0 || z_std > cfg.max_depth_std_m {
                    continue;
                }
                let gx = 0.5 * (luma(x + 1, y) - luma(x - 1, y));
                let gy = 0.5 * (luma(x, y + 1) - luma(x, y - 1));
                let score = (gx * gx + gy * gy).sqrt();
                let p: Point3<f64> = inv * v.k.backproject(x as f64, y as f64, z);
                let xu = grid.cube.to_unit([p.x, p.y, p.z]).map(|c| c as f32);
                let (sigma, _) = grid.query(&xu, &mut ());
                if 1.0 - (-sigma * step).exp() < cfg.min_surface_alpha {
                    continue;
                }
                let p = match (&v.depth, cfg.lift_with_view_depth) {
                    (Some(d), true) => {
                        let zv = d[y * w + x] as f64;
                        if !(zv > 0.0 && (zv - z).abs() <= cfg.max_view_depth_gap_m) {
                            continue;
                        }
                        inv * v.k.backproject(x as f64, y as f64, zv)
                    }
                    _ => p,
                };
                out.push(([p.x, p.y, p.z], score));
            }
            out
        })
        .collect();
    // Voxel de-duplication (best score per voxel, ties to the first in view/pixel order).
    let mut best: HashMap<[i64; 3], usize> = HashMap::new();
    let all: Vec<([f64; 3], f32)> = per_view.into_iter().flatten().collect();
    for (i, (p, s)) in all.iter().enumerate() {
        let key = p.map(|c| (c / cfg.voxel_m).floor() as i64);
        match best.get(&key) {
            Some(&j) if all[j].1 >= *s => {}
            _ => {
                best.insert(key, i);
            }
        }
    }
    let mut kept: Vec<usize> = best.into_values().collect();
    kept.sort_unstable();
    let (textured, plain): (Vec<usize>, Vec<usize>) = kept.into_iter().partition(|&i| all[i].1 >= cfg.min_gradient);
    let mut chosen = farthest_points(&all, &textured, cfg.n_points, &[]);
    if chosen.len() < cfg.n_points {
        let extra = farthest_points(&all, &plain, cfg.n_points - chosen.len(), &chosen);
        chosen.extend(extra);
    }
    let mut out = ObjectPoints::default();
    for i in chosen {
        let p = all[i].0;
        out.points.push(p);
        out.normals.push(normal(grid, p));
        out.scores.push(all[i].1);
    }
    out
}

/// Opacity, mean termination z-depth (metres) and its standard deviation along the ray of pixel `(x, y)`.
fn termination(grid: &BakedGrid, caster: &RayCaster, x: usize, y: usize) -> (f32, f64, f64) {
    let ray = caster.ray(x as f64, y as f64);
    let p = &grid.march;
    let (mut t, mut wz, mut wzz) = (1.0f64, 0.0f64, 0.0f64);
    march(
        &ray,
        grid.res,
        |c| grid.empty_radius(c),
        p,
        0.5,
        |z, xu| {
            let (sigma, _) = grid.query(&xu, &mut ());
            let alpha = 1.0 - (-(sigma as f64) * p.step as f64).exp();
            let w = t * alpha;
            wz += w * z as f64;
            wzz += w * (z as f64) * (z as f64);
            t *= 1.0 - alpha;
            t >= p.t_stop as f64
        },
    );
    let a = 1.0 - t;
    if a < 1e-6 {
        return (0.0, 0.0, f64::INFINITY);
    }
    let z = wz / a;
    (a as f32, z, (wzz / a - z * z).max(0.0).sqrt())
}

/// Farthest-point sampling of `n` of `cand` (indices into `all`), starting from the best score, given already
/// chosen points `fixed`.
fn farthest_points(all: &[([f64; 3], f32)], cand: &[usize], n: usize, fixed: &[usize]) -> Vec<usize> {
    if cand.is_empty() || n == 0 {
        return Vec::new();
    }
    if cand.len() <= n {
        return cand.to_vec();
    }
    let d2 = |a: [f64; 3], b: [f64; 3]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2);
    let mut dist: Vec<f64> = vec![f64::INFINITY; cand.len()];
    for &f in fixed {
        for (k, &c) in cand.iter().enumerate() {
            dist[k] = dist[k].min(d2(all[c].0, all[f].0));
        }
    }
    let mut next = if fixed.is_empty() {
        (0..cand.len()).fold(0, |b, k| if all[cand[k]].1 > all[cand[b]].1 { k } else { b })
    } else {
        (0..cand.len()).fold(0, |b, k| if dist[k] > dist[b] { k } else { b })
    };
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let c = cand[next];
        out.push(c);
        let pc = all[c].0;
        dist.par_iter_mut()
            .enumerate()
            .for_each(|(k, d)| *d = d.min(d2(all[cand[k]].0, pc)));
        next = (0..cand.len()).fold(0, |b, k| if dist[k] > dist[b] { k } else { b });
    }
    out
}

/// Outward unit normal `−∇s/‖∇s‖` of the grid's raw density at `p` (metres), zero where undefined.
fn normal(grid: &BakedGrid, p: [f64; 3]) -> [f64; 3] {
    let xu = grid.cube.to_unit(p);
    let h = 1.0 / (grid.res * grid.brick) as f64;
    let s_at = |x: [f64; 3]| grid.lookup(&x.map(|c| c as f32)).map(|v| v.0 as f64).unwrap_or(-10.0);
    let mut g = [0.0; 3];
    for d in 0..3 {
        let (mut a, mut b) = (xu, xu);
        a[d] += h;
        b[d] -= h;
        g[d] = -(s_at(a) - s_at(b)) / (2.0 * h);
    }
    let n = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    if n > 1e-9 && n.is_finite() {
        g.map(|c| c / n)
    } else {
        [0.0; 3]
    }
}
