//! The device context: adapter choice (a real GPU first, else the software fallback), the one
//! host read-back site, launch planning (workgroups, bindings), and the burn ↔ wgpu buffer
//! bridge ([`bridge`]). No domain code: shader assembly with its injected constants is
//! `kernels::shader`.
//!
//! The context keeps the wgpu instance, adapter, device and queue together so that burn's wgpu
//! backend can later be initialised on the very same device (`WgpuSetup { instance, adapter,
//! device, queue, backend }`): the device is requested the way cubecl requests its own (the
//! adapter's features minus `MAPPABLE_PRIMARY_BUFFERS`, the adapter's limits).

pub mod bridge;
pub mod device;

use std::fmt;
use wgpu::util::DeviceExt;

/// Which adapter to use: `PSAC_ADAPTER` = `auto` (default), `gpu`, `software`, or a
/// case-insensitive substring of an adapter's name.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum AdapterChoice {
    /// The best real GPU, else the software adapter.
    #[default]
    Auto,
    /// A real GPU (discrete, integrated or virtual) or fail.
    Gpu,
    /// The CPU (software) adapter, e.g. Mesa lavapipe.
    Software,
    /// The first adapter whose name contains this text.
    Named(String),
}

impl AdapterChoice {
    /// Parses `auto | gpu | software | <name>`.
    pub fn parse(s: &str) -> AdapterChoice {
        match s.trim().to_ascii_lowercase().as_str() {
            "" | "auto" => AdapterChoice::Auto,
            "gpu" => AdapterChoice::Gpu,
            "software" | "cpu" => AdapterChoice::Software,
            _ => AdapterChoice::Named(s.trim().to_string()),
        }
    }

    /// The choice in `PSAC_ADAPTER`, or `auto`.
    pub fn from_env() -> AdapterChoice {
        std::env::var("PSAC_ADAPTER")
            .map(|s| AdapterChoice::parse(&s))
            .unwrap_or_default()
    }
}

/// Why no device could be had.
#[derive(Debug)]
pub enum DeviceError {
    /// No adapter at all.
    NoAdapter,
    /// Adapters exist, but none fits the choice.
    NoMatch {
        /// What was asked for.
        choice: AdapterChoice,
        /// The adapters there are.
        available: Vec<String>,
    },
    /// The adapter refused the device request.
    Request(String),
}

impl fmt::Display for DeviceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DeviceError::NoAdapter => write!(
                f,
                "no GPU adapter found (wgpu saw none on any backend). Install a GPU driver, or the \
                 software Vulkan adapter: apt-get install mesa-vulkan-drivers libvulkan1"
            ),
            DeviceError::NoMatch { choice, available } => write!(
                f,
                "the adapter choice {choice:?} (--adapter or PSAC_ADAPTER) matches no adapter; available: {}",
                available.join("; ")
            ),
            DeviceError::Request(m) => write!(f, "the adapter refused the device request: {m}"),
        }
    }
}

impl std::error::Error for DeviceError {}

/// What is reported about the adapter in every bench and run output.
#[derive(Debug, Clone, serde::Serialize)]
pub struct AdapterSummary {
    /// The adapter's name, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)".
    pub name: String,
    /// Vulkan, Metal, Dx12, Gl.
    pub backend: String,
    /// DiscreteGpu, IntegratedGpu, VirtualGpu, Cpu, Other.
    pub device_type: String,
    /// Driver name and version.
    pub driver: String,
    /// The limits psac plans its buffers and launches with.
    pub limits: AdapterLimits,
    /// The smallest and largest subgroup size the adapter reports (0 where it reports none).
    pub subgroup_sizes: [u32; 2],
    /// The adapter's features (wgpu's names).
    pub features: Vec<String>,
}

/// The adapter limits that bound psac's buffers and launches.
#[derive(Debug, Clone, serde::Serialize)]
pub struct AdapterLimits {
    /// Bytes one storage binding may span (a replay column, a swarm's particles).
    pub max_storage_buffer_binding_size: u64,
    /// Bytes one buffer may hold.
    pub max_buffer_size: u64,
    /// Storage bindings one shader stage may use.
    pub max_storage_buffers_per_shader_stage: u32,
    /// Workgroups per dimension of one dispatch.
    pub max_compute_workgroups_per_dimension: u32,
    /// Invocations per workgroup.
    pub max_compute_invocations_per_workgroup: u32,
    /// Workgroup-shared memory per workgroup (bytes).
    pub max_compute_workgroup_storage_size: u32,
}

