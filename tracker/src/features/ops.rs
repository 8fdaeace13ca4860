//! Image operations the extractors share: block downsampling, separable Gaussian blur, per-pixel L2 normalisation.
//!
//! Planes are single-channel `Vec<f32>` of `width × height`, row-major. Borders replicate the edge pixel.

use crate::lie::ChannelMap;

/// Averages `stride × stride` blocks (the stride-`s` level of the contract in [`super`]); trailing pixels that do
/// not fill a block are dropped.
pub fn downsample(map: &ChannelMap, stride: u32) -> ChannelMap {
    let s = stride.max(1) as usize;
    if s == 1 {
        return map.clone();
    }
    let (w, h, c) = (map.width / s, map.height / s, map.channels);
    let mut out = ChannelMap::zeros(w, h, c);
    if w == 0 || h == 0 {
        return out;
    }
    // The literal channel counts let the compiler specialise the inlined loop for them.
    match c {
        1 => downsample_rows(map, s, 1, &mut out),
        3 => downsample_rows(map, s, 3, &mut out),
        _ => downsample_rows(map, s, c, &mut out),
    }
    out
}

/// [`downsample`]'s sums for `c` channels: per output pixel the block's pixels are summed row by row, left to
/// right, from 0, then scaled by `1/s²`.
#[inline(always)]
fn downsample_rows(map: &ChannelMap, s: usize, c: usize, out: &mut ChannelMap) {
    let norm = 1.0 / (s * s) as f32;
    let (w, src_w) = (out.width, map.width * c);
    for (y, dst) in out.data.chunks_exact_mut(w * c).enumerate() {
        for dy in 0..s {
            let row = &map.data[(y * s + dy) * src_w..][..w * s * c];
            for (o, block) in dst.chunks_exact_mut(c).zip(row.chunks_exact(s * c)) {
                for p in block.chunks_exact(c) {
                    for (a, v) in o.iter_mut().zip(p) {
                        *a += v;
                    }
                }
            }
        }
        dst.iter_mut().for_each(|v| *v *= norm);
    }
}

/// The region `[x0, y0, width, height]` of `map` (inside it) as a map of its own.
pub fn crop(map: &ChannelMap, region: [usize; 4]) -> ChannelMap {
    let [x0, y0, w, h] = region;
    let c = map.channels;
    let mut out = ChannelMap::zeros(w, h, c);
    for y in 0..h {
        let src = ((y0 + y) * map.width + x0) * c;
        out.data[y * w * c..(y + 1) * w * c].copy_from_slice(&map.data[src..src + w * c]);
    }
    out
}

/// Channel `ch` of a map as a plane.
pub fn channel(map: &ChannelMap, ch: usize) -> Vec<f32> {
    map.data.chunks_exact(map.channels).map(|px| px[ch]).collect()
}

/// A normalised Gaussian kernel of standard deviation `sigma` (pixels), radius ⌈3σ⌉.
pub fn gaussian_kernel(sigma: f32) -> Vec<f32> {
    let r = (3.0 * sigma).ceil().max(1.0) as i32;
    let k: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f32 = k.iter().sum();
    k.into_iter().map(|v| v / s).collect()
}

/// Separable Gaussian blur of a plane (replicated borders); `sigma ≤ 0` returns a copy.
///
/// Both passes sum the taps in kernel order over blocks of 16 output pixels held in registers (each row is copied
/// once into a padded buffer), so the compiler vectorises them with one load per tap and no per-tap bounds
/// clamping. On x86-64 CPUs with AVX2 the same code runs compiled for AVX2 (chosen at run time): separate multiplies
/// and adds in the same order, so the result is bit-identical to the portable build (no fused multiply–add; a test
/// checks it), and to a plain tap-by-tap loop.
pub fn blur(plane: &[f32], w: usize, h: usize, sigma: f32) -> Vec<f32> {
    if sigma <= 0.0 || w == 0 || h == 0 {
        return plane.to_vec();
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { blur_avx2(plane, w, h, sigma) };
    }
    blur_body(plane, w, h, sigma)
}

/// [`blur_body`] compiled for AVX2.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn blur_avx2(plane: &[f32], w: usize, h: usize, sigma: f32) -> Vec<f32> {
    blur_body(plane, w, h, sigma)
}

/// Output pixels per block of the blur: a block's sums stay in registers across all taps.
const BLOCK: usize = 16;

