//! The raw-colour extractor: block-averaged RGB, L2-normalised per pixel (the ablation baseline).
//!
//! Normalising raw colour keeps chromaticity: it is invariant to a common gain, but not to a bias or to per-channel
//! gains, which is what the default [`super::GradientExtractor`] adds.

use super::{ops, FeatureExtractor, FeatureLevel, FeaturePyramid};
use crate::lie::ChannelMap;

/// Raw RGB features at the given strides.
#[derive(Debug, Clone)]
pub struct RgbExtractor {
    strides: Vec<u32>,
}

impl RgbExtractor {
    /// An extractor with `strides` (coarse to fine).
    pub fn new(strides: Vec<u32>) -> Self {
        RgbExtractor { strides }
    }
}

impl Default for RgbExtractor {
    fn default() -> Self {
        Self::new(super::DEFAULT_STRIDES.to_vec())
    }
}

impl FeatureExtractor for RgbExtractor {
    fn name(&self) -> &str {
        "rgb"
    }
    fn channels(&self) -> usize {
        3
    }
    fn strides(&self) -> Vec<u32> {
        self.strides.clone()
    }
    fn extract(&self, rgb: &ChannelMap) -> FeaturePyramid {
        let levels = self.strides.iter().map(|&s| rgb_level(rgb, s)).collect();
        FeaturePyramid { levels }
    }
    fn extract_level(&self, rgb: &ChannelMap, stride: u32) -> Option<FeatureLevel> {
        self.strides.contains(&stride).then(|| rgb_level(rgb, stride))
    }
}

/// The level of stride `s`: block average, normalised.
fn rgb_level(rgb: &ChannelMap, s: u32) -> FeatureLevel {
    let mut map = ops::downsample(rgb, s);
    ops::l2_normalise(&mut map, 1e-3);
    FeatureLevel { stride: s, map }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_have_strides_sizes_and_unit_norms() {
        let img = ChannelMap::from_vec(16, 8, 3, (0..384).map(|i| (i % 7) as f32 / 7.0 + 0.1).collect()).unwrap();
        let p = RgbExtractor::new(vec![4, 2, 1]).extract(&img);
        let sizes: Vec<_> = p.levels.iter().map(|l| (l.stride, l.map.width, l.map.height)).collect();
        assert_eq!(sizes, vec![(4, 4, 2), (2, 8, 4), (1, 16, 8)]);
        for l in &p.levels {
            for px in l.map.data.chunks(3) {
                let n: f32 = px.iter().map(|v| v * v).sum();
                assert!((n - 1.0).abs() < 1e-3);
            }
        }
    }
}
