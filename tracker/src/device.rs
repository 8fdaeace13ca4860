//! Where a frame's two heavy stages run: the baked grid's reference render and the gradient feature pyramid.
//!
//! # Contract
//! - [`Device::Cpu`] (the default) is this crate's own code, unchanged. [`Device::Gpu`] runs both stages through an
//!   [`Accelerator`], which a crate outside this one implements (the workspace's `gpu` crate, wgpu compute shaders):
//!   this crate never links a GPU API.
//! - An accelerator's renderer answers what [`crate::align::BakedGridRenderer::render`] answers for the same grid,
//!   crop bounds, margin and scale, and its extractor what [`crate::features::GradientExtractor`] answers for the
//!   same configuration, within the tolerances the implementation documents and tests (the `gpu` crate: colour
//!   1/255, depth 0.1 mm, opacity 10⁻³, features 10⁻⁴). Everything else (visibility, masks, shading, the
//!   optimizer) stays on the CPU and sees the same types.
//! - An accelerator uploads a grid once, however many renderers of it are asked for.

use serde::{Deserialize, Serialize};

use crate::align::{BakedGridRenderer, ReferenceRenderer};
use crate::features::{FeatureExtractor, GradientConfig};

/// Where the reference render and the feature pyramids run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Device {
    /// This crate's CPU code.
    #[default]
    Cpu,
    /// An [`Accelerator`] (a GPU adapter, or a software one such as Mesa's lavapipe).
    Gpu,
}

impl Device {
    /// `"cpu"` or `"gpu"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Device::Cpu => "cpu",
            Device::Gpu => "gpu",
        }
    }
}

/// Why an accelerator cannot take a stage.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct DeviceError(pub String);

/// A device running the baked grid's reference render and the gradient pyramid (see the module contract).
pub trait Accelerator: Send + Sync {
    /// The adapter in one line, for records (name, API, kind), e.g. `llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan,
    /// software (CPU), driver Mesa 22.3.6 (LLVM 15.0.6))`.
    fn adapter(&self) -> String;
    /// A renderer drawing what `cpu` draws (same grid, crop bounds, margin and scale).
    fn baked_renderer(&self, cpu: &BakedGridRenderer<'static>) -> Result<Box<dyn ReferenceRenderer>, DeviceError>;
    /// An extractor returning what `GradientExtractor::new(cfg.clone())` returns.
    fn gradient_extractor(&self, cfg: &GradientConfig) -> Result<Box<dyn FeatureExtractor>, DeviceError>;
}
