//! Animated overlays of one track: every frame of a (video, object) track with the model's contour at the
//! ground truth (green) and at the estimate (magenta), the frame's ADD, rotation error and PRJ written under the
//! picture, as an animated GIF and, where `ffmpeg` is on the PATH, an MP4.
//!
//! Contract:
//! - The picture is the track's region, not the whole frame: the box of the model's vertices projected at every
//!   frame's ground truth, grown by [`VideoConfig::margin`] of its larger side on each side and clipped to the
//!   image; the same box for the whole track, so the camera of the animation does not move. An estimate that
//!   leaves the box is cut at its edge (its numbers still say how far it is).
//! - The crop is scaled down (never up) so that its longer side is at most [`VideoConfig::max_side`] pixels, and
//!   the contours are drawn at that size with the camera scaled to it (pixel centres at integer coordinates:
//!   `u' = (u − x0 + ½)·s − ½`), so they stay sharp: the ground truth's 3 px wide, the estimate's 1 px on top.
//! - The GIF has one global palette of [`VideoConfig::colors`] colours (the contour and text colours exact, the
//!   rest fitted to the frames by NeuQuant, no dithering) and stores in each frame after the first only the pixels
//!   that changed by more than [`VideoConfig::tolerance`] from what is shown (the others transparent; contour and
//!   text pixels always exact): small files for committed figures. It loops forever.
//! - The MP4 is H.264 (yuv420p, even sizes: the picture is padded by a black row or column where needed), written
//!   by piping raw RGB frames into `ffmpeg`.
//!
//! Text needs the plots' TrueType font ([`crate::plots`]: `$PIXTRACK_FONT` or DejaVu); without one, composing
//! fails with the plots' error.

use crate::error::{HarnessError, Result};
use crate::overlay::{contour, draw_edge, silhouette, EST_COLOR, GT_COLOR};
use geometry::{Intrinsics, Pose};
use image::RgbImage;
use nalgebra::Point3;
use plotters::prelude::*;
use std::path::Path;

/// Settings of an animated overlay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VideoConfig {
    /// Longest side of the picture (without the caption), pixels; the crop is scaled down to it, never up.
    pub max_side: u32,
    /// Frames per second.
    pub fps: f64,
    /// Palette size of the GIF, 16–256 (the contour and text colours included).
    pub colors: u16,
    /// Margin around the ground truth's box on each side, as a fraction of the box's larger side.
    pub margin: f64,
    /// GIF: a pixel keeps the colour already shown while the frame's colour stays within this much of it on
    /// every channel (0–255; 0 = exact). The contours and the caption are always exact.
    pub tolerance: u8,
}

impl Default for VideoConfig {
    fn default() -> Self {
        VideoConfig {
            max_side: 240,
            fps: 10.0,
            colors: 32,
            margin: 0.35,
            tolerance: 12,
        }
    }
}

/// What is written under a frame's picture.
#[derive(Debug, Clone, PartialEq)]
pub struct Caption {
    /// Leading words, e.g. the video, the frame number and the mode.
    pub header: Vec<String>,
    /// ADD, millimetres.
    pub add_mm: f64,
    /// Rotation error, degrees.
    pub rot_deg: f64,
    /// PRJ, pixels (`None`: unknown).
    pub prj_px: Option<f64>,
    /// Whether the protocol failed the frame.
    pub failed: bool,
}

impl Caption {
    /// The caption's words in order, each with its colour.
    fn words(&self) -> Vec<(String, [u8; 3])> {
        let white = [235, 235, 235];
        let mut w: Vec<(String, [u8; 3])> = self.header.iter().map(|h| (h.clone(), white)).collect();
        w.push((format!("ADD {}", number(self.add_mm, "mm")), white));
        w.push((format!("rot {}", number(self.rot_deg, "°")), white));
        if let Some(p) = self.prj_px {
            w.push((format!("PRJ {}", number(p, "px")), white));
        }
        if self.failed {
            w.push(("failed".into(), FAILED_COLOR));
        }
        w.push(("GT".into(), GT_COLOR));
        w.push(("estimate".into(), EST_COLOR));
        w
    }
}

/// Colour of the word `failed` in a caption.
const FAILED_COLOR: [u8; 3] = [255, 90, 60];
/// Caption background.
const BAND_COLOR: [u8; 3] = [0, 0, 0];
/// Caption font size, pixels.
const FONT_PX: u32 = 13;
/// Caption line height, pixels.
const LINE_PX: u32 = 16;

