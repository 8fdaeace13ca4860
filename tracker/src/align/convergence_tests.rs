//! End-to-end convergence of the optimizer on the analytic scene of [`super::synthetic`]: seeded 1 cm / 3°
//! perturbations of the true pose, reference rendered at the perturbed pose, query = the true-pose frame with a gain
//! and bias change, sensor noise, and (RGB-D) depth noise and holes.

use geometry::{Intrinsics, Pose};
use nalgebra::{Point3, Translation3, Vector3};

use super::synthetic::{Occluder, SyntheticImage, SyntheticScene};
use super::*;
use crate::features::{FeatureExtractor, GradientExtractor};
use crate::lie::testing::Rng;
use crate::lie::{exp_so3, pose_distance};

/// A YCB-Video-like camera at half resolution: fx ≠ fy, off-centre principal point.
pub(crate) fn camera() -> Intrinsics {
    Intrinsics {
        fx: 533.389,
        fy: 533.7435,
        cx: 156.2435,
        cy: 120.4055,
        width: 320,
        height: 240,
    }
}

pub(crate) struct Setup {
    pub k: Intrinsics,
    pub scene: SyntheticScene,
    pub gt: Pose,
    pub points: Vec<Point3<f64>>,
    pub frame: SyntheticImage,
}

pub(crate) fn setup(occluder: Option<Occluder>) -> Setup {
    let k = camera();
    let mut scene = SyntheticScene::new(Vector3::new(0.05, 0.035, 0.025), 5);
    scene.occluder = occluder;
    let gt = Pose::from_parts(
        Translation3::new(0.01, -0.005, 0.45),
        exp_so3(&Vector3::new(0.5, -0.6, 0.2)),
    );
    let points = scene.surface_points(0.004);
    let mut frame = scene.frame(&k, &gt);
    // Illumination change and sensor noise on the query; noise and 3 % holes in its depth.
    let mut rng = Rng::new(99);
    for (i, v) in frame.rgb.data.iter_mut().enumerate() {
        let gain = [0.8, 0.85, 0.9][i % 3];
        *v = (gain * *v + 0.05 + 0.005 * rng.normal() as f32).clamp(0.0, 1.0);
    }
    for d in frame.depth.data.iter_mut() {
        *d = if rng.uniform(0.0, 1.0) < 0.03 {
            0.0
        } else {
            *d + 0.0005 * rng.normal() as f32
        };
    }
    Setup {
        k,
        scene,
        gt,
        points,
        frame,
    }
}

/// `gt` moved by `dt` metres in a random direction and rotated by `dr` radians about the object centre.
pub(crate) fn perturb(rng: &mut Rng, gt: &Pose, dt: f64, dr: f64) -> Pose {
    let t = gt.translation.vector + rng.unit_vector() * dt;
    Pose::from_parts(Translation3::from(t), exp_so3(&(rng.unit_vector() * dr)) * gt.rotation)
}

pub(crate) struct Trials {
    pub errors: Vec<(f64, f64)>,
    pub reports: Vec<AlignReport>,
}

impl Trials {
    pub fn rate(&self, tol_t: f64, tol_r_deg: f64) -> f64 {
        let ok = self
            .errors
            .iter()
            .filter(|(t, r)| *t < tol_t && r.to_degrees() < tol_r_deg)
            .count();
        ok as f64 / self.errors.len() as f64
    }
    pub fn median_t(&self) -> f64 {
        let mut v: Vec<f64> = self.errors.iter().map(|e| e.0).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    }
}

pub(crate) fn run_trials(
    s: &Setup,
    extractor: &dyn FeatureExtractor,
    cfg: &AlignConfig,
    rgbd: bool,
    n: usize,
    seed: u64,
) -> Trials {
    let depth = rgbd.then(|| s.frame.depth.clone());
    let query = if cfg.query_roi_margin.is_some() {
        QueryFrame::without_features(s.frame.rgb.clone(), depth, s.k)
    } else {
        QueryFrame::new(&s.frame.rgb, depth, s.k, extractor)
    };
    run_trials_on(s, extractor, cfg, &query, n, seed)
}

/// [`run_trials`] against a given query frame.
fn run_trials_on(
    s: &Setup,
    extractor: &dyn FeatureExtractor,
    cfg: &AlignConfig,
    query: &QueryFrame,
    n: usize,
    seed: u64,
) -> Trials {
    let mut rng = Rng::new(seed);
    let mut out = Trials {
        errors: Vec::new(),
        reports: Vec::new(),
    };
    for _ in 0..n {
        let init = perturb(&mut rng, &s.gt, 0.01, 3f64.to_radians());
        let rep = refine(&s.scene, &s.points, extractor, query, &init, cfg).expect("refine");
        out.errors.push(pose_distance(&rep.pose, &s.gt));
        out.reports.push(rep.passes.last().expect("a pass").clone());
    }
    out
}

/// The errors of the starts [`run_trials`] draws for `n` and `seed` (translation m, rotation rad).
fn run_trials_start_errors(s: &Setup, n: usize, seed: u64) -> Vec<(f64, f64)> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| pose_distance(&perturb(&mut rng, &s.gt, 0.01, 3f64.to_radians()), &s.gt))
        .collect()
}

