//! PixLoc's optimizer: coarse-to-fine Levenberg–Marquardt over SE(3) on the residuals of [`super::residuals`].
//!
//! # Contract
//! - Parameterisation: left perturbation `T ← exp(δ)·T`, δ = (t, ω) (metres, radians), see [`crate::lie`].
//! - Per level (coarse → fine): start with λ = `lambda_init`; each iteration solves `(H + λ diag H) δ = −g`
//!   ([`super::solve`]), evaluates the candidate pose and accepts it iff the cost per point decreases (then
//!   λ ← max(λ/f, λ_min)), else rejects it (λ ← λ·f).
//! - Stopping rules, in order: `max|g| < gradient_tol` → `Gradient`; an accepted step with `‖δ_t‖ < step_tol_translation`
//!   and `‖δ_ω‖ < step_tol_rotation` → `Step`; a rejected step that is itself below both tolerances → `Step`;
//!   λ > `lambda_max` → `NoDecrease`; iteration cap → `MaxIterations` (a report, not an error). Every level but
//!   the finest uses both step tolerances times `lm.coarse_step_tol_scale`.
//! - With `depth.free_feature_range` and an active depth term, the finest level solves for a seventh unknown, the
//!   features' range offset ([`super::residuals::RangeNuisance`], starting at 0, along the viewing direction of
//!   the points' centroid at the level's start pose), with the same damping, acceptance and stopping rules (its step
//!   counts against `step_tol_translation`, its gradient against `gradient_tol`); it is reported, not applied to
//!   the pose.
//! - Masks: points get the prepared weight `w_i`; with sensor depth and `masks.occlusion`, a point whose sensor depth
//!   at its projection (or any pixel within `occlusion_dilation`) is nearer than its z by more than
//!   `occlusion_threshold` gets `w_i = 0` (feature and depth terms) for the level. The test is made at the start of every level, at that level's starting pose; the report
//!   counts the points it removed at the initial pose. Where that mask does not run (no depth, or `occlusion`
//!   off), `masks.feature_outliers` (a switch, off by default) finds occluders from the feature residuals instead
//!   ([`feature_outlier_weights`]); each level reports what it removed.

use std::time::Instant;

use geometry::Pose;
use nalgebra::Point3;

use super::config::{AlignConfig, FeatureOutliers, MotionPrior};
use super::query::QueryFrame;
use super::reference::PreparedReference;
use super::report::{AlignReport, LevelReport, Termination};
use super::residuals::{accumulate, participating_capped, RangeNuisance};
use super::solve::{damped_step, damped_step_with_nuisance, SolveMethod};
use crate::lie::camera::project;
use crate::lie::se3::{left_perturb, tangent_omega, tangent_t};
use crate::lie::so3::{hat, log_so3};

/// Inputs the optimizer cannot work with.
#[derive(Debug, thiserror::Error)]
pub enum AlignError {
    /// Reference and query pyramids were made by different extractors.
    #[error("feature pyramids differ: reference strides {reference:?} × {ref_channels} channels, query strides {query:?} × {query_channels} channels")]
    PyramidMismatch {
        /// Reference strides.
        reference: Vec<u32>,
        /// Query strides.
        query: Vec<u32>,
        /// Reference channels.
        ref_channels: usize,
        /// Query channels.
        query_channels: usize,
    },
    /// The initial pose is not finite.
    #[error("initial pose is not finite")]
    NonFiniteInit,
}

