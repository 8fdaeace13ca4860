//! The query's segmentation mask: the reference's rendered opacity at the previous pose,
//! thresholded and dilated, restricts which query pixels may be sampled.
//!
//! # Contract
//! - Mask, full-image pixels: `inside(x, y)` iff some pixel within `radius` (Euclidean, full-resolution pixels) of
//!   `(x, y)` has reference opacity ≥ `min_opacity`. Pixels outside the reference crop have opacity 0.
//! - Applied to *images*, before feature extraction: the query's region-of-interest crop and the (composited)
//!   reference both become 0 (black) outside the mask, so that both descriptors see the object and the frame's
//!   pixels within `radius` of it, and neither sees the clutter beyond. (Zeroing features after extraction would
//!   change nothing the optimizer samples: its points project inside the silhouette, and their features would
//!   still mix in the clutter through the descriptor's support.)
//! - `radius` must cover the expected motion between the previous pose and the frame: query pixels of the object
//!   beyond it are lost.

use super::reference::ReferenceView;
use crate::lie::ChannelMap;

/// A full-resolution mask over the region `[x0, y0, width, height]` of the image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct QueryMask {
    /// Full-image pixel of the region's top-left pixel.
    pub origin: [u32; 2],
    /// Region width, pixels.
    pub width: usize,
    /// Region height, pixels.
    pub height: usize,
    /// `width × height` flags, row-major.
    pub inside: Vec<bool>,
}

impl QueryMask {
    /// The opacity of `view` at or above `min_opacity`, dilated by `radius` pixels, over `region` (full image).
    pub fn from_opacity(view: &ReferenceView, region: [u32; 4], min_opacity: f64, radius: f64) -> Self {
        let [x0, y0, w, h] = region;
        let (w, h) = (w as usize, h as usize);
        let [cx, cy] = view.crop_offset;
        let (cw, ch) = (view.opacity.width as i64, view.opacity.height as i64);
        let seed: Vec<bool> = (0..w * h)
            .map(|i| {
                let (x, y) = (
                    (i % w) as i64 + x0 as i64 - cx as i64,
                    (i / w) as i64 + y0 as i64 - cy as i64,
                );
                x >= 0
                    && y >= 0
                    && x < cw
                    && y < ch
                    && view.opacity.pixel(x as usize, y as usize)[0] as f64 >= min_opacity
            })
            .collect();
        QueryMask {
            origin: [x0, y0],
            width: w,
            height: h,
            inside: dilate(&seed, w, h, radius),
        }
    }

    /// Whether full-image pixel `(x, y)` is inside (pixels beyond the region are not).
    pub fn contains(&self, x: i64, y: i64) -> bool {
        let (x, y) = (x - self.origin[0] as i64, y - self.origin[1] as i64);
        x >= 0
            && y >= 0
            && (x as usize) < self.width
            && (y as usize) < self.height
            && self.inside[y as usize * self.width + x as usize]
    }

    /// Sets the pixels of `image` (a map whose top-left pixel is full-image pixel `origin`) outside the mask to
    /// 0; returns the fraction of its pixels kept.
    pub fn apply(&self, image: &mut ChannelMap, origin: [u32; 2]) -> f64 {
        let c = image.channels;
        let mut kept = 0usize;
        for y in 0..image.height {
            for x in 0..image.width {
                if self.contains(origin[0] as i64 + x as i64, origin[1] as i64 + y as i64) {
                    kept += 1;
                } else {
                    let i = (y * image.width + x) * c;
                    image.data[i..i + c].iter_mut().for_each(|v| *v = 0.0);
                }
            }
        }
        kept as f64 / (image.width * image.height).max(1) as f64
    }
}

