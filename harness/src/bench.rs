//! `make bench-track`: tracking speed of the NeRF-template tracker on fixed twin clips, per object, in RGB and
//! RGB-D, with the reference cache on and off, and where the time of a frame goes.
//!
//! Every clip is loaded into memory first (PNG decoding is not part of a tracker step), then each setting runs the
//! clip through the same protocol as `pixtrack eval` (oracle relocalisation); the settings of one (object, mode)
//! are interleaved `repeats` times so that they see the same machine load. Timings are the tracker's own
//! per-stage timings ([`crate::protocol::StepInfo`]): reference render, reference side of the preparation
//! (compositing, visibility, reference features), query features, LM, and the rest of the step ("other": frame
//! conversion, cache look-up, masks). Reference and query features are extracted concurrently, so their own times
//! overlap: "other" is the step less render, LM and the *wall* time of the preparation. Accuracy (median ADD, ADD below 5 and 15 % of the diameter,
//! relocalisations) is reported beside the speed so that a faster setting cannot hide a loss.

use crate::error::{HarnessError, Result};
use crate::metrics::{median, PointTree};
use crate::pixtrack::{PixTrackConfig, PixTrackMethod};
use crate::protocol::{run_track, ProtocolConfig, Scored};
use crate::run::{load, Method, Mode, TrackJob};
use datasets::sequence::YcbVideoSequence;
use serde::Serialize;
use std::path::PathBuf;

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    /// YCB-Video-format dataset (the twin).
    pub dataset: PathBuf,
    /// (video, object) clips.
    pub tracks: Vec<TrackJob>,
    /// Frame range, inclusive.
    pub frames: (u32, u32),
    /// Modes to run.
    pub modes: Vec<Mode>,
    /// Run each setting this many times, interleaved; fps is the median over the repeats.
    pub repeats: usize,
}

/// Median (and mean) milliseconds of each stage of a step.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct StageMs {
    /// Reference render (0 on a cache hit).
    pub render: f64,
    /// Reference side of the preparation: compositing, visibility, reference features.
    pub ref_features: f64,
    /// Query features (region of interest).
    pub query_features: f64,
    /// Levenberg–Marquardt.
    pub optimize: f64,
    /// The rest of the step.
    pub other: f64,
    /// The whole step.
    pub total: f64,
}

/// One measured setting.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    /// Object.
    pub object: String,
    /// Video.
    pub video: String,
    /// `rgb` / `rgbd`.
    pub mode: String,
    /// Reference cache on.
    pub cache: bool,
    /// Frames per run.
    pub frames: usize,
    /// Frames per second (frames / total step time), median over the repeats.
    pub fps: f64,
    /// fps of every repeat.
    pub fps_runs: Vec<f64>,
    /// Per-stage medians over every frame of every repeat, ms.
    pub median: StageMs,
    /// Per-stage means, ms (they add up to `1000 / fps` of the pooled runs).
    pub mean: StageMs,
    /// Cache hit rate, 0–1.
    pub hit_rate: f64,
    /// Median LM iterations per frame (all levels and passes).
    pub iterations: f64,
    /// Median ADD, mm (failed frames count as infinite).
    pub median_add_mm: f64,
    /// Fraction of frames with ADD below 5 % of the diameter.
    pub add_below_5: f64,
    /// Fraction of frames with ADD below 15 % of the diameter.
    pub add_below_15: f64,
    /// Oracle relocalisations.
    pub relocalizations: usize,
    /// Jitter of the translation error, mm (RMS second difference over the runs no relocalisation breaks).
    pub jitter_mm: f64,
    /// Jitter of the rotation error, degrees.
    pub jitter_deg: f64,
}

