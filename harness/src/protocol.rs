//! The evaluation protocol of one track (one object over one video), independent of the tracking method.
//!
//! - The tracker starts from the ground-truth pose at the track's first frame and estimates every frame,
//!   the first included, from its own previous estimate.
//! - Oracle relocalisation (the paper's protocol): when a frame's estimate is more than `max_trans_m` or
//!   `max_rot_deg` from the ground truth, that frame is recorded as `failed` and the tracker is restarted from the
//!   ground truth of the *next* frame (and still estimates that frame). Relocalisations are counted.
//! - `Reloc::None` is the honest run: nothing is ever reset; failures are still marked.
//! - A frame the tracker could not refine (it says why in [`StepInfo::failure`]: no valid point, no iteration,
//!   a render that failed) is `failed` with that reason, wherever its pose is: it is never `ok` at its start
//!   pose. Under oracle relocalisation the next frame restarts from the ground truth, as after any failure.
//! - Every frame is a row and counts in every denominator; a failed frame never scores as a success.
//! - Each frame is scored by ADD, ADD-S, rotation and translation error, the translation error along and across
//!   the viewing ray, and, where the frame has a camera, the 2D reprojection error PRJ.

use crate::metrics::{add, adds, prj_px, ray_errors, rotation_error_deg, translation_error_m, PointTree};
use geometry::{Intrinsics, Pose};
use serde::{Deserialize, Serialize};

/// How failures are handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Reloc {
    /// Restart from the ground truth at the frame after a failure.
    Oracle,
    /// Never restart.
    None,
}

/// Thresholds of the protocol.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProtocolConfig {
    /// Failure when the translation error exceeds this, metres (paper: 0.10).
    pub max_trans_m: f64,
    /// Failure when the rotation error exceeds this, degrees (paper: 10).
    pub max_rot_deg: f64,
    /// Relocalisation policy.
    pub reloc: Reloc,
}

impl Default for ProtocolConfig {
    fn default() -> Self {
        ProtocolConfig {
            max_trans_m: 0.10,
            max_rot_deg: 10.0,
            reloc: Reloc::Oracle,
        }
    }
}

/// What a tracker reports for one frame besides the pose.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct StepInfo {
    /// Whether the reference came from the cache.
    pub cache_hit: bool,
    /// Optimiser iterations over all levels.
    pub iterations: u32,
    /// Reference render time, milliseconds.
    pub ms_render: f64,
    /// Feature extraction time (reference and query), wall time, milliseconds.
    pub ms_features: f64,
    /// The reference side of `ms_features` (compositing, visibility, reference features), its own time, ms.
    pub ms_ref_features: f64,
    /// The query frame's features, its own time, ms (may overlap `ms_ref_features` where they run concurrently).
    pub ms_query_features: f64,
    /// Optimisation time, milliseconds.
    pub ms_optimize: f64,
    /// Whole step, milliseconds (measured by the protocol when the tracker leaves it 0).
    pub ms_total: f64,
    /// Why the tracker could not estimate this frame (`None`: it did). The frame is then failed with this reason,
    /// whatever its pose.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
}

/// A tracking method as the protocol drives it: one object, frame after frame.
pub trait TrackStep<F> {
    /// (Re)starts from a known pose, used as the previous pose of the next `step`.
    fn reset(&mut self, t_cam_obj: &Pose);
    /// Estimates the pose in `frame` from the current state and makes it the new state. A frame the method could
    /// not estimate is `Ok` with [`StepInfo::failure`] set (the run goes on); `Err` is for what stops the run (a
    /// worker that died, a broken environment).
    fn step(&mut self, frame: &F) -> crate::Result<(Pose, StepInfo)>;
}

/// The camera of a frame, for the reprojection error; `None` where a frame has none (synthetic test frames).
pub trait FrameCamera {
    /// The frame's intrinsics.
    fn camera(&self) -> Option<&Intrinsics>;
}

impl FrameCamera for datasets::sequence::Frame {
    fn camera(&self) -> Option<&Intrinsics> {
        Some(&self.intrinsics)
    }
}

impl FrameCamera for () {
    fn camera(&self) -> Option<&Intrinsics> {
        None
    }
}

/// The reason of a frame failed by the protocol's thresholds.
pub const REASON_THRESHOLDS: &str = "beyond the failure thresholds";

/// Per-frame outcome.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Within the failure thresholds.
    Ok,
    /// Beyond them (counts as a failure in every metric).
    Failed,
}