fn summary(name: &str, t: &Trials, tol_t: f64, tol_r: f64) -> f64 {
    let rate = t.rate(tol_t, tol_r);
    let worst_t = t.errors.iter().map(|e| e.0).fold(0.0, f64::max);
    let worst_r = t.errors.iter().map(|e| e.1).fold(0.0, f64::max).to_degrees();
    let iters: usize = t
        .reports
        .iter()
        .map(|r| r.levels.iter().map(|l| l.iterations).sum::<usize>())
        .sum();
    eprintln!(
        "{name}: {:.0}% within {:.1} mm / {:.2}°, median {:.3} mm, worst {:.3} mm / {:.3}°, mean iterations {:.1}",
        rate * 100.0,
        tol_t * 1e3,
        tol_r,
        t.median_t() * 1e3,
        worst_t * 1e3,
        worst_r,
        iters as f64 / t.errors.len() as f64
    );
    rate
}

#[test]
fn rgb_converges_from_1cm_3deg() {
    let s = setup(None);
    let cfg = AlignConfig::default();
    let t = run_trials(&s, &GradientExtractor::default(), &cfg, false, 100, 1);
    let rate = summary("RGB gradient", &t, 0.002, 0.2);
    assert!(rate >= 0.95, "RGB success rate {rate}");
}

#[test]
fn rgbd_converges_from_1cm_3deg() {
    let s = setup(None);
    let cfg = AlignConfig::default();
    let t = run_trials(&s, &GradientExtractor::default(), &cfg, true, 100, 2);
    let rate = summary("RGB-D gradient", &t, 0.001, 0.1);
    assert!(rate >= 0.95, "RGB-D success rate {rate}");
    assert!(t.reports.iter().all(|r| r.levels.iter().all(|l| l.valid_depth > 0)));
}

#[test]
fn coarse_step_tolerance_ends_the_coarse_levels_sooner_and_keeps_the_precision() {
    let s = setup(None);
    let ext = GradientExtractor::default();
    let run = |scale: f64, rgbd: bool| {
        let mut cfg = AlignConfig::default();
        cfg.lm.coarse_step_tol_scale = scale;
        cfg.passes = 1;
        run_trials(&s, &ext, &cfg, rgbd, 20, 11)
    };
    for rgbd in [false, true] {
        let (strict, loose) = (run(1.0, rgbd), run(30.0, rgbd));
        let coarse_iterations = |t: &Trials| -> usize {
            t.reports
                .iter()
                .map(|r| {
                    r.levels[..r.levels.len() - 1]
                        .iter()
                        .map(|l| l.iterations)
                        .sum::<usize>()
                })
                .sum()
        };
        let (a, b) = (coarse_iterations(&strict), coarse_iterations(&loose));
        assert!(b < a, "rgbd {rgbd}: coarse iterations {a} at scale 1, {b} at scale 30");
        // The finest level still settles to the unscaled tolerance: the same precision.
        let (tol_t, tol_r) = if rgbd { (0.001, 0.1) } else { (0.002, 0.2) };
        assert!(
            loose.rate(tol_t, tol_r) >= strict.rate(tol_t, tol_r) - 0.05,
            "rgbd {rgbd}: {} vs {}",
            loose.rate(tol_t, tol_r),
            strict.rate(tol_t, tol_r)
        );
        for r in &loose.reports {
            assert_eq!(r.levels.last().unwrap().termination, Termination::Step);
        }
    }
}

#[test]
fn iteration_cap_is_a_report_not_an_error() {
    let s = setup(None);
    let mut cfg = AlignConfig::default();
    cfg.lm.max_iterations = vec![1];
    cfg.passes = 1;
    let t = run_trials(&s, &GradientExtractor::default(), &cfg, false, 2, 3);
    for r in &t.reports {
        assert_eq!(r.termination, Termination::MaxIterations);
        assert!(r.levels.iter().all(|l| l.iterations == 1));
    }
}

#[test]
fn accumulate_is_the_same_for_any_thread_count_and_matches_one_sum() {
    // The chunked parallel sums: bit-identical on 1 and 3 threads, and equal (to rounding) to summing the points
    // one chunk at a time by hand.
    let s = setup(None);
    let ext = GradientExtractor::default();
    let query = QueryFrame::new(&s.frame.rgb, Some(s.frame.depth.clone()), s.k, &ext);
    let cfg = AlignConfig::default();
    let mut rng = Rng::new(62);
    let pose = perturb(&mut rng, &s.gt, 0.004, 1f64.to_radians());
    let view = s.scene.reference(&s.k, &pose, 12);
    let prep = PreparedReference::new(&view, &s.points, &ext, &cfg.masks);
    let w = prep.weights.clone();
    let level = prep.strides.len() - 1;
    let pts = super::residuals::participating(&prep, level, &w, 0.0);
    assert!(pts.len() > super::residuals::ACCUMULATE_CHUNK, "{} points", pts.len());
    let on = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| super::residuals::accumulate(&pose, &prep, &query, level, &pts, &w, &cfg, true, None))
    };
    let (a, b) = (on(1), on(3));
    assert_eq!((a.h, a.g, a.cost), (b.h, b.g, b.cost));
    assert_eq!((a.valid_features, a.valid_depth), (b.valid_features, b.valid_depth));
    // By hand: each chunk alone (a single chunk is summed sequentially), weighted back by its share of points.
    let n = pts.len() as f64;
    let (mut h, mut g, mut cost, mut nf) = (nalgebra::Matrix6::zeros(), nalgebra::Vector6::zeros(), 0.0, 0);
    for c in pts.chunks(super::residuals::ACCUMULATE_CHUNK) {
        let part = super::residuals::accumulate(&pose, &prep, &query, level, c, &w, &cfg, true, None);
        let share = c.len() as f64 / n;
        h += part.h * share;
        g += part.g * share;
        cost += part.cost * share;
        nf += part.valid_features;
    }
    assert_eq!(nf, a.valid_features);
    assert!((h - a.h).norm() <= 1e-12 * a.h.norm(), "H {h} vs {}", a.h);
    assert!((g - a.g).norm() <= 1e-12 * a.g.norm().max(1e-12), "g {g} vs {}", a.g);
    assert!((cost - a.cost).abs() <= 1e-12 * a.cost, "cost {cost} vs {}", a.cost);
}

