//! Multi-channel f32 maps and their bilinear sampling with image gradients.
//!
//! # Contract
//! - [`ChannelMap`] stores `height × width × channels` f32 values row-major, channels innermost (HWC).
//! - Pixel `(x, y)` holds the value at continuous coordinates `(u, v) = (x, y)` (pixel centres at integers).
//! - Bilinear interpolation between the four surrounding centres; the returned gradient `(∂/∂u, ∂/∂v)` is the exact
//!   derivative of that interpolant (piecewise constant across cells), so it agrees with finite differences inside a
//!   cell. A sample is valid iff `0 ≤ u ≤ width − 1` and `0 ≤ v ≤ height − 1`; an invalid sample returns `false` and
//!   leaves the outputs untouched (a mask, not an error).
//! - [`ChannelMap::sample_depth`] additionally treats a zero among the four neighbours (no measurement), or a spread
//!   of the four beyond `max_jump` (a depth discontinuity), as invalid.

/// A dense `height × width × channels` f32 map (HWC, row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelMap {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Channels per pixel.
    pub channels: usize,
    /// `height·width·channels` values.
    pub data: Vec<f32>,
}

/// Why a depth sample is invalid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DepthInvalid {
    /// Outside the map.
    Outside,
    /// A neighbour has no measurement (0) or is not finite.
    Missing,
    /// The neighbours span more than the allowed jump.
    Discontinuity,
}

/// Corner indices and weights of a bilinear sample.
struct Cell {
    i00: usize,
    i10: usize,
    i01: usize,
    i11: usize,
    a: f64,
    b: f64,
}

impl ChannelMap {
    /// A map filled with zeros.
    pub fn zeros(width: usize, height: usize, channels: usize) -> Self {
        ChannelMap {
            width,
            height,
            channels,
            data: vec![0.0; width * height * channels],
        }
    }

    /// Wraps existing HWC data; `None` when the length does not match.
    pub fn from_vec(width: usize, height: usize, channels: usize, data: Vec<f32>) -> Option<Self> {
        (data.len() == width * height * channels).then_some(ChannelMap {
            width,
            height,
            channels,
            data,
        })
    }

    /// The channels of pixel `(x, y)`.
    #[inline]
    pub fn pixel(&self, x: usize, y: usize) -> &[f32] {
        let i = (y * self.width + x) * self.channels;
        &self.data[i..i + self.channels]
    }

    /// The channels of pixel `(x, y)`, mutable.
    #[inline]
    pub fn pixel_mut(&mut self, x: usize, y: usize) -> &mut [f32] {
        let i = (y * self.width + x) * self.channels;
        &mut self.data[i..i + self.channels]
    }

    /// Whether `(u, v)` lies in the sampleable area `[0, w−1] × [0, h−1]`.
    #[inline]
    pub fn contains(&self, u: f64, v: f64) -> bool {
        u >= 0.0 && v >= 0.0 && u <= (self.width - 1) as f64 && v <= (self.height - 1) as f64
    }

    fn cell(&self, u: f64, v: f64) -> Option<Cell> {
        if self.width < 2 || self.height < 2 || !self.contains(u, v) {
            return None;
        }
        // Clamp the cell so that the last row/column is reached with weight 1.
        let x0 = (u.floor() as usize).min(self.width - 2);
        let y0 = (v.floor() as usize).min(self.height - 2);
        let c = self.channels;
        let i00 = (y0 * self.width + x0) * c;
        Some(Cell {
            i00,
            i10: i00 + c,
            i01: i00 + self.width * c,
            i11: i00 + self.width * c + c,
            a: u - x0 as f64,
            b: v - y0 as f64,
        })
    }

    /// Bilinear sample of all channels at `(u, v)` into `out` (len = channels). Returns validity.
    pub fn sample(&self, u: f64, v: f64, out: &mut [f64]) -> bool {
        let Some(cl) = self.cell(u, v) else {
            return false;
        };
        let d = &self.data;
        let (a, b) = (cl.a, cl.b);
        for (ch, o) in out.iter_mut().enumerate().take(self.channels) {
            let v00 = d[cl.i00 + ch] as f64;
            let v10 = d[cl.i10 + ch] as f64;
            let v01 = d[cl.i01 + ch] as f64;
            let v11 = d[cl.i11 + ch] as f64;
            *o = (1.0 - b) * ((1.0 - a) * v00 + a * v10) + b * ((1.0 - a) * v01 + a * v11);
        }
        true
    }

