//! PixLoc-style Levenberg–Marquardt alignment over SE(3): feature-metric and depth residuals, masks, diagnostics.
//!
//! # Contract
//! - Unknown: `T_cam_obj`, updated by left perturbation `T ← exp(δ)·T`, δ = (t, ω) in metres and radians.
//! - Residuals at the object points visible in the reference render ([`reference`]): feature
//!   `F_q(π(T·P_i)) − F_ref,i` and, with sensor depth, the depth term of the paper's eq. 2 and 5
//!   ([`residuals`] has the exact definitions, Jacobian layout and scaling).
//! - Robust cost: Barron α = 0 with scale c ([`robust`]); per-point weights `w_i` (occlusion mask → 0).
//! - LM with damping on the Hessian diagonal, Cholesky with fallbacks ([`solve`]), coarse to fine, stopping rules and
//!   iteration caps in [`optimizer`]; configuration in [`config`], diagnostics in [`report`].
//!
//! Typical use: build the frame's [`QueryFrame`] once, then [`refine`] each object with its
//! [`ReferenceRenderer`] (the NeRF), its surface points and the shared [`crate::features::FeatureExtractor`];
//! `refine` renders a [`ReferenceView`] at the current estimate, in RGB shades it like the frame ([`shading`]),
//! builds a [`PreparedReference`] and calls [`align`] (the optimizer proper), `passes` times.

pub mod cache;
pub mod config;
pub mod multi;
pub mod nerf_renderer;
pub mod optimizer;
pub mod profile;
pub mod query;
pub mod query_mask;
pub mod reference;
pub mod refine;
pub mod report;
pub mod residuals;
pub mod robust;
pub mod roi;
pub mod shading;
pub mod solve;
pub mod synthetic;

pub use cache::{CacheConfig, CacheStats, CachedRenderer, ReferenceCache};
pub use config::{
    AlignConfig, AxialNoise, DepthConfig, DepthGradient, FeatureOutliers, LmConfig, MaskConfig, MotionPrior,
};
pub use multi::{refine_all, ObjectState};
pub use nerf_renderer::{view_from_render, BakedGridRenderer};
pub use optimizer::{align, AlignError};
pub use query::QueryFrame;
pub use reference::{points_from_view, PreparedReference, ReferenceRenderer, ReferenceView, RenderError};
pub use refine::{refine, RefineError, RefineReport};
pub use report::{AlignReport, LevelReport, Termination};
pub use shading::{ShadingConfig, ShadingFit};

#[cfg(test)]
mod convergence_tests;