/// The gradient tests' case: the synthetic scene with depth, a reference rendered at a pose perturbed by 4 mm / 1°
/// (seed `seed`) and prepared with `cfg`'s masks. Returns the set-up, its query, the pose and the reference.
fn gradient_case(cfg: &AlignConfig, seed: u64) -> (Setup, QueryFrame, Pose, PreparedReference) {
    let s = setup(None);
    let ext = GradientExtractor::default();
    let query = QueryFrame::new(&s.frame.rgb, Some(s.frame.depth.clone()), s.k, &ext);
    let mut rng = Rng::new(seed);
    let pose = perturb(&mut rng, &s.gt, 0.004, 1f64.to_radians());
    let view = s.scene.reference(&s.k, &pose, 12);
    let prep = PreparedReference::new(&view, &s.points, &ext, &cfg.masks);
    (s, query, pose, prep)
}

/// Central differences of `cost` over the six tangent directions, with steps small enough that few points change
/// bilinear cell (the cost is piecewise smooth).
fn numeric_pose_gradient(cost: impl Fn(&crate::lie::Tangent) -> f64) -> nalgebra::Vector6<f64> {
    let mut num = nalgebra::Vector6::zeros();
    for k in 0..6 {
        let h = if k < 3 { 1e-8 } else { 2e-8 };
        let mut xi = crate::lie::Tangent::zeros();
        xi[k] = h;
        let cp = cost(&xi);
        xi[k] = -h;
        num[k] = (cp - cost(&xi)) / (2.0 * h);
    }
    num
}

#[test]
fn cost_gradient_is_consistent_with_cost_incl_depth() {
    // d(cost)/dξ = 2·g for the IRLS gradient g (ρ' weights): checks residual/Jacobian scaling of both terms.
    let mut cfg = AlignConfig::default();
    cfg.depth.weight = 1.0;
    cfg.depth.coarse_weight = 1.0;
    // The exact derivative of the depth residual; `DepthGradient::Model` linearises with the model's surface
    // instead, which `model_depth_gradient_of_a_rendered_plane_matches_the_depth_maps_own` checks.
    cfg.depth.gradient = DepthGradient::Query;
    let (_s, query, pose, prep) = gradient_case(&cfg, 61);
    let w = prep.weights.clone();
    // Cauchy (α = 0) on every level, then a redescending cost on every level (`feature_robust_alpha`).
    let mut redescending = cfg.clone();
    redescending.feature_robust_alpha = -2.0;
    redescending.feature_robust_alpha_levels = prep.strides.len();
    for (cfg, level) in [&cfg, &redescending]
        .into_iter()
        .flat_map(|c| (0..prep.strides.len()).map(move |l| (c, l)))
    {
        let pts = super::residuals::participating(&prep, level, &w, 0.0);
        let at = |xi: &crate::lie::Tangent| {
            let p = crate::lie::left_perturb(xi, &pose);
            super::residuals::accumulate(&p, &prep, &query, level, &pts, &w, cfg, true, None)
        };
        let n0 = at(&crate::lie::Tangent::zeros());
        assert!(n0.valid_depth > 100);
        let num = numeric_pose_gradient(|xi| at(xi).cost);
        let err = (num - n0.g * 2.0).norm() / num.norm();
        assert!(
            err < 1e-3,
            "level {level}: relative error {err}: {num:?} vs {:?}",
            n0.g * 2.0
        );
    }
}

/// 30 trials (seed 4) in front of a flat box about 5 cm before the object hiding about a quarter of it (its left
/// part), with a mask switched on and off by `set`: `(setup, trials on, trials off)`.
/// A slab in front of the left part of the synthetic box (about a quarter of its visible points behind it).
fn left_slab() -> Occluder {
    Occluder {
        min: Vector3::new(-0.2, -0.2, 0.37),
        max: Vector3::new(-0.02, 0.2, 0.38),
    }
}

fn occluded_on_off(rgbd: bool, set: impl Fn(&mut AlignConfig, bool)) -> (Setup, Trials, Trials) {
    let s = setup(Some(left_slab()));
    let ext = GradientExtractor::default();
    let (mut on, mut off) = (AlignConfig::default(), AlignConfig::default());
    set(&mut on, true);
    set(&mut off, false);
    let t_on = run_trials(&s, &ext, &on, rgbd, 30, 4);
    let t_off = run_trials(&s, &ext, &off, rgbd, 30, 4);
    (s, t_on, t_off)
}

#[test]
fn occlusion_mask_helps_with_an_occluder() {
    let (_, t_on, t_off) = occluded_on_off(true, |c, on| c.masks.occlusion = on);
    let r_on = summary("RGB-D occluded, mask on", &t_on, 0.001, 0.1);
    let r_off = summary("RGB-D occluded, mask off", &t_off, 0.001, 0.1);
    assert!(
        t_on.reports.iter().all(|r| r.points_occluded > 50),
        "the mask must actually remove points"
    );
    assert!(t_off.reports.iter().all(|r| r.points_occluded == 0));
    assert!(r_on >= 0.9 && r_on > r_off, "mask on {r_on}, off {r_off}");
}

