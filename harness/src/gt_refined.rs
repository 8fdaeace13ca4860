//! A refined ground truth of real clips, as the GT audit writes it (`render_scripts/gt_refine.py refine`):
//! `<dir>/<video>/NNNNNN-gt.json`, one file per frame, whose `objects.<name>.T_cam_obj` is the object → camera
//! pose (4 × 4, row-major, metres, model frame Y, the depth / GT camera). It is a second reference beside the
//! dataset's GT, never its replacement; [`RefinedGt::pose`] reads one pose (each file once).

use crate::{HarnessError, Result};
use geometry::Pose;
use nalgebra::{Matrix3, Vector3};
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The refined GT under one folder, read lazily.
pub struct RefinedGt {
    dir: PathBuf,
    frames: RefCell<BTreeMap<(String, u32), Frame>>,
}

impl RefinedGt {
    /// The refined GT of the folder `dir` (`<dir>/<video>/NNNNNN-gt.json`); an error if it is not a folder.
    pub fn open(dir: &Path) -> Result<Self> {
        if !dir.is_dir() {
            return Err(HarnessError::Config(format!(
                "{}: no refined GT folder (make gt-audit writes one)",
                dir.display()
            )));
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            frames: RefCell::new(BTreeMap::new()),
        })
    }

    /// The file of a frame.
    pub fn path(&self, video: &str, frame: u32) -> PathBuf {
        self.dir.join(video).join(format!("{frame:06}-gt.json"))
    }

    /// The refined `T_cam_obj` of `object` in frame `frame` of `video`.
    pub fn pose(&self, video: &str, frame: u32, object: &str) -> Result<Pose> {
        let key = (video.to_string(), frame);
        if !self.frames.borrow().contains_key(&key) {
            let poses = read_frame(&self.path(video, frame))?;
            self.frames.borrow_mut().insert(key.clone(), poses);
        }
        match self.frames.borrow()[&key].get(object) {
            Some(Ok(p)) => Ok(*p),
            Some(Err(e)) => Err(HarnessError::Config(e.clone())),
            None => Err(HarnessError::Config(format!(
                "{}: field objects.{object} missing",
                self.path(video, frame).display()
            ))),
        }
    }
}

/// Every object's pose of one frame's file, or why it is unusable.
type Frame = BTreeMap<String, std::result::Result<Pose, String>>;

/// Every object's pose of one `NNNNNN-gt.json` (an object's bad pose is an error of that object only).
fn read_frame(path: &Path) -> Result<Frame> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| HarnessError::Config(format!("{}: cannot read ({e})", path.display())))?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| HarnessError::Config(format!("{}: not valid JSON ({e})", path.display())))?;
    let objects = v
        .get("objects")
        .and_then(|o| o.as_object())
        .ok_or_else(|| HarnessError::Config(format!("{}: field objects missing", path.display())))?;
    let mut out = BTreeMap::new();
    for (name, o) in objects {
        let field = format!("{}: field objects.{name}.T_cam_obj", path.display());
        out.insert(name.clone(), object_pose(o, &field));
    }
    Ok(out)
}

/// The pose of one object's entry; `field` names it in the error.
fn object_pose(o: &serde_json::Value, field: &str) -> std::result::Result<Pose, String> {
    let rows = o
        .get("T_cam_obj")
        .and_then(|t| t.as_array())
        .ok_or_else(|| format!("{field} missing"))?;
    let m: Vec<f64> = rows
        .iter()
        .take(3)
        .map(|r| r.as_array().filter(|r| r.len() == 4))
        .collect::<Option<Vec<_>>>()
        .and_then(|r| {
            r.into_iter()
                .flatten()
                .map(|x| x.as_f64())
                .collect::<Option<Vec<f64>>>()
        })
        .filter(|m| rows.len() == 4 && m.len() == 12)
        .ok_or_else(|| format!("{field} is not a 4 x 4 array of numbers"))?;
    let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
    let t = Vector3::new(m[3], m[7], m[11]);
    // the files hold 8 significant digits: R^T R is the identity to about 1e-6
    if (r.transpose() * r - Matrix3::identity()).abs().max() > 1e-4 {
        return Err(format!("{field}: not a rotation"));
    }
    Ok(geometry::pose_from_rt(r, t))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_documented_file_and_names_the_file_on_errors() {
        let dir = tempfile::tempdir().unwrap();
        let v = dir.path().join("0001");
        std::fs::create_dir(&v).unwrap();
        let c = 0.6f64;
        let s = 0.8f64;
        std::fs::write(
            v.join("000003-gt.json"),
            format!(
                r#"{{"objects": {{"003_cracker_box": {{"cls_index": 2, "T_cam_obj":
                [[{c}, -{s}, 0, 0.1], [{s}, {c}, 0, -0.2], [0, 0, 1, 0.9], [0, 0, 0, 1]]}},
                "bad": {{"T_cam_obj": [[1, 0, 0], [0, 1, 0]]}}}}}}"#
            ),
        )
        .unwrap();
        let gt = RefinedGt::open(dir.path()).unwrap();
        let p = gt.pose("0001", 3, "003_cracker_box").unwrap();
        assert!((p.translation.vector - Vector3::new(0.1, -0.2, 0.9)).norm() < 1e-12);
        assert!((p.rotation.matrix()[(1, 0)] - s).abs() < 1e-12);
        let err = gt.pose("0001", 3, "bad").unwrap_err().to_string();
        assert!(err.contains("000003-gt.json") && err.contains("objects.bad"), "{err}");
        let err = gt.pose("0001", 4, "003_cracker_box").unwrap_err().to_string();
        assert!(err.contains("000004-gt.json") && err.contains("cannot read"), "{err}");
        let err = gt.pose("0001", 3, "004_sugar_box").unwrap_err().to_string();
        assert!(err.contains("objects.004_sugar_box missing"), "{err}");
        assert!(RefinedGt::open(&dir.path().join("none")).is_err());
    }
}
