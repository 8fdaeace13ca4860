//! `pixtrack nerf`: train an object NeRF from rendered views, evaluate it on held-out views, benchmark it.
//!
//! - `train --views DIR --out DIR`: hash-grid training, bake, surface points, asset (see `tracker::nerf::asset`).
//! - `eval --asset DIR --views DIR`: PSNR / SSIM / mask IoU / depth error (median, p90, mm) for the hash grid and
//!   the baked grid, into the asset's manifest and into `results/nerf.md`.
//! - `calibrate --asset DIR --views DIR`: the asset's scale from RGB refinement at the GT of calibration views
//!   (`harness::calibrate`), into its manifest.
//! - `bench`: training time to a PSNR target on the synthetic box, and baked crop render times.

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::Instant;
use tracker::nerf::{
    metrics, points::select_points, render::render, BakeConfig, BakedGrid, Manifest, MarchParams, ObjectAsset,
    PointsConfig, Radiance, Rect, TrainConfig, TrainView,
};

/// Arguments of `pixtrack nerf`.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Sub,
}

#[derive(clap::Subcommand)]
enum Sub {
    /// Train the NeRF of one object from a views folder and write its asset (NeRF, baked grid, points, manifest).
    Train(TrainArgs),
    /// Evaluate an asset on held-out views; writes the metrics into its manifest and into results/nerf.md.
    Eval(EvalArgs),
    /// Calibrate the asset's scale: RGB refinement from the GT of calibration views (mesh renders at the working
    /// distance) should not sit nearer or farther along the ray; writes `scale` into its manifest.
    Calibrate(CalibrateArgs),
    /// Benchmarks: training time to a quality target (synthetic box) and baked render time of a crop.
    Bench(BenchArgs),
    /// Re-bake an asset's grid from its hash-grid NeRF with the current baking code (keeps the points).
    Rebake(RebakeArgs),
    /// Re-select an asset's surface points from its training views with the current code (keeps its NeRF and
    /// baked grid); e.g. to lift them with the views' depth instead of the NeRF's
    Points(PointsArgs),
}

#[derive(clap::Args)]
struct PointsArgs {
    /// Asset folder written by `pixtrack nerf train`.
    #[arg(long)]
    asset: PathBuf,
    /// The training views folder the asset was trained on.
    #[arg(long)]
    views: PathBuf,
    /// Number of surface points to keep. Default: the current default of `nerf train` (8000; assets made with
    /// fewer are brought up to date by re-pointing them).
    #[arg(long)]
    n_points: Option<usize>,
    /// Lift with the NeRF's rendered depth even where the views have depth.
    #[arg(long)]
    nerf_depth: bool,
}

#[derive(clap::Args)]
struct RebakeArgs {
    /// Asset folder written by `pixtrack nerf train`.
    #[arg(long)]
    asset: PathBuf,
    /// Fine cells per brick side (default: BakeConfig's).
    #[arg(long)]
    brick: Option<usize>,
    /// Render the baked grid with the NeRF's training step divided by this (default: BakeConfig's, 2; older assets
    /// may record 1). A finer step lets rays stop nearer the front of the surface.
    #[arg(long)]
    step_divisor: Option<u32>,
}

#[derive(clap::Args)]
struct TrainArgs {
    /// Views folder written by `python -m render_scripts.views` (transforms.json, rgb/, mask/, depth/).
    #[arg(long)]
    views: PathBuf,
    /// Asset folder to write (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Optimisation steps.
    #[arg(long)]
    steps: Option<usize>,
    /// Rays per step.
    #[arg(long)]
    rays: Option<usize>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Number of surface points to keep for alignment.
    #[arg(long, default_value_t = PointsConfig::default().n_points)]
    n_points: usize,
    /// Use at most this many views (evenly spaced), 0 = all.
    #[arg(long, default_value_t = 0)]
    max_views: usize,
    /// Training configuration as JSON, a file or the JSON itself (`'{"lambda_sight": 300}'`): fields of
    /// tracker::nerf::TrainConfig; missing fields take defaults.
    #[arg(long)]
    config: Option<PathBuf>,
}

