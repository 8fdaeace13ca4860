//! `pixtrack overlay`: the model's silhouette contour on dataset frames at the ground truth (green) and at a run's
//! estimate (magenta). Three forms:
//! - `--frame N --out x.png`: one still (the estimate drawn when `--run-csv` is given);
//! - `--run-csv CSV --video V --object O --out track.gif|track.mp4`: the whole track as an animation, frames in
//!   order, each with its ADD, rotation error and PRJ written under it (`harness::track_video`);
//! - `--run-csv CSV --tracks DIR`: one animation per track of the CSV, `DIR/<video>_<object>_<mode>.gif` (and
//!   `.mp4` where `ffmpeg` is on the PATH) — what `pixtrack eval --overlay` writes into a run folder.

use anyhow::{bail, Context};
use datasets::root::YcbRoot;
use datasets::sequence::{Sequence, YcbVideoSequence};
use harness::overlay::{overlay, EST_COLOR, GT_COLOR};
use harness::records::{pose_from_field, FrameRecord};
use harness::track_video::{self, Caption, TrackFrame, VideoConfig};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Arguments of `pixtrack overlay`.
#[derive(clap::Args)]
pub struct Args {
    /// YCB-Video-format dataset root holding data/<video>/ (a twin, or the real dataset).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Video id, e.g. 0050 (every video of the CSV with --tracks).
    #[arg(long)]
    pub video: Option<String>,
    /// Frame number (1-based file number): one still. Without it, the whole track of --run-csv as an animation.
    #[arg(long)]
    pub frame: Option<u32>,
    /// Objects to draw, comma-separated; default: every object of the frame that has a model (a still), the
    /// one object of the CSV's rows (an animation), every object (--tracks).
    #[arg(long, value_delimiter = ',', alias = "object")]
    pub objects: Vec<String>,
    /// A run's per-frame CSV (gzipped when it ends in .gz): its estimates are drawn, and its rows give an
    /// animation's frames and numbers.
    #[arg(long)]
    pub run_csv: Option<PathBuf>,
    /// Only rows of this mode (rgb / rgbd), when the CSV holds several.
    #[arg(long)]
    pub mode: Option<String>,
    /// Only rows of this method (e.g. pixtrack), when the CSV holds several.
    #[arg(long)]
    pub method: Option<String>,
    /// Output: a still as PNG, or JPEG when the name ends in .jpg (a quarter of the size, for committed figures);
    /// an animation as GIF (.gif) or MP4 (.mp4, needs ffmpeg on the PATH).
    #[arg(long, required_unless_present = "tracks", conflicts_with = "tracks")]
    pub out: Option<PathBuf>,
    /// Folder for one animation per track of --run-csv (video, object and mode; one method).
    #[arg(long, requires = "run_csv")]
    pub tracks: Option<PathBuf>,
    /// With --tracks: the formats to write, comma-separated (gif, mp4); mp4 is skipped, with a note, where ffmpeg
    /// is not on the PATH.
    #[arg(long, value_delimiter = ',', default_value = "gif,mp4")]
    pub formats: Vec<String>,
    /// Animation: frames per second.
    #[arg(long, default_value_t = VideoConfig::default().fps)]
    pub fps: f64,
    /// Animation: the longest side of the picture, pixels (the object's region is cropped and scaled down to it).
    #[arg(long, default_value_t = VideoConfig::default().max_side)]
    pub max_side: u32,
    /// Animation: GIF palette size (16–256).
    #[arg(long, default_value_t = VideoConfig::default().colors)]
    pub colors: u16,
    /// Animation: a GIF pixel keeps its colour while the frame's stays within this much of it on every channel
    /// (0–255, 0 = exact; smaller files for larger values; the contours and the text are always exact).
    #[arg(long, default_value_t = VideoConfig::default().tolerance)]
    pub tolerance: u8,
    /// YCB root (meshes and model frames). Default: $YCB_ROOT, else ../shared/ycb.
    #[arg(long)]
    pub ycb_root: Option<PathBuf>,
}

