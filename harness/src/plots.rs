//! PNG plots of evaluation results, drawn with `plotters` into an RGB buffer and written as PNG by `image`:
//! accuracy–threshold curves (the fraction of frames whose ADD or ADD-S is below a threshold, the curve whose
//! area is the VOCap AUC) and per-frame error traces (for the nightly report).
//!
//! Text needs a TrueType font. plotters is built without system font discovery (no fontconfig), so the font is
//! read from a file: `$PIXTRACK_FONT`, else the first of the usual DejaVu / Liberation paths that exists
//! (`make setup` installs `fonts-dejavu-core`). Without one, plotting fails with an error saying so.

use crate::error::{HarnessError, Result};
use crate::records::{group_by, FrameRecord};
use crate::summary::Summary;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Image size of every plot, pixels.
pub const PLOT_SIZE: (u32, u32) = (900, 600);

/// Font files tried when `$PIXTRACK_FONT` is not set.
const FONT_CANDIDATES: [&str; 5] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/Library/Fonts/Arial.ttf",
];

static FONT: OnceLock<std::result::Result<PathBuf, String>> = OnceLock::new();

/// Registers the plot font once; the error names the paths tried.
pub(crate) fn ensure_font() -> Result<()> {
    let r = FONT.get_or_init(|| {
        let mut tried: Vec<PathBuf> = Vec::new();
        if let Some(p) = std::env::var_os("PIXTRACK_FONT") {
            tried.push(PathBuf::from(p));
        }
        tried.extend(FONT_CANDIDATES.iter().map(PathBuf::from));
        for p in &tried {
            if let Ok(bytes) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return Ok(p.clone());
                }
            }
        }
        Err(format!(
            "no usable TrueType font for plots (tried {}); install fonts-dejavu-core or set PIXTRACK_FONT",
            tried
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ))
    });
    r.as_ref().map(|_| ()).map_err(|msg| HarnessError::Config(msg.clone()))
}

/// One line of a plot: a label and its (x, y) points.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Points in drawing order.
    pub points: Vec<(f64, f64)>,
}

/// The accuracy–threshold curve of `errors_mm` (a failed frame is `f64::INFINITY`): for thresholds 0 to
/// `max_mm` in `steps` steps, the fraction of all frames whose error is below the threshold.
pub fn accuracy_curve(errors_mm: &[f64], max_mm: f64, steps: usize) -> Vec<(f64, f64)> {
    let mut sorted: Vec<f64> = errors_mm.to_vec();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let n = sorted.len().max(1) as f64;
    (0..=steps)
        .map(|i| {
            let t = max_mm * i as f64 / steps as f64;
            let below = sorted.partition_point(|&e| e < t);
            (t, below as f64 / n)
        })
        .collect()
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// Draws `series` as lines into a PNG at `path`, axes from `x` and `y` ranges.
pub fn line_plot_png(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    series: &[Series],
) -> Result<()> {
    ensure_font()?;
    let (w, h) = PLOT_SIZE;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let draw_err = |e: String| HarnessError::Config(format!("{}: drawing the plot: {e}", path.display()));
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw_err(e.to_string()))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 24))
            .margin(15)
            .margin_right(30)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(x, y)
            .map_err(|e| draw_err(e.to_string()))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .label_style(("sans-serif", 15))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.1}"))
            .draw()
            .map_err(|e| draw_err(e.to_string()))?;
        for (i, s) in series.iter().enumerate() {
            let c = PALETTE[i % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(s.points.iter().copied(), c.stroke_width(2)))
                .map_err(|e| draw_err(e.to_string()))?
                .label(s.label.clone())
                .legend(move |(lx, ly)| PathElement::new(vec![(lx, ly), (lx + 20, ly)], c.stroke_width(2)));
        }
        if !series.is_empty() {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 15))
                .draw()
                .map_err(|e| draw_err(e.to_string()))?;
        }
        root.present().map_err(|e| draw_err(e.to_string()))?;
    }
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| HarnessError::Config(format!("{}: {e}", dir.display())))?;
    }
    image::save_buffer(path, &buf, w, h, image::ExtendedColorType::Rgb8)
        .map_err(|e| HarnessError::Config(format!("{}: writing the PNG: {e}", path.display())))
}

/// Which error a curve is drawn for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// ADD (mean point distance).
    Add,
    /// ADD-S (mean nearest-point distance).
    Adds,
}

impl Metric {
    fn name(self) -> &'static str {
        match self {
            Metric::Add => "ADD",
            Metric::Adds => "ADD-S",
        }
    }
    fn of(self, r: &FrameRecord) -> f64 {
        let e = match self {
            Metric::Add => r.add_mm,
            Metric::Adds => r.adds_mm,
        };
        if r.status == crate::protocol::Status::Failed || !e.is_finite() {
            f64::INFINITY
        } else {
            e
        }
    }
}

