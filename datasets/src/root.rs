//! Finding the YCB data: `--ycb-root`, else `$YCB_ROOT`, else `../shared/ycb` next to the working directory or
//! one of its parents, else next to the checkout the binary was built from or one of its parents (so that a binary
//! from `cargo install --path .` finds the data the Makefile targets use, wherever it runs). Without any, the error
//! says how to get the official files.

use crate::error::{DatasetError, Result};
use crate::image_sets::read_classes;
use crate::models::ModelFrames;
use std::path::{Path, PathBuf};

/// How to get the data, printed when none is found.
pub const HOW_TO_GET_DATA: &str = "set YCB_ROOT to a folder holding models/<obj>/{textured.obj,points.xyz}, \
models/model_frames.json, poses/, image_sets/ (YCB models from ycbbenchmarks.com — `make fetch-ycb` downloads \
the google_16k meshes; points.xyz, poses and image_sets from the YCB-Video dataset, rse-lab.cs.washington.edu/projects/posecnn)";

/// A YCB data root (models, poses, image sets, and optionally native frames).
#[derive(Debug, Clone)]
pub struct YcbRoot {
    /// The root folder.
    pub path: PathBuf,
}

impl YcbRoot {
    /// Uses `explicit` when given, else `$YCB_ROOT`, else the first `../shared/ycb` found from the working
    /// directory upwards, else the first from the checkout this crate was compiled in upwards.
    pub fn discover(explicit: Option<&Path>) -> Result<Self> {
        if let Some(p) = explicit {
            return Self::at(p);
        }
        if let Some(p) = std::env::var_os("YCB_ROOT").filter(|v| !v.is_empty()) {
            return Self::at(Path::new(&p));
        }
        let cwd = std::env::current_dir().map_err(|e| DatasetError::io(Path::new("."), e))?;
        let checkout = Path::new(env!("CARGO_MANIFEST_DIR"));
        for dir in cwd.ancestors().chain(checkout.ancestors()) {
            let cand = dir.join("../shared/ycb");
            if cand.join("models").is_dir() {
                return Self::at(&cand);
            }
        }
        Err(DatasetError::not_found_hint(
            &cwd.join("../shared/ycb"),
            "YCB data (no YCB_ROOT set)",
            HOW_TO_GET_DATA,
        ))
    }

    /// A root at `path`, which must exist.
    pub fn at(path: &Path) -> Result<Self> {
        if !path.is_dir() {
            return Err(DatasetError::not_found_hint(path, "YCB data folder", HOW_TO_GET_DATA));
        }
        let path = path.canonicalize().map_err(|e| DatasetError::io(path, e))?;
        Ok(YcbRoot { path })
    }

    /// `models/`.
    pub fn models_dir(&self) -> PathBuf {
        self.path.join("models")
    }
    /// `poses/`.
    pub fn poses_dir(&self) -> PathBuf {
        self.path.join("poses")
    }
    /// `image_sets/`.
    pub fn image_sets_dir(&self) -> PathBuf {
        self.path.join("image_sets")
    }
    /// The class names of `image_sets/classes.txt` (index 0 = class 1).
    pub fn classes(&self) -> Result<Vec<String>> {
        read_classes(&self.image_sets_dir().join("classes.txt"))
    }
    /// `models/model_frames.json`.
    pub fn model_frames(&self) -> Result<ModelFrames> {
        ModelFrames::load(&self.models_dir().join("model_frames.json"))
    }
}
