//! `pixtrack refine`: one frame, one object, one initial pose → the refined pose and the optimiser's diagnostics
//! as JSON (for basin studies). The frame comes from a YCB-Video-format dataset (`--dataset --video`) or from a
//! `gt.json` of real test frames (`--gt-json`). The initial pose is given, or the ground truth perturbed by a
//! seeded random rigid motion of a given size (the draw of `pixtrack basin`'s trial `--trial` with the same seed).

use anyhow::{bail, Context};
use datasets::geometry::{pose_from_rt, pose_to_rows};
use datasets::gt_json::GtJson;
use datasets::root::YcbRoot;
use datasets::sequence::{Sequence, YcbVideoSequence};
use harness::basin::{perturb, Perturbation};
use harness::pixtrack::{PixTrackConfig, PixTrackMethod, Template};
use harness::run::{Method, Mode};
use nalgebra::Vector3;
use std::path::PathBuf;

/// Arguments of `pixtrack refine`.
#[derive(clap::Args)]
pub struct Args {
    /// YCB-Video-format dataset root (real or twin).
    #[arg(long, default_value = "work/twin")]
    pub dataset: PathBuf,
    /// Video id (of --dataset; not needed with --gt-json).
    #[arg(long, required_unless_present = "gt_json")]
    pub video: Option<String>,
    /// Take the frame from a `gt.json` of real test frames (e.g. ../shared/ycb/real/0050/gt.json) instead of
    /// --dataset/--video: its colour, depth (if listed), K and GT.
    #[arg(long, conflicts_with = "video")]
    pub gt_json: Option<PathBuf>,
    /// Frame number (1-based).
    #[arg(long)]
    pub frame: u32,
    /// Object name.
    #[arg(long)]
    pub object: String,
    /// Initial `[R|t]`, 12 numbers row-major (metres), comma- or space-separated. Default: the perturbed GT.
    #[arg(long)]
    pub init: Option<String>,
    /// Perturbation of the GT when --init is absent: translation (metres) and rotation (degrees), e.g. 0.01,3.
    #[arg(long, default_value = "0.01,3")]
    pub perturb: String,
    /// Seed of the perturbation direction and axis (with --trial: the draws of `pixtrack basin --seed`).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Trial index of the perturbation draw (`pixtrack basin`'s trial k with the same --seed).
    #[arg(long, default_value_t = 0)]
    pub trial: u64,
    /// rgb or rgbd.
    #[arg(long, default_value = "rgbd")]
    pub mode: String,
    /// nerf or mesh.
    #[arg(long, default_value = "nerf")]
    pub template: String,
    /// Object assets (NeRF template).
    #[arg(long, default_value = "work/objects")]
    pub assets: PathBuf,
    /// Also print the cost per level along the viewing ray through the GT, reference rendered at the GT:
    /// `max_mm:step_mm` (e.g. 60:5 scans −60 … +60 mm).
    #[arg(long)]
    pub ray_profile: Option<String>,
    /// --features and --align.
    #[command(flatten)]
    pub tuning: super::tuning::TuningArgs,
    /// YCB root. Default: $YCB_ROOT, else ../shared/ycb.
    #[arg(long)]
    pub ycb_root: Option<PathBuf>,
}

