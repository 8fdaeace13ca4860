//! Residuals, Jacobians and normal equations of one pyramid level at one pose.
//!
//! # Contract
//! For every prepared point `i` with weight `w_i > 0` and a reference feature at this level, `p_cam = T·p_obj,i`:
//! - **Feature term:** `r_i = F_q(π_l(p_cam)) − F_ref,i` (C-vector, level camera `π_l`),
//!   `J_i = ∇F_q · J_px_xi` (C×6, `∇F_q` the C×2 bilinear gradient), cost `w_i ρ_c(‖r_i‖²)` (Barron shape
//!   `feature_robust_alpha` at the finest `feature_robust_alpha_levels` levels, α = 0 elsewhere).
//! - **Depth term** (frame has depth, `depth.enabled`, weight λ_d > 0; `coarse_weight` on all but the finest
//!   level), at full resolution:
//!   `r_d = (D_q(π(p_cam)) − z)/σ_d` with `J_d = (∇D_q · J_px_xi − ∂z/∂ξ)/σ_d`, `∂z/∂ξ = [0, 0, 1, y, −x, 0]`;
//!   with `depth_jacobian = false`: `r_d = (D_q(π(p_cam)) − D_ref,i)/σ_d`, `J_d = ∇D_q · J_px_xi / σ_d`.
//!   `∇D_q` is the sensor map's bilinear gradient (`DepthGradient::Query`) or, with `DepthGradient::Model`, the
//!   depth gradient of the point's tangent plane ([`model_depth_gradient`]; the sensor's where the point has no
//!   normal): the residual is the same, only its linearisation is taken from the model, not from the noise.
//!   Residual and Jacobian are scaled by the same `1/σ_d`. Cost `λ_d w_i a_i ρ_{c_d}(r_d²)`, `a_i` = 1, or with
//!   `depth.axial_noise` the sensor-noise weight of the point's incidence at the reference pose
//!   ([`axial_noise_weight`]). Pixels whose bilinear
//!   support contains a 0 (no measurement) or spans a depth step over `max_discontinuity` are masked.
//! - **Feature range** (`depth.free_feature_range`, [`RangeNuisance`]): the feature term is taken at
//!   `p_f = p_cam + δ·u` instead (the depth term stays at `p_cam`), `J_i = ∇F_q · ∂π(p_f)/∂p · [I | −[p_cam]×]`
//!   and, for the seventh unknown δ, `∇F_q · ∂π(p_f)/∂p · u`; [`Normal`] then also carries `H_ξδ`, `H_δδ`, `g_δ`.
//! - Gauss–Newton/IRLS: `H = Σ w ρ'(s) JᵀJ`, `g = Σ w ρ'(s) Jᵀr`; cost, `H` and `g` are divided by the number `N` of
//!   participating points (constant per level), so tolerances do not depend on the point count.
//! - The sums are formed over fixed chunks of [`ACCUMULATE_CHUNK`] points in parallel (rayon) and the chunks' sums
//!   added in chunk order, so the result is the same for any number of threads.
//! - A point whose feature cannot be sampled (behind the camera, outside the map) adds a fixed penalty `ρ_c(4)`
//!   (the largest distance of unit vectors) and no derivatives, so that leaving the image never lowers the cost.
//!   A depth sample on a discontinuity or outside the image costs as much as a residual of `max_discontinuity`
//!   (sliding off the object must not pay); a sample touching a hole (D = 0) adds nothing, as a penalty there
//!   would make the cost jump whenever a point crosses a hole, by more than the improvements near the optimum
//!   (measured: LM stalled 0.2–1° off).

use geometry::Pose;
use nalgebra::{Matrix2, Matrix2x6, Matrix6, Point3, RowVector6, Vector2, Vector6};

use super::config::{AlignConfig, AxialNoise, DepthGradient};
use super::query::QueryFrame;
use super::reference::PreparedReference;
use super::robust::{barron, barron0, barron0_weight, barron_weight};
use crate::lie::camera::{project_with_jacobian, J_px_xi};
use crate::lie::sample::DepthInvalid;
use crate::lie::se3::J_T;

