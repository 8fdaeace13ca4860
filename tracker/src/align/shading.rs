//! Shading transfer: the frame's low-frequency shading of the object, fitted as a function of the surface normal,
//! applied to the reference render before its features are extracted.
//!
//! The NeRF template (and the mesh template) show the object's albedo: they are trained on, or rendered with,
//! ambient light. A frame under directional light shades a curved object smoothly across its surface (a bottle's
//! terminator), and the descriptor's local normalisation cancels a gain only where it is locally constant. The
//! shading of a Lambertian surface under distant light is a smooth function of its normal, `s(n)`, which second-order
//! spherical harmonics capture to a few per cent (Ramamoorthi & Hanrahan 2001). So, per pass:
//! 1. on every `step`-th pixel of the reference crop with full opacity and a normal (central differences of the
//!    rendered depth at ±`step` pixels), the pixel is carried to the frame at the current pose estimate
//!    (back-projected with the rendered depth, moved by `T_cur · T_ref⁻¹`, projected); its frame luminance `Q` and
//!    reference luminance `R`, both sRGB-decoded to linear intensity, give one equation `Q ≈ R · Σ_k l_k Y_k(n)`,
//!    the normal rotated into the current camera frame;
//! 2. the four (`order = 1`, the default) or nine (`order = 2`) coefficients `l` are the iteratively reweighted
//!    least-squares solution (Cauchy weights at a MAD-based scale, a small ridge on the non-constant terms), so
//!    texture misregistered by the start's error, occluders and highlights count little;
//! 3. the reference colour is multiplied by `s(n)` in linear intensity at every pixel of the crop (clamped to
//!    `[min_gain, max_gain]` times the median gain, filled in where the normal is missing and smoothed by
//!    `smooth_px`, read between the grid's pixels bilinearly).
//!
//! On by default in RGB, off with a depth term ([`ShadingConfig::with_depth`]; [`super::AlignConfig::shading`]);
//! measured in `results/basin_notes.md`, "Shading transfer".

use geometry::Pose;
use nalgebra::{DMatrix, DVector, Vector3};
use serde::{Deserialize, Serialize};

use super::reference::{facing_normal, ReferenceView};
use crate::features::ops;
use crate::lie::ChannelMap;

/// Settings of the shading transfer ([`super::AlignConfig::shading`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShadingConfig {
    /// Spherical-harmonic order of `s(n)`: 1 (4 terms, the default: on the twins' RGB check bleach 91 → 99 %
    /// against order 2, mustard 18 → 19 %) or 2 (9 terms); anything else is refused when parsed.
    #[serde(deserialize_with = "order_1_or_2")]
    pub order: u8,
    /// The normals and the gain are computed on every `step`-th reference pixel along each axis (normals from
    /// depth differences at ±`step` pixels); the fit uses those pixels, the gain is read between them bilinearly.
    pub step: usize,
    /// Reweighting iterations of the fit (1 = plain least squares).
    pub iterations: usize,
    /// Ridge on the non-constant coefficients, relative to the constant term's normal equation.
    pub ridge: f64,
    /// Fewest equations for a fit; with fewer the reference is left as rendered.
    pub min_pixels: usize,
    /// Pixels darker than this in the reference (luminance, linear when `linear`), or with a frame channel above
    /// `saturation` (stored value), are left out of the fit (no evidence of a gain, or a clipped one).
    pub min_luminance: f64,
    /// See `min_luminance`.
    pub saturation: f64,
    /// Bounds of the applied gain `s(n)`, relative to the fit's median gain.
    pub min_gain: f64,
    /// See `min_gain`.
    pub max_gain: f64,
    /// Gaussian σ, pixels, of the smoothing of the gain map before it is applied (0 = none).
    pub smooth_px: f32,
    /// Fit and apply the gain to linear intensities (the colour sRGB-decoded first, encoded again after), where
    /// light adds and shading multiplies; `false` works on the stored values.
    pub linear: bool,
    /// Also transfer when the depth term takes part (RGB-D). Off by default: on the twins' RGB-D check it did not
    /// help (`results/basin_notes.md`), the depth and the unshaded features already agree there.
    pub with_depth: bool,
}