/// `value unit` with one decimal below 1000, none above; `∞` when not finite.
fn number(v: f64, unit: &str) -> String {
    let sep = if unit == "°" { "" } else { " " };
    if !v.is_finite() {
        format!("∞{sep}{unit}")
    } else if v.abs() < 1000.0 {
        format!("{v:.1}{sep}{unit}")
    } else {
        format!("{v:.0}{sep}{unit}")
    }
}

/// One frame of a track: the colour frame, its camera, the ground truth and the estimate, the caption.
pub struct TrackFrame {
    /// Colour frame.
    pub color: RgbImage,
    /// Its camera (width and height those of `color`).
    pub k: Intrinsics,
    /// Ground-truth `T_cam_obj`.
    pub gt: Pose,
    /// Estimated `T_cam_obj`.
    pub est: Pose,
    /// Text under the picture.
    pub caption: Caption,
}

/// The crop `[x0, y0, width, height]` of a track: the box of `positions` (object frame, metres) projected at each
/// `(camera, ground truth)`, grown by `margin` of its larger side on each side, clipped to the image. `None` when
/// no vertex is in front of a camera.
pub fn track_region(positions: &[Point3<f32>], views: &[(Intrinsics, Pose)], margin: f64) -> Option<[u32; 4]> {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    let (mut w, mut h) = (0u32, 0u32);
    for (k, pose) in views {
        (w, h) = (k.width, k.height);
        for p in positions {
            let c = pose * Point3::new(p.x as f64, p.y as f64, p.z as f64);
            if c.z <= 0.01 {
                continue;
            }
            let (u, v) = (k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy);
            lo = [lo[0].min(u), lo[1].min(v)];
            hi = [hi[0].max(u), hi[1].max(v)];
        }
    }
    if !lo[0].is_finite() || w == 0 || h == 0 {
        return None;
    }
    let grow = margin * (hi[0] - lo[0]).max(hi[1] - lo[1]).max(16.0);
    let x0 = (lo[0] - grow).floor().clamp(0.0, w as f64 - 1.0) as u32;
    let y0 = (lo[1] - grow).floor().clamp(0.0, h as f64 - 1.0) as u32;
    let x1 = (hi[0] + grow).ceil().clamp(0.0, w as f64 - 1.0) as u32;
    let y1 = (hi[1] + grow).ceil().clamp(0.0, h as f64 - 1.0) as u32;
    (x1 > x0 && y1 > y0).then(|| [x0, y0, x1 - x0 + 1, y1 - y0 + 1])
}

/// The size of `region` scaled so that its longer side is at most `max_side` (never enlarged).
pub fn picture_size(region: [u32; 4], max_side: u32) -> (u32, u32) {
    let s = (max_side.max(16) as f64 / region[2].max(region[3]) as f64).min(1.0);
    (
        ((region[2] as f64 * s).round() as u32).max(1),
        ((region[3] as f64 * s).round() as u32).max(1),
    )
}

/// `k` for the picture of `size` cut out of `region` and scaled (pixel centres at integer coordinates).
pub fn picture_camera(k: &Intrinsics, region: [u32; 4], size: (u32, u32)) -> Intrinsics {
    let (sx, sy) = (size.0 as f64 / region[2] as f64, size.1 as f64 / region[3] as f64);
    Intrinsics {
        fx: k.fx * sx,
        fy: k.fy * sy,
        cx: (k.cx - region[0] as f64 + 0.5) * sx - 0.5,
        cy: (k.cy - region[1] as f64 + 0.5) * sy - 0.5,
        width: size.0,
        height: size.1,
    }
}

/// The picture of one frame: `region` of the colour frame scaled to `size`, with the contours of the mesh
/// (`positions`, `triangles`, object frame) at the ground truth and the estimate.
pub fn picture(
    frame: &TrackFrame,
    positions: &[Point3<f32>],
    triangles: &[[u32; 3]],
    region: [u32; 4],
    size: (u32, u32),
) -> RgbImage {
    let crop = image::imageops::crop_imm(&frame.color, region[0], region[1], region[2], region[3]).to_image();
    let small = if (region[2], region[3]) == size {
        crop
    } else {
        image::imageops::resize(&crop, size.0, size.1, image::imageops::FilterType::Triangle)
    };
    let k = picture_camera(&frame.k, region, size);
    let mut out = small;
    // the GT 3 px wide under the estimate's 1 px: both stay visible where they coincide
    for (pose, color, thickness) in [(frame.gt, GT_COLOR, 2), (frame.est, EST_COLOR, 1)] {
        let edge = contour(
            &silhouette(positions, triangles, &pose, &k),
            size.0 as usize,
            size.1 as usize,
        );
        draw_edge(&mut out, &edge, color, thickness);
    }
    out
}