/// Weights after the occlusion mask, and the number of points it removed.
pub fn occlusion_weights(
    prep: &PreparedReference,
    query: &QueryFrame,
    init: &Pose,
    cfg: &AlignConfig,
) -> (Vec<f64>, usize) {
    let mut w = prep.weights.clone();
    let mut occluded = 0;
    let sensor = query.depth.as_ref().filter(|_| cfg.masks.occlusion);
    // Other tracked objects rendered at their estimates (`QueryFrame::occluder_depth`), in RGB as in RGB-D.
    let others = query.occluder_depth.as_ref().filter(|_| cfg.masks.occlusion);
    if sensor.is_none() && others.is_none() {
        return (w, 0);
    }
    // With `occlusion_median`, sensor depths are compared after removing the median offset (when the object is
    // estimated too far): a start a few cm behind the object would otherwise find the object's own surface
    // "nearer by the threshold" and mask most of it. The other objects' rendered depth needs no such shift: it
    // does not see this object's surface.
    let shift = match sensor {
        Some(depth) if cfg.masks.occlusion_median => median_depth_offset(prep, depth, &query.k, init).min(0.0),
        _ => 0.0,
    };
    let r = cfg.masks.occlusion_dilation.max(0.0).round() as i64;
    for (i, p) in prep.points_obj.iter().enumerate() {
        // Points already without weight (not visible in the reference) cannot be masked further.
        if w[i] <= 0.0 {
            continue;
        }
        let p_cam = init * p;
        let Some(px) = project(&query.k, &p_cam) else {
            continue;
        };
        // Any measurement within `occlusion_dilation` pixels nearer than the point by the threshold hides it:
        // next to an occluder's edge both the depth and the feature residuals are unreliable.
        let (cx, cy) = (px.x.round() as i64, px.y.round() as i64);
        let limit = p_cam.z - cfg.masks.occlusion_threshold;
        let hidden = sensor.is_some_and(|d| nearer_in_window(d, cx, cy, r, limit + shift))
            || others.is_some_and(|d| nearer_in_window(d, cx, cy, r, limit));
        if hidden {
            w[i] = 0.0;
            occluded += 1;
        }
    }
    (w, occluded)
}

/// Whether some pixel of `depth` (channel 0) within the `(2r + 1)²` window around `(cx, cy)`, clipped to the
/// image, measures `0 < d < limit` (read row by row; 0 is no measurement).
fn nearer_in_window(depth: &crate::lie::ChannelMap, cx: i64, cy: i64, r: i64, limit: f64) -> bool {
    let (x0, x1) = ((cx - r).max(0), (cx + r).min(depth.width as i64 - 1));
    let (y0, y1) = ((cy - r).max(0), (cy + r).min(depth.height as i64 - 1));
    let c = depth.channels;
    x0 <= x1
        && (y0..=y1).any(|y| {
            let row = &depth.data[(y as usize * depth.width + x0 as usize) * c..][..(x1 - x0) as usize * c + 1];
            row.iter().step_by(c).any(|&d| {
                let d = d as f64;
                d > 0.0 && d < limit
            })
        })
}

