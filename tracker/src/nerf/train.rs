//! Training the field from calibrated views with masks (and optional depth).
//!
//! ## Contract
//! Each step draws `rays_per_step` pixels uniformly from the views' mask boxes (grown by a margin), renders them
//! as in [`super::render`] with a random jitter per ray, and minimises the mean over rays of
//! `L = ⅓‖C − Ĉ‖² + λ_A (A − M)² + λ_Z [Ẑ > 0] (Z_u − Ẑ/side)² + λ_S [Ẑ > 0] Σ_k w_k (z_k − Ẑ)²/side²`,
//! `C, A` the rendered colour and opacity, `Z_u = Σ w_k z_k / side`, `Ĉ` the pixel colour in `[0,1]`, `M` the mask
//! in `[0,1]`, `Ẑ` the true z-depth (metres).
//! The last term (line of sight) pulls each ray's weights onto the true surface. Without it the density ramps up
//! over about a millimetre behind the surface, and the colour found there belongs to points farther out on a
//! curved surface, so the render is a slightly shrunk picture of the object (`results/basin_notes.md`).
//! Backward through compositing, with `e_k = g_C·c_k + g_A + g_Z z_k/side + g_S (z_k − Ẑ)²/side²`, `S = Σ_i w_i e_i`,
//! `P_k = Σ_{i≤k} w_i e_i`: `∂L/∂c_k = w_k g_C`, `∂L/∂σ_k = δ (T_{k+1} e_k − (S − P_k))`, where
//! `g_C = ∂L/∂C`, `g_A = ∂L/∂A`, `g_Z = ∂L/∂Z_u`. Samples after early termination get no gradient.
//! Gradients are summed over fixed chunks of rays in chunk order (MLP) and over points in order per hash level,
//! so the result is the same for any number of threads. Adam with an exponentially decaying learning rate.

use super::adam::Adam;
use super::data::TrainView;
use super::field::{density, sigmoid, Field, FieldScratch, UnitCube, S_MAX};
use super::hash::HashConfig;
use super::occupancy::OccupancyGrid;
use super::rays::RayCaster;
use super::render::{march, MarchParams, Radiance, Rect};
use super::rng::Rng;
use super::NerfError;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Training hyper-parameters (units in the field docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Hash encoding.
    pub hash: HashConfig,
    /// Hidden layer sizes of the MLP.
    pub hidden: Vec<usize>,
    /// Optimisation steps.
    pub steps: usize,
    /// Rays per step.
    pub rays_per_step: usize,
    /// Initial learning rate.
    pub lr: f32,
    /// Final learning rate as a fraction of `lr` (exponential decay).
    pub lr_final_frac: f32,
    /// L2 weight decay on the MLP.
    pub mlp_weight_decay: f32,
    /// Marching (step in unit coordinates, termination).
    pub march: MarchParams,
    /// Occupancy grid cells per side.
    pub occ_res: usize,
    /// Steps between occupancy updates.
    pub occ_update_every: usize,
    /// When the views carry depth, restrict occupancy to cells within this many cells of the depth surface
    /// (`None` = use only the masks' visual hull).
    pub depth_shell: Option<usize>,
    /// First step with an occupancy update.
    pub occ_warmup: usize,
    /// A cell is occupied when `σ̄ · step ≥ occ_threshold`.
    pub occ_threshold: f32,
    /// Weight `λ_A` of the opacity-vs-mask loss.
    pub lambda_opacity: f32,
    /// Weight `λ_Z` of the depth loss (0 = off; used only when the views carry depth).
    pub lambda_depth: f32,
    /// Weight `λ_S` of the line-of-sight loss `Σ_k w_k (z_k − Ẑ)²` (unit-cube units; 0 = off; only where the
    /// views carry depth): concentrates each ray's weights at the true surface. Default 1000, chosen on the
    /// held-out views (`results/nerf.md`); manifests written before it existed read as 0.
    #[serde(default)]
    pub lambda_sight: f32,
    /// `λ_S` ramps up linearly from 0 over this many steps (its full weight from the first step wrecks the
    /// field: unramped, the mustard's collapsed at λ_S = 100 and came out empty at 1000).
    #[serde(default)]
    pub sight_warmup: usize,
    /// Cube padding around the object AABB, fraction of its largest extent per side.
    pub pad: f64,
    /// Rays sampled within the mask box grown by this many pixels.
    pub margin_px: u32,
    /// Rays per parallel chunk (fixed: determinism does not depend on the thread count).
    pub chunk_rays: usize,
    /// Seed of every random choice.
    pub seed: u64,
}

