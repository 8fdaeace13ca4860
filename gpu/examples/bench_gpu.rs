//! `make bench-gpu`: each stage of the GPU path against the CPU's on the same inputs, medians of interleaved
//! repetitions, written as a Markdown table (default `results/gpu.md`).
//!
//! Stages: the baked grid's reference render of an object crop, the gradient pyramid of that crop (the reference
//! features), the query levels over regions of the frame, and whole tracked frames (RGB-D and RGB, reference
//! cache off). Inputs: the synthetic box (its analytic baked grid, `gpu::synthetic`) on the demo's trajectory,
//! at 640×480 with the YCB-Video camera and at the demo's 320×240. Rows for the adapter `--device gpu` takes (here
//! Mesa's software Vulkan driver, lavapipe, which runs on the same CPU cores) and for a hardware GPU where there is
//! one; without one its rows say so.
//!
//! Usage: `cargo run --release -p gpu --example bench_gpu -- [--out results/gpu.md] [--reps N] [--frames N]`.

use std::time::Instant;

use geometry::{Intrinsics, Pose};
use gpu::synthetic::{box_grid, box_points};
use gpu::{Choice, GpuAccelerator, GpuGradientExtractor};
use harness::pixtrack::{PixTrack, PixTrackConfig, TemplateRenderer};
use harness::protocol::TrackStep;
use harness::run::Mode;
use tracker::align::{BakedGridRenderer, ReferenceRenderer};
use tracker::device::Accelerator;
use tracker::features::{FeatureExtractor, GradientConfig, GradientExtractor};
use tracker::lie::ChannelMap;
use tracker::nerf::BakedGrid;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Milliseconds of `f`.
fn ms(f: impl FnOnce()) -> f64 {
    let t = Instant::now();
    f();
    1000.0 * t.elapsed().as_secs_f64()
}

/// The YCB-Video camera at 640×480.
const YCB: Intrinsics = Intrinsics {
    fx: 1066.778,
    fy: 1067.487,
    cx: 312.9869,
    cy: 241.3109,
    width: 640,
    height: 480,
};

/// The box at the YCB-Video working distance (0.8 m) and nearer (0.5 m), turned.
fn poses() -> Vec<Pose> {
    [0.8, 0.5]
        .iter()
        .flat_map(|&z| {
            (0..4).map(move |i| {
                let t = i as f64;
                Pose::from_parts(
                    nalgebra::Translation3::new(0.01 * t, -0.01, z),
                    nalgebra::Rotation3::from_euler_angles(0.3 + 0.2 * t, 0.6 - 0.3 * t, 0.1 * t),
                )
            })
        })
        .collect()
}

/// The 640×480 frame of the box at `pose` over a textured background (the query image).
fn frame_rgb(pose: &Pose) -> ChannelMap {
    let v = tracker::nerf::synthetic::render_view(&YCB, pose);
    let (w, h) = (YCB.width as usize, YCB.height as usize);
    let mut m = ChannelMap::zeros(w, h, 3);
    for i in 0..w * h {
        let a = v.mask[i] as f32 / 255.0;
        for c in 0..3 {
            let bg = 0.4 + 0.2 * ((i % w) as f32 / 23.0 + c as f32).sin() * ((i / w) as f32 / 31.0).cos();
            m.data[3 * i + c] = a * v.rgb[3 * i + c] as f32 / 255.0 + (1.0 - a) * bg;
        }
    }
    m
}

struct Row {
    stage: String,
    size: String,
    cpu_ms: f64,
    dev: Vec<Option<f64>>,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut out = std::path::PathBuf::from("results/gpu.md");
    let (mut reps, mut frames) = (5usize, 40u32);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--out" => out = args.next().ok_or("--out needs a path")?.into(),
            "--reps" => reps = args.next().ok_or("--reps needs a number")?.parse()?,
            "--frames" => frames = args.next().ok_or("--frames needs a number")?.parse()?,
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    let any = GpuAccelerator::open(Choice::Any)?;
    let hardware = match GpuAccelerator::open(Choice::Hardware) {
        Ok(h) if h.adapter() != any.adapter() => Some(h),
        Ok(_) => None,
        Err(e) => {
            eprintln!("hardware GPU: {e}");
            None
        }
    };
    let devices: Vec<&GpuAccelerator> = std::iter::once(&any).chain(hardware.as_ref()).collect();
    let names: Vec<String> = devices.iter().map(|d| d.adapter()).collect();
    eprintln!("devices: {names:?}");
    let grid: &'static BakedGrid = Box::leak(Box::new(box_grid(64, 8)));
    let points = box_points(0.003);
    let cpu_r = BakedGridRenderer::new(grid, &points, 8);
    let dev_r: Vec<Box<dyn ReferenceRenderer>> = devices
        .iter()
        .map(|d| d.baked_renderer(&BakedGridRenderer::new(grid, &points, 8)))
        .collect::<Result<_, _>>()?;
    let mut rows = Vec::new();