#[derive(clap::Args)]
struct EvalArgs {
    /// Asset folder written by `pixtrack nerf train`.
    #[arg(long)]
    asset: PathBuf,
    /// Held-out views folder (`--split test` of render_scripts.views).
    #[arg(long)]
    views: PathBuf,
    /// Markdown results table to update (one row per object).
    #[arg(long, default_value = "results/nerf.md")]
    results: PathBuf,
    /// Evaluate at most this many views (evenly spaced), 0 = all.
    #[arg(long, default_value_t = 0)]
    max_views: usize,
    /// `--device` of the baked grid's renders (the hash grid renders on the CPU).
    #[command(flatten)]
    device: super::device::DeviceArgs,
}

#[derive(clap::Args)]
struct CalibrateArgs {
    /// Asset folder written by `pixtrack nerf train`.
    #[arg(long)]
    asset: PathBuf,
    /// Calibration views: `python -m render_scripts.views --split calib` (mesh renders at the YCB-Video camera and
    /// the twins' distance; `make views` writes them to work/objects/OBJ/views_calib).
    #[arg(long)]
    views: PathBuf,
    /// Scale corrections before the last measurement (each divides the scale by 1 + the measured bias).
    #[arg(long, default_value_t = 2)]
    updates: usize,
    /// Use at most this many views (evenly spaced), 0 = all.
    #[arg(long, default_value_t = 0)]
    max_views: usize,
}

#[derive(clap::Args)]
struct BenchArgs {
    /// Also time baked renders of this asset (with its held-out views when `--views` is given).
    #[arg(long)]
    asset: Option<PathBuf>,
    /// Views whose poses the asset renders are timed at (default: the synthetic box's views).
    #[arg(long)]
    views: Option<PathBuf>,
    /// Repetitions per measurement (the median is reported).
    #[arg(long, default_value_t = 5)]
    reps: usize,
    /// Skip the synthetic-box training benchmark (only time the asset's renders).
    #[arg(long)]
    no_train: bool,
    /// `--device` of the timed baked renders.
    #[command(flatten)]
    device: super::device::DeviceArgs,
}

/// Runs `pixtrack nerf`.
pub fn run(args: Args) -> Result<()> {
    match args.command {
        Sub::Train(a) => train(a),
        Sub::Eval(a) => eval(a),
        Sub::Calibrate(a) => calibrate(a),
        Sub::Bench(a) => bench(a),
        Sub::Rebake(a) => rebake(a),
        Sub::Points(a) => repoint(a),
    }
}

fn rebake(a: RebakeArgs) -> Result<()> {
    let mut asset = ObjectAsset::load(&a.asset)?;
    let t = Instant::now();
    let mut cfg = BakeConfig::default();
    if let Some(b) = a.brick {
        cfg.brick = b.clamp(1, 16);
    }
    if let Some(d) = a.step_divisor {
        if !(1..=16).contains(&d) {
            bail!("--step-divisor {d}: must be 1 to 16");
        }
        cfg.step_divisor = d;
    }
    asset.baked = BakedGrid::bake(&asset.model, &cfg);
    asset.manifest.bake_config = cfg;
    asset.manifest.format_version = tracker::nerf::FORMAT_VERSION;
    asset.save(&a.asset)?;
    println!(
        "{}: re-baked {} bricks in {:.1} s, marching step {} of the unit cube (training step / {})",
        asset.manifest.object,
        asset.baked.n_bricks(),
        t.elapsed().as_secs_f64(),
        asset.baked.march.step,
        cfg.step_divisor
    );
    Ok(())
}

