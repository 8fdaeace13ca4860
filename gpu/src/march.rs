//! The baked grid's reference render on the device: [`GpuGrid`] (the asset's bricks and acceleration data, uploaded
//! once) and [`GpuBakedRenderer`], a [`ReferenceRenderer`] drawing what [`BakedGridRenderer`] draws.
//!
//! # Contract
//! - Same crop ([`crop_of_box`]), same scale handling (the grid rendered at `(R, t/s)`, its z-depth times `s`),
//!   same samples and compositing as `tracker::nerf::baked_march` (the shader `march.wgsl` mirrors it step by
//!   step, in f32). The rays are the CPU's to the bit: the origin is its f32 value, and each pixel's direction
//!   is the CPU's f64 expression rounded to f32, evaluated in the shader where the adapter has 64-bit floats
//!   ([`RayPath::F64`]), else computed on the host and uploaded with the render ([`RayPath::Host`], 12 bytes a
//!   pixel). Rays computed in f32 instead moved samples by 10⁻⁷ of the cube, which flipped a sample in or out of a
//!   sub-block here and there: 0.55 mm of depth and 10⁻³ of opacity at the worst pixel, against 0.1 mm allowed.
//!   The equality tests bound what is left (colour 1/255, depth 0.1 mm, opacity 10⁻³ on every pixel).
//! - Needs the fast path of the CPU march: a brick side that is a power of two, marched at the grid's own step
//!   (`BakedGrid::render` uses it); other grids are refused ([`GpuError::Unsupported`]).
//! - One render is one submission: the march, then one readback of colour, opacity and depth (which the tracker's
//!   visibility test, shading transfer and cache read on the host).

use std::sync::Arc;

use geometry::{Intrinsics, Pose};
use tracker::align::nerf_renderer::crop_of_box;
use tracker::align::{view_from_render, BakedGridRenderer, ReferenceRenderer, ReferenceView, RenderError};
use tracker::nerf::{BakedGrid, Rect, Render};

use crate::context::{GpuContext, GpuError};

/// Where the directions of the rays are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RayPath {
    /// In the shader, in 64-bit floats (adapters with `SHADER_F64`).
    F64,
    /// On the host, uploaded with each render.
    Host,
}

/// The march's uniform block (`Params` in `march.wgsl`).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    o: [f32; 4],
    lo: [f32; 4],
    hi: [f32; 4],
    step: f32,
    t_stop: f32,
    scale: f32,
    empty: u32,
    res: u32,
    brick: u32,
    brick_shift: u32,
    sub_shift: u32,
    side_shift: u32,
    max_samples: u32,
    width: u32,
    height: u32,
    crop_x: u32,
    crop_y: u32,
    inv255: f32,
    pad: u32,
}

/// A baked grid on the device: brick index, empty-space radii, sub-block bits, vertices, opacity table.
pub struct GpuGrid {
    ctx: Arc<GpuContext>,
    pipeline: wgpu::ComputePipeline,
    rays: RayPath,
    buffers: [wgpu::Buffer; 5],
    /// The host grid's scalars the march needs.
    res: usize,
    brick: usize,
    march: tracker::nerf::MarchParams,
    accel_shifts: [u32; 3],
    lo: [f32; 3],
    hi: [f32; 3],
    cube: tracker::nerf::field::UnitCube,
    /// Bytes uploaded (for reports).
    pub bytes: u64,
}

impl GpuGrid {
    /// Where its rays are computed.
    pub fn ray_path(&self) -> RayPath {
        self.rays
    }
}

impl std::fmt::Debug for GpuGrid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuGrid")
            .field("res", &self.res)
            .field("bytes", &self.bytes)
            .finish()
    }
}

impl GpuGrid {
    /// Uploads `grid` (once; every renderer of it shares the upload), its rays in f64 where the device can.
    pub fn upload(ctx: &Arc<GpuContext>, grid: &BakedGrid) -> Result<Arc<GpuGrid>, GpuError> {
        let rays = if ctx.has_f64() { RayPath::F64 } else { RayPath::Host };
        Self::upload_with(ctx, grid, rays)
    }

