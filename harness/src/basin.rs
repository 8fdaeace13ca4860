//! Basin of convergence of single-frame refinement: seeded random perturbations of the ground truth, one
//! [`PixTrack::refine_from`] each, scored against the ground truth (`make basin`, `pixtrack basin`).
//!
//! A perturbation of size `(d, θ)` moves the GT translation by `d` metres in a uniformly random direction and
//! rotates the GT by `θ` about a uniformly random axis through the object's origin (left: `R ← R(axis, θ)·R_gt`).
//! Trial `k` draws the same direction and axis in every case (seed and `k` only), so that templates, modes and
//! sizes are compared on paired starts. Trials run in parallel (rayon) and are independent: the method's reference
//! cache must be off (`PixTrackConfig::cache = None`), else one trial could reuse another's render.
//!
//! The scores of a case: the rate of ADD below a fraction of the diameter and the median ADD (the real-frame
//! basin), and the rate within translation / rotation tolerances (the rendered-frame check); see [`CaseResult`].

use crate::error::{HarnessError, Result};
use crate::metrics::{add, rotation_error_deg, translation_error_m};
use crate::pixtrack::{PixTrack, PixTrackMethod, Template};
use crate::run::{Method, Mode};
use geometry::Pose;
use nalgebra::{Point3, Translation3, Unit};
use rayon::prelude::*;
use serde::Serialize;
use tracker::align::Termination;
use tracker::lie::testing::Rng;

/// A perturbation size: translation norm (metres) and rotation angle (degrees).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Perturbation {
    /// Translation norm, metres.
    pub translation_m: f64,
    /// Rotation angle, degrees.
    pub rotation_deg: f64,
}

impl Perturbation {
    /// `"2 cm / 5°"`.
    pub fn label(&self) -> String {
        format!("{} cm / {}°", self.translation_m * 100.0, self.rotation_deg)
    }

    /// Parses `metres:degrees` (e.g. `0.02:5`).
    pub fn parse(s: &str) -> Option<Perturbation> {
        let (t, r) = s.split_once(':')?;
        let (t, r): (f64, f64) = (t.trim().parse().ok()?, r.trim().parse().ok()?);
        (t.is_finite() && r.is_finite() && t >= 0.0 && r >= 0.0).then_some(Perturbation {
            translation_m: t,
            rotation_deg: r,
        })
    }
}

/// The start of trial `trial`: `gt` perturbed by `p` with the direction and axis drawn from `(seed, trial)`.
pub fn perturb(gt: &Pose, p: &Perturbation, seed: u64, trial: u64) -> Pose {
    let mut rng = Rng::new(seed.wrapping_mul(0x100_0000_01B3).wrapping_add(trial));
    let dir = rng.unit_vector();
    let axis = Unit::new_normalize(rng.unit_vector());
    let rot = nalgebra::Rotation3::from_axis_angle(&axis, p.rotation_deg.to_radians());
    Pose::from_parts(
        Translation3::from(gt.translation.vector + dir * p.translation_m),
        rot * gt.rotation,
    )
}

/// The outcome of one trial.
#[derive(Debug, Clone, Serialize)]
pub struct Trial {
    /// Trial index (its seed).
    pub trial: u64,
    /// ADD of the start, mm.
    pub init_add_mm: f64,
    /// ADD after refinement, mm (`NaN` when the refinement failed to run).
    pub add_mm: f64,
    /// Translation error after refinement, mm.
    pub trans_mm: f64,
    /// Rotation error after refinement, degrees.
    pub rot_deg: f64,
    /// Translation error along the viewing ray, mm (+ = too far; [`crate::metrics::ray_errors`]).
    pub along_ray_mm: f64,
    /// Rotation error about the viewing ray, degrees (signed).
    pub rot_about_ray_deg: f64,
    /// LM iterations over all passes and levels.
    pub iterations: usize,
    /// Whether any level stopped on its iteration cap.
    pub hit_cap: bool,
    /// Termination of the last pass, or the error when the refinement could not run.
    pub termination: String,
    /// Wall time of the refinement, seconds.
    pub seconds: f64,
}

/// One case: an object in a frame, a mode, a template and a perturbation size, with its trials.
#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    /// Where the frame comes from (`real` or `twin`).
    pub source: String,
    /// Video id.
    pub video: String,
    /// Frame number.
    pub frame: u32,
    /// Object name.
    pub object: String,
    /// `rgb` / `rgbd`.
    pub mode: String,
    /// `nerf` / `mesh`.
    pub template: String,
    /// The perturbation size.
    pub perturbation: Perturbation,
    /// Object diameter, mm.
    pub diameter_mm: f64,
    /// The trials.
    pub trials: Vec<Trial>,
}

