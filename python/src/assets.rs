//! What an `asset_dir` is and what it renders: a NeRF asset folder (`manifest.json`, from `make nerf`) — the
//! paper's template — or a YCB model folder (`<ycb>/models/<object>/`, `textured.obj` beside the root's
//! `models/model_frames.json`) — the textured-mesh template (`pixtrack eval --template mesh`).
//!
//! The template and its alignment points are made as `harness::pixtrack::PixTrackMethod::template` makes them
//! for the command line: a NeRF asset's baked grid with crop margin 8 and its calibrated scale where
//! `PixTrackConfig::nerf_scale` applies in the mode; a mesh through `PixTrackMethod` itself. A NeRF asset is
//! read once per process and folder (the command line reads it once per run), again when its manifest changes.

use crate::lib_err;
use datasets::models::ModelFrames;
use harness::pixtrack::{PixTrackConfig, PixTrackMethod, Template, TemplateRenderer};
use harness::run::Mode;
use nalgebra::Point3;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};
use tracker::align::nerf_renderer::BakedGridRenderer;
use tracker::nerf::{BakedGrid, ObjectAsset};

/// Crop margin of the NeRF template's renders, pixels (`PixTrackMethod::template`'s).
const NERF_CROP_MARGIN: u32 = 8;

/// The kind of an asset folder.
#[derive(Debug, Clone, PartialEq)]
pub enum AssetKind {
    /// A NeRF asset: `<dir>/manifest.json`.
    Nerf,
    /// A YCB model folder: its `models/` folder, the object's name and the root's model frames.
    Mesh {
        /// `models/` of the YCB root.
        models_dir: PathBuf,
        /// The object (the folder's name).
        object: String,
    },
}

impl AssetKind {
    /// The kind of `dir`, or a `ValueError` saying what it should hold.
    pub fn of(dir: &Path) -> PyResult<AssetKind> {
        if dir.join("manifest.json").is_file() {
            return Ok(AssetKind::Nerf);
        }
        let parent = dir.parent().filter(|p| p.join("model_frames.json").is_file());
        if let (Some(models_dir), true) = (parent, dir.join("textured.obj").is_file()) {
            let object = dir
                .file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default();
            return Ok(AssetKind::Mesh {
                models_dir: models_dir.to_path_buf(),
                object,
            });
        }
        Err(PyValueError::new_err(format!(
            "{}: neither a NeRF asset (manifest.json: build it with `make nerf OBJ=<object>`) nor a YCB model \
             folder (<ycb root>/models/<object>/textured.obj, beside models/model_frames.json)",
            dir.display()
        )))
    }

    /// The template this kind is.
    pub fn template(&self) -> Template {
        match self {
            AssetKind::Nerf => Template::Nerf,
            AssetKind::Mesh { .. } => Template::Mesh,
        }
    }
}

/// A NeRF asset as loaded: its baked grid (kept for the process), alignment points, calibrated scale.
#[derive(Clone)]
pub struct Nerf {
    grid: &'static BakedGrid,
    /// The asset's surface points (object frame, metres).
    pub points: Vec<Point3<f64>>,
    /// Its calibrated scale (`manifest.json` `scale`).
    pub scale: f64,
}

impl Nerf {
    /// The asset at `dir`, read once per process (again when its manifest's modification time changes).
    pub fn load(dir: &Path) -> PyResult<Nerf> {
        type Cache = Mutex<BTreeMap<(PathBuf, Option<std::time::SystemTime>), Nerf>>;
        static CACHE: OnceLock<Cache> = OnceLock::new();
        let key_dir = dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf());
        let mtime = std::fs::metadata(dir.join("manifest.json"))
            .and_then(|m| m.modified())
            .ok();
        let key = (key_dir, mtime);
        let cache = CACHE.get_or_init(Default::default);
        if let Some(n) = cache.lock().expect("asset cache").get(&key) {
            return Ok(n.clone());
        }
        let asset = ObjectAsset::load(dir).map_err(|e| lib_err(&e))?;
        let nerf = Nerf {
            points: asset.points.points_f64(),
            scale: asset.manifest.scale,
            // one grid per folder for the whole process, as the command line keeps one per object for a run
            grid: Box::leak(Box::new(asset.baked)),
        };
        cache.lock().expect("asset cache").insert(key, nerf.clone());
        Ok(nerf)
    }

    /// Its renderer at `scale` (1 = as trained).
    pub fn renderer(&self, scale: f64) -> BakedGridRenderer<'static> {
        BakedGridRenderer::new(self.grid, &self.points, NERF_CROP_MARGIN).with_scale(scale)
    }
}

/// The template renderer and alignment points of `dir` (of `kind`) under `cfg` in `mode`.
pub fn template(
    dir: &Path,
    kind: &AssetKind,
    cfg: &PixTrackConfig,
    mode: Mode,
) -> PyResult<(TemplateRenderer, Vec<Point3<f64>>)> {
    match kind {
        AssetKind::Nerf => {
            let nerf = Nerf::load(dir)?;
            let scale = if cfg.nerf_scale.applies(mode) { nerf.scale } else { 1.0 };
            Ok((TemplateRenderer::Nerf(nerf.renderer(scale)), nerf.points))
        }
        AssetKind::Mesh { models_dir, object } => {
            let method = mesh_method(models_dir, cfg)?;
            method.template(object, cfg, mode).map_err(|e| lib_err(&e))
        }
    }
}

/// The command line's method over a YCB root's `models/`, for the mesh template.
pub fn mesh_method(models_dir: &Path, cfg: &PixTrackConfig) -> PyResult<PixTrackMethod> {
    let frames = ModelFrames::load(&models_dir.join("model_frames.json")).map_err(|e| lib_err(&e))?;
    Ok(PixTrackMethod::new(models_dir.to_path_buf(), frames, cfg.clone()))
}