    /// Bilinear sample with its gradient: values into `out`, `∂/∂u` into `du`, `∂/∂v` into `dv`. Returns validity.
    pub fn sample_with_grad(&self, u: f64, v: f64, out: &mut [f64], du: &mut [f64], dv: &mut [f64]) -> bool {
        let Some(cl) = self.cell(u, v) else {
            return false;
        };
        // The default descriptor's 9 channels with the count known to the compiler (the same arithmetic).
        match self.channels {
            9 => bilinear_with_grad(&self.data, &cl, 9, out, du, dv),
            c => bilinear_with_grad(&self.data, &cl, c, out, du, dv),
        }
        true
    }

    /// Samples channel 0 of a depth map (metres) with its gradient `(∂/∂u, ∂/∂v)`. Invalid outside the image,
    /// when any of the four neighbours is 0 (no measurement) or not finite, and when they span more than
    /// `max_jump` metres (a depth discontinuity, where interpolation and its gradient are meaningless).
    pub fn sample_depth(&self, u: f64, v: f64, max_jump: f64) -> Option<(f64, [f64; 2])> {
        self.try_sample_depth(u, v, max_jump).ok()
    }

    /// [`ChannelMap::sample_depth`], saying why a sample is invalid.
    pub fn try_sample_depth(&self, u: f64, v: f64, max_jump: f64) -> Result<(f64, [f64; 2]), DepthInvalid> {
        let cl = self.cell(u, v).ok_or(DepthInvalid::Outside)?;
        let d = &self.data;
        let c = [d[cl.i00], d[cl.i10], d[cl.i01], d[cl.i11]];
        if c.iter().any(|&x| x <= 0.0 || !x.is_finite()) {
            return Err(DepthInvalid::Missing);
        }
        let (lo, hi) = c
            .iter()
            .fold((f32::INFINITY, 0.0f32), |(lo, hi), &x| (lo.min(x), hi.max(x)));
        if (hi - lo) as f64 > max_jump {
            return Err(DepthInvalid::Discontinuity);
        }
        let [v00, v10, v01, v11] = c.map(|x| x as f64);
        let (a, b) = (cl.a, cl.b);
        let top = (1.0 - a) * v00 + a * v10;
        let bottom = (1.0 - a) * v01 + a * v11;
        Ok((
            (1.0 - b) * top + b * bottom,
            [(1.0 - b) * (v10 - v00) + b * (v11 - v01), bottom - top],
        ))
    }
}