/// Normal equations and cost of one level at one pose.
#[derive(Debug, Clone)]
pub struct Normal {
    /// Gauss–Newton Hessian (per point).
    pub h: Matrix6<f64>,
    /// Gradient (per point).
    pub g: Vector6<f64>,
    /// Cost (per point).
    pub cost: f64,
    /// Points with a valid feature residual.
    pub valid_features: usize,
    /// Points with a valid depth residual.
    pub valid_depth: usize,
    /// With a [`RangeNuisance`]: the Hessian's cross terms `H_ξδ` of the pose and the features' range offset δ
    /// (per point; zero without one).
    pub h_xd: Vector6<f64>,
    /// With a [`RangeNuisance`]: `H_δδ` (per point; zero without one).
    pub h_dd: f64,
    /// With a [`RangeNuisance`]: `g_δ` (per point; zero without one).
    pub g_d: f64,
}

/// The features' own range offset ([`super::config::DepthConfig::free_feature_range`]): the feature residuals
/// are taken at `p_cam + offset·dir`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeNuisance {
    /// Unit viewing direction (camera frame) the offset moves the points along.
    pub dir: nalgebra::Vector3<f64>,
    /// The offset δ, metres (+ = farther).
    pub offset: f64,
}

/// `∂z/∂ξ` for `p_cam`: the third row of `[I | −[p_cam]×]`.
#[allow(non_snake_case)]
pub fn J_z_xi(p_cam: &Point3<f64>) -> RowVector6<f64> {
    RowVector6::new(0.0, 0.0, 1.0, p_cam.y, -p_cam.x, 0.0)
}

/// Smallest `|cos|` of the angle between a normal and its point's viewing ray used by [`model_depth_gradient`]
/// (78°, where the twins' sensor model starts dropping grazing surfaces): nearer grazing, the plane's depth
/// gradient grows without bound, so it is held at this angle's.
pub const MIN_NORMAL_COS: f64 = 0.2;

/// `∂z/∂(u, v)` at `π(p_cam)` of the plane through `p_cam` with normal `R·n_obj` (`DepthGradient::Model`):
/// `−z² (n_x/f_x, n_y/f_y) / (n·p)`, with `|n·p| ≥ MIN_NORMAL_COS·‖p‖`. `None` when the normal is unknown (NaN).
pub fn model_depth_gradient(
    k: &geometry::Intrinsics,
    r_cam_obj: &nalgebra::Rotation3<f64>,
    p_cam: &Point3<f64>,
    n_obj: &[f32; 3],
) -> Option<[f64; 2]> {
    if n_obj.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let n = r_cam_obj * nalgebra::Vector3::new(n_obj[0] as f64, n_obj[1] as f64, n_obj[2] as f64);
    let floor = MIN_NORMAL_COS * p_cam.coords.norm();
    let np = n.dot(&p_cam.coords);
    let np = if np.abs() < floor { floor.copysign(np) } else { np };
    let z2 = p_cam.z * p_cam.z;
    Some([-z2 * n.x / (k.fx * np), -z2 * n.y / (k.fy * np)])
}

/// The depth weight [`AxialNoise::weight`] of point `i` at the *reference* pose (fixed while the level is optimised,
/// so the cost stays one function of the pose): incidence from its reference normal and viewing ray. 1 for a
/// point without a normal.
pub fn axial_noise_weight(model: &AxialNoise, prep: &PreparedReference, i: usize) -> f64 {
    let n_obj = &prep.normals_obj[i];
    if n_obj.iter().any(|v| !v.is_finite()) {
        return 1.0;
    }
    let p = prep.t_cam_obj * prep.points_obj[i];
    let n = prep.t_cam_obj.rotation * nalgebra::Vector3::new(n_obj[0] as f64, n_obj[1] as f64, n_obj[2] as f64);
    let (pn, nn) = (p.coords.norm(), n.norm());
    if pn <= 0.0 || nn <= 0.0 {
        return 1.0;
    }
    let cos = (n.dot(&p.coords) / (pn * nn)).abs().min(1.0);
    model.weight(p.z, cos.acos())
}

/// The points taking part at `level`: positive weight, a reference feature there, and at least `margin` level
/// pixels from the reference silhouette.
pub fn participating(prep: &PreparedReference, level: usize, weights: &[f64], margin: f64) -> Vec<usize> {
    participating_capped(prep, level, weights, margin, f64::INFINITY)
}

