//! The default illumination-robust descriptor: local-contrast-normalised colour and its gradients.
//!
//! Per pyramid level (stride `s`, the input block-averaged first) and per colour channel `I`:
//! 1. `I₁ = G_{σ_pre} * I` (Gaussian pre-smoothing, level pixels);
//! 2. `n = (I₁ − μ) / sqrt(σ² + ε²)` with the Gaussian-windowed local mean `μ` and variance `σ²` (window `σ_win`);
//! 3. central-difference gradients `(∂n/∂x, ∂n/∂y)`.
//!
//! The feature is `[n_r, n_g, n_b, ∂ₓn_r, ∂ᵧn_r, …]` (9 channels, or 3 in grey mode), L2-normalised per pixel.
//! Step 2 cancels any per-channel gain `a` and bias `b` (`aI + b`) wherever the local contrast `aσ` is well above the
//! floor ε; gradients of `n` carry orientation, which is what gives the optimizer its slope.
//! Shading is not a gain of that kind (it varies across the object); `chromaticity` (off by default, measured in
//! `results/basin_notes.md`) first maps each pixel's colour to its chromaticity, which white light's shading leaves
//! unchanged, at the cost of the texture that has no hue (black print on white).

use super::{ops, FeatureExtractor, FeatureLevel, FeaturePyramid};
use crate::lie::ChannelMap;
use rayon::prelude::*;

/// `eps` of the per-pixel L2 normalisation (as [`ops::l2_normalise`] takes it).
const L2_EPS: f32 = 1e-3;

/// Parameters of [`GradientExtractor`]. Lengths are in pixels *of the level*, intensities in [0, 1] units.
#[derive(Debug, Clone, PartialEq)]
pub struct GradientConfig {
    /// Pyramid strides, coarse to fine.
    pub strides: Vec<u32>,
    /// Pre-smoothing σ, level pixels.
    pub sigma_pre: f32,
    /// Local mean/variance window σ, level pixels.
    pub sigma_window: f32,
    /// Contrast floor ε (intensity units): regions flatter than this are damped towards zero features.
    pub contrast_floor: f32,
    /// Use the three colour channels (9 features); `false` averages them to grey first (3 features).
    pub color: bool,
    /// Colour mode only: replace each pixel's colour by its chromaticity at a constant grey level,
    /// `0.5 · 3 I_c / (I_r + I_g + I_b + 0.03)`, before step 1 (invariant to the shading of white light).
    pub chromaticity: bool,
}

impl Default for GradientConfig {
    fn default() -> Self {
        GradientConfig {
            strides: super::DEFAULT_STRIDES.to_vec(),
            sigma_pre: 1.0,
            sigma_window: 3.0,
            contrast_floor: 0.01,
            color: true,
            chromaticity: false,
        }
    }
}

/// Local-contrast-normalised colour + gradient features (the default extractor).
#[derive(Debug, Clone, Default)]
pub struct GradientExtractor {
    cfg: GradientConfig,
}

impl GradientExtractor {
    /// An extractor with the given parameters.
    pub fn new(cfg: GradientConfig) -> Self {
        GradientExtractor { cfg }
    }

    /// The parameters.
    pub fn config(&self) -> &GradientConfig {
        &self.cfg
    }

    /// The normalised plane `n` of one colour plane (steps 1–2 of the module doc).
    fn normalised(&self, plane: &[f32], w: usize, h: usize) -> Vec<f32> {
        let eps2 = self.cfg.contrast_floor * self.cfg.contrast_floor;
        let i1 = ops::blur(plane, w, h, self.cfg.sigma_pre);
        let mu = ops::blur(&i1, w, h, self.cfg.sigma_window);
        let sq: Vec<f32> = i1.iter().map(|v| v * v).collect();
        let mu2 = ops::blur(&sq, w, h, self.cfg.sigma_window);
        i1.iter()
            .zip(mu.iter().zip(&mu2))
            .map(|(&i, (&m, &m2))| {
                let var = (m2 - m * m).max(0.0);
                (i - m) / (var + eps2).sqrt()
            })
            .collect()
    }

    /// The level of stride `s` of `rgb`.
    fn stride_level(&self, rgb: &ChannelMap, s: u32) -> FeatureLevel {
        FeatureLevel {
            stride: s,
            // stride 1 reads the input itself (no copy)
            map: match s {
                0 | 1 => self.level(rgb),
                _ => self.level(&ops::downsample(rgb, s)),
            },
        }
    }

