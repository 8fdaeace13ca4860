//! # pixtrack-py — the `pixtrack` Python package's extension module (`pixtrack._native`)
//!
//! PixTrack-rs over numpy arrays: the tracker of `pixtrack eval --method pixtrack` one frame at a time
//! ([`tracker_api::Tracker`], wrapping `harness::pixtrack::PixTrack` and its `TrackStep`), the template's render
//! ([`render_api::render`]), the pose metrics of `harness::metrics` ([`metrics_api`]) and YCB-Video frames as
//! `datasets::sequence` reads them ([`ycb_api::load_frame`]). The same inputs give the same numbers as the
//! command line; the library errors are raised as `pixtrack.PixTrackError` with the command line's message, bad
//! arrays as `ValueError`.
//!
//! Not for: files of results (that is the `pixtrack` command line) or training NeRFs (`make nerf`).
//!
//! Built by maturin as an abi3 wheel (`make python`); the Python side (`python/pixtrack/`) adds the keyword
//! configuration and the docstrings users read.

mod arrays;
mod assets;
mod metrics_api;
mod render_api;
mod tracker_api;
mod ycb_api;

use pyo3::prelude::*;

pyo3::create_exception!(
    _native,
    PixTrackError,
    pyo3::exceptions::PyRuntimeError,
    "An error of the PixTrack-rs libraries; the message is the one the `pixtrack` command line prints."
);

/// `e` and its causes as the command line prints them (`error: {e:#}`: each cause after a colon).
pub(crate) fn lib_err(e: &(dyn std::error::Error + 'static)) -> PyErr {
    let mut msg = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        msg.push_str(": ");
        msg.push_str(&c.to_string());
        cause = c.source();
    }
    PixTrackError::new_err(msg)
}

/// The thread pool the tracker runs in: as in the command line, the tracker's parallel sections fork and join
/// inside the pool instead of waking its threads from outside for every call.
pub(crate) fn pool() -> &'static rayon::ThreadPool {
    static POOL: std::sync::OnceLock<rayon::ThreadPool> = std::sync::OnceLock::new();
    POOL.get_or_init(|| rayon::ThreadPoolBuilder::new().build().expect("a rayon thread pool"))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("PixTrackError", m.py().get_type::<PixTrackError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("BUILD", harness::provenance::VERSION_LINE)?;
    m.add_class::<tracker_api::Tracker>()?;
    m.add_function(wrap_pyfunction!(render_api::render, m)?)?;
    m.add_function(wrap_pyfunction!(metrics_api::add, m)?)?;
    m.add_function(wrap_pyfunction!(metrics_api::adds, m)?)?;
    m.add_function(wrap_pyfunction!(metrics_api::prj, m)?)?;
    m.add_function(wrap_pyfunction!(metrics_api::rotation_error_deg, m)?)?;
    m.add_function(wrap_pyfunction!(metrics_api::translation_error, m)?)?;
    m.add_function(wrap_pyfunction!(ycb_api::load_frame, m)?)?;
    m.add_function(wrap_pyfunction!(ycb_api::read_points, m)?)?;
    Ok(())
}
