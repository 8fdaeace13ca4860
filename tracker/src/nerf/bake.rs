//! The baked grid: the trained field sampled once onto a sparse grid of bricks, for fast reference renders.
//!
//! ## Contract
//! The unit cube is split into `res³` coarse cells (the training occupancy grid's cells); an occupied cell (grown
//! by `dilate` cells) holds a brick of `B³` fine cells, stored as the `(B+1)³` values at its fine-grid vertices
//! `x = (B·(i,j,k) + (a,b,c)) / (B·res)`, `a,b,c ∈ 0..=B` (bricks share no storage, so a lookup never leaves its
//! brick). Each vertex is 4 bytes `[q, r, g, b]`: the field's raw density `s` coded as
//! `q = round(255 (clamp(s, S_LO, S_MAX) − S_LO)/(S_MAX − S_LO))` (steps of 0.086 in `s`, i.e. ±4.4 % in `σ`;
//! `s ≤ S_LO` has a one-step opacity below 4·10⁻⁶ at the default step) and the colour `round(255·c)`, so that
//! one memory access serves density and colour. A lookup at `x` interpolates `q` and `c` trilinearly in the brick
//! holding `x`, then `s = S_LO + q (S_MAX − S_LO)/255`, `σ = exp(s)`. A brick whose largest vertex opacity
//! `1 − exp(−σ δ)` is below `alpha_threshold` is dropped (treated as empty space), and so is a cell deeper than
//! `shell` cells inside the occupied region (no ray that stops at `T < t_stop` reaches it). Rendering marches as
//! in training ([`super::render`]), accelerated by [`super::baked_march`], with the training step divided by
//! `step_divisor`: on the sample lattice a ray stops on average half a step behind the front of the surface, and the
//! colour it returns comes from there, which on a curved surface draws the texture slightly inward (the object
//! looks smaller, and RGB tracking moves it toward the camera; measured in `results/basin_notes.md`).

use super::baked_march::{self, Accel};
use super::field::{density, sigmoid, UnitCube, S_MAX};

/// Lowest raw density the 8-bit code represents (`q = 0`).
pub const S_LO: f32 = -7.0;

/// The 8-bit code of raw density `s` (see the module contract).
#[inline]
pub fn quantize_s(s: f32) -> u8 {
    ((s.clamp(S_LO, S_MAX) - S_LO) * (255.0 / (S_MAX - S_LO))).round() as u8
}

/// Raw density of a (possibly interpolated) code `q ∈ [0, 255]`.
#[inline]
pub fn dequantize_s(q: f32) -> f32 {
    S_LO + q * ((S_MAX - S_LO) / 255.0)
}

use super::rays::Ray;
use super::render::{render, MarchParams, Radiance, Rect, Render};
use super::train::NerfModel;
use geometry::{Intrinsics, Pose};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// How to bake.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BakeConfig {
    /// Fine cells per brick side `B`.
    pub brick: usize,
    /// Occupied coarse cells are grown by this many cells before baking (0: bake exactly the cells the hash grid
    /// renders; outside them the field was never trained and may hold stray density).
    pub dilate: usize,
    /// Bricks whose largest vertex opacity is below this are dropped.
    pub alpha_threshold: f32,
    /// Only cells within this many cells (Chebyshev distance) of an unoccupied cell are baked; deeper cells
    /// are inside the object, where every ray has terminated (0 = keep all).
    pub shell: usize,
    /// The baked grid is rendered with the NeRF's training step divided by this (1 = the training step, which
    /// older assets record). Default 2 (measured: the five YCB NeRFs' RGB error
    /// along the viewing ray on the twin check, e.g. the mustard's held-out views −0.28 % → −0.20 % of the
    /// distance; `results/basin_notes.md`, "Rendering the baked grid at half the training step").
    #[serde(default = "legacy_step_divisor")]
    pub step_divisor: u32,
}

/// Manifests written before [`BakeConfig::step_divisor`] baked at the training step.
fn legacy_step_divisor() -> u32 {
    1
}

impl Default for BakeConfig {
    fn default() -> Self {
        BakeConfig {
            brick: 8,
            dilate: 0,
            alpha_threshold: 1e-3,
            shell: 2,
            step_divisor: 2,
        }
    }
}

/// A sparse grid of density and colour bricks.
#[derive(Debug, Clone, PartialEq)]
pub struct BakedGrid {
    /// The object cube.
    pub cube: UnitCube,
    /// Coarse cells per side.
    pub res: usize,
    /// Fine cells per brick side.
    pub brick: usize,
    /// Marching used to render.
    pub march: MarchParams,
    /// Coarse cell → brick number, −1 for empty.
    pub index: Vec<i32>,
    /// Every brick vertex as `[q, r, g, b]` (coded raw density, colour), `(B+1)³` per brick in the order
    /// `a + (B+1)(b + (B+1)c)`, brick after brick.
    pub vertices: Vec<[u8; 4]>,
    /// Empty-space skipping and ray clipping data derived from the bricks by [`Accel::of`] (not stored on
    /// disk; call [`BakedGrid::refresh_accel`] after changing the bricks).
    pub accel: Accel,
}

