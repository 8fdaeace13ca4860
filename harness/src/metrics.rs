//! Pose-error metrics: small pure functions, one argument order `(estimate, ground truth, …)`.
//!
//! Definitions (units in each doc): ADD and ADD-S follow Hinterstoisser et al. (ACCV 2012) as used by PoseCNN
//! (Xiang et al., RSS 2018) and bop_toolkit (`pose_error.add`, `pose_error.adi`); the area under the accuracy
//! curve follows PoseCNN's VOCap over 0–10 cm; rotation and translation errors follow bop_toolkit (`re`, `te`).
//! The 2D reprojection error PRJ is the mean image distance of the evaluation points at the two poses (bop_toolkit
//! `proj`, the tracking benchmarks' PRJ), with its AUC over 0–10 px by the same [`auc`].
//! Jitter is ours: the RMS of the frame-to-frame second difference of the pose error, which is zero for an
//! error that is constant or drifts linearly and grows with frame-to-frame shake.

use geometry::Pose;
use nalgebra::{Point3, Rotation3, Vector3};

/// ADD: mean distance between the model points moved by the estimate and by the ground truth, metres.
/// Defined as 0 for an empty point set.
pub fn add(est: &Pose, gt: &Pose, points: &[Point3<f64>]) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    points.iter().map(|p| (est * p - gt * p).norm()).sum::<f64>() / points.len() as f64
}

/// The model points in a spatial tree (an R*-tree: exact nearest neighbours, robust to the many repeated
/// coordinates of lattice-like point sets), built once per object for [`adds`].
pub struct PointTree {
    tree: rstar::RTree<[f64; 3]>,
    points: Vec<Point3<f64>>,
}

impl PointTree {
    /// Builds the tree over the model points (object frame, metres).
    pub fn new(points: &[Point3<f64>]) -> Self {
        let coords: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        PointTree {
            tree: rstar::RTree::bulk_load(coords),
            points: points.to_vec(),
        }
    }
    /// The model points.
    pub fn points(&self) -> &[Point3<f64>] {
        &self.points
    }
}

/// ADD-S (a.k.a. ADI): mean over the ground-truth-moved points of the distance to the *nearest* estimate-moved
/// point, metres. Computed in the object frame — min_j ‖T_gt p_i − T_est p_j‖ = min_j ‖T_est⁻¹ T_gt p_i − p_j‖ —
/// so one tree of the model points serves every frame. 0 for an empty point set.
pub fn adds(est: &Pose, gt: &Pose, tree: &PointTree) -> f64 {
    if tree.points.is_empty() {
        return 0.0;
    }
    let rel = est.inverse() * gt;
    let sum: f64 = tree
        .points
        .iter()
        .map(|p| {
            let q = rel * p;
            let n = tree
                .tree
                .nearest_neighbor(&[q.x, q.y, q.z])
                .expect("the tree is not empty");
            ((n[0] - q.x).powi(2) + (n[1] - q.y).powi(2) + (n[2] - q.z).powi(2)).sqrt()
        })
        .sum();
    sum / tree.points.len() as f64
}

/// PRJ: mean over `points` of the image distance between the point projected at the estimate and at the ground
/// truth, pixels (bop_toolkit `pose_error.proj`). Infinite when a point is at or behind the camera plane at
/// either pose (no projection); 0 for an empty point set.
pub fn prj_px(est: &Pose, gt: &Pose, points: &[Point3<f64>], k: &geometry::Intrinsics) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let mut sum = 0.0;
    for p in points {
        match (k.project(&(est * p)), k.project(&(gt * p))) {
            (Some(a), Some(b)) => sum += ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt(),
            _ => return f64::INFINITY,
        }
    }
    sum / points.len() as f64
}

/// Upper end of the PRJ accuracy curve whose area is PRJ-AUC, pixels.
pub const PRJ_AUC_MAX_PX: f64 = 10.0;

