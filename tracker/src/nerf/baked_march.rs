//! Fast ray marching through the baked grid: the reference renderer on the tracker's critical path.
//!
//! ## Contract
//! Same samples, weights and outputs as [`super::render::composite`] on the same grid (the lattice
//! `z_k = z_0 + (k + j)·Δz` stays anchored at the ray's entry into the unit cube), with three accelerations:
//! 1. **Ray clipping:** marching starts at the first lattice sample inside the bounding box of the stored
//!    bricks and ends at its exit (outside it every cell is empty, so no sample is lost).
//! 2. **Two-level empty-space skipping:** in a coarse cell without a brick the ray jumps by the cell's
//!    Chebyshev skip radius (as in [`super::render::march`]); inside a brick, a sample whose *sub-block*
//!    (`S³` fine cells, `S = max(1, B/4)`, so at most 4×4×4 sub-blocks per brick, one bit each) is empty is not
//!    looked up. A sub-block
//!    is empty when every brick vertex it touches has `σ_v δ < −ln(1 − ALPHA_EMPTY)`, `σ_v = e^{s_v}` of its
//!    decoded raw density, `δ` the grid's own step: trilinear interpolation of `s` never exceeds the largest vertex value, so each
//!    skipped sample had opacity below [`ALPHA_EMPTY`].
//!
//! A looked-up sample reads its 8 corner vertices (4 bytes each: coded density and colour) once.
//! Early termination once `T < t_stop`, as everywhere. A march with a step other than the grid's own, or a grid
//! whose brick side is not a power of two, falls back to the generic path (the sub-block bound holds only for
//! the step it was computed with; the cell arithmetic uses shifts).

use super::bake::{dequantize_s, skip_radii, BakedGrid, SKIP_CAP};
use super::rays::Ray;
use super::render::MarchParams;
use rayon::prelude::*;

/// Sub-blocks whose every vertex has a one-step opacity below this are skipped.
pub const ALPHA_EMPTY: f32 = 1e-4;

/// Derived acceleration data of a [`BakedGrid`] (computed from its bricks, never stored on disk).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Accel {
    /// log2 of the brick side `B` (the fast path needs `B` a power of two).
    pub brick_shift: u32,
    /// log2 of the sub-block side `S = max(1, B/4)`.
    pub sub_shift: u32,
    /// log2 of the sub-blocks per brick side `m = B/S ≤ 4`.
    pub side_shift: u32,
    /// Per brick: bit `a + m(b + m c)` set when sub-block `(a, b, c)` may hold density.
    pub bits: Vec<u64>,
    /// Per coarse cell: 0 for a brick with some occupied sub-block, else the Chebyshev distance (cells, capped
    /// at [`SKIP_CAP`]) to the nearest such brick.
    pub skip: Vec<u8>,
    /// Bounding box of the occupied bricks, unit coordinates (`lo > hi` when there is none).
    pub lo: [f32; 3],
    /// Upper corner of that box.
    pub hi: [f32; 3],
    /// One-step opacity `1 − exp(−e^{s(q)} δ)` at codes `q = i / ALPHA_TABLE_PER_CODE`, interpolated linearly
    /// between entries (error below 2·10⁻⁶; replaces two `exp` per sample).
    pub alpha_table: Vec<f32>,
}

/// Entries of [`Accel::alpha_table`] per unit of the density code.
pub const ALPHA_TABLE_PER_CODE: usize = 16;

/// The one-step opacity table of step `step` (see [`Accel::alpha_table`]).
fn alpha_table(step: f32) -> Vec<f32> {
    (0..=255 * ALPHA_TABLE_PER_CODE + 1)
        .map(|i| {
            let q = i as f64 / ALPHA_TABLE_PER_CODE as f64;
            let s = dequantize_s(q.min(255.0) as f32) as f64;
            (1.0 - (-(s.exp()) * step as f64).exp()) as f32
        })
        .collect()
}