/// Largest empty-space radius kept in [`BakedGrid::skip`].
pub const SKIP_CAP: u8 = 16;

/// Chebyshev distance (in cells, capped at `cap`) from each cell of a `res³` grid to the nearest cell with
/// `index ≥ 0`; 0 for those cells. Computed by repeated separable dilation with a 3×3×3 cube.
pub fn skip_radii(index: &[i32], res: usize, cap: u8) -> Vec<u8> {
    let n = res * res * res;
    let mut set: Vec<bool> = index.iter().map(|i| *i >= 0).collect();
    let mut out: Vec<u8> = set.iter().map(|s| if *s { 0 } else { cap }).collect();
    let stride = [1, res, res * res];
    for k in 1..cap {
        for &st in stride.iter() {
            let prev = set.clone();
            for c in 0..n {
                if prev[c] {
                    continue;
                }
                let coord = (c / st) % res;
                if (coord > 0 && prev[c - st]) || (coord + 1 < res && prev[c + st]) {
                    set[c] = true;
                }
            }
        }
        for c in 0..n {
            if set[c] && out[c] == cap {
                out[c] = k;
            }
        }
    }
    out
}

impl BakedGrid {
    /// Bakes `model`.
    pub fn bake(model: &NerfModel, cfg: &BakeConfig) -> Self {
        let res = model.occ.res;
        let b = cfg.brick.max(1);
        let nv = (b + 1).pow(3);
        let mut candidates = model.occ.dilated(cfg.dilate);
        if cfg.shell > 0 {
            let near = model.occ.near_empty(cfg.shell);
            for (c, n) in candidates.iter_mut().zip(near) {
                *c &= n;
            }
        }
        let fine = (b * res) as f32;
        let mut march = model.march;
        march.step /= cfg.step_divisor.max(1) as f32;
        let step = march.step;
        let bricks: Vec<Option<Vec<[u8; 4]>>> = (0..candidates.len())
            .into_par_iter()
            .map_init(
                || model.field.scratch(),
                |s, c| {
                    if !candidates[c] {
                        return None;
                    }
                    let ijk = [c % res, (c / res) % res, c / (res * res)];
                    let mut verts = Vec::with_capacity(nv);
                    let mut max_alpha = 0.0f32;
                    for cc in 0..=b {
                        for bb in 0..=b {
                            for aa in 0..=b {
                                let v = [aa, bb, cc];
                                let x = [0, 1, 2].map(|d| (ijk[d] * b + v[d]) as f32 / fine);
                                let raw = model.field.raw(&x, s);
                                max_alpha = max_alpha.max(1.0 - (-density(raw[0]) * step).exp());
                                let c = |r: f32| (sigmoid(r) * 255.0).round() as u8;
                                verts.push([quantize_s(raw[0]), c(raw[1]), c(raw[2]), c(raw[3])]);
                            }
                        }
                    }
                    (max_alpha >= cfg.alpha_threshold).then_some(verts)
                },
            )
            .collect();
        let mut grid = BakedGrid {
            cube: model.cube,
            res,
            brick: b,
            march,
            index: vec![-1; candidates.len()],
            vertices: Vec::new(),
            accel: Accel::default(),
        };
        let mut n = 0i32;
        for (c, br) in bricks.into_iter().enumerate() {
            if let Some(v) = br {
                grid.index[c] = n;
                n += 1;
                grid.vertices.extend_from_slice(&v);
            }
        }
        grid.refresh_accel();
        grid
    }

    /// Whether the fast marcher ([`baked_march`]) may render with `p`: its sub-block bounds hold for the grid's
    /// own step only.
    fn accel_applies(&self, p: &MarchParams) -> bool {
        p.step == self.march.step && self.brick.is_power_of_two() && self.accel.skip.len() == self.index.len()
    }

    /// Recomputes [`BakedGrid::accel`] from the bricks.
    pub fn refresh_accel(&mut self) {
        self.accel = Accel::of(self);
    }

    /// Number of stored bricks.
    pub fn n_bricks(&self) -> usize {
        self.vertices.len() / (self.brick + 1).pow(3)
    }

    /// True when the arrays have consistent sizes (used when loading).
    pub fn is_consistent(&self) -> bool {
        let nv = (self.brick + 1).pow(3);
        let nb = self.n_bricks();
        self.brick > 0
            && self.index.len() == self.res.pow(3)
            && self.vertices.len() == nb * nv
            && self.index.iter().all(|i| *i >= -1 && (*i as i64) < nb as i64)
    }

