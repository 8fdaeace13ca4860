//! The wgpu adapter, device and queue every stage shares, and how an adapter is chosen.
//!
//! # Contract
//! - [`Choice::Any`] (`--device gpu`) takes the best adapter there is: a discrete GPU before an integrated one, a
//!   virtual one, then a software one (Mesa's lavapipe counts: it is how CI runs the GPU path). [`Choice::Hardware`]
//!   (`--device auto`) takes only a hardware adapter (discrete, integrated or virtual).
//! - Backends: Vulkan, Metal or DX12, as the platform has them; `WGPU_BACKEND` narrows them (e.g. `vulkan`), and
//!   the Vulkan loader's own variables (`VK_ICD_FILENAMES`) choose its drivers. No adapter is [`GpuError::NoAdapter`],
//!   a one-line error, never a panic.
//! - The device asks for the adapter's own limits (the asset's bricks are one storage buffer), and for 64-bit
//!   floats in shaders where the adapter has them ([`GpuContext::has_f64`]).
//! - An error the device reports outside a call (validation, device loss) is kept and returned by the next
//!   [`GpuContext::check`], so that a stage fails with a message instead of a panic in wgpu's default handler.

use std::sync::{Arc, Mutex};

/// Which adapters are acceptable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Choice {
    /// Any adapter, hardware first.
    Any,
    /// Hardware adapters only.
    Hardware,
}

/// Errors of the GPU path.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// No adapter of the kind asked for.
    #[error("no {kind} adapter found ({tried}); install a Vulkan driver (e.g. apt mesa-vulkan-drivers for the software one) or use --device cpu")]
    NoAdapter {
        /// `GPU` or `hardware GPU`.
        kind: &'static str,
        /// What was enumerated.
        tried: String,
    },
    /// The adapter refused a device.
    #[error("the adapter {adapter} refused a device: {message}")]
    Device {
        /// The adapter's line.
        adapter: String,
        /// wgpu's message.
        message: String,
    },
    /// A stage failed on the device (validation, device loss, a readback that did not map).
    #[error("GPU stage {stage}: {message}")]
    Stage {
        /// The stage.
        stage: &'static str,
        /// What went wrong.
        message: String,
    },
    /// The input cannot run on the device.
    #[error("{0}")]
    Unsupported(String),
}

/// Adapter, device and queue.
pub struct GpuContext {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// What the adapter says about itself.
    pub info: wgpu::AdapterInfo,
    /// Errors reported by the device since the last [`GpuContext::check`].
    errors: Arc<Mutex<Vec<String>>>,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuContext")
            .field("adapter", &self.adapter_line())
            .finish()
    }
}

/// Preference of an adapter kind (lower first); `None` for kinds [`Choice::Hardware`] refuses.
fn rank(t: wgpu::DeviceType) -> (u8, bool) {
    match t {
        wgpu::DeviceType::DiscreteGpu => (0, true),
        wgpu::DeviceType::IntegratedGpu => (1, true),
        wgpu::DeviceType::VirtualGpu => (2, true),
        wgpu::DeviceType::Cpu => (3, false),
        wgpu::DeviceType::Other => (4, false),
    }
}

/// The adapter's line: name, API, kind.
pub fn adapter_line(info: &wgpu::AdapterInfo) -> String {
    let kind = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => "discrete GPU",
        wgpu::DeviceType::IntegratedGpu => "integrated GPU",
        wgpu::DeviceType::VirtualGpu => "virtual GPU",
        wgpu::DeviceType::Cpu => "software (CPU)",
        wgpu::DeviceType::Other => "other",
    };
    let driver = if info.driver_info.is_empty() {
        String::new()
    } else {
        format!(", driver {}", info.driver_info)
    };
    format!("{} ({:?}, {kind}{driver})", info.name, info.backend)
}