    // 1. the reference render and 2. its pyramid (the RGB-D pyramid 8, 4, 2, 1)
    let gcfg = GradientConfig {
        strides: vec![8, 4, 2, 1],
        ..Default::default()
    };
    let cpu_x = GradientExtractor::new(gcfg.clone());
    let dev_x: Vec<GpuGradientExtractor> = devices
        .iter()
        .map(|d| GpuGradientExtractor::new(d.context(), gcfg.clone()))
        .collect::<Result<_, _>>()?;
    let (mut r_cpu, mut r_dev) = (Vec::new(), vec![Vec::new(); devices.len()]);
    let (mut f_cpu, mut f_dev) = (Vec::new(), vec![Vec::new(); devices.len()]);
    let mut sizes = Vec::new();
    for _ in 0..reps {
        for pose in poses() {
            let mut view = None;
            r_cpu.push(ms(|| view = Some(cpu_r.render(&YCB, &pose).expect("render"))));
            let view = view.expect("rendered");
            sizes.push((view.rgb.width * view.rgb.height) as f64);
            for (i, r) in dev_r.iter().enumerate() {
                r_dev[i].push(ms(|| {
                    std::hint::black_box(r.render(&YCB, &pose).expect("render"));
                }));
            }
            f_cpu.push(ms(|| {
                std::hint::black_box(cpu_x.extract(&view.rgb));
            }));
            for (i, x) in dev_x.iter().enumerate() {
                f_dev[i].push(ms(|| {
                    std::hint::black_box(x.extract(&view.rgb));
                }));
            }
        }
    }
    let crop = format!("640×480 camera, crops of median {:.0} px", median(sizes.clone()));
    rows.push(Row {
        stage: "reference render (baked grid march: colour, depth, opacity)".into(),
        size: crop.clone(),
        cpu_ms: median(r_cpu),
        dev: r_dev.into_iter().map(|v| Some(median(v))).collect(),
    });
    rows.push(Row {
        stage: "reference features (gradient pyramid 8, 4, 2, 1 of the crop)".into(),
        size: crop,
        cpu_ms: median(f_cpu),
        dev: f_dev.into_iter().map(|v| Some(median(v))).collect(),
    });