/// The cases pooled over their frames: one result per (source, video, object, mode, template, perturbation) with
/// the trials of all its frames, `frame` = 0 ("all"), in the order of first appearance.
pub fn pool_frames(cases: &[CaseResult]) -> Vec<CaseResult> {
    let mut out: Vec<CaseResult> = Vec::new();
    for c in cases {
        let same = |o: &CaseResult| {
            (&o.source, &o.video, &o.object, &o.mode, &o.template)
                == (&c.source, &c.video, &c.object, &c.mode, &c.template)
                && o.perturbation.translation_m == c.perturbation.translation_m
                && o.perturbation.rotation_deg == c.perturbation.rotation_deg
        };
        match out.iter_mut().find(|o| same(o)) {
            Some(o) => o.trials.extend(c.trials.iter().cloned()),
            None => out.push(CaseResult { frame: 0, ..c.clone() }),
        }
    }
    out
}

/// Median of the finite values (`NaN` when there are none; the mean of the middle two for an even count).
pub fn median(values: impl IntoIterator<Item = f64>) -> f64 {
    crate::metrics::median(values.into_iter().filter(|x| x.is_finite()))
}

impl CaseResult {
    /// Fraction of trials with ADD below `fraction` of the diameter (a failed refinement counts as a miss).
    pub fn add_rate(&self, fraction: f64) -> f64 {
        let ok = self
            .trials
            .iter()
            .filter(|t| t.add_mm < fraction * self.diameter_mm)
            .count();
        ok as f64 / self.trials.len().max(1) as f64
    }

    /// Fraction of trials within `trans_mm` and `rot_deg`.
    pub fn within_rate(&self, trans_mm: f64, rot_deg: f64) -> f64 {
        let ok = self
            .trials
            .iter()
            .filter(|t| t.trans_mm < trans_mm && t.rot_deg < rot_deg)
            .count();
        ok as f64 / self.trials.len().max(1) as f64
    }

    /// Median ADD after refinement, mm.
    pub fn median_add_mm(&self) -> f64 {
        median(self.trials.iter().map(|t| t.add_mm))
    }

    /// Median of a per-trial value.
    pub fn median_of(&self, f: impl Fn(&Trial) -> f64) -> f64 {
        median(self.trials.iter().map(f))
    }

    /// Fraction of trials in which some level stopped on its iteration cap.
    pub fn cap_rate(&self) -> f64 {
        self.trials.iter().filter(|t| t.hit_cap).count() as f64 / self.trials.len().max(1) as f64
    }
}

/// Runs `n` trials of `tracker` on `frame` (the tracker's mode decides whether depth is used) from perturbations
/// `p` of `gt`, in parallel; ADD is computed on `points` (object frame, metres).
/// `done` is called once per finished trial (progress).
#[allow(clippy::too_many_arguments)]
pub fn run_trials(
    tracker: &PixTrack,
    frame: &datasets::sequence::Frame,
    gt: &Pose,
    points: &[Point3<f64>],
    p: &Perturbation,
    n: u64,
    seed: u64,
    done: &(dyn Fn() + Sync),
) -> Vec<Trial> {
    let query = tracker.query(frame);
    (0..n)
        .into_par_iter()
        .map(|k| {
            let init = perturb(gt, p, seed, k);
            let t0 = std::time::Instant::now();
            let out = tracker.refine_from(&query, &init);
            let seconds = t0.elapsed().as_secs_f64();
            let init_add_mm = add(&init, gt, points) * 1000.0;
            let trial = match out {
                Ok(rep) => {
                    let ray = crate::metrics::ray_errors(&rep.pose, gt);
                    Trial {
                        trial: k,
                        init_add_mm,
                        add_mm: add(&rep.pose, gt, points) * 1000.0,
                        trans_mm: translation_error_m(&rep.pose, gt) * 1000.0,
                        rot_deg: rotation_error_deg(&rep.pose, gt),
                        along_ray_mm: ray.along_ray_mm,
                        rot_about_ray_deg: ray.about_ray_deg,
                        iterations: rep.passes.iter().flat_map(|p| &p.levels).map(|l| l.iterations).sum(),
                        hit_cap: rep
                            .passes
                            .iter()
                            .flat_map(|p| &p.levels)
                            .any(|l| l.termination == Termination::MaxIterations),
                        termination: format!("{:?}", rep.termination),
                        seconds,
                    }
                }
                Err(e) => Trial {
                    trial: k,
                    init_add_mm,
                    add_mm: f64::NAN,
                    trans_mm: f64::NAN,
                    rot_deg: f64::NAN,
                    along_ray_mm: f64::NAN,
                    rot_about_ray_deg: f64::NAN,
                    iterations: 0,
                    hit_cap: false,
                    termination: format!("error: {e}"),
                    seconds,
                },
            };
            done();
            trial
        })
        .collect()
}

/// One frame to study: its objects (by name, with GT in `frame.objects`) and the modes to run it in.
pub struct FrameCases {
    /// `real` or `twin` (for the report).
    pub source: String,
    /// The decoded frame.
    pub frame: datasets::sequence::Frame,
    /// Objects to refine.
    pub objects: Vec<String>,
    /// Modes (RGB-D needs the frame's depth).
    pub modes: Vec<Mode>,
}

