//! `pixtrack overlay`: draws the model's silhouette contour on a dataset frame, at the ground truth (green) and,
//! given a run's per-frame CSV, at that run's estimate (magenta), and writes a PNG.

use anyhow::{bail, Context};
use datasets::root::YcbRoot;
use datasets::sequence::{Sequence, YcbVideoSequence};
use harness::overlay::{overlay, EST_COLOR, GT_COLOR};
use std::path::PathBuf;

/// Arguments of `pixtrack overlay`.
#[derive(clap::Args)]
pub struct Args {
    /// YCB-Video-format dataset root holding data/<video>/ (a twin, or the real dataset).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Video id, e.g. 0050.
    #[arg(long)]
    pub video: String,
    /// Frame number (1-based file number).
    #[arg(long)]
    pub frame: u32,
    /// Objects to draw, comma-separated; default: every object of the frame that has a model.
    #[arg(long, value_delimiter = ',')]
    pub objects: Vec<String>,
    /// A run's per-frame CSV: draws its estimate for this (video, frame, object) too.
    #[arg(long)]
    pub run_csv: Option<PathBuf>,
    /// With --run-csv: only rows of this mode (rgb / rgbd), when the CSV holds several.
    #[arg(long)]
    pub mode: Option<String>,
    /// With --run-csv: only rows of this method (e.g. pixtrack), when the CSV holds several.
    #[arg(long)]
    pub method: Option<String>,
    /// Output image: PNG, or JPEG when the name ends in .jpg (a quarter of the size, for committed figures).
    #[arg(long)]
    pub out: PathBuf,
    /// YCB root (meshes and model frames). Default: $YCB_ROOT, else ../shared/ycb.
    #[arg(long)]
    pub ycb_root: Option<PathBuf>,
}

/// Draws the overlay.
pub fn run(args: Args) -> anyhow::Result<()> {
    let root = YcbRoot::discover(args.ycb_root.as_deref())?;
    let frames = root.model_frames()?;
    let seq = YcbVideoSequence::open(&args.dataset, &args.video)?;
    let frame = seq.frame(args.frame)?;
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
                r.video == args.video
                    && r.frame == args.frame
                    && r.object == name
                    && args.mode.as_ref().is_none_or(|m| &r.mode == m)
                    && args.method.as_ref().is_none_or(|m| &r.method == m)
            })
            .map(|r| {
                harness::records::pose_from_field(&r.est)
                    .with_context(|| format!("{}: bad est pose for {name}", args.run_csv.as_ref().unwrap().display()))
            })
            .transpose()?;
        if args.run_csv.is_some() && est.is_none() {
            eprintln!(
                "note: no row for {} frame {} {name} in the run CSV",
                args.video, args.frame
            );
        }
        poses.push((meshes.len(), o.t_cam_obj, est));
        meshes.push(mesh);
    }
    if meshes.is_empty() {
        bail!(
            "{} frame {}: none of the objects {:?} is in the frame",
            args.video,
            args.frame,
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
    if let Some(dir) = args.out.parent() {
        std::fs::create_dir_all(dir).ok();
    }
    img.save(&args.out).with_context(|| format!("{}", args.out.display()))?;
    println!(
        "{}: {} contour(s) on {} frame {} (green = GT, magenta = estimate)",
        args.out.display(),
        items.len(),
        args.video,
        args.frame
    );
    Ok(())
}
