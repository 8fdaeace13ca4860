//! Diagnostic: how well does a template, rendered at the ground-truth pose, line up with a frame? For each template
//! (NeRF asset, textured mesh) it prints the silhouette IoU against the frame's label image, the depth offset
//! against the frame's depth, and the 2-D similarity warp (shift, scale, rotation, with a gain and bias) that best
//! maps the render's grey image onto the frame's and onto the other template's. A template whose render is shifted
//! or scaled against the frame at the GT pulls the tracker off the GT by that much.
//!
//! `cargo run --release --example template_at_gt -- DATASET VIDEO FRAME OBJECT [ASSETS] [YCB_ROOT]`; the
//! subcommands `views` (refinement from the GT of an asset's held-out views, NeRF and mesh renders crossed with
//! NeRF and mesh points) and `exact-depth` (RGB-D from the GT with sensor and with exact depth) are described at
//! their functions. Measurements made with it are in `results/basin_notes.md`.

use anyhow::{bail, Context};
use datasets::root::YcbRoot;
use datasets::sequence::{Sequence, YcbVideoSequence};
use harness::pixtrack::{PixTrackConfig, PixTrackMethod, Template};
use harness::run::{Method, Mode};
use std::path::PathBuf;

/// A full-image grey map (row-major) with a validity mask.
struct Grey {
    w: usize,
    h: usize,
    v: Vec<f64>,
    mask: Vec<bool>,
}

impl Grey {
    fn at(&self, x: f64, y: f64) -> Option<(f64, f64, f64)> {
        if x < 1.0 || y < 1.0 || x >= (self.w - 2) as f64 || y >= (self.h - 2) as f64 {
            return None;
        }
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let g = |x: usize, y: usize| self.v[y * self.w + x];
        let v = (1.0 - fy) * ((1.0 - fx) * g(x0, y0) + fx * g(x0 + 1, y0))
            + fy * ((1.0 - fx) * g(x0, y0 + 1) + fx * g(x0 + 1, y0 + 1));
        let dx = (1.0 - fy) * (g(x0 + 1, y0) - g(x0, y0)) + fy * (g(x0 + 1, y0 + 1) - g(x0, y0 + 1));
        let dy = (1.0 - fx) * (g(x0, y0 + 1) - g(x0, y0)) + fx * (g(x0 + 1, y0 + 1) - g(x0 + 1, y0));
        Some((v, dx, dy))
    }
}

fn blur(g: &mut Grey, sigma: f64) {
    let r = (3.0 * sigma).ceil() as isize;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f64 = k.iter().sum();
    let k: Vec<f64> = k.iter().map(|x| x / s).collect();
    for pass in 0..2 {
        let src = g.v.clone();
        for y in 0..g.h {
            for x in 0..g.w {
                let mut acc = 0.0;
                for (i, kv) in k.iter().enumerate() {
                    let o = i as isize - r;
                    let (xx, yy) = if pass == 0 {
                        (x as isize + o, y as isize)
                    } else {
                        (x as isize, y as isize + o)
                    };
                    let xx = xx.clamp(0, g.w as isize - 1) as usize;
                    let yy = yy.clamp(0, g.h as isize - 1) as usize;
                    acc += kv * src[yy * g.w + xx];
                }
                g.v[y * g.w + x] = acc;
            }
        }
    }
}

fn erode(mask: &[bool], w: usize, h: usize, r: usize) -> Vec<bool> {
    let mut out = vec![false; mask.len()];
    for y in r..h.saturating_sub(r) {
        for x in r..w.saturating_sub(r) {
            out[y * w + x] = (y - r..=y + r).all(|yy| (x - r..=x + r).all(|xx| mask[yy * w + xx]));
        }
    }
    out
}

