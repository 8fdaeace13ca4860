//! One module per `pixtrack` subcommand: its `Args` (clap) and its `run`.
pub mod basin;
pub mod bench;
pub mod demo;
pub mod device;
pub mod eval;
pub mod inspect;
pub mod merge;
pub mod nerf;
pub mod nightly;
pub mod overlay;
pub mod refine;
pub mod rescore;
pub mod reuse;
pub mod table;
pub mod tuning;
