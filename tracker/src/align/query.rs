//! The query frame as the optimizer sees it: its camera, its colour and optional sensor depth, and a feature
//! pyramid of either the whole frame or a region of interest.
//!
//! Full-frame features ([`QueryFrame::new`]) are extracted once per frame and shared by every object;
//! region-of-interest features ([`QueryFrame::with_roi`], used by [`super::refine`] when
//! `AlignConfig::query_roi_margin` is set) cover only the pixels around one object and are much cheaper.
//! Colour and depth are shared (`Arc`), so deriving a region-of-interest frame copies no image.

use std::sync::Arc;
use std::time::Instant;

use geometry::Intrinsics;

use super::query_mask::QueryMask;
use crate::features::{FeatureExtractor, FeaturePyramid};
use crate::lie::camera::{crop_intrinsics, scale_intrinsics};
use crate::lie::ChannelMap;

/// A frame prepared for alignment.
#[derive(Debug, Clone)]
pub struct QueryFrame {
    /// The full-image camera.
    pub k: Intrinsics,
    /// The frame's colour, 3 channels in [0, 1] (kept to composite references over the real background).
    pub rgb: Arc<ChannelMap>,
    /// Feature pyramid, coarse to fine, of the region whose top-left full-image pixel is `feature_origin`
    /// (empty for a frame built with [`QueryFrame::without_features`]).
    pub features: FeaturePyramid,
    /// Full-image pixel of the feature region's top-left pixel (`[0, 0]` for full-frame features).
    pub feature_origin: [u32; 2],
    /// Per level, the full-image pixel of that level's region's top-left pixel, where the levels cover different
    /// regions ([`QueryFrame::with_level_rois`]); empty: every level starts at `feature_origin`.
    pub level_origins: Vec<[u32; 2]>,
    /// Sensor z-depth, metres, 1 channel, full image; 0 = no measurement.
    pub depth: Option<Arc<ChannelMap>>,
    /// Z-depth of *other* tracked objects rendered at their estimates, metres, 1 channel, full image; 0 = none
    /// there. Used only by the occlusion mask (a point behind it gets no weight), in RGB as in RGB-D; never as a
    /// depth measurement.
    pub occluder_depth: Option<Arc<ChannelMap>>,
    /// Seconds spent extracting the features.
    pub extract_seconds: f64,
}

impl QueryFrame {
    /// Extracts the features of the whole of `rgb` (3 channels in [0, 1]) and keeps `depth` (metres) if given.
    pub fn new(rgb: &ChannelMap, depth: Option<ChannelMap>, k: Intrinsics, extractor: &dyn FeatureExtractor) -> Self {
        let t0 = Instant::now();
        let features = extractor.extract(rgb);
        QueryFrame {
            k,
            rgb: Arc::new(rgb.clone()),
            features,
            feature_origin: [0, 0],
            level_origins: Vec::new(),
            depth: depth.map(Arc::new),
            occluder_depth: None,
            extract_seconds: t0.elapsed().as_secs_f64(),
        }
    }

    /// A frame without features, for callers that let [`super::refine`] extract them per object
    /// (`query_roi_margin`).
    pub fn without_features(rgb: ChannelMap, depth: Option<ChannelMap>, k: Intrinsics) -> Self {
        QueryFrame {
            k,
            rgb: Arc::new(rgb),
            features: FeaturePyramid::default(),
            feature_origin: [0, 0],
            level_origins: Vec::new(),
            depth: depth.map(Arc::new),
            occluder_depth: None,
            extract_seconds: 0.0,
        }
    }

    /// The same frame with `depth` as the depth of other objects in front of the one aligned (see
    /// [`QueryFrame::occluder_depth`]); it must have the colour's size.
    pub fn with_occluder_depth(mut self, depth: Option<ChannelMap>) -> Self {
        debug_assert!(depth
            .as_ref()
            .is_none_or(|d| d.width == self.rgb.width && d.height == self.rgb.height && d.channels == 1));
        self.occluder_depth = depth.map(Arc::new);
        self
    }

    /// The same frame with features of the region `[x0, y0, width, height]` (clamped to the image) only.
    pub fn with_roi(&self, extractor: &dyn FeatureExtractor, roi: [u32; 4]) -> Self {
        self.with_roi_masked(extractor, roi, None)
    }

    /// [`QueryFrame::with_roi`], the crop's pixels outside `mask` set to 0 before the features are extracted.
    pub fn with_roi_masked(&self, extractor: &dyn FeatureExtractor, roi: [u32; 4], mask: Option<&QueryMask>) -> Self {
        let t0 = Instant::now();
        let ([x0, y0], mut crop) = self.crop_rgb(roi);
        if let Some(m) = mask {
            m.apply(&mut crop, [x0, y0]);
        }
        let features = extractor.extract(&crop);
        QueryFrame {
            k: self.k,
            rgb: self.rgb.clone(),
            features,
            feature_origin: [x0, y0],
            level_origins: Vec::new(),
            depth: self.depth.clone(),
            occluder_depth: self.occluder_depth.clone(),
            extract_seconds: t0.elapsed().as_secs_f64(),
        }
    }