/// One caption line: its words, each with its colour and width in pixels.
type CaptionLine = Vec<(String, [u8; 3], u32)>;

/// The caption's words broken into lines that fit `width` pixels (a word wider than a line gets its own).
fn caption_lines(caption: &Caption, width: u32) -> Result<Vec<CaptionLine>> {
    crate::plots::ensure_font()?;
    let style = TextStyle::from(("sans-serif", FONT_PX as f64).into_font());
    let mut lines: Vec<CaptionLine> = vec![Vec::new()];
    let space = text_width(" ", &style)?.max(3) * 2;
    let mut used = 0;
    for (word, color) in caption.words() {
        let w = text_width(&word, &style)?;
        let line = lines.last_mut().expect("one line at least");
        if !line.is_empty() && used + space + w + 8 > width {
            lines.push(vec![(word, color, w)]);
            used = w;
        } else {
            used += if line.is_empty() { w } else { space + w };
            line.push((word, color, w));
        }
    }
    Ok(lines)
}

fn text_width(text: &str, style: &TextStyle<'_>) -> Result<u32> {
    style
        .font
        .box_size(text)
        .map(|(w, _)| w)
        .map_err(|e| HarnessError::Config(format!("measuring caption text: {e}")))
}

/// How many caption lines `caption` needs under a picture `width` pixels wide.
pub fn caption_line_count(caption: &Caption, width: u32) -> Result<u32> {
    Ok(caption_lines(caption, width)?.len() as u32)
}

/// `picture` with a black band of `lines` caption lines under it, the caption written there.
pub fn with_caption(picture: &RgbImage, caption: &Caption, lines: u32) -> Result<RgbImage> {
    let (w, h) = picture.dimensions();
    let band = lines.max(1) * LINE_PX + 6;
    let mut out = RgbImage::new(w, h + band);
    image::imageops::replace(&mut out, picture, 0, 0);
    let words = caption_lines(caption, w)?;
    let mut buf: Vec<u8> = std::iter::repeat_n(BAND_COLOR, (w * band) as usize).flatten().collect();
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, band)).into_drawing_area();
        let space = text_width(" ", &TextStyle::from(("sans-serif", FONT_PX as f64).into_font()))?.max(3) * 2;
        for (row, line) in words.iter().enumerate().take(lines.max(1) as usize) {
            let mut x = 4i32;
            for (word, color, width) in line {
                let rgb = RGBColor(color[0], color[1], color[2]);
                let style = TextStyle::from(("sans-serif", FONT_PX as f64).into_font()).color(&rgb);
                root.draw_text(word, &style, (x, 3 + row as i32 * LINE_PX as i32))
                    .map_err(|e| HarnessError::Config(format!("drawing the caption: {e}")))?;
                x += (*width + space) as i32;
            }
        }
        root.present()
            .map_err(|e| HarnessError::Config(format!("drawing the caption: {e}")))?;
    }
    let band_img = RgbImage::from_raw(w, band, buf).expect("w·band·3 bytes");
    image::imageops::replace(&mut out, &band_img, 0, h as i64);
    Ok(out)
}

/// Every frame of a track composed: pictures of one size, each with a caption band of the same height (the
/// most lines any caption needs).
pub fn compose_track(
    frames: impl IntoIterator<Item = Result<TrackFrame>>,
    positions: &[Point3<f32>],
    triangles: &[[u32; 3]],
    region: [u32; 4],
    cfg: &VideoConfig,
) -> Result<Vec<RgbImage>> {
    let size = picture_size(region, cfg.max_side);
    let mut pictures = Vec::new();
    let mut lines = 1;
    for f in frames {
        let f = f?;
        lines = lines.max(caption_line_count(&f.caption, size.0)?);
        pictures.push((picture(&f, positions, triangles, region, size), f.caption));
    }
    pictures.iter().map(|(p, c)| with_caption(p, c, lines)).collect()
}

/// The GIF's palette: index 0 is the transparent slot, then the contour, caption and band colours exactly,
/// then NeuQuant's colours of (a sample of) the frames, `colors` entries in all.
struct Palette {
    rgb: Vec<u8>,
    fixed: Vec<[u8; 3]>,
    quant: color_quant::NeuQuant,
}