/// Draws the still or writes the animations.
pub fn run(args: Args) -> anyhow::Result<()> {
    let root = YcbRoot::discover(args.ycb_root.as_deref())?;
    if let Some(frame) = args.frame {
        if args.tracks.is_some() {
            bail!("--tracks writes whole tracks: leave out --frame");
        }
        return still(&args, &root, frame);
    }
    let Some(csv) = &args.run_csv else {
        bail!("without --frame, overlay animates a run's track: give --run-csv (or --frame N for one still)");
    };
    let records = harness::records::read_records(csv)?;
    let cfg = VideoConfig {
        max_side: args.max_side,
        fps: args.fps,
        colors: args.colors,
        tolerance: args.tolerance,
        ..Default::default()
    };
    let sel = Selection {
        video: args.video.clone(),
        objects: args.objects.clone(),
        mode: args.mode.clone(),
        method: args.method.clone(),
    };
    if let Some(dir) = &args.tracks {
        let formats = Formats::parse(&args.formats)?;
        let written = write_tracks(&args.dataset, &root, &records, &sel, dir, &cfg, formats)
            .with_context(|| format!("{}", csv.display()))?;
        println!("{}: {} animation(s) in {}", csv.display(), written.len(), dir.display());
        return Ok(());
    }
    let out = args.out.as_ref().expect("clap: --out or --tracks");
    let tracks = sel.tracks(&records);
    let key = match tracks.as_slice() {
        [one] => one.clone(),
        [] => bail!("{}: no row matches {}", csv.display(), sel.describe()),
        many => bail!(
            "{}: {} tracks match {} ({}); pick one with --video, --object, --mode and --method, or write them \
             all with --tracks DIR",
            csv.display(),
            many.len(),
            sel.describe(),
            many.iter().map(TrackKey::name).collect::<Vec<_>>().join(", ")
        ),
    };
    let frames = write_track(&args.dataset, &root, &records, &key, out, &cfg)?;
    println!(
        "{}: {frames} frames of {} {} ({}, {}; green = GT, magenta = estimate)",
        out.display(),
        key.video,
        key.object,
        key.method,
        key.mode
    );
    Ok(())
}

/// The formats `--formats` names.
#[derive(Debug, Clone, Copy)]
pub struct Formats {
    /// Write a GIF.
    pub gif: bool,
    /// Write an MP4 (where ffmpeg is on the PATH).
    pub mp4: bool,
}

impl Formats {
    fn parse(names: &[String]) -> anyhow::Result<Self> {
        let mut f = Formats { gif: false, mp4: false };
        for n in names {
            match n.as_str() {
                "gif" => f.gif = true,
                "mp4" => f.mp4 = true,
                other => bail!("--formats {other}: known formats are gif, mp4"),
            }
        }
        Ok(f)
    }

    /// GIF, and MP4 where ffmpeg is on the PATH (`pixtrack eval --overlay`).
    pub fn gif_and_mp4() -> Self {
        Formats { gif: true, mp4: true }
    }
}

/// One track of a per-frame CSV.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct TrackKey {
    /// Video id.
    pub video: String,
    /// Object name.
    pub object: String,
    /// Method of its rows.
    pub method: String,
    /// Mode of its rows.
    pub mode: String,
}

impl TrackKey {
    fn of(r: &FrameRecord) -> Self {
        TrackKey {
            video: r.video.clone(),
            object: r.object.clone(),
            method: r.method.clone(),
            mode: r.mode.clone(),
        }
    }

    fn name(&self) -> String {
        format!("{} {} {} {}", self.video, self.object, self.method, self.mode)
    }

    fn has(&self, r: &FrameRecord) -> bool {
        r.video == self.video && r.object == self.object && r.method == self.method && r.mode == self.mode
    }
}

/// Which rows of a CSV to animate.
#[derive(Debug, Clone, Default)]
pub struct Selection {
    /// Only this video.
    pub video: Option<String>,
    /// Only these objects (empty: all).
    pub objects: Vec<String>,
    /// Only this mode.
    pub mode: Option<String>,
    /// Only this method.
    pub method: Option<String>,
}

impl Selection {
    fn keeps(&self, r: &FrameRecord) -> bool {
        self.video.as_ref().is_none_or(|v| &r.video == v)
            && (self.objects.is_empty() || self.objects.contains(&r.object))
            && self.mode.as_ref().is_none_or(|m| &r.mode == m)
            && self.method.as_ref().is_none_or(|m| &r.method == m)
    }