    /// The same frame with each level `l` of the extractor's pyramid extracted over its own region `rois[l]`
    /// (`[x0, y0, width, height]`, clamped to the image): finer levels need less context around the object than
    /// coarse ones. `rois` has one region per level, coarse to fine.
    pub fn with_level_rois(&self, extractor: &dyn FeatureExtractor, rois: &[[u32; 4]]) -> Self {
        let t0 = Instant::now();
        let mut levels = Vec::new();
        let mut origins = Vec::new();
        for (&stride, &roi) in extractor.strides().iter().zip(rois) {
            let region = self.clamped(roi);
            if let Some(level) = extractor.extract_level_in(&self.rgb, region, stride) {
                levels.push(level);
                origins.push([region[0] as u32, region[1] as u32]);
            }
        }
        QueryFrame {
            k: self.k,
            rgb: self.rgb.clone(),
            features: FeaturePyramid { levels },
            feature_origin: origins.last().copied().unwrap_or([0, 0]),
            level_origins: origins,
            depth: self.depth.clone(),
            occluder_depth: self.occluder_depth.clone(),
            extract_seconds: t0.elapsed().as_secs_f64(),
        }
    }

    /// The colour of the region `[x0, y0, width, height]` clamped to the image (at least 2 × 2), with its origin.
    fn crop_rgb(&self, roi: [u32; 4]) -> ([u32; 2], ChannelMap) {
        let region = self.clamped(roi);
        (
            [region[0] as u32, region[1] as u32],
            crate::features::ops::crop(&self.rgb, region),
        )
    }

    /// The region `[x0, y0, width, height]` clamped to the image (at least 2 × 2).
    fn clamped(&self, roi: [u32; 4]) -> [usize; 4] {
        let [x0, y0, w, h] = roi;
        let x0 = x0.min(self.rgb.width.saturating_sub(2) as u32) as usize;
        let y0 = y0.min(self.rgb.height.saturating_sub(2) as u32) as usize;
        let w = (w as usize).min(self.rgb.width - x0).max(2);
        let h = (h as usize).min(self.rgb.height - y0).max(2);
        [x0, y0, w, h]
    }

    /// The camera of pyramid level `level` (its stride, its region's origin): what its feature map is sampled with.
    pub fn level_k(&self, level: usize) -> Intrinsics {
        let l = &self.features.levels[level];
        let [x0, y0] = self.level_origins.get(level).copied().unwrap_or(self.feature_origin);
        let full = crop_intrinsics(
            &self.k,
            x0,
            y0,
            l.map.width as u32 * l.stride,
            l.map.height as u32 * l.stride,
        );
        scale_intrinsics(&full, l.stride)
    }

    /// The camera of the feature region at full resolution (principal point shifted by `feature_origin`).
    pub fn feature_k(&self) -> Intrinsics {
        let (w, h) = self.features.levels.last().map_or((self.k.width, self.k.height), |l| {
            (l.map.width as u32 * l.stride, l.map.height as u32 * l.stride)
        });
        crop_intrinsics(&self.k, self.feature_origin[0], self.feature_origin[1], w, h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::GradientExtractor;

    #[test]
    fn per_level_regions_sample_like_full_frame_features_away_from_their_borders() {
        let (w, h) = (160usize, 120usize);
        let mut rgb = ChannelMap::zeros(w, h, 3);
        for y in 0..h {
            for x in 0..w {
                let p = rgb.pixel_mut(x, y);
                p[0] = (0.5 + 0.3 * (x as f32 * 0.21).sin() * (y as f32 * 0.13).cos()).clamp(0.0, 1.0);
                p[1] = (0.4 + 0.2 * ((x + 2 * y) as f32 * 0.09).sin()).clamp(0.0, 1.0);
                p[2] = 0.3 + 0.001 * x as f32;
            }
        }
        let k = Intrinsics {
            fx: 300.0,
            fy: 310.0,
            cx: 79.3,
            cy: 61.1,
            width: w as u32,
            height: h as u32,
        };
        let ext = GradientExtractor::default();
        let full = QueryFrame::new(&rgb, None, k, &ext);
        // Regions snapped to each level's stride, shrinking with it (coarse to fine), all around (80, 60).
        let rois = [[16, 0, 128, 120], [40, 20, 80, 80], [57, 37, 46, 46]];
        let q = QueryFrame::without_features(rgb.clone(), None, k).with_level_rois(&ext, &rois);
        assert_eq!(q.level_origins, vec![[16, 0], [40, 20], [57, 37]]);
        let (mut a, mut b) = (vec![0.0; 9], vec![0.0; 9]);
        for l in 0..3 {
            let (kf, kq) = (full.level_k(l), q.level_k(l));
            let s = full.features.levels[l].stride as f64;
            // full-image point (80.4, 59.7) in each level's pixel coordinates
            let at = |kl: &Intrinsics| (kl.cx + (80.4 - k.cx) / s, kl.cy + (59.7 - k.cy) / s);
            let ((uf, vf), (uq, vq)) = (at(&kf), at(&kq));
            assert!(full.features.levels[l].map.sample(uf, vf, &mut a));
            assert!(q.features.levels[l].map.sample(uq, vq, &mut b));
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() < 1e-5, "level {l}: {a:?} vs {b:?}");
            }
        }
    }
}
