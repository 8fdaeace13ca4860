//! Where the query's region-of-interest features are extracted, and when a pass can reuse the previous pass's.
//!
//! # Contract
//! - A pass whose reference crop is `[x0, y0, w, h]` (full-image pixels) *needs* the query's features over the crop
//!   grown by `query_roi_margin` = m on each side, clipped to the image ([`needed`]).
//! - A region is *extracted* over the crop grown by `m + query_roi_slack`, its corners snapped outwards to multiples
//!   of the pyramid's coarsest stride, clipped ([`extracted`]). The snap keeps the block-averaging grid of every level
//!   at the same phase as full-frame features, so the features of a pixel do not depend on where the crop fell;
//!   the slack lets the next pass of the same frame, whose crop moved by a few pixels, reuse the features.
//! - With `query_roi_per_level`, each pyramid level gets its own region: the margin scaled by the level's stride
//!   ([`level_margin`]: 48, 24, 12 px at strides 4, 2, 1), the slack added, snapped to the level's own stride.
//! - A later pass reuses the region(s) when they cover what that pass needs ([`covers`]) and the query is not masked
//!   by the reference (`masks.query_mask_radius`, which depends on each pass's render); otherwise it extracts anew.

/// A rectangle of full-image pixels `[x0, y0, width, height]`.
pub type Region = [u32; 4];

/// The crop `[x0, y0, w, h]` grown by `grow` pixels on each side and clipped to a `width × height` image.
fn grown(crop: Region, grow: u32, width: u32, height: u32) -> [u32; 4] {
    let [x0, y0, w, h] = crop;
    let (a, b) = (x0.saturating_sub(grow), y0.saturating_sub(grow));
    let (c, d) = ((x0 + w + grow).min(width), (y0 + h + grow).min(height));
    [a, b, c.max(a), d.max(b)]
}

/// The region a pass with reference crop `crop` needs (crop grown by `margin`, clipped).
pub fn needed(crop: Region, margin: u32, width: u32, height: u32) -> Region {
    let [a, b, c, d] = grown(crop, margin, width, height);
    [a, b, c - a, d - b]
}

/// The region extracted for a pass with reference crop `crop`: grown by `margin + slack`, corners snapped outwards
/// to multiples of `snap`, clipped to the image.
pub fn extracted(crop: Region, margin: u32, slack: u32, snap: u32, width: u32, height: u32) -> Region {
    let s = snap.max(1);
    let [a, b, c, d] = grown(crop, margin + slack, width, height);
    let (a, b) = (a / s * s, b / s * s);
    let (c, d) = (c.div_ceil(s) * s, d.div_ceil(s) * s);
    let (c, d) = (c.min(width), d.min(height));
    [a, b, c - a, d - b]
}

/// The margin of the level of stride `stride` when the coarsest level's is `margin` (at stride `max_stride`):
/// `⌈margin · stride / max_stride⌉`. A level's features reach `stride × (their support in level pixels)` full-image
/// pixels around a point, so a level twice as fine needs half the context.
pub fn level_margin(margin: u32, stride: u32, max_stride: u32) -> u32 {
    (margin * stride).div_ceil(max_stride.max(1))
}

/// Whether `have` contains `want`.
pub fn covers(have: Region, want: Region) -> bool {
    have[0] <= want[0]
        && have[1] <= want[1]
        && have[0] + have[2] >= want[0] + want[2]
        && have[1] + have[3] >= want[1] + want[3]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extracted_region_is_snapped_grown_and_clipped() {
        // crop 100..150 × 40..70 in a 640 × 480 image, margin 48, slack 8, snap 4
        let r = extracted([100, 40, 50, 30], 48, 8, 4, 640, 480);
        assert_eq!(r, [44, 0, 164, 128]);
        assert!(r[0] % 4 == 0 && r[1] % 4 == 0 && (r[0] + r[2]) % 4 == 0);
        assert!(covers(r, needed([100, 40, 50, 30], 48, 640, 480)));
        // clipped at the right and bottom borders even when those are not multiples of the snap
        let r = extracted([600, 450, 30, 20], 48, 8, 4, 638, 479);
        assert_eq!((r[0] + r[2], r[1] + r[3]), (638, 479));
    }

    #[test]
    fn level_margins_scale_with_the_stride() {
        assert_eq!([4, 2, 1].map(|s| level_margin(48, s, 4)), [48, 24, 12]);
        assert_eq!(level_margin(10, 1, 4), 3);
    }

    #[test]
    fn a_nearby_crop_reuses_and_a_distant_one_does_not() {
        let have = extracted([200, 100, 120, 200], 48, 8, 4, 640, 480);
        assert!(covers(have, needed([205, 97, 121, 203], 48, 640, 480)));
        assert!(!covers(have, needed([215, 100, 120, 200], 48, 640, 480)));
        assert!(!covers(have, needed([200, 100, 120, 212], 48, 640, 480)));
    }
}