    /// [`GpuGrid::upload`] with the rays computed where `rays` says ([`RayPath::F64`] needs [`GpuContext::has_f64`]).
    pub fn upload_with(ctx: &Arc<GpuContext>, grid: &BakedGrid, rays: RayPath) -> Result<Arc<GpuGrid>, GpuError> {
        if rays == RayPath::F64 && !ctx.has_f64() {
            return Err(GpuError::Unsupported(
                "this adapter has no 64-bit floats in shaders".into(),
            ));
        }
        let a = &grid.accel;
        if !grid.brick.is_power_of_two() || a.skip.len() != grid.index.len() || !grid.is_consistent() {
            return Err(GpuError::Unsupported(format!(
                "the GPU march needs a consistent grid with a power-of-two brick side (this one: {})",
                grid.brick
            )));
        }
        let bits: Vec<u32> = a.bits.iter().flat_map(|b| [*b as u32, (*b >> 32) as u32]).collect();
        let skip: Vec<u32> = a.skip.iter().map(|s| *s as u32).collect();
        let verts: Vec<u32> = grid.vertices.iter().map(|v| u32::from_le_bytes(*v)).collect();
        let none = wgpu::BufferUsages::empty();
        let buffers = [
            ctx.storage_init("grid index", bytemuck::cast_slice(&grid.index), none),
            ctx.storage_init("grid skip", bytemuck::cast_slice(&skip), none),
            ctx.storage_init("grid bits", bytemuck::cast_slice(&bits), none),
            ctx.storage_init("grid vertices", bytemuck::cast_slice(&verts), none),
            ctx.storage_init("grid alpha table", bytemuck::cast_slice(&a.alpha_table), none),
        ];
        let bytes = buffers.iter().map(|b| b.size()).sum();
        let module = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("march.wgsl"),
            source: wgpu::ShaderSource::Wgsl(
                [
                    include_str!("march.wgsl"),
                    match rays {
                        RayPath::F64 => include_str!("march_dir_f64.wgsl"),
                        RayPath::Host => include_str!("march_dir_host.wgsl"),
                    },
                ]
                .concat()
                .into(),
            ),
        });
        let pipeline = ctx.pipeline(&module, "march");
        ctx.check("grid upload")?;
        Ok(Arc::new(GpuGrid {
            ctx: ctx.clone(),
            pipeline,
            rays,
            buffers,
            res: grid.res,
            brick: grid.brick,
            march: grid.march,
            accel_shifts: [a.brick_shift, a.sub_shift, a.side_shift],
            lo: a.lo,
            hi: a.hi,
            cube: grid.cube,
            bytes,
        }))
    }

    /// Renders the `crop` of camera `k` at `t_cam_obj` (the grid's frame), z-depth multiplied by `scale`: what
    /// `BakedGrid::render` gives, the depth scaled as [`BakedGridRenderer`] scales it.
    pub fn render(&self, k: &Intrinsics, t_cam_obj: &Pose, crop: Rect, scale: f32) -> Result<Render, GpuError> {
        let crop = crop.clipped(k.width, k.height);
        let (w, h) = (crop.width as usize, crop.height as usize);
        let n = w * h;
        if n == 0 {
            return Ok(Render {
                crop,
                rgb: Vec::new(),
                depth: Vec::new(),
                opacity: Vec::new(),
            });
        }
        // RayCaster::new, in the same f64 operations (the origin's f32 bits are the CPU's)
        let r = t_cam_obj.rotation.matrix();
        let t = t_cam_obj.translation.vector;
        let rt = |i: usize, j: usize| r[(j, i)];
        let o_obj = [0, 1, 2].map(|i| -(rt(i, 0) * t.x + rt(i, 1) * t.y + rt(i, 2) * t.z));
        let o_u = self.cube.to_unit(o_obj).map(|v| v as f32);
        let side = self.cube.side;
        let rays: Vec<u8> = match self.rays {
            RayPath::F64 => {
                let mut cam = vec![k.cx, k.fx, k.cy, k.fy, side];
                cam.extend((0..9).map(|e| rt(e / 3, e % 3)));
                bytemuck::cast_slice(&cam).to_vec()
            }
            RayPath::Host => {
                // RayCaster::ray
                let mut d = Vec::with_capacity(3 * n);
                for row in 0..h {
                    let v = (crop.y as usize + row) as f64;
                    for col in 0..w {
                        let u = (crop.x as usize + col) as f64;
                        let dc = [(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0];
                        d.extend(
                            (0..3).map(|i| ((rt(i, 0) * dc[0] + rt(i, 1) * dc[1] + rt(i, 2) * dc[2]) / side) as f32),
                        );
                    }
                }
                bytemuck::cast_slice(&d).to_vec()
            }
        };
        let f4 = |x: [f32; 3]| [x[0], x[1], x[2], 0.0];
        let empty = (0..3).any(|d| self.lo[d] > self.hi[d]);
        let params = Params {
            o: f4(o_u),
            lo: f4(self.lo),
            hi: f4(self.hi),
            step: self.march.step,
            t_stop: self.march.t_stop,
            scale,
            empty: empty as u32,
            res: self.res as u32,
            brick: self.brick as u32,
            brick_shift: self.accel_shifts[0],
            sub_shift: self.accel_shifts[1],
            side_shift: self.accel_shifts[2],
            max_samples: self.march.max_samples.min(u32::MAX as usize) as u32,
            width: w as u32,
            height: h as u32,
            crop_x: crop.x,
            crop_y: crop.y,
            inv255: 1.0 / 255.0,
            pad: 0,
        };
        let ctx = &self.ctx;
        let uniform = ctx.uniform("march params", bytemuck::bytes_of(&params));
        let out_bytes = (n * 5 * 4) as u64;
        let out = ctx.storage("march out", out_bytes, wgpu::BufferUsages::COPY_SRC);
        let [b0, b1, b2, b3, b4] = &self.buffers;
        let rays = ctx.storage_init("rays", &rays, wgpu::BufferUsages::empty());
        let bind = ctx.bind(&self.pipeline, &[&uniform, b0, b1, b2, b3, b4, &out, &rays]);
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups((w as u32).div_ceil(8), (h as u32).div_ceil(8), 1);
        }
        let bytes = ctx.submit_and_read("reference render", enc, &[(&out, out_bytes)])?;
        let vals: &[f32] = bytemuck::cast_slice(&bytes[0]);
        let mut r = Render {
            crop,
            rgb: Vec::with_capacity(n),
            depth: Vec::with_capacity(n),
            opacity: Vec::with_capacity(n),
        };
        for p in vals.chunks_exact(5) {
            r.rgb.push([p[0], p[1], p[2]]);
            r.opacity.push(p[3]);
            r.depth.push(p[4]);
        }
        Ok(r)
    }
}