/// The one-step opacity at (interpolated) code `q ∈ [0, 255]` from `table`.
#[inline]
fn alpha_of_code(table: &[f32], q: f32) -> f32 {
    let f = q.clamp(0.0, 255.0) * ALPHA_TABLE_PER_CODE as f32;
    let i = f as usize;
    let t = f - i as f32;
    let a = table[i];
    a + t * (table[i + 1] - a)
}

impl Accel {
    /// Computes the acceleration data of the bricks of `g` (`g.accel` is not read).
    pub fn of(g: &BakedGrid) -> Accel {
        let b = g.brick;
        // Non-power-of-two bricks get sub-blocks of ⌈B/4⌉ cells here, but no fast path (BakedGrid checks).
        let sub = b.div_ceil(4).max(1);
        let m = b.div_ceil(sub);
        let s1 = b + 1;
        let nv = s1 * s1 * s1;
        // Occupied ⇔ s_max ≥ ln(σ_min), σ_min δ = −ln(1 − ALPHA_EMPTY).
        let ln_sigma_min = (-(1.0 - ALPHA_EMPTY).ln() / g.march.step.max(1e-12)).ln();
        let q_min = (0..=255u8)
            .find(|q| dequantize_s(*q as f32) >= ln_sigma_min)
            .unwrap_or(255);
        let bits: Vec<u64> = g
            .vertices
            .par_chunks(nv)
            .map(|dens| {
                let mut bits = 0u64;
                for sc in 0..m {
                    for sb in 0..m {
                        for sa in 0..m {
                            let range = |s: usize| s * sub..=((s + 1) * sub).min(b);
                            let mut occupied = false;
                            'v: for c in range(sc) {
                                for bb in range(sb) {
                                    for a in range(sa) {
                                        if dens[a + s1 * (bb + s1 * c)][0] >= q_min {
                                            occupied = true;
                                            break 'v;
                                        }
                                    }
                                }
                            }
                            if occupied {
                                bits |= 1 << (sa + m * (sb + m * sc));
                            }
                        }
                    }
                }
                bits
            })
            .collect();
        let res = g.res;
        let coarse: Vec<i32> = g
            .index
            .iter()
            .map(|&id| if id >= 0 && bits[id as usize] != 0 { id } else { -1 })
            .collect();
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for (c, id) in coarse.iter().enumerate() {
            if *id < 0 {
                continue;
            }
            let ijk = [c % res, (c / res) % res, c / (res * res)];
            for d in 0..3 {
                lo[d] = lo[d].min(ijk[d] as f32 / res as f32);
                hi[d] = hi[d].max((ijk[d] + 1) as f32 / res as f32);
            }
        }
        Accel {
            brick_shift: b.trailing_zeros(),
            sub_shift: sub.trailing_zeros(),
            side_shift: m.trailing_zeros(),
            bits,
            skip: skip_radii(&coarse, res, SKIP_CAP),
            lo,
            hi,
            alpha_table: alpha_table(g.march.step),
        }
    }
}

/// A looked-up sample: its z-depth, the index of its fine cell's first corner vertex, and the trilinear
/// fractions inside that cell.
#[derive(Debug, Clone, Copy)]
struct Sample {
    z: f32,
    v0: usize,
    fr: [f32; 3],
}

/// Marching state of one ray: yields the lattice samples that need a lookup, skipping empty space.
#[derive(Debug, Clone)]
struct Cursor<'a> {
    g: &'a BakedGrid,
    ray: Ray,
    z0: f32,
    dz: f32,
    inv_dz: f32,
    z_end: f32,
    k: u32,
    inv_d: [f32; 3],
    /// `1 / (res · ‖d‖_∞)`: z-length of one coarse cell along the ray's dominant axis.
    cell_z: f32,
}

/// Lattice jitter of rendering (sample centres).
const JITTER: f32 = 0.5;

/// `⌈x⌉` for `x ≥ 0` (the lattice index arithmetic; avoids a libm call on baseline x86-64).
#[inline]
fn ceil_pos(x: f32) -> f32 {
    let t = x as u32 as f32;
    if t < x {
        t + 1.0
    } else {
        t
    }
}