impl Palette {
    fn fit(frames: &[RgbImage], colors: u16) -> Palette {
        let fixed = vec![GT_COLOR, EST_COLOR, FAILED_COLOR, BAND_COLOR, [235, 235, 235]];
        let n_quant = (colors.clamp(16, 256) as usize) - 1 - fixed.len();
        let total: usize = frames.iter().map(|f| f.as_raw().len() / 3).sum();
        // about 400k pixels fit the palette, whatever the track's length
        let step = (total / 400_000).max(1);
        let mut sample = Vec::with_capacity(4 * (total / step + 1));
        let mut i = 0usize;
        for f in frames {
            for px in f.as_raw().chunks_exact(3) {
                if i % step == 0 {
                    sample.extend_from_slice(&[px[0], px[1], px[2], 255]);
                }
                i += 1;
            }
        }
        let quant = color_quant::NeuQuant::new(10, n_quant, &sample);
        let mut rgb = vec![0u8, 0, 0];
        for c in &fixed {
            rgb.extend_from_slice(c);
        }
        rgb.extend(quant.color_map_rgb());
        Palette { rgb, fixed, quant }
    }

    /// Whether a pixel showing palette entry `shown` may stay as it is when the frame has `px` (palette entry
    /// `new`): the same entry, or a colour within `tolerance` of it on every channel where neither is one of
    /// the fixed colours.
    fn keeps(&self, shown: u8, new: u8, px: &[u8], tolerance: u8) -> bool {
        if shown == new {
            return true;
        }
        let fixed = |i: u8| (1..=self.fixed.len()).contains(&(i as usize));
        if fixed(shown) || fixed(new) {
            return false;
        }
        let c = &self.rgb[shown as usize * 3..shown as usize * 3 + 3];
        c.iter().zip(px).all(|(a, b)| a.abs_diff(*b) <= tolerance)
    }

    fn index(&self, px: &[u8]) -> u8 {
        if let Some(i) = self.fixed.iter().position(|c| c[..] == px[..3]) {
            return (1 + i) as u8;
        }
        (1 + self.fixed.len() + self.quant.index_of(&[px[0], px[1], px[2], 255])) as u8
    }
}

/// Writes `frames` (all of one size) as a looping GIF at `cfg.fps` with a palette of `cfg.colors`: each frame
/// after the first stores only the pixels that differ from what is already shown by more than `cfg.tolerance`
/// (the contour and caption colours always exactly).
pub fn write_gif(frames: &[RgbImage], cfg: &VideoConfig, path: &Path) -> Result<()> {
    let io = |e: &dyn std::fmt::Display| HarnessError::Config(format!("{}: {e}", path.display()));
    let Some(first) = frames.first() else {
        return Err(io(&"no frame to write"));
    };
    let (w, h) = first.dimensions();
    if w > u16::MAX as u32 || h > u16::MAX as u32 || frames.iter().any(|f| f.dimensions() != (w, h)) {
        return Err(io(&"frames of different sizes, or over 65535 pixels"));
    }
    let palette = Palette::fit(frames, cfg.colors);
    let tmp = path.with_extension("gif.partial");
    let file = std::fs::File::create(&tmp).map_err(|e| io(&e))?;
    {
        let mut enc =
            gif::Encoder::new(std::io::BufWriter::new(file), w as u16, h as u16, &palette.rgb).map_err(|e| io(&e))?;
        enc.set_repeat(gif::Repeat::Infinite).map_err(|e| io(&e))?;
        let delay = (100.0 / cfg.fps.max(0.1)).round().clamp(2.0, 65535.0) as u16;
        // the palette index each pixel shows so far (none before the first frame)
        let mut shown: Option<Vec<u8>> = None;
        for f in frames {
            let mut indices: Vec<u8> = f.as_raw().chunks_exact(3).map(|px| palette.index(px)).collect();
            let mut frame = gif::Frame {
                width: w as u16,
                height: h as u16,
                delay,
                dispose: gif::DisposalMethod::Keep,
                ..Default::default()
            };
            match &mut shown {
                None => shown = Some(indices.clone()),
                Some(shown) => {
                    frame.transparent = Some(0);
                    for ((i, s), px) in indices.iter_mut().zip(shown.iter_mut()).zip(f.as_raw().chunks_exact(3)) {
                        if palette.keeps(*s, *i, px, cfg.tolerance) {
                            *i = 0;
                        } else {
                            *s = *i;
                        }
                    }
                }
            }
            frame.buffer = indices.into();
            enc.write_frame(&frame).map_err(|e| io(&e))?;
        }
    }
    std::fs::rename(&tmp, path).map_err(|e| io(&e))
}