/// Every (object, mode, perturbation) case of `cases` with `method` (one template): `n` trials each.
pub fn run_frame_cases(
    method: &PixTrackMethod,
    cases: &FrameCases,
    perturbations: &[Perturbation],
    n: u64,
    seed: u64,
    done: &(dyn Fn() + Sync),
) -> Result<Vec<CaseResult>> {
    if method.cfg.cache.is_some() {
        return Err(HarnessError::Config(
            "basin trials must be independent: run them with the reference cache off".into(),
        ));
    }
    let f = &cases.frame;
    let template = match method.cfg.template {
        Template::Nerf => "nerf",
        Template::Mesh => "mesh",
    };
    let mut out = Vec::new();
    for object in &cases.objects {
        let gt = f
            .objects
            .iter()
            .find(|o| o.name.as_deref() == Some(object.as_str()))
            .map(|o| o.t_cam_obj)
            .ok_or_else(|| HarnessError::Config(format!("{object} is not in video {} frame {}", f.video, f.frame)))?;
        let (points, diameter_m) = method.model(object)?;
        for &mode in &cases.modes {
            if mode == Mode::Rgbd && f.depth.is_none() {
                return Err(HarnessError::Config(format!(
                    "video {} frame {} has no depth: RGB-D is not possible",
                    f.video, f.frame
                )));
            }
            let tracker = method.tracker(object, mode)?;
            for p in perturbations {
                out.push(CaseResult {
                    source: cases.source.clone(),
                    video: f.video.clone(),
                    frame: f.frame,
                    object: object.clone(),
                    mode: mode.as_str().into(),
                    template: template.into(),
                    perturbation: *p,
                    diameter_mm: diameter_m * 1000.0,
                    trials: run_trials(&tracker, f, &gt, &points, p, n, seed, done),
                });
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    #[test]
    fn perturbations_have_the_asked_size_and_are_seeded() {
        let gt = Pose::from_parts(
            Translation3::new(0.1, -0.05, 0.9),
            Rotation3::from_axis_angle(&Vector3::y_axis(), 0.7),
        );
        let p = Perturbation::parse("0.02:5").unwrap();
        let mut dirs = Vec::new();
        for k in 0..50 {
            let q = perturb(&gt, &p, 7, k);
            assert!((translation_error_m(&q, &gt) - 0.02).abs() < 1e-12);
            assert!((rotation_error_deg(&q, &gt) - 5.0).abs() < 1e-9);
            assert_eq!(q, perturb(&gt, &p, 7, k));
            dirs.push((q.translation.vector - gt.translation.vector) / 0.02);
        }
        // directions spread over the sphere: their mean is near 0, not one fixed direction
        let mean: Vector3<f64> = dirs.iter().sum::<Vector3<f64>>() / dirs.len() as f64;
        assert!(mean.norm() < 0.35, "mean direction {mean:?}");
        assert_ne!(perturb(&gt, &p, 8, 0), perturb(&gt, &p, 7, 0));
        assert!(Perturbation::parse("0.02").is_none() && Perturbation::parse("-1:3").is_none());
        assert_eq!(p.label(), "2 cm / 5°");
    }

    #[test]
    fn rates_and_medians() {
        let t = |add_mm: f64, trans_mm: f64, rot_deg: f64| Trial {
            trial: 0,
            init_add_mm: 20.0,
            add_mm,
            trans_mm,
            rot_deg,
            along_ray_mm: 0.0,
            rot_about_ray_deg: 0.0,
            iterations: 1,
            hit_cap: false,
            termination: "Step".into(),
            seconds: 0.0,
        };
        let c = CaseResult {
            source: "real".into(),
            video: "0050".into(),
            frame: 1,
            object: "x".into(),
            mode: "rgb".into(),
            template: "nerf".into(),
            perturbation: Perturbation::parse("0.01:3").unwrap(),
            diameter_mm: 200.0,
            trials: vec![
                t(1.0, 0.5, 0.05),
                t(9.0, 1.5, 0.1),
                t(11.0, 3.0, 0.3),
                t(f64::NAN, f64::NAN, f64::NAN),
            ],
        };
        // 5 % of 200 mm = 10 mm: two of four; the failed one is a miss
        assert_eq!(c.add_rate(0.05), 0.5);
        assert_eq!(c.within_rate(2.0, 0.2), 0.5);
        assert_eq!(c.median_add_mm(), 9.0);
        assert!(median([]).is_nan());
        assert_eq!(median([4.0, 1.0, 3.0, 2.0]), 2.5);
        // Pooling over frames: the two frames of one case become one case with every trial; other modes stay apart.
        let frame2 = CaseResult {
            frame: 2,
            trials: vec![t(1.0, 0.5, 0.05)],
            ..c.clone()
        };
        let rgbd = CaseResult {
            mode: "rgbd".into(),
            ..frame2.clone()
        };
        let pooled = pool_frames(&[c.clone(), rgbd, frame2]);
        assert_eq!(pooled.len(), 2);
        assert_eq!(
            (pooled[0].frame, pooled[0].mode.as_str(), pooled[0].trials.len()),
            (0, "rgb", 5)
        );
        assert_eq!(pooled[0].within_rate(2.0, 0.2), 0.6);
        assert_eq!((pooled[1].mode.as_str(), pooled[1].trials.len()), ("rgbd", 1));
    }
}
