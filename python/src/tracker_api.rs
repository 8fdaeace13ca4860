//! `pixtrack.Tracker`: one object tracked frame after frame, the tracker of `pixtrack eval --method pixtrack`
//! (`harness::pixtrack::PixTrack` through its `TrackStep`): `reset(T)` starts it at a pose, `track(rgb, depth)`
//! estimates the next frame from the previous estimate and returns the pose and the step's report.
//!
//! The configuration is `harness::pixtrack::PixTrackConfig`: its defaults, with the template chosen by the asset
//! folder and the fields of a JSON object merged in field by field (as `--method-json`); unknown fields are
//! refused with serde's message. Settings that need files of other runs (occluder runs), a static-keyframe
//! reference or a GPU device are the command line's.
//!
//! `status` in the report is the tracker's own: `failed` when it could not refine the frame (the reason says
//! why; it then keeps its previous pose). The protocol's thresholds against a ground truth are the caller's.

use crate::arrays::{checked, intrinsics, pose, pose_array, values};
use crate::assets::{self, AssetKind};
use crate::{lib_err, pool};
use datasets::image_io::DepthMap;
use datasets::models::ModelFrame;
use datasets::sequence::Frame;
use harness::pixtrack::{PixTrack, PixTrackConfig, ReferenceSource};
use harness::protocol::TrackStep;
use harness::run::Method;
use harness::run::Mode;
use nalgebra::Matrix3;
use numpy::PyUntypedArrayMethods;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::path::PathBuf;

/// `base` with the fields of the JSON object `over` merged in: objects field by field, anything else replaced.
fn merge(base: &mut serde_json::Value, over: &serde_json::Value) {
    match (base, over) {
        (serde_json::Value::Object(a), serde_json::Value::Object(b)) => {
            for (k, v) in b {
                merge(a.entry(k.clone()).or_insert(serde_json::Value::Null), v);
            }
        }
        (a, b) => *a = b.clone(),
    }
}

/// The configuration of a tracker of an asset of `kind`: the defaults, the folder's template, then `config_json`.
pub fn resolve_config(kind: &AssetKind, dir: &std::path::Path, config_json: Option<&str>) -> PyResult<PixTrackConfig> {
    let base = PixTrackConfig {
        template: kind.template(),
        assets: dir.parent().map(|p| p.to_path_buf()).unwrap_or_default(),
        ..Default::default()
    };
    let Some(text) = config_json else {
        return Ok(base);
    };
    let over: serde_json::Value =
        serde_json::from_str(text).map_err(|e| PyValueError::new_err(format!("config: not JSON: {e}")))?;
    if !over.is_object() {
        return Err(PyValueError::new_err("config: not a JSON object"));
    }
    let mut v = serde_json::to_value(&base).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    merge(&mut v, &over);
    let cfg: PixTrackConfig = serde_json::from_value(v).map_err(|e| PyValueError::new_err(format!("config: {e}")))?;
    if cfg.template != kind.template() {
        return Err(PyValueError::new_err(format!(
            "config: template {:?}, but {} is a {} folder",
            cfg.template,
            dir.display(),
            match kind {
                AssetKind::Nerf => "NeRF asset",
                AssetKind::Mesh { .. } => "YCB model",
            }
        )));
    }
    if !cfg.occluder_runs.is_empty() || cfg.reference == ReferenceSource::StaticKeyframe {
        return Err(PyValueError::new_err(
            "config: occluder_runs and the static-keyframe reference read other runs' and the asset's files; they \
             are settings of `pixtrack eval`",
        ));
    }
    if cfg.device != tracker::device::Device::Cpu {
        return Err(PyValueError::new_err(
            "config: device: the Python package tracks on the CPU",
        ));
    }
    Ok(cfg)
}

/// `rgb` / `rgbd`.
pub fn parse_mode(mode: &str) -> PyResult<Mode> {
    match mode {
        "rgb" => Ok(Mode::Rgb),
        "rgbd" => Ok(Mode::Rgbd),
        other => Err(PyValueError::new_err(format!("mode: 'rgb' or 'rgbd', got {other:?}"))),
    }
}

/// One object tracked through frames of one camera.
#[pyclass(module = "pixtrack._native")]
pub struct Tracker {
    inner: PixTrack,
    k: Matrix3<f64>,
    mode: Mode,
    started: bool,
    frames: u32,
    config: String,
    asset_dir: PathBuf,
}

#[pymethods]
impl Tracker {
    /// A tracker of the object of `asset_dir` seen by camera `k` ((3, 3) float64) in `mode`, configured by the
    /// JSON object `config_json` (fields of PixTrackConfig).
    #[new]
    #[pyo3(signature = (asset_dir, k, mode = "rgbd", config_json = None))]
    fn new(asset_dir: PathBuf, k: &Bound<'_, PyAny>, mode: &str, config_json: Option<&str>) -> PyResult<Self> {
        let mode = parse_mode(mode)?;
        let k = intrinsics("K", k, 0, 0)?.matrix();
        let kind = AssetKind::of(&asset_dir)?;
        let cfg = resolve_config(&kind, &asset_dir, config_json)?;
        let inner = match &kind {
            AssetKind::Nerf => {
                let (template, points) = assets::template(&asset_dir, &kind, &cfg, mode)?;
                PixTrack::new(template, points, &cfg, mode)
            }
            AssetKind::Mesh { models_dir, object } => {
                let method = assets::mesh_method(models_dir, &cfg)?;
                method.tracker(object, mode).map_err(|e| lib_err(&e))?
            }
        };
        Ok(Tracker {
            inner,
            k,
            mode,
            started: false,
            frames: 0,
            config: serde_json::to_string(&cfg).map_err(|e| PyRuntimeError::new_err(e.to_string()))?,
            asset_dir,
        })
    }