/// Bilinear values and gradients of `c` channels at the cell `cl` of `d` ([`ChannelMap::sample_with_grad`]);
/// inlined, so a literal `c` specialises it.
#[inline(always)]
fn bilinear_with_grad(d: &[f32], cl: &Cell, c: usize, out: &mut [f64], du: &mut [f64], dv: &mut [f64]) {
    let (a, b) = (cl.a, cl.b);
    let (p00, p10) = (&d[cl.i00..cl.i00 + c], &d[cl.i10..cl.i10 + c]);
    let (p01, p11) = (&d[cl.i01..cl.i01 + c], &d[cl.i11..cl.i11 + c]);
    let (out, du, dv) = (&mut out[..c], &mut du[..c], &mut dv[..c]);
    for ch in 0..c {
        let (v00, v10, v01, v11) = (p00[ch] as f64, p10[ch] as f64, p01[ch] as f64, p11[ch] as f64);
        let top = (1.0 - a) * v00 + a * v10;
        let bottom = (1.0 - a) * v01 + a * v11;
        out[ch] = (1.0 - b) * top + b * bottom;
        du[ch] = (1.0 - b) * (v10 - v00) + b * (v11 - v01);
        dv[ch] = bottom - top;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lie::testing::Rng;

    fn random_map(rng: &mut Rng, w: usize, h: usize, c: usize) -> ChannelMap {
        let data = (0..w * h * c).map(|_| rng.uniform(-1.0, 1.0) as f32).collect();
        ChannelMap::from_vec(w, h, c, data).unwrap()
    }

    #[test]
    fn sample_hits_pixel_values_at_centres() {
        let mut rng = Rng::new(31);
        let m = random_map(&mut rng, 7, 5, 3);
        let mut out = [0.0; 3];
        for (x, y) in [(0, 0), (6, 4), (3, 2), (6, 0), (0, 4)] {
            assert!(m.sample(x as f64, y as f64, &mut out));
            for (o, p) in out.iter().zip(m.pixel(x, y)) {
                assert_eq!(*o, *p as f64);
            }
        }
    }

    #[test]
    fn gradient_matches_finite_differences_inside_and_at_border() {
        let mut rng = Rng::new(32);
        let m = random_map(&mut rng, 9, 6, 4);
        let (mut v, mut du, mut dv) = ([0.0; 4], [0.0; 4], [0.0; 4]);
        let (mut p, mut q) = ([0.0; 4], [0.0; 4]);
        let h = 1e-5;
        // Interior points and points within one cell of each border (fractional parts kept off cell edges).
        let mut pts: Vec<(f64, f64)> = (0..30)
            .map(|_| {
                (
                    rng.uniform(0.0, 7.0).floor() + rng.uniform(0.1, 0.9),
                    rng.uniform(0.0, 4.0).floor() + rng.uniform(0.1, 0.9),
                )
            })
            .collect();
        pts.extend([(0.05, 2.5), (7.95, 2.5), (3.3, 0.05), (3.3, 4.95), (7.9, 4.9)]);
        for (u, vv) in pts {
            assert!(m.sample_with_grad(u, vv, &mut v, &mut du, &mut dv));
            assert!(m.sample(u + h, vv, &mut p) && m.sample(u - h, vv, &mut q));
            for ch in 0..4 {
                let num = (p[ch] - q[ch]) / (2.0 * h);
                assert!(
                    (num - du[ch]).abs() <= 1e-4 * du[ch].abs().max(1e-3),
                    "du {num} {}",
                    du[ch]
                );
            }
            assert!(m.sample(u, vv + h, &mut p) && m.sample(u, vv - h, &mut q));
            for ch in 0..4 {
                let num = (p[ch] - q[ch]) / (2.0 * h);
                assert!(
                    (num - dv[ch]).abs() <= 1e-4 * dv[ch].abs().max(1e-3),
                    "dv {num} {}",
                    dv[ch]
                );
            }
        }
    }

    #[test]
    fn nine_channels_sample_like_any_channel_count() {
        let mut rng = Rng::new(12);
        let m = random_map(&mut rng, 11, 8, 9);
        for _ in 0..200 {
            let (u, v) = (rng.uniform(0.0, 10.0), rng.uniform(0.0, 7.0));
            let (mut a, mut da, mut ea) = ([0.0; 9], [0.0; 9], [0.0; 9]);
            let (mut b, mut db, mut eb) = ([0.0; 9], [0.0; 9], [0.0; 9]);
            assert!(m.sample_with_grad(u, v, &mut a, &mut da, &mut ea));
            let cl = m.cell(u, v).unwrap();
            bilinear_with_grad(&m.data, &cl, std::hint::black_box(9), &mut b, &mut db, &mut eb);
            let same = |x: &[f64], y: &[f64]| x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits());
            assert!(same(&a, &b) && same(&da, &db) && same(&ea, &eb), "at ({u}, {v})");
        }
    }

    #[test]
    fn out_of_bounds_is_invalid_not_a_panic() {
        let m = ChannelMap::zeros(4, 3, 2);
        let mut out = [7.0; 2];
        assert!(!m.sample(-0.01, 1.0, &mut out));
        assert!(!m.sample(3.01, 1.0, &mut out));
        assert!(!m.sample(1.0, 2.0001, &mut out));
        assert!(!m.sample(f64::NAN, 1.0, &mut out));
        assert_eq!(out, [7.0; 2]);
        assert!(m.sample(3.0, 2.0, &mut out));
    }

    #[test]
    fn depth_sampling_masks_missing_measurements() {
        let mut d = ChannelMap::zeros(4, 4, 1);
        for y in 0..4 {
            for x in 0..4 {
                d.pixel_mut(x, y)[0] = 1.0 + 0.1 * x as f32;
            }
        }
        let (z, g) = d.sample_depth(1.5, 1.5, f64::INFINITY).unwrap();
        assert!((z - 1.15).abs() < 1e-6 && (g[0] - 0.1).abs() < 1e-6 && g[1].abs() < 1e-9);
        assert!(d.sample_depth(1.5, 1.5, 0.05).is_none());
        assert!(d.sample_depth(1.5, 1.5, 0.11).is_some());
        d.pixel_mut(2, 2)[0] = 0.0;
        assert!(d.sample_depth(1.5, 1.5, f64::INFINITY).is_none());
        assert!(d.sample_depth(0.5, 0.5, f64::INFINITY).is_some());
    }
}
