//! Re-scoring per-frame rows from their poses: every metric column (ADD, ADD-S, rotation and translation error,
//! the ray split, PRJ) and the status computed again by [`crate::protocol::score`] — for rows written before a
//! column existed, or against another ground truth (a refined GT beside the dataset's).
//!
//! What a row records of its run is kept: method, frame, timings, cache hit, iterations, relocalisation, and a
//! tracker's own failure reason (such a row stays failed). A row failed by the thresholds is failed again only if
//! its errors still exceed them. Under oracle relocalisation the restarts happened where the run's GT said; a new
//! GT cannot move them, so a re-scored oracle run is a re-scoring, not a re-run.

use crate::metrics::PointTree;
use crate::protocol::{score, ProtocolConfig, StepInfo, REASON_THRESHOLDS};
use crate::records::{pose_from_field, pose_to_field, FrameRecord};
use geometry::{Intrinsics, Pose};

/// Where the re-scoring takes what a row does not hold.
pub struct Sources<'a> {
    /// The evaluation points of an object (frame Y).
    pub tree: &'a dyn Fn(&str) -> crate::Result<&'a PointTree>,
    /// The camera of a (video, frame); `None` leaves PRJ empty.
    pub camera: &'a dyn Fn(&str, u32) -> crate::Result<Option<Intrinsics>>,
    /// The ground truth of a row; `None` keeps the row's own.
    pub gt: Option<&'a dyn Fn(&FrameRecord) -> crate::Result<Pose>>,
    /// The failure thresholds.
    pub protocol: ProtocolConfig,
}

/// The rows re-scored (module doc).
pub fn rescore(rows: &[FrameRecord], src: &Sources) -> crate::Result<Vec<FrameRecord>> {
    let bad = |r: &FrameRecord, what: &str| {
        crate::HarnessError::Config(format!(
            "video {} object {} frame {}: {what}",
            r.video, r.object, r.frame
        ))
    };
    rows.iter()
        .map(|r| {
            let est = pose_from_field(&r.est).ok_or_else(|| bad(r, "est_T_cam_obj is not 12 numbers"))?;
            let gt = match src.gt {
                Some(f) => f(r)?,
                None => pose_from_field(&r.gt).ok_or_else(|| bad(r, "gt_T_cam_obj is not 12 numbers"))?,
            };
            let tree = (src.tree)(&r.object)?;
            let camera = (src.camera)(&r.video, r.frame)?;
            let own = (!r.reason.is_empty() && r.reason != REASON_THRESHOLDS).then(|| r.reason.clone());
            let info = StepInfo {
                failure: own,
                ..Default::default()
            };
            let s = score(r.frame, est, gt, tree, camera.as_ref(), &src.protocol, info);
            Ok(FrameRecord {
                status: s.status,
                reason: s.reason.clone(),
                add_mm: s.add_m * 1000.0,
                adds_mm: s.adds_m * 1000.0,
                rot_err_deg: s.rot_err_deg,
                trans_err_mm: s.trans_err_m * 1000.0,
                prj_px: s.prj_px,
                along_ray_mm: Some(s.along_ray_m * 1000.0),
                across_ray_mm: Some(s.across_ray_m * 1000.0),
                gt: pose_to_field(&gt),
                ..r.clone()
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::Status;
    use nalgebra::{Matrix3, Point3, Vector3};

    fn row(x_mm: f64, reason: &str) -> FrameRecord {
        let gt = geometry::pose_from_rt(Matrix3::identity(), Vector3::new(0.0, 0.0, 1.0));
        let est = geometry::pose_from_rt(Matrix3::identity(), Vector3::new(x_mm / 1000.0, 0.0, 1.0));
        FrameRecord {
            method: "m".into(),
            mode: "rgb".into(),
            video: "0050".into(),
            frame: 3,
            object: "o".into(),
            status: if reason.is_empty() { Status::Ok } else { Status::Failed },
            relocalized: true,
            add_mm: 0.0,
            adds_mm: 0.0,
            rot_err_deg: 0.0,
            trans_err_mm: 0.0,
            cache_hit: true,
            iterations: 7,
            ms_render: 1.0,
            ms_features: 2.0,
            ms_optimize: 3.0,
            ms_total: 6.0,
            est: pose_to_field(&est),
            gt: pose_to_field(&gt),
            reason: reason.into(),
            prj_px: None,
            along_ray_mm: None,
            across_ray_mm: None,
        }
    }

    #[test]
    fn errors_are_computed_again_and_what_the_run_recorded_is_kept() {
        let tree = PointTree::new(&[Point3::new(0.0, 0.0, 0.0), Point3::new(0.1, 0.0, 0.0)]);
        let k = Intrinsics {
            fx: 1000.0,
            fy: 1000.0,
            cx: 320.0,
            cy: 240.0,
            width: 640,
            height: 480,
        };
        let tree_of = |_: &str| -> crate::Result<&PointTree> { Ok(&tree) };
        let camera = |_: &str, _: u32| -> crate::Result<Option<Intrinsics>> { Ok(Some(k)) };
        let src = Sources {
            tree: &tree_of,
            camera: &camera,
            gt: None,
            protocol: ProtocolConfig::default(),
        };
        let out = rescore(&[row(2.0, ""), row(1.0, "refine: no level ran")], &src).unwrap();
        assert!((out[0].add_mm - 2.0).abs() < 1e-9 && (out[0].prj_px.unwrap() - 2.0).abs() < 1e-9);
        assert_eq!(out[0].status, Status::Ok);
        assert_eq!((out[0].iterations, out[0].relocalized, out[0].ms_total), (7, true, 6.0));
        assert_eq!(out[1].status, Status::Failed, "a tracker's failure stays one");
        assert_eq!(out[1].reason, "refine: no level ran");
        // against another GT 200 mm away the first row fails by the thresholds
        let far = |_: &FrameRecord| -> crate::Result<Pose> {
            Ok(geometry::pose_from_rt(Matrix3::identity(), Vector3::new(0.2, 0.0, 1.0)))
        };
        let src = Sources { gt: Some(&far), ..src };
        let out = rescore(&[row(2.0, "")], &src).unwrap();
        assert_eq!(
            (out[0].status, out[0].reason.as_str()),
            (Status::Failed, REASON_THRESHOLDS)
        );
        assert!((out[0].add_mm - 198.0).abs() < 1e-9);
    }
}