/// `Σ_i k_i · src(i)[x]` for the `x` of `dst`, the taps summed in kernel order from 0 (as a plain loop would), in
/// blocks of [`BLOCK`] pixels; `src(i)` is the slice tap `i` reads, at least as long as `dst`.
#[inline(always)]
fn taps<'a>(dst: &mut [f32], k: &[f32], src: impl Fn(usize) -> &'a [f32]) {
    let w = dst.len();
    let mut x = 0;
    while x + BLOCK <= w {
        let mut acc = [0.0f32; BLOCK];
        for (i, kv) in k.iter().enumerate() {
            let s: &[f32; BLOCK] = src(i)[x..x + BLOCK].try_into().expect("a block");
            for (a, v) in acc.iter_mut().zip(s) {
                *a += kv * v;
            }
        }
        dst[x..x + BLOCK].copy_from_slice(&acc);
        x += BLOCK;
    }
    for (xx, d) in dst.iter_mut().enumerate().skip(x) {
        let mut a = 0.0f32;
        for (i, kv) in k.iter().enumerate() {
            a += kv * src(i)[xx];
        }
        *d = a;
    }
}

/// The blur proper (`sigma > 0`, non-empty plane); inlined into each of its compiled variants.
#[inline(always)]
fn blur_body(plane: &[f32], w: usize, h: usize, sigma: f32) -> Vec<f32> {
    let k = gaussian_kernel(sigma);
    let r = k.len() / 2;
    // Horizontal pass through a padded row.
    let mut tmp = vec![0.0f32; w * h];
    let mut padded = vec![0.0f32; w + 2 * r];
    for y in 0..h {
        let row = &plane[y * w..(y + 1) * w];
        padded[..r].fill(row[0]);
        padded[r..r + w].copy_from_slice(row);
        padded[r + w..].fill(row[w - 1]);
        taps(&mut tmp[y * w..(y + 1) * w], &k, |i| &padded[i..i + w]);
    }
    // Vertical pass: whole rows at a time, rows clamped at the borders.
    let mut out = vec![0.0f32; w * h];
    let rows: Vec<usize> = (0..h + 2 * r).map(|j| j.saturating_sub(r).min(h - 1)).collect();
    for y in 0..h {
        let src = &rows[y..y + 2 * r + 1];
        let tmp = &tmp;
        taps(&mut out[y * w..(y + 1) * w], &k, |i| &tmp[src[i] * w..(src[i] + 1) * w]);
    }
    out
}