impl TrainConfig {
    /// A small configuration for tests and smoke runs: the synthetic box (`super::synthetic`, 64-px views) trains
    /// to about 25 dB held-out PSNR in about 20 s in the dev profile on 2 cores.
    pub fn tiny() -> Self {
        TrainConfig {
            hash: HashConfig {
                levels: 8,
                features: 2,
                log2_table: 14,
                base_res: 8,
                max_res: 128,
            },
            hidden: vec![32],
            steps: 400,
            rays_per_step: 1024,
            lr: 2e-2,
            march: MarchParams {
                step: 1.0 / 128.0,
                ..MarchParams::default()
            },
            occ_res: 32,
            occ_warmup: 100,
            ..TrainConfig::default()
        }
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            hash: HashConfig::default(),
            hidden: vec![64],
            steps: 2500,
            rays_per_step: 2048,
            lr: 1e-2,
            lr_final_frac: 0.1,
            mlp_weight_decay: 1e-6,
            march: MarchParams::default(),
            occ_res: 64,
            occ_update_every: 16,
            depth_shell: Some(1),
            occ_warmup: 64,
            occ_threshold: 0.01,
            lambda_opacity: 0.1,
            lambda_depth: 0.1,
            lambda_sight: 1000.0,
            sight_warmup: 1000,
            pad: 0.05,
            margin_px: 4,
            chunk_rays: 64,
            seed: 0,
        }
    }
}

/// A trained field with the cube it lives in and its occupancy grid.
#[derive(Debug, Clone)]
pub struct NerfModel {
    /// The object cube.
    pub cube: UnitCube,
    /// The field.
    pub field: Field,
    /// Occupancy for empty-space skipping.
    pub occ: OccupancyGrid,
    /// Marching used in training (and for rendering this model).
    pub march: MarchParams,
}

impl Radiance for NerfModel {
    type Scratch = FieldScratch;
    fn cube(&self) -> &UnitCube {
        &self.cube
    }
    fn make_scratch(&self) -> FieldScratch {
        self.field.scratch()
    }
    fn occ_res(&self) -> usize {
        self.occ.res
    }
    fn occupied(&self, c: usize) -> bool {
        self.occ.occ[c]
    }
    fn query(&self, x: &[f32; 3], s: &mut FieldScratch) -> (f32, [f32; 3]) {
        self.field.query(x, s)
    }
}

/// What the progress callback sees after each step.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Steps done.
    pub step: usize,
    /// Steps in total.
    pub steps: usize,
    /// Mean loss of the step's batch.
    pub loss: f32,
    /// PSNR (dB) of the batch's colours.
    pub psnr: f32,
    /// Mean evaluated samples per ray.
    pub samples_per_ray: f32,
    /// Occupied cells.
    pub occupied: usize,
}

/// A summary of a finished training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainReport {
    /// Steps run.
    pub steps: usize,
    /// Wall time, seconds.
    pub seconds: f64,
    /// Mean batch PSNR over the last 5 % of steps, dB.
    pub final_batch_psnr: f32,
    /// Mean samples per ray over the last 5 % of steps.
    pub samples_per_ray: f32,
}

#[derive(Clone, Copy)]
struct RaySample {
    view: u32,
    px: u32,
    py: u32,
    jitter: f32,
}

struct ChunkOut {
    xs: Vec<[f32; 3]>,
    d_enc: Vec<f32>,
    mlp_grad: Vec<f32>,
    loss: f64,
    sse_rgb: f64,
}

