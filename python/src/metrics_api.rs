//! `pixtrack.metrics`: the pose errors of `harness::metrics` on numpy arrays, in its argument order
//! `(estimate, ground truth, …)` and its units (metres, degrees, pixels).

use crate::arrays::{intrinsics, points, pose};
use pyo3::prelude::*;

/// ADD: the mean distance between `points` ((N, 3) float64, object frame, metres) moved by `T_est` and by
/// `T_gt` ((4, 4) float64), metres.
#[pyfunction]
#[pyo3(name = "add", signature = (t_est, t_gt, points_obj))]
pub fn add(t_est: &Bound<'_, PyAny>, t_gt: &Bound<'_, PyAny>, points_obj: &Bound<'_, PyAny>) -> PyResult<f64> {
    let (e, g, p) = (
        pose("T_est", t_est)?,
        pose("T_gt", t_gt)?,
        points("points", points_obj)?,
    );
    Ok(harness::metrics::add(&e, &g, &p))
}

/// ADD-S: the mean over the points moved by `T_gt` of the distance to the nearest point moved by `T_est`,
/// metres (bop_toolkit's `adi`).
#[pyfunction]
#[pyo3(name = "adds", signature = (t_est, t_gt, points_obj))]
pub fn adds(t_est: &Bound<'_, PyAny>, t_gt: &Bound<'_, PyAny>, points_obj: &Bound<'_, PyAny>) -> PyResult<f64> {
    let (e, g, p) = (
        pose("T_est", t_est)?,
        pose("T_gt", t_gt)?,
        points("points", points_obj)?,
    );
    let tree = harness::metrics::PointTree::new(&p);
    Ok(harness::metrics::adds(&e, &g, &tree))
}

/// PRJ: the mean image distance, pixels, between the points projected by camera `K` ((3, 3) float64) at
/// `T_est` and at `T_gt`; infinite when a point is behind the camera at the estimate.
#[pyfunction]
#[pyo3(name = "prj", signature = (t_est, t_gt, points_obj, k))]
pub fn prj(
    t_est: &Bound<'_, PyAny>,
    t_gt: &Bound<'_, PyAny>,
    points_obj: &Bound<'_, PyAny>,
    k: &Bound<'_, PyAny>,
) -> PyResult<f64> {
    let (e, g, p) = (
        pose("T_est", t_est)?,
        pose("T_gt", t_gt)?,
        points("points", points_obj)?,
    );
    // the image size does not enter the error
    let k = intrinsics("K", k, 0, 0)?;
    Ok(harness::metrics::prj_px(&e, &g, &p, &k))
}

/// The angle of the rotation between `T_est` and `T_gt`, degrees (bop_toolkit's `re`).
#[pyfunction]
#[pyo3(signature = (t_est, t_gt))]
pub fn rotation_error_deg(t_est: &Bound<'_, PyAny>, t_gt: &Bound<'_, PyAny>) -> PyResult<f64> {
    Ok(harness::metrics::rotation_error_deg(
        &pose("T_est", t_est)?,
        &pose("T_gt", t_gt)?,
    ))
}

/// The distance between the translations of `T_est` and `T_gt`, metres (bop_toolkit's `te`).
#[pyfunction]
#[pyo3(signature = (t_est, t_gt))]
pub fn translation_error(t_est: &Bound<'_, PyAny>, t_gt: &Bound<'_, PyAny>) -> PyResult<f64> {
    Ok(harness::metrics::translation_error_m(
        &pose("T_est", t_est)?,
        &pose("T_gt", t_gt)?,
    ))
}
