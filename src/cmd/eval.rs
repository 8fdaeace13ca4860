//! `pixtrack eval`: runs a tracking method over YCB-Video-format tracks and writes the per-frame CSV, the BOP
//! results CSV, the summary JSON and the resolved configuration into the run folder.

use anyhow::{bail, Context};
use datasets::poses::PoseIndex;
use datasets::root::YcbRoot;
use harness::protocol::{ProtocolConfig, Reloc};
use harness::run::{run_eval_report, shard, EvalConfig, Mode, Progress, TrackJob};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

use super::reuse::Reuse;

/// Arguments of `pixtrack eval`.
#[derive(clap::Args)]
pub struct Args {
    /// YCB-Video-format dataset root (the real YCB-Video, or a twin from `make twin`), holding data/NNNN/ and
    /// image_sets/classes.txt.
    #[arg(long, default_value = "work/twin")]
    pub dataset: PathBuf,
    /// Objects to track, comma-separated (e.g. 003_cracker_box,006_mustard_bottle).
    #[arg(long, value_delimiter = ',', required_unless_present = "print_method")]
    pub objects: Vec<String>,
    /// Videos, comma-separated; each object is tracked in those of them that contain it (poses/index.json).
    #[arg(long, value_delimiter = ',', required_unless_present = "print_method")]
    pub videos: Vec<String>,
    /// rgb (colour only) or rgbd (colour + depth).
    #[arg(long, value_enum, default_value = "rgbd")]
    pub mode: ModeArg,
    /// oracle: after a frame off by more than 10 cm or 10°, restart from the ground truth; none: never.
    #[arg(long, value_enum, default_value = "oracle")]
    pub reloc: RelocArg,
    /// Tracking method: `pixtrack` (feature-metric alignment against the object's mesh template; the NeRF
    /// template comes with the object assets), or `hold` (estimate = previous estimate, the floor any tracker
    /// must beat). Baselines: `keyframes` (pixtrack with the nearest static training view as the reference, i.e.
    /// `--ablation static-keyframe`), `icp` (RGB-D: Open3D point-to-plane ICP of the model points against the
    /// depth in the previous pose's mask), `pnp` (RGB: OpenCV SIFT against the nearest training views +
    /// PnP-RANSAC); icp and pnp run in a Python worker from --python.
    #[arg(long, default_value = "hold")]
    pub method: String,
    /// Reference template of the pixtrack method: the object's NeRF asset (the paper's method) or its textured mesh.
    #[arg(long, value_enum, default_value = "nerf")]
    pub template: TemplateArg,
    /// Folder of the object assets (`<assets>/<object>/manifest.json`, from `make nerf`).
    #[arg(long, default_value = "work/objects")]
    pub assets: PathBuf,
    /// Ablations of the pixtrack method (repeatable): depth-jacobian-off, no-occlusion, no-cache, rgb-features,
    /// no-robust, mesh-template, static-keyframe, no-motion-prior, no-shading (RGB). The method is recorded as `pixtrack+<ablation>…`.
    #[arg(long, value_delimiter = ',')]
    pub ablation: Vec<String>,
    /// Features of the pixtrack method: gradient (the default descriptor), rgb (raw colour; the same as
    /// `--ablation rgb-features`) or learned (the U-Net of features/, `make features`; needs ONNX Runtime:
    /// $ORT_DYLIB_PATH or the onnxruntime wheel of .venv). Recorded in method.json (`features`).
    #[arg(long, value_enum, default_value = "gradient")]
    pub features: FeaturesArg,
    /// Feature pyramid strides of the pixtrack method, coarse to fine, comma-separated (e.g. 8,4,2,1). Default:
    /// the method's pyramid for --mode (PixTrackConfig `strides`, `strides_rgbd`); recorded in method.json.
    #[arg(long)]
    pub strides: Option<String>,
    /// Overrides of the pixtrack method's configuration as (partial) JSON, merged field by field into it after
    /// --template, --strides and the ablations, e.g. `{"velocity_factor": 0.5, "align": {"passes": 3}}`
    /// (fields of harness::pixtrack::PixTrackConfig; recorded in method.json).
    #[arg(long)]
    pub method_json: Option<String>,
    /// Print the pixtrack method's configuration that the other flags give (as method.json records it) and exit,
    /// tracking nothing: `pixtrack eval --print-method` is the default configuration
    /// (`docs/configuration.md` lists its fields).
    #[arg(long)]
    pub print_method: bool,
    /// Python interpreter of the icp / pnp worker (the project's venv, made by `make setup`).
    #[arg(long, default_value = ".venv/bin/python")]
    pub python: PathBuf,
    /// Folder holding the `pixtrack_baselines` Python package (the icp / pnp worker).
    #[arg(long, default_value = "harness/py")]
    pub baselines_py: PathBuf,
    /// JSON file of icp / pnp settings: fields of IcpConfig / PnpConfig in harness/py/pixtrack_baselines
    /// (unknown fields are refused).
    #[arg(long)]
    pub baseline_config: Option<PathBuf>,
    /// Runs of other objects (run folders of earlier `pixtrack eval` runs, comma-separated) whose *estimates* may
    /// hide the tracked objects: at each frame they are rasterised (the YCB meshes) and the occlusion mask gives
    /// the points behind them no weight, in RGB as in RGB-D (pixtrack only). They must have been run with the same
    /// --reloc and --mode; a tracked object's own rows there are ignored. Recorded in method.json
    /// (`occluder_runs`); the rows' method is `pixtrack+occluders`.
    #[arg(long, value_delimiter = ',')]
    pub occluders: Vec<PathBuf>,
    /// Frame range `first:last` (inclusive, 1-based); default: every frame of the video.
    #[arg(long)]
    pub frames: Option<String>,
    /// Run folder: frames.csv, summary.json, config.json, method.json, code.json (the build that tracked it) and
    /// the BOP CSV go there. A run locks it (run.lock): a second process using the same folder is refused, naming
    /// the holder's pid.
    #[arg(long, default_value = "work/runs/latest")]
    pub out: PathBuf,
    /// Continue a killed run in --out to identical numbers: tracks it finished are kept, and the track it was
    /// tracking when it stopped is tracked again from its first frame (its rows dropped, a torn last row
    /// included), so its poses equal an uninterrupted run's. Refused when the folder's config.json or method.json
    /// differs from this invocation's (naming the first field that differs).
    #[arg(long)]
    pub resume: bool,
    /// Reuse what --out holds when its config.json and method.json match this invocation's: a finished run is
    /// kept (nothing tracked), a partial one continued (as --resume); one made with another configuration (a
    /// changed default included) is tracked again from the start, naming the first field that differs. A code
    /// change that leaves every configuration field as it was does not start it again: the message then names
    /// the build in the folder's code.json and this one; remove the folder when the change alters results.
    #[arg(long, conflicts_with = "resume")]
    pub reuse: bool,
    /// With --reuse: also require that the folder was tracked by this very code (its code.json names this
    /// binary's commit and neither build had uncommitted changes); otherwise track it again from the start.
    #[arg(long, requires = "reuse")]
    pub reuse_code: bool,
    /// Run only shard i of N (`i/N`, 0-based) of the sorted track list, for cluster job arrays.
    #[arg(long)]
    pub shard: Option<String>,
    /// YCB root (models, poses/index.json). Default: $YCB_ROOT, else ../shared/ycb.
    #[arg(long)]
    pub ycb_root: Option<PathBuf>,
    /// Also write one animated overlay per track into <out>/overlays/ (`<video>_<object>_<mode>.gif`, and `.mp4`
    /// where ffmpeg is on the PATH): the frames with the model's contour at the GT and at the estimate, and their
    /// ADD, rotation error and PRJ (as `pixtrack overlay --tracks`).
    #[arg(long)]
    pub overlay: bool,
    /// `--device` (the pixtrack method).
    #[command(flatten)]
    pub device: super::device::DeviceArgs,
}

