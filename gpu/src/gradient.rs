//! The gradient descriptor's pyramid on the device: [`GpuGradientExtractor`], a [`FeatureExtractor`] returning what
//! [`GradientExtractor`] returns for the same [`GradientConfig`].
//!
//! # Contract
//! - Per level (stride `s`): block averaging and the colour planes, the pre-smoothing blur, the windowed mean and
//!   mean square, the contrast normalisation, central differences and the L2 normalisation, each one dispatch of
//!   `gradient.wgsl` in the order and with the sums of `tracker::features::{gradient, ops}` (the Gaussian taps are
//!   the CPU's [`ops::gaussian_kernel`]). The intermediate planes never leave the device; one submission computes
//!   every level asked for, and one readback returns their feature maps. Maps agree with the CPU's within 10⁻⁴
//!   (f32 on both sides; the GPU may fuse a multiply and an add where the CPU rounds twice).
//! - The image is uploaded once per call, except in [`FeatureExtractor::extract_level_in`]: the image there (the
//!   query frame, shared as an `Arc`) stays on the device while it lives, so the levels of one frame, each over its
//!   own region, read the same upload.
//! - The colour and grey descriptors only: [`GradientConfig::chromaticity`] (off by default) is refused
//!   ([`GpuError::Unsupported`]): on lavapipe its maps differed from the CPU's by up to 4.5·10⁻⁴ (the chromaticity
//!   of a low-contrast texture amplifies last-bit differences of its division), beyond the 10⁻⁴ this path promises.
//! - Inputs the shaders do not take (not 3 channels, images over 16.7 M pixels) go to the CPU extractor, and so does
//!   a pyramid whose submission fails (logged as an error); [`GpuGradientExtractor::cpu_fallbacks`] counts both.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, Weak};

use tracker::features::{ops, FeatureExtractor, FeatureLevel, FeaturePyramid, GradientConfig, GradientExtractor};
use tracker::lie::ChannelMap;

use crate::context::{GpuContext, GpuError};

/// Threads per workgroup of every `gradient.wgsl` entry point.
const GROUP: u32 = 256;

/// `eps` of the per-pixel L2 normalisation, as `tracker::features::gradient` uses it.
const L2_EPS: f32 = 1e-3;

/// The uniform block of `gradient.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    w: u32,
    h: u32,
    np: u32,
    radius: u32,
    src_w: u32,
    x0: u32,
    y0: u32,
    stride: u32,
    mode: u32,
    square: u32,
    norm: f32,
    eps2: f32,
}

/// A dispatch: pipeline, uniform block, `(binding, buffer)`s besides the uniform, workgroups along y (planes).
type Dispatch<'a> = dyn FnMut(&wgpu::ComputePipeline, Params, &[(u32, &wgpu::Buffer)], u32) + 'a;

/// The five stages' pipelines.
struct Pipelines {
    planes: wgpu::ComputePipeline,
    blur_h: wgpu::ComputePipeline,
    blur_v: wgpu::ComputePipeline,
    normalise: wgpu::ComputePipeline,
    features: wgpu::ComputePipeline,
}

/// A Gaussian kernel on the device and its radius.
struct Kernel {
    taps: wgpu::Buffer,
    radius: u32,
}

impl Kernel {
    /// [`ops::gaussian_kernel`] of `sigma`; `sigma ≤ 0` (no blur) is the one-tap kernel `[1]`, which gives the
    /// CPU's copy exactly.
    fn new(ctx: &GpuContext, sigma: f32) -> Kernel {
        let k = if sigma > 0.0 {
            ops::gaussian_kernel(sigma)
        } else {
            vec![1.0]
        };
        Kernel {
            radius: (k.len() / 2) as u32,
            taps: ctx.storage_init("gaussian taps", bytemuck::cast_slice(&k), wgpu::BufferUsages::empty()),
        }
    }
}

/// The image a level is computed from: a device buffer of 3 interleaved channels, `width` wide, and the region
/// `[x0, y0, w, h]` of it.
struct Source<'a> {
    buffer: &'a wgpu::Buffer,
    width: usize,
    region: [usize; 4],
}

/// The query frame kept on the device while it lives.
struct Resident {
    image: Weak<ChannelMap>,
    buffer: wgpu::Buffer,
}

/// [`GradientExtractor`] on the device (see the module contract).
pub struct GpuGradientExtractor {
    ctx: Arc<GpuContext>,
    cpu: GradientExtractor,
    pipes: Pipelines,
    pre: Kernel,
    window: Kernel,
    resident: Mutex<Option<Resident>>,
    fallbacks: AtomicU64,
}

impl std::fmt::Debug for GpuGradientExtractor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuGradientExtractor")
            .field("cfg", self.cpu.config())
            .finish()
    }
}

/// A level's feature map on the device, or an empty level.
enum Encoded {
    Map { out: wgpu::Buffer, w: usize, h: usize },
    Empty { w: usize, h: usize },
}