/// [`participating`] with the silhouette distance capped at `max_px` full-resolution pixels: `min(margin·stride,
/// max_px)` (`MaskConfig::silhouette_margin_max_px`), so that a coarse level does not drop a narrow object's points.
pub fn participating_capped(
    prep: &PreparedReference,
    level: usize,
    weights: &[f64],
    margin: f64,
    max_px: f64,
) -> Vec<usize> {
    let min_dist = (margin * prep.strides[level] as f64).min(max_px);
    (0..prep.points_obj.len())
        .filter(|&i| weights[i] > 0.0 && prep.valid[level][i] && prep.silhouette_distance[i] as f64 >= min_dist)
        .collect()
}

/// Points per work item of [`accumulate`]: the sums are formed per chunk of this many points and the chunks'
/// sums added in chunk order, so the result does not depend on the number of threads (or on how they interleave).
pub const ACCUMULATE_CHUNK: usize = 128;

/// Accumulates the cost (and, if `derivatives`, `H` and `g`) of `points` at `level` for pose `t_cam_obj`, with
/// the features' range offset `range` when given (see the module contract).
///
/// The points are split into chunks of [`ACCUMULATE_CHUNK`], summed in parallel (rayon) and the partial sums added
/// in chunk order: deterministic for any thread count.
#[allow(clippy::too_many_arguments)]
pub fn accumulate(
    t_cam_obj: &Pose,
    prep: &PreparedReference,
    query: &QueryFrame,
    level: usize,
    points: &[usize],
    weights: &[f64],
    cfg: &AlignConfig,
    derivatives: bool,
    range: Option<RangeNuisance>,
) -> Normal {
    let mut dc = cfg.depth.clone();
    if level + 1 < query.features.levels.len() {
        dc.weight = dc.coarse_weight;
    }
    let ctx = Ctx {
        t_cam_obj,
        prep,
        query,
        level,
        weights,
        cfg,
        dc: &dc,
        derivatives,
        range,
    };
    let mut out = if points.len() <= ACCUMULATE_CHUNK {
        ctx.sum(points)
    } else {
        use rayon::prelude::*;
        let parts: Vec<Normal> = points.par_chunks(ACCUMULATE_CHUNK).map(|c| ctx.sum(c)).collect();
        let mut total = Normal::zero();
        for p in &parts {
            total.add(p);
        }
        total
    };
    let n = points.len().max(1) as f64;
    out.h /= n;
    out.g /= n;
    out.cost /= n;
    out.h_xd /= n;
    out.h_dd /= n;
    out.g_d /= n;
    out
}

impl Normal {
    pub(crate) fn zero() -> Normal {
        Normal {
            h: Matrix6::zeros(),
            g: Vector6::zeros(),
            cost: 0.0,
            valid_features: 0,
            valid_depth: 0,
            h_xd: Vector6::zeros(),
            h_dd: 0.0,
            g_d: 0.0,
        }
    }

    fn add(&mut self, o: &Normal) {
        self.h += o.h;
        self.g += o.g;
        self.cost += o.cost;
        self.valid_features += o.valid_features;
        self.valid_depth += o.valid_depth;
        self.h_xd += o.h_xd;
        self.h_dd += o.h_dd;
        self.g_d += o.g_d;
    }
}

/// What every chunk of [`accumulate`] reads.
struct Ctx<'a> {
    t_cam_obj: &'a Pose,
    prep: &'a PreparedReference,
    query: &'a QueryFrame,
    level: usize,
    weights: &'a [f64],
    cfg: &'a AlignConfig,
    /// The depth settings of this level (`coarse_weight` applied).
    dc: &'a super::config::DepthConfig,
    derivatives: bool,
    range: Option<RangeNuisance>,
}