/// Refines and prints JSON.
pub fn run(args: Args) -> anyhow::Result<()> {
    let root = YcbRoot::discover(args.ycb_root.as_deref())?;
    let mode = match args.mode.as_str() {
        "rgb" => Mode::Rgb,
        "rgbd" => Mode::Rgbd,
        m => bail!("--mode {m}: rgb or rgbd"),
    };
    let template = match args.template.as_str() {
        "nerf" => Template::Nerf,
        "mesh" => Template::Mesh,
        t => bail!("--template {t}: nerf or mesh"),
    };
    let classes = root.classes()?;
    let class_id = classes
        .iter()
        .position(|c| c == &args.object)
        .context("unknown --object")? as u32
        + 1;
    let mut frame = match (&args.gt_json, &args.video) {
        (Some(p), _) => GtJson::read(p)?.frame(args.frame, Some(&classes))?,
        (None, Some(v)) => YcbVideoSequence::open(&args.dataset, v)?.frame(args.frame)?,
        (None, None) => bail!("--video or --gt-json is needed"),
    };
    if mode == Mode::Rgb {
        frame.depth = None;
    }
    let gt = frame
        .objects
        .iter()
        .find(|o| o.class_id == class_id)
        .map(|o| o.t_cam_obj)
        .with_context(|| format!("{} is not in video {} frame {}", args.object, frame.video, args.frame))?;
    let init = match &args.init {
        Some(s) => {
            let v: Vec<f64> = s
                .split([',', ' '])
                .filter(|x| !x.is_empty())
                .map(|x| {
                    x.parse::<f64>()
                        .with_context(|| format!("--init: {x:?} is not a number"))
                })
                .collect::<anyhow::Result<_>>()?;
            if v.len() != 12 {
                bail!("--init needs 12 numbers, got {}", v.len());
            }
            if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                bail!("--init: {x} is not a finite number");
            }
            let r = nalgebra::Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]);
            let ortho = (r.transpose() * r - nalgebra::Matrix3::identity()).amax();
            if ortho > 1e-3 || r.determinant() < 0.0 {
                bail!(
                    "--init: its rotation (numbers 1–3, 5–7, 9–11) is not orthonormal with det +1 (|RᵀR − I| = \
                     {ortho:.2e}, det {:.3})",
                    r.determinant()
                );
            }
            if v[11] <= 0.0 {
                bail!(
                    "--init: the object's origin is behind the camera (z = {} m, number 12)",
                    v[11]
                );
            }
            pose_from_rt(r, Vector3::new(v[3], v[7], v[11]))
        }
        None => {
            let (t, r) = args
                .perturb
                .split_once(',')
                .context("--perturb must be metres,degrees")?;
            let (t, r): (f64, f64) = (
                t.trim()
                    .parse()
                    .with_context(|| format!("--perturb: {t:?} is not a number of metres"))?,
                r.trim()
                    .parse()
                    .with_context(|| format!("--perturb: {r:?} is not a number of degrees"))?,
            );
            if !(t.is_finite() && t >= 0.0 && r.is_finite() && r >= 0.0) {
                bail!(
                    "--perturb {}: metres and degrees must be finite numbers ≥ 0",
                    args.perturb
                );
            }
            let p = Perturbation {
                translation_m: t,
                rotation_deg: r,
            };
            perturb(&gt, &p, args.seed, args.trial)
        }
    };
    let frames = root.model_frames()?;
    let mut cfg = PixTrackConfig {
        template,
        assets: args.assets.clone(),
        ..Default::default()
    };
    args.tuning.apply(&mut cfg)?;
    let opened = args.tuning.open_device(&mut cfg)?;
    let method = PixTrackMethod::new(root.models_dir(), frames, cfg).with_accelerator(opened.accel);
    let tracker = method.tracker(&args.object, mode)?;
    let (points, diameter) = method.model(&args.object)?;
    let query = tracker.query(&frame);
    let report = tracker.refine_from(&query, &init)?;
    let add = |p: &datasets::geometry::Pose| harness::metrics::add(p, &gt, &points) * 1000.0;
    let profile = match &args.ray_profile {
        Some(spec) => {
            let (m, st) = spec.split_once(':').context("--ray-profile must be max_mm:step_mm")?;
            let (m, st): (f64, f64) = (m.parse()?, st.parse()?);
            if !(st > 0.0 && m >= 0.0) {
                bail!("--ray-profile {spec}: need max ≥ 0 and step > 0");
            }
            let ray = gt.translation.vector.normalize();
            let n = (m / st).floor() as i64;
            let offsets: Vec<f64> = (-n..=n).map(|i| i as f64 * st).collect();
            let poses: Vec<_> = offsets
                .iter()
                .map(|o| {
                    let mut p = gt;
                    p.translation.vector += ray * (o / 1000.0);
                    p
                })
                .collect();
            let costs = tracker.cost_profile(&query, &gt, &poses)?;
            let rows: Vec<_> = offsets
                .iter()
                .zip(costs)
                .map(|(o, c)| serde_json::json!({"offset_mm": o, "levels": c}))
                .collect();
            Some(rows)
        }
        None => None,
    };
    let out = serde_json::json!({
        "video": frame.video, "frame": args.frame, "object": args.object, "mode": args.mode,
        "template": args.template, "diameter_mm": diameter * 1000.0,
        "init_T_cam_obj": pose_to_rows(&init), "final_T_cam_obj": pose_to_rows(&report.pose),
        "gt_T_cam_obj": pose_to_rows(&gt),
        "init_add_mm": add(&init), "final_add_mm": add(&report.pose),
        "final_rot_err_deg": harness::metrics::rotation_error_deg(&report.pose, &gt),
        "final_trans_err_mm": harness::metrics::translation_error_m(&report.pose, &gt) * 1000.0,
        "final_ray_errors": harness::metrics::ray_errors(&report.pose, &gt),
        "report": report,
        "ray_profile": profile,
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
