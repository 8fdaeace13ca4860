//! `pixtrack basin`: the basin of convergence of single-frame refinement, written to `results/basin.md`.
//!
//! Real frames (a `gt.json`, default `$YCB_ROOT/real/0050/gt.json`): each object × frame × mode (RGB, and RGB-D
//! where the frame has depth) × template × perturbation size, seeded random starts around the GT, one refinement
//! each; the rate of ADD < 5 % of the diameter and the median ADD. Rendered frames (digital twins): 1 cm / 3°
//! starts, the rate within 2 mm / 0.2° (RGB) and 1 mm / 0.1° (RGB-D). Every trial also goes to a CSV.

use anyhow::{bail, Context};
use datasets::gt_json::GtJson;
use datasets::root::YcbRoot;
use datasets::sequence::{Sequence, YcbVideoSequence};
use harness::basin::{run_frame_cases, CaseResult, FrameCases, Perturbation};
use harness::basin_report::{real_table, twin_table, write_trials_csv, Targets};
use harness::pixtrack::{PixTrackConfig, PixTrackMethod, Template};
use harness::run::Mode;
use indicatif::{ProgressBar, ProgressStyle};
use std::fmt::Write as _;
use std::path::PathBuf;

/// Arguments of `pixtrack basin`.
#[derive(clap::Args)]
pub struct Args {
    /// The real frames with their ground truth. Default: `<YCB root>/real/0050/gt.json`.
    #[arg(long)]
    pub gt_json: Option<PathBuf>,
    /// Real frame numbers to study (RGB-D too where the frame has depth).
    #[arg(long, value_delimiter = ',', default_value = "629,1130,1874")]
    pub real_frames: Vec<u32>,
    /// Objects of the real frames.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "003_cracker_box,006_mustard_bottle,035_power_drill"
    )]
    pub objects: Vec<String>,
    /// Perturbation sizes of the real frames, `metres:degrees`.
    #[arg(long, value_delimiter = ',', default_value = "0.01:3,0.02:5,0.05:10")]
    pub perturbations: Vec<String>,
    /// Templates of the real frames: nerf (the paper's method, assets in --assets) and/or mesh (textured YCB mesh).
    #[arg(long, value_delimiter = ',', default_value = "nerf,mesh")]
    pub templates: Vec<String>,
    /// Trials per real-frame case (0 skips the real frames).
    #[arg(long, default_value_t = 100)]
    pub trials: u64,
    /// Digital-twin dataset root (YCB-Video format) of the rendered-frame check.
    #[arg(long, default_value = "work/twin")]
    pub twin: PathBuf,
    /// Rendered-frame check: `object:video` pairs, one frame each (1 cm / 3°, RGB and RGB-D).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "003_cracker_box:0050,004_sugar_box:0049,006_mustard_bottle:0050,021_bleach_cleanser:0051,035_power_drill:0050"
    )]
    pub twin_tracks: Vec<String>,
    /// Templates of the rendered-frame check (nerf = the method; mesh separates the NeRF asset's own error).
    #[arg(long, value_delimiter = ',', default_value = "nerf,mesh")]
    pub twin_templates: Vec<String>,
    /// Frames of each twin video for the rendered-frame check, comma-separated; the table has a row per frame and
    /// one pooling all of them (the row the target is read from).
    #[arg(
        long,
        alias = "twin-frame",
        value_delimiter = ',',
        default_value = "100,200,300,400,500"
    )]
    pub twin_frames: Vec<u32>,
    /// Trials per rendered frame and case (0 skips the section); the default 20 × 5 frames is the issue's 100 trials
    /// per object.
    #[arg(long, default_value_t = 20)]
    pub twin_trials: u64,
    /// More twin roots of the same videos and frames, `name=root`, comma-separated (e.g. re-rendered without
    /// shading or sensor noise, `make basin-variants`): their trials run like `--twin`'s, and a table compares the
    /// rendered-frame check across `--twin` and them.
    #[arg(long, value_delimiter = ',')]
    pub twin_variants: Vec<String>,
    /// Object assets (NeRF template).
    #[arg(long, default_value = "work/objects")]
    pub assets: PathBuf,
    /// Seed of the perturbations (trial k draws the same direction in every case).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The Markdown report.
    #[arg(long, default_value = "results/basin.md")]
    pub out: PathBuf,
    /// Every trial as CSV.
    #[arg(long, default_value = "work/runs/basin/trials.csv")]
    pub trials_csv: PathBuf,
    /// --features and --align.
    #[command(flatten)]
    pub tuning: super::tuning::TuningArgs,
    /// YCB root. Default: $YCB_ROOT, else ../shared/ycb.
    #[arg(long)]
    pub ycb_root: Option<PathBuf>,
}

fn template(s: &str) -> anyhow::Result<Template> {
    match s {
        "nerf" => Ok(Template::Nerf),
        "mesh" => Ok(Template::Mesh),
        t => bail!("--templates {t}: nerf or mesh"),
    }
}

