//! # datasets — the real file formats of YCB-Video, BOP and the YCB object models
//!
//! Readers (and, where the harness needs them, writers) for:
//! - YCB-Video native frames: `data/NNNN/NNNNNN-{color,depth,label}.png`, `-meta.mat`, `-box.txt`, and the
//!   `image_sets/` and `keyframes/` lists;
//! - the ground-truth pose files `poses/<obj>.txt` with `poses/index.json` (every frame of every video);
//! - YCB models: google_16k `textured.obj` (converted once to the YCB-Video frame Y with
//!   `models/model_frames.json`), `points.xyz`, diameters, glTF meshes;
//! - BOP: `scene_camera.json`, `scene_gt.json`, `models_info.json`, and the BOP results CSV writer;
//! - one streaming [`sequence::Sequence`] view over YCB-Video and BOP scenes;
//! - real test frames listed in a `gt.json` (per-frame K, GT poses by name, optional depth): [`gt_json`].
//!
//! Main types: [`geometry::Pose`] (`T_cam_obj`, metres), [`geometry::Intrinsics`], [`image_io::DepthMap`]
//! (z-depth in metres, 0 = no measurement), [`error::DatasetError`] (every error names its file and field).
//!
//! Not for: tracking, rendering or metrics (`tracker`, `harness`).
//!
//! ```no_run
//! use datasets::{root::YcbRoot, sequence::{Sequence, YcbVideoSequence}};
//! let root = YcbRoot::discover(None).unwrap();
//! let seq = YcbVideoSequence::open(&root.path, "0000").unwrap();
//! let frame = seq.frame(1).unwrap();
//! println!("{} objects, K = {:?}", frame.objects.len(), frame.intrinsics);
//! ```
#![deny(missing_docs)]

pub mod bop;
pub mod boxes;
pub mod cameras;
pub mod error;
pub mod gt_json;
pub mod image_io;
pub mod image_sets;
pub mod meta;
pub mod models;
pub mod poses;
pub mod root;
pub mod sequence;
pub mod views;

pub use geometry;

pub use error::{DatasetError, Result};