/// `seed` dilated by a disc of `radius` pixels (exact Euclidean distance by a two-pass scan of nearest seeds).
pub fn dilate(seed: &[bool], w: usize, h: usize, radius: f64) -> Vec<bool> {
    if radius <= 0.0 {
        return seed.to_vec();
    }
    // Distance to the nearest seed pixel in x (per row), then the minimum over rows of dx² + dy².
    let big = (w + h + 1) as f64;
    let mut dx2 = vec![big * big; w * h];
    for y in 0..h {
        let row = &seed[y * w..(y + 1) * w];
        let mut last: Option<usize> = None;
        let mut d = vec![big; w];
        for x in 0..w {
            if row[x] {
                last = Some(x);
            }
            if let Some(l) = last {
                d[x] = (x - l) as f64;
            }
        }
        last = None;
        for x in (0..w).rev() {
            if row[x] {
                last = Some(x);
            }
            if let Some(l) = last {
                d[x] = d[x].min((l - x) as f64);
            }
        }
        for x in 0..w {
            dx2[y * w + x] = d[x] * d[x];
        }
    }
    let r = radius.floor() as i64;
    let r2 = radius * radius;
    let mut out = vec![false; w * h];
    for y in 0..h as i64 {
        for x in 0..w {
            out[y as usize * w + x] = ((y - r).max(0)..=(y + r).min(h as i64 - 1))
                .any(|yy| dx2[yy as usize * w + x] + ((yy - y) * (yy - y)) as f64 <= r2);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::{Intrinsics, Pose};

    fn view_with_square() -> ReferenceView {
        // A 20×16 crop at (30, 40) whose opacity is 1 on the 4×4 block x 8..12, y 6..10 (full image 38..42, 46..50).
        let mut opacity = ChannelMap::zeros(20, 16, 1);
        for y in 6..10 {
            for x in 8..12 {
                opacity.pixel_mut(x, y)[0] = 1.0;
            }
        }
        ReferenceView {
            rgb: ChannelMap::zeros(20, 16, 3),
            depth: ChannelMap::zeros(20, 16, 1),
            opacity,
            k: Intrinsics {
                fx: 100.0,
                fy: 100.0,
                cx: 50.0,
                cy: 50.0,
                width: 100,
                height: 100,
            },
            t_cam_obj: Pose::identity(),
            crop_offset: [30, 40],
            geometry: Default::default(),
        }
    }

    #[test]
    fn mask_is_the_dilated_opacity_in_image_coordinates() {
        let v = view_with_square();
        let m0 = QueryMask::from_opacity(&v, [20, 30, 40, 40], 0.5, 0.0);
        assert!(m0.contains(38, 46) && m0.contains(41, 49));
        assert!(!m0.contains(37, 46) && !m0.contains(42, 49) && !m0.contains(38, 45) && !m0.contains(41, 50));
        let m = QueryMask::from_opacity(&v, [20, 30, 40, 40], 0.5, 3.0);
        // 3 px to the left of the block's left column, and not 4; the diagonal (2, 2) is within 3, (3, 3) is not.
        assert!(m.contains(35, 47) && !m.contains(34, 47));
        assert!(m.contains(36, 44) && !m.contains(35, 43));
        assert!(m.contains(43, 51) && !m.contains(44, 52));
        assert_eq!(m.inside.iter().filter(|&&b| b).count(), brute_force_count(&m0, 3.0));
        // outside the region: never inside
        assert!(!m.contains(19, 47) && !m.contains(200, 47));
    }

    fn brute_force_count(seed: &QueryMask, r: f64) -> usize {
        let (w, h) = (seed.width as i64, seed.height as i64);
        let mut n = 0;
        for y in 0..h {
            for x in 0..w {
                let hit = (0..h).any(|yy| {
                    (0..w).any(|xx| {
                        seed.inside[(yy * w + xx) as usize] && (((xx - x).pow(2) + (yy - y).pow(2)) as f64) <= r * r
                    })
                });
                n += hit as usize;
            }
        }
        n
    }

    #[test]
    fn pixels_outside_the_mask_become_zero() {
        let v = view_with_square();
        let m = QueryMask::from_opacity(&v, [20, 30, 40, 40], 0.5, 0.0);
        // An image whose top-left pixel is full-image (36, 44): the block 38..42 × 46..50 is at 2..6 × 2..6.
        let mut img = ChannelMap::from_vec(12, 8, 2, vec![1.0; 12 * 8 * 2]).unwrap();
        let kept = m.apply(&mut img, [36, 44]);
        for y in 0..8 {
            for x in 0..12 {
                let inside = (2..6).contains(&x) && (2..6).contains(&y);
                assert_eq!(img.pixel(x, y) == [1.0, 1.0], inside, "({x}, {y})");
                assert!(inside || img.pixel(x, y) == [0.0, 0.0]);
            }
        }
        assert_eq!(kept, 16.0 / 96.0);
    }
}