/// `--mode`.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ModeArg {
    /// Colour only.
    Rgb,
    /// Colour and depth.
    Rgbd,
}

/// `--features`.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum FeaturesArg {
    /// The gradient descriptor.
    Gradient,
    /// Raw colour.
    Rgb,
    /// The learned U-Net.
    Learned,
}

/// `--template`.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum TemplateArg {
    /// The object's baked NeRF.
    Nerf,
    /// The textured YCB mesh.
    Mesh,
}

/// `--reloc`.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum RelocArg {
    /// Restart from the ground truth after a failure.
    Oracle,
    /// Never restart.
    None,
}

struct Bars {
    bar: ProgressBar,
}

impl Progress for Bars {
    fn start_track(&self, job: &TrackJob, frames: u64) {
        self.bar.reset();
        self.bar.set_length(frames);
        self.bar.set_message(format!("{} {}", job.video, job.object));
    }
    fn frame_done(&self, _failed: bool) {
        self.bar.inc(1);
    }
    fn end_track(&self) {
        self.bar.println(format!("done: {}", self.bar.message()));
    }
}

fn parse_range(s: &str) -> anyhow::Result<(u32, u32)> {
    let (a, b) = s.split_once(':').context("--frames must be first:last")?;
    let (a, b): (u32, u32) = (
        a.parse().context("--frames first")?,
        b.parse().context("--frames last")?,
    );
    if a == 0 || b < a {
        bail!("--frames {s}: need 1 ≤ first ≤ last");
    }
    Ok((a, b))
}

