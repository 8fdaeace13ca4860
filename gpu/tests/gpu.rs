//! The GPU path against the CPU's: the baked grid's render (colour within 1/255, z-depth within 0.1 mm, opacity
//! within 10⁻³ on every pixel of every test crop), the gradient pyramid (every feature within 10⁻⁴) and a 100-frame
//! track of the synthetic box (every pose within 0.01 mm / 0.001° of the CPU run's).
//!
//! They run on whatever adapter wgpu finds — in CI Mesa's software Vulkan driver (lavapipe, apt
//! `mesa-vulkan-drivers`). Without an adapter they skip with a message, and fail under `CI=true`.

use std::sync::Arc;

use geometry::{Intrinsics, Pose};
use gpu::synthetic::{box_grid, box_points};
use gpu::{Choice, GpuAccelerator, GpuGradientExtractor, RayPath};
use harness::pixtrack::{PixTrack, PixTrackConfig, TemplateRenderer};
use harness::protocol::TrackStep;
use harness::run::Mode;
use nalgebra::{Rotation3, Translation3, Vector3};
use tracker::align::{BakedGridRenderer, ReferenceRenderer};
use tracker::device::Accelerator;
use tracker::features::{FeatureExtractor, GradientConfig, GradientExtractor};
use tracker::lie::ChannelMap;
use tracker::nerf::BakedGrid;

/// The accelerator, or `None` (skip) where there is no adapter; under `CI=true` a missing adapter fails.
fn accel() -> Option<GpuAccelerator> {
    match GpuAccelerator::open(Choice::Any) {
        Ok(a) => {
            eprintln!("adapter: {}", a.adapter());
            Some(a)
        }
        Err(e) if std::env::var("CI").as_deref() == Ok("true") => panic!("CI=true and no GPU adapter: {e}"),
        Err(e) => {
            eprintln!("SKIP: {e}");
            None
        }
    }
}

/// The demo's 320×240 camera and a YCB-Video-like 640×480 one (fx ≠ fy, off-centre principal points).
fn cameras() -> [Intrinsics; 2] {
    [
        harness::demo::CAMERA,
        Intrinsics {
            fx: 1066.778,
            fy: 1067.487,
            cx: 312.9869,
            cy: 241.3109,
            width: 640,
            height: 480,
        },
    ]
}

/// Poses of the box: seen from several directions, near and far, one half out of the image.
fn poses() -> Vec<Pose> {
    let at = |r: Vector3<f64>, t: [f64; 3]| {
        Pose::from_parts(Translation3::new(t[0], t[1], t[2]), Rotation3::from_scaled_axis(r))
    };
    vec![
        at(Vector3::new(0.0, 0.0, 0.0), [0.0, 0.0, 0.45]),
        at(Vector3::new(0.4, 0.7, -0.2), [0.01, -0.02, 0.5]),
        at(Vector3::new(-1.1, 0.3, 0.9), [-0.03, 0.01, 0.7]),
        at(Vector3::new(0.2, -2.4, 0.5), [0.02, 0.015, 0.9]),
        // the box's centre near the left image border: the crop is clipped there
        at(Vector3::new(0.6, 0.2, 0.3), [-0.2, 0.0, 0.5]),
        // grazing: a face almost edge-on
        at(
            Vector3::new(0.0, std::f64::consts::FRAC_PI_2 - 0.02, 0.0),
            [0.0, 0.0, 0.4],
        ),
    ]
}

/// Largest per-pixel differences `[colour, depth m, opacity]` of two renders of the same crop, and the number of
/// pixels with opacity ≥ 0.5 in the CPU's.
fn render_errors(cpu: &tracker::align::ReferenceView, dev: &tracker::align::ReferenceView) -> ([f64; 3], usize) {
    assert_eq!(cpu.crop_offset, dev.crop_offset);
    assert_eq!((cpu.rgb.width, cpu.rgb.height), (dev.rgb.width, dev.rgb.height));
    let max_diff = |a: &ChannelMap, b: &ChannelMap| {
        a.data
            .iter()
            .zip(&b.data)
            .map(|(x, y)| (*x as f64 - *y as f64).abs())
            .fold(0.0, f64::max)
    };
    let opaque = cpu.opacity.data.iter().filter(|o| **o >= 0.5).count();
    (
        [
            max_diff(&cpu.rgb, &dev.rgb),
            max_diff(&cpu.depth, &dev.depth),
            max_diff(&cpu.opacity, &dev.opacity),
        ],
        opaque,
    )
}