    // 3. the query levels: each level over its own region around the object (the tracker's per-level regions)
    let pose = poses()[0];
    let frame = std::sync::Arc::new(frame_rgb(&pose));
    let view = cpu_r.render(&YCB, &pose)?;
    let [x0, y0] = view.crop_offset.map(|v| v as usize);
    let (cw, ch) = (view.rgb.width, view.rgb.height);
    let regions: Vec<([usize; 4], u32)> = [(8u32, 96usize), (4, 48), (2, 24), (1, 12)]
        .iter()
        .map(|&(s, m)| {
            let (a, b) = (x0.saturating_sub(m), y0.saturating_sub(m));
            let (w, h) = ((cw + 2 * m).min(640 - a), (ch + 2 * m).min(480 - b));
            ([a, b, w, h], s)
        })
        .collect();
    let (mut q_cpu, mut q_dev) = (Vec::new(), vec![Vec::new(); devices.len()]);
    for _ in 0..reps {
        // a new frame each repetition: the device path uploads it once, then reads its regions
        let frame = std::sync::Arc::new((*frame).clone());
        q_cpu.push(ms(|| {
            for (r, s) in &regions {
                std::hint::black_box(cpu_x.extract_level_in(&frame, *r, *s));
            }
        }));
        for (i, x) in dev_x.iter().enumerate() {
            q_dev[i].push(ms(|| {
                for (r, s) in &regions {
                    std::hint::black_box(x.extract_level_in(&frame, *r, *s));
                }
            }));
        }
    }
    rows.push(Row {
        stage: "query features (4 levels, each over its region of the frame)".into(),
        size: format!(
            "640×480 frame, regions {}",
            regions
                .iter()
                .map(|(r, _)| format!("{}×{}", r[2], r[3]))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        cpu_ms: median(q_cpu),
        dev: q_dev.into_iter().map(|v| Some(median(v))).collect(),
    });

    // 4. whole tracked frames of the demo's trajectory (320×240), cache off
    for mode in [Mode::Rgbd, Mode::Rgb] {
        let cfg = PixTrackConfig {
            cache: None,
            ..Default::default()
        };
        let gc = cfg.gradient.config(cfg.strides_for(mode).to_vec());
        let small = box_grid(32, 8);
        let small: &'static BakedGrid = Box::leak(Box::new(small));
        let pts = box_points(0.004);
        let run = |template: TemplateRenderer, x: Box<dyn FeatureExtractor>| -> f64 {
            let mut t = PixTrack::with_extractor(template, pts.clone(), &cfg, mode, x);
            t.reset(&harness::demo::trajectory(1));
            let fs: Vec<_> = (2..=frames)
                .map(|n| {
                    let mut f = harness::demo::frame(n, 7);
                    if mode == Mode::Rgb {
                        f.depth = None;
                    }
                    f
                })
                .collect();
            let per: Vec<f64> = fs.iter().map(|f| t.step(f).unwrap().1.ms_total).collect();
            median(per)
        };
        let cpu_ms = run(
            TemplateRenderer::Nerf(BakedGridRenderer::new(small, &pts, 8)),
            Box::new(GradientExtractor::new(gc.clone())),
        );
        let dev = devices
            .iter()
            .map(|d| {
                Some(run(
                    TemplateRenderer::Device(d.baked_renderer(&BakedGridRenderer::new(small, &pts, 8)).ok()?),
                    d.gradient_extractor(&gc).ok()?,
                ))
            })
            .collect();
        rows.push(Row {
            stage: format!("tracked frame, {} (render, features, LM), cache off", mode.as_str()),
            size: format!("320×240 demo frames 2–{frames}, ms per frame"),
            cpu_ms,
            dev,
        });
    }

    let threads = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let mut md = String::new();
    md.push_str("# The GPU path, stage by stage\n\n");
    md.push_str(&format!(
        "Command: `make bench-gpu` (`cargo run --release -p gpu --example bench_gpu -- --reps {reps} --frames {frames}`), \
         {threads} CPU cores, load average at the end {}. Medians of interleaved repetitions, milliseconds (the CPU and \
         the GPU measured in the same run, on the same inputs). Inputs: the synthetic box's analytic baked grid \
         (`gpu::synthetic`: 64³ coarse cells, bricks of 8) and the demo's trajectory; no trained NeRF asset or twin \
         clip is read. A GPU time includes its submission and the readback of what the CPU reads next.\n\n",
        std::fs::read_to_string("/proc/loadavg")
            .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
            .unwrap_or_else(|_| "unknown".into())
    ));
    md.push_str("| stage | input | CPU ms |");
    for n in &names {
        md.push_str(&format!(" GPU ms: {n} | CPU / GPU |"));
    }
    if hardware.is_none() {
        md.push_str(" hardware GPU |");
    }
    md.push_str("\n|---|---|---|");
    for _ in &names {
        md.push_str("---|---|");
    }
    if hardware.is_none() {
        md.push_str("---|");
    }
    md.push('\n');
    for r in &rows {
        md.push_str(&format!("| {} | {} | {:.2} |", r.stage, r.size, r.cpu_ms));
        for d in &r.dev {
            match d {
                Some(v) => md.push_str(&format!(" {v:.2} | {:.2} |", r.cpu_ms / v)),
                None => md.push_str(" failed | — |"),
            }
        }
        if hardware.is_none() {
            md.push_str(" not measured: no hardware GPU on this machine |");
        }
        md.push('\n');
    }
    if any.context().info.device_type == wgpu::DeviceType::Cpu {
        md.push_str(&format!(
            "\n{} is a software adapter: it compiles the shaders with LLVM and runs them on the same {threads} CPU cores \
             as the CPU path, with bounds-checked buffer reads, so it is slower than the CPU's own code (which is \
             vectorised by hand, e.g. the AVX2 blur). Its rows show that the GPU path runs and what it costs there, \
             not what a GPU gives; its answers are the CPU's to the bit there (`cargo test -p gpu`).\n",
            names[0]
        ));
    }
    print!("{md}");
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(&out, &md)?;
    eprintln!("wrote {}", out.display());
    Ok(())
}
