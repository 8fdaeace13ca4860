//! One object in one frame, end to end: render the reference at the current estimate, prepare it, align; repeated
//! for `passes` passes (each re-rendering at the previous pass's result; a pass whose render is the previous
//! pass's view, as a reference cache hands back, ends the refinement).
//!
//! This is the single tracker loop: every ablation (features, depth term, masks, compositing, passes) is a field of
//! [`AlignConfig`]. The caller builds the frame's [`QueryFrame`] once and may share it between objects.

use std::time::Instant;

use geometry::Pose;
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::config::AlignConfig;
use super::optimizer::{align, AlignError};
use super::query::QueryFrame;
use super::query_mask::QueryMask;
use super::reference::{PreparedReference, ReferenceRenderer, ReferenceView, RenderError};
use super::report::{AlignReport, Termination};
use crate::features::FeatureExtractor;

/// Why a refinement could not run.
#[derive(Debug, thiserror::Error)]
pub enum RefineError {
    /// The renderer failed.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// The optimizer refused its inputs.
    #[error(transparent)]
    Align(#[from] AlignError),
}

/// The result of [`refine`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RefineReport {
    /// Final pose (object → camera).
    #[serde(with = "super::report::pose_rows")]
    pub pose: Pose,
    /// Termination of the last pass.
    pub termination: Termination,
    /// Per pass, the optimizer's report.
    pub passes: Vec<AlignReport>,
    /// Seconds spent rendering references.
    pub render_seconds: f64,
    /// Seconds spent compositing, extracting reference (and region-of-interest query) features, visibility:
    /// `reference_features_seconds + query_features_seconds`.
    pub prepare_seconds: f64,
    /// Of `prepare_seconds`: the reference side (query mask, compositing, visibility, reference features).
    #[serde(default)]
    pub reference_features_seconds: f64,
    /// Of `prepare_seconds`: the query's region-of-interest features (0 when the frame brought its own).
    #[serde(default)]
    pub query_features_seconds: f64,
    /// Seconds spent in the optimizer.
    pub align_seconds: f64,
}

/// What one pass aligns to: the reference prepared from `view` (composited over the frame when configured) and,
/// when configured, the query's region-of-interest features; with `masks.query_mask_radius`, both images are
/// restricted to the reference's dilated opacity ([`QueryMask`]) before their features are extracted.
pub(crate) fn prepare_pass(
    view: ReferenceView,
    points_obj: &[Point3<f64>],
    extractor: &dyn FeatureExtractor,
    query: &QueryFrame,
    cfg: &AlignConfig,
) -> (PreparedReference, Option<QueryFrame>) {
    let (prep, roi_query, _) = prepare_pass_timed(view, points_obj, extractor, query, cfg);
    (prep, roi_query)
}

/// [`prepare_pass`], also returning its wall time split as `[reference side, query features]`, seconds.
fn prepare_pass_timed(
    mut view: ReferenceView,
    points_obj: &[Point3<f64>],
    extractor: &dyn FeatureExtractor,
    query: &QueryFrame,
    cfg: &AlignConfig,
) -> (PreparedReference, Option<QueryFrame>, [f64; 2]) {
    let t0 = Instant::now();
    let [x0, y0] = view.crop_offset;
    let roi = match (cfg.query_roi_margin, cfg.masks.query_mask_radius) {
        (Some(m), _) => Some([
            x0.saturating_sub(m),
            y0.saturating_sub(m),
            view.rgb.width as u32 + 2 * m,
            view.rgb.height as u32 + 2 * m,
        ]),
        // a masked query is per object: extract it over the whole frame
        (None, Some(_)) => Some([0, 0, query.k.width, query.k.height]),
        (None, None) => None,
    };
    let mask = cfg.masks.query_mask_radius.zip(roi).map(|(r, roi)| {
        let [rx, ry, rw, rh] = roi;
        let region = [
            rx,
            ry,
            rw.min(query.k.width.saturating_sub(rx)),
            rh.min(query.k.height.saturating_sub(ry)),
        ];
        QueryMask::from_opacity(&view, region, cfg.masks.min_opacity, r)
    });
    if cfg.composite_background {
        view = view.composited_over(&query.rgb);
    }
    if let Some(m) = &mask {
        m.apply(&mut view.rgb, view.crop_offset);
    }
    let prep = PreparedReference::new(&view, points_obj, extractor, &cfg.masks);
    let t1 = Instant::now();
    let roi_query = roi.map(|roi| query.with_roi_masked(extractor, roi, mask.as_ref()));
    let t2 = Instant::now();
    (prep, roi_query, [(t1 - t0).as_secs_f64(), (t2 - t1).as_secs_f64()])
}

/// Refines `init` against `query` for the object `renderer` draws, whose surface points are `points_obj`.
pub fn refine(
    renderer: &dyn ReferenceRenderer,
    points_obj: &[Point3<f64>],
    extractor: &dyn FeatureExtractor,
    query: &QueryFrame,
    init: &Pose,
    cfg: &AlignConfig,
) -> Result<RefineReport, RefineError> {
    let mut pose = *init;
    let mut passes = Vec::new();
    let (mut render_s, mut align_s) = (0.0, 0.0);
    let (mut ref_s, mut query_s) = (0.0, 0.0);
    let mut last_render: Option<Pose> = None;
    for _ in 0..cfg.passes.max(1) {
        let t0 = Instant::now();
        let view = renderer.render(&query.k, &pose)?;
        let t1 = Instant::now();
        render_s += (t1 - t0).as_secs_f64();
        // A renderer with a cache may hand back the view of the previous pass: aligning to it again would
        // repeat the same work, so the refinement ends there.
        if last_render == Some(view.t_cam_obj) {
            break;
        }
        last_render = Some(view.t_cam_obj);
        let (prep, roi_query, [r_s, q_s]) = prepare_pass_timed(view, points_obj, extractor, query, cfg);
        ref_s += r_s;
        query_s += q_s;
        let q = roi_query.as_ref().unwrap_or(query);
        let t2 = Instant::now();
        let rep = align(&prep, q, &pose, cfg)?;
        align_s += t2.elapsed().as_secs_f64();
        pose = rep.pose;
        passes.push(rep);
    }
    Ok(RefineReport {
        pose,
        termination: passes.last().map_or(Termination::TooFewPoints, |p| p.termination),
        passes,
        render_seconds: render_s,
        prepare_seconds: ref_s + query_s,
        reference_features_seconds: ref_s,
        query_features_seconds: query_s,
        align_seconds: align_s,
    })
}