impl Ctx<'_> {
    /// The unnormalised sums over `points`.
    fn sum(&self, points: &[usize]) -> Normal {
        let (prep, query, level, weights, dc, derivatives) = (
            self.prep,
            self.query,
            self.level,
            self.weights,
            self.dc,
            self.derivatives,
        );
        let map = &query.features.levels[level].map;
        let kl = query.level_k(level);
        let c = prep.channels;
        let cf = self.cfg.feature_robust_scale;
        let n_levels = query.features.levels.len();
        let alpha = if level + self.cfg.feature_robust_alpha_levels >= n_levels {
            self.cfg.feature_robust_alpha
        } else {
            0.0
        };
        let depth = query.depth.as_ref().filter(|_| dc.active());
        let (mut val, mut du, mut dv) = (vec![0.0; c], vec![0.0; c], vec![0.0; c]);
        let mut out = Normal::zero();
        // H's upper triangle (row-major, 21 entries) and g, summed here and written into `out` at the end: the
        // per-point updates then cost about a third of full 6×6 products.
        let mut hu = [0.0f64; 21];
        let mut gv = [0.0f64; 6];
        let feature_penalty = barron(4.0, cf, alpha);
        let jump = dc.max_discontinuity / dc.sigma;
        let depth_penalty = dc.weight * barron0(jump * jump, dc.robust_scale);
        for &i in points {
            let w = weights[i];
            let p_cam = self.t_cam_obj * prep.points_obj[i];
            // Feature residual.
            let fref = &prep.features[level][i * c..(i + 1) * c];
            // With the range nuisance, the pixel Jacobian of the moved point `p_f` (rotation about `p_cam`, the
            // point the pose moves) and its column for δ.
            let projected = match self.range {
                None => J_px_xi(&kl, &p_cam).map(|(px, j)| (px, j, Vector2::zeros())),
                Some(rn) => project_with_jacobian(&kl, &(p_cam + rn.dir * rn.offset))
                    .map(|(px, jp)| (px, jp * J_T(&p_cam), jp * rn.dir)),
            };
            let sampled = projected.filter(|(px, _, _)| map.sample_with_grad(px.x, px.y, &mut val, &mut du, &mut dv));
            if let Some((_, jpx, jd)) = sampled {
                let mut s = 0.0;
                let mut gram = Matrix2::zeros();
                let mut b = Vector2::zeros();
                for ch in 0..c {
                    let r = val[ch] - fref[ch] as f64;
                    s += r * r;
                    if derivatives {
                        let gr = Vector2::new(du[ch], dv[ch]);
                        gram += gr * gr.transpose();
                        b += gr * r;
                    }
                }
                out.cost += w * barron(s, cf, alpha);
                out.valid_features += 1;
                if derivatives {
                    let rw = w * barron_weight(s, cf, alpha);
                    let (gw, bw) = (gram * rw, b * rw);
                    add_feature_point(&mut hu, &mut gv, &jpx, &gw, &bw);
                    if self.range.is_some() {
                        let gjd = gw * jd;
                        out.h_xd += jpx.transpose() * gjd;
                        out.h_dd += jd.dot(&gjd);
                        out.g_d += jd.dot(&bw);
                    }
                }
            } else {
                out.cost += w * feature_penalty;
            }
            // Depth residual.
            let Some(dmap) = depth else {
                continue;
            };
            let Some((px, jpx)) = J_px_xi(&query.k, &p_cam) else {
                out.cost += w * depth_penalty;
                continue;
            };
            let (d, grad) = match dmap.try_sample_depth(px.x, px.y, dc.max_discontinuity) {
                Ok(v) => v,
                Err(DepthInvalid::Missing) => continue,
                Err(_) => {
                    out.cost += w * depth_penalty;
                    continue;
                }
            };
            let grad = match dc.gradient {
                DepthGradient::Query => grad,
                DepthGradient::Model => {
                    model_depth_gradient(&query.k, &self.t_cam_obj.rotation, &p_cam, &prep.normals_obj[i])
                        .unwrap_or(grad)
                }
            };
            let inv_sigma = 1.0 / dc.sigma;
            let (r, j) = if dc.depth_jacobian {
                let j = (jpx.row(0) * grad[0] + jpx.row(1) * grad[1]) - J_z_xi(&p_cam);
                (d - p_cam.z, j)
            } else {
                (d - prep.depth_ref[i], jpx.row(0) * grad[0] + jpx.row(1) * grad[1])
            };
            let (r, j) = (r * inv_sigma, j * inv_sigma);
            let s = r * r;
            let wd = w * dc.weight * dc.axial_noise.as_ref().map_or(1.0, |m| axial_noise_weight(m, prep, i));
            out.cost += wd * barron0(s, dc.robust_scale);
            out.valid_depth += 1;
            if derivatives {
                let rw = wd * barron0_weight(s, dc.robust_scale);
                add_depth_point(&mut hu, &mut gv, &j, rw, r);
            }
        }
        if derivatives {
            let mut k = 0;
            for a in 0..6 {
                for b in a..6 {
                    out.h[(a, b)] = hu[k];
                    out.h[(b, a)] = hu[k];
                    k += 1;
                }
            }
            out.g = Vector6::from(gv);
        }
        out
    }
}