    fn describe(&self) -> String {
        let mut parts = Vec::new();
        if let Some(v) = &self.video {
            parts.push(format!("video {v}"));
        }
        if !self.objects.is_empty() {
            parts.push(format!("objects {}", self.objects.join(",")));
        }
        if let Some(m) = &self.method {
            parts.push(format!("method {m}"));
        }
        if let Some(m) = &self.mode {
            parts.push(format!("mode {m}"));
        }
        if parts.is_empty() {
            "the selection".into()
        } else {
            parts.join(", ")
        }
    }

    /// The tracks of `records` this selection keeps, sorted.
    pub fn tracks(&self, records: &[FrameRecord]) -> Vec<TrackKey> {
        let keys: BTreeSet<TrackKey> = records.iter().filter(|r| self.keeps(r)).map(TrackKey::of).collect();
        keys.into_iter().collect()
    }
}

/// Writes one animation per track of `records` that `sel` keeps into `dir` (`<video>_<object>_<mode>.gif` /
/// `.mp4`); the rows must be of one method. Returns the files written.
pub fn write_tracks(
    dataset: &Path,
    root: &YcbRoot,
    records: &[FrameRecord],
    sel: &Selection,
    dir: &Path,
    cfg: &VideoConfig,
    formats: Formats,
) -> anyhow::Result<Vec<PathBuf>> {
    let tracks = sel.tracks(records);
    if tracks.is_empty() {
        bail!("no row matches {}", sel.describe());
    }
    let methods: BTreeSet<&str> = tracks.iter().map(|t| t.method.as_str()).collect();
    if methods.len() > 1 {
        bail!(
            "rows of several methods ({}): pick one with --method",
            methods.into_iter().collect::<Vec<_>>().join(", ")
        );
    }
    let mp4 = formats.mp4 && track_video::ffmpeg_available();
    if formats.mp4 && !mp4 {
        eprintln!("note: no ffmpeg on the PATH, so no MP4 (GIF only)");
    }
    std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
    let mut written = Vec::new();
    for key in &tracks {
        let stem = dir.join(format!("{}_{}_{}", key.video, key.object, key.mode));
        let composed = compose(dataset, root, records, key, cfg)?;
        if formats.gif {
            let p = stem.with_extension("gif");
            track_video::write_gif(&composed, cfg, &p)?;
            eprintln!("{}: {} frames", p.display(), composed.len());
            written.push(p);
        }
        if mp4 {
            let p = stem.with_extension("mp4");
            track_video::write_mp4(&composed, cfg.fps, &p)?;
            eprintln!("{}: {} frames", p.display(), composed.len());
            written.push(p);
        }
    }
    Ok(written)
}

/// Writes the animation of one track to `out` (GIF or MP4 by its extension); returns its frame count.
fn write_track(
    dataset: &Path,
    root: &YcbRoot,
    records: &[FrameRecord],
    key: &TrackKey,
    out: &Path,
    cfg: &VideoConfig,
) -> anyhow::Result<usize> {
    let ext = out
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if ext != "gif" && ext != "mp4" {
        bail!("--out {}: an animation is written as .gif or .mp4", out.display());
    }
    if ext == "mp4" && !track_video::ffmpeg_available() {
        bail!(
            "--out {}: MP4 needs ffmpeg on the PATH (none found); write a .gif instead",
            out.display()
        );
    }
    let composed = compose(dataset, root, records, key, cfg)?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
    }
    match ext.as_str() {
        "gif" => track_video::write_gif(&composed, cfg, out)?,
        _ => track_video::write_mp4(&composed, cfg.fps, out)?,
    }
    Ok(composed.len())
}

