//! # gpu — PixTrack's GPU path
//!
//! The two heavy stages of a tracked frame as WebGPU compute shaders (wgpu, WGSL): the baked NeRF grid's ray march
//! of an object's crop (colour, z-depth, opacity: [`GpuBakedRenderer`], the device twin of
//! `tracker::align::BakedGridRenderer`) and the gradient descriptor's feature pyramid of the query and reference
//! crops ([`GpuGradientExtractor`], the twin of `tracker::features::GradientExtractor`). [`GpuAccelerator`] hands
//! both to the tracker through its device seam (`tracker::device::Accelerator`); everything else (visibility,
//! masks, shading transfer, the reference cache, the optimizer) runs on the CPU as before.
//!
//! What stays on the device: an object's grid (uploaded once per object, [`GpuGrid`]), every intermediate plane of
//! a pyramid (one submission, one readback of the feature maps), and the query frame across the pyramid levels of
//! a frame (each level over its own region of the same upload). What crosses: the reference render comes back
//! (the CPU's visibility test, shading transfer and cache read it) and its colour, composited over the frame by
//! the CPU, goes to the device once for its pyramid.
//!
//! Any adapter wgpu finds counts, Mesa's software Vulkan driver (lavapipe) included, which is how the tests run
//! without a GPU; see [`context`] for how one is chosen. This crate is not the place for the tracker's logic: its
//! stages answer what the CPU's answer, within the tolerances its tests check.
//!
//! ```no_run
//! use gpu::{Choice, GpuAccelerator};
//! let accel = GpuAccelerator::open(Choice::Any).expect("an adapter");
//! println!("{}", tracker::device::Accelerator::adapter(&accel));
//! ```
#![deny(missing_docs)]

pub mod context;
pub mod gradient;
pub mod march;
pub mod synthetic;

pub use context::{Choice, GpuContext, GpuError};
pub use gradient::GpuGradientExtractor;
pub use march::{GpuBakedRenderer, GpuGrid, RayPath};

use std::sync::{Arc, Mutex};

use tracker::align::{BakedGridRenderer, ReferenceRenderer};
use tracker::device::{Accelerator, DeviceError};
use tracker::features::{FeatureExtractor, GradientConfig};

/// The tracker's [`Accelerator`] on one wgpu device: grids uploaded once each, extractors on the same device.
pub struct GpuAccelerator {
    ctx: Arc<GpuContext>,
    /// Grids uploaded so far, by the address of the host grid (the harness keeps each for the whole run).
    grids: Mutex<Vec<(usize, Arc<GpuGrid>)>>,
}

impl std::fmt::Debug for GpuAccelerator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuAccelerator")
            .field("adapter", &self.ctx.adapter_line())
            .finish()
    }
}

impl GpuAccelerator {
    /// The accelerator on the best adapter `choice` accepts ([`GpuContext::open`]).
    pub fn open(choice: Choice) -> Result<Self, GpuError> {
        Ok(GpuAccelerator {
            ctx: GpuContext::open(choice)?,
            grids: Mutex::new(Vec::new()),
        })
    }

    /// The device context.
    pub fn context(&self) -> &Arc<GpuContext> {
        &self.ctx
    }

    /// `grid` on the device, uploaded on first use.
    pub fn grid(&self, grid: &'static tracker::nerf::BakedGrid) -> Result<Arc<GpuGrid>, GpuError> {
        let key = grid as *const _ as usize;
        let mut grids = self.grids.lock().unwrap_or_else(|p| p.into_inner());
        if let Some((_, g)) = grids.iter().find(|(k, _)| *k == key) {
            return Ok(g.clone());
        }
        let g = GpuGrid::upload(&self.ctx, grid)?;
        tracing::debug!("grid uploaded: {} bytes", g.bytes);
        grids.push((key, g.clone()));
        Ok(g)
    }
}

impl Accelerator for GpuAccelerator {
    fn adapter(&self) -> String {
        self.ctx.adapter_line()
    }
    fn baked_renderer(&self, cpu: &BakedGridRenderer<'static>) -> Result<Box<dyn ReferenceRenderer>, DeviceError> {
        let grid = self.grid(cpu.grid).map_err(|e| DeviceError(e.to_string()))?;
        Ok(Box::new(GpuBakedRenderer::new(grid, cpu)))
    }
    fn gradient_extractor(&self, cfg: &GradientConfig) -> Result<Box<dyn FeatureExtractor>, DeviceError> {
        match GpuGradientExtractor::new(&self.ctx, cfg.clone()) {
            Ok(ex) => Ok(Box::new(ex)),
            // what the device does not take, the CPU does (the same answers, at the CPU's speed)
            Err(GpuError::Unsupported(why)) => {
                tracing::warn!("{why}");
                Ok(Box::new(tracker::features::GradientExtractor::new(cfg.clone())))
            }
            Err(e) => Err(DeviceError(e.to_string())),
        }
    }
}