/// Rotation error: the angle of `R_est R_gtᵀ`, degrees, in [0, 180].
pub fn rotation_error_deg(est: &Pose, gt: &Pose) -> f64 {
    let r = est.rotation.matrix() * gt.rotation.matrix().transpose();
    let c = ((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
    c.acos().to_degrees()
}

/// Translation error ‖t_est − t_gt‖, metres.
pub fn translation_error_m(est: &Pose, gt: &Pose) -> f64 {
    (est.translation.vector - gt.translation.vector).norm()
}

/// A pose error split along and across the viewing ray of the ground truth (the camera-frame direction to the
/// object's origin): RGB observes distance along the ray and rotation about it least well, depth the rotation about
/// it (see `results/basin_notes.md`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RayErrors {
    /// Translation error along the ray, mm (+ = estimate too far).
    pub along_ray_mm: f64,
    /// Translation error across the ray, mm (norm).
    pub across_ray_mm: f64,
    /// Rotation error about the ray, degrees (signed, right-handed about the ray away from the camera): the
    /// component of the camera-frame rotation vector of `R_est R_gtᵀ` along the ray.
    pub about_ray_deg: f64,
    /// Rotation error about axes across the ray, degrees (norm of the rest of that rotation vector).
    pub across_ray_deg: f64,
}

/// [`RayErrors`] of `est` against `gt`. With the object at the camera centre (no ray) everything counts as across.
pub fn ray_errors(est: &Pose, gt: &Pose) -> RayErrors {
    let t = gt.translation.vector;
    let ray = if t.norm() > 0.0 { t / t.norm() } else { Vector3::zeros() };
    let dt = (est.translation.vector - t) * 1000.0;
    let along = dt.dot(&ray);
    let w = (est.rotation * gt.rotation.inverse())
        .scaled_axis()
        .map(f64::to_degrees);
    let about = w.dot(&ray);
    RayErrors {
        along_ray_mm: along,
        across_ray_mm: (dt - ray * along).norm(),
        about_ray_deg: about,
        across_ray_deg: (w - ray * about).norm(),
    }
}

/// Fraction of `errors` strictly below `threshold` (same unit). Every entry counts in the denominator — a
/// failed frame must be passed as `f64::INFINITY`, not dropped. 0 for an empty slice.
pub fn fraction_below(errors: &[f64], threshold: f64) -> f64 {
    if errors.is_empty() {
        return 0.0;
    }
    errors.iter().filter(|e| **e < threshold).count() as f64 / errors.len() as f64
}

/// Area under the accuracy–threshold curve for thresholds 0..`max_m` (PoseCNN's VOCap with max 0.1 m),
/// normalised to [0, 1]: (1/max) ∫₀^max fraction(error ≤ τ) dτ. Non-finite errors count as failures.
pub fn auc(errors_m: &[f64], max_m: f64) -> f64 {
    if errors_m.is_empty() || max_m <= 0.0 {
        return 0.0;
    }
    let mut d: Vec<f64> = errors_m
        .iter()
        .copied()
        .filter(|e| e.is_finite() && *e < max_m)
        .collect();
    d.sort_by(|a, b| a.total_cmp(b));
    let n = errors_m.len() as f64;
    // accuracy is the step function k/n on [d_k, d_{k+1}), with d_{K+1} = max
    let mut area = 0.0;
    for (k, dk) in d.iter().enumerate() {
        let next = d.get(k + 1).copied().unwrap_or(max_m);
        area += (next - dk) * (k + 1) as f64 / n;
    }
    area / max_m
}

/// The pose error of one frame as a translation vector (metres) and a rotation vector (radians, axis·angle of
/// `R_est R_gtᵀ`), the signals whose second difference [`jitter`] measures.
pub fn error_vectors(est: &Pose, gt: &Pose) -> (Vector3<f64>, Vector3<f64>) {
    let dt = est.translation.vector - gt.translation.vector;
    let r = Rotation3::from_matrix_unchecked(est.rotation.matrix() * gt.rotation.matrix().transpose());
    (dt, r.scaled_axis())
}

/// Jitter of a contiguous run of frames: `(mm, degrees)` = RMS over t of ‖e(t+1) − 2e(t) + e(t−1)‖ for the
/// translation and rotation error vectors. Runs shorter than 3 frames give `(0, 0)`. Call it per contiguous
/// segment (a relocalisation breaks continuity).
pub fn jitter(errors: &[(Vector3<f64>, Vector3<f64>)]) -> (f64, f64) {
    if errors.len() < 3 {
        return (0.0, 0.0);
    }
    let (mut st, mut sr) = (0.0, 0.0);
    for w in errors.windows(3) {
        st += (w[2].0 - 2.0 * w[1].0 + w[0].0).norm_squared();
        sr += (w[2].1 - 2.0 * w[1].1 + w[0].1).norm_squared();
    }
    let n = (errors.len() - 2) as f64;
    ((st / n).sqrt() * 1000.0, (sr / n).sqrt().to_degrees())
}

/// Jitter pooled over several contiguous runs (`(mm, degrees)`): the RMS of every second difference of every run
/// of at least 3 frames, each run weighted by its number of second differences; `(0, 0)` when no run has 3
/// frames. A relocalisation or a gap in the frame numbers is where one run ends and the next begins.
pub fn pooled_jitter<R: AsRef<[(Vector3<f64>, Vector3<f64>)]>>(runs: &[R]) -> (f64, f64) {
    let (mut sq_t, mut sq_r, mut n) = (0.0, 0.0, 0usize);
    for run in runs.iter().map(AsRef::as_ref).filter(|r| r.len() >= 3) {
        let (jt, jr) = jitter(run);
        let k = run.len() - 2;
        sq_t += jt * jt * k as f64;
        sq_r += jr * jr * k as f64;
        n += k;
    }
    match n {
        0 => (0.0, 0.0),
        _ => ((sq_t / n as f64).sqrt(), (sq_r / n as f64).sqrt()),
    }
}

/// Median of `values`, the mean of the middle two for an even count; `NaN` when empty. Infinite values (failed
/// frames) count like any other.
pub fn median(values: impl IntoIterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = values.into_iter().collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::{pose_from_quat, pose_from_rt};
    use nalgebra::Matrix3;

    fn tr(x: f64, y: f64, z: f64) -> Pose {
        pose_from_rt(Matrix3::identity(), Vector3::new(x, y, z))
    }

    #[test]
    fn ray_errors_split_a_known_error_along_and_across_the_viewing_ray() {
        let gt = pose_from_rt(
            *Rotation3::from_euler_angles(0.3, -0.2, 0.5).matrix(),
            Vector3::new(0.1, -0.05, 0.8),
        );
        let ray = gt.translation.vector.normalize();
        let perp = ray.cross(&Vector3::x()).normalize();
        let rot = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(ray), 0.3f64.to_radians())
            * Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(perp), 0.1f64.to_radians());
        let est = pose_from_rt(
            *(rot * gt.rotation).matrix(),
            gt.translation.vector + ray * 0.002 - perp * 0.001,
        );
        let e = ray_errors(&est, &gt);
        assert!((e.along_ray_mm - 2.0).abs() < 1e-9, "{e:?}");
        assert!((e.across_ray_mm - 1.0).abs() < 1e-9, "{e:?}");
        // the two rotations compose to first order: about 0.3° about the ray, 0.1° across it
        assert!((e.about_ray_deg - 0.3).abs() < 1e-3, "{e:?}");
        assert!((e.across_ray_deg - 0.1).abs() < 1e-3, "{e:?}");
        let e = ray_errors(&gt, &gt);
        assert_eq!(
            (e.along_ray_mm, e.across_ray_mm, e.about_ray_deg, e.across_ray_deg),
            (0.0, 0.0, 0.0, 0.0)
        );
        // the sign: too far is +
        let far = pose_from_rt(*gt.rotation.matrix(), gt.translation.vector * 1.01);
        assert!(ray_errors(&far, &gt).along_ray_mm > 0.0);
    }

    #[test]
    fn prj_by_hand() {
        let k = geometry::Intrinsics {
            fx: 1000.0,
            fy: 500.0,
            cx: 320.0,
            cy: 240.0,
            width: 640,
            height: 480,
        };
        let pts = [Point3::new(0.0, 0.0, 0.0), Point3::new(0.1, 0.0, 0.0)];
        // a 1 mm shift in x at 1 m is 1 px (fx 1000); in y 0.5 px (fy 500)
        let gt = tr(0.0, 0.0, 1.0);
        assert!((prj_px(&tr(0.001, 0.0, 1.0), &gt, &pts, &k) - 1.0).abs() < 1e-9);
        assert!((prj_px(&tr(0.0, 0.001, 1.0), &gt, &pts, &k) - 0.5).abs() < 1e-9);
        // along the ray to 2 m: the origin stays at the principal point, the other point moves 100 -> 50 px
        assert!((prj_px(&tr(0.0, 0.0, 2.0), &gt, &pts, &k) - 25.0).abs() < 1e-9);
        assert_eq!(prj_px(&gt, &gt, &pts, &k), 0.0);
        assert_eq!(prj_px(&tr(0.0, 0.0, -1.0), &gt, &pts, &k), f64::INFINITY);
        assert_eq!(prj_px(&gt, &gt, &[], &k), 0.0);
        // PRJ-AUC of 0 px, 5 px and a failure over 0–10 px: accuracy 1/3 on [0, 5), 2/3 on [5, 10)
        let a = auc(&[0.0, 5.0, f64::INFINITY], PRJ_AUC_MAX_PX);
        assert!((a - (5.0 / 3.0 + 5.0 * 2.0 / 3.0) / 10.0).abs() < 1e-12, "{a}");
    }

    #[test]
    fn add_and_adds_by_hand() {
        let pts = [Point3::new(1.0, 0.0, 0.0), Point3::new(-1.0, 0.0, 0.0)];
        // a pure 3 mm shift moves every point by 3 mm
        assert!((add(&tr(0.003, 0.0, 0.0), &tr(0.0, 0.0, 0.0), &pts) - 0.003).abs() < 1e-15);
        // a 180° turn about z swaps the two points: ADD = 2 (each moves by 2), ADD-S = 0 (the set is unchanged)
        let rz = pose_from_rt(
            Matrix3::new(-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0),
            Vector3::zeros(),
        );
        assert!((add(&rz, &tr(0.0, 0.0, 0.0), &pts) - 2.0).abs() < 1e-12);
        let tree = PointTree::new(&pts);
        assert!(adds(&rz, &tr(0.0, 0.0, 0.0), &tree).abs() < 1e-12);
        // ADD-S of a shift along y by 0.5: nearest distance is 0.5 for both points
        assert!((adds(&tr(0.0, 0.5, 0.0), &tr(0.0, 0.0, 0.0), &tree) - 0.5).abs() < 1e-12);
        assert_eq!(add(&rz, &rz, &[]), 0.0);
    }

    #[test]
    fn ground_truth_as_estimate_scores_perfectly() {
        let gt = pose_from_quat(0.7, 0.1, 0.6, -0.2, Vector3::new(0.1, -0.05, 0.9));
        let pts: Vec<Point3<f64>> = (0..50)
            .map(|i| Point3::new(i as f64 * 0.01, (i % 7) as f64 * 0.01, 0.02))
            .collect();
        assert!(add(&gt, &gt, &pts) < 1e-15);
        assert!(adds(&gt, &gt, &PointTree::new(&pts)) < 1e-15);
        assert!(rotation_error_deg(&gt, &gt) < 1e-6 && translation_error_m(&gt, &gt) == 0.0);
    }

    #[test]
    fn adds_on_a_lattice_with_repeated_coordinates() {
        // thousands of points sharing coordinate values (a lattice) must not trip the tree
        let pts: Vec<Point3<f64>> = (0..3000)
            .map(|i| Point3::new((i % 3) as f64 * 0.005, 0.015, (i / 3) as f64 * 0.001))
            .collect();
        let tree = PointTree::new(&pts);
        let shift = tr(0.0, 0.002, 0.0);
        assert!((adds(&shift, &tr(0.0, 0.0, 0.0), &tree) - 0.002).abs() < 1e-12);
    }

    #[test]
    fn rotation_error_of_a_known_turn() {
        let a = pose_from_quat(
            (15f64.to_radians()).cos(),
            0.0,
            (15f64.to_radians()).sin(),
            0.0,
            Vector3::zeros(),
        );
        assert!((rotation_error_deg(&a, &tr(0.0, 0.0, 0.0)) - 30.0).abs() < 1e-9);
    }

    #[test]
    fn fractions_and_auc_by_hand() {
        let e = [0.01, 0.03, f64::INFINITY, 0.2];
        assert_eq!(fraction_below(&e, 0.02), 0.25);
        assert_eq!(fraction_below(&e, 0.05), 0.5);
        assert_eq!(fraction_below(&[], 0.05), 0.0);
        // accuracy: 0 on [0,.01), 1/4 on [.01,.03), 2/4 on [.03,.1) → area = .02·.25 + .07·.5 = .04 → /.1 = .4
        assert!((auc(&e, 0.1) - 0.4).abs() < 1e-12);
        assert!((auc(&[0.0; 3], 0.1) - 1.0).abs() < 1e-12);
        assert_eq!(auc(&[], 0.1), 0.0);
    }

    #[test]
    fn pooled_jitter_weights_runs_by_their_second_differences_and_skips_short_ones() {
        let e = |x: f64| (Vector3::new(x, 0.0, 0.0), Vector3::zeros());
        // shake of ±1 mm: every second difference 4 mm; a straight run: 0; a 2-frame run: ignored
        let shake: Vec<_> = (0..6).map(|i| e(if i % 2 == 0 { 0.001 } else { -0.001 })).collect();
        let straight: Vec<_> = (0..4).map(|i| e(0.001 * i as f64)).collect();
        let short = vec![e(0.5), e(-0.5)];
        let (jt, jr) = pooled_jitter(&[shake, straight, short]);
        // 4 terms of 4 mm and 2 of 0 mm: sqrt(4·16 / 6)
        assert!((jt - (64.0f64 / 6.0).sqrt()).abs() < 1e-9, "{jt}");
        assert_eq!(jr, 0.0);
        assert_eq!(pooled_jitter::<Vec<_>>(&[vec![e(1.0)]]), (0.0, 0.0));
        assert!(median([]).is_nan());
        assert_eq!(median([f64::INFINITY, 1.0, 3.0, 2.0]), 2.5);
    }

    #[test]
    fn jitter_ignores_constant_and_linear_error_and_sees_shake() {
        let lin: Vec<_> = (0..10)
            .map(|i| (Vector3::new(0.001 * i as f64, 0.0, 0.0), Vector3::zeros()))
            .collect();
        let (jt, jr) = jitter(&lin);
        assert!(jt < 1e-9 && jr < 1e-9);
        // alternating ±1 mm: second difference is ±4 mm every step
        let shake: Vec<_> = (0..10)
            .map(|i| {
                (
                    Vector3::new(if i % 2 == 0 { 0.001 } else { -0.001 }, 0.0, 0.0),
                    Vector3::zeros(),
                )
            })
            .collect();
        assert!((jitter(&shake).0 - 4.0).abs() < 1e-9);
        assert_eq!(jitter(&shake[..2]), (0.0, 0.0));
    }
}