/// Trains a field on `views` of an object with axis-aligned bounds `aabb_min..aabb_max` (metres, object frame).
/// `progress` is called after every step.
pub fn train(
    views: &[TrainView],
    aabb_min: [f64; 3],
    aabb_max: [f64; 3],
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(&Progress),
) -> Result<(NerfModel, TrainReport), NerfError> {
    let start = std::time::Instant::now();
    if views.is_empty() {
        return Err(NerfError::BadInput("no training views".into()));
    }
    if let Some(i) = views.iter().position(|v| !v.is_consistent()) {
        return Err(NerfError::BadInput(format!(
            "view {i}: array sizes do not match its image size"
        )));
    }
    if cfg.rays_per_step == 0 || cfg.chunk_rays == 0 || cfg.occ_res == 0 {
        return Err(NerfError::BadInput(
            "rays_per_step, chunk_rays and occ_res must be > 0".into(),
        ));
    }
    let cube = UnitCube::from_aabb(aabb_min, aabb_max, cfg.pad);
    let rects: Vec<(u32, Rect)> = views
        .iter()
        .enumerate()
        .filter_map(|(i, v)| v.mask_rect(cfg.margin_px).map(|r| (i as u32, r)))
        .collect();
    if rects.is_empty() {
        return Err(NerfError::BadInput("every mask is empty".into()));
    }
    let casters: Vec<RayCaster> = views
        .iter()
        .map(|v| RayCaster::new(&v.k, &v.t_cam_obj, &cube))
        .collect();
    let mut occ = OccupancyGrid::full(cfg.occ_res);
    occ.carve_with_masks(views, &cube);
    if let Some(d) = cfg.depth_shell {
        occ.restrict_to_depth_shell(views, &cube, d);
    }
    let mut model = NerfModel {
        cube,
        field: Field::new(cfg.hash, &cfg.hidden, cfg.seed),
        occ,
        march: cfg.march,
    };
    let mut adam_enc = Adam::new(model.field.enc.n_params(), cfg.lr, 0.0);
    let mut adam_mlp = Adam::new(model.field.mlp.n_params(), cfg.lr, cfg.mlp_weight_decay);
    let mut grad_enc = vec![0.0f32; model.field.enc.n_params()];
    let mut rng = Rng::new(cfg.seed ^ 0xA5A5);
    let tail = (cfg.steps / 20).max(1);
    let (mut tail_psnr, mut tail_spr) = (0.0f64, 0.0f64);
    for step in 0..cfg.steps {
        let frac = step as f32 / cfg.steps.max(1) as f32;
        let lr = cfg.lr * cfg.lr_final_frac.powf(frac);
        adam_enc.lr = lr;
        adam_mlp.lr = lr;
        let batch: Vec<RaySample> = (0..cfg.rays_per_step)
            .map(|_| {
                let (vi, r) = rects[rng.below(rects.len())];
                RaySample {
                    view: vi,
                    px: r.x + rng.below(r.width as usize) as u32,
                    py: r.y + rng.below(r.height as usize) as u32,
                    jitter: rng.uniform() as f32,
                }
            })
            .collect();
        let scale = 1.0 / cfg.rays_per_step as f32;
        let lambda_sight = cfg.lambda_sight * (step as f32 / cfg.sight_warmup.max(1) as f32).min(1.0);
        let outs: Vec<ChunkOut> = batch
            .par_chunks(cfg.chunk_rays)
            .map(|rays| process_chunk(&model, views, &casters, rays, cfg, scale, lambda_sight))
            .collect();
        let mut mlp_grad = vec![0.0f32; model.field.mlp.n_params()];
        let (mut loss, mut sse) = (0.0f64, 0.0f64);
        let n_samples: usize = outs.iter().map(|o| o.xs.len()).sum();
        let mut xs = Vec::with_capacity(n_samples);
        let mut d_enc = Vec::with_capacity(n_samples * model.field.enc.out_dim());
        for o in outs {
            for (g, v) in mlp_grad.iter_mut().zip(&o.mlp_grad) {
                *g += v;
            }
            loss += o.loss;
            sse += o.sse_rgb;
            xs.extend_from_slice(&o.xs);
            d_enc.extend_from_slice(&o.d_enc);
        }
        grad_enc
            .par_chunks_mut(1 << 14)
            .for_each(|c| c.iter_mut().for_each(|v| *v = 0.0));
        model.field.enc.accumulate_grad(&xs, &d_enc, &mut grad_enc);
        adam_enc.step(&mut model.field.enc.params, &grad_enc);
        adam_mlp.step(&mut model.field.mlp.params, &mlp_grad);
        if step + 1 >= cfg.occ_warmup && (step + 1) % cfg.occ_update_every.max(1) == 0 {
            let seed = cfg.seed ^ (step as u64).wrapping_mul(0x2545_F491_4F6C_DD1D);
            model
                .occ
                .update(&model.field, cfg.march.step, cfg.occ_threshold, 0.95, 2, seed);
            // Nothing occupied: no ray has a sample any more and the field can never recover.
            if model.occ.n_occupied() == 0 {
                return Err(NerfError::BadInput(format!(
                    "training collapsed at step {}: the density vanished everywhere, no occupied cell is left \
                     (seen with the master chef can at the default line-of-sight weight; train it with a smaller \
                     one, e.g. --config '{{\"lambda_sight\": 300}}')",
                    step + 1
                )));
            }
        }
        let n = cfg.rays_per_step as f64;
        let mse = sse / (3.0 * n);
        let p = Progress {
            step: step + 1,
            steps: cfg.steps,
            loss: (loss / n) as f32,
            psnr: (-10.0 * mse.max(1e-12).log10()) as f32,
            samples_per_ray: (n_samples as f64 / n) as f32,
            occupied: model.occ.n_occupied(),
        };
        if step + tail >= cfg.steps {
            tail_psnr += p.psnr as f64;
            tail_spr += p.samples_per_ray as f64;
        }
        progress(&p);
    }
    let n_tail = tail.min(cfg.steps).max(1) as f64;
    let report = TrainReport {
        steps: cfg.steps,
        seconds: start.elapsed().as_secs_f64(),
        final_batch_psnr: (tail_psnr / n_tail) as f32,
        samples_per_ray: (tail_spr / n_tail) as f32,
    };
    Ok((model, report))
}