impl AdapterLimits {
    fn of(l: &wgpu::Limits) -> AdapterLimits {
        AdapterLimits {
            max_storage_buffer_binding_size: l.max_storage_buffer_binding_size,
            max_buffer_size: l.max_buffer_size,
            max_storage_buffers_per_shader_stage: l.max_storage_buffers_per_shader_stage,
            max_compute_workgroups_per_dimension: l.max_compute_workgroups_per_dimension,
            max_compute_invocations_per_workgroup: l.max_compute_invocations_per_workgroup,
            max_compute_workgroup_storage_size: l.max_compute_workgroup_storage_size,
        }
    }
}

impl fmt::Display for AdapterSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} ({}, {}, {})",
            self.name, self.backend, self.device_type, self.driver
        )
    }
}

/// One wgpu device and everything needed to share it.
pub struct GpuContext {
    /// The instance the adapter came from.
    pub instance: wgpu::Instance,
    /// The chosen adapter.
    pub adapter: wgpu::Adapter,
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// The adapter's description.
    pub summary: AdapterSummary,
    /// burn's device on this same wgpu device, registered on first use.
    burn: std::sync::OnceLock<Result<burn::tensor::Device, String>>,
}

fn type_rank(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

fn backend_rank(b: wgpu::Backend) -> u32 {
    match b {
        wgpu::Backend::Vulkan | wgpu::Backend::Metal | wgpu::Backend::Dx12 => 0,
        _ => 1,
    }
}

/// How adapters are preferred (lowest first): real GPUs before software ones; among them
/// Vulkan, Metal and DX12 before OpenGL (a GL adapter of a GPU whose Vulkan driver is missing
/// comes after every Vulkan one); then discrete, integrated, virtual.
pub fn preference(t: wgpu::DeviceType, b: wgpu::Backend) -> (u32, u32, u32) {
    (u32::from(!is_real_gpu(t)), backend_rank(b), type_rank(t))
}

fn is_real_gpu(t: wgpu::DeviceType) -> bool {
    matches!(
        t,
        wgpu::DeviceType::DiscreteGpu
            | wgpu::DeviceType::IntegratedGpu
            | wgpu::DeviceType::VirtualGpu
    )
}

impl GpuContext {
    /// The adapter `PSAC_ADAPTER` names (default: the best real GPU, else software).
    pub fn from_env() -> Result<GpuContext, DeviceError> {
        Self::new(&AdapterChoice::from_env())
    }

    /// Picks an adapter and requests a device on it.
    pub fn new(choice: &AdapterChoice) -> Result<GpuContext, DeviceError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let mut adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
        if adapters.is_empty() {
            return Err(DeviceError::NoAdapter);
        }
        adapters.sort_by_key(|a| {
            let i = a.get_info();
            preference(i.device_type, i.backend)
        });
        let describe = |a: &wgpu::Adapter| {
            let i = a.get_info();
            format!("{} ({:?}, {:?})", i.name, i.backend, i.device_type)
        };
        let available: Vec<String> = adapters.iter().map(describe).collect();
        let pick = adapters.into_iter().find(|a| {
            let i = a.get_info();
            match choice {
                AdapterChoice::Auto => true,
                AdapterChoice::Gpu => is_real_gpu(i.device_type),
                AdapterChoice::Software => i.device_type == wgpu::DeviceType::Cpu,
                AdapterChoice::Named(n) => i.name.to_lowercase().contains(&n.to_lowercase()),
            }
        });
        let adapter = pick.ok_or_else(|| DeviceError::NoMatch {
            choice: choice.clone(),
            available,
        })?;
        let info = adapter.get_info();
        let features = adapter.features() - wgpu::Features::MAPPABLE_PRIMARY_BUFFERS;
        let desc = wgpu::DeviceDescriptor {
            label: Some("psac"),
            required_features: features,
            required_limits: adapter.limits(),
            // SAFETY: as cubecl does, so that burn's wgpu backend can share this device; psac's
            // own kernels use no experimental feature.
            experimental_features: unsafe { wgpu::ExperimentalFeatures::enabled() },
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&desc))
            .map_err(|e| DeviceError::Request(e.to_string()))?;
        let summary = AdapterSummary {
            name: info.name.clone(),
            backend: format!("{:?}", info.backend),
            device_type: format!("{:?}", info.device_type),
            driver: format!("{} {}", info.driver, info.driver_info)
                .trim()
                .to_string(),
            limits: AdapterLimits::of(&device.limits()),
            subgroup_sizes: [info.subgroup_min_size, info.subgroup_max_size],
            features: device
                .features()
                .iter_names()
                .map(|(name, _)| name.to_string())
                .collect(),
        };
        tracing::info!(adapter = %summary, "wgpu device ready");
        Ok(GpuContext {
            instance,
            adapter,
            device,
            queue,
            summary,
            burn: std::sync::OnceLock::new(),
        })
    }

    /// burn's wgpu backend on this context's device and queue (no second device): registered
    /// once, the same burn device after that. Tensors on it can be read and written by the
    /// psac kernels through device-side copies.
    pub fn burn_device(&self) -> Result<burn::tensor::Device, String> {
        self.burn
            .get_or_init(|| {
                let setup = burn::tensor::wgpu::WgpuSetup {
                    instance: self.instance.clone(),
                    adapter: self.adapter.clone(),
                    device: self.device.clone(),
                    queue: self.queue.clone(),
                    backend: self.adapter.get_info().backend,
                };
                burn::tensor::Device::wgpu_options()
                    .setup(setup)
                    .init()
                    .map_err(|e| {
                        format!("burn could not use the wgpu device {}: {e}", self.summary)
                    })
            })
            .clone()
    }

    /// Blocks until `submission` has finished on the device.
    pub fn wait(&self, submission: wgpu::SubmissionIndex) {
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(submission),
                timeout: None,
            })
            .expect("the device is lost");
    }

    /// The largest storage-buffer binding this device accepts (bytes), or less where a test
    /// lowered it ([`plan_with_max_binding`]).
    pub fn max_binding(&self) -> u64 {
        self.device
            .limits()
            .max_storage_buffer_binding_size
            .min(self.device.limits().max_buffer_size)
            .min(BINDING_CAP.load(std::sync::atomic::Ordering::SeqCst))
    }

    /// A storage buffer holding `data`.
    pub fn storage_from<T: bytemuck::Pod>(&self, label: &str, data: &[T]) -> wgpu::Buffer {
        // wgpu rejects bindings smaller than one element: an empty input gets 256 zero bytes.
        let bytes: &[u8] = bytemuck::cast_slice(data);
        let padded;
        let contents = if bytes.is_empty() {
            padded = vec![0u8; 256];
            &padded[..]
        } else {
            bytes
        };
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_SRC
                    | wgpu::BufferUsages::COPY_DST,
            })
    }

    /// A uniform buffer holding `value`.
    pub fn uniform_from<T: bytemuck::Pod>(&self, label: &str, value: &T) -> wgpu::Buffer {
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::bytes_of(value),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            })
    }

    /// An output storage buffer of `len` 32-bit words, every word set to the NaN sentinel so
    /// that an element the kernel never writes reads back as NaN (or as 0x7FC00000 in a u32
    /// field), never as a plausible 0.
    pub fn poisoned_output(&self, label: &str, words: usize) -> wgpu::Buffer {
        let poison = vec![POISON; words.max(4)];
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::cast_slice(&poison),
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_SRC
                    | wgpu::BufferUsages::COPY_DST,
            })
    }

    /// The one host read-back site: copies `bytes` bytes of `buffer` to the host, waiting for
    /// the queue. Everything that leaves the device goes through here.
    pub fn read_back<T: bytemuck::Pod>(&self, buffer: &wgpu::Buffer, bytes: u64) -> Vec<T> {
        self.read_back_many(&[(buffer, bytes)])
            .pop()
            .expect("one region")
    }

    /// Several buffers' leading bytes in one copy, one submit and one wait (each region's size
    /// a multiple of 4).
    pub fn read_back_many<T: bytemuck::Pod>(
        &self,
        regions: &[(&wgpu::Buffer, u64)],
    ) -> Vec<Vec<T>> {
        let total: u64 = regions.iter().map(|(_, b)| *b).sum();
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("psac read-back"),
            size: total.max(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self.device.create_command_encoder(&Default::default());
        let mut offset = 0;
        for (buffer, bytes) in regions {
            enc.copy_buffer_to_buffer(buffer, 0, &staging, offset, *bytes);
            offset += bytes;
        }
        self.queue.submit([enc.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .expect("the device is lost");
        rx.recv()
            .expect("map callback ran")
            .expect("read-back mapping failed");
        let out = {
            let view = staging.get_mapped_range(..).expect("mapped");
            let mut at = 0usize;
            regions
                .iter()
                .map(|(_, bytes)| {
                    let part =
                        bytemuck::cast_slice::<u8, T>(&view[at..at + *bytes as usize]).to_vec();
                    at += *bytes as usize;
                    part
                })
                .collect()
        };
        staging.unmap();
        out
    }
}

/// The NaN bit pattern output buffers are filled with before a kernel runs.
pub const POISON: u32 = 0x7FC0_0000;

/// Threads per workgroup of every psac kernel (injected into the shaders as `WORKGROUP_SIZE`).
pub const WORKGROUP_SIZE: u32 = 64;

/// Workgroups per dimension the WebGPU limits guarantee.
const MAX_GROUPS_PER_DIM: u32 = 65_535;

/// The per-dimension workgroup count launches are planned with (normally
/// [`MAX_GROUPS_PER_DIM`]).
static GROUPS_PER_DIM: std::sync::atomic::AtomicU32 =
    std::sync::atomic::AtomicU32::new(MAX_GROUPS_PER_DIM);

/// Lowers the workgroups per dimension that launches are planned with, for the whole
/// process, so that a test reaches the 2-D dispatch path (a launch of more than this many
/// workgroups) with small inputs on any adapter. Values are clamped to 1..=65,535.
pub fn plan_launches_with_groups_per_dim(n: u32) {
    GROUPS_PER_DIM.store(
        n.clamp(1, MAX_GROUPS_PER_DIM),
        std::sync::atomic::Ordering::SeqCst,
    );
}

/// A cap on [`GpuContext::max_binding`] (none by default).
static BINDING_CAP: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(u64::MAX);

/// Caps the storage binding size psac plans with, for the whole process, so that a test
/// reaches the chunked launches and the size refusals with small inputs on any adapter.
pub fn plan_with_max_binding(bytes: u64) {
    BINDING_CAP.store(bytes.max(1), std::sync::atomic::Ordering::SeqCst);
}

/// Workgroup counts `(x, y)` that cover `n` items; the shaders linearise
/// `i = gid.x + gid.y · (num_workgroups.x · WORKGROUP_SIZE)` and skip `i ≥ n`.
pub fn dispatch_size(n: u32) -> (u32, u32) {
    let limit = GROUPS_PER_DIM.load(std::sync::atomic::Ordering::SeqCst);
    let groups = n.div_ceil(WORKGROUP_SIZE).max(1);
    if groups <= limit {
        (groups, 1)
    } else {
        let y = groups.div_ceil(limit);
        (groups.div_ceil(y), y)
    }
}

#[cfg(test)]
mod tests {
    use super::preference;
    use wgpu::{Backend, DeviceType};

    #[test]
    fn real_gpus_on_vulkan_come_before_gl_and_software() {
        let mut list = [
            ("lavapipe", DeviceType::Cpu, Backend::Vulkan),
            ("gl discrete", DeviceType::DiscreteGpu, Backend::Gl),
            ("llvmpipe gl", DeviceType::Cpu, Backend::Gl),
            (
                "vulkan integrated",
                DeviceType::IntegratedGpu,
                Backend::Vulkan,
            ),
            ("vulkan discrete", DeviceType::DiscreteGpu, Backend::Vulkan),
            (
                "metal integrated",
                DeviceType::IntegratedGpu,
                Backend::Metal,
            ),
        ];
        list.sort_by_key(|(_, t, b)| preference(*t, *b));
        let order: Vec<&str> = list.iter().map(|x| x.0).collect();
        assert_eq!(
            order,
            [
                "vulkan discrete",
                "vulkan integrated",
                "metal integrated",
                "gl discrete",
                "lavapipe",
                "llvmpipe gl"
            ]
        );
    }
}