/// Runs the study and writes the report.
pub fn run(args: Args) -> anyhow::Result<()> {
    let root = YcbRoot::discover(args.ycb_root.as_deref())?;
    let classes = root.classes()?;
    let model_frames = root.model_frames()?;
    let perturbations = args
        .perturbations
        .iter()
        .map(|s| Perturbation::parse(s).with_context(|| format!("--perturbations {s}: expected metres:degrees")))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let templates = args
        .templates
        .iter()
        .map(|s| template(s))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let gt_path = args
        .gt_json
        .clone()
        .unwrap_or_else(|| root.path.join("real/0050/gt.json"));
    let gt = GtJson::read(&gt_path)?;
    let mut real = Vec::new();
    // `--trials 0` skips the real frames.
    let real_frames: &[u32] = if args.trials > 0 { &args.real_frames } else { &[] };
    for &n in real_frames {
        let frame = gt.frame(n, Some(&classes))?;
        let modes = if frame.depth.is_some() {
            vec![Mode::Rgb, Mode::Rgbd]
        } else {
            vec![Mode::Rgb]
        };
        real.push(FrameCases {
            source: "real".into(),
            frame,
            objects: args.objects.clone(),
            modes,
        });
    }
    let mut twin_roots = vec![("twin".to_string(), args.twin.clone())];
    for v in &args.twin_variants {
        let (name, path) = v
            .split_once('=')
            .filter(|(n, p)| !n.is_empty() && !p.is_empty() && *n != "twin")
            .with_context(|| format!("--twin-variants {v}: expected name=root (name not `twin`)"))?;
        twin_roots.push((name.to_string(), PathBuf::from(path)));
    }
    let mut twin = Vec::new();
    if args.twin_trials > 0 {
        for (source, twin_root) in &twin_roots {
            for tr in &args.twin_tracks {
                let (object, video) = tr
                    .split_once(':')
                    .with_context(|| format!("--twin-tracks {tr}: expected object:video"))?;
                let seq = YcbVideoSequence::open(twin_root, video).with_context(|| {
                    format!(
                        "twin video {video} in {} (render it with `make twin`)",
                        twin_root.display()
                    )
                })?;
                for &f in &args.twin_frames {
                    twin.push(FrameCases {
                        source: source.clone(),
                        frame: seq.frame(f)?,
                        objects: vec![object.to_string()],
                        modes: vec![Mode::Rgb, Mode::Rgbd],
                    });
                }
            }
        }
    }
    let count = |cs: &[FrameCases], per: u64| -> u64 {
        cs.iter().map(|c| (c.objects.len() * c.modes.len()) as u64 * per).sum()
    };
    let twin_templates = args
        .twin_templates
        .iter()
        .map(|s| template(s))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let total = count(&real, args.trials * (perturbations.len() * templates.len()) as u64)
        + count(&twin, args.twin_trials * twin_templates.len() as u64);
    let bar = ProgressBar::new(total).with_style(
        ProgressStyle::with_template("{msg:40} [{bar:40}] {pos}/{len} trials {per_sec} eta {eta}")?
            .progress_chars("=> "),
    );
    let done = || bar.inc(1);
    let mut base = PixTrackConfig {
        assets: args.assets.clone(),
        cache: None,
        ..Default::default()
    };
    args.tuning.apply(&mut base)?;
    let opened = args.tuning.open_device(&mut base)?;
    let method = |t: Template| {
        PixTrackMethod::new(
            root.models_dir(),
            model_frames.clone(),
            PixTrackConfig {
                template: t,
                ..base.clone()
            },
        )
        .with_accelerator(opened.accel.clone())
    };
    let started = std::time::Instant::now();
    let mut real_results: Vec<CaseResult> = Vec::new();
    for &t in &templates {
        let m = method(t);
        for fc in &real {
            bar.set_message(format!("real {:06} {:?}", fc.frame.frame, t));
            real_results.extend(run_frame_cases(&m, fc, &perturbations, args.trials, args.seed, &done)?);
        }
    }
    let mut twin_results = Vec::new();
    let twin_p = [Perturbation {
        translation_m: 0.01,
        rotation_deg: 3.0,
    }];
    for &t in &twin_templates {
        let m = method(t);
        for fc in &twin {
            bar.set_message(format!(
                "{} {} {:06} {:?}",
                fc.source, fc.frame.video, fc.frame.frame, t
            ));
            twin_results.extend(run_frame_cases(&m, fc, &twin_p, args.twin_trials, args.seed, &done)?);
        }
    }
    twin_results
        .sort_by(|a, b| (&a.object, &a.mode, &a.template, a.frame).cmp(&(&b.object, &b.mode, &b.template, b.frame)));
    // `--twin`'s own trials make the target tables; the variants only the comparison (stable sort kept the order).
    let (twin_results, variant_results): (Vec<CaseResult>, Vec<CaseResult>) =
        twin_results.into_iter().partition(|c| c.source == "twin");
    bar.finish_and_clear();
    let minutes = started.elapsed().as_secs_f64() / 60.0;
    // Order the real table by object, frame, mode, template, perturbation for reading.
    real_results.sort_by(|a, b| {
        (&a.object, a.frame, &a.mode, &a.template)
            .cmp(&(&b.object, b.frame, &b.mode, &b.template))
            .then(a.perturbation.translation_m.total_cmp(&b.perturbation.translation_m))
    });
    let all: Vec<CaseResult> = real_results
        .iter()
        .chain(&twin_results)
        .chain(&variant_results)
        .cloned()
        .collect();
    write_trials_csv(&args.trials_csv, &all)?;
    let targets = Targets::default();
    let command: Vec<String> = std::env::args().collect();
    let mut md = String::new();
    writeln!(
        md,
        "# Basin of convergence: single-frame refinement from perturbed ground truth\n"
    )?;
    writeln!(
        md,
        "Command: `{}` ({} trials per real case, {} per rendered frame and case on {} frames, seed {}; {minutes:.1} \
         min on this machine; code {}). Every trial: `{}`.\n",
        command.join(" "),
        args.trials,
        args.twin_trials,
        args.twin_frames.len(),
        args.seed,
        harness::provenance::Code::this_build().short(),
        args.trials_csv.display()
    )?;
    writeln!(
        md,
        "A start moves the GT translation by the given norm in a random direction and rotates the GT by the given \
         angle about a random axis through the object origin; trial k has the same direction in every row. One \
         `refine` per trial with the default `AlignConfig` and the reference cache off. \"hit cap\": trials in \
         which some LM level stopped on its iteration cap.\n"
    )?;
    if !real_results.is_empty() {
        writeln!(
            md,
            "## Real frames ({}, `{}`)\n\nTarget: ADD < 5 % of the diameter in ≥ 80 % of trials at 2 cm / 5° \
             (✓/✗), in RGB and (000629) RGB-D, for every object. Templates: `nerf` = the object's baked NeRF \
             (`{}`/<object>), the paper's method; `mesh` = the textured YCB mesh.\n",
            gt.frames.first().map_or("", |f| f.video.as_str()),
            gt_path.display(),
            args.assets.display()
        )?;
        md.push_str(&real_table(&real_results, &targets));
    }
    if !twin_results.is_empty() {
        writeln!(
            md,
            "\n## Rendered frames (digital twins, `{}`, frames {})\n\nTarget: from 1 cm / 3° starts, RGB \
             within 2 mm / 0.2° and RGB-D within 1 mm / 0.1° in ≥ 95 % of trials. `nerf` is the method; `mesh` \
             (the twins' own renderer's mesh) shows what the loop reaches without the NeRF asset's error. Δt, Δr: \
             translation and rotation error after refinement; along ray / about ray: their signed parts along the \
             GT's viewing ray (+ = too far) and about it (`harness::metrics::ray_errors`), the directions colour \
             and depth observe least. Each case has a row per frame and a row `all` pooling \
             its frames' trials: the target is read from the `all` row (first table); the per-frame rows (second \
             table) show how much one frame decides.\n",
            args.twin.display(),
            args.twin_frames
                .iter()
                .map(u32::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        )?;
        md.push_str(&twin_table(&harness::basin::pool_frames(&twin_results), &targets));
        md.push('\n');
        md.push_str(&twin_table(&twin_results, &targets));
    }
    if !variant_results.is_empty() {
        let roots: Vec<String> = twin_roots
            .iter()
            .map(|(n, p)| format!("`{n}` = `{}`", p.display()))
            .collect();
        writeln!(
            md,
            "\n## The rendered-frame check across twin variants\n\nThe same videos, frames, poses and trials on each \
             twin root ({}). Each cell: trials within the mode's tolerance over all frames (✓ at ≥ 95 %), and \
             the median rotation error.\n",
            roots.join(", ")
        )?;
        let both: Vec<CaseResult> = twin_results.iter().chain(&variant_results).cloned().collect();
        let sources: Vec<String> = twin_roots.iter().map(|(n, _)| n.clone()).collect();
        md.push_str(&harness::basin_report::variant_table(
            &harness::basin::pool_frames(&both),
            &sources,
            &targets,
        ));
    }
    writeln!(
        md,
        "\n<details><summary>Method configuration (NeRF template)</summary>\n\n```json\n{}\n```\n</details>",
        serde_json::to_string_pretty(&method(Template::Nerf).cfg)?
    )?;
    if let Some(d) = args.out.parent() {
        std::fs::create_dir_all(d).with_context(|| d.display().to_string())?;
    }
    std::fs::write(&args.out, &md).with_context(|| args.out.display().to_string())?;
    eprintln!("{} trials in {minutes:.1} min → {}", total, args.out.display());
    print!("{md}");
    Ok(())
}
