//! One object in one frame, end to end: render the reference at the current estimate, prepare it, align; repeated
//! for `passes` passes (each re-rendering at the previous pass's result; a pass whose render is the previous
//! pass's view, as a reference cache hands back, ends the refinement).
//!
//! This is the single tracker loop: every ablation (features, depth term, masks, shading transfer, compositing,
//! passes) is a field of [`AlignConfig`]. The caller builds the frame's [`QueryFrame`] once and may share it between
//! objects.

use std::time::Instant;

use geometry::Pose;
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::config::AlignConfig;
use super::optimizer::{align_anchored, AlignError};
use super::query::QueryFrame;
use super::query_mask::QueryMask;
use super::reference::{PreparedReference, ReferenceRenderer, ReferenceView, RenderError};
use super::report::{AlignReport, Termination};
use super::roi::{self, Region};
use super::shading::ShadingFit;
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
    /// Seconds spent compositing, extracting reference (and region-of-interest query) features, visibility (wall
    /// time; the reference side and the query features run concurrently, so their times below overlap).
    pub prepare_seconds: f64,
    /// The reference side of the preparation (compositing, visibility, reference features), its own wall time.
    #[serde(default)]
    pub reference_features_seconds: f64,
    /// The query's region-of-interest features (0 when the frame brought its own or a pass reused them), its own
    /// wall time.
    #[serde(default)]
    pub query_features_seconds: f64,
    /// Seconds spent in the optimizer.
    pub align_seconds: f64,
    /// Per pass, the shading transfer's fit ([`AlignConfig::shading`]); `None` where it did not run (off, RGB-D
    /// without `with_depth`, or too few pixels).
    #[serde(default)]
    pub shading: Vec<Option<ShadingFit>>,
}

/// What one pass aligns to: the reference prepared from `view` (shaded like the frame at the estimate `pose` when
/// [`AlignConfig::shading`] applies, then composited over the frame when configured) and,
/// when configured, the query's region-of-interest features; with `masks.query_mask_radius`, both images are
/// restricted to the reference's dilated opacity ([`QueryMask`]) before their features are extracted.
pub(crate) fn prepare_pass(
    view: ReferenceView,
    pose: &Pose,
    points_obj: &[Point3<f64>],
    extractor: &dyn FeatureExtractor,
    query: &QueryFrame,
    cfg: &AlignConfig,
) -> (PreparedReference, Option<QueryFrame>) {
    let mut roi_query = None;
    let (prep, _, _) = prepare_pass_timed(view, pose, points_obj, extractor, query, cfg, &mut roi_query);
    (prep, roi_query.map(|(_, q)| q))
}