impl Default for ShadingConfig {
    fn default() -> Self {
        ShadingConfig {
            order: 1,
            step: 2,
            iterations: 5,
            ridge: 1e-3,
            min_pixels: 200,
            min_luminance: 0.01,
            saturation: 0.98,
            min_gain: 0.2,
            max_gain: 5.0,
            smooth_px: 1.5,
            linear: true,
            with_depth: false,
        }
    }
}

fn order_1_or_2<'de, D: serde::Deserializer<'de>>(d: D) -> Result<u8, D::Error> {
    let v = u8::deserialize(d)?;
    if v == 1 || v == 2 {
        Ok(v)
    } else {
        Err(serde::de::Error::custom(format!(
            "shading order must be 1 or 2, got {v}"
        )))
    }
}

/// A fitted shading: `s(n) = Σ_k l_k Y_k(n)`, `n` in the camera frame of the current estimate (also what
/// [`super::RefineReport::shading`] reports per pass).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShadingFit {
    /// The coefficients, in the order of `[1, x, y, z, xy, xz, yz, x² − y², 3z² − 1]` (4 or 9 of them).
    pub coefficients: Vec<f64>,
    /// Equations the fit used.
    pub pixels: usize,
    /// Median gain over those equations (the bounds of the applied gain are relative to it).
    pub median_gain: f64,
}

impl ShadingFit {
    /// `s(n)` for a unit normal in the current camera frame.
    pub fn gain(&self, n: &Vector3<f64>) -> f64 {
        basis9(n).iter().zip(&self.coefficients).map(|(a, b)| a * b).sum()
    }
}

/// The real spherical-harmonic basis up to order 2 (unnormalised): `[1, x, y, z, xy, xz, yz, x² − y², 3z² − 1]`;
/// order 1 uses its first four terms.
fn basis9(n: &Vector3<f64>) -> [f64; 9] {
    let (x, y, z) = (n.x, n.y, n.z);
    [1.0, x, y, z, x * y, x * z, y * z, x * x - y * y, 3.0 * z * z - 1.0]
}

/// sRGB-encoded value in [0, 1] → linear intensity.
pub fn srgb_decode(v: f64) -> f64 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear intensity → sRGB-encoded value in [0, 1].
pub fn srgb_encode(v: f64) -> f64 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.0031308 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

const LUT_N: usize = 4096;

/// Tables of [`srgb_decode`] and [`srgb_encode`] at `LUT_N + 1` points of [0, 1], read with linear interpolation
/// (the transfer runs over every pixel of the crop each pass; `powf` there cost more than the fit).
fn luts() -> &'static (Vec<f32>, Vec<f32>) {
    static L: std::sync::OnceLock<(Vec<f32>, Vec<f32>)> = std::sync::OnceLock::new();
    L.get_or_init(|| {
        let at = |f: fn(f64) -> f64| (0..=LUT_N).map(|i| f(i as f64 / LUT_N as f64) as f32).collect();
        (at(srgb_decode), at(srgb_encode))
    })
}

fn lut(table: &[f32], v: f32) -> f32 {
    let x = v.clamp(0.0, 1.0) * LUT_N as f32;
    let i = (x as usize).min(LUT_N - 1);
    let a = x - i as f32;
    table[i] + a * (table[i + 1] - table[i])
}

/// [`srgb_decode`] from the table (error below 1e-4).
fn decode_fast(v: f32) -> f32 {
    lut(&luts().0, v)
}

/// [`srgb_encode`] from the table (error below 2e-3 just above 0.003, far less elsewhere).
fn encode_fast(v: f32) -> f32 {
    lut(&luts().1, v)
}

/// Luminance of a pixel (the mean of its first three channels), linearised when `linear`.
fn lum(px: impl IntoIterator<Item = f64>, linear: bool) -> f64 {
    let v = |c: f64| if linear { decode_fast(c as f32) as f64 } else { c };
    px.into_iter().take(3).map(v).sum::<f64>() / 3.0
}