/// Writes one accuracy–threshold PNG per (metric, mode) of `records` into `dir`, named
/// `<metric>_<mode>.png` (e.g. `add_rgb.png`), with one line per (method, object); thresholds 0–100 mm, the
/// range of the VOCap AUC. Returns the files written.
pub fn accuracy_curves(records: &[FrameRecord], dir: &Path) -> Result<Vec<PathBuf>> {
    let groups = group_by(records, |r| (r.mode.clone(), r.method.clone(), r.object.clone()));
    let methods: std::collections::BTreeSet<&str> = records.iter().map(|r| r.method.as_str()).collect();
    let modes: std::collections::BTreeSet<&str> = records.iter().map(|r| r.mode.as_str()).collect();
    let mut written = Vec::new();
    for metric in [Metric::Add, Metric::Adds] {
        for mode in &modes {
            let series: Vec<Series> = groups
                .iter()
                .filter(|((m, _, _), _)| m == mode)
                .map(|((_, method, object), rs)| {
                    let errs: Vec<f64> = rs.iter().map(|r| metric.of(r)).collect();
                    Series {
                        label: if methods.len() > 1 {
                            format!("{method} {object}")
                        } else {
                            object.clone()
                        },
                        points: accuracy_curve(&errs, 100.0, 200),
                    }
                })
                .collect();
            let path = dir.join(format!("{}_{mode}.png", metric.name().to_lowercase().replace('-', "")));
            line_plot_png(
                &path,
                &format!("{} accuracy, {mode}", metric.name()),
                &format!("threshold on {} (mm)", metric.name()),
                "fraction of frames below",
                0.0..100.0,
                0.0..1.0,
                &series,
            )?;
            written.push(path);
        }
    }
    Ok(written)
}

/// Writes a per-frame ADD trace (mm, linear axis, clipped at `clip_mm`) of every (mode, object, video) track in
/// `records` to `path`; relocalised frames show as spikes to the clip value.
pub fn error_trace_png(records: &[FrameRecord], path: &Path, title: &str, clip_mm: f64) -> Result<()> {
    let groups = group_by(records, |r| (r.mode.clone(), r.object.clone(), r.video.clone()));
    let mut x_max = 1.0f64;
    let series: Vec<Series> = groups
        .into_iter()
        .map(|((mode, object, video), mut rs)| {
            rs.sort_by_key(|r| r.frame);
            let points: Vec<(f64, f64)> = rs
                .iter()
                .map(|r| (r.frame as f64, Metric::Add.of(r).min(clip_mm)))
                .collect();
            x_max = x_max.max(points.last().map(|p| p.0).unwrap_or(1.0));
            Series {
                label: format!("{object} {video} {mode}"),
                points,
            }
        })
        .collect();
    line_plot_png(path, title, "frame", "ADD (mm)", 0.0..x_max, 0.0..clip_mm, &series)
}

/// A Markdown list linking the curve PNGs (under `dir_rel`) of each mode in `summaries`.
pub fn curve_files_md(dir_rel: &str, summaries: &[Summary]) -> String {
    let modes: std::collections::BTreeSet<&str> = summaries.iter().map(|s| s.mode.as_str()).collect();
    let mut out = String::new();
    for mode in modes {
        out.push_str(&format!(
            "- {mode}: [ADD]({dir_rel}/add_{mode}.png), [ADD-S]({dir_rel}/adds_{mode}.png)\n"
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curve_counts_every_frame_and_failures_never_pass() {
        let errs = [1.0, 2.0, 3.0, f64::INFINITY];
        let c = accuracy_curve(&errs, 4.0, 4);
        assert_eq!(c, vec![(0.0, 0.0), (1.0, 0.0), (2.0, 0.25), (3.0, 0.5), (4.0, 0.75)]);
    }

    #[test]
    fn plot_png_is_written_and_shows_the_line() {
        // `make setup` installs the font, so a missing one is a failure here, not a skip.
        ensure_font().unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/p.png");
        let s = Series {
            label: "diag".into(),
            points: vec![(0.0, 0.0), (1.0, 1.0)],
        };
        line_plot_png(&path, "t", "x", "y", 0.0..1.0, 0.0..1.0, &[s]).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), PLOT_SIZE);
        // The first palette colour must appear (the diagonal line), and most pixels stay white.
        let blue = img.pixels().filter(|p| p.0 == [31, 119, 180]).count();
        let white = img.pixels().filter(|p| p.0 == [255, 255, 255]).count();
        assert!(blue > 300, "line pixels: {blue}");
        assert!(white as f64 > 0.7 * (PLOT_SIZE.0 * PLOT_SIZE.1) as f64);
    }
}