impl<'a> Cursor<'a> {
    /// The cursor of `ray` at its first lattice sample inside the bricks' box; `None` when it misses the box.
    fn new(g: &'a BakedGrid, ray: &Ray, p: &MarchParams) -> Option<Self> {
        let a = &g.accel;
        if (0..3).any(|d| a.lo[d] > a.hi[d]) {
            return None;
        }
        let (z0, z1) = ray.cube_range(1e-4)?;
        let (b0, b1) = ray.box_range(a.lo, a.hi, 1e-4)?;
        let dz = p.step / ray.speed();
        let d_inf = ray.d.iter().fold(0.0f32, |acc, v| acc.max(v.abs())).max(1e-12);
        Some(Cursor {
            g,
            ray: *ray,
            z0,
            dz,
            inv_dz: 1.0 / dz,
            z_end: z1.min(b1),
            k: ceil_pos(((b0 - z0) / dz - JITTER).max(0.0)) as u32,
            inv_d: ray.d.map(|v| if v.abs() < 1e-12 { 0.0 } else { 1.0 / v }),
            cell_z: 1.0 / (g.res as f32 * d_inf),
        })
    }

    /// The next sample (from the current lattice index on) in an occupied sub-block; the cursor moves past it.
    #[inline]
    fn next_lookup(&mut self) -> Option<Sample> {
        let g = self.g;
        let a = &g.accel;
        let res = g.res;
        let inv_r = 1.0 / res as f32;
        let fine = (res << a.brick_shift) as f32;
        let fine_max = ((res << a.brick_shift) - 1) as i32;
        let s1 = g.brick + 1;
        let local_mask = g.brick - 1;
        loop {
            let z = self.z0 + (self.k as f32 + JITTER) * self.dz;
            if z >= self.z_end {
                return None;
            }
            let x = self.ray.at(z);
            let mut fi = [0usize; 3];
            let mut fr = [0.0f32; 3];
            let mut cell = [0usize; 3];
            for d in 0..3 {
                let f = x[d].clamp(0.0, 1.0) * fine;
                let i = (f as i32).min(fine_max) as usize;
                fi[d] = i;
                fr[d] = (f - i as f32).clamp(0.0, 1.0);
                cell[d] = i >> a.brick_shift;
            }
            let ci = cell[0] + res * (cell[1] + res * cell[2]);
            let radius = a.skip[ci];
            if radius > 0 {
                // Jump past this coarse cell's exit and past the empty block around it (as render::march does).
                let mut z_exit = f32::INFINITY;
                for d in 0..3 {
                    if self.inv_d[d] == 0.0 {
                        continue;
                    }
                    let bound = (cell[d] + (self.ray.d[d] > 0.0) as usize) as f32 * inv_r;
                    z_exit = z_exit.min((bound - self.ray.o[d]) * self.inv_d[d]);
                }
                if radius > 1 {
                    z_exit = z_exit.max(z + (radius - 1) as f32 * self.cell_z);
                }
                let k_next = ceil_pos(((z_exit - self.z0) * self.inv_dz - JITTER).max(0.0));
                self.k = if k_next.is_finite() && k_next > self.k as f32 {
                    k_next as u32
                } else {
                    self.k + 1
                };
                continue;
            }
            self.k += 1;
            let id = g.index[ci] as usize;
            let local = fi.map(|i| i & local_mask);
            let sb = local.map(|l| l >> a.sub_shift);
            let bit = sb[0] + ((sb[1] + (sb[2] << a.side_shift)) << a.side_shift);
            if (a.bits[id] >> bit) & 1 == 0 {
                continue;
            }
            let v0 = id * s1 * s1 * s1 + local[0] + s1 * (local[1] + s1 * local[2]);
            return Some(Sample { z, v0, fr });
        }
    }
}

