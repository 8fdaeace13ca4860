//! The evaluation protocol of one track (one object over one video), independent of the tracking method.
//!
//! - The tracker starts from the ground-truth pose at the track's first frame and estimates every frame,
//!   the first included, from its own previous estimate.
//! - Oracle relocalisation (the paper's protocol): when a frame's estimate is more than `max_trans_m` or
//!   `max_rot_deg` from the ground truth, that frame is recorded as `failed` and the tracker is restarted from the
//!   ground truth of the *next* frame (and still estimates that frame). Relocalisations are counted.
//! - `Reloc::None` is the honest run: nothing is ever reset; failures are still marked.
//! - Every frame is a row and counts in every denominator; a failed frame never scores as a success.

use crate::metrics::{add, adds, rotation_error_deg, translation_error_m, PointTree};
use geometry::Pose;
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
}

/// A tracking method as the protocol drives it: one object, frame after frame.
pub trait TrackStep<F> {
    /// (Re)starts from a known pose, used as the previous pose of the next `step`.
    fn reset(&mut self, t_cam_obj: &Pose);
    /// Estimates the pose in `frame` from the current state and makes it the new state.
    fn step(&mut self, frame: &F) -> (Pose, StepInfo);
}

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
    /// Outcome.
    pub status: Status,
    /// Whether the tracker was restarted from the ground truth before this frame (by the oracle).
    pub relocalized: bool,
    /// The tracker's own report.
    pub info: StepInfo,
}

/// Scores one estimate against its ground truth.
pub fn score(frame: u32, est: Pose, gt: Pose, tree: &PointTree, cfg: &ProtocolConfig, info: StepInfo) -> Scored {
    let rot_err_deg = rotation_error_deg(&est, &gt);
    let trans_err_m = translation_error_m(&est, &gt);
    let failed = !(trans_err_m <= cfg.max_trans_m && rot_err_deg <= cfg.max_rot_deg);
    Scored {
        frame,
        est,
        gt,
        add_m: add(&est, &gt, tree.points()),
        adds_m: adds(&est, &gt, tree),
        rot_err_deg,
        trans_err_m,
        status: if failed { Status::Failed } else { Status::Ok },
        relocalized: false,
        info,
    }
}

/// Runs the protocol over `frames` (frame number, frame, ground truth), calling `sink` with each scored frame as
/// soon as it is known (so a crash loses nothing already scored). `start` is `Some(pose)` to continue a track
/// from a saved state (resume); `None` starts from the first frame's ground truth.
pub fn run_track<F, T, I, S>(
    tracker: &mut T,
    frames: I,
    tree: &PointTree,
    cfg: &ProtocolConfig,
    start: Option<Pose>,
    mut sink: S,
) where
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
        let (est, mut info) = tracker.step(&frame);
        if info.ms_total == 0.0 {
            info.ms_total = t0.elapsed().as_secs_f64() * 1000.0;
        }
        let mut s = score(n, est, gt, tree, cfg, info);
        s.relocalized = relocalized;
        if s.status == Status::Failed && cfg.reloc == Reloc::Oracle {
            need_reset = true;
        }
        sink(&s);
    }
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
        fn step(&mut self, _: &()) -> (Pose, StepInfo) {
            self.state = pose_from_rt(
                *self.state.rotation.matrix(),
                self.state.translation.vector + Vector3::new(self.per_frame, 0.0, 0.0),
            );
            (self.state, StepInfo::default())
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
        run_track(&mut t, frames.clone(), &tree, &cfg, None, |s| rows.push(s.clone()));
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
        run_track(&mut t, frames, &tree, &cfg_none, None, |s| none.push(s.clone()));
        assert_eq!(none.iter().filter(|s| s.status == Status::Failed).count(), 8);
        assert!(none.iter().all(|s| !s.relocalized));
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
            &ProtocolConfig::default(),
            StepInfo::default(),
        );
        assert_eq!(s.status, Status::Failed);
        assert!(
            s.add_m < 1e-12,
            "a point at the origin does not move: ADD alone would call this a success"
        );
    }
}