/// One evaluated frame.
#[derive(Debug, Clone)]
pub struct Scored {
    /// Frame number.
    pub frame: u32,
    /// The estimate.
    pub est: Pose,
    /// The ground truth.
    pub gt: Pose,
    /// ADD, metres.
    pub add_m: f64,
    /// ADD-S, metres.
    pub adds_m: f64,
    /// Rotation error, degrees.
    pub rot_err_deg: f64,
    /// Translation error, metres.
    pub trans_err_m: f64,
    /// Translation error along the viewing ray of the ground truth, metres (+ = estimate too far).
    pub along_ray_m: f64,
    /// Translation error across that ray, metres.
    pub across_ray_m: f64,
    /// Mean 2D reprojection error of the evaluation points, pixels; `None` without a camera, infinite when a
    /// point is behind the camera at the estimate.
    pub prj_px: Option<f64>,
    /// Outcome.
    pub status: Status,
    /// Why a failed frame failed ([`REASON_THRESHOLDS`], or the tracker's own reason); empty when `ok`.
    pub reason: String,
    /// Whether the tracker was restarted from the ground truth before this frame (by the oracle).
    pub relocalized: bool,
    /// The tracker's own report.
    pub info: StepInfo,
}

/// Scores one estimate against its ground truth; `camera` gives the reprojection error. A tracker failure
/// (`info.failure`) fails the frame with its reason; otherwise the thresholds decide.
pub fn score(
    frame: u32,
    est: Pose,
    gt: Pose,
    tree: &PointTree,
    camera: Option<&Intrinsics>,
    cfg: &ProtocolConfig,
    info: StepInfo,
) -> Scored {
    let rot_err_deg = rotation_error_deg(&est, &gt);
    let trans_err_m = translation_error_m(&est, &gt);
    let beyond = !(trans_err_m <= cfg.max_trans_m && rot_err_deg <= cfg.max_rot_deg);
    let reason = match (&info.failure, beyond) {
        (Some(why), _) => why.clone(),
        (None, true) => REASON_THRESHOLDS.to_string(),
        (None, false) => String::new(),
    };
    let ray = ray_errors(&est, &gt);
    Scored {
        frame,
        est,
        gt,
        add_m: add(&est, &gt, tree.points()),
        adds_m: adds(&est, &gt, tree),
        rot_err_deg,
        trans_err_m,
        along_ray_m: ray.along_ray_mm / 1000.0,
        across_ray_m: ray.across_ray_mm / 1000.0,
        prj_px: camera.map(|k| prj_px(&est, &gt, tree.points(), k)),
        status: if reason.is_empty() { Status::Ok } else { Status::Failed },
        reason,
        relocalized: false,
        info,
    }
}

