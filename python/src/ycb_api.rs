//! `pixtrack.ycb.load_frame`: one YCB-Video frame as `datasets::sequence` reads it for `pixtrack eval` (colour,
//! depth in metres, label, camera, ground-truth poses in the YCB-Video model frame).

use crate::arrays::{array, k_array, pose_array};
use crate::lib_err;
use datasets::sequence::{Sequence, YcbVideoSequence};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

/// Frame `frame` (the 1-based file number) of video `video` of the YCB-Video root `root` (holding
/// `data/<video>/`): a dict of `rgb` (H, W, 3) uint8, `depth` (H, W) float32 metres (0 = no measurement; None
/// without a depth file), `label` (H, W) uint8 or None, `K` (3, 3) float64, `depth_factor`, `poses` {object
/// name: (4, 4) float64 `T_cam_obj`, metres}, `video` and `frame`.
#[pyfunction]
#[pyo3(signature = (root, video, frame))]
pub fn load_frame<'py>(py: Python<'py>, root: PathBuf, video: &str, frame: u32) -> PyResult<Bound<'py, PyDict>> {
    let f = py
        .detach(|| YcbVideoSequence::open(&root, video).and_then(|s| s.frame(frame)))
        .map_err(|e| lib_err(&e))?;
    let (w, h) = (f.color.width() as usize, f.color.height() as usize);
    let out = PyDict::new(py);
    out.set_item("video", &f.video)?;
    out.set_item("frame", f.frame)?;
    out.set_item("rgb", array(py, f.color.into_raw(), &[h, w, 3])?)?;
    match f.depth {
        Some(d) => out.set_item("depth", array(py, d.data, &[d.height as usize, d.width as usize])?)?,
        None => out.set_item("depth", py.None())?,
    }
    match f.label {
        Some(l) => out.set_item("label", array(py, l.into_raw(), &[h, w])?)?,
        None => out.set_item("label", py.None())?,
    }
    out.set_item("K", k_array(py, &f.intrinsics)?)?;
    out.set_item("depth_factor", f.depth_factor)?;
    let poses = PyDict::new(py);
    for o in &f.objects {
        let name = o.name.clone().unwrap_or_else(|| format!("class {}", o.class_id));
        poses.set_item(name, pose_array(py, &o.t_cam_obj)?)?;
    }
    out.set_item("poses", poses)?;
    Ok(out)
}

/// The evaluation points of `object` (`<root>/models/<object>/points.xyz`, the YCB-Video model frame), (N, 3)
/// float64 metres: the points of ADD, ADD-S and PRJ in `pixtrack eval`.
#[pyfunction]
#[pyo3(signature = (root, object))]
pub fn read_points<'py>(py: Python<'py>, root: PathBuf, object: &str) -> PyResult<Bound<'py, PyAny>> {
    let path = root.join("models").join(object).join("points.xyz");
    let pts = datasets::models::read_points_xyz(&path).map_err(|e| lib_err(&e))?;
    let n = pts.len();
    array(py, pts.iter().flat_map(|p| [p.x, p.y, p.z]).collect(), &[n, 3])
}