/// The method `--method` names, with its configuration resolved from the arguments.
enum Planned {
    /// `hold`.
    Hold,
    /// `pixtrack` or `keyframes`, and the device `--device` opened.
    Pixtrack(Box<harness::pixtrack::PixTrackConfig>, super::device::Opened),
    /// `icp` or `pnp`.
    Baseline(harness::baselines::BaselineConfig),
}

impl Planned {
    fn of(args: &Args) -> anyhow::Result<Self> {
        Ok(match args.method.as_str() {
            "hold" => Planned::Hold,
            "pixtrack" | "keyframes" => {
                let mut cfg = pixtrack_config(args)?;
                let opened = args.device.open()?;
                opened.record(&mut cfg);
                Planned::Pixtrack(Box::new(cfg), opened)
            }
            "icp" | "pnp" => Planned::Baseline(baseline_config(args)?),
            other => bail!("unknown --method {other} (available: hold, pixtrack, keyframes, icp, pnp)"),
        })
    }
}

/// The pixtrack method's configuration from the arguments (`keyframes` = the static-keyframe ablation).
fn pixtrack_config(args: &Args) -> anyhow::Result<harness::pixtrack::PixTrackConfig> {
    let mut method_cfg = harness::pixtrack::PixTrackConfig {
        template: match args.template {
            TemplateArg::Nerf => harness::pixtrack::Template::Nerf,
            TemplateArg::Mesh => harness::pixtrack::Template::Mesh,
        },
        assets: args.assets.clone(),
        features: match args.features {
            FeaturesArg::Gradient => harness::pixtrack::Features::Gradient,
            FeaturesArg::Rgb => harness::pixtrack::Features::Rgb,
            FeaturesArg::Learned => harness::pixtrack::Features::Learned,
        },
        ..Default::default()
    };
    if let Some(s) = &args.strides {
        method_cfg.set_strides(super::tuning::parse_strides(s)?);
    }
    if args.method == "keyframes" {
        harness::pixtrack::Ablation::StaticKeyframe.apply(&mut method_cfg);
    }
    for a in &args.ablation {
        harness::pixtrack::Ablation::parse(a)
            .with_context(|| format!("unknown --ablation {a}"))?
            .apply(&mut method_cfg);
    }
    if !args.occluders.is_empty() {
        method_cfg.occluder_runs = args.occluders.clone();
    }
    if let Some(j) = &args.method_json {
        method_cfg = super::tuning::merged_config(&method_cfg, j).with_context(|| format!("--method-json {j}"))?;
    }
    Ok(method_cfg)
}