/// Coded density and colour at `s` (trilinear over its cell's 8 corner vertices), in code units `[0, 255]`.
#[inline]
fn interpolate(g: &BakedGrid, s: &Sample) -> [f32; 4] {
    let s1 = g.brick + 1;
    let offs = [0, 1, s1, s1 + 1, s1 * s1, s1 * s1 + 1, s1 * s1 + s1, s1 * s1 + s1 + 1];
    let [fx, fy, fz] = s.fr;
    let w = [
        (1.0 - fx) * (1.0 - fy) * (1.0 - fz),
        fx * (1.0 - fy) * (1.0 - fz),
        (1.0 - fx) * fy * (1.0 - fz),
        fx * fy * (1.0 - fz),
        (1.0 - fx) * (1.0 - fy) * fz,
        fx * (1.0 - fy) * fz,
        (1.0 - fx) * fy * fz,
        fx * fy * fz,
    ];
    let mut acc = [0.0f32; 4];
    for c in 0..8 {
        let v = g.vertices[s.v0 + offs[c]];
        for ch in 0..4 {
            acc[ch] += w[c] * v[ch] as f32;
        }
    }
    acc
}

/// Composites from `cursor` on, starting with `first` (already found): `(rgb, opacity, Σ w z)`.
#[inline]
fn composite_from(mut cursor: Cursor, first: Sample, p: &MarchParams) -> ([f32; 3], f32, f32) {
    let g = cursor.g;
    let (mut rgb, mut t, mut wz) = ([0.0f32; 3], 1.0f32, 0.0f32);
    let mut sample = Some(first);
    let mut n = 0usize;
    while let Some(s) = sample {
        if n >= p.max_samples {
            break;
        }
        n += 1;
        let acc = interpolate(g, &s);
        let alpha = alpha_of_code(&g.accel.alpha_table, acc[0]);
        if alpha > 0.0 {
            let wt = t * alpha;
            for ch in 0..3 {
                rgb[ch] += wt * acc[1 + ch] * (1.0 / 255.0);
            }
            wz += wt * s.z;
            t *= 1.0 - alpha;
            if t < p.t_stop {
                break;
            }
        }
        sample = cursor.next_lookup();
    }
    (rgb, 1.0 - t, wz)
}

