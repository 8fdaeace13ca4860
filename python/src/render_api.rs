//! `pixtrack.render`: the template of an asset folder drawn by camera `K` at `T_cam_obj`, as the tracker's
//! reference renders it, pasted into full-size arrays.

use crate::arrays::{array, intrinsics, pose};
use crate::assets::{self, AssetKind};
use crate::lib_err;
use crate::tracker_api::resolve_config;
use harness::run::Mode;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use tracker::align::reference::ReferenceRenderer;

/// Renders `asset_dir` (a NeRF asset or a YCB model folder) at `t` ((4, 4) float64) with camera `k` ((3, 3)
/// float64) into an image of `size = (width, height)`: a dict of `rgb` (H, W, 3) float32 in [0, 1] premultiplied
/// by `alpha` (black where the object is absent), `depth` (H, W) float32 z-depth in metres (0 = no object) and
/// `alpha` (H, W) float32 opacity. A NeRF is drawn at its calibrated scale (`scale=None`) or at `scale`
/// (1 = as trained).
#[pyfunction]
#[pyo3(signature = (asset_dir, k, t, size, scale = None))]
pub fn render<'py>(
    py: Python<'py>,
    asset_dir: PathBuf,
    k: &Bound<'py, PyAny>,
    t: &Bound<'py, PyAny>,
    size: (u32, u32),
    scale: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let (w, h) = size;
    if w == 0 || h == 0 {
        return Err(PyValueError::new_err(format!(
            "size: (width, height) must be positive, got {size:?}"
        )));
    }
    let k = intrinsics("K", k, w, h)?;
    let t = pose("T", t)?;
    let kind = AssetKind::of(&asset_dir)?;
    let view = match &kind {
        AssetKind::Nerf => {
            let nerf = assets::Nerf::load(&asset_dir)?;
            let r = nerf.renderer(scale.unwrap_or(nerf.scale));
            py.detach(|| crate::pool().install(|| r.render(&k, &t)))
        }
        AssetKind::Mesh { .. } => {
            if scale.is_some() {
                return Err(PyValueError::new_err(
                    "scale: a setting of NeRF assets, not of a YCB mesh",
                ));
            }
            let cfg = resolve_config(&kind, &asset_dir, None)?;
            let (r, _) = assets::template(&asset_dir, &kind, &cfg, Mode::Rgbd)?;
            py.detach(|| crate::pool().install(|| r.render(&k, &t)))
        }
    }
    .map_err(|e| lib_err(&e))?;
    let (wu, hu) = (w as usize, h as usize);
    let mut rgb = vec![0f32; wu * hu * 3];
    let mut depth = vec![0f32; wu * hu];
    let mut alpha = vec![0f32; wu * hu];
    let [x0, y0] = view.crop_offset.map(|v| v as usize);
    for y in 0..view.rgb.height {
        for x in 0..view.rgb.width {
            let (fx, fy) = (x + x0, y + y0);
            if fx >= wu || fy >= hu {
                continue;
            }
            let (src, dst) = (y * view.rgb.width + x, fy * wu + fx);
            rgb[dst * 3..dst * 3 + 3].copy_from_slice(&view.rgb.data[src * 3..src * 3 + 3]);
            depth[dst] = view.depth.data[src];
            alpha[dst] = view.opacity.data[src];
        }
    }
    let out = PyDict::new(py);
    out.set_item("rgb", array(py, rgb, &[hu, wu, 3])?)?;
    out.set_item("depth", array(py, depth, &[hu, wu])?)?;
    out.set_item("alpha", array(py, alpha, &[hu, wu])?)?;
    Ok(out)
}