/// Occluder runs must exist and have been scored under this run's protocol: with oracle relocalisation an
/// occluder's estimates restart from its GT after a failure, without it they never do.
fn check_occluders(runs: &[PathBuf], protocol: &ProtocolConfig) -> anyhow::Result<()> {
    for r in runs {
        let dir = harness::provenance::run_dir_of(r);
        let Some(p) = harness::run_protocol::read_protocol(&dir)? else {
            bail!(
                "--occluders {}: no config.json or protocol.json there (not a `pixtrack eval` run folder)",
                r.display()
            );
        };
        if p.reloc != protocol.reloc {
            bail!(
                "--occluders {}: run with another protocol ({}); this run: {}",
                r.display(),
                harness::run_protocol::describe(&p),
                harness::run_protocol::describe(protocol)
            );
        }
    }
    Ok(())
}

/// The icp / pnp baseline's configuration from the arguments.
fn baseline_config(args: &Args) -> anyhow::Result<harness::baselines::BaselineConfig> {
    let mut bcfg = harness::baselines::BaselineConfig::new(
        harness::baselines::Baseline::parse(&args.method).context("icp or pnp")?,
    );
    bcfg.worker.python = args.python.clone();
    bcfg.worker.py_path = args.baselines_py.clone();
    bcfg.assets = args.assets.clone();
    if let Some(p) = &args.baseline_config {
        harness::records::require_regular(p)?;
        let text = std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?;
        bcfg.options = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", p.display()))?;
    }
    Ok(bcfg)
}