/// Median over the prepared points of `D(π(p_cam)) − z` (nearest pixel, measured depth only), metres; 0 if none.
pub fn median_depth_offset(
    prep: &PreparedReference,
    depth: &crate::lie::ChannelMap,
    k: &geometry::Intrinsics,
    pose: &Pose,
) -> f64 {
    let mut d: Vec<f64> = prep
        .points_obj
        .iter()
        .filter_map(|p| {
            let p_cam = pose * p;
            let px = project(k, &p_cam)?;
            let (x, y) = (px.x.round(), px.y.round());
            if x < 0.0 || y < 0.0 || x >= depth.width as f64 || y >= depth.height as f64 {
                return None;
            }
            let v = depth.pixel(x as usize, y as usize)[0] as f64;
            (v > 0.0).then(|| v - p_cam.z)
        })
        .collect();
    if d.is_empty() {
        return 0.0;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

/// Weights after the feature-outlier mask ([`FeatureOutliers`]) at `level` and `pose`, and the number of points it
/// removed. Points that cannot be projected or sampled are kept as they are (the residuals' own penalty handles
/// them).
pub fn feature_outlier_weights(
    prep: &PreparedReference,
    query: &QueryFrame,
    level: usize,
    pose: &Pose,
    weights: &[f64],
    fo: &FeatureOutliers,
) -> (Vec<f64>, usize) {
    use std::collections::HashMap;
    let map = &query.features.levels[level].map;
    let kl = query.level_k(level);
    let stride = prep.strides[level] as f64;
    let c = prep.channels;
    let cell = fo.cell_px.max(1.0);
    let thr2 = fo.threshold * fo.threshold;
    let mut val = vec![0.0; c];
    let mut at: Vec<Option<(i64, i64, bool)>> = vec![None; weights.len()];
    let mut counts: HashMap<(i64, i64), (usize, usize)> = HashMap::new();
    for i in 0..weights.len() {
        if weights[i] <= 0.0 || !prep.valid[level][i] {
            continue;
        }
        let p_cam = pose * prep.points_obj[i];
        let Some(px) = project(&kl, &p_cam) else {
            continue;
        };
        if !map.sample(px.x, px.y, &mut val) {
            continue;
        }
        let fref = &prep.features[level][i * c..(i + 1) * c];
        let s: f64 = val.iter().zip(fref).map(|(q, r)| (q - *r as f64).powi(2)).sum();
        let key = (
            (px.x * stride / cell).floor() as i64,
            (px.y * stride / cell).floor() as i64,
        );
        let outlier = s > thr2;
        at[i] = Some((key.0, key.1, outlier));
        let e = counts.entry(key).or_default();
        e.0 += 1;
        e.1 += outlier as usize;
    }
    let mut w = weights.to_vec();
    let mut removed = 0;
    for (i, key) in at.iter().enumerate() {
        let Some((cx, cy, outlier)) = *key else { continue };
        if fo.own_outlier && !outlier {
            continue;
        }
        let (mut total, mut out) = (0, 0);
        for dy in -1..=1 {
            for dx in -1..=1 {
                if let Some((t, o)) = counts.get(&(cx + dx, cy + dy)) {
                    total += t;
                    out += o;
                }
            }
        }
        if total >= fo.min_points.max(1) && out as f64 >= fo.min_fraction * total as f64 {
            w[i] = 0.0;
            removed += 1;
        }
    }
    (w, removed)
}

/// Aligns the prepared reference to the query frame starting from `init` (also the motion prior's anchor).
pub fn align(
    prep: &PreparedReference,
    query: &QueryFrame,
    init: &Pose,
    cfg: &AlignConfig,
) -> Result<AlignReport, AlignError> {
    align_anchored(prep, query, init, init, cfg)
}

/// [`align`] with the motion prior ([`AlignConfig::motion_prior`]) anchored at `anchor` instead of `init`:
/// a later render–align pass of the same frame starts where the previous one ended, while its prior stays at the
/// frame's predicted pose.
pub fn align_anchored(
    prep: &PreparedReference,
    query: &QueryFrame,
    init: &Pose,
    anchor: &Pose,
    cfg: &AlignConfig,
) -> Result<AlignReport, AlignError> {
    let t0 = Instant::now();
    let q_strides: Vec<u32> = query.features.levels.iter().map(|l| l.stride).collect();
    let q_channels = query.features.levels.first().map_or(0, |l| l.map.channels);
    if q_strides != prep.strides || q_channels != prep.channels {
        return Err(AlignError::PyramidMismatch {
            reference: prep.strides.clone(),
            query: q_strides,
            ref_channels: prep.channels,
            query_channels: q_channels,
        });
    }
    if !geometry::pose_is_finite(init) {
        return Err(AlignError::NonFiniteInit);
    }
    let (_, occluded) = occlusion_weights(prep, query, init, cfg);
    let n_levels = prep.strides.len();
    let first = n_levels - cfg.finest_levels.unwrap_or(n_levels).min(n_levels);
    let setup_seconds = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let mut pose = *init;
    let mut levels = Vec::new();
    for (rank, level) in (first..n_levels).enumerate() {
        let cap = *cfg
            .lm
            .max_iterations
            .get(rank)
            .or(cfg.lm.max_iterations.last())
            .unwrap_or(&0);
        // The occlusion test is repeated at each level's starting pose: as the estimate improves, points hidden in
        // the frame (by an occluder or by the object itself) are found more reliably.
        // The coarsest `occlusion_skip_levels` levels run without it: their starting pose is the least reliable,
        // and a start a few cm to the side would mask the object's points that land on a nearer neighbour.
        let weights = if rank < cfg.masks.occlusion_skip_levels {
            prep.weights.clone()
        } else {
            occlusion_weights(prep, query, &pose, cfg).0
        };
        // Without the depth's occlusion mask, occluders may be found from the features.
        let depth_masks = query.depth.is_some() && cfg.masks.occlusion;
        let (weights, outliers) = match &cfg.masks.feature_outliers {
            Some(fo) if !depth_masks && rank >= fo.skip_levels => {
                let test_level = prep.strides.iter().position(|&s| s == fo.test_stride).unwrap_or(0);
                let (w, removed) = feature_outlier_weights(prep, query, test_level, &pose, &weights, fo);
                (w, Some(removed))
            }
            _ => (weights, None),
        };
        // The prior is for the direction RGB cannot see (along the viewing ray); a depth term observes it.
        let has_depth = query.depth.is_some() && cfg.depth.active();
        let prior = cfg
            .motion_prior
            .as_ref()
            .filter(|m| m.all_levels || (level + 1 < n_levels && !has_depth))
            .map(|m| (anchor, m));
        // The features' own range at the finest level only: a coarse level's features hardly see the range, and
        // there the offset wandered off by centimetres (measured in `results/basin_notes.md`).
        let finest = level + 1 == n_levels;
        let range = (has_depth && finest && cfg.depth.frees_feature_range()).then(|| RangeNuisance {
            dir: (pose * points_centroid(&prep.points_obj)).coords.normalize(),
            offset: 0.0,
        });
        let tol_scale = if finest {
            1.0
        } else {
            cfg.lm.coarse_step_tol_scale.max(1.0)
        };
        let (new_pose, mut report) =
            optimize_level(prep, query, level, &weights, &pose, cap, tol_scale, cfg, prior, range);
        report.feature_outliers = outliers;
        pose = new_pose;
        levels.push(report);
    }
    let termination = levels
        .iter()
        .rev()
        .map(|l| l.termination)
        .find(|t| *t != Termination::TooFewPoints)
        .unwrap_or(Termination::TooFewPoints);
    Ok(AlignReport {
        pose,
        termination,
        levels,
        points_visible: prep.points_obj.len(),
        points_occluded: occluded,
        setup_seconds,
        optimize_seconds: t1.elapsed().as_secs_f64(),
    })
}

/// Adds the motion prior `w_t‖t − t₀‖² + w_r‖log(R R₀ᵀ)‖²` ([`AlignConfig::motion_prior`]) at `pose` to
/// `n` (cost, and the Gauss–Newton `H`, `g` in the residuals' convention: cost = rᵀr, g = Jᵀr, H = JᵀJ), with the
/// first-order Jacobian of the deviation under a left perturbation: `∂t/∂δ = [I | −[t]×]`, `∂ω/∂δ = [0 | I]`.
fn add_motion_prior(n: &mut super::residuals::Normal, pose: &Pose, anchor: &Pose, prior: &MotionPrior) {
    let dt = pose.translation.vector - anchor.translation.vector;
    let dw = log_so3(&(pose.rotation * anchor.rotation.inverse()));
    n.cost += prior.translation * dt.norm_squared() + prior.rotation * dw.norm_squared();
    let mut jt = nalgebra::Matrix3x6::zeros();
    jt.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&nalgebra::Matrix3::identity());
    jt.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-hat(&pose.translation.vector)));
    let mut jw = nalgebra::Matrix3x6::zeros();
    jw.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&nalgebra::Matrix3::identity());
    n.h += jt.transpose() * jt * prior.translation + jw.transpose() * jw * prior.rotation;
    n.g += jt.transpose() * dt * prior.translation + jw.transpose() * dw * prior.rotation;
}

