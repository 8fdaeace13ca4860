//! End-to-end tests of the `pixtrack` binary (one integration test binary for the whole CLI).

mod bad_inputs;
mod baselines_cli;
mod cluster;
mod config_doc;
mod device_cli;
mod inspect;
mod overlay_cli;
mod refine_real;
mod rescore_refined;
mod results_cli;