/// [`lum`] of a map's pixel.
fn lum_px(px: &[f32], linear: bool) -> f64 {
    lum(px.iter().map(|&c| c as f64), linear)
}

/// The reference normals (reference camera frame) on a grid of every `step`-th crop pixel: grid cell `(i, j)` is
/// crop pixel `(i·step, j·step)`; `None` off the object or at depth steps.
struct NormalGrid {
    step: usize,
    gw: usize,
    gh: usize,
    n: Vec<Option<Vector3<f64>>>,
}

impl NormalGrid {
    /// Normals from central differences of the back-projected rendered depth at ±`step` pixels along each axis
    /// (pixels only, no interpolation); a neighbour missing or farther than `max_jump` per pixel from the centre's
    /// depth leaves the cell without a normal.
    fn new(view: &ReferenceView, step: usize, max_jump: f64) -> Self {
        let step = step.max(1);
        let kc = view.crop_k();
        let (w, h) = (view.rgb.width, view.rgb.height);
        let (gw, gh) = (w.div_ceil(step), h.div_ceil(step));
        let d = |x: usize, y: usize| view.depth.data[y * w + x] as f64;
        let mut n = vec![None; gw * gh];
        let lim = max_jump * step as f64;
        for j in 0..gh {
            let y = j * step;
            if y < step || y + step >= h {
                continue;
            }
            for i in 0..gw {
                let x = i * step;
                if x < step || x + step >= w || view.opacity.data[y * w + x] <= 0.0 {
                    continue;
                }
                let z0 = d(x, y);
                if z0 <= 0.0 {
                    continue;
                }
                let zs = [d(x + step, y), d(x - step, y), d(x, y + step), d(x, y - step)];
                if zs.iter().any(|&z| z <= 0.0 || (z - z0).abs() > lim) {
                    continue;
                }
                let (xf, yf, sf) = (x as f64, y as f64, step as f64);
                let tu = kc.backproject(xf + sf, yf, zs[0]) - kc.backproject(xf - sf, yf, zs[1]);
                let tv = kc.backproject(xf, yf + sf, zs[2]) - kc.backproject(xf, yf - sf, zs[3]);
                n[j * gw + i] = facing_normal(&tu, &tv, &kc, xf, yf);
            }
        }
        NormalGrid { step, gw, gh, n }
    }
}

/// Fits `s(n)` from the reference `view` and the frame colour `frame_rgb` (full image) at the current estimate
/// `pose` (object → camera). `None` when too few pixels qualify or the normal equations are singular.
pub fn fit(view: &ReferenceView, frame_rgb: &ChannelMap, pose: &Pose, cfg: &ShadingConfig) -> Option<ShadingFit> {
    let grid = NormalGrid::new(view, cfg.step, MAX_JUMP);
    fit_on_grid(view, &grid, frame_rgb, pose, cfg)
}

/// Depth step (metres per pixel) beyond which neighbouring rendered depths are not one surface.
const MAX_JUMP: f64 = 0.003;