/// [`prepare_pass`] with the region-of-interest query kept in `roi_query` (with the region it was extracted over)
/// and reused from there when it covers what this pass needs ([`super::roi`]). The reference side and the query
/// features run concurrently (rayon); returns `[reference side, query features, wall time of the whole]`, seconds
/// (the first two overlap).
fn prepare_pass_timed(
    mut view: ReferenceView,
    pose: &Pose,
    points_obj: &[Point3<f64>],
    extractor: &dyn FeatureExtractor,
    query: &QueryFrame,
    cfg: &AlignConfig,
    roi_query: &mut Option<(Vec<Region>, QueryFrame)>,
) -> (PreparedReference, [f64; 3], Option<ShadingFit>) {
    let t0 = Instant::now();
    let (w, h) = (query.k.width, query.k.height);
    let crop = [
        view.crop_offset[0],
        view.crop_offset[1],
        view.rgb.width as u32,
        view.rgb.height as u32,
    ];
    let strides = extractor.strides();
    let snap = strides.iter().copied().max().unwrap_or(1);
    let (roi, want) = match (cfg.query_roi_margin, cfg.masks.query_mask_radius) {
        (Some(m), _) => (
            Some(roi::extracted(crop, m, cfg.query_roi_slack, snap, w, h)),
            Some(roi::needed(crop, m, w, h)),
        ),
        // a masked query is per object: extract it over the whole frame
        (None, Some(_)) => (Some([0, 0, w, h]), Some([0, 0, w, h])),
        (None, None) => (None, None),
    };
    let mask = cfg
        .masks
        .query_mask_radius
        .zip(roi)
        .map(|(r, region)| QueryMask::from_opacity(&view, region, cfg.masks.min_opacity, r));
    // Per-level regions (unmasked query): level l gets the margin scaled by its stride ([`roi::level_margin`]).
    let per_level = match cfg.query_roi_margin {
        Some(m) if mask.is_none() && cfg.query_roi_per_level => Some(
            strides
                .iter()
                .map(|&s| {
                    let ml = roi::level_margin(m, s, snap);
                    (
                        roi::extracted(crop, ml, cfg.query_roi_slack, s, w, h),
                        roi::needed(crop, ml, w, h),
                    )
                })
                .collect::<Vec<_>>(),
        ),
        _ => None,
    };
    let (rois, wants): (Option<Vec<Region>>, Option<Vec<Region>>) = match &per_level {
        Some(v) => (
            Some(v.iter().map(|r| r.0).collect()),
            Some(v.iter().map(|r| r.1).collect()),
        ),
        None => (roi.map(|r| vec![r]), want.map(|r| vec![r])),
    };
    let reusable = mask.is_none()
        && match (&*roi_query, &wants) {
            (Some((have, _)), Some(want)) => {
                have.len() == want.len() && have.iter().zip(want).all(|(h, w)| roi::covers(*h, *w))
            }
            _ => false,
        };
    let with_depth = query.depth.is_some() && cfg.depth.active();
    // The reference side and the query's features are independent: extracted concurrently.
    let ((prep, ref_s, fit), fresh) = rayon::join(
        || {
            let t = Instant::now();
            let fit = cfg
                .shading
                .as_ref()
                .filter(|sh| sh.with_depth || !with_depth)
                .and_then(|sh| super::shading::transfer(&mut view, &query.rgb, pose, sh));
            if cfg.composite_background {
                view = view.composited_over(&query.rgb);
            }
            if let Some(m) = &mask {
                m.apply(&mut view.rgb, view.crop_offset);
            }
            let prep = PreparedReference::new(&view, points_obj, extractor, &cfg.masks);
            (prep, t.elapsed().as_secs_f64(), fit)
        },
        || {
            let t = Instant::now();
            let q = match (reusable, &per_level) {
                (true, _) => None,
                (false, Some(_)) => Some(rois.clone().map(|r| {
                    let q = query.with_level_rois(extractor, &r);
                    (r, q)
                })),
                (false, None) => Some(roi.map(|r| (vec![r], query.with_roi_masked(extractor, r, mask.as_ref())))),
            };
            (q, t.elapsed().as_secs_f64())
        },
    );
    let (fresh, query_s) = fresh;
    if let Some(q) = fresh {
        *roi_query = q;
    }
    (prep, [ref_s, query_s, t0.elapsed().as_secs_f64()], fit)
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
    let (mut ref_s, mut query_s, mut prep_s) = (0.0, 0.0, 0.0);
    let mut last_render: Option<Pose> = None;
    let mut roi_query: Option<(Vec<Region>, QueryFrame)> = None;
    let mut shading = Vec::new();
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
        let (prep, [r_s, q_s, p_s], fit) =
            prepare_pass_timed(view, &pose, points_obj, extractor, query, cfg, &mut roi_query);
        shading.push(fit);
        ref_s += r_s;
        query_s += q_s;
        prep_s += p_s;
        let q = roi_query.as_ref().map_or(query, |(_, q)| q);
        let t2 = Instant::now();
        // A prior over the whole pyramid is a prior on the frame's pose: every pass keeps it at the frame's start.
        let anchor = match &cfg.motion_prior {
            Some(m) if m.all_levels => init,
            _ => &pose,
        };
        let rep = align_anchored(&prep, q, &pose, anchor, cfg)?;
        align_s += t2.elapsed().as_secs_f64();
        pose = rep.pose;
        passes.push(rep);
    }
    Ok(RefineReport {
        pose,
        termination: passes.last().map_or(Termination::TooFewPoints, |p| p.termination),
        passes,
        render_seconds: render_s,
        prepare_seconds: prep_s,
        reference_features_seconds: ref_s,
        query_features_seconds: query_s,
        align_seconds: align_s,
        shading,
    })
}