/// Runs the evaluation.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.print_method {
        println!("{}", serde_json::to_string_pretty(&pixtrack_config(&args)?)?);
        return Ok(());
    }
    for (flag, list) in [("--objects", &args.objects), ("--videos", &args.videos)] {
        if let Some(d) = list
            .iter()
            .enumerate()
            .find_map(|(i, x)| list[..i].contains(x).then_some(x))
        {
            bail!("{flag} lists {d} twice (its rows would be written twice)");
        }
    }
    if args.out.exists() && !args.out.is_dir() {
        bail!("--out {}: is a file, not a run folder", args.out.display());
    }
    let root = YcbRoot::discover(args.ycb_root.as_deref())?;
    let index = PoseIndex::load(&root.poses_dir())?;
    let mut jobs = Vec::new();
    for v in &args.videos {
        let in_video = index.objects_in(v)?;
        for o in &args.objects {
            if in_video.contains(o) {
                jobs.push(TrackJob {
                    video: v.clone(),
                    object: o.clone(),
                });
            }
        }
    }
    if jobs.is_empty() {
        bail!(
            "no track: none of the objects {:?} is in the videos {:?}",
            args.objects,
            args.videos
        );
    }
    if let Some(s) = &args.shard {
        let (i, n) = s.split_once('/').context("--shard must be i/N")?;
        jobs = shard(&jobs, i.parse().context("--shard i")?, n.parse().context("--shard N")?)?;
    }
    let mode = match args.mode {
        ModeArg::Rgb => Mode::Rgb,
        ModeArg::Rgbd => Mode::Rgbd,
    };
    let reloc = match args.reloc {
        RelocArg::Oracle => Reloc::Oracle,
        RelocArg::None => Reloc::None,
    };
    let mut cfg = EvalConfig {
        dataset: args.dataset.clone(),
        jobs,
        mode,
        protocol: ProtocolConfig {
            reloc,
            ..Default::default()
        },
        frames: args.frames.as_deref().map(parse_range).transpose()?,
        out_csv: args.out.join("frames.csv"),
        method: std::iter::once(args.method.clone())
            .chain(args.ablation.iter().cloned())
            .collect::<Vec<_>>()
            .join("+"),
        resume: args.resume,
    };
    // models/model_frames.json: needed by the pixtrack method, used for the BOP CSV and diameters by the others;
    // a file that is there but unreadable is an error naming it, whatever the method
    let frames_path = root.models_dir().join("model_frames.json");
    let frames = if frames_path.exists() {
        Some(root.model_frames()?)
    } else {
        None
    };
    if args.method != "pixtrack" && args.method != "keyframes" && args.device.device != super::device::DeviceArg::Cpu {
        bail!(
            "--device is a setting of the pixtrack method, not of --method {}",
            args.method
        );
    }
    let planned = Planned::of(&args)?;
    if let Planned::Pixtrack(p, _) = &planned {
        // a configuration that cannot track is refused before any frame
        p.validate()
            .context("the pixtrack method's configuration (--method-json, --strides)")?;
        check_occluders(&p.occluder_runs, &cfg.protocol)?;
        // Rows tracked with other features say which, as the rgb-features ablation's do.
        let suffix = match p.features {
            harness::pixtrack::Features::Gradient => None,
            harness::pixtrack::Features::Rgb => Some("+rgb-features"),
            harness::pixtrack::Features::Learned => Some("+learned-features"),
        };
        if let Some(sfx) = suffix.filter(|s| !cfg.method.contains(s)) {
            cfg.method.push_str(sfx);
        }
        // Rows tracked with other objects' estimates say so, like an ablation's.
        if !p.occluder_runs.is_empty() {
            cfg.method.push_str("+occluders");
        }
    } else if !args.occluders.is_empty() {
        bail!(
            "--occluders is a setting of the pixtrack method, not of --method {}",
            args.method
        );
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("{}", args.out.display()))?;
    // one process per run folder, from here to the end of the run
    let _lock = harness::run_lock::RunLock::acquire(&args.out, "pixtrack eval")?;
    let (method, key) = match &planned {
        Planned::Pixtrack(p, _) => (Some(serde_json::to_value(p)?), None),
        Planned::Baseline(b) => (Some(serde_json::to_value(b)?), Some("baseline")),
        Planned::Hold => (None, None),
    };
    if args.resume {
        if let Reuse::Fresh(Some(why)) =
            super::reuse::decide(&args.out, &serde_json::to_value(&cfg)?, method.as_ref(), key)
        {
            bail!(
                "{}: --resume refused: the folder was made with another configuration ({why}); resume it with its \
                 own arguments, use --reuse to track it again with these, or choose another --out",
                args.out.display()
            );
        }
    }
    if args.reuse {
        let mut decision = super::reuse::decide(&args.out, &serde_json::to_value(&cfg)?, method.as_ref(), key);
        if args.reuse_code && matches!(decision, Reuse::Keep | Reuse::Continue) {
            if let Some(why) = super::reuse::other_code(&args.out)? {
                decision = Reuse::Fresh(Some(why));
            }
        }
        match decision {
            Reuse::Keep => {
                eprintln!(
                    "{}: finished with this configuration, kept (--reuse){}",
                    args.out.display(),
                    super::reuse::code_note(&args.out)?
                );
                return Ok(());
            }
            Reuse::Continue => {
                eprintln!(
                    "{}: partial run with this configuration, continued (--reuse){}",
                    args.out.display(),
                    super::reuse::code_note(&args.out)?
                );
                cfg.resume = true;
            }
            Reuse::Fresh(Some(why)) => {
                eprintln!(
                    "{}: made with another configuration ({why}); tracking it again (--reuse)",
                    args.out.display()
                );
                std::fs::remove_file(&cfg.out_csv).with_context(|| format!("{}", cfg.out_csv.display()))?;
            }
            Reuse::Fresh(None) => {}
        }
    }
    harness::run::refuse_existing(&cfg)?;
    // summary.json marks a finished run: gone until this one finishes.
    let summary = args.out.join("summary.json");
    if summary.is_file() {
        std::fs::remove_file(&summary).with_context(|| format!("{}", summary.display()))?;
    }
    std::fs::write(args.out.join("config.json"), serde_json::to_string_pretty(&cfg)?)?;
    let videos: Vec<&str> = cfg.jobs.iter().map(|j| j.video.as_str()).collect();
    harness::run_data::write_data(&args.out, &harness::run_data::of_dataset(&cfg.dataset, &videos)?)?;
    // A resumed run keeps the builds that tracked its earlier frames (an unrecorded one if it has frames but no record).
    let has_frames = std::fs::metadata(&cfg.out_csv).map(|m| m.len() > 0).unwrap_or(false);
    harness::provenance::record_run(
        &args.out,
        &harness::provenance::Code::this_build(),
        !(cfg.resume && has_frames),
    )?;
    let bar = ProgressBar::new(0).with_style(
        ProgressStyle::with_template("{msg:32} [{bar:40}] {pos}/{len} frames {per_sec} eta {eta}")?
            .progress_chars("=> "),
    );
    let progress = Bars { bar };
    let report = match planned {
        Planned::Hold => run_eval_report(
            &cfg,
            &harness::hold::HoldMethod {
                models_dir: root.models_dir(),
                frames: frames.clone(),
            },
            &progress,
        )?,
        Planned::Pixtrack(method_cfg, opened) => {
            let frames = frames
                .clone()
                .context("the pixtrack method needs models/model_frames.json in the YCB root")?;
            std::fs::write(args.out.join("method.json"), serde_json::to_string_pretty(&method_cfg)?)?;
            let method = harness::pixtrack::PixTrackMethod::new(root.models_dir(), frames, *method_cfg)
                .with_accelerator(opened.accel);
            run_eval_report(&cfg, &method, &progress)?
        }
        Planned::Baseline(bcfg) => {
            // written again after the run with the worker's resolved settings
            let planned = serde_json::json!({"baseline": bcfg});
            std::fs::write(args.out.join("method.json"), serde_json::to_string_pretty(&planned)?)?;
            let method = harness::baselines::BaselineMethod::new(root.models_dir(), frames.clone(), bcfg.clone());
            let n = run_eval_report(&cfg, &method, &progress)?;
            let resolved: serde_json::Map<String, serde_json::Value> = method.resolved_configs().into_iter().collect();
            let out = serde_json::json!({"baseline": bcfg, "worker_settings": resolved});
            std::fs::write(args.out.join("method.json"), serde_json::to_string_pretty(&out)?)?;
            n
        }
    };
    progress.bar.finish_and_clear();
    // RGB-D frames without depth, per track, as the run recorded them (those of earlier calls of a resumed run too)
    let depth = harness::depth_gaps::read(&args.out)?;
    let records = harness::records::read_records(&cfg.out_csv)?;
    let summaries = super::merge::write_run_outputs(&args.out, &records, frames.as_ref(), &depth)?;
    eprintln!(
        "{} frames scored; {} rows in {}",
        report.scored,
        records.len(),
        cfg.out_csv.display()
    );
    for l in super::merge::warnings(&records, &depth, &args.out) {
        eprintln!("{l}");
    }
    print!("{}", harness::table::detail_table_md(&summaries));
    if args.overlay {
        let dir = args.out.join("overlays");
        let video = harness::track_video::VideoConfig::default();
        let (sel, formats) = (
            super::overlay::Selection::default(),
            super::overlay::Formats::gif_and_mp4(),
        );
        super::overlay::write_tracks(&cfg.dataset, &root, &records, &sel, &dir, &video, formats)?;
    }
    Ok(())
}
