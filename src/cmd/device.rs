//! `--device cpu|gpu|auto`: where the NeRF reference render and the gradient feature pyramids run (`eval`,
//! `refine`, `basin`, `bench-track`, `nerf eval`, `nerf bench`), resolved once per command.
//!
//! `gpu` takes any adapter wgpu finds (a software one such as Mesa's lavapipe included) and fails with one line
//! when there is none; `auto` takes a hardware adapter when there is one and the CPU otherwise. The resolved
//! device and the adapter go into the method's configuration (`device`, `adapter` in `method.json`).

use std::sync::Arc;

use tracker::device::{Accelerator, Device};

/// `--device`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DeviceArg {
    /// The CPU.
    Cpu,
    /// A GPU adapter (a software Vulkan driver counts); an error when there is none.
    Gpu,
    /// A hardware GPU when there is one, else the CPU.
    Auto,
}

/// The `--device` flag, flattened into a command's arguments.
#[derive(clap::Args, Clone, Debug)]
pub struct DeviceArgs {
    /// Where the NeRF reference render and the gradient feature pyramids run: cpu; gpu (any adapter wgpu finds:
    /// Vulkan, Metal or DX12, Mesa's software Vulkan driver lavapipe included; WGPU_BACKEND narrows the APIs; an
    /// error when there is none); auto (a hardware GPU when there is one, else the CPU). Recorded in method.json
    /// (`device`, `adapter`); overrides a `device` given in --method-json.
    #[arg(long, value_enum, default_value = "cpu")]
    pub device: DeviceArg,
}

/// A resolved `--device`.
pub struct Opened {
    /// Where the stages run.
    pub device: Device,
    /// The accelerator of `Device::Gpu`.
    pub accel: Option<Arc<dyn Accelerator>>,
    /// Its device context (`nerf` renders crops of their own on it).
    #[cfg(feature = "gpu")]
    pub ctx: Option<Arc<gpu::GpuContext>>,
}

impl Opened {
    /// The adapter's line (`None` on the CPU).
    pub fn adapter(&self) -> Option<String> {
        self.accel.as_ref().map(|a| a.adapter())
    }

    /// Writes the device and adapter into `cfg`.
    pub fn record(&self, cfg: &mut harness::pixtrack::PixTrackConfig) {
        cfg.device = self.device;
        cfg.adapter = self.adapter();
    }
}

impl DeviceArgs {
    /// Opens the device `--device` names.
    pub fn open(&self) -> anyhow::Result<Opened> {
        Ok(match self.device {
            DeviceArg::Cpu => Opened::cpu(),
            DeviceArg::Gpu => open(false).map_err(|e| anyhow::anyhow!("--device gpu: {e}"))?,
            DeviceArg::Auto => match open(true) {
                Ok(o) => o,
                Err(e) => {
                    eprintln!("device: the CPU (--device auto: {e})");
                    Opened::cpu()
                }
            },
        })
    }
}

impl Opened {
    fn cpu() -> Opened {
        Opened {
            device: Device::Cpu,
            accel: None,
            #[cfg(feature = "gpu")]
            ctx: None,
        }
    }
}

/// The wgpu accelerator: a hardware adapter only with `hardware`.
#[cfg(feature = "gpu")]
fn open(hardware: bool) -> anyhow::Result<Opened> {
    let choice = if hardware {
        gpu::Choice::Hardware
    } else {
        gpu::Choice::Any
    };
    let a = gpu::GpuAccelerator::open(choice)?;
    eprintln!("device: {}", a.adapter());
    Ok(Opened {
        device: Device::Gpu,
        ctx: Some(a.context().clone()),
        accel: Some(Arc::new(a)),
    })
}

#[cfg(not(feature = "gpu"))]
fn open(_hardware: bool) -> anyhow::Result<Opened> {
    anyhow::bail!("this pixtrack was built without the gpu feature (cargo build --features gpu)")
}

/// A baked grid's crop renders on the opened device (`nerf eval`, `nerf bench`): uploaded once; the CPU's when
/// the device is the CPU.
pub struct DeviceGrid {
    #[cfg(feature = "gpu")]
    on_device: Option<Arc<gpu::GpuGrid>>,
}

impl DeviceGrid {
    /// `grid` on `opened`'s device.
    pub fn new(opened: &Opened, grid: &tracker::nerf::BakedGrid) -> anyhow::Result<DeviceGrid> {
        #[cfg(feature = "gpu")]
        return Ok(DeviceGrid {
            on_device: match &opened.ctx {
                Some(ctx) => Some(gpu::GpuGrid::upload(ctx, grid)?),
                None => None,
            },
        });
        #[cfg(not(feature = "gpu"))]
        {
            let _ = (opened, grid);
            Ok(DeviceGrid {})
        }
    }

    /// `grid.render(k, t_cam_obj, crop)`, on the device when it holds the grid.
    pub fn render(
        &self,
        grid: &tracker::nerf::BakedGrid,
        k: &geometry::Intrinsics,
        t_cam_obj: &geometry::Pose,
        crop: tracker::nerf::Rect,
    ) -> anyhow::Result<tracker::nerf::Render> {
        #[cfg(feature = "gpu")]
        if let Some(g) = &self.on_device {
            return Ok(g.render(k, t_cam_obj, crop, 1.0)?);
        }
        Ok(grid.render(k, t_cam_obj, crop))
    }
}