/// Mean of the object's points (the origin for none): the centre whose viewing direction the features' range
/// offset moves along.
fn points_centroid(points: &[Point3<f64>]) -> Point3<f64> {
    if points.is_empty() {
        return Point3::origin();
    }
    let s = points.iter().fold(nalgebra::Vector3::zeros(), |a, p| a + p.coords);
    Point3::from(s / points.len() as f64)
}

/// One level of LM; returns the pose reached and the level's report. `prior`: the motion prior's anchor and weights;
/// `range`: the features' range offset, estimated with the pose when given (its final value in the report).
#[allow(clippy::too_many_arguments)]
fn optimize_level(
    prep: &PreparedReference,
    query: &QueryFrame,
    level: usize,
    weights: &[f64],
    init: &Pose,
    max_iterations: usize,
    tol_scale: f64,
    cfg: &AlignConfig,
    prior: Option<(&Pose, &MotionPrior)>,
    range: Option<RangeNuisance>,
) -> (Pose, LevelReport) {
    let t0 = Instant::now();
    let lm = &cfg.lm;
    let cap = cfg.masks.silhouette_margin_max_px.unwrap_or(f64::INFINITY);
    let points = participating_capped(prep, level, weights, cfg.masks.silhouette_margin, cap);
    let eval = |pose: &Pose, offset: f64| {
        let rn = range.map(|r| RangeNuisance { offset, ..r });
        let mut n = accumulate(pose, prep, query, level, &points, weights, cfg, true, rn);
        if let Some((anchor, m)) = prior {
            add_motion_prior(&mut n, pose, anchor, m);
        }
        n
    };
    let mut report = LevelReport {
        stride: prep.strides[level],
        iterations: 0,
        accepted: 0,
        initial_cost: f64::NAN,
        final_cost: f64::NAN,
        points: points.len(),
        valid_features: 0,
        valid_depth: 0,
        solver_fallbacks: 0,
        termination: Termination::TooFewPoints,
        seconds: 0.0,
        feature_range_m: range.map(|r| r.offset),
        feature_outliers: None,
    };
    let mut pose = *init;
    let mut offset = range.map_or(0.0, |r| r.offset);
    let mut cur = eval(&pose, offset);
    report.initial_cost = cur.cost;
    if points.len() < lm.min_points || cur.valid_features < lm.min_points {
        report.final_cost = cur.cost;
        report.valid_features = cur.valid_features;
        report.valid_depth = cur.valid_depth;
        report.seconds = t0.elapsed().as_secs_f64();
        return (pose, report);
    }
    let mut lambda = lm.lambda_init;
    let mut termination = Termination::MaxIterations;
    while report.iterations < max_iterations {
        if cur.g.amax().max(cur.g_d.abs()) < lm.gradient_tol {
            termination = Termination::Gradient;
            break;
        }
        let step = match range {
            None => damped_step(&cur.h, &cur.g, lambda).map(|(d, how)| (d, 0.0, how)),
            Some(_) => damped_step_with_nuisance(&cur.h, &cur.g, &cur.h_xd, cur.h_dd, cur.g_d, lambda),
        };
        let Some((delta, d_offset, how)) = step else {
            termination = Termination::SolverFailed;
            break;
        };
        if how != SolveMethod::Cholesky {
            report.solver_fallbacks += 1;
        }
        report.iterations += 1;
        let small = tangent_t(&delta).norm() < lm.step_tol_translation * tol_scale
            && tangent_omega(&delta).norm() < lm.step_tol_rotation * tol_scale
            && d_offset.abs() < lm.step_tol_translation * tol_scale;
        let candidate = left_perturb(&delta, &pose);
        let next = eval(&candidate, offset + d_offset);
        if next.cost < cur.cost {
            pose = candidate;
            offset += d_offset;
            cur = next;
            report.accepted += 1;
            lambda = (lambda / lm.lambda_factor).max(lm.lambda_min);
            if small {
                termination = Termination::Step;
                break;
            }
        } else {
            if small {
                termination = Termination::Step;
                break;
            }
            lambda *= lm.lambda_factor;
            if lambda > lm.lambda_max {
                termination = Termination::NoDecrease;
                break;
            }
        }
    }
    report.termination = termination;
    report.feature_range_m = range.map(|_| offset);
    report.final_cost = cur.cost;
    report.valid_features = cur.valid_features;
    report.valid_depth = cur.valid_depth;
    report.seconds = t0.elapsed().as_secs_f64();
    (pose, report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lie::exp_so3;
    use crate::lie::testing::Rng;
    use nalgebra::{Translation3, Vector3, Vector6};

    #[test]
    fn the_occlusion_window_finds_what_a_pixel_by_pixel_search_finds() {
        let mut rng = Rng::new(9);
        for channels in [1usize, 2] {
            let (w, h) = (37usize, 23usize);
            // Depths 0.5–1.5 m with a fifth of the pixels unmeasured (0).
            let data: Vec<f32> = (0..w * h * channels)
                .map(|_| {
                    if rng.uniform(0.0, 1.0) < 0.2 {
                        0.0
                    } else {
                        rng.uniform(0.5, 1.5) as f32
                    }
                })
                .collect();
            let depth = crate::lie::ChannelMap::from_vec(w, h, channels, data).unwrap();
            let naive = |cx: i64, cy: i64, r: i64, limit: f64| {
                for y in (cy - r)..=(cy + r) {
                    for x in (cx - r)..=(cx + r) {
                        if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                            continue;
                        }
                        let d = depth.pixel(x as usize, y as usize)[0] as f64;
                        if d > 0.0 && d < limit {
                            return true;
                        }
                    }
                }
                false
            };
            let (mut found, mut tested) = (0, 0);
            for _ in 0..3000 {
                let cx = rng.uniform(-8.0, w as f64 + 8.0) as i64;
                let cy = rng.uniform(-8.0, h as f64 + 8.0) as i64;
                let r = rng.uniform(0.0, 5.0) as i64;
                let limit = rng.uniform(0.4, 0.7);
                let got = nearer_in_window(&depth, cx, cy, r, limit);
                assert_eq!(got, naive(cx, cy, r, limit), "({cx}, {cy}) r {r} limit {limit}");
                found += got as usize;
                tested += 1;
            }
            assert!(
                found > 100 && found < tested - 100,
                "{found} of {tested}: both answers are tested"
            );
        }
    }

    #[test]
    fn motion_prior_gradient_matches_its_cost() {
        // d(cost)/dδ = 2·g for the left perturbation, as for the residual terms; and H = JᵀWJ ≥ 0.
        let mut rng = Rng::new(5);
        let prior = MotionPrior {
            translation: 3.0,
            rotation: 0.2,
            ..Default::default()
        };
        for _ in 0..10 {
            let anchor = Pose::from_parts(
                Translation3::new(rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.5, 1.2)),
                exp_so3(&(rng.unit_vector() * rng.uniform(0.0, 2.0))),
            );
            let pose = left_perturb(
                &Vector6::new(
                    rng.uniform(-0.02, 0.02),
                    rng.uniform(-0.02, 0.02),
                    rng.uniform(-0.02, 0.02),
                    rng.uniform(-0.05, 0.05),
                    rng.uniform(-0.05, 0.05),
                    rng.uniform(-0.05, 0.05),
                ),
                &anchor,
            );
            let at = |p: &Pose| {
                let mut n = super::super::residuals::Normal::zero();
                add_motion_prior(&mut n, p, &anchor, &prior);
                n
            };
            let n0 = at(&pose);
            let mut num = Vector6::zeros();
            for k in 0..6 {
                let h = 1e-6;
                let mut xi = Vector6::zeros();
                xi[k] = h;
                let cp = at(&left_perturb(&xi, &pose)).cost;
                xi[k] = -h;
                let cm = at(&left_perturb(&xi, &pose)).cost;
                num[k] = (cp - cm) / (2.0 * h);
            }
            // The rotation part uses ∂ω/∂δ ≈ I (exact at the anchor): a few per cent off at 0.05 rad.
            let err = (num - n0.g * 2.0).norm() / num.norm();
            assert!(err < 0.05, "relative error {err}: {num:?} vs {:?}", n0.g * 2.0);
            assert!(n0.h.symmetric_eigen().eigenvalues.min() >= -1e-12);
        }
        // At the anchor: no cost, no gradient.
        let a = Pose::from_parts(Translation3::new(0.0, 0.0, 1.0), exp_so3(&Vector3::new(0.1, 0.2, 0.3)));
        let mut n = super::super::residuals::Normal::zero();
        add_motion_prior(&mut n, &a, &a, &prior);
        assert!(n.cost.abs() < 1e-15 && n.g.norm() < 1e-15);
    }
}
