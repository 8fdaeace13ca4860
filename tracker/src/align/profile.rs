//! Cost profiles for diagnosis: the optimizer's cost per level at given poses, for one reference.
//!
//! `cost_profile` renders and prepares the reference at `reference_pose` exactly as [`super::refine`]'s first
//! pass does (compositing, region-of-interest query features, query mask, occlusion weights at the reference pose), then
//! evaluates the per-point cost of every level at each pose of `poses` without optimising. Scanning poses along
//! the viewing ray through the ground truth shows where the cost's minimum lies and how flat it is.

use geometry::Pose;
use nalgebra::Point3;
use serde::Serialize;

use super::config::AlignConfig;
use super::optimizer::occlusion_weights;
use super::query::QueryFrame;
use super::reference::{ReferenceRenderer, RenderError};
use super::residuals::{accumulate, participating_capped};
use crate::features::FeatureExtractor;

/// The cost of one level at one pose.
#[derive(Debug, Clone, Serialize)]
pub struct LevelCost {
    /// The level's stride.
    pub stride: u32,
    /// Cost per participating point (as the optimizer sees it).
    pub cost: f64,
    /// Participating points.
    pub points: usize,
    /// Points with a valid feature sample.
    pub valid_features: usize,
    /// Points with a valid depth sample.
    pub valid_depth: usize,
}

/// Per pose of `poses`, the cost of every level (coarse to fine) against the reference rendered at `reference_pose`.
pub fn cost_profile(
    renderer: &dyn ReferenceRenderer,
    points_obj: &[Point3<f64>],
    extractor: &dyn FeatureExtractor,
    query: &QueryFrame,
    reference_pose: &Pose,
    poses: &[Pose],
    cfg: &AlignConfig,
) -> Result<Vec<Vec<LevelCost>>, RenderError> {
    let view = renderer.render(&query.k, reference_pose)?;
    let (prep, roi_query) = super::refine::prepare_pass(view, reference_pose, points_obj, extractor, query, cfg);
    let q = roi_query.as_ref().unwrap_or(query);
    let (weights, _) = occlusion_weights(&prep, q, reference_pose, cfg);
    let levels: Vec<(usize, Vec<usize>)> = (0..prep.strides.len())
        .map(|l| {
            let cap = cfg.masks.silhouette_margin_max_px.unwrap_or(f64::INFINITY);
            (
                l,
                participating_capped(&prep, l, &weights, cfg.masks.silhouette_margin, cap),
            )
        })
        .collect();
    Ok(poses
        .iter()
        .map(|pose| {
            levels
                .iter()
                .map(|(l, pts)| {
                    let n = accumulate(pose, &prep, q, *l, pts, &weights, cfg, false, None);
                    LevelCost {
                        stride: prep.strides[*l],
                        cost: n.cost,
                        points: pts.len(),
                        valid_features: n.valid_features,
                        valid_depth: n.valid_depth,
                    }
                })
                .collect()
        })
        .collect())
}