#[test]
fn feature_outlier_mask_finds_an_occluder_without_depth() {
    // The occluder of the RGB-D test above, in RGB: no depth says where it is, the features must.
    let switch = |c: &mut AlignConfig, on: bool| c.masks.feature_outliers = on.then(FeatureOutliers::default);
    let (s, t_on, t_off) = occluded_on_off(false, switch);
    let ext = GradientExtractor::default();
    let mut on = AlignConfig::default();
    switch(&mut on, true);
    let r_on = summary("RGB occluded, feature outliers on", &t_on, 0.002, 0.2);
    let r_off = summary("RGB occluded, feature outliers off", &t_off, 0.002, 0.2);
    let removed = |t: &Trials| -> Vec<usize> {
        t.reports
            .iter()
            .map(|r| r.levels.last().and_then(|l| l.feature_outliers).unwrap_or(0))
            .collect()
    };
    // About a quarter of the visible points are behind the occluder.
    let visible = t_on.reports[0].points_visible;
    assert!(
        removed(&t_on).iter().all(|&n| n > visible / 10),
        "the mask must remove the occluded points: {:?} of {visible}",
        removed(&t_on)
    );
    assert!(t_off
        .reports
        .iter()
        .all(|r| r.levels.iter().all(|l| l.feature_outliers.is_none())));
    // The coarsest level runs without it (skip_levels 1).
    assert!(t_on.reports.iter().all(|r| r.levels[0].feature_outliers.is_none()));
    // Both converge; the occluder's texture pulls the unmasked estimate farther off.
    let (m_on, m_off) = (t_on.median_t(), t_off.median_t());
    assert!(
        r_on >= 0.9 && m_on < 0.9 * m_off,
        "mask on {r_on} ({m_on} m), off {r_off} ({m_off} m)"
    );
    // Without an occluder it leaves (almost) every point in.
    let clear = setup(None);
    let t_clear = run_trials(&clear, &ext, &on, false, 10, 5);
    let frac = t_clear
        .reports
        .iter()
        .map(|r| r.levels.last().and_then(|l| l.feature_outliers).unwrap_or(0) as f64 / r.points_visible as f64)
        .fold(0.0, f64::max);
    assert!(frac < 0.05, "unoccluded: at most {frac:.3} of the points left out");
    // With depth the depth's own occlusion mask applies instead.
    let t_rgbd = run_trials(&s, &ext, &on, true, 3, 4);
    assert!(t_rgbd
        .reports
        .iter()
        .all(|r| r.levels.iter().all(|l| l.feature_outliers.is_none())));
}

#[test]
fn other_objects_depth_masks_the_occluder_in_rgb() {
    // The occluder of the tests above, in RGB, but now another tracked object: its rendered depth (here the
    // scene's depth where the occluder is hit) comes with the frame as `occluder_depth`.
    let s = setup(Some(left_slab()));
    let mut clear_scene = s.scene.clone();
    clear_scene.occluder = None;
    let (with, without) = (s.scene.frame(&s.k, &s.gt).depth, clear_scene.frame(&s.k, &s.gt).depth);
    let mut occ = with.clone();
    for (o, c) in occ.data.iter_mut().zip(&without.data) {
        if !(*o > 0.0 && (*c == 0.0 || *o < *c - 1e-6)) {
            *o = 0.0;
        }
    }
    assert!(
        occ.data.iter().filter(|&&d| d > 0.0).count() > 1000,
        "the occluder covers part of the frame"
    );
    let ext = GradientExtractor::default();
    let cfg = AlignConfig::default();
    let plain = QueryFrame::new(&s.frame.rgb, None, s.k, &ext);
    let masked = QueryFrame::new(&s.frame.rgb, None, s.k, &ext).with_occluder_depth(Some(occ));
    let t_on = run_trials_on(&s, &ext, &cfg, &masked, 30, 4);
    let t_off = run_trials_on(&s, &ext, &cfg, &plain, 30, 4);
    let r_on = summary("RGB occluded, other object's depth", &t_on, 0.002, 0.2);
    let r_off = summary("RGB occluded, nothing masks it", &t_off, 0.002, 0.2);
    assert!(
        t_on.reports.iter().all(|r| r.points_occluded > 50),
        "the mask must remove the points behind the other object"
    );
    assert!(t_off.reports.iter().all(|r| r.points_occluded == 0));
    let (m_on, m_off) = (t_on.median_t(), t_off.median_t());
    assert!(
        r_on >= 0.9 && m_on < 0.9 * m_off,
        "masked {r_on} ({m_on} m), unmasked {r_off} ({m_off} m)"
    );
    // With the mask switched off the other object's depth is ignored too.
    let mut off = cfg.clone();
    off.masks.occlusion = false;
    let t = run_trials_on(&s, &ext, &off, &masked, 3, 4);
    assert!(t.reports.iter().all(|r| r.points_occluded == 0));
}

#[test]
fn query_mask_removes_the_background_and_keeps_convergence() {
    // The query mask (reference opacity at the previous pose, dilated): query pixels beyond the radius are black
    // before extraction, so the features there vanish; the textured background plane shows up unmasked.
    let s = setup(None);
    let ext = GradientExtractor::default();
    let query = QueryFrame::without_features(s.frame.rgb.clone(), None, s.k);
    let mut rng = Rng::new(8);
    let pose = perturb(&mut rng, &s.gt, 0.01, 3f64.to_radians());
    let mut cfg = AlignConfig::default();
    let corner_norm = |cfg: &AlignConfig| {
        let view = s.scene.reference(&s.k, &pose, 12);
        let (_, q) = super::refine::prepare_pass(view, &pose, &s.points, &ext, &query, cfg);
        let q = q.expect("a region-of-interest query");
        let fine = &q.features.levels.last().expect("a level").map;
        fine.pixel(2, 2).iter().map(|v| v * v).sum::<f32>().sqrt()
    };
    let unmasked = corner_norm(&cfg);
    cfg.masks.query_mask_radius = Some(16.0);
    let masked = corner_norm(&cfg);
    assert!(
        unmasked > 0.5 && masked == 0.0,
        "ROI corner feature norm {unmasked} unmasked, {masked} masked"
    );
    // With a radius covering the perturbation (1 cm ≈ 12 px here), RGB still converges.
    let t = run_trials(&s, &ext, &cfg, false, 30, 7);
    let rate = summary("RGB, query mask 16 px", &t, 0.002, 0.2);
    assert!(rate >= 0.95, "RGB with the query mask: {rate}");
}