/// Jitter `(mm, degrees)` of a clip's scored frames, pooled over the segments no relocalisation breaks (a
/// relocalised frame starts a new segment).
fn clip_jitter(run: &[Scored]) -> (f64, f64) {
    let mut segments: Vec<Vec<_>> = vec![Vec::new()];
    for s in run {
        if s.relocalized {
            segments.push(Vec::new());
        }
        segments
            .last_mut()
            .expect("one segment")
            .push(crate::metrics::error_vectors(&s.est, &s.gt));
    }
    crate::metrics::pooled_jitter(&segments)
}

fn stage(s: &Scored) -> [f64; 6] {
    let i = &s.info;
    // ms_features is the wall time of the preparation, in which reference and query features overlap
    let other = (i.ms_total - i.ms_render - i.ms_features - i.ms_optimize).max(0.0);
    [
        i.ms_render,
        i.ms_ref_features,
        i.ms_query_features,
        i.ms_optimize,
        other,
        i.ms_total,
    ]
}

fn stage_ms(rows: &[&Scored], pick: impl Fn(Vec<f64>) -> f64) -> StageMs {
    let col = |k: usize| pick(rows.iter().map(|s| stage(s)[k]).collect());
    StageMs {
        render: col(0),
        ref_features: col(1),
        query_features: col(2),
        optimize: col(3),
        other: col(4),
        total: col(5),
    }
}

fn mean(v: Vec<f64>) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// The row of one setting from its runs (`runs[r]` = the scored frames of repeat `r`).
pub fn summarize(job: &TrackJob, mode: Mode, cache: bool, diameter_m: f64, runs: &[Vec<Scored>]) -> BenchRow {
    let fps_runs: Vec<f64> = runs
        .iter()
        .map(|r| {
            let ms: f64 = r.iter().map(|s| s.info.ms_total).sum();
            if ms > 0.0 {
                1000.0 * r.len() as f64 / ms
            } else {
                0.0
            }
        })
        .collect();
    let all: Vec<&Scored> = runs.iter().flatten().collect();
    let first = runs.first().map(Vec::as_slice).unwrap_or(&[]);
    let n = first.len().max(1) as f64;
    let err = |s: &Scored| {
        if s.status == crate::protocol::Status::Failed {
            f64::INFINITY
        } else {
            s.add_m
        }
    };
    let (jitter_mm, jitter_deg) = clip_jitter(first);
    BenchRow {
        jitter_mm,
        jitter_deg,
        object: job.object.clone(),
        video: job.video.clone(),
        mode: mode.as_str().into(),
        cache,
        frames: first.len(),
        fps: median(fps_runs.clone()),
        fps_runs,
        median: stage_ms(&all, median),
        mean: stage_ms(&all, mean),
        hit_rate: all.iter().filter(|s| s.info.cache_hit).count() as f64 / all.len().max(1) as f64,
        iterations: median(all.iter().map(|s| s.info.iterations as f64)),
        median_add_mm: median(first.iter().map(|s| err(s) * 1000.0)),
        add_below_5: first.iter().filter(|s| err(s) < 0.05 * diameter_m).count() as f64 / n,
        add_below_15: first.iter().filter(|s| err(s) < 0.15 * diameter_m).count() as f64 / n,
        relocalizations: first.iter().filter(|s| s.relocalized).count(),
    }
}