    /// Starts (or restarts) the track at `t_init` ((4, 4) float64, `T_cam_obj`, metres).
    fn reset(&mut self, t_init: &Bound<'_, PyAny>) -> PyResult<()> {
        let p = pose("T_init", t_init)?;
        self.inner.reset(&p);
        self.started = true;
        Ok(())
    }

    /// Tracks one frame: `rgb` (H, W, 3) uint8, `depth` (H, W) float32 metres (0 = no measurement; needed in
    /// mode rgbd, ignored in rgb). Returns `(T, info)`.
    #[pyo3(signature = (rgb, depth = None))]
    fn track<'py>(
        &mut self,
        py: Python<'py>,
        rgb: &Bound<'py, PyAny>,
        depth: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyDict>)> {
        if !self.started {
            return Err(PyRuntimeError::new_err(
                "track: no start pose; call reset(T_init) first",
            ));
        }
        let rgb = checked::<u8>("rgb", rgb, &[None, None, Some(3)], "a uint8 array of shape (H, W, 3)")?;
        let shape = rgb.shape().to_vec();
        let (h, w) = (shape[0], shape[1]);
        let depth =
            match (self.mode, depth) {
                (Mode::Rgbd, None) => return Err(PyValueError::new_err(
                    "depth: mode rgbd needs a depth image (H, W) float32 in metres; pass depth=... or use mode='rgb'",
                )),
                (Mode::Rgb, _) => None,
                (Mode::Rgbd, Some(d)) => {
                    let expected = format!("a float32 array of shape ({h}, {w}) (metres, the colour's size)");
                    let d = checked::<f32>("depth", d, &[Some(h), Some(w)], &expected)?;
                    Some(DepthMap {
                        width: w as u32,
                        height: h as u32,
                        data: values(&d)?,
                    })
                }
            };
        let color = image::RgbImage::from_raw(w as u32, h as u32, values(&rgb)?)
            .ok_or_else(|| PyValueError::new_err("rgb: size does not match its buffer"))?;
        self.frames += 1;
        let frame = Frame {
            video: "python".into(),
            frame: self.frames,
            color,
            depth,
            label: None,
            intrinsics: geometry::Intrinsics::from_matrix(&self.k, w as u32, h as u32),
            depth_factor: 1.0,
            objects: Vec::new(),
            model_frame: ModelFrame::Y,
        };
        let inner = &mut self.inner;
        let (t, info) = py
            .detach(|| pool().install(|| inner.step(&frame)))
            .map_err(|e| lib_err(&e))?;
        let out = PyDict::new(py);
        out.set_item("status", if info.failure.is_some() { "failed" } else { "ok" })?;
        out.set_item("reason", info.failure.clone())?;
        out.set_item("iterations", info.iterations)?;
        out.set_item("cache_hit", info.cache_hit)?;
        let timings = PyDict::new(py);
        timings.set_item("render_ms", info.ms_render)?;
        timings.set_item("features_ms", info.ms_features)?;
        timings.set_item("optimize_ms", info.ms_optimize)?;
        timings.set_item("total_ms", info.ms_total)?;
        out.set_item("timings", timings)?;
        let levels = PyList::empty(py);
        let mut cost = None;
        let mut initial_cost = None;
        if let Some(rep) = self.inner.last_report() {
            for (pass, a) in rep.passes.iter().enumerate() {
                for l in &a.levels {
                    let d = PyDict::new(py);
                    d.set_item("pass", pass)?;
                    d.set_item("stride", l.stride)?;
                    d.set_item("iterations", l.iterations)?;
                    d.set_item("initial_cost", l.initial_cost)?;
                    d.set_item("final_cost", l.final_cost)?;
                    d.set_item("points", l.points)?;
                    d.set_item("termination", format!("{:?}", l.termination))?;
                    levels.append(d)?;
                    if l.iterations > 0 || cost.is_none() {
                        initial_cost = initial_cost.or(Some(l.initial_cost));
                        cost = Some(l.final_cost);
                    }
                }
            }
            out.set_item("termination", format!("{:?}", rep.termination))?;
        }
        out.set_item("cost", cost)?;
        out.set_item("initial_cost", initial_cost)?;
        out.set_item("levels", levels)?;
        Ok((pose_array(py, &t)?, out))
    }

    /// The resolved configuration (JSON of PixTrackConfig).
    #[getter]
    fn config_json(&self) -> String {
        self.config.clone()
    }

    /// `rgb` or `rgbd`.
    #[getter]
    fn mode(&self) -> &'static str {
        self.mode.as_str()
    }

    /// The asset folder.
    #[getter]
    fn asset_dir(&self) -> PathBuf {
        self.asset_dir.clone()
    }

    /// Frames tracked so far.
    #[getter]
    fn frames(&self) -> u32 {
        self.frames
    }
}