/// Whether an `ffmpeg` executable runs from the PATH.
pub fn ffmpeg_available() -> bool {
    std::process::Command::new("ffmpeg")
        .arg("-version")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Writes `frames` (all of one size) as an H.264 MP4 at `fps` through `ffmpeg`.
pub fn write_mp4(frames: &[RgbImage], fps: f64, path: &Path) -> Result<()> {
    use std::io::Write;
    let err = |e: &dyn std::fmt::Display| HarnessError::Config(format!("{}: {e}", path.display()));
    let Some(first) = frames.first() else {
        return Err(err(&"no frame to write"));
    };
    let (w, h) = first.dimensions();
    let (we, he) = (w + w % 2, h + h % 2);
    let tmp = path.with_extension("partial.mp4");
    let mut child = std::process::Command::new("ffmpeg")
        .args(["-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s"])
        .arg(format!("{we}x{he}"))
        .args([
            "-r",
            &format!("{fps}"),
            "-i",
            "-",
            "-c:v",
            "libx264",
            "-pix_fmt",
            "yuv420p",
        ])
        .args(["-movflags", "+faststart"])
        .arg(&tmp)
        .stdin(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .map_err(|e| err(&format!("cannot run ffmpeg: {e}")))?;
    {
        let mut stdin = child.stdin.take().expect("piped stdin");
        for f in frames {
            let mut padded = RgbImage::new(we, he);
            image::imageops::replace(&mut padded, f, 0, 0);
            if stdin.write_all(padded.as_raw()).is_err() {
                break;
            }
        }
    }
    let out = child.wait_with_output().map_err(|e| err(&e))?;
    if !out.status.success() {
        let _ = std::fs::remove_file(&tmp);
        let msg = String::from_utf8_lossy(&out.stderr);
        return Err(err(&format!(
            "ffmpeg failed: {}",
            msg.trim().lines().last().unwrap_or("no message")
        )));
    }
    std::fs::rename(&tmp, path).map_err(|e| err(&e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    fn square() -> (Vec<Point3<f32>>, Vec<[u32; 3]>) {
        let p = vec![
            Point3::new(-0.05, -0.05, 0.0),
            Point3::new(0.05, -0.05, 0.0),
            Point3::new(0.05, 0.05, 0.0),
            Point3::new(-0.05, 0.05, 0.0),
        ];
        (p, vec![[0, 1, 2], [0, 2, 3]])
    }

    fn cam() -> Intrinsics {
        Intrinsics {
            fx: 500.0,
            fy: 510.0,
            cx: 160.3,
            cy: 119.6,
            width: 320,
            height: 240,
        }
    }

    fn at(x: f64) -> Pose {
        geometry::pose_from_rt(Matrix3::identity(), Vector3::new(x, 0.0, 1.0))
    }

    fn caption(add: f64) -> Caption {
        Caption {
            header: vec!["0001".into(), "frame 3".into(), "rgbd".into()],
            add_mm: add,
            rot_deg: 1.25,
            prj_px: Some(2.5),
            failed: add > 100.0,
        }
    }

    #[test]
    fn region_is_the_grown_box_of_the_ground_truths() {
        let (p, _) = square();
        // ±25 px around (160.3, 119.6) (x), ±25.5 px (y); at x = 2 cm the box moves 10 px right.
        let r = track_region(&p, &[(cam(), at(0.0)), (cam(), at(0.02))], 0.0).unwrap();
        assert_eq!(r, [135, 94, 62, 53]);
        let grown = track_region(&p, &[(cam(), at(0.0))], 0.5).unwrap();
        assert!(grown[2] > 100 && grown[0] < 112, "{grown:?}");
        // clipped to the image
        let big = track_region(&p, &[(cam(), at(0.0))], 10.0).unwrap();
        assert_eq!(big, [0, 0, 320, 240]);
        // behind the camera: no region
        let behind = geometry::pose_from_rt(Matrix3::identity(), Vector3::new(0.0, 0.0, -1.0));
        assert_eq!(track_region(&p, &[(cam(), behind)], 0.0), None);
    }

    #[test]
    fn picture_camera_maps_pixel_centres() {
        let k = cam();
        let region = [100, 50, 200, 100];
        let size = picture_size(region, 100);
        assert_eq!(size, (100, 50));
        let ks = picture_camera(&k, region, size);
        // full-image pixel (100, 50) is the crop's (0, 0); scaled by ½ its centre is at −¼.
        let u = |k: &Intrinsics, x: f64| k.fx * x + k.cx;
        let x = (100.0 - k.cx) / k.fx;
        assert!((u(&ks, x) - (-0.25)).abs() < 1e-9);
        let x = (299.0 - k.cx) / k.fx;
        assert!((u(&ks, x) - 99.25).abs() < 1e-9);
        assert_eq!(picture_size(region, 1000), (200, 100));
    }

    #[test]
    fn composed_frames_show_both_contours_and_a_caption() {
        let (p, t) = square();
        let frames = (0..3).map(|i| {
            Ok(TrackFrame {
                color: RgbImage::from_pixel(320, 240, image::Rgb([90, 90, 90])),
                k: cam(),
                gt: at(0.0),
                est: at(0.004 * i as f64),
                caption: caption(10.0 * i as f64),
            })
        });
        let region = track_region(&p, &[(cam(), at(0.0))], 0.35).unwrap();
        let out = compose_track(frames, &p, &t, region, &VideoConfig::default()).unwrap();
        assert_eq!(out.len(), 3);
        let (w, h) = out[0].dimensions();
        assert!(out.iter().all(|f| f.dimensions() == (w, h)));
        assert!(h > region[3] + LINE_PX, "a caption band under the picture");
        let count = |img: &RgbImage, c: [u8; 3]| img.pixels().filter(|px| px.0 == c).count();
        for f in &out {
            assert!(count(f, GT_COLOR) > 100 && count(f, EST_COLOR) > 100);
        }
        // the band holds text: light pixels below the picture
        let band_light = (region[3]..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| out[0].get_pixel(x, y).0[0] > 150)
            .count();
        assert!(band_light > 50, "{band_light}");
    }

    #[test]
    fn gif_reads_back_with_every_frame_and_the_exact_contour_colours() {
        let (p, t) = square();
        let frames: Vec<_> = (0..4)
            .map(|i| {
                let mut color = RgbImage::new(320, 240);
                for (x, y, px) in color.enumerate_pixels_mut() {
                    *px = image::Rgb([(x % 256) as u8, (y % 256) as u8, 128]);
                }
                Ok(TrackFrame {
                    color,
                    k: cam(),
                    gt: at(0.0),
                    est: at(0.005 * i as f64),
                    caption: caption(5.0),
                })
            })
            .collect();
        let region = track_region(&p, &[(cam(), at(0.0))], 0.35).unwrap();
        let composed = compose_track(frames, &p, &t, region, &VideoConfig::default()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.gif");
        write_gif(&composed, &VideoConfig::default(), &path).unwrap();
        let mut opts = gif::DecodeOptions::new();
        opts.set_color_output(gif::ColorOutput::RGBA);
        let mut dec = opts.read_info(std::fs::File::open(&path).unwrap()).unwrap();
        let (w, h) = composed[0].dimensions();
        assert_eq!((dec.width() as u32, dec.height() as u32), (w, h));
        let mut canvas = vec![0u8; (w * h * 4) as usize];
        let mut n = 0;
        while let Some(f) = dec.read_next_frame().unwrap() {
            assert_eq!((f.width as u32, f.height as u32, f.delay), (w, h, 10));
            for (i, px) in f.buffer.chunks_exact(4).enumerate() {
                if px[3] != 0 {
                    canvas[i * 4..i * 4 + 4].copy_from_slice(px);
                }
            }
            // the composed frame's contour pixels are exactly there, after the transparent-pixel delta
            for (i, px) in composed[n].as_raw().chunks_exact(3).enumerate() {
                if px == GT_COLOR || px == EST_COLOR {
                    assert_eq!(&canvas[i * 4..i * 4 + 3], px, "frame {n} pixel {i}");
                }
            }
            n += 1;
        }
        assert_eq!(n, 4);
    }

    #[test]
    fn numbers_read_as_in_the_tables() {
        assert_eq!(number(12.345, "mm"), "12.3 mm");
        assert_eq!(number(1234.4, "mm"), "1234 mm");
        assert_eq!(number(f64::INFINITY, "px"), "∞ px");
        assert_eq!(number(2.04, "°"), "2.0°");
    }
}