    /// One level's feature map from the block-averaged image (colour planes in parallel).
    fn level(&self, img: &ChannelMap) -> ChannelMap {
        let (w, h) = (img.width, img.height);
        let planes: Vec<Vec<f32>> = if self.cfg.color && self.cfg.chromaticity {
            let mut p = vec![vec![0.0f32; w * h]; 3];
            for (i, px) in img.data.chunks(img.channels).enumerate() {
                let k = 1.5 / (px[0] + px[1] + px[2] + 0.03);
                for c in 0..3 {
                    p[c][i] = px[c] * k;
                }
            }
            p
        } else if self.cfg.color {
            (0..3).map(|c| ops::channel(img, c)).collect()
        } else {
            let mut g = vec![0.0f32; w * h];
            for (o, px) in g.iter_mut().zip(img.data.chunks(img.channels)) {
                *o = px.iter().sum::<f32>() / img.channels as f32;
            }
            vec![g]
        };
        let np = planes.len();
        let nc = np * 3;
        // Small maps are not worth a task each.
        let normalised: Vec<Vec<f32>> = if w * h >= 4096 {
            planes.par_iter().map(|p| self.normalised(p, w, h)).collect()
        } else {
            planes.iter().map(|p| self.normalised(p, w, h)).collect()
        };
        // Per pixel: the planes' values and central differences, then the L2 normalisation of
        // [`ops::l2_normalise`] (same operations in the same order, so the same bits), one row per task.
        if w == 0 || h == 0 {
            return ChannelMap::zeros(w, h, nc);
        }
        let mut data = vec![0.0f32; w * h * nc];
        let row_features = |y: usize, dst: &mut [f32]| {
            let (ym, yp) = (y.saturating_sub(1), (y + 1).min(h - 1));
            let dy = (yp - ym).max(1) as f32;
            let mut f = [0.0f32; 9];
            for x in 0..w {
                let (xm, xp) = (x.saturating_sub(1), (x + 1).min(w - 1));
                let dx = (xp - xm).max(1) as f32;
                for (pi, n) in normalised.iter().enumerate() {
                    f[pi] = n[y * w + x];
                    f[np + 2 * pi] = (n[y * w + xp] - n[y * w + xm]) / dx;
                    f[np + 2 * pi + 1] = (n[yp * w + x] - n[ym * w + x]) / dy;
                }
                let f = &f[..nc];
                let n2: f32 = f.iter().map(|v| v * v).sum();
                let inv = 1.0 / (n2 + L2_EPS * L2_EPS).sqrt();
                for (o, v) in dst[x * nc..(x + 1) * nc].iter_mut().zip(f) {
                    *o = v * inv;
                }
            }
        };
        if w * h >= 4096 {
            data.par_chunks_mut(w * nc)
                .enumerate()
                .for_each(|(y, dst)| row_features(y, dst));
        } else {
            data.chunks_mut(w * nc)
                .enumerate()
                .for_each(|(y, dst)| row_features(y, dst));
        }
        ChannelMap::from_vec(w, h, nc, data).expect("a map of the level's size")
    }
}