/// Warp p = (dx, dy, s, θ, gain, bias) so that `a(x) ≈ gain·b(c + (1+s)R(θ)(x − c) + d) + bias` over the pixels
/// where `use_px`; Gauss–Newton.
fn similarity(a: &Grey, b: &Grey, use_px: &[bool]) -> [f64; 6] {
    let idx: Vec<usize> = (0..use_px.len()).filter(|&i| use_px[i]).collect();
    let n = idx.len() as f64;
    let c = idx.iter().fold((0.0, 0.0), |acc, &i| {
        (acc.0 + (i % a.w) as f64, acc.1 + (i / a.w) as f64)
    });
    let c = (c.0 / n, c.1 / n);
    let mut p: [f64; 6] = [0.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    for _ in 0..30 {
        let mut h = nalgebra::Matrix6::<f64>::zeros();
        let mut g = nalgebra::Vector6::<f64>::zeros();
        let (co, si) = (p[3].cos(), p[3].sin());
        for &i in &idx {
            let (x, y) = ((i % a.w) as f64 - c.0, (i / a.w) as f64 - c.1);
            let wx = c.0 + (1.0 + p[2]) * (co * x - si * y) + p[0];
            let wy = c.1 + (1.0 + p[2]) * (si * x + co * y) + p[1];
            let Some((bv, bx, by)) = b.at(wx, wy) else { continue };
            let r = p[4] * bv + p[5] - a.v[i];
            let (gx, gy) = (p[4] * bx, p[4] * by);
            let j = nalgebra::Vector6::new(gx, gy, gx * x + gy * y, -gx * y + gy * x, bv, 1.0);
            h += j * j.transpose();
            g += j * r;
        }
        let Some(step) = h.cholesky().map(|ch| ch.solve(&(-g))) else {
            break;
        };
        for k in 0..6 {
            p[k] += step[k];
        }
        if step.fixed_rows::<2>(0).norm() < 1e-5 {
            break;
        }
    }
    p
}

/// `views VIEWS_DIR OBJECT N [ASSETS] [YCB_ROOT]`: refine from the GT of the first N views of a views folder (the
/// NeRF's own kind of data: same renderer, same lighting) and print the median pose error per template and mode.
fn views(a: &[String]) -> anyhow::Result<()> {
    let dir = PathBuf::from(&a[0]);
    let object = &a[1];
    let n: usize = a[2].parse()?;
    let assets = PathBuf::from(a.get(3).map(String::as_str).unwrap_or("work/objects"));
    let root = YcbRoot::discover(a.get(4).map(|s| std::path::Path::new(s.as_str())))?;
    let set = datasets::views::ViewSet::open(&dir)?;
    let cfg_of = |t| PixTrackConfig {
        template: t,
        assets: assets.clone(),
        cache: None,
        ..Default::default()
    };
    let method = PixTrackMethod::new(root.models_dir(), root.model_frames()?, cfg_of(Template::Nerf));
    let combos = [
        (Template::Nerf, Template::Nerf),
        (Template::Nerf, Template::Mesh),
        (Template::Mesh, Template::Mesh),
        (Template::Mesh, Template::Nerf),
    ];
    for (t, tp) in combos {
        for mode in [Mode::Rgb, Mode::Rgbd] {
            let (renderer, _) = method.template(object, &cfg_of(t), mode)?;
            let (_, points) = method.template(object, &cfg_of(tp), mode)?;
            let tracker = harness::pixtrack::PixTrack::new(renderer, points, &cfg_of(t), mode);
            let (mut dr, mut dt, mut along) = (Vec::new(), Vec::new(), Vec::new());
            // the error in the object frame (`T_gt⁻¹ · T_est`): a rigid offset of the template shows as a mean
            // that is large against the spread
            let (mut obj_w, mut obj_t) = (Vec::new(), Vec::new());
            for i in 0..n.min(set.len()) {
                let gt = set.pose(i);
                let frame = set.frame(i)?;
                let q = tracker.query(&frame);
                let r = tracker.refine_from(&q, &gt)?;
                dr.push(harness::metrics::rotation_error_deg(&r.pose, &gt));
                dt.push(harness::metrics::translation_error_m(&r.pose, &gt) * 1000.0);
                // signed error along the GT's viewing ray, relative to the distance (+ = too far)
                let dist_mm = gt.translation.vector.norm() * 1000.0;
                along.push(harness::metrics::ray_errors(&r.pose, &gt).along_ray_mm / dist_mm * 100.0);
                let e = gt.inverse() * r.pose;
                obj_w.push(e.rotation.scaled_axis().map(f64::to_degrees));
                obj_t.push(e.translation.vector * 1000.0);
            }
            let mean_sd = |v: &[nalgebra::Vector3<f64>]| {
                let m = v.iter().sum::<nalgebra::Vector3<f64>>() / v.len().max(1) as f64;
                let sd = (v
                    .iter()
                    .map(|x| (x - m).component_mul(&(x - m)))
                    .sum::<nalgebra::Vector3<f64>>()
                    / v.len().max(1) as f64)
                    .map(f64::sqrt);
                (m, sd)
            };
            let ((wm, ws), (tm, ts)) = (mean_sd(&obj_w), mean_sd(&obj_t));
            dr.sort_by(|a, b| a.total_cmp(b));
            dt.sort_by(|a, b| a.total_cmp(b));
            along.sort_by(|a, b| a.total_cmp(b));
            println!(
                "render {t:?} points {tp:?} {mode:?}: from the GT of {} views, median Δr {:.3}° (max {:.3}), median Δt {:.3} mm (max {:.3}), median along the ray {:+.3} % of the distance",
                dr.len(),
                dr[dr.len() / 2],
                dr[dr.len() - 1],
                dt[dt.len() / 2],
                dt[dt.len() - 1],
                along[along.len() / 2]
            );
            println!(
                "    object-frame error, mean ± sd per axis: rotation ({:+.3} ± {:.3}, {:+.3} ± {:.3}, {:+.3} ± {:.3})°, translation ({:+.2} ± {:.2}, {:+.2} ± {:.2}, {:+.2} ± {:.2}) mm",
                wm.x, ws.x, wm.y, ws.y, wm.z, ws.z, tm.x, ts.x, tm.y, ts.y, tm.z, ts.z
            );
        }
    }
    Ok(())
}

/// `exact-depth DATASET VIDEO FRAME OBJECT [ASSETS] [YCB_ROOT]`: RGB-D refinement from the GT of a twin frame with
/// its sensor depth, then with the object's pixels given the mesh's exact z-depth instead (what the depth term
/// reaches without sensor noise).
fn exact_depth(a: &[String]) -> anyhow::Result<()> {
    let TwinCase {
        assets,
        root,
        object,
        class_id,
        frame,
        gt,
    } = TwinCase::load(a)?;
    let object = &object;
    let cfg_of = |t| PixTrackConfig {
        template: t,
        assets: assets.clone(),
        cache: None,
        ..Default::default()
    };
    let mesh = method_for(&root, &cfg_of(Template::Mesh))?.tracker(object, Mode::Rgbd)?;
    let view = mesh.renderer().render(&frame.intrinsics, &gt)?;
    let mut exact = frame.clone();
    let w = frame.color.width() as usize;
    let label = frame.label.as_ref().context("frame has no label image")?;
    let d = exact.depth.as_mut().context("frame has no depth")?;
    let [x0, y0] = view.crop_offset.map(|v| v as usize);
    let mut n = 0;
    for y in 0..view.depth.height {
        for x in 0..view.depth.width {
            let i = (y + y0) * w + x + x0;
            let z = view.depth.pixel(x, y)[0];
            if z > 0.0
                && view.opacity.pixel(x, y)[0] > 0.5
                && label.as_raw().get(i).map(|&l| l as u32) == Some(class_id)
            {
                d.data[i] = z;
                n += 1;
            }
        }
    }
    for t in [Template::Nerf, Template::Mesh] {
        let tracker = method_for(&root, &cfg_of(t))?.tracker(object, Mode::Rgbd)?;
        for (name, f) in [("sensor depth", &frame), ("exact depth", &exact)] {
            let q = tracker.query(f);
            let r = tracker.refine_from(&q, &gt)?;
            println!(
                "{t:?} RGB-D from the GT, {name} ({n} object pixels replaced): Δr {:.3}°, Δt {:.3} mm",
                harness::metrics::rotation_error_deg(&r.pose, &gt),
                harness::metrics::translation_error_m(&r.pose, &gt) * 1000.0
            );
        }
    }
    Ok(())
}

/// A twin frame, the object and its GT, from `DATASET VIDEO FRAME OBJECT [ASSETS] [YCB_ROOT]`.
struct TwinCase {
    assets: PathBuf,
    root: YcbRoot,
    object: String,
    class_id: u32,
    frame: datasets::sequence::Frame,
    gt: geometry::Pose,
}

impl TwinCase {
    fn load(a: &[String]) -> anyhow::Result<Self> {
        if a.len() < 4 {
            bail!("need DATASET VIDEO FRAME OBJECT [ASSETS] [YCB_ROOT]");
        }
        let (dataset, video, frame_no, object) = (PathBuf::from(&a[0]), &a[1], a[2].parse::<u32>()?, a[3].clone());
        let assets = PathBuf::from(a.get(4).map(String::as_str).unwrap_or("work/objects"));
        let root = YcbRoot::discover(a.get(5).map(|s| std::path::Path::new(s.as_str())))?;
        let class_id = root
            .classes()?
            .iter()
            .position(|c| *c == object)
            .context("unknown object")? as u32
            + 1;
        let frame = YcbVideoSequence::open(&dataset, video)?.frame(frame_no)?;
        let gt = frame
            .objects
            .iter()
            .find(|o| o.class_id == class_id)
            .context("object not in frame")?
            .t_cam_obj;
        Ok(TwinCase {
            assets,
            root,
            object,
            class_id,
            frame,
            gt,
        })
    }
}

fn method_for(root: &YcbRoot, cfg: &PixTrackConfig) -> anyhow::Result<PixTrackMethod> {
    Ok(PixTrackMethod::new(
        root.models_dir(),
        root.model_frames()?,
        cfg.clone(),
    ))
}

fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    if a.first().map(String::as_str) == Some("views") {
        return views(&a[1..]);
    }
    if a.first().map(String::as_str) == Some("exact-depth") {
        return exact_depth(&a[1..]);
    }
    let TwinCase {
        assets,
        root,
        object,
        class_id,
        frame,
        gt,
    } = TwinCase::load(&a)?;
    let object = &object;
    let (w, h) = (frame.color.width() as usize, frame.color.height() as usize);
    let label = frame.label.as_ref().context("frame has no label image")?;
    let lmask: Vec<bool> = label.as_raw().iter().map(|&l| l as u32 == class_id).collect();
    let depth = frame.depth.as_ref().context("frame has no depth")?;
    let mut frame_grey = Grey {
        w,
        h,
        v: frame
            .color
            .pixels()
            .map(|p| (p[0] as f64 + p[1] as f64 + p[2] as f64) / (3.0 * 255.0))
            .collect(),
        mask: lmask.clone(),
    };
    blur(&mut frame_grey, 1.0);
    let mut renders = Vec::new();
    for t in [Template::Nerf, Template::Mesh] {
        let cfg = PixTrackConfig {
            template: t,
            assets: assets.clone(),
            cache: None,
            ..Default::default()
        };
        let method = PixTrackMethod::new(root.models_dir(), root.model_frames()?, cfg);
        let tracker = method.tracker(object, Mode::Rgbd)?;
        let view = tracker.renderer().render(&frame.intrinsics, &gt)?;
        let mut g = Grey {
            w,
            h,
            v: vec![0.0; w * h],
            mask: vec![false; w * h],
        };
        let mut dz = Vec::new();
        let [x0, y0] = view.crop_offset.map(|v| v as usize);
        for y in 0..view.rgb.height {
            for x in 0..view.rgb.width {
                let (fx, fy) = (x + x0, y + y0);
                if fx >= w || fy >= h {
                    continue;
                }
                let i = fy * w + fx;
                let op = view.opacity.pixel(x, y)[0] as f64;
                let c = view.rgb.pixel(x, y);
                g.v[i] = (c[0] + c[1] + c[2]) as f64 / 3.0;
                g.mask[i] = op > 0.5;
                let (zr, zt) = (view.depth.pixel(x, y)[0] as f64, depth.data[i] as f64);
                if op > 0.99 && zr > 0.0 && zt > 0.0 && lmask[i] {
                    dz.push(zr - zt);
                }
            }
        }
        blur(&mut g, 1.0);
        let inter = g.mask.iter().zip(&lmask).filter(|(a, b)| **a && **b).count();
        let uni = g.mask.iter().zip(&lmask).filter(|(a, b)| **a || **b).count();
        dz.sort_by(|a, b| a.total_cmp(b));
        let med = dz.get(dz.len() / 2).copied().unwrap_or(f64::NAN);
        let area_ratio =
            (g.mask.iter().filter(|m| **m).count() as f64 / lmask.iter().filter(|m| **m).count() as f64).sqrt();
        let both: Vec<bool> = g.mask.iter().zip(&lmask).map(|(a, b)| *a && *b).collect();
        let interior = erode(&both, w, h, 3);
        let p = similarity(&frame_grey, &g, &interior);
        println!(
            "{t:?}: IoU {:.4}, sqrt(area ratio) {:.4}, depth render−frame median {:.2} mm ({} px); frame ≈ render warped by shift ({:.3}, {:.3}) px, scale {:+.4} %, rot {:+.4}°, gain {:.3}",
            inter as f64 / uni as f64,
            area_ratio,
            med * 1000.0,
            dz.len(),
            p[0],
            p[1],
            p[2] * 100.0,
            p[3].to_degrees(),
            p[4]
        );
        renders.push(g);
    }
    let both: Vec<bool> = renders[0]
        .mask
        .iter()
        .zip(&renders[1].mask)
        .map(|(a, b)| *a && *b)
        .collect();
    let interior = erode(&both, w, h, 3);
    let p = similarity(&renders[1], &renders[0], &interior);
    println!(
        "mesh ≈ nerf warped by shift ({:.3}, {:.3}) px, scale {:+.4} %, rot {:+.4}°, gain {:.3}",
        p[0],
        p[1],
        p[2] * 100.0,
        p[3].to_degrees(),
        p[4]
    );
    Ok(())
}