fn repoint(a: PointsArgs) -> Result<()> {
    let mut asset = ObjectAsset::load(&a.asset)?;
    let set = datasets::views::ViewSet::open(&a.views)?;
    if set.meta.object != asset.manifest.object {
        bail!(
            "{}: views of {}, but the asset {} is {}",
            a.views.display(),
            set.meta.object,
            a.asset.display(),
            asset.manifest.object
        );
    }
    let t = Instant::now();
    let views = load_views(&set, &spaced(set.len(), 0))?;
    let pcfg = PointsConfig {
        n_points: a.n_points.unwrap_or(PointsConfig::default().n_points),
        lift_with_view_depth: !a.nerf_depth,
        ..PointsConfig::default()
    };
    asset.points = select_points(&asset.baked, &views, &pcfg);
    asset.manifest.points_config = pcfg;
    asset.manifest.diameter_m = asset.points.diameter();
    asset.save_points(&a.asset)?;
    println!(
        "{}: {} surface points from {} views in {:.1} s",
        asset.manifest.object,
        asset.points.points.len(),
        views.len(),
        t.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Evenly spaced indices `0..n`, at most `max` of them (`max = 0`: all).
fn spaced(n: usize, max: usize) -> Vec<usize> {
    if max == 0 || max >= n {
        return (0..n).collect();
    }
    (0..max).map(|i| i * n / max).collect()
}

/// Loads views as plain arrays for tracker::nerf.
fn load_views(set: &datasets::views::ViewSet, idx: &[usize]) -> Result<Vec<TrainView>> {
    idx.iter()
        .map(|&i| {
            let im = set.load(i)?;
            Ok(TrainView {
                k: set.intrinsics(i),
                t_cam_obj: set.pose(i),
                rgb: im.rgb.into_raw(),
                mask: im.mask.into_raw(),
                depth: im.depth.map(|d| d.data),
            })
        })
        .collect()
}

fn train(a: TrainArgs) -> Result<()> {
    let set = datasets::views::ViewSet::open(&a.views)?;
    let t0 = Instant::now();
    let views = load_views(&set, &spaced(set.len(), a.max_views))?;
    tracing::info!(
        "loaded {} views of {} in {:.1} s",
        views.len(),
        set.meta.object,
        t0.elapsed().as_secs_f64()
    );
    let mut cfg: TrainConfig = match &a.config {
        Some(p) => {
            let inline = p.to_str().is_some_and(|t| t.trim_start().starts_with('{'));
            let text = if inline {
                p.to_string_lossy().into_owned()
            } else {
                std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?
            };
            let mut base = serde_json::to_value(TrainConfig::default())?;
            let over: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}", p.display()))?;
            if let (Some(b), Some(o)) = (base.as_object_mut(), over.as_object()) {
                for (k, v) in o {
                    if !b.contains_key(k) {
                        bail!("{}: unknown training option {k:?}", p.display());
                    }
                    b.insert(k.clone(), v.clone());
                }
            }
            serde_json::from_value(base).with_context(|| format!("{}", p.display()))?
        }
        None => TrainConfig::default(),
    };
    cfg.seed = a.seed;
    if let Some(s) = a.steps {
        cfg.steps = s;
    }
    if let Some(r) = a.rays {
        cfg.rays_per_step = r;
    }
    let (lo, hi) = set.aabb();
    let bar = ProgressBar::new(cfg.steps as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed}, eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix(format!("nerf {}", set.meta.object));
    let (cpu_train0, load_train0) = (cpu_seconds(), load_average());
    let (model, report) = tracker::nerf::train(&views, lo, hi, &cfg, &mut |p| {
        if p.step % 100 == 0 && bar.is_hidden() {
            tracing::info!(
                "step {}/{}: loss {:.4}, batch PSNR {:.2} dB, {:.1} samples/ray, {} cells",
                p.step,
                p.steps,
                p.loss,
                p.psnr,
                p.samples_per_ray,
                p.occupied
            );
        }
        if p.step % 10 == 0 || p.step == p.steps {
            bar.set_position(p.step as u64);
            bar.set_message(format!(
                "loss {:.4} psnr {:.1} dB, {:.0} samples/ray, {} cells",
                p.loss, p.psnr, p.samples_per_ray, p.occupied
            ));
        }
    })?;
    bar.finish();
    let (train_cpu_s, load_train1) = (cpu_seconds() - cpu_train0, load_average());
    let t_bake = Instant::now();
    let bake_cfg = BakeConfig::default();
    let baked = BakedGrid::bake(&model, &bake_cfg);
    tracing::info!(
        "baked {} bricks in {:.1} s",
        baked.n_bricks(),
        t_bake.elapsed().as_secs_f64()
    );
    let t_pts = Instant::now();
    let pcfg = PointsConfig {
        n_points: a.n_points,
        ..PointsConfig::default()
    };
    let pts = select_points(&baked, &views, &pcfg);
    tracing::info!(
        "{} surface points in {:.1} s",
        pts.points.len(),
        t_pts.elapsed().as_secs_f64()
    );
    let diameter = pts.diameter();
    let asset = ObjectAsset {
        manifest: Manifest {
            format_version: tracker::nerf::FORMAT_VERSION,
            object: set.meta.object.clone(),
            mesh_sha256: set.meta.mesh_sha256.clone(),
            aabb_min: lo,
            aabb_max: hi,
            diameter_m: diameter,
            cube: model.cube,
            train_config: cfg,
            bake_config: bake_cfg,
            points_config: pcfg,
            train_report: report.clone(),
            eval: serde_json::json!({
                "train_views": views.len(),
                "renderer": set.meta.renderer,
                "total_seconds": t0.elapsed().as_secs_f64(),
                "train_cpu_s": train_cpu_s,
                "train_load_avg": [load_train0, load_train1],
            }),
            scale: 1.0,
        },
        model,
        baked,
        points: pts,
    };
    asset.save(&a.out)?;
    println!(
        "{}: trained {} steps in {:.1} s (batch PSNR {:.2} dB), {} bricks, {} points, diameter {:.1} mm -> {}",
        set.meta.object,
        report.steps,
        report.seconds,
        report.final_batch_psnr,
        asset.baked.n_bricks(),
        asset.points.points.len(),
        1000.0 * diameter,
        a.out.display()
    );
    Ok(())
}

/// Metrics of one renderer over a set of views.
#[derive(Default)]
struct Scores {
    psnr: Vec<f64>,
    ssim: Vec<f64>,
    iou: Vec<f64>,
    depth_mm: Vec<f64>,
    ms: Vec<f64>,
}

impl Scores {
    fn add<R: Radiance>(&mut self, rad: &R, march: &MarchParams, v: &TrainView, crop: Rect) {
        let t = Instant::now();
        let r = render(rad, &v.k, &v.t_cam_obj, crop, march);
        self.ms.push(1000.0 * t.elapsed().as_secs_f64());
        self.score(&r, v, crop);
    }
    /// Scores a render of `crop` of view `v` made in `ms` milliseconds.
    fn add_render(&mut self, r: &tracker::nerf::Render, ms: f64, v: &TrainView, crop: Rect) {
        self.ms.push(ms);
        self.score(r, v, crop);
    }
    fn score(&mut self, r: &tracker::nerf::Render, v: &TrainView, crop: Rect) {
        let w = v.width();
        let at = |i: usize| (crop.y as usize + i / crop.width as usize) * w + crop.x as usize + i % crop.width as usize;
        let truth: Vec<[f32; 3]> = (0..crop.area())
            .map(|i| [0, 1, 2].map(|d| v.rgb[3 * at(i) + d] as f32 / 255.0))
            .collect();
        let mask: Vec<u8> = (0..crop.area()).map(|i| v.mask[at(i)]).collect();
        self.psnr.push(metrics::psnr(&r.rgb, &truth));
        self.ssim
            .push(metrics::ssim(&r.rgb, &truth, crop.width as usize, crop.height as usize));
        self.iou.push(metrics::mask_iou(&r.opacity, &mask));
        if let Some(d) = &v.depth {
            let zt: Vec<f32> = (0..crop.area()).map(|i| d[at(i)]).collect();
            self.depth_mm
                .extend(metrics::depth_errors_mm(&r.depth, &r.opacity, &zt));
        }
    }
    fn json(&self) -> serde_json::Value {
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        serde_json::json!({
            "psnr_db": mean(&self.psnr),
            "ssim": mean(&self.ssim),
            "mask_iou": mean(&self.iou),
            "depth_median_mm": metrics::quantile(&self.depth_mm, 0.5),
            "depth_p90_mm": metrics::quantile(&self.depth_mm, 0.9),
            "render_ms_median": metrics::quantile(&self.ms, 0.5),
        })
    }
}

fn calibrate(a: CalibrateArgs) -> Result<()> {
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("calibrate {bar:30} {pos}/{len} views refined ({elapsed})")
            .expect("valid progress template"),
    );
    let cal = harness::calibrate::calibrate_scale(&a.asset, &a.views, a.updates, a.max_views, &mut |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    for (i, r) in cal.rounds.iter().enumerate() {
        println!(
            "round {i}: scale {:.6}: along the ray {:+.4} % of the distance (median of {} views, {} failed), \
             median Δt {:.3} mm, Δr {:.3}°",
            r.scale,
            r.along_ray_pct,
            r.views - r.failed,
            r.failed,
            r.translation_mm,
            r.rotation_deg
        );
    }
    println!(
        "{}: scale {:.6} -> {}",
        a.asset.display(),
        cal.scale,
        a.asset.join("manifest.json").display()
    );
    Ok(())
}

fn eval(a: EvalArgs) -> Result<()> {
    let t_load = Instant::now();
    let mut asset = ObjectAsset::load(&a.asset)?;
    let load_s = t_load.elapsed().as_secs_f64();
    let set = datasets::views::ViewSet::open(&a.views)?;
    if !asset.manifest.mesh_sha256.is_empty()
        && !set.meta.mesh_sha256.is_empty()
        && asset.manifest.mesh_sha256 != set.meta.mesh_sha256
    {
        bail!(
            "{}: mesh_sha256 differs from the asset's: views of another mesh",
            a.views.display()
        );
    }
    let views = load_views(&set, &spaced(set.len(), a.max_views))?;
    let opened = a.device.open()?;
    let grid = super::device::DeviceGrid::new(&opened, &asset.baked)?;
    let (mut hash, mut baked) = (Scores::default(), Scores::default());
    let bar = ProgressBar::new(views.len() as u64);
    for v in &views {
        let Some(crop) = v.mask_rect(8) else { continue };
        hash.add(&asset.model, &asset.model.march, v, crop);
        let t = Instant::now();
        let r = grid.render(&asset.baked, &v.k, &v.t_cam_obj, crop)?;
        baked.add_render(&r, 1000.0 * t.elapsed().as_secs_f64(), v, crop);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let mut ev = asset.manifest.eval.clone();
    if !ev.is_object() {
        ev = serde_json::json!({});
    }
    ev["test_views"] = serde_json::json!(views.len());
    ev["test_renderer"] = serde_json::json!(set.meta.renderer);
    ev["crop"] = serde_json::json!("GT mask box + 8 px");
    ev["asset_load_s"] = serde_json::json!(load_s);
    ev["hash_grid"] = hash.json();
    ev["baked"] = baked.json();
    ev["baked_device"] = serde_json::json!(opened.adapter().unwrap_or_else(|| "cpu".into()));
    asset.manifest.eval = ev.clone();
    asset.save_manifest(&a.asset)?;
    println!("{}", serde_json::to_string_pretty(&ev)?);
    update_results(&a.results, &asset)?;
    Ok(())
}

const RESULTS_HEADER: &str = "# Object NeRFs: held-out quality and speed

Written by `pixtrack nerf eval` (one row per object; re-running replaces the row). Held-out views are the
`--split test` renders of `render_scripts.views`. Metrics are computed inside each view's ground-truth mask box
grown by 8 px: PSNR (dB) and SSIM (luma, 11×11 Gaussian) of RGB on black, mask IoU of opacity > 0.5, and the
z-depth error (mm) against the mesh's rendered depth where both have a surface (median / p90 over all pixels).
`hash` = the trained hash-grid NeRF, `baked` = the sparse brick grid the tracker renders from. `train s` is the
training loop's wall time / the process's CPU time (user + system, all threads) during it, with the machine's
1-minute load average at its start and end (`load`); `render ms` is the median wall time of one baked test-crop
render during the evaluation, `load s` the asset load time. Targets: PSNR ≥ 30 dB, depth median ≤ 2 mm,
IoU ≥ 0.98, training ≤ 3 min, baked crop ≤ 20 ms, load < 1 s.

| object | train views | steps | train s wall / CPU | load | PSNR hash / baked | SSIM hash / baked | IoU hash / baked | depth med / p90 mm hash | depth med / p90 mm baked | baked render ms | load s | bricks | points | format | host |
|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|
";

fn update_results(path: &Path, asset: &ObjectAsset) -> Result<()> {
    let m = &asset.manifest;
    let e = &m.eval;
    let f = |v: &serde_json::Value, k: &str| v.get(k).and_then(|x| x.as_f64()).unwrap_or(f64::NAN);
    let (h, b) = (&e["hash_grid"], &e["baked"]);
    let host = format!(
        "{} cores",
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
    );
    let load = e
        .get("train_load_avg")
        .and_then(|v| v.as_array())
        .map(|l| {
            l.iter()
                .filter_map(|x| x.as_f64())
                .map(|x| format!("{x:.1}"))
                .collect::<Vec<_>>()
                .join("–")
        })
        .unwrap_or_else(|| "?".into());
    let row = format!(
        "| {} | {} | {} | {:.0} / {} | {} | {:.2} / {:.2} | {:.3} / {:.3} | {:.3} / {:.3} | {:.2} / {:.2} | {:.2} / {:.2} | {:.1} | {:.2} | {} | {} | {} | {} |",
        m.object,
        e.get("train_views").and_then(|v| v.as_u64()).unwrap_or(0),
        m.train_report.steps,
        m.train_report.seconds,
        e.get("train_cpu_s").and_then(|v| v.as_f64()).map(|c| format!("{c:.0}")).unwrap_or_else(|| "?".into()),
        load,
        f(h, "psnr_db"),
        f(b, "psnr_db"),
        f(h, "ssim"),
        f(b, "ssim"),
        f(h, "mask_iou"),
        f(b, "mask_iou"),
        f(h, "depth_median_mm"),
        f(h, "depth_p90_mm"),
        f(b, "depth_median_mm"),
        f(b, "depth_p90_mm"),
        f(b, "render_ms_median"),
        f(e, "asset_load_s"),
        asset.baked.n_bricks(),
        asset.points.points.len(),
        m.format_version,
        host,
    );
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let out = upsert_row(&text, &m.object, &row);
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).ok();
    }
    std::fs::write(path, out).with_context(|| format!("{}", path.display()))?;
    Ok(())
}