impl FeatureExtractor for GradientExtractor {
    fn name(&self) -> &str {
        "gradient"
    }
    fn channels(&self) -> usize {
        if self.cfg.color {
            9
        } else {
            3
        }
    }
    fn strides(&self) -> Vec<u32> {
        self.cfg.strides.clone()
    }
    fn extract(&self, rgb: &ChannelMap) -> FeaturePyramid {
        let levels = self.cfg.strides.iter().map(|&s| self.stride_level(rgb, s)).collect();
        FeaturePyramid { levels }
    }
    fn extract_level(&self, rgb: &ChannelMap, stride: u32) -> Option<FeatureLevel> {
        self.cfg
            .strides
            .contains(&stride)
            .then(|| self.stride_level(rgb, stride))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::RgbExtractor;
    use crate::lie::testing::Rng;

    /// A smooth random colour texture in [0.15, 0.65] (sum of seeded sinusoids).
    fn texture(seed: u64, w: usize, h: usize) -> ChannelMap {
        let mut rng = Rng::new(seed);
        let waves: Vec<[f64; 3]> = (0..12)
            .map(|_| [rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(0.0, 6.3)])
            .collect();
        let mut m = ChannelMap::zeros(w, h, 3);
        for y in 0..h {
            for x in 0..w {
                for c in 0..3 {
                    let mut s = 0.0;
                    for (i, wv) in waves.iter().enumerate().filter(|(i, _)| i % 3 == c) {
                        s += (wv[0] * x as f64 + wv[1] * y as f64 + wv[2] + i as f64).sin() * 0.25;
                    }
                    m.pixel_mut(x, y)[c] = (0.4 + 0.25 * s.tanh()) as f32;
                }
            }
        }
        m
    }

    fn mean_cosine(a: &FeaturePyramid, b: &FeaturePyramid) -> f64 {
        let (mut s, mut n) = (0.0, 0usize);
        for (la, lb) in a.levels.iter().zip(&b.levels) {
            let c = la.map.channels;
            for (pa, pb) in la.map.data.chunks(c).zip(lb.map.data.chunks(c)) {
                s += pa.iter().zip(pb).map(|(x, y)| (x * y) as f64).sum::<f64>();
                n += 1;
            }
        }
        s / n as f64
    }

    #[test]
    fn tolerates_30_percent_gain_and_bias() {
        let img = texture(41, 96, 64);
        let ext = GradientExtractor::default();
        let rgb = RgbExtractor::default();
        let f0 = ext.extract(&img);
        let r0 = rgb.extract(&img);
        for (gain, bias) in [(0.7, 0.12f32), (1.3, -0.12), (0.7, -0.12), (1.3, 0.12)] {
            // Per-channel gains/biases within ±30 % (bias relative to the mean intensity 0.4).
            let mut changed = img.clone();
            for px in changed.data.chunks_mut(3) {
                for (c, v) in px.iter_mut().enumerate() {
                    let g = gain * (1.0 + 0.05 * c as f32);
                    *v = g * *v + bias;
                }
            }
            let cos = mean_cosine(&f0, &ext.extract(&changed));
            let cos_rgb = mean_cosine(&r0, &rgb.extract(&changed));
            assert!(cos > 0.97, "gradient features changed: mean cosine {cos}");
            // The baseline is visibly less tolerant, so the test can tell the two apart.
            assert!(cos_rgb < cos, "rgb {cos_rgb} vs gradient {cos}");
        }
    }

    #[test]
    fn chromaticity_ignores_the_shading_of_white_light() {
        let img = texture(43, 96, 64);
        // Shading bands 0.5 … 1.5 (period ~25 px, like a curved surface under a lamp), the same factor on every
        // channel.
        let mut shaded = img.clone();
        for y in 0..img.height {
            for x in 0..img.width {
                let s = 1.0 + 0.5 * ((x as f32 + 0.5 * y as f32) / 4.0).sin();
                for v in shaded.pixel_mut(x, y) {
                    *v *= s;
                }
            }
        }
        let chroma = GradientExtractor::new(GradientConfig {
            chromaticity: true,
            ..Default::default()
        });
        let plain = GradientExtractor::default();
        let c_chroma = mean_cosine(&chroma.extract(&img), &chroma.extract(&shaded));
        let c_plain = mean_cosine(&plain.extract(&img), &plain.extract(&shaded));
        // Not exactly 1: the +0.03 in the denominator keeps dark pixels finite.
        assert!(
            c_chroma > 0.99,
            "chromaticity features changed under shading: mean cosine {c_chroma}"
        );
        assert!(c_plain < c_chroma - 0.01, "colour {c_plain} vs chromaticity {c_chroma}");
    }

    /// The level as it was computed before the per-pixel fusion: every plane's values and central differences
    /// written into the map, then [`ops::l2_normalise`] over it.
    fn level_unfused(ext: &GradientExtractor, img: &ChannelMap) -> ChannelMap {
        let (w, h) = (img.width, img.height);
        let planes: Vec<Vec<f32>> = (0..3).map(|c| ops::channel(img, c)).collect();
        let np = planes.len();
        let nc = np * 3;
        let mut out = ChannelMap::zeros(w, h, nc);
        for (pi, p) in planes.iter().enumerate() {
            let n = ext.normalised(p, w, h);
            for y in 0..h {
                let (ym, yp) = (y.saturating_sub(1), (y + 1).min(h - 1));
                for x in 0..w {
                    let (xm, xp) = (x.saturating_sub(1), (x + 1).min(w - 1));
                    let o = out.pixel_mut(x, y);
                    o[pi] = n[y * w + x];
                    o[np + 2 * pi] = (n[y * w + xp] - n[y * w + xm]) / (xp - xm).max(1) as f32;
                    o[np + 2 * pi + 1] = (n[yp * w + x] - n[ym * w + x]) / (yp - ym).max(1) as f32;
                }
            }
        }
        ops::l2_normalise(&mut out, 1e-3);
        out
    }

    #[test]
    fn the_fused_level_is_bit_identical_to_gradients_then_normalisation() {
        // Large enough for the row-parallel path, and a small one for the serial path; odd sizes for the borders.
        for (w, h) in [(97, 61), (13, 7), (1, 5)] {
            let img = texture(44, w, h);
            let ext = GradientExtractor::default();
            let fused = ext.level(&img);
            let plain = level_unfused(&ext, &img);
            assert_eq!((fused.width, fused.height, fused.channels), (w, h, 9));
            let same = fused
                .data
                .iter()
                .zip(&plain.data)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "{w}×{h}: the fused level differs from the unfused one");
        }
    }

    #[test]
    fn features_are_normalised_and_discriminative() {
        let img = texture(42, 64, 48);
        let p = GradientExtractor::default().extract(&img);
        assert_eq!(p.levels.len(), 3);
        let fine = &p.levels[2].map;
        assert_eq!(fine.channels, 9);
        for px in fine.data.chunks(9) {
            let n: f32 = px.iter().map(|v| v * v).sum();
            assert!(n <= 1.0 + 1e-5);
        }
        // Features of distant pixels differ: the mean cosine of a shifted copy is well below 1.
        let (mut s, mut n) = (0.0, 0);
        for y in 0..fine.height {
            for x in 0..fine.width - 8 {
                let a = fine.pixel(x, y);
                let b = fine.pixel(x + 8, y);
                s += a.iter().zip(b).map(|(p, q)| p * q).sum::<f32>();
                n += 1;
            }
        }
        assert!(s / (n as f32) < 0.6, "shifted cosine {}", s / n as f32);
    }
}
