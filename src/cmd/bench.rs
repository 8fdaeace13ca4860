//! `pixtrack bench-track`: frames per second of the NeRF-template tracker per object on fixed twin clips, RGB and
//! RGB-D, reference cache on and off, with the per-stage split ([`harness::bench`]); optionally writes the
//! Markdown report.

use anyhow::{bail, Context};
use datasets::root::YcbRoot;
use harness::run::{Mode, TrackJob};
use std::path::PathBuf;

/// Arguments of `pixtrack bench-track`.
#[derive(clap::Args)]
pub struct Args {
    /// YCB-Video-format dataset (the twin from `make twin`).
    #[arg(long, default_value = "work/twin")]
    pub dataset: PathBuf,
    /// Folder of the object assets (`<assets>/<object>/manifest.json`).
    #[arg(long, default_value = "work/objects")]
    pub assets: PathBuf,
    /// Clips as `object:video`, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "003_cracker_box:0050,004_sugar_box:0049,006_mustard_bottle:0050,021_bleach_cleanser:0051,035_power_drill:0050"
    )]
    pub tracks: Vec<String>,
    /// Frame range `first:last` of every clip (inclusive).
    #[arg(long, default_value = "1:100")]
    pub frames: String,
    /// Modes, comma-separated: rgb, rgbd.
    #[arg(long, value_delimiter = ',', default_value = "rgb,rgbd")]
    pub modes: Vec<String>,
    /// Cache settings to run, comma-separated: on, off.
    #[arg(long, value_delimiter = ',', default_value = "on,off")]
    pub cache: Vec<String>,
    /// Interleaved repetitions of every setting (fps = median over them).
    #[arg(long, default_value_t = 1)]
    pub repeats: usize,
    /// `--features`, `--strides` and `--align` (as for `pixtrack refine`).
    #[command(flatten)]
    pub tuning: super::tuning::TuningArgs,
    /// Overrides of the cache configuration (when on) as (partial) JSON, e.g. `{"max_translation": 0.004}`; RGB-D
    /// runs use `depth_max_translation` / `depth_max_rotation` instead of `max_translation` / `max_rotation`.
    #[arg(long)]
    pub cache_config: Option<String>,
    /// Write the Markdown report here (e.g. results/bench_track.md).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Text put under the report's title (command, commit, date, machine).
    #[arg(long, default_value = "")]
    pub note: String,
    /// Also write the rows as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// YCB root (models, model_frames.json). Default: $YCB_ROOT, else ../shared/ycb.
    #[arg(long)]
    pub ycb_root: Option<PathBuf>,
}

/// Runs the benchmark.
pub fn run(args: Args) -> anyhow::Result<()> {
    let root = YcbRoot::discover(args.ycb_root.as_deref())?;
    let frames = root
        .model_frames()
        .context("bench-track needs models/model_frames.json in the YCB root")?;
    let tracks = args
        .tracks
        .iter()
        .map(|t| {
            let (o, v) = t
                .split_once(':')
                .with_context(|| format!("--tracks {t}: object:video"))?;
            Ok(TrackJob {
                video: v.into(),
                object: o.into(),
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let (a, b) = args.frames.split_once(':').context("--frames first:last")?;
    let range = (
        a.parse().context("--frames first")?,
        b.parse().context("--frames last")?,
    );
    let modes = args
        .modes
        .iter()
        .map(|m| match m.as_str() {
            "rgb" => Ok(Mode::Rgb),
            "rgbd" => Ok(Mode::Rgbd),
            _ => bail!("--modes {m}: rgb or rgbd"),
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut base = harness::pixtrack::PixTrackConfig {
        assets: args.assets.clone(),
        ..Default::default()
    };
    args.tuning.apply(&mut base)?;
    let opened = args.tuning.open_device(&mut base)?;
    let note = format!(
        "{}{}Reference render and feature pyramids on: {}.",
        args.note,
        if args.note.is_empty() { "" } else { " " },
        opened.adapter().unwrap_or_else(|| "the CPU".into())
    );
    if let Some(j) = &args.cache_config {
        base.cache = Some(serde_json::from_str(j).with_context(|| format!("--cache-config {j}"))?);
    }
    let mut settings = Vec::new();
    for c in &args.cache {
        let mut cfg = base.clone();
        match c.as_str() {
            "on" => settings.push((true, cfg)),
            "off" => {
                cfg.cache = None;
                settings.push((false, cfg));
            }
            _ => bail!("--cache {c}: on or off"),
        }
    }
    let method = harness::pixtrack::PixTrackMethod::new(root.models_dir(), frames, base).with_accelerator(opened.accel);
    let cfg = harness::bench::BenchConfig {
        dataset: args.dataset.clone(),
        tracks,
        frames: range,
        modes,
        repeats: args.repeats,
    };
    let rows = harness::bench::bench_track(&cfg, &method, &settings, &mut |r| {
        println!("{}", harness::bench::row_line(r))
    })?;
    let md = harness::bench::report_md(&rows, &note);
    if let Some(p) = &args.report {
        std::fs::write(p, &md).with_context(|| format!("{}", p.display()))?;
        eprintln!("wrote {}", p.display());
    }
    if let Some(p) = &args.json {
        std::fs::write(p, serde_json::to_string_pretty(&rows)?).with_context(|| format!("{}", p.display()))?;
    }
    print!("{md}");
    Ok(())
}