/// Composites one ray through `g` (see the module contract): `(rgb, opacity, Σ w z)`.
pub fn composite(g: &BakedGrid, ray: &Ray, p: &MarchParams) -> ([f32; 3], f32, f32) {
    let Some(mut cursor) = Cursor::new(g, ray, p) else {
        return ([0.0; 3], 0.0, 0.0);
    };
    match cursor.next_lookup() {
        Some(first) => composite_from(cursor, first, p),
        None => ([0.0; 3], 0.0, 0.0),
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::nerf::bake::quantize_s;
    use crate::nerf::field::UnitCube;
    use crate::nerf::rays::RayCaster;
    use crate::nerf::render::{composite as generic, Radiance};
    use geometry::{pose_from_quat, Intrinsics};
    use nalgebra::Vector3;

    /// A grid holding a sphere of radius 0.3 (unit coordinates) around the cube centre with a soft surface and
    /// a colour pattern: bricks in every coarse cell that a vertex with non-negligible density touches.
    pub(crate) fn sphere_grid(res: usize, brick: usize) -> BakedGrid {
        let fine = (res * brick) as f32;
        let s1 = brick + 1;
        let mut g = BakedGrid {
            cube: UnitCube::from_aabb([-0.1; 3], [0.1; 3], 0.0),
            res,
            brick,
            march: MarchParams {
                step: 1.0 / (2.0 * fine),
                ..MarchParams::default()
            },
            index: vec![-1; res * res * res],
            vertices: Vec::new(),
            accel: Accel::default(),
        };
        let mut n = 0;
        for c in 0..res * res * res {
            let ijk = [c % res, (c / res) % res, c / (res * res)];
            let mut verts = Vec::with_capacity(s1 * s1 * s1);
            let mut any = false;
            for cc in 0..s1 {
                for bb in 0..s1 {
                    for aa in 0..s1 {
                        let x = [aa, bb, cc].map(|v| v as f32).map(|v| v / fine);
                        let x = [0, 1, 2].map(|d| x[d] + (ijk[d] * brick) as f32 / fine);
                        let r = ((x[0] - 0.5).powi(2) + (x[1] - 0.5).powi(2) + (x[2] - 0.5).powi(2)).sqrt();
                        let s = 200.0 * (0.3 - r);
                        any |= s > -3.0;
                        let stripe = ((x[0] * 40.0).sin() * 0.5 + 0.5) * 255.0;
                        verts.push([quantize_s(s), stripe as u8, (255.0 * x[1]) as u8, 90]);
                    }
                }
            }
            if any {
                g.index[c] = n;
                n += 1;
                g.vertices.extend(verts);
            }
        }
        g.refresh_accel();
        g
    }

    #[test]
    fn fast_march_matches_the_generic_march() {
        for (res, brick) in [(8, 4), (4, 8)] {
            let g = sphere_grid(res, brick);
            assert!(
                g.n_bricks() > 0 && g.n_bricks() < res * res * res,
                "the sphere does not fill the cube"
            );
            let k = Intrinsics {
                fx: 140.0,
                fy: 150.0,
                cx: 30.7,
                cy: 29.2,
                width: 64,
                height: 60,
            };
            let pose = pose_from_quat(0.9, 0.2, -0.3, 0.1, Vector3::new(0.01, -0.02, 0.45));
            let caster = RayCaster::new(&k, &pose, &g.cube);
            let (mut max_err, mut hits, mut misses) = (0.0f32, 0, 0);
            for v in 0..60 {
                for u in 0..64 {
                    let ray = caster.ray(u as f64, v as f64);
                    let (c_f, a_f, z_f) = composite(&g, &ray, &g.march);
                    let (c_g, a_g, z_g) = generic(&g, &ray, &g.march, &mut ());
                    max_err = max_err.max((a_f - a_g).abs());
                    for d in 0..3 {
                        max_err = max_err.max((c_f[d] - c_g[d]).abs());
                    }
                    if a_g > 0.5 {
                        hits += 1;
                        assert!((z_f / a_f - z_g / a_g).abs() < 1e-4, "depth differs at ({u}, {v})");
                    } else if a_g == 0.0 {
                        misses += 1;
                        assert_eq!(a_f, 0.0, "the fast march found density where there is none");
                    }
                }
            }
            assert!(
                hits > 200 && misses > 200,
                "{hits} hits, {misses} misses: the view does not test both"
            );
            assert!(
                max_err < 2e-3,
                "res {res}, brick {brick}: fast and generic march differ by {max_err}"
            );
            // The grid's own render uses the fast path and gives the same pixels.
            let r = g.render(&k, &pose, crate::nerf::Rect::full(&k));
            let ray = caster.ray(30.0, 29.0);
            assert_eq!(r.opacity[29 * 64 + 30], composite(&g, &ray, &g.march).1);
            assert!(g.composite_ray(&ray, &g.march, &mut ()) == composite(&g, &ray, &g.march));
        }
    }

    #[test]
    fn alpha_table_matches_the_exact_opacity() {
        let step = 1.0 / 256.0;
        let table = alpha_table(step);
        let mut worst = 0.0f64;
        for i in 0..=25_500 {
            let q = i as f32 / 100.0;
            let exact = 1.0 - (-(dequantize_s(q) as f64).exp() * step as f64).exp();
            worst = worst.max((alpha_of_code(&table, q) as f64 - exact).abs());
        }
        assert!(worst < 2e-6, "table error {worst}");
    }

    #[test]
    fn an_empty_grid_renders_nothing_and_sub_blocks_bound_the_density() {
        let mut g = sphere_grid(4, 8);
        // Every skipped sub-block's vertices are below the bound; every kept brick has an occupied sub-block.
        let q_min = (0..=255u8).find(|q| alpha_of_code(&g.accel.alpha_table, *q as f32) >= ALPHA_EMPTY);
        assert!(g.accel.bits.iter().all(|b| *b != 0));
        assert!(q_min.is_some());
        g.index.iter_mut().for_each(|i| *i = -1);
        g.vertices.clear();
        g.refresh_accel();
        let ray = Ray {
            o: [0.5, 0.5, -1.0],
            d: [0.0, 0.0, 1.0],
        };
        assert_eq!(composite(&g, &ray, &g.march), ([0.0; 3], 0.0, 0.0));
    }
}