/// Normalises every pixel's vector in place: `f / sqrt(‖f‖² + eps²)`.
pub fn l2_normalise(map: &mut ChannelMap, eps: f32) {
    let c = map.channels;
    for px in map.data.chunks_mut(c) {
        let n2: f32 = px.iter().map(|v| v * v).sum();
        let inv = 1.0 / (n2 + eps * eps).sqrt();
        px.iter_mut().for_each(|v| *v *= inv);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downsample_sums_each_block_in_row_order() {
        // The per-pixel loop it replaced: block rows outer, columns inner, channels innermost, from 0.
        for (c, s) in [(3usize, 4usize), (1, 2), (2, 3), (3, 1)] {
            let (w, h) = (23usize, 14usize);
            let data: Vec<f32> = (0..w * h * c).map(|i| ((i * 37) % 101) as f32 / 7.0).collect();
            let m = ChannelMap::from_vec(w, h, c, data).unwrap();
            let d = downsample(&m, s as u32);
            assert_eq!((d.width, d.height), (w / s, h / s));
            for y in 0..d.height {
                for x in 0..d.width {
                    let mut o = vec![0.0f32; c];
                    for dy in 0..s {
                        for dx in 0..s {
                            let p = m.pixel(x * s + dx, y * s + dy);
                            for ch in 0..c {
                                o[ch] += p[ch];
                            }
                        }
                    }
                    o.iter_mut().for_each(|v| *v *= 1.0 / (s * s) as f32);
                    let got = d.pixel(x, y);
                    assert!(
                        o.iter().zip(got).all(|(a, b)| a.to_bits() == b.to_bits()),
                        "{c} channels, stride {s}: ({x}, {y})"
                    );
                }
            }
        }
    }

    #[test]
    fn downsample_averages_blocks() {
        let data: Vec<f32> = (0..16).map(|i| i as f32).collect();
        let m = ChannelMap::from_vec(4, 4, 1, data).unwrap();
        let d = downsample(&m, 2);
        assert_eq!((d.width, d.height), (2, 2));
        assert_eq!(d.data, vec![2.5, 4.5, 10.5, 12.5]);
    }

    #[test]
    fn blur_keeps_constants_and_mass() {
        let p = vec![0.5f32; 30 * 20];
        let b = blur(&p, 30, 20, 2.0);
        assert!(b.iter().all(|v| (v - 0.5).abs() < 1e-6));
        let mut d = vec![0.0f32; 31 * 31];
        d[15 * 31 + 15] = 1.0;
        let b = blur(&d, 31, 31, 1.5);
        let s: f32 = b.iter().sum();
        assert!((s - 1.0).abs() < 1e-5 && b[15 * 31 + 15] < 0.1);
    }

    #[test]
    fn blur_matches_a_direct_convolution_with_clamped_borders() {
        let (w, h) = (23, 17);
        let p: Vec<f32> = (0..w * h).map(|i| ((i * 31) % 97) as f32 / 97.0).collect();
        for sigma in [0.8f32, 3.0] {
            let k = gaussian_kernel(sigma);
            let r = (k.len() / 2) as isize;
            let at =
                |x: isize, y: isize| p[y.clamp(0, h as isize - 1) as usize * w + x.clamp(0, w as isize - 1) as usize];
            let b = blur(&p, w, h, sigma);
            for y in 0..h as isize {
                for x in 0..w as isize {
                    let mut v = 0.0f64;
                    for (j, kj) in k.iter().enumerate() {
                        for (i, ki) in k.iter().enumerate() {
                            v += (*kj as f64) * (*ki as f64) * at(x + i as isize - r, y + j as isize - r) as f64;
                        }
                    }
                    let got = b[y as usize * w + x as usize] as f64;
                    assert!((got - v).abs() < 1e-5, "sigma {sigma} at ({x}, {y}): {got} vs {v}");
                }
            }
        }
    }

    #[test]
    fn blocked_blur_is_bit_identical_to_a_tap_by_tap_loop() {
        // The loop the blocked passes replaced: per tap, every pixel of the row, clamped rows vertically.
        let naive = |p: &[f32], w: usize, h: usize, sigma: f32| {
            let k = gaussian_kernel(sigma);
            let r = k.len() as isize / 2;
            let cl = |v: isize, n: usize| v.clamp(0, n as isize - 1) as usize;
            let mut tmp = vec![0.0f32; w * h];
            for (i, kv) in k.iter().enumerate() {
                for y in 0..h {
                    for x in 0..w {
                        tmp[y * w + x] += kv * p[y * w + cl(x as isize + i as isize - r, w)];
                    }
                }
            }
            let mut out = vec![0.0f32; w * h];
            for (i, kv) in k.iter().enumerate() {
                for y in 0..h {
                    for x in 0..w {
                        out[y * w + x] += kv * tmp[cl(y as isize + i as isize - r, h) * w + x];
                    }
                }
            }
            out
        };
        for (w, h) in [(53, 37), (16, 3), (7, 40)] {
            let p: Vec<f32> = (0..w * h).map(|i| ((i * 7919) % 1013) as f32 / 1013.0).collect();
            for sigma in [1.0f32, 3.0] {
                assert_eq!(blur(&p, w, h, sigma), naive(&p, w, h, sigma), "{w}x{h} sigma {sigma}");
            }
        }
    }

    #[test]
    fn dispatched_blur_is_bit_identical_to_the_portable_one() {
        let (w, h) = (53, 37);
        let p: Vec<f32> = (0..w * h).map(|i| ((i * 7919) % 1013) as f32 / 1013.0).collect();
        for sigma in [0.7f32, 1.0, 3.0] {
            assert_eq!(blur(&p, w, h, sigma), blur_body(&p, w, h, sigma), "sigma {sigma}");
        }
    }

    #[test]
    fn normalised_vectors_have_unit_norm_or_vanish() {
        let mut m = ChannelMap::from_vec(2, 1, 3, vec![3.0, 4.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        l2_normalise(&mut m, 1e-6);
        let n: f32 = m.pixel(0, 0).iter().map(|v| v * v).sum();
        assert!((n - 1.0).abs() < 1e-5);
        assert!(m.pixel(1, 0).iter().all(|v| *v == 0.0));
    }
}