/// `text` (the results file, or empty) with `row` as the object's row of its **first** table, the one `nerf eval`
/// writes (header `| object | train views |`): the row replaced if there, else appended to that table. Other tables
/// that also start rows with the object's name (summaries further down) are left alone. Without that table the
/// header is put first.
fn upsert_row(text: &str, object: &str, row: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let header = match lines.iter().position(|l| l.starts_with("| object | train views |")) {
        Some(h) => h,
        None => {
            let mut head: Vec<String> = RESULTS_HEADER.lines().map(str::to_string).collect();
            let h = head.len() - 2;
            if !lines.is_empty() {
                head.push(String::new());
            }
            head.append(&mut lines);
            lines = head;
            h
        }
    };
    // rows: after the header and its |---| line, while lines start with '|'
    let first = header + 2;
    let end = (first..lines.len())
        .find(|&i| !lines[i].starts_with('|'))
        .unwrap_or(lines.len());
    let prefix = format!("| {object} |");
    match (first..end).find(|&i| lines[i].starts_with(&prefix)) {
        Some(i) => lines[i] = row.to_string(),
        None => lines.insert(end, row.to_string()),
    }
    lines.join("\n") + "\n"
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// The 1-minute load average of the machine (`/proc/loadavg`; NaN where unavailable).
fn load_average() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(f64::NAN)
}