/// [`BakedGridRenderer`] on the device.
#[derive(Debug)]
pub struct GpuBakedRenderer {
    grid: Arc<GpuGrid>,
    bounds_obj: [nalgebra::Point3<f64>; 2],
    margin: u32,
    scale: f64,
}

impl GpuBakedRenderer {
    /// The device twin of `cpu`, drawing from `grid` (the upload of `cpu.grid`).
    pub fn new(grid: Arc<GpuGrid>, cpu: &BakedGridRenderer<'_>) -> Self {
        GpuBakedRenderer {
            grid,
            bounds_obj: cpu.bounds_obj,
            margin: cpu.margin,
            scale: cpu.scale,
        }
    }
}

impl ReferenceRenderer for GpuBakedRenderer {
    fn render(&self, k: &Intrinsics, t_cam_obj: &Pose) -> Result<ReferenceView, RenderError> {
        // BakedGridRenderer::render, the march on the device
        let s = self.scale;
        let in_grid = if s == 1.0 {
            *t_cam_obj
        } else {
            Pose::from_parts((t_cam_obj.translation.vector / s).into(), t_cam_obj.rotation)
        };
        let crop = crop_of_box(k, &in_grid, &self.bounds_obj, self.margin)
            .ok_or_else(|| RenderError("the object is behind the camera or outside the image".into()))?;
        let r = self
            .grid
            .render(k, &in_grid, crop, s as f32)
            .map_err(|e| RenderError(e.to_string()))?;
        Ok(view_from_render(&r, k, t_cam_obj))
    }
}