#[test]
fn the_march_matches_the_cpu_on_every_pixel() {
    let Some(accel) = accel() else { return };
    // three brick sides: 4 × 4 × 4 sub-blocks of 2 cells, of 1 cell, and 2 × 2 × 2 of 1 cell
    let mut paths = vec![RayPath::Host];
    if accel.context().has_f64() {
        paths.push(RayPath::F64);
    } else {
        eprintln!("this adapter has no 64-bit floats: the rays computed in the shader are not tested");
    }
    // every ray path on the default brick side, the adapter's own on the others
    let own = *paths.last().expect("a path");
    let cases = paths
        .iter()
        .map(|p| ((32, 8), *p))
        .chain([((20, 4), own), ((40, 2), own)]);
    for ((res, brick), path) in cases {
        let grid: &'static BakedGrid = Box::leak(Box::new(box_grid(res, brick)));
        assert!(
            grid.n_bricks() > 10,
            "res {res} brick {brick}: {} bricks",
            grid.n_bricks()
        );
        let on_device = gpu::GpuGrid::upload_with(accel.context(), grid, path).unwrap();
        let points = box_points(0.01);
        let mut worst = [0.0f64; 3];
        let scales: &[f64] = if brick == 8 { &[1.0, 1.03] } else { &[1.0] };
        for &scale in scales {
            let cpu = BakedGridRenderer::new(grid, &points, 8).with_scale(scale);
            let dev = gpu::GpuBakedRenderer::new(on_device.clone(), &cpu);
            for k in cameras() {
                for pose in poses() {
                    let (Ok(a), Ok(b)) = (cpu.render(&k, &pose), dev.render(&k, &pose)) else {
                        panic!("a test pose failed to render");
                    };
                    let (e, opaque) = render_errors(&a, &b);
                    assert!(opaque > 100, "res {res} brick {brick}: only {opaque} opaque pixels");
                    for i in 0..3 {
                        worst[i] = worst[i].max(e[i]);
                    }
                }
            }
        }
        eprintln!(
            "res {res} brick {brick}, rays {path:?}: largest differences colour {:.2e}, depth {:.2e} m, opacity {:.2e}",
            worst[0], worst[1], worst[2]
        );
        assert!(worst[0] <= 1.0 / 255.0, "colour differs by {}", worst[0]);
        assert!(worst[1] <= 1e-4, "depth differs by {} m", worst[1]);
        assert!(worst[2] <= 1e-3, "opacity differs by {}", worst[2]);
    }
}

#[test]
fn the_grid_goes_to_the_device_once() {
    let Some(accel) = accel() else { return };
    let grid: &'static BakedGrid = Box::leak(Box::new(box_grid(16, 8)));
    let a = accel.grid(grid).unwrap();
    let b = accel.grid(grid).unwrap();
    assert!(Arc::ptr_eq(&a, &b), "a second renderer of the grid uploads it again");
    let other: &'static BakedGrid = Box::leak(Box::new(box_grid(16, 8)));
    assert!(!Arc::ptr_eq(&a, &accel.grid(other).unwrap()));
}

/// A smooth seeded colour texture in [0.1, 0.9] with a sharp edge (a box of another colour).
fn texture(seed: u64, w: usize, h: usize) -> ChannelMap {
    let mut m = ChannelMap::zeros(w, h, 3);
    let s = seed as f32;
    for y in 0..h {
        for x in 0..w {
            let (xf, yf) = (x as f32, y as f32);
            let edge = (x > w / 3 && x < w / 2 && y > h / 4) as u8 as f32;
            for c in 0..3 {
                let cf = c as f32;
                let v = 0.5
                    + 0.25 * (0.17 * xf + 0.3 * cf + s).sin() * (0.11 * yf - 0.7 * cf).cos()
                    + 0.1 * (0.05 * (xf + 2.0 * yf) + s * cf).sin()
                    + 0.1 * edge * (cf - 1.0);
                m.pixel_mut(x, y)[c] = v.clamp(0.1, 0.9);
            }
        }
    }
    m
}

fn max_feature_diff(a: &tracker::features::FeatureLevel, b: &tracker::features::FeatureLevel) -> f64 {
    assert_eq!(a.stride, b.stride);
    assert_eq!(
        (a.map.width, a.map.height, a.map.channels),
        (b.map.width, b.map.height, b.map.channels)
    );
    a.map
        .data
        .iter()
        .zip(&b.map.data)
        .map(|(x, y)| (*x as f64 - *y as f64).abs())
        .fold(0.0, f64::max)
}

