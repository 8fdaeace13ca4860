//! What an alignment returns besides the pose: termination reasons, per-level costs and counts, timings.

use geometry::Pose;
use serde::{Deserialize, Serialize};

/// Why a level (or the whole alignment) stopped. Only [`Termination::SolverFailed`] and
/// [`Termination::TooFewPoints`] mean that the pose was not improved at that level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Termination {
    /// An accepted step was below both step tolerances.
    Step,
    /// The gradient fell below its tolerance.
    Gradient,
    /// No step lowered the cost before the damping reached its cap (a local minimum at this resolution).
    NoDecrease,
    /// The per-level iteration cap was reached.
    MaxIterations,
    /// Fewer valid points than `min_points`; the level was skipped.
    TooFewPoints,
    /// The linear solve failed even with its fallbacks.
    SolverFailed,
}

impl Termination {
    /// Whether the optimizer stopped because it was done (step, gradient or no further decrease).
    pub fn converged(self) -> bool {
        matches!(
            self,
            Termination::Step | Termination::Gradient | Termination::NoDecrease
        )
    }
}

/// Diagnostics of one pyramid level.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LevelReport {
    /// The level's stride.
    pub stride: u32,
    /// Iterations run (candidate evaluations).
    pub iterations: usize,
    /// Accepted steps.
    pub accepted: usize,
    /// Cost per point at the start of the level.
    pub initial_cost: f64,
    /// Cost per point at the end of the level.
    pub final_cost: f64,
    /// Points taking part (weight > 0, reference feature valid).
    pub points: usize,
    /// Points with a valid feature residual at the final pose.
    pub valid_features: usize,
    /// Points with a valid depth residual at the final pose.
    pub valid_depth: usize,
    /// Linear solves that needed a fallback (shifted Cholesky or SVD).
    pub solver_fallbacks: usize,
    /// Why the level stopped.
    pub termination: Termination,
    /// Wall time of the level, seconds.
    pub seconds: f64,
    /// With `depth.free_feature_range`: the features' range offset δ at the end of the level, metres (+ = the
    /// features see the object farther than the pose and the depth put it; a template rendered too small shows as
    /// a positive δ). `None` where the level ran without it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feature_range_m: Option<f64>,
    /// With `masks.feature_outliers` applied at this level: the points it left out (at the level's start pose).
    /// `None` where it did not run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feature_outliers: Option<usize>,
}

/// The result of aligning one object in one frame.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AlignReport {
    /// The refined pose (object → camera).
    #[serde(with = "pose_rows")]
    pub pose: Pose,
    /// Termination of the finest level that ran (or `TooFewPoints` if none did).
    pub termination: Termination,
    /// Per level, coarse to fine.
    pub levels: Vec<LevelReport>,
    /// Points visible in the reference.
    pub points_visible: usize,
    /// Visible points given weight 0 by the occlusion mask.
    pub points_occluded: usize,
    /// Seconds spent on masks and set-up before the first level.
    pub setup_seconds: f64,
    /// Seconds spent in the LM levels.
    pub optimize_seconds: f64,
}

pub(crate) mod pose_rows {
    use geometry::{pose_from_rows, pose_to_rows, Pose};
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(p: &Pose, s: S) -> Result<S::Ok, S::Error> {
        pose_to_rows(p).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Pose, D::Error> {
        Ok(pose_from_rows(&<[[f64; 4]; 4]>::deserialize(d)?))
    }
}