/// The composed frames of one track: its rows in frame order, each frame read from `dataset`.
fn compose(
    dataset: &Path,
    root: &YcbRoot,
    records: &[FrameRecord],
    key: &TrackKey,
    cfg: &VideoConfig,
) -> anyhow::Result<Vec<image::RgbImage>> {
    let mut rows: Vec<&FrameRecord> = records.iter().filter(|r| key.has(r)).collect();
    rows.sort_by_key(|r| r.frame);
    rows.dedup_by_key(|r| r.frame);
    let frames = root.model_frames()?;
    let mesh = datasets::models::load_mesh_y(&root.models_dir(), &key.object, &frames)
        .with_context(|| format!("mesh of {}", key.object))?;
    let seq = YcbVideoSequence::open(dataset, &key.video)?;
    let poses = |r: &FrameRecord| -> anyhow::Result<(geometry::Pose, geometry::Pose)> {
        let bad = |what: &str| format!("{} frame {} {}: bad {what} pose", r.video, r.frame, r.object);
        Ok((
            pose_from_field(&r.gt).with_context(|| bad("gt"))?,
            pose_from_field(&r.est).with_context(|| bad("est"))?,
        ))
    };
    // the region needs every frame's camera: read from the first frame (one camera per video)
    let first = rows.first().context("no row")?;
    let k0 = seq.frame(first.frame)?.intrinsics;
    let views = rows
        .iter()
        .map(|r| Ok((k0, poses(r)?.0)))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let region = track_video::track_region(&mesh.positions, &views, cfg.margin).with_context(|| {
        format!(
            "{} {}: the object is behind the camera at every ground truth",
            key.video, key.object
        )
    })?;
    let track_frames = rows.iter().map(|r| -> harness::Result<TrackFrame> {
        let f = seq.frame(r.frame)?;
        let (gt, est) = poses(r).map_err(|e| harness::HarnessError::Config(format!("{e:#}")))?;
        Ok(TrackFrame {
            color: f.color,
            k: f.intrinsics,
            gt,
            est,
            caption: Caption {
                header: vec![r.video.clone(), format!("frame {}", r.frame), r.mode.clone()],
                add_mm: r.add_mm,
                rot_deg: r.rot_err_deg,
                prj_px: r.prj_px,
                failed: r.status == harness::protocol::Status::Failed,
            },
        })
    });
    Ok(track_video::compose_track(
        track_frames,
        &mesh.positions,
        &mesh.triangles,
        region,
        cfg,
    )?)
}

/// One still: the frame with the GT contours and, given --run-csv, the run's estimates.
fn still(args: &Args, root: &YcbRoot, frame_no: u32) -> anyhow::Result<()> {
    let Some(video) = &args.video else {
        bail!("--frame needs --video");
    };
    let Some(out) = &args.out else {
        bail!("--frame needs --out (a .png or .jpg)");
    };
    let frames = root.model_frames()?;
    let seq = YcbVideoSequence::open(&args.dataset, video)?;
    let frame = seq.frame(frame_no)?;
    let records = match &args.run_csv {
        Some(p) => harness::records::read_records(p)?,
        None => Vec::new(),
    };
    let mut meshes = Vec::new();
    let mut poses = Vec::new();
    for o in &frame.objects {
        let Some(name) = o.name.clone() else { continue };
        if !args.objects.is_empty() && !args.objects.contains(&name) {
            continue;
        }
        let mesh = datasets::models::load_mesh_y(&root.models_dir(), &name, &frames)
            .with_context(|| format!("mesh of {name}"))?;
        let est = records
            .iter()
            .find(|r| {
                &r.video == video
                    && r.frame == frame_no
                    && r.object == name
                    && args.mode.as_ref().is_none_or(|m| &r.mode == m)
                    && args.method.as_ref().is_none_or(|m| &r.method == m)
            })
            .map(|r| {
                pose_from_field(&r.est)
                    .with_context(|| format!("{}: bad est pose for {name}", args.run_csv.as_ref().unwrap().display()))
            })
            .transpose()?;
        if args.run_csv.is_some() && est.is_none() {
            eprintln!("note: no row for {video} frame {frame_no} {name} in the run CSV");
        }
        poses.push((meshes.len(), o.t_cam_obj, est));
        meshes.push(mesh);
    }
    if meshes.is_empty() {
        bail!(
            "{video} frame {frame_no}: none of the objects {:?} is in the frame",
            args.objects
        );
    }
    let mut items = Vec::new();
    for (i, gt, est) in &poses {
        let m = &meshes[*i];
        items.push((m.positions.as_slice(), m.triangles.as_slice(), *gt, GT_COLOR));
        if let Some(e) = est {
            items.push((m.positions.as_slice(), m.triangles.as_slice(), *e, EST_COLOR));
        }
    }
    let img = overlay(&frame.color, &frame.intrinsics, &items);
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir).ok();
    }
    img.save(out).with_context(|| format!("{}", out.display()))?;
    println!(
        "{}: {} contour(s) on {video} frame {frame_no} (green = GT, magenta = estimate)",
        out.display(),
        items.len(),
    );
    Ok(())
}