/// Adds one feature point's `Jᵀ G J` (upper triangle, `J` the 2×6 pixel Jacobian, `G` its weighted 2×2 Gram
/// matrix of feature gradients) and `Jᵀ b` to `hu`, `gv`.
#[inline]
fn add_feature_point(hu: &mut [f64; 21], gv: &mut [f64; 6], j: &Matrix2x6<f64>, g: &Matrix2<f64>, b: &Vector2<f64>) {
    let (g00, g01, g11) = (g[(0, 0)], 0.5 * (g[(0, 1)] + g[(1, 0)]), g[(1, 1)]);
    let mut m0 = [0.0; 6];
    let mut m1 = [0.0; 6];
    for k in 0..6 {
        let (a, c) = (j[(0, k)], j[(1, k)]);
        m0[k] = g00 * a + g01 * c;
        m1[k] = g01 * a + g11 * c;
        gv[k] += a * b.x + c * b.y;
    }
    let mut i = 0;
    for k in 0..6 {
        let (a, c) = (j[(0, k)], j[(1, k)]);
        for l in k..6 {
            hu[i] += a * m0[l] + c * m1[l];
            i += 1;
        }
    }
}

/// Adds one depth residual's `rw·jᵀj` (upper triangle) and `rw·jᵀr` to `hu`, `gv`.
#[inline]
fn add_depth_point(hu: &mut [f64; 21], gv: &mut [f64; 6], j: &RowVector6<f64>, rw: f64, r: f64) {
    let mut i = 0;
    for k in 0..6 {
        let jk = rw * j[k];
        gv[k] += jk * r;
        for l in k..6 {
            hu[i] += jk * j[l];
            i += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lie::testing::{fd_relative_error, Rng};
    use crate::lie::{left_perturb, Tangent};
    use geometry::Intrinsics;

    /// Four points at 2, 10, 20 and 30 full-resolution pixels from the silhouette, seen at strides 8 and 4.
    fn prep_at_distances() -> PreparedReference {
        let n = 4;
        PreparedReference {
            t_cam_obj: geometry::Pose::identity(),
            strides: vec![8, 4],
            channels: 1,
            points_obj: vec![Point3::origin(); n],
            weights: vec![1.0; n],
            depth_ref: vec![1.0; n],
            normals_obj: vec![[0.0, 0.0, -1.0]; n],
            features: vec![vec![0.0; n]; 2],
            valid: vec![vec![true; n]; 2],
            silhouette_distance: vec![2.0, 10.0, 20.0, 30.0],
            candidates: n,
        }
    }

    #[test]
    fn silhouette_margin_cap_keeps_a_coarse_level_from_dropping_points() {
        let prep = prep_at_distances();
        let w = vec![1.0; 4];
        // Margin 3 level pixels: 24 px at stride 8 keeps only the point at 30 px, 12 px at stride 4 two points.
        assert_eq!(participating(&prep, 0, &w, 3.0), vec![3]);
        assert_eq!(participating(&prep, 1, &w, 3.0), vec![2, 3]);
        // Capped at 12 px, stride 8 keeps what stride 4 keeps; stride 4 is unchanged; no cap = no change.
        assert_eq!(participating_capped(&prep, 0, &w, 3.0, 12.0), vec![2, 3]);
        assert_eq!(participating_capped(&prep, 1, &w, 3.0, 12.0), vec![2, 3]);
        assert_eq!(participating_capped(&prep, 0, &w, 3.0, f64::INFINITY), vec![3]);
    }

    #[test]
    fn upper_triangle_sums_equal_the_full_products() {
        let mut rng = Rng::new(17);
        let (mut hu, mut gv) = ([0.0; 21], [0.0; 6]);
        let (mut h, mut g) = (Matrix6::zeros(), Vector6::zeros());
        for _ in 0..5 {
            let j = Matrix2x6::from_fn(|_, _| rng.uniform(-2.0, 2.0));
            let a = Vector2::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0));
            let gram = a * a.transpose() + Matrix2::identity() * rng.uniform(0.0, 0.5);
            let b = Vector2::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0));
            add_feature_point(&mut hu, &mut gv, &j, &gram, &b);
            h += j.transpose() * gram * j;
            g += j.transpose() * b;
            let jd = RowVector6::from_fn(|_, _| rng.uniform(-2.0, 2.0));
            let (rw, r) = (rng.uniform(0.0, 1.0), rng.uniform(-1.0, 1.0));
            add_depth_point(&mut hu, &mut gv, &jd, rw, r);
            h += jd.transpose() * jd * rw;
            g += jd.transpose() * r * rw;
        }
        let mut k = 0;
        for a in 0..6 {
            for b in a..6 {
                assert!(
                    (hu[k] - h[(a, b)]).abs() < 1e-12 * (1.0 + h[(a, b)].abs()),
                    "H[{a}][{b}]"
                );
                k += 1;
            }
            assert!((gv[a] - g[a]).abs() < 1e-12 * (1.0 + g[a].abs()), "g[{a}]");
        }
    }

    #[test]
    fn axial_noise_weight_follows_the_incidence_of_the_reference_normal() {
        let m = AxialNoise::default();
        // The model itself: σ(1 m, 0) = 1.2 + 1.9·0.6² mm; weight 1 head-on, falling with incidence, tiny near 89°.
        assert!((m.sigma(1.0, 0.0) - (0.0012 + 0.0019 * 0.36)).abs() < 1e-12);
        assert_eq!(m.weight(1.0, 0.0), 1.0);
        let ws: Vec<f64> = [0.0f64, 30.0, 60.0, 75.0, 85.0]
            .iter()
            .map(|d| m.weight(1.0, d.to_radians()))
            .collect();
        assert!(ws.windows(2).all(|p| p[1] < p[0]), "{ws:?}");
        assert!(ws[1] > 0.95 && ws[3] < 0.25 && ws[4] < 0.01, "{ws:?}");
        // A point on the optical axis 1 m away: normal towards the camera → 1; tilted by 60° → the model's weight
        // at 60°; unknown normal → 1.
        let mut prep = prep_at_distances();
        prep.points_obj = vec![Point3::new(0.0, 0.0, 1.0); 4];
        let t = 60f64.to_radians();
        prep.normals_obj = vec![
            [0.0, 0.0, -1.0],
            [t.sin() as f32, 0.0, -t.cos() as f32],
            [f32::NAN; 3],
            [0.0, -t.sin() as f32, t.cos() as f32],
        ];
        assert!((axial_noise_weight(&m, &prep, 0) - 1.0).abs() < 1e-9);
        let want = m.weight(1.0, t);
        assert!((axial_noise_weight(&m, &prep, 1) - want).abs() < 1e-6);
        assert_eq!(axial_noise_weight(&m, &prep, 2), 1.0);
        assert!(
            (axial_noise_weight(&m, &prep, 3) - want).abs() < 1e-6,
            "the normal's sign does not matter"
        );
        // The reference pose's rotation turns the normal: rotating the object by 60° about y brings normal 1
        // head-on.
        prep.t_cam_obj = Pose::from_parts(
            nalgebra::Translation3::new(0.0, 0.0, 0.0),
            nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::y_axis(), t),
        );
        prep.points_obj[1] = prep.t_cam_obj.inverse() * Point3::new(0.0, 0.0, 1.0);
        assert!((axial_noise_weight(&m, &prep, 1) - 1.0).abs() < 1e-6);
    }

    /// A 300×240 camera with fx ≠ fy and an off-centre principal point, for the depth-map tests.
    fn camera_300x240() -> Intrinsics {
        Intrinsics {
            fx: 520.0,
            fy: 530.0,
            cx: 150.3,
            cy: 118.7,
            width: 300,
            height: 240,
        }
    }

    #[test]
    fn model_depth_gradient_of_a_rendered_plane_matches_the_depth_maps_own() {
        // A tilted plane rendered as z-depth; its normal taken from the map at one pose (`surface_normal`), then
        // the plane's depth gradient predicted at another pose from that normal rotated with it, against the
        // bilinear gradient of the plane's map rendered at the second pose.
        let k = camera_300x240();
        let render = |t_cam_obj: &Pose| {
            // The object-frame plane z_obj = 0.3 x_obj − 0.2 y_obj (normal ∝ (−0.3, 0.2, 1)).
            let n_obj = nalgebra::Vector3::new(-0.3, 0.2, 1.0).normalize();
            let n = t_cam_obj.rotation * n_obj;
            let c = n.dot(&t_cam_obj.translation.vector);
            let mut d = crate::lie::ChannelMap::zeros(300, 240, 1);
            for y in 0..240 {
                for x in 0..300 {
                    let m = k.backproject(x as f64, y as f64, 1.0).coords;
                    d.pixel_mut(x, y)[0] = (c / n.dot(&m)) as f32;
                }
            }
            d
        };
        let pose_ref = Pose::from_parts(
            nalgebra::Translation3::new(0.01, -0.02, 0.8),
            crate::lie::exp_so3(&nalgebra::Vector3::new(0.2, -0.1, 0.05)),
        );
        let pose = left_perturb(&Tangent::new(0.004, 0.003, -0.005, 0.03, -0.02, 0.04), &pose_ref);
        let (d_ref, d_now) = (render(&pose_ref), render(&pose));
        let mut rng = Rng::new(7);
        for _ in 0..20 {
            let (u, v) = (rng.uniform(60.0, 240.0), rng.uniform(60.0, 180.0));
            let z = d_ref.sample_depth(u, v, f64::INFINITY).unwrap().0;
            let p_obj = pose_ref.inverse() * k.backproject(u, v, z);
            let n_cam = crate::align::reference::surface_normal(&d_ref, &k, u, v, 0.003).expect("a smooth plane");
            let n_obj = pose_ref.rotation.inverse() * n_cam;
            let n_obj = [n_obj.x as f32, n_obj.y as f32, n_obj.z as f32];
            let p_cam = pose * p_obj;
            let g = model_depth_gradient(&k, &pose.rotation, &p_cam, &n_obj).unwrap();
            let px = crate::lie::camera::project(&k, &p_cam).unwrap();
            let (_, want) = d_now.sample_depth(px.x, px.y, f64::INFINITY).unwrap();
            let err = ((g[0] - want[0]).powi(2) + (g[1] - want[1]).powi(2)).sqrt() / (want[0].hypot(want[1]));
            assert!(err < 0.01, "relative error {err}: {g:?} vs {want:?}");
        }
        // No normal: no model gradient (the caller falls back to the sensor's).
        let p = Point3::new(0.0, 0.0, 1.0);
        assert!(model_depth_gradient(&k, &pose.rotation, &p, &[f32::NAN; 3]).is_none());
    }

    #[test]
    fn depth_jacobian_matches_finite_differences() {
        // A smooth synthetic depth map; the depth residual D(π(exp(ξ)T p)) − z(exp(ξ)T p) against its Jacobian.
        let k = camera_300x240();
        let mut d = crate::lie::ChannelMap::zeros(300, 240, 1);
        for y in 0..240 {
            for x in 0..300 {
                d.pixel_mut(x, y)[0] = (0.8 + 0.1 * (x as f64 * 0.01).sin() + 0.05 * (y as f64 * 0.013).cos()) as f32;
            }
        }
        let mut rng = Rng::new(51);
        for _ in 0..20 {
            let pose = Pose::from_parts(
                nalgebra::Translation3::new(rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), 0.7),
                crate::lie::exp_so3(&(rng.unit_vector() * rng.uniform(0.0, 1.0))),
            );
            let p_obj = pose.inverse() * k.backproject(rng.uniform(20.0, 280.0), rng.uniform(20.0, 220.0), 0.75);
            let p_cam = pose * p_obj;
            let (px, jpx) = J_px_xi(&k, &p_cam).unwrap();
            let (_, g) = d.sample_depth(px.x, px.y, f64::INFINITY).unwrap();
            let j = (jpx.row(0) * g[0] + jpx.row(1) * g[1]) - J_z_xi(&p_cam);
            let f = |xi: &Tangent| {
                let q = left_perturb(xi, &pose) * p_obj;
                let uv = crate::lie::camera::project(&k, &q).unwrap();
                nalgebra::Vector1::new(d.sample_depth(uv.x, uv.y, f64::INFINITY).unwrap().0 - q.z)
            };
            // Small step: the bilinear interpolant is exactly linear within a cell.
            let err = fd_relative_error(&j, f, 1e-8);
            assert!(err < 1e-4, "relative error {err}");
        }
    }
}