/// Runs the protocol over `frames` (frame number, frame, ground truth), calling `sink` with each scored frame as
/// soon as it is known (so a crash loses nothing already scored). `start` is `Some(pose)` to continue a track
/// from a saved state (resume); `None` starts from the first frame's ground truth. A tracker error stops the
/// track and is returned; the frames before it have reached `sink`.
pub fn run_track<F, T, I, S>(
    tracker: &mut T,
    frames: I,
    tree: &PointTree,
    cfg: &ProtocolConfig,
    start: Option<Pose>,
    mut sink: S,
) -> crate::Result<()>
where
    F: FrameCamera,
    T: TrackStep<F>,
    I: IntoIterator<Item = (u32, F, Pose)>,
    S: FnMut(&Scored),
{
    let mut need_reset = match start {
        Some(p) => {
            tracker.reset(&p);
            false
        }
        None => true,
    };
    let mut first = true;
    for (n, frame, gt) in frames {
        let relocalized = need_reset && !first;
        if need_reset {
            tracker.reset(&gt);
            need_reset = false;
        }
        first = false;
        let t0 = std::time::Instant::now();
        let (est, mut info) = tracker.step(&frame)?;
        if info.ms_total == 0.0 {
            info.ms_total = t0.elapsed().as_secs_f64() * 1000.0;
        }
        let mut s = score(n, est, gt, tree, frame.camera(), cfg, info);
        s.relocalized = relocalized;
        if s.status == Status::Failed && cfg.reloc == Reloc::Oracle {
            need_reset = true;
        }
        sink(&s);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::pose_from_rt;
    use nalgebra::{Matrix3, Point3, Vector3};

    fn tr(x: f64) -> Pose {
        pose_from_rt(Matrix3::identity(), Vector3::new(x, 0.0, 1.0))
    }

    /// Adds a fixed per-frame offset to whatever it was reset to or last estimated: a drifting tracker.
    struct Drift {
        state: Pose,
        per_frame: f64,
    }
    impl TrackStep<()> for Drift {
        fn reset(&mut self, p: &Pose) {
            self.state = *p;
        }
        fn step(&mut self, _: &()) -> crate::Result<(Pose, StepInfo)> {
            self.state = pose_from_rt(
                *self.state.rotation.matrix(),
                self.state.translation.vector + Vector3::new(self.per_frame, 0.0, 0.0),
            );
            Ok((self.state, StepInfo::default()))
        }
    }

    #[test]
    fn oracle_restarts_after_each_failure_and_every_frame_counts() {
        let tree = PointTree::new(&[Point3::new(0.0, 0.0, 0.0)]);
        let frames: Vec<(u32, (), Pose)> = (1..=10).map(|n| (n, (), tr(0.0))).collect();
        let cfg = ProtocolConfig::default();
        let mut t = Drift {
            state: tr(0.0),
            per_frame: 0.04,
        }; // fails once 3 steps accumulate (0.12 m)
        let mut rows = Vec::new();
        run_track(&mut t, frames.clone(), &tree, &cfg, None, |s| rows.push(s.clone())).unwrap();
        let status: Vec<bool> = rows.iter().map(|s| s.status == Status::Failed).collect();
        assert_eq!(rows.len(), 10);
        assert_eq!(
            status,
            [false, false, true, false, false, true, false, false, true, false]
        );
        let relocs: Vec<u32> = rows.iter().filter(|s| s.relocalized).map(|s| s.frame).collect();
        assert_eq!(relocs, [4, 7, 10]);
        assert!(
            (rows[0].add_m - 0.04).abs() < 1e-12,
            "the first frame is estimated, not copied from GT"
        );

        let mut none = Vec::new();
        let cfg_none = ProtocolConfig {
            reloc: Reloc::None,
            ..cfg
        };
        let mut t = Drift {
            state: tr(0.0),
            per_frame: 0.04,
        };
        run_track(&mut t, frames, &tree, &cfg_none, None, |s| none.push(s.clone())).unwrap();
        assert_eq!(none.iter().filter(|s| s.status == Status::Failed).count(), 8);
        assert!(none.iter().all(|s| !s.relocalized));
    }

    /// Never moves, and says on chosen frames that it could not refine.
    struct Stuck {
        state: Pose,
        fails_on: Vec<u32>,
        n: u32,
    }
    impl TrackStep<()> for Stuck {
        fn reset(&mut self, p: &Pose) {
            self.state = *p;
        }
        fn step(&mut self, _: &()) -> crate::Result<(Pose, StepInfo)> {
            self.n += 1;
            let failure = self
                .fails_on
                .contains(&self.n)
                .then(|| "refine: no valid point".to_string());
            Ok((
                self.state,
                StepInfo {
                    failure,
                    ..Default::default()
                },
            ))
        }
    }

    #[test]
    fn a_frame_the_tracker_could_not_refine_fails_with_its_reason_even_at_the_gt() {
        let tree = PointTree::new(&[Point3::new(0.0, 0.0, 0.0)]);
        let frames: Vec<(u32, (), Pose)> = (1..=4).map(|n| (n, (), tr(0.0))).collect();
        for reloc in [Reloc::Oracle, Reloc::None] {
            let cfg = ProtocolConfig {
                reloc,
                ..Default::default()
            };
            let mut t = Stuck {
                state: tr(0.0),
                fails_on: vec![2],
                n: 0,
            };
            let mut rows = Vec::new();
            run_track(&mut t, frames.clone(), &tree, &cfg, None, |s| rows.push(s.clone())).unwrap();
            let status: Vec<Status> = rows.iter().map(|s| s.status).collect();
            assert_eq!(
                status,
                [Status::Ok, Status::Failed, Status::Ok, Status::Ok],
                "{reloc:?}"
            );
            assert_eq!(rows[1].reason, "refine: no valid point");
            assert!(rows[1].add_m < 1e-12, "its pose is the GT, and it still fails");
            assert!(rows[0].reason.is_empty() && rows[2].reason.is_empty());
            assert_eq!(rows[2].relocalized, reloc == Reloc::Oracle);
        }
    }

    #[test]
    fn a_tracker_error_stops_the_track_after_the_frames_before_it() {
        struct Dies(u32);
        impl TrackStep<()> for Dies {
            fn reset(&mut self, _: &Pose) {}
            fn step(&mut self, _: &()) -> crate::Result<(Pose, StepInfo)> {
                self.0 += 1;
                if self.0 == 3 {
                    return Err(crate::HarnessError::Config("worker died".into()));
                }
                Ok((tr(0.0), StepInfo::default()))
            }
        }
        let tree = PointTree::new(&[Point3::new(0.0, 0.0, 0.0)]);
        let frames: Vec<(u32, (), Pose)> = (1..=5).map(|n| (n, (), tr(0.0))).collect();
        let mut rows = 0;
        let r = run_track(&mut Dies(0), frames, &tree, &ProtocolConfig::default(), None, |_| {
            rows += 1
        });
        assert!(r.unwrap_err().to_string().contains("worker died"));
        assert_eq!(rows, 2);
    }

    #[test]
    fn rotation_beyond_ten_degrees_fails() {
        let tree = PointTree::new(&[Point3::new(0.0, 0.0, 0.0)]);
        let a = (11f64).to_radians();
        let r = Matrix3::new(a.cos(), -a.sin(), 0.0, a.sin(), a.cos(), 0.0, 0.0, 0.0, 1.0);
        let s = score(
            1,
            pose_from_rt(r, Vector3::new(0.0, 0.0, 1.0)),
            tr(0.0),
            &tree,
            None,
            &ProtocolConfig::default(),
            StepInfo::default(),
        );
        assert_eq!(s.status, Status::Failed);
        assert_eq!(s.reason, REASON_THRESHOLDS);
        assert!(
            s.add_m < 1e-12,
            "a point at the origin does not move: ADD alone would call this a success"
        );
    }
}