fn fit_on_grid(
    view: &ReferenceView,
    grid: &NormalGrid,
    frame_rgb: &ChannelMap,
    pose: &Pose,
    cfg: &ShadingConfig,
) -> Option<ShadingFit> {
    let terms = if cfg.order >= 2 { 9 } else { 4 };
    let kc = view.crop_k();
    let rel = pose * view.t_cam_obj.inverse();
    let rot = rel.rotation;
    let w = view.rgb.width;
    // rows: R · Y(n) (first `terms` entries), Q, R
    let mut rows: Vec<([f64; 9], f64, f64)> = Vec::new();
    let mut q = [0.0f64; 3];
    for j in 0..grid.gh {
        for i in 0..grid.gw {
            let Some(n) = grid.n[j * grid.gw + i] else { continue };
            let (x, y) = (i * grid.step, j * grid.step);
            let a = view.opacity.data[y * w + x] as f64;
            if a < 0.99 {
                continue;
            }
            let r = lum_px(view.rgb.pixel(x, y), cfg.linear) / a;
            if r < cfg.min_luminance {
                continue;
            }
            let z = view.depth.data[y * w + x] as f64;
            let p = rel * kc.backproject(x as f64, y as f64, z);
            let Some([u, v]) = view.k.project(&p) else { continue };
            if !frame_rgb.sample(u, v, &mut q) || q.iter().any(|&c| c > cfg.saturation) {
                continue;
            }
            let qv = lum(q, cfg.linear);
            let mut yb = basis9(&(rot * n));
            yb.iter_mut().for_each(|b| *b *= r);
            rows.push((yb, qv, r));
        }
    }
    if rows.len() < cfg.min_pixels.max(terms) {
        return None;
    }
    let dot = |a: &[f64; 9], c: &DVector<f64>| (0..terms).map(|k| a[k] * c[k]).sum::<f64>();
    let mut wts = vec![1.0f64; rows.len()];
    let mut coef = DVector::<f64>::zeros(terms);
    let iterations = cfg.iterations.max(1);
    for it in 0..iterations {
        let mut ata = DMatrix::<f64>::zeros(terms, terms);
        let mut atb = DVector::<f64>::zeros(terms);
        for ((a, b, _), &wt) in rows.iter().zip(&wts) {
            for j in 0..terms {
                atb[j] += wt * a[j] * b;
                for k in j..terms {
                    ata[(j, k)] += wt * a[j] * a[k];
                }
            }
        }
        for j in 0..terms {
            for k in 0..j {
                ata[(j, k)] = ata[(k, j)];
            }
        }
        let lam = cfg.ridge * ata[(0, 0)];
        for j in 1..terms {
            ata[(j, j)] += lam;
        }
        coef = ata.cholesky()?.solve(&atb);
        if it + 1 == iterations {
            break;
        }
        let res: Vec<f64> = rows.iter().map(|(a, b, _)| b - dot(a, &coef)).collect();
        let mut absr: Vec<f64> = res.iter().map(|r| r.abs()).collect();
        let mid = absr.len() / 2;
        let mad = *absr.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1;
        // Cauchy weights at 2.385 robust σ (95 % efficiency on Gaussian residuals)
        let c = (1.4826 * mad).max(0.005) * 2.385;
        for (wt, r) in wts.iter_mut().zip(&res) {
            *wt = 1.0 / (1.0 + (r / c).powi(2));
        }
    }
    let mut gains: Vec<f64> = rows.iter().map(|(a, _, r)| dot(a, &coef) / r).collect();
    let mid = gains.len() / 2;
    let median_gain = *gains.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1;
    if !(median_gain.is_finite() && median_gain > 0.0) {
        return None;
    }
    Some(ShadingFit {
        coefficients: coef.iter().copied().collect(),
        pixels: rows.len(),
        median_gain,
    })
}