#[test]
fn occlusion_test_relative_to_the_median_keeps_a_start_behind_the_object() {
    // A start 3 cm behind the object along the viewing ray: the object's own surface is "nearer by more than the
    // 2 cm threshold" everywhere. The plain test masks (nearly) every point; the median-relative one masks none.
    let s = setup(None);
    let ext = GradientExtractor::default();
    let ray = s.gt.translation.vector.normalize();
    let init = Pose::from_parts(Translation3::from(s.gt.translation.vector + ray * 0.03), s.gt.rotation);
    let query = QueryFrame::without_features(s.frame.rgb.clone(), Some(s.frame.depth.clone()), s.k);
    let run = |median: bool| {
        let mut cfg = AlignConfig::default();
        cfg.masks.occlusion_median = median;
        refine(&s.scene, &s.points, &ext, &query, &init, &cfg).expect("refine")
    };
    let (off, on) = (run(false), run(true));
    let frac = |r: &RefineReport| r.passes[0].points_occluded as f64 / r.passes[0].points_visible as f64;
    let (e_off, e_on) = (pose_distance(&off.pose, &s.gt), pose_distance(&on.pose, &s.gt));
    eprintln!(
        "3 cm behind: occluded {:.2} → {:.3} mm / {:.3}° (plain), {:.2} → {:.3} mm / {:.3}° (median)",
        frac(&off),
        e_off.0 * 1e3,
        e_off.1.to_degrees(),
        frac(&on),
        e_on.0 * 1e3,
        e_on.1.to_degrees()
    );
    assert!(frac(&off) > 0.5 && frac(&on) < 0.05);
    assert!(
        e_on.0 < 0.001 && e_on.1.to_degrees() < 0.1,
        "median-relative test: {e_on:?}"
    );
}

#[test]
fn occlusion_skip_levels_switches_the_mask_off_at_the_coarsest_levels() {
    let occ = Occluder {
        min: Vector3::new(-0.2, -0.2, 0.37),
        max: Vector3::new(-0.02, 0.2, 0.38),
    };
    let s = setup(Some(occ));
    let ext = GradientExtractor::default();
    let query = QueryFrame::without_features(s.frame.rgb.clone(), Some(s.frame.depth.clone()), s.k);
    let init = perturb(&mut Rng::new(12), &s.gt, 0.01, 3f64.to_radians());
    let run = |f: &dyn Fn(&mut AlignConfig)| {
        let mut cfg = AlignConfig {
            passes: 1,
            ..Default::default()
        };
        f(&mut cfg);
        refine(&s.scene, &s.points, &ext, &query, &init, &cfg)
            .expect("refine")
            .pose
    };
    let all_skipped = run(&|c| c.masks.occlusion_skip_levels = 3);
    let off = run(&|c| c.masks.occlusion = false);
    let on = run(&|c| c.masks.occlusion_skip_levels = 0);
    let coarse_skipped = run(&|c| c.masks.occlusion_skip_levels = 1);
    assert_eq!(all_skipped, off);
    assert_ne!(on, off);
    assert_ne!(coarse_skipped, on);
    assert_ne!(coarse_skipped, off);
}

#[test]
fn ablation_depth_like_a_feature_is_less_precise() {
    // The paper's ablation: without ∂z/∂ξ the depth residual compares against the reference's rendered depth,
    // which was rendered at the (wrong) initial pose, so it pulls the estimate back towards it.
    let s = setup(None);
    let ext = GradientExtractor::default();
    let full = AlignConfig::default();
    let mut ablated = full.clone();
    ablated.depth.depth_jacobian = false;
    let t_full = run_trials(&s, &ext, &full, true, 20, 5);
    let t_abl = run_trials(&s, &ext, &ablated, true, 20, 5);
    let r_full = summary("RGB-D eq. 5", &t_full, 0.001, 0.1);
    let r_abl = summary("RGB-D depth_jacobian = false", &t_abl, 0.001, 0.1);
    assert!(t_abl.median_t() > t_full.median_t() && r_abl <= r_full);
}

/// `s`'s frame with its depth replaced by the clean depth plus structured-light-like noise: a Gaussian draw of
/// `sigma` metres per 2×2 block, bilinearly interpolated between block centres (as `render_scripts/sensor.py`
/// does for the twins), fixed for the frame.
fn with_block_depth_noise(s: &mut Setup, sigma: f64, seed: u64) {
    let clean = s.scene.frame(&s.k, &s.gt).depth;
    let (w, h) = (clean.width, clean.height);
    let (bw, bh) = (w / 2 + 2, h / 2 + 2);
    let mut rng = Rng::new(seed);
    let grid: Vec<f64> = (0..bw * bh).map(|_| sigma * rng.normal()).collect();
    for y in 0..h {
        for x in 0..w {
            let z = clean.pixel(x, y)[0];
            if z <= 0.0 {
                s.frame.depth.pixel_mut(x, y)[0] = 0.0;
                continue;
            }
            // block centres at 0.5 + 2i
            let (gx, gy) = ((x as f64 - 0.5) / 2.0 + 0.5, (y as f64 - 0.5) / 2.0 + 0.5);
            let (ix, iy) = (gx.floor() as usize, gy.floor() as usize);
            let (a, b) = (gx - ix as f64, gy - iy as f64);
            let g = |i: usize, j: usize| grid[j.min(bh - 1) * bw + i.min(bw - 1)];
            let n = (1.0 - b) * ((1.0 - a) * g(ix, iy) + a * g(ix + 1, iy))
                + b * ((1.0 - a) * g(ix, iy + 1) + a * g(ix + 1, iy + 1));
            s.frame.depth.pixel_mut(x, y)[0] = z + n as f32;
        }
    }
}