impl GpuContext {
    /// Opens the best adapter `choice` accepts.
    pub fn open(choice: Choice) -> Result<Arc<GpuContext>, GpuError> {
        let backends =
            wgpu::Backends::from_env().unwrap_or(wgpu::Backends::VULKAN | wgpu::Backends::METAL | wgpu::Backends::DX12);
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = backends;
        // no validation layers unless WGPU_VALIDATION / WGPU_DEBUG ask for them
        desc.flags = wgpu::InstanceFlags::empty().with_env();
        let instance = wgpu::Instance::new(desc);
        let adapters = pollster::block_on(instance.enumerate_adapters(backends));
        let tried = if adapters.is_empty() {
            let names: Vec<&str> = backends.iter_names().map(|(n, _)| n).collect();
            format!("none on {}", names.join(", "))
        } else {
            adapters
                .iter()
                .map(|a| adapter_line(&a.get_info()))
                .collect::<Vec<_>>()
                .join("; ")
        };
        let best = adapters
            .into_iter()
            .filter(|a| choice == Choice::Any || rank(a.get_info().device_type).1)
            .min_by_key(|a| rank(a.get_info().device_type).0);
        let Some(adapter) = best else {
            return Err(GpuError::NoAdapter {
                kind: match choice {
                    Choice::Any => "GPU",
                    Choice::Hardware => "hardware GPU",
                },
                tried,
            });
        };
        let info = adapter.get_info();
        // 64-bit floats where the adapter has them: the march's rays are then the CPU's to the bit (march.rs)
        let features = adapter.features() & wgpu::Features::SHADER_F64;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("pixtrack"),
            required_features: features,
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device {
            adapter: adapter_line(&info),
            message: e.to_string(),
        })?;
        let errors: Arc<Mutex<Vec<String>>> = Arc::default();
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(e.to_string());
            }
        }));
        let lost = errors.clone();
        device.set_device_lost_callback(move |reason, message| {
            if let Ok(mut v) = lost.lock() {
                v.push(format!("device lost ({reason:?}): {message}"));
            }
        });
        tracing::debug!("GPU adapter: {}", adapter_line(&info));
        Ok(Arc::new(GpuContext {
            device,
            queue,
            info,
            errors,
        }))
    }

    /// Whether shaders may use 64-bit floats.
    pub fn has_f64(&self) -> bool {
        self.device.features().contains(wgpu::Features::SHADER_F64)
    }

    /// The adapter's line ([`adapter_line`]).
    pub fn adapter_line(&self) -> String {
        adapter_line(&self.info)
    }

    /// `Err` with the first error the device reported since the last check.
    pub fn check(&self, stage: &'static str) -> Result<(), GpuError> {
        let mut v = self.errors.lock().map_err(|_| GpuError::Stage {
            stage,
            message: "error log poisoned".into(),
        })?;
        let first = v.drain(..).next();
        match first {
            Some(message) => Err(GpuError::Stage { stage, message }),
            None => Ok(()),
        }
    }

    /// A storage buffer holding `data` (at least 4 bytes: wgpu refuses empty bindings).
    pub fn storage_init(&self, label: &str, data: &[u8], extra: wgpu::BufferUsages) -> wgpu::Buffer {
        use wgpu::util::DeviceExt;
        let padded;
        let contents = if data.len() < 4 {
            padded = [data, &[0u8; 4][..4 - data.len()]].concat();
            &padded[..]
        } else {
            data
        };
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents,
            usage: wgpu::BufferUsages::STORAGE | extra,
        })
    }

    /// An uninitialised storage buffer of `bytes` bytes (at least 4).
    pub fn storage(&self, label: &str, bytes: u64, extra: wgpu::BufferUsages) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.max(4).next_multiple_of(4),
            usage: wgpu::BufferUsages::STORAGE | extra,
            mapped_at_creation: false,
        })
    }

    /// A uniform buffer holding `data`.
    pub fn uniform(&self, label: &str, data: &[u8]) -> wgpu::Buffer {
        use wgpu::util::DeviceExt;
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: data,
            usage: wgpu::BufferUsages::UNIFORM,
        })
    }

    /// A compute pipeline of `entry` in `module`, its bind group layout taken from the shader.
    pub fn pipeline(&self, module: &wgpu::ShaderModule, entry: &str) -> wgpu::ComputePipeline {
        self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: None,
            module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        })
    }

    /// A bind group of `pipeline`'s group 0 with `buffers` at bindings 0, 1, ….
    pub fn bind(&self, pipeline: &wgpu::ComputePipeline, buffers: &[&wgpu::Buffer]) -> wgpu::BindGroup {
        let at: Vec<(u32, &wgpu::Buffer)> = buffers.iter().enumerate().map(|(i, b)| (i as u32, *b)).collect();
        self.bind_at(pipeline, &at)
    }

    /// A bind group of `pipeline`'s group 0 with each `(binding, buffer)`.
    pub fn bind_at(&self, pipeline: &wgpu::ComputePipeline, buffers: &[(u32, &wgpu::Buffer)]) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .map(|(i, b)| wgpu::BindGroupEntry {
                binding: *i,
                resource: b.as_entire_binding(),
            })
            .collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        })
    }

    /// Submits `encoder` after copying each `(buffer, bytes)` into one staging buffer, waits, and returns the bytes
    /// of each, in order.
    pub fn submit_and_read(
        &self,
        stage: &'static str,
        mut encoder: wgpu::CommandEncoder,
        reads: &[(&wgpu::Buffer, u64)],
    ) -> Result<Vec<Vec<u8>>, GpuError> {
        let sizes: Vec<u64> = reads.iter().map(|(_, n)| n.next_multiple_of(4)).collect();
        let total: u64 = sizes.iter().sum::<u64>().max(4);
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: total,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut at = 0u64;
        for ((buf, _), n) in reads.iter().zip(&sizes) {
            if *n > 0 {
                encoder.copy_buffer_to_buffer(buf, 0, &staging, at, *n);
            }
            at += n;
        }
        self.queue.submit([encoder.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Stage {
                stage,
                message: e.to_string(),
            })?;
        self.check(stage)?;
        rx.recv()
            .map_err(|e| GpuError::Stage {
                stage,
                message: e.to_string(),
            })?
            .map_err(|e| GpuError::Stage {
                stage,
                message: e.to_string(),
            })?;
        let view = staging.get_mapped_range(..).map_err(|e| GpuError::Stage {
            stage,
            message: e.to_string(),
        })?;
        let mut out = Vec::with_capacity(reads.len());
        let mut at = 0usize;
        for ((_, n), padded) in reads.iter().zip(&sizes) {
            out.push(view[at..at + *n as usize].to_vec());
            at += *padded as usize;
        }
        drop(view);
        staging.unmap();
        Ok(out)
    }
}