/// Runs every (clip, mode) with each of `settings` (label, cache on?, method configuration), interleaved, and
/// returns one row per (clip, mode, setting); `progress` gets a line after each row.
pub fn bench_track(
    cfg: &BenchConfig,
    method: &PixTrackMethod,
    settings: &[(bool, PixTrackConfig)],
    progress: &mut dyn FnMut(&BenchRow),
) -> Result<Vec<BenchRow>> {
    let classes_path = cfg.dataset.join("image_sets/classes.txt");
    let classes = datasets::image_sets::read_classes(&classes_path)?;
    let protocol = ProtocolConfig::default();
    let mut rows = Vec::new();
    for job in &cfg.tracks {
        let class_id = classes
            .iter()
            .position(|c| c == &job.object)
            .ok_or_else(|| HarnessError::Config(format!("{}: no class {}", classes_path.display(), job.object)))?
            as u32
            + 1;
        let seq = YcbVideoSequence::open(&cfg.dataset, &job.video)?;
        let (points, diameter_m) = method.model(&job.object)?;
        let tree = PointTree::new(&points);
        for &mode in &cfg.modes {
            let frames = (cfg.frames.0..=cfg.frames.1)
                .map(|n| load(&seq, n, class_id, mode))
                .collect::<Result<Vec<_>>>()?;
            let mut runs: Vec<Vec<Vec<Scored>>> = vec![Vec::new(); settings.len()];
            for _ in 0..cfg.repeats.max(1) {
                for (k, (_, pcfg)) in settings.iter().enumerate() {
                    let mut tracker = method.tracker_with(&job.object, mode, pcfg)?;
                    let mut scored = Vec::with_capacity(frames.len());
                    let clip = frames.iter().map(|(n, f, gt)| (*n, f.clone(), *gt));
                    run_track(&mut tracker, clip, &tree, &protocol, None, |s| scored.push(s.clone()))?;
                    runs[k].push(scored);
                }
            }
            for ((cache, _), r) in settings.iter().zip(&runs) {
                let row = summarize(job, mode, *cache, diameter_m, r);
                progress(&row);
                rows.push(row);
            }
        }
    }
    Ok(rows)
}

/// The report of `rows` as Markdown: the fps table (object × mode × cache) and the per-stage split.
pub fn report_md(rows: &[BenchRow], note: &str) -> String {
    let mut s = String::from("# Tracking speed (`make bench-track`)\n\n");
    s.push_str(note);
    s.push_str(&format!(
        "\n\nCode: pixtrack {}.",
        crate::provenance::Code::this_build().short()
    ));
    s.push_str("\n\n## Frames per second per object\n\n");
    s.push_str("| object | video | mode | fps cache on | fps cache off | hit rate | median ADD (mm) on / off | ADD < 15 % on / off | relocalizations on / off |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|\n");
    let find = |o: &str, m: &str, c: bool| rows.iter().find(|r| r.object == o && r.mode == m && r.cache == c);
    let mut seen = Vec::new();
    for r in rows {
        let key = (r.object.clone(), r.mode.clone());
        if seen.contains(&key) {
            continue;
        }
        seen.push(key);
        let (on, off) = (find(&r.object, &r.mode, true), find(&r.object, &r.mode, false));
        let f = |x: Option<&BenchRow>, g: &dyn Fn(&BenchRow) -> String| x.map_or("–".into(), g);
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} / {} | {} / {} | {} / {} |\n",
            r.object,
            r.video,
            r.mode,
            f(on, &|x| format!("{:.1}", x.fps)),
            f(off, &|x| format!("{:.1}", x.fps)),
            f(on, &|x| format!("{:.2}", x.hit_rate)),
            f(on, &|x| format!("{:.2}", x.median_add_mm)),
            f(off, &|x| format!("{:.2}", x.median_add_mm)),
            f(on, &|x| format!("{:.2}", x.add_below_15)),
            f(off, &|x| format!("{:.2}", x.add_below_15)),
            f(on, &|x| x.relocalizations.to_string()),
            f(off, &|x| x.relocalizations.to_string()),
        ));
    }
    s.push_str("\n## Where the time goes (ms per frame: median, mean in brackets)\n\n");
    s.push_str(
        "| object | mode | cache | render | ref. features | query features | LM | other | total | LM iterations |\n",
    );
    s.push_str("|---|---|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        let c = |m: f64, a: f64| format!("{m:.1} ({a:.1})");
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.0} |\n",
            r.object,
            r.mode,
            if r.cache { "on" } else { "off" },
            c(r.median.render, r.mean.render),
            c(r.median.ref_features, r.mean.ref_features),
            c(r.median.query_features, r.mean.query_features),
            c(r.median.optimize, r.mean.optimize),
            c(r.median.other, r.mean.other),
            c(r.median.total, r.mean.total),
            r.iterations,
        ));
    }
    s
}

