//! The YCB-Video cameras from the YCB root's `cameras/*.json` (`asus-uw.json` for videos 0000–0059,
//! `asus-cmu.json` for 0060–0091): the colour camera's pinhole intrinsics `fu, fv, u0, v0` (the first camera of the
//! rig; the file's radial terms are not used, as by the dataset's own `intrinsic_matrix`), 640×480.
//!
//! A video's frames carry the same matrix in their `-meta.mat`; this is the source where only a video id is known
//! (re-scoring a committed per-frame CSV without the frames).

use crate::error::{DatasetError, Result};
use geometry::Intrinsics;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Deserialize)]
struct File {
    rig: Rig,
}
#[derive(Deserialize)]
struct Rig {
    camera: Vec<Camera>,
}
#[derive(Deserialize)]
struct Camera {
    camera_model: Model,
}
#[derive(Deserialize)]
struct Model {
    width: u32,
    height: u32,
    param_names: Vec<String>,
    params: Vec<f64>,
}

/// The camera file of video `video` under `root` (`cameras/asus-uw.json` up to 0059, `asus-cmu.json` after); an
/// error naming the video when it is not a YCB-Video number.
pub fn camera_file(root: &Path, video: &str) -> Result<PathBuf> {
    let n: u32 = video
        .parse()
        .map_err(|_| DatasetError::not_found(&root.join("cameras"), format!("the camera of video `{video}`")))?;
    Ok(root
        .join("cameras")
        .join(if n <= 59 { "asus-uw.json" } else { "asus-cmu.json" }))
}

/// The colour camera of a `cameras/*.json` file.
pub fn read_camera(path: &Path) -> Result<Intrinsics> {
    let f: File = crate::error::read_json(path)?;
    let m = &f
        .rig
        .camera
        .first()
        .ok_or_else(|| DatasetError::invalid(path, "rig.camera", "no camera"))?
        .camera_model;
    let get = |name: &str| -> Result<f64> {
        let i = m.param_names.iter().position(|p| p == name).ok_or_else(|| {
            DatasetError::invalid(path, "rig.camera[0].camera_model.param_names", format!("no `{name}`"))
        })?;
        m.params.get(i).copied().ok_or_else(|| {
            DatasetError::invalid(
                path,
                "rig.camera[0].camera_model.params",
                format!("no value for `{name}`"),
            )
        })
    };
    Ok(Intrinsics {
        fx: get("fu")?,
        fy: get("fv")?,
        cx: get("u0")?,
        cy: get("v0")?,
        width: m.width,
        height: m.height,
    })
}

/// The colour camera of video `video` of the YCB root `root`.
pub fn video_camera(root: &Path, video: &str) -> Result<Intrinsics> {
    read_camera(&camera_file(root, video)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_uw_camera_is_the_one_the_frames_carry() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/ycb");
        if !root.join("cameras").is_dir() {
            if std::env::var("CI").is_ok_and(|v| v == "true") {
                panic!("CI=true and ../shared/ycb/cameras is missing");
            }
            eprintln!("SKIP: no ../shared/ycb/cameras");
            return;
        }
        assert_eq!(video_camera(&root, "0050").unwrap(), Intrinsics::YCBV_UW);
        let cmu = video_camera(&root, "0060").unwrap();
        assert!(
            (cmu.fx - 1077.836).abs() < 1e-9 && (cmu.cy - 279.6921).abs() < 1e-9,
            "{cmu:?}"
        );
        assert!(video_camera(&root, "abc")
            .unwrap_err()
            .to_string()
            .contains("video `abc`"));
    }
}