impl GpuGradientExtractor {
    /// The extractor of `cfg` on `ctx`'s device.
    pub fn new(ctx: &Arc<GpuContext>, cfg: GradientConfig) -> Result<Self, GpuError> {
        if cfg.color && cfg.chromaticity {
            return Err(GpuError::Unsupported(
                "the GPU feature pyramid has no chromaticity mode (gradient.chromaticity); it runs on the CPU".into(),
            ));
        }
        let module = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("gradient.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("gradient.wgsl").into()),
        });
        let pipes = Pipelines {
            planes: ctx.pipeline(&module, "planes"),
            blur_h: ctx.pipeline(&module, "blur_h"),
            blur_v: ctx.pipeline(&module, "blur_v"),
            normalise: ctx.pipeline(&module, "normalise"),
            features: ctx.pipeline(&module, "features"),
        };
        let ex = GpuGradientExtractor {
            pre: Kernel::new(ctx, cfg.sigma_pre),
            window: Kernel::new(ctx, cfg.sigma_window),
            ctx: ctx.clone(),
            cpu: GradientExtractor::new(cfg),
            pipes,
            resident: Mutex::new(None),
            fallbacks: AtomicU64::new(0),
        };
        ctx.check("feature pipelines")?;
        Ok(ex)
    }

    /// The configuration.
    pub fn config(&self) -> &GradientConfig {
        self.cpu.config()
    }

    /// How many pyramids or levels the CPU computed instead (see the module contract).
    pub fn cpu_fallbacks(&self) -> u64 {
        self.fallbacks.load(Ordering::Relaxed)
    }

    fn fell_back(&self) {
        self.fallbacks.fetch_add(1, Ordering::Relaxed);
    }

    fn planes_per_level(&self) -> u32 {
        if self.cpu.config().color {
            3
        } else {
            1
        }
    }

    /// Whether the shaders take this input.
    fn takes(&self, rgb: &ChannelMap) -> bool {
        rgb.channels == 3 && rgb.width * rgb.height <= (GROUP as usize) * 65_535
    }

    /// Encodes the level of stride `stride` of `src` into `enc`.
    fn encode_level(&self, enc: &mut wgpu::CommandEncoder, src: &Source, stride: u32) -> Encoded {
        let ctx = &self.ctx;
        let s = stride.max(1) as usize;
        let [x0, y0, rw, rh] = src.region;
        let (w, h) = (rw / s, rh / s);
        if w == 0 || h == 0 {
            return Encoded::Empty { w, h };
        }
        let cfg = self.cpu.config();
        let n = (w * h) as u64;
        let np = self.planes_per_level();
        let plane_bytes = 4 * n * np as u64;
        let none = wgpu::BufferUsages::empty();
        let planes = ctx.storage("planes", plane_bytes, none);
        let tmp = ctx.storage("blur tmp", plane_bytes, none);
        let i1 = ctx.storage("pre-smoothed", plane_bytes, none);
        let mu = ctx.storage("local mean", plane_bytes, none);
        let mu2 = ctx.storage("local mean square", plane_bytes, none);
        let out = ctx.storage("features", 4 * n * 3 * np as u64, wgpu::BufferUsages::COPY_SRC);
        let base = Params {
            w: w as u32,
            h: h as u32,
            np,
            src_w: src.width as u32,
            x0: x0 as u32,
            y0: y0 as u32,
            stride: s as u32,
            mode: if cfg.color { 0 } else { 2 },
            norm: 1.0 / (s * s) as f32,
            ..Default::default()
        };
        let groups = (n as u32).div_ceil(GROUP);
        let mut pass = enc.begin_compute_pass(&Default::default());
        let mut run = |pipe: &wgpu::ComputePipeline, p: Params, bufs: &[(u32, &wgpu::Buffer)], planes_y: u32| {
            let u = ctx.uniform("level params", bytemuck::bytes_of(&p));
            let mut all = vec![(0u32, &u)];
            all.extend_from_slice(bufs);
            let bind = ctx.bind_at(pipe, &all);
            pass.set_pipeline(pipe);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(groups, planes_y, 1);
        };
        run(&self.pipes.planes, base, &[(1, src.buffer), (2, &planes)], 1);
        let blur = |run: &mut Dispatch, k: &Kernel, from: &wgpu::Buffer, to: &wgpu::Buffer, square: bool| {
            let p = Params {
                radius: k.radius,
                square: square as u32,
                ..base
            };
            run(&self.pipes.blur_h, p, &[(3, from), (4, &tmp), (5, &k.taps)], np);
            let p = Params { square: 0, ..p };
            run(&self.pipes.blur_v, p, &[(3, &tmp), (4, to), (5, &k.taps)], np);
        };
        blur(&mut run, &self.pre, &planes, &i1, false);
        blur(&mut run, &self.window, &i1, &mu, false);
        blur(&mut run, &self.window, &i1, &mu2, true);
        let eps = cfg.contrast_floor;
        let p = Params {
            eps2: eps * eps,
            ..base
        };
        // the normalised planes overwrite the colour planes (no longer needed)
        run(
            &self.pipes.normalise,
            p,
            &[(6, &i1), (7, &mu), (8, &mu2), (9, &planes)],
            np,
        );
        let p = Params {
            eps2: L2_EPS * L2_EPS,
            ..base
        };
        run(&self.pipes.features, p, &[(10, &planes), (11, &out)], 1);
        drop(pass);
        Encoded::Map { out, w, h }
    }

    /// The levels of `strides` of `src`, one submission and one readback.
    fn levels(&self, src: &Source, strides: &[u32]) -> Result<Vec<FeatureLevel>, GpuError> {
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        let encoded: Vec<Encoded> = strides.iter().map(|&s| self.encode_level(&mut enc, src, s)).collect();
        let nc = 3 * self.planes_per_level() as usize;
        let reads: Vec<(&wgpu::Buffer, u64)> = encoded
            .iter()
            .filter_map(|e| match e {
                Encoded::Map { out, w, h } => Some((out, (4 * w * h * nc) as u64)),
                Encoded::Empty { .. } => None,
            })
            .collect();
        let mut bytes = self.ctx.submit_and_read("feature pyramid", enc, &reads)?.into_iter();
        let mut levels = Vec::with_capacity(strides.len());
        for (e, &stride) in encoded.iter().zip(strides) {
            let map = match e {
                Encoded::Map { w, h, .. } => {
                    let b = bytes.next().expect("one readback per map");
                    ChannelMap::from_vec(*w, *h, nc, bytemuck::cast_slice::<u8, f32>(&b).to_vec())
                        .expect("a map of the level's size")
                }
                Encoded::Empty { w, h } => ChannelMap::zeros(*w, *h, nc),
            };
            levels.push(FeatureLevel { stride, map });
        }
        Ok(levels)
    }

    /// `rgb` uploaded.
    fn upload(&self, rgb: &ChannelMap) -> wgpu::Buffer {
        self.ctx
            .storage_init("image", bytemuck::cast_slice(&rgb.data), wgpu::BufferUsages::empty())
    }

    /// The levels of `strides` of the whole of `rgb` on the device; `None` where the CPU must take it.
    fn on_device(&self, rgb: &ChannelMap, strides: &[u32]) -> Option<Vec<FeatureLevel>> {
        if !self.takes(rgb) {
            self.fell_back();
            return None;
        }
        let buffer = self.upload(rgb);
        let src = Source {
            buffer: &buffer,
            width: rgb.width,
            region: [0, 0, rgb.width, rgb.height],
        };
        self.levels(&src, strides)
            .map_err(|e| {
                self.fell_back();
                tracing::error!("{e}; this pyramid is computed on the CPU")
            })
            .ok()
    }

    /// `image` on the device: the resident copy when it is the same live image, else a new upload kept.
    fn resident(&self, image: &Arc<ChannelMap>) -> wgpu::Buffer {
        let mut slot = self.resident.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(r) = slot.as_ref() {
            if r.image.upgrade().is_some_and(|live| Arc::ptr_eq(&live, image)) {
                return r.buffer.clone();
            }
        }
        let buffer = self.upload(image);
        *slot = Some(Resident {
            image: Arc::downgrade(image),
            buffer: buffer.clone(),
        });
        buffer
    }
}

