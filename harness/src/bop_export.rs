//! Writes a run's estimates as a BOP results CSV (`{method}_{dataset}-{split}.csv`) so bop_toolkit can score
//! them. Our poses are in the YCB-Video frame Y; BOP models are in frame B (p_B = p_Y − c), so a Y pose (R, t)
//! is written as the B pose (R, t + R c).

use crate::error::{HarnessError, Result};
use crate::records::{pose_from_field, FrameRecord};
use datasets::bop::{write_results, BopResult};
use datasets::models::ModelFrames;
use geometry::pose_from_rt;
use nalgebra::Vector3;
use std::path::Path;

/// Converts records to BOP rows (scene_id = video number, im_id = frame, obj_id from `model_frames.json`) and
/// writes them to `path`. Time is the step time in seconds.
pub fn write_bop_csv(path: &Path, records: &[FrameRecord], frames: &ModelFrames) -> Result<usize> {
    let mut rows = Vec::with_capacity(records.len());
    for r in records {
        let of = frames.get(&r.object)?;
        let est = pose_from_field(&r.est)
            .ok_or_else(|| HarnessError::Config(format!("record {} {}: bad est_T_cam_obj", r.video, r.frame)))?;
        let scene_id: u32 = r
            .video
            .parse()
            .map_err(|_| HarnessError::Config(format!("video id `{}` is not a number (BOP scene_id)", r.video)))?;
        let c = Vector3::from(of.c_y_bbox_center_m);
        let pose_b = pose_from_rt(
            *est.rotation.matrix(),
            est.translation.vector + est.rotation.matrix() * c,
        );
        rows.push(BopResult {
            scene_id,
            im_id: r.frame,
            obj_id: of.bop_obj_id,
            score: 1.0,
            pose_b,
            time_s: r.ms_total / 1000.0,
        });
    }
    write_results(path, &rows)?;
    Ok(rows.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::{Scored, Status, StepInfo};

    #[test]
    fn y_poses_are_written_in_frame_b() {
        let dir = tempfile::tempdir().unwrap();
        let mf = dir.path().join("model_frames.json");
        std::fs::write(
            &mf,
            r#"{"_doc": {}, "003_cracker_box": {"bop_obj_id": 2, "t_G_minus_Y_m": [0,0,0],
               "c_Y_bbox_center_m(points.xyz)": [0.01, -0.02, 0.03], "bop_diameter_mm": 269.573}}"#,
        )
        .unwrap();
        let frames = ModelFrames::load(&mf).unwrap();
        let est = geometry::pose_from_quat(0.8, 0.3, -0.1, 0.5, Vector3::new(0.05, -0.02, 0.9));
        let s = Scored {
            frame: 629,
            est,
            gt: est,
            add_m: 0.0,
            adds_m: 0.0,
            rot_err_deg: 0.0,
            trans_err_m: 0.0,
            along_ray_m: 0.0,
            across_ray_m: 0.0,
            prj_px: None,
            reason: String::new(),
            status: Status::Ok,
            relocalized: false,
            info: StepInfo {
                ms_total: 25.0,
                ..Default::default()
            },
        };
        let rec = FrameRecord::from_scored("pixtrack", "rgb", "0050", "003_cracker_box", &s);
        let out = dir.path().join("pixtrack_ycbv-test.csv");
        assert_eq!(write_bop_csv(&out, &[rec], &frames).unwrap(), 1);
        let back = datasets::bop::read_results(&out).unwrap();
        assert_eq!((back[0].scene_id, back[0].im_id, back[0].obj_id), (50, 629, 2));
        // the B pose maps p_B = p_Y − c to the same camera point as the Y pose maps p_Y
        let p_y = nalgebra::Point3::new(0.03, 0.01, -0.04);
        let p_b = p_y - Vector3::new(0.01, -0.02, 0.03);
        assert!((back[0].pose_b * p_b - est * p_y).norm() < 1e-6);
        assert!((back[0].time_s - 0.025).abs() < 1e-12);
    }
}
