//! Dense feature extractors producing L2-normalised coarse-to-fine pyramids.
//!
//! # Contract
//! - Input: an RGB image as a 3-channel [`ChannelMap`] of f32 in [0, 1] (linear or sRGB, the extractor does not care).
//! - Output: a [`FeaturePyramid`], levels ordered **coarse to fine**, each a C-channel map at an integer stride `s`
//!   whose pixel `j` is centred at full-resolution `s·j + (s − 1)/2` (block averaging; use
//!   [`crate::lie::camera::scale_intrinsics`] for the level's camera).
//! - Every pixel's feature vector is L2-normalised: `f / sqrt(‖f‖² + ε²)` with a tiny ε, so flat or black pixels give
//!   (near) zero vectors instead of amplified noise. Norms are therefore ≤ 1 and residual norms ≤ 2.
//! - The trait is all the optimizer sees: a learned CNN fits behind [`FeatureExtractor`] unchanged.
//!
//! Shipped extractors: [`rgb::RgbExtractor`] (raw colour, the ablation baseline),
//! [`gradient::GradientExtractor`] (the default: local-contrast-normalised colour and its gradients on a Gaussian
//! pyramid, invariant to per-channel gain and bias up to the contrast floor) and [`learned::LearnedExtractor`] (a
//! small U-Net trained on renders by `features/`, run through ONNX Runtime loaded at run time).

pub mod gradient;
pub mod learned;
pub mod ops;
pub mod rgb;

pub use gradient::{GradientConfig, GradientExtractor};
pub use learned::{LearnedConfig, LearnedError, LearnedExtractor};
pub use rgb::RgbExtractor;

use std::sync::Arc;

use crate::lie::ChannelMap;

/// One level of a feature pyramid.
#[derive(Debug, Clone)]
pub struct FeatureLevel {
    /// Integer stride relative to the input image (1 = full resolution).
    pub stride: u32,
    /// The C-channel, per-pixel L2-normalised feature map.
    pub map: ChannelMap,
}

/// A coarse-to-fine feature pyramid (index 0 is the coarsest level).
#[derive(Debug, Clone, Default)]
pub struct FeaturePyramid {
    /// Levels, coarse to fine.
    pub levels: Vec<FeatureLevel>,
}

/// A dense feature extractor. Implementations must be deterministic and thread-safe.
pub trait FeatureExtractor: Send + Sync {
    /// A short name for reports and configs (e.g. `"rgb"`, `"gradient"`).
    fn name(&self) -> &str;
    /// Channels per feature vector (the same at every level).
    fn channels(&self) -> usize;
    /// Strides of the levels, coarse to fine.
    fn strides(&self) -> Vec<u32>;
    /// Extracts the pyramid from a 3-channel RGB image in [0, 1].
    fn extract(&self, rgb: &ChannelMap) -> FeaturePyramid;
    /// The level of stride `stride` alone (equal to that level of [`FeatureExtractor::extract`]); the default
    /// extracts the whole pyramid and keeps the level.
    fn extract_level(&self, rgb: &ChannelMap, stride: u32) -> Option<FeatureLevel> {
        self.extract(rgb).levels.into_iter().find(|l| l.stride == stride)
    }
    /// The level of stride `stride` of the region `[x0, y0, width, height]` of `image` (inside it), equal to
    /// [`FeatureExtractor::extract_level`] of the region's copy ([`ops::crop`]), which the default makes. An
    /// extractor on a device overrides it to keep `image` there: a frame whose levels cover different regions is then
    /// uploaded once.
    fn extract_level_in(&self, image: &Arc<ChannelMap>, region: [usize; 4], stride: u32) -> Option<FeatureLevel> {
        self.extract_level(&ops::crop(image, region), stride)
    }
}

/// The extractor selected by name: `"rgb"` or `"gradient"` (the default); `None` for an unknown name.
pub fn by_name(name: &str, strides: &[u32]) -> Option<Box<dyn FeatureExtractor>> {
    match name {
        "rgb" => Some(Box::new(RgbExtractor::new(strides.to_vec()))),
        "gradient" => Some(Box::new(GradientExtractor::new(GradientConfig {
            strides: strides.to_vec(),
            ..GradientConfig::default()
        }))),
        _ => None,
    }
}

/// Default pyramid strides, coarse to fine.
pub const DEFAULT_STRIDES: [u32; 3] = [4, 2, 1];