/// This process's CPU time (user + system), seconds, from `/proc/self/stat` (10 ms ticks; 0 where unavailable).
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    let Some(rest) = stat.rsplit(')').next() else {
        return 0.0;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

/// Median wall time (ms) of baked renders of each view's mask box (clipped to ≤ 256×256 around its centre), and
/// the mean CPU time per render (ms, all threads together).
fn time_baked(
    grid: &BakedGrid,
    device: &super::device::DeviceGrid,
    views: &[TrainView],
    reps: usize,
) -> Result<(f64, u32)> {
    let mut times = Vec::new();
    let cpu0 = cpu_seconds();
    let mut max_side = 0;
    for v in views {
        let Some(mut crop) = v.mask_rect(4) else { continue };
        if crop.width > 256 {
            crop.x += (crop.width - 256) / 2;
            crop.width = 256;
        }
        if crop.height > 256 {
            crop.y += (crop.height - 256) / 2;
            crop.height = 256;
        }
        max_side = max_side.max(crop.width.max(crop.height));
        for _ in 0..reps.max(1) {
            let t = Instant::now();
            std::hint::black_box(device.render(grid, &v.k, &v.t_cam_obj, crop)?);
            times.push(1000.0 * t.elapsed().as_secs_f64());
        }
    }
    let cpu_ms = 1000.0 * (cpu_seconds() - cpu0) / times.len().max(1) as f64;
    println!(
        "  ({} renders, mean CPU time {cpu_ms:.1} ms per render over all threads)",
        times.len()
    );
    Ok((median(times), max_side))
}

fn bench(a: BenchArgs) -> Result<()> {
    use tracker::nerf::synthetic;
    let threads = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    println!("nerf bench: {threads} cores available");
    let opened = a.device.open()?;
    println!(
        "baked renders on: {}",
        opened.adapter().unwrap_or_else(|| "the CPU".into())
    );
    // 1. Training time to a quality target on the synthetic box (128×128 views), median over reps.
    let train_views = synthetic::views(48, 128, 0.35, 0.0);
    let test_views = synthetic::views(8, 128, 0.35, 0.37);
    let half = synthetic::HALF;
    let target = 30.0;
    let mut times = Vec::new();
    let mut psnrs = Vec::new();
    let cfg = TrainConfig {
        hash: tracker::nerf::hash::HashConfig {
            max_res: 256,
            ..Default::default()
        },
        occ_res: 64,
        march: MarchParams {
            step: 1.0 / 256.0,
            ..MarchParams::default()
        },
        steps: 600,
        rays_per_step: 2048,
        lr: 2e-2,
        ..TrainConfig::default()
    };
    for rep in 0..if a.no_train { 0 } else { a.reps.clamp(1, 3) } {
        let mut first_hit = None;
        let t = Instant::now();
        let eval_every = 100;
        let mut cfg_rep = cfg.clone();
        cfg_rep.seed = rep as u64;
        // Train in one go; measure held-out PSNR at the end and time-to-target from the batch PSNR curve.
        let (model, report) = tracker::nerf::train(&train_views, half.map(|h| -h), half, &cfg_rep, &mut |p| {
            if first_hit.is_none() && p.step % eval_every == 0 && p.psnr as f64 >= target {
                first_hit = Some(t.elapsed().as_secs_f64());
            }
        })?;
        let baked = BakedGrid::bake(&model, &BakeConfig::default());
        let mut psnr = 0.0;
        for v in &test_views {
            let Some(crop) = v.mask_rect(4) else { continue };
            let r = baked.render(&v.k, &v.t_cam_obj, crop);
            let w = v.width();
            let truth: Vec<[f32; 3]> = (0..crop.area())
                .map(|i| {
                    let p = (crop.y as usize + i / crop.width as usize) * w + crop.x as usize + i % crop.width as usize;
                    [0, 1, 2].map(|d| v.rgb[3 * p + d] as f32 / 255.0)
                })
                .collect();
            psnr += metrics::psnr(&r.rgb, &truth) / test_views.len() as f64;
        }
        println!(
            "  box train rep {rep}: {} steps in {:.1} s, batch PSNR {:.2} dB (≥ {target} dB after {}), held-out baked PSNR {psnr:.2} dB",
            report.steps,
            report.seconds,
            report.final_batch_psnr,
            first_hit.map(|s| format!("{s:.1} s")).unwrap_or_else(|| "never".into()),
        );
        times.push(report.seconds);
        psnrs.push(psnr);
        if rep == 0 {
            let device = super::device::DeviceGrid::new(&opened, &baked)?;
            let (ms, side) = time_baked(&baked, &device, &test_views, 5)?;
            println!("  box baked render: median {ms:.2} ms per crop (crops up to {side} px)");
        }
    }
    if !times.is_empty() {
        println!(
            "box training: median {:.1} s for {} steps, median held-out PSNR {:.2} dB",
            median(times),
            cfg.steps,
            median(psnrs)
        );
    }
    // 2. Baked render time of a real asset at its held-out (or training) poses.
    if let Some(dir) = &a.asset {
        let mut loads = Vec::new();
        let cpu0 = cpu_seconds();
        for _ in 0..3 {
            let t = Instant::now();
            std::hint::black_box(ObjectAsset::load(dir)?);
            loads.push(t.elapsed().as_secs_f64());
        }
        let asset = ObjectAsset::load(dir)?;
        println!(
            "{}: asset load median {:.3} s wall ({:.3} s CPU per load; format {}, {} bricks)",
            asset.manifest.object,
            median(loads),
            (cpu_seconds() - cpu0) / 3.0,
            asset.manifest.format_version,
            asset.baked.n_bricks()
        );
        let views = match &a.views {
            Some(v) => {
                let set = datasets::views::ViewSet::open(v)?;
                load_views(&set, &spaced(set.len(), 10))?
            }
            None => bail!("--asset needs --views (a views folder with poses to render at)"),
        };
        let device = super::device::DeviceGrid::new(&opened, &asset.baked)?;
        let (ms, side) = time_baked(&asset.baked, &device, &views, a.reps)?;
        println!(
            "{}: baked render median {ms:.2} ms per crop (crops up to {side} px), training took {:.1} s for {} steps",
            asset.manifest.object, asset.manifest.train_report.seconds, asset.manifest.train_report.steps
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upsert_row_touches_only_the_first_table() {
        let fresh = upsert_row("", "003_cracker_box", "| 003_cracker_box | A |");
        assert!(fresh.starts_with("# Object NeRFs"));
        assert!(fresh.ends_with("|---|\n| 003_cracker_box | A |\n"), "{fresh}");
        // a later summary table with the same first column, and notes below the first table
        let text = format!(
            "{fresh}| 004_sugar_box | B |\n\nNotes.\n\n| object | before → after |\n|---|---|\n\
             | 003_cracker_box | 1 → 2 |\n"
        );
        let out = upsert_row(&text, "003_cracker_box", "| 003_cracker_box | C |");
        assert!(
            out.contains("|---|\n| 003_cracker_box | C |\n| 004_sugar_box | B |\n\nNotes."),
            "{out}"
        );
        assert!(out.contains("| 003_cracker_box | 1 → 2 |"), "{out}");
        assert_eq!(out.matches("| 003_cracker_box |").count(), 2);
        // a new object goes at the end of the first table, not after the last table
        let out = upsert_row(&out, "035_power_drill", "| 035_power_drill | D |");
        assert!(
            out.contains("| 004_sugar_box | B |\n| 035_power_drill | D |\n\nNotes."),
            "{out}"
        );
        assert!(out.ends_with("| 003_cracker_box | 1 → 2 |\n"), "{out}");
    }
}