#[test]
fn model_depth_gradient_is_more_precise_under_block_depth_noise() {
    // Structured-light depth noise (2 mm per 2×2 block, fixed per frame): the sensor map's own gradient carries
    // that noise into the depth Jacobian, correlated with the residual's; the model's surface gradient does not.
    // Without noise both give the same estimate.
    let ext = GradientExtractor::default();
    let mut query = AlignConfig::default();
    query.depth.gradient = DepthGradient::Query;
    let mut model = query.clone();
    model.depth.gradient = DepthGradient::Model;
    let (mut eq, mut em) = (Vec::new(), Vec::new());
    for seed in 0..8 {
        let mut s = setup(None);
        with_block_depth_noise(&mut s, 0.002, 100 + seed);
        let tq = run_trials(&s, &ext, &query, true, 4, 8 + seed);
        let tm = run_trials(&s, &ext, &model, true, 4, 8 + seed);
        eprintln!(
            "noise draw {seed}: query {:.4}°, model {:.4}°",
            tq.errors.iter().map(|e| e.1.to_degrees()).sum::<f64>() / 4.0,
            tm.errors.iter().map(|e| e.1.to_degrees()).sum::<f64>() / 4.0
        );
        eq.extend(tq.errors);
        em.extend(tm.errors);
    }
    let rms = |v: &[(f64, f64)]| (v.iter().map(|e| e.1.to_degrees().powi(2)).sum::<f64>() / v.len() as f64).sqrt();
    let (rq, rm) = (rms(&eq), rms(&em));
    eprintln!("rms rotation error: query {rq:.4}°, model {rm:.4}°");
    assert!(rm < rq, "model gradient {rm:.4}° vs query gradient {rq:.4}°");
}

#[test]
fn ablation_raw_rgb_features_under_illumination_change() {
    let s = setup(None);
    let cfg = AlignConfig::default();
    let t_rgb = run_trials(&s, &crate::features::RgbExtractor::default(), &cfg, false, 20, 6);
    let t_grad = run_trials(&s, &GradientExtractor::default(), &cfg, false, 20, 6);
    let r_rgb = summary("RGB, raw colour features", &t_rgb, 0.002, 0.2);
    let r_grad = summary("RGB, gradient features", &t_grad, 0.002, 0.2);
    assert!(r_grad >= r_rgb);
}

/// The measurement behind the cache defaults: one render–align pass (what a cache hit amounts to) from a
/// reference rendered `dt`/`dr` away from the truth.
#[test]
fn single_pass_precision_vs_reference_offset() {
    let s = setup(None);
    let ext = GradientExtractor::default();
    let cfg = AlignConfig {
        passes: 1,
        ..AlignConfig::default()
    };
    let cache = super::CacheConfig::default();
    let mut at_default = (0.0, 0.0);
    let mut at_depth_default = 0.0;
    for (dt, dr_deg) in [
        (0.001, 0.25),
        (cache.max_translation, cache.max_rotation.to_degrees()),
        (0.005, 1.0),
        (cache.depth_max_translation, cache.depth_max_rotation.to_degrees()),
        (0.01, 3.0),
    ] {
        let mut rates = [0.0; 2];
        let mut worst = [(0.0f64, 0.0f64); 2];
        for (j, rgbd) in [false, true].into_iter().enumerate() {
            let depth = rgbd.then(|| s.frame.depth.clone());
            let query = QueryFrame::without_features(s.frame.rgb.clone(), depth, s.k);
            let mut rng = Rng::new(7);
            let mut t = Trials {
                errors: Vec::new(),
                reports: Vec::new(),
            };
            for _ in 0..20 {
                let init = perturb(&mut rng, &s.gt, dt, dr_deg.to_radians());
                let rep = refine(&s.scene, &s.points, &ext, &query, &init, &cfg).expect("refine");
                t.errors.push(pose_distance(&rep.pose, &s.gt));
            }
            rates[j] = if rgbd { t.rate(0.001, 0.1) } else { t.rate(0.002, 0.2) };
            worst[j] = t
                .errors
                .iter()
                .fold((0.0, 0.0), |(a, b), e| (e.0.max(a), e.1.to_degrees().max(b)));
        }
        eprintln!(
            "reference {:.1} mm / {:.2}° off, one pass: RGB {:.0}% (2 mm/0.2°; worst {:.2} mm / {:.3}°), RGB-D {:.0}% (1 mm/0.1°; worst {:.2} mm / {:.3}°)",
            dt * 1e3,
            dr_deg,
            rates[0] * 100.0,
            worst[0].0 * 1e3,
            worst[0].1,
            rates[1] * 100.0,
            worst[1].0 * 1e3,
            worst[1].1,
        );
        if dt == cache.max_translation {
            at_default = (rates[0], rates[1]);
        }
        if dt == cache.depth_max_translation {
            at_depth_default = rates[1];
        }
    }
    assert!(
        at_default.0 >= 0.95 && at_default.1 >= 0.95,
        "at the default cache thresholds: {at_default:?}"
    );
    assert!(
        at_depth_default >= 0.95,
        "RGB-D at the default depth thresholds: {at_depth_default}"
    );
}

