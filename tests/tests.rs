//! End-to-end tests of the `pixtrack` binary (one integration test binary for the whole CLI).

mod baselines_cli;
mod device_cli;
mod inspect;
mod overlay_cli;
mod refine_real;
mod results_cli;
