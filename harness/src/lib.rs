//! # harness — evaluation driver for PixTrack-rs
//!
//! Drives `datasets` (frames, ground truth, models) and `tracker` (pose estimation) and owns what users read:
//! the `inspect` report of a dataset frame, metrics (ADD, ADD-S, …), tables and regression reports.
//!
//! Not for: file-format parsing (that is `datasets`) or geometry and optimisation (that is `tracker`).
#![deny(missing_docs)]

pub mod baselines;
pub mod baselines_table;
pub mod basin;
pub mod basin_report;
pub mod bench;
pub mod bop_export;
pub mod calibrate;
pub mod clips_report;
pub mod demo;
pub mod depth_gaps;
pub mod error;
pub mod gt_refined;
pub mod hold;
pub mod inspect;
pub mod keyframes;
pub mod metrics;
pub mod occluders;
pub mod overlay;
pub mod pixtrack;
pub mod plots;
pub mod preamble;
pub mod protocol;
pub mod provenance;
pub mod records;
pub mod regression;
pub mod rescore;
pub mod run;
pub mod run_data;
pub mod run_lock;
pub mod run_protocol;
pub mod summary;
pub mod table;
pub mod track_video;
pub mod worker;

pub use error::{HarnessError, Result};