/// Multiplies the reference colour by the fitted gain (normals rotated to the estimate `pose`): the gain is
/// evaluated on the normal grid, filled in where the normal is missing and smoothed there
/// ([`ShadingConfig::smooth_px`], normalised convolution), and read at every pixel bilinearly.
fn apply_on_grid(view: &mut ReferenceView, grid: &NormalGrid, fit: &ShadingFit, pose: &Pose, cfg: &ShadingConfig) {
    let (w, h) = (view.rgb.width, view.rgb.height);
    let (gw, gh, step) = (grid.gw, grid.gh, grid.step);
    let rot = (pose * view.t_cam_obj.inverse()).rotation;
    let (lo, hi) = (cfg.min_gain * fit.median_gain, cfg.max_gain * fit.median_gain);
    let mut gain = vec![0.0f32; gw * gh];
    let mut valid = vec![0.0f32; gw * gh];
    for (k, n) in grid.n.iter().enumerate() {
        if let Some(n) = n {
            gain[k] = fit.gain(&(rot * n)).clamp(lo, hi) as f32;
            valid[k] = 1.0;
        }
    }
    // Normalised convolution: cells without a normal (silhouette, depth steps) take their neighbours' gain.
    let sigma = cfg.smooth_px.max(0.0) / step as f32;
    let (num, den) = if sigma > 0.0 {
        let gv: Vec<f32> = gain.iter().zip(&valid).map(|(g, v)| g * v).collect();
        (ops::blur(&gv, gw, gh, sigma), ops::blur(&valid, gw, gh, sigma))
    } else {
        (gain, valid)
    };
    let fallback = fit.median_gain as f32;
    let cell: Vec<f32> = num
        .iter()
        .zip(&den)
        .map(|(n, d)| if *d > 1e-3 { n / d } else { fallback })
        .collect();
    let inv = 1.0 / step as f32;
    for y in 0..h {
        let gy = y as f32 * inv;
        let j0 = (gy as usize).min(gh - 1);
        let j1 = (j0 + 1).min(gh - 1);
        let b = gy - j0 as f32;
        for x in 0..w {
            if view.opacity.data[y * w + x] <= 0.0 {
                continue;
            }
            let gx = x as f32 * inv;
            let i0 = (gx as usize).min(gw - 1);
            let i1 = (i0 + 1).min(gw - 1);
            let a = gx - i0 as f32;
            let g = (1.0 - b) * ((1.0 - a) * cell[j0 * gw + i0] + a * cell[j0 * gw + i1])
                + b * ((1.0 - a) * cell[j1 * gw + i0] + a * cell[j1 * gw + i1]);
            for c in view.rgb.pixel_mut(x, y).iter_mut().take(3) {
                *c = if cfg.linear {
                    encode_fast(decode_fast(*c) * g)
                } else {
                    (*c * g).min(1.0)
                };
            }
        }
    }
}

