//! # tracker — PixTrack's tracking core
//!
//! Geometry (SE(3), pinhole projection, bilinear sampling, each map with its Jacobian), the object NeRF
//! (hash-grid training and a baked grid for fast reference renders), dense feature extractors, and the
//! PixLoc-style Levenberg–Marquardt alignment with the RGB-D depth residual, masks and the reference cache.
//!
//! This crate knows geometry, NeRFs, features and the optimizer. It knows nothing about dataset files on disk
//! beyond its own object-asset format; the `datasets` crate reads YCB-Video/BOP and `harness` drives both.
#![deny(missing_docs)]

pub mod align;
pub mod device;
pub mod features;
pub mod lie;
pub mod nerf;
pub mod raster;