/// One line per row for the console.
pub fn row_line(r: &BenchRow) -> String {
    format!(
        "bench-track {} {} {} cache {}: {:.1} fps (runs {:?}), median ms render {:.1} ref {:.1} query {:.1} LM {:.1} \
         other {:.1} total {:.1}; hit {:.2}; it {:.0}; ADD med {:.2} mm, <5% {:.2}, <15% {:.2}, reloc {}, \
         jitter {:.3} mm {:.3} deg",
        r.object,
        r.video,
        r.mode,
        if r.cache { "on" } else { "off" },
        r.fps,
        r.fps_runs.iter().map(|f| (f * 10.0).round() / 10.0).collect::<Vec<_>>(),
        r.median.render,
        r.median.ref_features,
        r.median.query_features,
        r.median.optimize,
        r.median.other,
        r.median.total,
        r.hit_rate,
        r.iterations,
        r.median_add_mm,
        r.add_below_5,
        r.add_below_15,
        r.relocalizations,
        r.jitter_mm,
        r.jitter_deg
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::{Status, StepInfo};
    use geometry::Pose;

    fn scored(ms: [f64; 5], hit: bool, add_m: f64, failed: bool) -> Scored {
        Scored {
            frame: 1,
            est: Pose::identity(),
            gt: Pose::identity(),
            add_m,
            adds_m: add_m,
            rot_err_deg: 0.0,
            trans_err_m: 0.0,
            along_ray_m: 0.0,
            across_ray_m: 0.0,
            prj_px: None,
            reason: if failed {
                crate::protocol::REASON_THRESHOLDS.into()
            } else {
                String::new()
            },
            status: if failed { Status::Failed } else { Status::Ok },
            relocalized: false,
            info: StepInfo {
                cache_hit: hit,
                iterations: 10,
                ms_render: ms[0],
                ms_ref_features: ms[1],
                ms_query_features: ms[2],
                ms_features: ms[1].max(ms[2]),
                ms_optimize: ms[3],
                ms_total: ms[4],
                failure: None,
            },
        }
    }

    #[test]
    fn summary_splits_stages_and_counts_failures() {
        let job = TrackJob {
            video: "0050".into(),
            object: "x".into(),
        };
        let run = vec![
            scored([10.0, 5.0, 5.0, 10.0, 40.0], false, 0.001, false),
            scored([0.0, 5.0, 5.0, 10.0, 20.0], true, 0.002, false),
            scored([0.0, 5.0, 5.0, 10.0, 20.0], true, 0.5, true),
            scored([0.0, 5.0, 5.0, 10.0, 20.0], true, 0.003, false),
        ];
        let r = summarize(&job, Mode::Rgb, true, 0.1, &[run]);
        // 4 frames in 100 ms.
        assert!((r.fps - 40.0).abs() < 1e-9);
        assert!((r.mean.total - 25.0).abs() < 1e-9 && (r.median.total - 20.0).abs() < 1e-9);
        assert!((r.mean.render - 2.5).abs() < 1e-9 && r.median.render == 0.0);
        // other = total − render − preparation wall time (max of the overlapping feature stages here) − LM:
        // 15 ms on the miss, 5 on the hits.
        assert!((r.mean.other - 7.5).abs() < 1e-9 && (r.median.other - 5.0).abs() < 1e-9);
        assert!((r.hit_rate - 0.75).abs() < 1e-12);
        // The failed frame counts as an infinite error: median of {1, 2, 3, ∞} mm = 2.5 mm.
        assert!((r.median_add_mm - 2.5).abs() < 1e-9);
        assert!((r.add_below_15 - 0.75).abs() < 1e-12 && (r.add_below_5 - 0.75).abs() < 1e-12);
        let md = report_md(&[r], "note");
        assert!(md.contains("| x | 0050 | rgb | 40.0 | – |"), "{md}");
    }
}