#[test]
fn feature_maps_match_the_cpu() {
    let Some(accel) = accel() else { return };
    let configs = [
        GradientConfig {
            strides: vec![8, 4, 2, 1],
            ..GradientConfig::default()
        },
        GradientConfig::default(),
        GradientConfig {
            sigma_window: 2.0,
            contrast_floor: 0.02,
            ..GradientConfig::default()
        },
        GradientConfig {
            color: false,
            sigma_pre: 0.0,
            ..GradientConfig::default()
        },
    ];
    let mut worst = 0.0f64;
    for cfg in &configs {
        let cpu = GradientExtractor::new(cfg.clone());
        let dev = GpuGradientExtractor::new(accel.context(), cfg.clone()).unwrap();
        // odd sizes (borders), a size smaller than the coarsest stride, a frame
        for (i, (w, h)) in [(97, 61), (13, 7), (1, 5), (3, 2), (320, 240)].into_iter().enumerate() {
            let img = texture(i as u64, w, h);
            let (a, b) = (cpu.extract(&img), dev.extract(&img));
            assert_eq!(a.levels.len(), b.levels.len());
            for (la, lb) in a.levels.iter().zip(&b.levels) {
                let d = max_feature_diff(la, lb);
                if std::env::var("GPU_TEST_VERBOSE").is_ok() {
                    eprintln!("{cfg:?} {w}x{h} stride {}: {d:.2e}", la.stride);
                }
                worst = worst.max(d);
            }
            let one = dev.extract_level(&img, cfg.strides[0]).unwrap();
            worst = worst.max(max_feature_diff(&a.levels[0], &one));
        }
        // levels over regions of a frame kept on the device
        let frame = Arc::new(texture(9, 640, 480));
        for (region, &stride) in [[16, 0, 400, 300], [101, 37, 200, 150], [0, 0, 640, 480]]
            .iter()
            .zip(cfg.strides.iter().cycle())
        {
            let a = cpu
                .extract_level(&tracker::features::ops::crop(&frame, *region), stride)
                .unwrap();
            let b = dev.extract_level_in(&frame, *region, stride).unwrap();
            worst = worst.max(max_feature_diff(&a, &b));
        }
        assert_eq!(dev.cpu_fallbacks(), 0, "the GPU handed work to the CPU");
    }
    eprintln!("largest feature difference {worst:.2e}");
    assert!(worst <= 1e-4, "features differ by {worst}");
    // the chromaticity descriptor is not taken on the device
    let chroma = GradientConfig {
        chromaticity: true,
        ..GradientConfig::default()
    };
    assert!(matches!(
        GpuGradientExtractor::new(accel.context(), chroma),
        Err(gpu::GpuError::Unsupported(_))
    ));
}

/// One 100-frame track of the demo's box (its trajectory and analytic frames, with noise and a gain/bias change),
/// the box's analytic baked grid as the template: per frame the estimate.
fn track(template: TemplateRenderer, extractor: Box<dyn FeatureExtractor>, mode: Mode, frames: u32) -> Vec<Pose> {
    let cfg = PixTrackConfig::default();
    let points = box_points(0.004);
    let mut t = PixTrack::with_extractor(template, points, &cfg, mode, extractor);
    t.reset(&harness::demo::trajectory(1));
    (2..=frames)
        .map(|n| {
            let mut f = harness::demo::frame(n, 7);
            if mode == Mode::Rgb {
                f.depth = None;
            }
            t.step(&f).unwrap().0
        })
        .collect()
}

#[test]
fn a_100_frame_track_matches_the_cpu_run() {
    let Some(accel) = accel() else { return };
    let grid: &'static BakedGrid = Box::leak(Box::new(box_grid(32, 8)));
    let points = box_points(0.004);
    let cfg = PixTrackConfig::default();
    // RGB-D over 100 frames; RGB (its shading transfer on the device's renders) over 10, for time: lavapipe's
    // pyramids are slow
    for (mode, frames) in [(Mode::Rgbd, 100), (Mode::Rgb, 10)] {
        let strides = cfg.strides_for(mode).to_vec();
        let gcfg = cfg.gradient.config(strides);
        let cpu_r = || BakedGridRenderer::new(grid, &points, 8);
        let cpu = track(
            TemplateRenderer::Nerf(cpu_r()),
            Box::new(GradientExtractor::new(gcfg.clone())),
            mode,
            frames,
        );
        let dev = track(
            TemplateRenderer::Device(accel.baked_renderer(&cpu_r()).unwrap()),
            accel.gradient_extractor(&gcfg).unwrap(),
            mode,
            frames,
        );
        let (mut dt, mut dr, mut err_gt) = (0.0f64, 0.0f64, 0.0f64);
        for (i, (a, b)) in cpu.iter().zip(&dev).enumerate() {
            dt = dt.max((a.translation.vector - b.translation.vector).norm());
            dr = dr.max(a.rotation.rotation_to(&b.rotation).angle().to_degrees());
            let gt = harness::demo::trajectory(i as u32 + 2);
            err_gt = err_gt.max((a.translation.vector - gt.translation.vector).norm());
        }
        eprintln!(
            "{mode:?}, {frames} frames: GPU vs CPU at most {:.2e} mm, {:.2e}°; CPU vs GT at most {:.2} mm",
            1000.0 * dt,
            dr,
            1000.0 * err_gt
        );
        // a real track: the box moves by centimetres, the estimates follow it
        assert!(
            err_gt < 0.005,
            "{mode:?}: the CPU run is {:.1} mm off the GT",
            1000.0 * err_gt
        );
        assert!(dt <= 1e-5, "{mode:?}: poses differ by {} mm", 1000.0 * dt);
        assert!(dr <= 1e-3, "{mode:?}: rotations differ by {dr}°");
    }
}