/// Per-ray sample record for the backward pass.
struct Sample {
    z_u: f32,
    sigma: f32,
    raw_s: f32,
    alpha: f32,
    t: f32,
    c: [f32; 3],
}

fn process_chunk(
    model: &NerfModel,
    views: &[TrainView],
    casters: &[RayCaster],
    rays: &[RaySample],
    cfg: &TrainConfig,
    scale: f32,
    lambda_sight: f32,
) -> ChunkOut {
    let field = &model.field;
    let dim = field.enc.out_dim();
    let alen = field.mlp.act_len();
    let width = field.mlp.sizes().iter().copied().max().unwrap_or(1);
    let mut s = field.scratch();
    let mut scratch = vec![0.0f32; 2 * width];
    let mut out = ChunkOut {
        xs: Vec::new(),
        d_enc: Vec::new(),
        mlp_grad: vec![0.0; field.mlp.n_params()],
        loss: 0.0,
        sse_rgb: 0.0,
    };
    let (mut samples, mut encs, mut acts, mut xs) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let step = model.march.step;
    let inv_side = (1.0 / model.cube.side) as f32;
    let occ = &model.occ;
    for r in rays {
        let view = &views[r.view as usize];
        let ray = casters[r.view as usize].ray(r.px as f64, r.py as f64);
        samples.clear();
        encs.clear();
        acts.clear();
        xs.clear();
        let mut t = 1.0f32;
        march(
            &ray,
            occ.res,
            |c| (!occ.occ[c]) as u32,
            &model.march,
            r.jitter,
            |z, x| {
                let raw = field.raw(&x, &mut s);
                let sigma = density(raw[0]);
                let alpha = 1.0 - (-sigma * step).exp();
                samples.push(Sample {
                    z_u: z * inv_side,
                    sigma,
                    raw_s: raw[0],
                    alpha,
                    t,
                    c: [sigmoid(raw[1]), sigmoid(raw[2]), sigmoid(raw[3])],
                });
                encs.extend_from_slice(&s.enc);
                acts.extend_from_slice(&s.acts);
                xs.push(x);
                t *= 1.0 - alpha;
                t >= model.march.t_stop
            },
        );
        // Forward sums.
        let (mut c_sum, mut a_sum, mut z_sum) = ([0.0f32; 3], 0.0f32, 0.0f32);
        for sm in &samples {
            let w = sm.t * sm.alpha;
            for d in 0..3 {
                c_sum[d] += w * sm.c[d];
            }
            a_sum += w;
            z_sum += w * sm.z_u;
        }
        let pix = r.py as usize * view.width() + r.px as usize;
        let gt = [0, 1, 2].map(|d| view.rgb[3 * pix + d] as f32 / 255.0);
        let m = view.mask[pix] as f32 / 255.0;
        let z_gt = view.depth.as_ref().map(|d| d[pix]).filter(|z| *z > 0.0);
        let mut loss = 0.0f32;
        let mut g_c = [0.0f32; 3];
        for d in 0..3 {
            let e = c_sum[d] - gt[d];
            out.sse_rgb += (e * e) as f64;
            loss += e * e / 3.0;
            g_c[d] = 2.0 * e / 3.0 * scale;
        }
        let ea = a_sum - m;
        loss += cfg.lambda_opacity * ea * ea;
        let g_a = 2.0 * cfg.lambda_opacity * ea * scale;
        let mut g_z = 0.0f32;
        if let (Some(zg), true) = (z_gt, cfg.lambda_depth > 0.0) {
            let ez = z_sum - zg * inv_side;
            loss += cfg.lambda_depth * ez * ez;
            g_z = 2.0 * cfg.lambda_depth * ez * scale;
        }
        // line of sight: Σ w_k (z_k − Ẑ)², linear in the weights with per-sample value (z_k − Ẑ)²
        let (mut g_s, mut z_s) = (0.0f32, 0.0f32);
        if let (Some(zg), true) = (z_gt, lambda_sight > 0.0) {
            z_s = zg * inv_side;
            let spread: f32 = samples.iter().map(|sm| sm.t * sm.alpha * (sm.z_u - z_s).powi(2)).sum();
            loss += lambda_sight * spread;
            g_s = lambda_sight * scale;
        }
        out.loss += loss as f64;
        if samples.is_empty() {
            continue;
        }
        // Backward through compositing.
        let e_of = |sm: &Sample| {
            g_c[0] * sm.c[0] + g_c[1] * sm.c[1] + g_c[2] * sm.c[2] + g_a + g_z * sm.z_u + g_s * (sm.z_u - z_s).powi(2)
        };
        let s_tot: f32 = samples.iter().map(|sm| sm.t * sm.alpha * e_of(sm)).sum();
        let mut prefix = 0.0f32;
        let base = out.d_enc.len();
        out.d_enc.resize(base + samples.len() * dim, 0.0);
        for (k, sm) in samples.iter().enumerate() {
            let w = sm.t * sm.alpha;
            let e = e_of(sm);
            prefix += w * e;
            let d_sigma = step * (sm.t * (1.0 - sm.alpha) * e - (s_tot - prefix));
            let d_s = if sm.raw_s < S_MAX { d_sigma * sm.sigma } else { 0.0 };
            let d_out = [
                d_s,
                w * g_c[0] * sm.c[0] * (1.0 - sm.c[0]),
                w * g_c[1] * sm.c[1] * (1.0 - sm.c[1]),
                w * g_c[2] * sm.c[2] * (1.0 - sm.c[2]),
            ];
            field.mlp.backward(
                &encs[k * dim..(k + 1) * dim],
                &acts[k * alen..(k + 1) * alen],
                &d_out,
                &mut out.mlp_grad,
                Some(&mut out.d_enc[base + k * dim..base + (k + 1) * dim]),
                &mut scratch,
            );
        }
        out.xs.extend_from_slice(&xs);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nerf::{metrics, render::render, synthetic};

    /// Trains the tiny box scene (used by several tests; about 20 s in the dev profile on 2 cores).
    pub(crate) fn train_box() -> (NerfModel, TrainReport, Vec<TrainView>) {
        let train_views = synthetic::views(32, 64, 0.35, 0.0);
        let half = synthetic::HALF;
        let (model, report) =
            train(&train_views, half.map(|h| -h), half, &TrainConfig::tiny(), &mut |_| {}).expect("training runs");
        (model, report, synthetic::views(4, 64, 0.35, 0.37))
    }

    /// PSNR of `model` on `views` within each view's mask box (grown by 4 px).
    pub(crate) fn heldout_psnr<R: Radiance>(model: &R, views: &[TrainView], march: &MarchParams) -> f64 {
        let mut sum = 0.0;
        for v in views {
            let crop = v.mask_rect(4).expect("object visible");
            let r = render(model, &v.k, &v.t_cam_obj, crop, march);
            let truth: Vec<[f32; 3]> = (0..crop.area())
                .map(|i| {
                    let (x, y) = (
                        crop.x as usize + i % crop.width as usize,
                        crop.y as usize + i / crop.width as usize,
                    );
                    let p = 3 * (y * v.width() + x);
                    [0, 1, 2].map(|d| v.rgb[p + d] as f32 / 255.0)
                })
                .collect();
            sum += metrics::psnr(&r.rgb, &truth);
        }
        sum / views.len() as f64
    }

    /// The one test that trains the box (≈ 20–40 s in the dev profile): training quality, then the bake, the
    /// points and the asset round trip of that same model (nextest runs each test in its own process, so a
    /// shared trained model would be trained once per test).
    #[test]
    fn box_trains_to_25_db_then_bakes_lifts_points_and_round_trips() {
        use crate::nerf::{BakeConfig, BakedGrid, ObjectAsset, PointsConfig};
        let t = std::time::Instant::now();
        let (model, report, test_views) = train_box();
        let psnr = heldout_psnr(&model, &test_views, &model.march);
        let t_train = t.elapsed().as_secs_f64();
        // Bake and compare baked vs hash-grid renders of the held-out views (full mask boxes).
        // Bricks of 4 over the 32³ occupancy: fine resolution 128 = the hash grid's finest level.
        let baked = BakedGrid::bake(
            &model,
            &BakeConfig {
                brick: 4,
                ..BakeConfig::default()
            },
        );
        assert_eq!(
            baked.march.step,
            model.march.step / 2.0,
            "the default bake marches at half the step"
        );
        let mut agree = 0.0;
        for v in &test_views {
            let crop = v.mask_rect(4).unwrap();
            // the hash grid marched with the baked grid's step: what the bake itself loses
            let a = render(&model, &v.k, &v.t_cam_obj, crop, &baked.march);
            let b = baked.render(&v.k, &v.t_cam_obj, crop);
            agree += metrics::psnr(&b.rgb, &a.rgb) / test_views.len() as f64;
        }
        let baked_psnr = heldout_psnr(&baked, &test_views, &baked.march);
        eprintln!(
            "box: held-out PSNR {psnr:.2} dB (baked {baked_psnr:.2} dB), baked vs hash {agree:.2} dB, \
             batch PSNR {:.2} dB, {:.1} samples/ray, {} bricks, train {:.1} s, total to here {t_train:.1} s",
            report.final_batch_psnr,
            report.samples_per_ray,
            baked.n_bricks(),
            report.seconds,
        );
        assert!(psnr >= 25.0, "held-out PSNR {psnr:.2} dB < 25 dB");
        assert!(agree >= 35.0, "baked vs hash-grid renders agree to only {agree:.2} dB");
        // Points: on the box surface (within 2 mm), spread, with outward normals.
        let train_views = synthetic::views(32, 64, 0.35, 0.0);
        let cfg = PointsConfig {
            n_points: 300,
            ..PointsConfig::default()
        };
        let pts = crate::nerf::points::select_points(&baked, &train_views, &cfg);
        assert!(pts.points.len() >= 250, "only {} points", pts.points.len());
        let h = synthetic::HALF;
        let mut good_normals = 0;
        // Each point's distance to the nearest face of the box, sorted.
        let offsets = |pts: &crate::nerf::ObjectPoints| {
            let mut d: Vec<f64> = pts
                .points
                .iter()
                .map(|p| (0..3).map(|a| (p[a].abs() - h[a]).abs()).fold(f64::INFINITY, f64::min))
                .collect();
            d.sort_by(|a, b| a.total_cmp(b));
            d
        };
        let dists = offsets(&pts);
        let (p90, max) = (dists[dists.len() * 9 / 10], dists[dists.len() - 1]);
        eprintln!(
            "box points: {} , off-surface median {:.2} mm, p90 {:.2} mm, max {:.2} mm",
            dists.len(),
            1e3 * dists[dists.len() / 2],
            1e3 * p90,
            1e3 * max
        );
        // A pixel of these 64×64 views covers about 3 mm of the box.
        assert!(
            p90 < 0.0015 && max < 0.003,
            "points too far off the box: p90 {p90} m, max {max} m"
        );
        // Lifted with the views' exact depth, the points sit on the surface; with the NeRF's mean termination
        // depth they sit farther off (behind it along the view rays).
        let off_median = |pts: &crate::nerf::ObjectPoints| {
            let d = offsets(pts);
            d[d.len() / 2]
        };
        let nerf_lifted = crate::nerf::points::select_points(
            &baked,
            &train_views,
            &PointsConfig {
                lift_with_view_depth: false,
                ..cfg
            },
        );
        let (with_view, with_nerf) = (off_median(&pts), off_median(&nerf_lifted));
        eprintln!(
            "box points off-surface median: {:.3} mm lifted with the views' depth, {:.3} mm with the NeRF's",
            1e3 * with_view,
            1e3 * with_nerf
        );
        assert!(with_view < 2e-4, "view-depth points {with_view} m off the box (median)");
        assert!(
            with_view < with_nerf,
            "view depth {with_view} m not closer than NeRF depth {with_nerf} m"
        );
        for (p, n) in pts.points.iter().zip(&pts.normals) {
            assert!(
                (0..3).all(|a| p[a].abs() <= h[a] + 0.003),
                "point {p:?} is outside the box"
            );
            let a = (0..3).fold(0, |b, a| {
                if (p[a].abs() - h[a]).abs() < (p[b].abs() - h[b]).abs() {
                    a
                } else {
                    b
                }
            });
            good_normals += (n[a] * p[a].signum() > 0.7) as usize;
        }
        assert!(
            good_normals * 10 >= pts.points.len() * 8,
            "{good_normals}/{} normals point outward",
            pts.points.len()
        );
        let diam = pts.diameter();
        let true_diam = 2.0 * (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt();
        assert!(
            diam <= true_diam + 0.003 && diam > 0.8 * true_diam,
            "diameter {diam} vs {true_diam}"
        );
        // Asset round trip.
        let dir = tempfile::tempdir().unwrap();
        let mut manifest = crate::nerf::asset::tests::manifest_for(&model, &report, diam);
        // the manifest records the bake this grid was made with (the load checks that they agree)
        manifest.bake_config.brick = baked.brick;
        let asset = ObjectAsset {
            manifest,
            model,
            baked,
            points: pts,
        };
        asset.save(dir.path()).unwrap();
        let t_load = std::time::Instant::now();
        let back = ObjectAsset::load(dir.path()).unwrap();
        assert!(t_load.elapsed().as_secs_f64() < 1.0);
        assert!(back.manifest == asset.manifest, "manifest differs after the round trip");
        assert!(back.baked == asset.baked, "baked differs after the round trip");
        assert!(back.points == asset.points, "points differs after the round trip");
        assert!(
            back.model.field.enc.params == asset.model.field.enc.params,
            "enc params differ"
        );
        assert!(
            back.model.field.mlp.params == asset.model.field.mlp.params,
            "mlp params differ"
        );
        assert!(back.model.occ.occ == asset.model.occ.occ, "occupancy differs");
        let v = &test_views[0];
        let crop = v.mask_rect(0).unwrap();
        let a = render(&asset.model, &v.k, &v.t_cam_obj, crop, &asset.model.march);
        let b = render(&back.model, &v.k, &v.t_cam_obj, crop, &back.model.march);
        assert!(a.rgb == b.rgb, "renders differ after the round trip");
    }

    /// The loss gradient w.r.t. the MLP parameters (the density and colour heads are in its last layer) against
    /// central differences of the loss, over rays that hit the box: with the colour, opacity and depth terms,
    /// and with the line-of-sight term dominating.
    #[test]
    fn loss_gradients_match_finite_differences_with_and_without_the_line_of_sight_term() {
        let views = synthetic::views(4, 32, 0.35, 0.0);
        let half = synthetic::HALF;
        let cfg = TrainConfig {
            steps: 60,
            rays_per_step: 512,
            chunk_rays: 64,
            ..TrainConfig::tiny()
        };
        let (model, _) = train(&views, half.map(|h| -h), half, &cfg, &mut |_| {}).unwrap();
        let casters: Vec<RayCaster> = views
            .iter()
            .map(|v| RayCaster::new(&v.k, &v.t_cam_obj, &model.cube))
            .collect();
        // rays through the middle of view 0, where the box is
        let rays: Vec<RaySample> = (0..48)
            .map(|i| RaySample {
                view: 0,
                px: 10 + (i % 8) * 2,
                py: 10 + (i / 8) * 2,
                jitter: 0.1 + 0.8 * ((i * 7) % 11) as f32 / 11.0,
            })
            .collect();
        let depth = views[0].depth.as_ref().unwrap();
        assert!(
            rays.iter().all(|r| depth[r.py as usize * 32 + r.px as usize] > 0.0),
            "a test ray misses the box"
        );
        for lambda_sight in [0.0f32, 1000.0] {
            let loss_at = |m: &NerfModel| process_chunk(m, &views, &casters, &rays, &cfg, 1.0, lambda_sight).loss;
            let out = process_chunk(&model, &views, &casters, &rays, &cfg, 1.0, lambda_sight);
            // the parameters with the largest gradients
            let mut idx: Vec<usize> = (0..out.mlp_grad.len()).collect();
            idx.sort_by(|a, b| out.mlp_grad[*b].abs().total_cmp(&out.mlp_grad[*a].abs()));
            for &i in &idx[..6] {
                let eps = 1e-3f32;
                let mut plus = model.clone();
                plus.field.mlp.params[i] += eps;
                let mut minus = model.clone();
                minus.field.mlp.params[i] -= eps;
                let fd = (loss_at(&plus) - loss_at(&minus)) / (2.0 * eps as f64);
                let an = out.mlp_grad[i] as f64;
                assert!(
                    (fd - an).abs() <= 2e-2 * an.abs().max(1e-3),
                    "λ_S {lambda_sight}, parameter {i}: analytic {an:.6e}, central differences {fd:.6e}"
                );
            }
        }
    }

    #[test]
    fn a_training_whose_occupancy_empties_stops_with_an_error() {
        // A threshold no density reaches empties the grid at the first update: the field could never recover,
        // so training must say so instead of writing an empty asset.
        let v = synthetic::views(4, 32, 0.35, 0.0);
        let cfg = TrainConfig {
            steps: 40,
            rays_per_step: 256,
            chunk_rays: 32,
            occ_warmup: 16,
            occ_update_every: 16,
            occ_threshold: 1e9,
            ..TrainConfig::tiny()
        };
        let half = synthetic::HALF;
        let e = train(&v, half.map(|h| -h), half, &cfg, &mut |_| {})
            .err()
            .expect("collapse");
        assert!(e.to_string().contains("collapsed at step 16"), "{e}");
        // The same training with the usual threshold runs through.
        let ok = TrainConfig {
            occ_threshold: TrainConfig::tiny().occ_threshold,
            ..cfg
        };
        assert!(train(&v, half.map(|h| -h), half, &ok, &mut |_| {}).is_ok());
    }

    #[test]
    fn training_is_deterministic_for_a_seed() {
        let v = synthetic::views(6, 32, 0.35, 0.0);
        let cfg = TrainConfig {
            steps: 12,
            rays_per_step: 256,
            chunk_rays: 32,
            ..TrainConfig::tiny()
        };
        let half = synthetic::HALF;
        let (a, _) = train(&v, half.map(|h| -h), half, &cfg, &mut |_| {}).unwrap();
        let (b, _) = train(&v, half.map(|h| -h), half, &cfg, &mut |_| {}).unwrap();
        assert!(
            a.field.enc.params == b.field.enc.params,
            "hash params differ between runs"
        );
        assert!(
            a.field.mlp.params == b.field.mlp.params,
            "mlp params differ between runs"
        );
        let c = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| train(&v, half.map(|h| -h), half, &cfg, &mut |_| {}).unwrap().0);
        assert!(
            a.field.enc.params == c.field.enc.params,
            "thread count changed the result"
        );
    }

    #[test]
    fn bad_input_is_an_error() {
        let half = synthetic::HALF;
        assert!(train(&[], half.map(|h| -h), half, &TrainConfig::tiny(), &mut |_| {}).is_err());
        let mut v = synthetic::views(1, 16, 0.35, 0.0);
        v[0].mask.pop();
        assert!(matches!(
            train(&v, half.map(|h| -h), half, &TrainConfig::tiny(), &mut |_| {}),
            Err(NerfError::BadInput(_))
        ));
    }
}