/// Per-stage timings at 640×480 (YCB-Video camera), RGB and RGB-D, cache off and on, over a short track.
/// Run with `cargo nextest run -p tracker bench_track --run-ignored only --no-capture` (add `--release` for numbers
/// worth reporting).
#[test]
#[ignore]
fn bench_track_640x480() {
    use std::time::Instant;
    let k = Intrinsics::YCBV_UW;
    let scene = SyntheticScene::new(Vector3::new(0.05, 0.035, 0.025), 5);
    let points = scene.surface_points(0.004);
    let ext = GradientExtractor::default();
    let cfg = AlignConfig::default();
    let frames = 10;
    let pose_at = |i: usize| {
        Pose::from_parts(
            Translation3::new(0.01 + 0.0005 * i as f64, -0.005, 0.7),
            exp_so3(&Vector3::new(0.5, -0.6 + 0.002 * i as f64, 0.2)),
        )
    };
    let images: Vec<SyntheticImage> = (0..frames).map(|i| scene.frame(&k, &pose_at(i))).collect();
    for rgbd in [false, true] {
        for cached in [false, true] {
            let cache = super::CachedRenderer::new(scene.clone(), super::CacheConfig::default());
            let renderer: &dyn ReferenceRenderer = if cached { &cache } else { &scene };
            let (mut feat, mut render, mut prep, mut opt, mut total) = (0.0, 0.0, 0.0, 0.0, 0.0);
            let mut pose = pose_at(0);
            let mut worst: f64 = 0.0;
            for (i, img) in images.iter().enumerate() {
                let t0 = Instant::now();
                let query = QueryFrame::without_features(img.rgb.clone(), rgbd.then(|| img.depth.clone()), k);
                let rep = refine(renderer, &points, &ext, &query, &pose, &cfg).expect("refine");
                total += t0.elapsed().as_secs_f64();
                feat += query.extract_seconds + rep.query_features_seconds;
                render += rep.render_seconds;
                prep += rep.reference_features_seconds;
                opt += rep.align_seconds;
                pose = rep.pose;
                worst = worst.max(pose_distance(&pose, &pose_at(i)).0);
            }
            let n = frames as f64;
            eprintln!(
                "{} cache {}: {:.1} fps; per frame ms: query features {:.1}, render {:.1}, reference prep {:.1}, LM {:.1}; hit rate {:.2}; worst error {:.2} mm",
                if rgbd { "RGB-D" } else { "RGB  " },
                if cached { "on " } else { "off" },
                n / total,
                feat / n * 1e3,
                render / n * 1e3,
                prep / n * 1e3,
                opt / n * 1e3,
                cache.stats().hit_rate(),
                worst * 1e3
            );
        }
    }
}

#[test]
fn coarse_motion_prior_keeps_rgb_convergence_and_leaves_rgbd_alone() {
    // On the coarse levels only, the prior leaves the finest level free to reach the optimum from the usual
    // starts; with a depth term it is not applied at all.
    let s = setup(None);
    let cfg = AlignConfig::default();
    assert_eq!(cfg.motion_prior, Some(MotionPrior::default()));
    let ext = GradientExtractor::default();
    let rgb = run_trials(&s, &ext, &cfg, false, 40, 1);
    let r_rgb = summary("RGB with the coarse motion prior", &rgb, 0.002, 0.2);
    assert!(r_rgb >= 0.95, "RGB {r_rgb}");
    let mut off = cfg.clone();
    off.motion_prior = None;
    let rgb_off = run_trials(&s, &ext, &off, false, 10, 3);
    let rgb_on = run_trials(&s, &ext, &cfg, false, 10, 3);
    assert_ne!(rgb_on.errors, rgb_off.errors, "the prior acts in RGB");
    let rgbd_on = run_trials(&s, &ext, &cfg, true, 10, 2);
    let rgbd_off = run_trials(&s, &ext, &off, true, 10, 2);
    assert_eq!(rgbd_on.errors, rgbd_off.errors, "no coarse prior with a depth term");
}

#[test]
fn the_frame_motion_prior_acts_in_both_modes_and_holds_the_start_when_heavy() {
    // The tracker's prior covers every level and both modes; a very heavy one keeps the estimate at its start.
    let s = setup(None);
    let cfg = AlignConfig {
        motion_prior: Some(MotionPrior::per_frame()),
        ..AlignConfig::default()
    };
    let ext = GradientExtractor::default();
    let mut off = cfg.clone();
    off.motion_prior = None;
    for depth in [false, true] {
        let on = run_trials(&s, &ext, &cfg, depth, 6, 4);
        let free = run_trials(&s, &ext, &off, depth, 6, 4);
        assert_ne!(on.errors, free.errors, "the prior acts (depth {depth})");
    }
    let mut heavy = cfg.clone();
    heavy.motion_prior = Some(MotionPrior {
        translation: 1e6,
        rotation: 1e6,
        all_levels: true,
    });
    let held = run_trials(&s, &ext, &heavy, true, 6, 4);
    let start = run_trials_start_errors(&s, 6, 4);
    for (h, st) in held.errors.iter().zip(&start) {
        assert!(
            (h.0 - st.0).abs() < 1e-3 && (h.1 - st.1).abs() < 1e-3,
            "held {h:?} vs start {st:?}"
        );
    }
}