    /// Renders RGB, z-depth and opacity of the `crop` of camera `k` at `t_cam_obj` (see [`Render`]).
    pub fn render(&self, k: &Intrinsics, t_cam_obj: &Pose, crop: Rect) -> Render {
        render(self, k, t_cam_obj, crop, &self.march)
    }

    /// A grid from brick vertices stored as separate arrays (asset format 1): raw density `s` (f32) and colour
    /// (3 bytes) per vertex; `None` when their lengths disagree.
    pub fn from_float_vertices(head: BakedGrid, raw_density: &[f32], rgb: &[u8]) -> Option<BakedGrid> {
        if rgb.len() != 3 * raw_density.len() {
            return None;
        }
        let vertices = raw_density
            .iter()
            .zip(rgb.chunks_exact(3))
            .map(|(s, c)| [quantize_s(*s), c[0], c[1], c[2]])
            .collect();
        Some(BakedGrid { vertices, ..head })
    }

    /// Raw density and colour at `x_unit` (`None` in empty space).
    #[inline]
    pub fn lookup(&self, x: &[f32; 3]) -> Option<(f32, [f32; 3])> {
        let b = self.brick;
        let res = self.res;
        let fine = (b * res) as f32;
        let mut cell = [0usize; 3];
        let mut i0 = [0usize; 3];
        let mut fr = [0.0f32; 3];
        for d in 0..3 {
            let f = x[d].clamp(0.0, 1.0) * fine;
            let c = ((f / b as f32) as usize).min(res - 1);
            let local = f - (c * b) as f32;
            let i = (local as usize).min(b - 1);
            cell[d] = c;
            i0[d] = i;
            fr[d] = (local - i as f32).clamp(0.0, 1.0);
        }
        let id = self.index[cell[0] + res * (cell[1] + res * cell[2])];
        if id < 0 {
            return None;
        }
        let s1 = b + 1;
        let base = id as usize * s1 * s1 * s1;
        let mut s = 0.0f32;
        let mut c = [0.0f32; 3];
        for corner in 0..8 {
            let (a, bb, cc) = (corner & 1, (corner >> 1) & 1, (corner >> 2) & 1);
            let w = (if a == 1 { fr[0] } else { 1.0 - fr[0] })
                * (if bb == 1 { fr[1] } else { 1.0 - fr[1] })
                * (if cc == 1 { fr[2] } else { 1.0 - fr[2] });
            let v = base + (i0[0] + a) + s1 * ((i0[1] + bb) + s1 * (i0[2] + cc));
            let q = self.vertices[v];
            s += w * q[0] as f32;
            for d in 0..3 {
                c[d] += w * q[1 + d] as f32;
            }
        }
        Some((dequantize_s(s), c.map(|v| v / 255.0)))
    }
}

impl Radiance for BakedGrid {
    type Scratch = ();
    fn cube(&self) -> &UnitCube {
        &self.cube
    }
    fn make_scratch(&self) {}
    fn occ_res(&self) -> usize {
        self.res
    }
    fn occupied(&self, c: usize) -> bool {
        self.accel.skip[c] == 0
    }
    fn empty_radius(&self, c: usize) -> u32 {
        self.accel.skip[c] as u32
    }
    fn query(&self, x: &[f32; 3], _s: &mut ()) -> (f32, [f32; 3]) {
        match self.lookup(x) {
            Some((s, c)) => (density(s), c),
            None => (0.0, [0.0; 3]),
        }
    }
    fn composite_ray(&self, ray: &Ray, p: &MarchParams, s: &mut ()) -> ([f32; 3], f32, f32) {
        if self.accel_applies(p) {
            baked_march::composite(self, ray, p)
        } else {
            super::render::composite(self, ray, p, s)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn configs_written_before_the_step_divisor_read_as_the_training_step() {
        let old = r#"{"brick": 8, "dilate": 0, "alpha_threshold": 0.001, "shell": 2}"#;
        let c: BakeConfig = serde_json::from_str(old).unwrap();
        assert_eq!(c.step_divisor, 1);
        assert_eq!(BakeConfig::default().step_divisor, 2);
    }

    #[test]
    fn skip_radii_are_chebyshev_distances() {
        let res = 9;
        let mut index = vec![-1; res * res * res];
        index[4 + 9 * (4 + 9 * 4)] = 0;
        let r = skip_radii(&index, res, 3);
        let at = |i: usize, j: usize, k: usize| r[i + 9 * (j + 9 * k)];
        assert_eq!(at(4, 4, 4), 0);
        assert_eq!(at(5, 3, 4), 1);
        assert_eq!(at(6, 4, 2), 2);
        assert_eq!(at(8, 4, 4), 3, "capped");
        assert_eq!(at(0, 0, 0), 3);
    }
}