/// Fits the shading at the estimate `pose` and applies it to `view` in place; returns the fit (`None`: the view
/// is left as rendered).
pub fn transfer(
    view: &mut ReferenceView,
    frame_rgb: &ChannelMap,
    pose: &Pose,
    cfg: &ShadingConfig,
) -> Option<ShadingFit> {
    let grid = NormalGrid::new(view, cfg.step, MAX_JUMP);
    let fit = fit_on_grid(view, &grid, frame_rgb, pose, cfg)?;
    apply_on_grid(view, &grid, &fit, pose, cfg);
    Some(fit)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::align::convergence_tests::{camera, perturb};
    use crate::align::reference::surface_normal;
    use crate::align::synthetic::SyntheticScene;
    use crate::lie::so3::exp_so3;
    use crate::lie::testing::Rng;
    use nalgebra::Translation3;

    #[test]
    fn srgb_tables_match_the_formulas() {
        for i in 0..=1000 {
            let v = i as f64 / 1000.0;
            assert!(
                (decode_fast(v as f32) as f64 - srgb_decode(v)).abs() < 1e-4,
                "decode {v}"
            );
            assert!(
                (encode_fast(v as f32) as f64 - srgb_encode(v)).abs() < 2e-3,
                "encode {v}"
            );
            assert!((srgb_decode(srgb_encode(v)) - v).abs() < 1e-9, "round trip {v}");
        }
    }

    #[test]
    fn order_other_than_1_or_2_is_refused() {
        let err = serde_json::from_str::<ShadingConfig>(r#"{"order": 3}"#)
            .unwrap_err()
            .to_string();
        assert!(err.contains("1 or 2"), "{err}");
        let ok: ShadingConfig = serde_json::from_str(r#"{"order": 2}"#).expect("order 2");
        assert_eq!(ok.order, 2);
        assert_eq!(
            serde_json::from_str::<ShadingConfig>("{}").expect("defaults"),
            ShadingConfig::default()
        );
    }

    #[test]
    fn basis_has_the_documented_terms() {
        let n = Vector3::new(0.6, 0.0, 0.8);
        let b = basis9(&n);
        assert!((b[1] - 0.6).abs() < 1e-12 && (b[3] - 0.8).abs() < 1e-12);
        assert!((b[5] - 0.48).abs() < 1e-12 && (b[8] - (3.0 * 0.64 - 1.0)).abs() < 1e-12);
    }

    /// The frame: the synthetic box at `gt` with its object pixels shaded by `truth(n)` (the frame's own normals).
    fn shaded_frame(scene: &SyntheticScene, gt: &Pose, truth: &dyn Fn(&Vector3<f64>) -> f64) -> (ChannelMap, usize) {
        let k = camera();
        let img = scene.frame(&k, gt);
        let mut rgb = img.rgb.clone();
        let mut shaded = 0;
        for y in 0..rgb.height {
            for x in 0..rgb.width {
                if img.opacity.pixel(x, y)[0] < 0.99 {
                    continue;
                }
                let Some(n) = surface_normal(&img.depth, &k, x as f64, y as f64, 0.003) else {
                    continue;
                };
                let s = truth(&n);
                rgb.pixel_mut(x, y)
                    .iter_mut()
                    .for_each(|v| *v = srgb_encode(srgb_decode(*v as f64) * s) as f32);
                shaded += 1;
            }
        }
        (rgb, shaded)
    }

    fn setup() -> (SyntheticScene, Pose) {
        let scene = SyntheticScene::new(Vector3::new(0.05, 0.035, 0.025), 5);
        let gt = Pose::from_parts(
            Translation3::new(0.01, -0.005, 0.45),
            exp_so3(&Vector3::new(0.5, -0.6, 0.2)),
        );
        (scene, gt)
    }

    /// A reference rendered 25 mm / 8° off the frame's pose, the estimate at the frame's pose: the fit recovers the
    /// frame's shading at the box's three visible normals, and the transferred reference is far nearer the frame.
    #[test]
    fn recovers_a_known_shading_through_the_pose_and_transfers_it() {
        let (scene, gt) = setup();
        let k = camera();
        let truth = |n: &Vector3<f64>| 0.45 + 0.7 * (0.3 * n.x - 0.5 * n.y - 0.8 * n.z).max(0.0);
        let (frame, shaded) = shaded_frame(&scene, &gt, &truth);
        assert!(shaded > 2000, "the test frame has {shaded} shaded pixels");
        let ref_pose = perturb(&mut Rng::new(3), &gt, 0.025, 8f64.to_radians());
        let view = scene.reference(&k, &ref_pose, 8);
        let cfg = ShadingConfig::default();
        let fit = fit(&view, &frame, &gt, &cfg).expect("a fit");
        let rot = (gt * ref_pose.inverse()).rotation;
        let grid = NormalGrid::new(&view, 2, MAX_JUMP);
        let mut err: Vec<f64> = grid
            .n
            .iter()
            .flatten()
            .map(|n| {
                let n = rot * n;
                (fit.gain(&n) - truth(&n)).abs() / truth(&n)
            })
            .collect();
        err.sort_by(|a, b| a.total_cmp(b));
        let med = err[err.len() / 2];
        assert!(med < 0.03, "median relative gain error {med}");
        // distance of the reference (at gt, to compare pixel by pixel) to the frame, before and after
        let at_gt = scene.reference(&k, &gt, 8);
        let mut shaded_view = at_gt.clone();
        transfer(&mut shaded_view, &frame, &gt, &cfg).expect("a transfer");
        let [x0, y0] = at_gt.crop_offset.map(|v| v as usize);
        let dist = |v: &ReferenceView| {
            let mut s = 0.0;
            for y in 0..v.rgb.height {
                for x in 0..v.rgb.width {
                    if v.opacity.pixel(x, y)[0] < 0.99 || x + x0 >= frame.width || y + y0 >= frame.height {
                        continue;
                    }
                    s += (lum_px(v.rgb.pixel(x, y), true) - lum_px(frame.pixel(x + x0, y + y0), true)).abs();
                }
            }
            s
        };
        let (before, after) = (dist(&at_gt), dist(&shaded_view));
        assert!(after < 0.3 * before, "distance to the frame {before} → {after}");
    }

    #[test]
    fn too_few_pixels_leave_the_view_alone() {
        let (scene, gt) = setup();
        let k = camera();
        let mut view = scene.reference(&k, &gt, 8);
        let before = view.rgb.data.clone();
        let frame = scene.frame(&k, &gt).rgb;
        let cfg = ShadingConfig {
            min_pixels: usize::MAX,
            ..ShadingConfig::default()
        };
        assert!(transfer(&mut view, &frame, &gt, &cfg).is_none());
        assert_eq!(view.rgb.data, before);
    }

    /// The shaded synthetic scene as a pass sees it: the scene, the GT, the shaded frame, its depth, the points.
    struct PassScene {
        scene: SyntheticScene,
        gt: Pose,
        frame: ChannelMap,
        depth: ChannelMap,
        points: Vec<nalgebra::Point3<f64>>,
    }

    fn pass_scene() -> PassScene {
        let (scene, gt) = setup();
        let truth = |n: &Vector3<f64>| 0.45 + 0.7 * (0.3 * n.x - 0.5 * n.y - 0.8 * n.z).max(0.0);
        let (frame, _) = shaded_frame(&scene, &gt, &truth);
        let depth = scene.frame(&camera(), &gt).depth;
        let points = scene.surface_points(0.004);
        PassScene {
            scene,
            gt,
            frame,
            depth,
            points,
        }
    }

    /// Through the pass preparation: the transfer changes the reference features of an RGB pass, and leaves those of
    /// an RGB-D pass alone unless `with_depth`.
    #[test]
    fn the_pass_transfers_in_rgb_and_in_rgbd_only_with_depth() {
        use crate::align::{AlignConfig, QueryFrame};
        use crate::features::GradientExtractor;
        let ps = pass_scene();
        let (scene, gt, k, ext) = (&ps.scene, ps.gt, camera(), GradientExtractor::default());
        let features = |with_depth_frame: bool, shading: Option<ShadingConfig>| {
            let query = QueryFrame::without_features(ps.frame.clone(), with_depth_frame.then(|| ps.depth.clone()), k);
            let cfg = AlignConfig {
                shading,
                ..AlignConfig::default()
            };
            let view = scene.reference(&k, &gt, 12);
            let (prep, _) = crate::align::refine::prepare_pass(view, &gt, &ps.points, &ext, &query, &cfg);
            prep.features
        };
        let on = Some(ShadingConfig::default());
        assert_ne!(
            features(false, None),
            features(false, on.clone()),
            "RGB: the transfer changed nothing"
        );
        assert_eq!(
            features(true, None),
            features(true, on.clone()),
            "RGB-D: transferred without with_depth"
        );
        let both = Some(ShadingConfig {
            with_depth: true,
            ..ShadingConfig::default()
        });
        assert_ne!(
            features(true, None),
            features(true, both),
            "RGB-D with with_depth: the transfer changed nothing"
        );
    }

    /// `refine` reports each pass's fit in RGB and none in RGB-D.
    #[test]
    fn refine_reports_the_fits() {
        use crate::align::{refine, AlignConfig, QueryFrame};
        use crate::features::GradientExtractor;
        let ps = pass_scene();
        let (scene, gt, k, ext) = (&ps.scene, ps.gt, camera(), GradientExtractor::default());
        let start = perturb(&mut Rng::new(5), &gt, 0.005, 1f64.to_radians());
        let cfg = AlignConfig::default();
        let rgb = QueryFrame::without_features(ps.frame.clone(), None, k);
        let rep = refine(scene, &ps.points, &ext, &rgb, &start, &cfg).expect("RGB refine");
        assert_eq!(rep.shading.len(), rep.passes.len());
        assert!(rep.shading.iter().all(|f| f.as_ref().is_some_and(|f| f.pixels >= 200)));
        let rgbd = QueryFrame::without_features(ps.frame.clone(), Some(ps.depth.clone()), k);
        let rep = refine(scene, &ps.points, &ext, &rgbd, &start, &cfg).expect("RGB-D refine");
        assert!(!rep.shading.is_empty() && rep.shading.iter().all(Option::is_none));
    }
}