#[test]
fn cost_gradient_is_consistent_with_cost_with_the_feature_range() {
    // With the features' range offset δ (`depth.free_feature_range`): d(cost)/dξ = 2·g and d(cost)/dδ = 2·g_δ, at
    // δ ≠ 0; at δ = 0 the pose part equals the plain accumulation's.
    let mut cfg = AlignConfig::default();
    cfg.depth.gradient = DepthGradient::Query;
    cfg.depth.free_feature_range = true;
    let (_s, query, pose, prep) = gradient_case(&cfg, 63);
    let w = prep.weights.clone();
    let dir = pose.translation.vector.normalize();
    let level = prep.strides.len() - 1;
    let pts = super::residuals::participating(&prep, level, &w, 0.0);
    let at = |xi: &crate::lie::Tangent, offset: f64| {
        let p = crate::lie::left_perturb(xi, &pose);
        let rn = super::residuals::RangeNuisance { dir, offset };
        super::residuals::accumulate(&p, &prep, &query, level, &pts, &w, &cfg, true, Some(rn))
    };
    let zero = crate::lie::Tangent::zeros();
    let plain = super::residuals::accumulate(&pose, &prep, &query, level, &pts, &w, &cfg, true, None);
    let n00 = at(&zero, 0.0);
    assert!((n00.g - plain.g).norm() <= 1e-9 * plain.g.norm() && (n00.cost - plain.cost).abs() < 1e-12);
    let d0 = 0.002;
    let n0 = at(&zero, d0);
    assert!(n0.h_dd > 0.0);
    let num = numeric_pose_gradient(|xi| at(xi, d0).cost);
    let err = (num - n0.g * 2.0).norm() / num.norm();
    assert!(err < 1e-3, "pose: relative error {err}: {num:?} vs {:?}", n0.g * 2.0);
    let h = 1e-8;
    let num_d = (at(&zero, d0 + h).cost - at(&zero, d0 - h).cost) / (2.0 * h);
    let err = (num_d - 2.0 * n0.g_d).abs() / num_d.abs();
    assert!(err < 1e-3, "δ: relative error {err}: {num_d} vs {}", 2.0 * n0.g_d);
}

/// The synthetic scene's reference rendered as a picture shrunk by `shrink` about the object's projected centre
/// (while claiming the true camera): a template with a scale error, as a NeRF's.
struct ShrunkTemplate<'a> {
    scene: &'a SyntheticScene,
    shrink: f64,
}

impl ReferenceRenderer for ShrunkTemplate<'_> {
    fn render(&self, k: &Intrinsics, t_cam_obj: &Pose) -> Result<ReferenceView, RenderError> {
        let c = crate::lie::camera::project(k, &Point3::from(t_cam_obj.translation.vector))
            .ok_or_else(|| RenderError("behind the camera".into()))?;
        let s = 1.0 - self.shrink;
        let shrunk = Intrinsics {
            fx: k.fx * s,
            fy: k.fy * s,
            cx: k.cx * s + (1.0 - s) * c.x,
            cy: k.cy * s + (1.0 - s) * c.y,
            ..*k
        };
        let mut view = self.scene.reference(&shrunk, t_cam_obj, 12);
        view.k = *k;
        Ok(view)
    }
}

#[test]
fn feature_range_absorbs_a_template_scale_error_in_rgbd() {
    // A template 0.6 % too small makes the features see the object 0.6 % nearer (2.7 mm at 0.45 m) while the depth
    // sees it where it is. Sharing the range, the two disagree and the pose pays with a rotation; with the
    // features' own range, the offset δ takes the template's error (negative: nearer) and the rotation stays.
    let s = setup(None);
    let ext = GradientExtractor::default();
    let query = QueryFrame::new(&s.frame.rgb, Some(s.frame.depth.clone()), s.k, &ext);
    let template = ShrunkTemplate {
        scene: &s.scene,
        shrink: 0.006,
    };
    let mut shared = AlignConfig::default();
    shared.depth.weight = 0.03;
    let mut free = shared.clone();
    free.depth.free_feature_range = true;
    let mut rng = Rng::new(64);
    let (mut rot_shared, mut rot_free, mut t_free, mut offsets) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for _ in 0..6 {
        let init = perturb(&mut rng, &s.gt, 0.005, 1.5f64.to_radians());
        let a = refine(&template, &s.points, &ext, &query, &init, &shared).unwrap();
        let b = refine(&template, &s.points, &ext, &query, &init, &free).unwrap();
        rot_shared.push(pose_distance(&a.pose, &s.gt).1.to_degrees());
        let (t, r) = pose_distance(&b.pose, &s.gt);
        rot_free.push(r.to_degrees());
        t_free.push(t);
        let finest = b.passes.last().unwrap().levels.last().unwrap();
        offsets.push(finest.feature_range_m.expect("the finest level frees the range"));
        assert!(b.passes.iter().all(|p| p.levels[..p.levels.len() - 1]
            .iter()
            .all(|l| l.feature_range_m.is_none())));
        assert!(a
            .passes
            .iter()
            .all(|p| p.levels.iter().all(|l| l.feature_range_m.is_none())));
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (rs, rf, tf, off) = (
        med(&mut rot_shared),
        med(&mut rot_free),
        med(&mut t_free),
        med(&mut offsets),
    );
    eprintln!(
        "rotation error: shared {rs:.3}°, free {rf:.3}° ({:.2} mm); offset {:.2} mm",
        tf * 1e3,
        off * 1e3
    );
    assert!(
        rs > 0.25,
        "sharing the range, the template's scale costs a rotation: {rs}°"
    );
    assert!(
        rf < 0.15 && rf < 0.5 * rs,
        "the features' own range keeps the rotation: {rf}° vs {rs}°"
    );
    assert!(tf < 0.3e-3, "translation {tf}");
    assert!((off + 0.0027).abs() < 0.0012, "offset {off}");
}