impl FeatureExtractor for GpuGradientExtractor {
    fn name(&self) -> &str {
        self.cpu.name()
    }
    fn channels(&self) -> usize {
        self.cpu.channels()
    }
    fn strides(&self) -> Vec<u32> {
        self.cpu.strides()
    }
    fn extract(&self, rgb: &ChannelMap) -> FeaturePyramid {
        let strides = self.cpu.strides();
        match self.on_device(rgb, &strides) {
            Some(levels) => FeaturePyramid { levels },
            None => self.cpu.extract(rgb),
        }
    }
    fn extract_level(&self, rgb: &ChannelMap, stride: u32) -> Option<FeatureLevel> {
        if !self.cpu.config().strides.contains(&stride) {
            return None;
        }
        match self.on_device(rgb, &[stride]) {
            Some(mut levels) => levels.pop(),
            None => self.cpu.extract_level(rgb, stride),
        }
    }
    fn extract_level_in(&self, image: &Arc<ChannelMap>, region: [usize; 4], stride: u32) -> Option<FeatureLevel> {
        if !self.cpu.config().strides.contains(&stride) {
            return None;
        }
        let [x0, y0, w, h] = region;
        let inside = x0 + w <= image.width && y0 + h <= image.height;
        if !inside || !self.takes(image) {
            self.fell_back();
            return self.cpu.extract_level(&ops::crop(image, region), stride);
        }
        let buffer = self.resident(image);
        let src = Source {
            buffer: &buffer,
            width: image.width,
            region,
        };
        match self.levels(&src, &[stride]) {
            Ok(mut levels) => levels.pop(),
            Err(e) => {
                self.fell_back();
                tracing::error!("{e}; this level is computed on the CPU");
                self.cpu.extract_level(&ops::crop(image, region), stride)
            }
        }
    }
}
