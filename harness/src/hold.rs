//! The `hold` baseline: every frame's estimate is the previous estimate (no tracking at all). It is the floor
//! every tracker must beat, and it exercises the harness end to end without a NeRF.

use crate::error::Result;
use crate::protocol::{StepInfo, TrackStep};
use crate::run::{Method, Mode};
use datasets::models::{load_object_model, ModelFrames};
use datasets::sequence::Frame;
use geometry::Pose;
use nalgebra::Point3;
use std::path::PathBuf;

/// The per-track state of [`HoldMethod`].
pub struct Hold {
    pose: Pose,
}

impl TrackStep<Frame> for Hold {
    fn reset(&mut self, t_cam_obj: &Pose) {
        self.pose = *t_cam_obj;
    }
    fn step(&mut self, _frame: &Frame) -> Result<(Pose, StepInfo)> {
        Ok((self.pose, StepInfo::default()))
    }
}

/// The `hold` method over the models of a YCB root.
pub struct HoldMethod {
    /// `models/` of the YCB root (points.xyz).
    pub models_dir: PathBuf,
    /// `model_frames.json` (diameters), when available.
    pub frames: Option<ModelFrames>,
}

impl Method for HoldMethod {
    type Tracker = Hold;
    fn tracker(&self, _object: &str, _mode: Mode) -> Result<Hold> {
        Ok(Hold { pose: Pose::identity() })
    }
    fn model(&self, object: &str) -> Result<(Vec<Point3<f64>>, f64)> {
        let m = load_object_model(&self.models_dir, object, self.frames.as_ref(), 0)?;
        Ok((m.points, m.diameter_m))
    }
}

/// The `hold` run of the mug in the real video 0000 (RGB-D, oracle protocol) into `out_csv`: a test fixture.
#[cfg(test)]
pub(crate) fn mug_0000(
    dataset: &std::path::Path,
    out_csv: PathBuf,
    frames: Option<(u32, u32)>,
    resume: bool,
) -> crate::run::EvalConfig {
    crate::run::EvalConfig {
        dataset: dataset.to_path_buf(),
        jobs: vec![crate::run::TrackJob {
            video: "0000".into(),
            object: "025_mug".into(),
        }],
        mode: Mode::Rgbd,
        protocol: crate::protocol::ProtocolConfig::default(),
        frames,
        out_csv,
        method: "hold".into(),
        resume,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::records::read_records;
    use crate::run::{run_eval, Quiet};

    fn root() -> Option<datasets::root::YcbRoot> {
        datasets::root::YcbRoot::discover(None)
            .map_err(|e| eprintln!("SKIP: {e}"))
            .ok()
    }

    #[test]
    fn hold_on_the_real_frames_and_resume_gives_identical_rows() {
        let Some(root) = root() else { return };
        let method = HoldMethod {
            models_dir: root.models_dir(),
            frames: root.model_frames().ok(),
        };
        let dir = tempfile::tempdir().unwrap();
        let cfg = |csv: &str, frames, resume| mug_0000(&root.path, dir.path().join(csv), frames, resume);
        assert_eq!(run_eval(&cfg("full.csv", None, false), &method, &Quiet).unwrap(), 2);
        let full = read_records(&dir.path().join("full.csv")).unwrap();
        assert_eq!(full.len(), 2);
        assert!(full[0].add_mm < 1e-6, "frame 1 starts from its ground truth");
        assert!(
            full[1].add_mm > 0.1,
            "the mug moves between frames 1 and 2: {}",
            full[1].add_mm
        );
        // a run killed after frame 1, then resumed, writes the same rows (the interrupted track again from frame 1)
        assert_eq!(
            run_eval(&cfg("part.csv", Some((1, 1)), false), &method, &Quiet).unwrap(),
            1
        );
        assert!(
            run_eval(&cfg("part.csv", None, false), &method, &Quiet).is_err(),
            "refuses to overwrite"
        );
        assert_eq!(run_eval(&cfg("part.csv", None, true), &method, &Quiet).unwrap(), 2);
        let untimed = |mut v: Vec<crate::records::FrameRecord>| {
            v.iter_mut().for_each(|r| r.ms_total = 0.0);
            v
        };
        assert_eq!(
            untimed(read_records(&dir.path().join("part.csv")).unwrap()),
            untimed(full)
        );
    }
}
