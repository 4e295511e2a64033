//! Where work runs: a [`Backend`], opened once ([`Backend::Cpu`], [`Backend::auto`],
//! [`Backend::gpu`], [`Backend::software`]), which hands out both psac's [`GpuContext`] (the
//! kernels: env, swarms) and the burn device (the learner). Every command and the sweep take a
//! `Backend`.

use crate::gpu::{AdapterChoice, DeviceError, GpuContext};

/// Where work runs: the CPU path, or one wgpu device shared by the kernels and burn.
#[allow(clippy::large_enum_variant)] // one per process; moved, never copied in bulk
pub enum Backend {
    /// rayon over the model (env, swarms) and burn's flex CPU backend (learner).
    Cpu,
    /// The WGSL kernels and burn's wgpu backend on this one device.
    Gpu(GpuContext),
}

impl Backend {
    /// A real GPU (the adapter `adapter`, else `PSAC_ADAPTER`, names, when one is named), else
    /// the CPU path when none was named (and says so on stderr). An adapter named that matches
    /// none is an error. The chosen adapter is printed on stderr.
    pub fn auto(adapter: Option<&str>) -> Result<Backend, DeviceError> {
        Ok(auto(adapter)?.map_or(Backend::Cpu, Backend::Gpu))
    }

    /// The WGSL kernels on the adapter `adapter` (else `PSAC_ADAPTER`) picks: a real GPU if
    /// there is one, else the software adapter (with a warning on stderr).
    pub fn gpu(adapter: Option<&str>) -> Result<Backend, DeviceError> {
        gpu_context(adapter).map(Backend::Gpu)
    }

    /// The WGSL kernels on the software adapter (Mesa lavapipe).
    pub fn software() -> Result<Backend, DeviceError> {
        software_context().map(Backend::Gpu)
    }

    /// Where work runs, in words: "cpu", or the adapter's name.
    pub fn describe(&self) -> String {
        match self {
            Backend::Cpu => "cpu".into(),
            Backend::Gpu(ctx) => ctx.summary.name.clone(),
        }
    }

    /// The largest storage binding (bytes) one tensor may take where tensors live in wgpu
    /// buffers; `None` on the CPU path (no such limit).
    pub fn max_binding(&self) -> Option<u64> {
        self.context().map(GpuContext::max_binding)
    }

    /// The wgpu context, on the GPU path.
    pub fn context(&self) -> Option<&GpuContext> {
        match self {
            Backend::Cpu => None,
            Backend::Gpu(ctx) => Some(ctx),
        }
    }

    /// The burn device of the learner: flex on the CPU path, else burn's wgpu backend on the
    /// context's device (no second device).
    pub fn burn_device(&self) -> Result<burn::tensor::Device, String> {
        match self {
            Backend::Cpu => Ok(burn::tensor::Device::flex()),
            Backend::Gpu(ctx) => ctx.burn_device(),
        }
    }
}

/// The wgpu context of [`Backend::gpu`].
pub fn gpu_context(adapter: Option<&str>) -> Result<GpuContext, DeviceError> {
    let choice = adapter.map_or_else(AdapterChoice::from_env, AdapterChoice::parse);
    let ctx = GpuContext::new(&choice)?;
    eprintln!("adapter: {}", ctx.summary);
    if ctx.adapter.get_info().device_type == wgpu::DeviceType::Cpu {
        eprintln!("{}", software_warning(&ctx.summary.name));
    }
    Ok(ctx)
}

/// The wgpu context of [`Backend::software`].
pub fn software_context() -> Result<GpuContext, DeviceError> {
    let ctx = GpuContext::new(&AdapterChoice::Software)?;
    eprintln!("adapter: {}", ctx.summary);
    Ok(ctx)
}

/// What `--device gpu` says when the only adapter is a software rasteriser.
pub fn software_warning(adapter: &str) -> String {
    format!(
        "warning: --device gpu found no real GPU and runs the GPU path on the software adapter \
         `{adapter}`, which emulates a GPU on the CPU: expect it to be 10x or more slower than \
         the CPU path (--device cpu, which --device auto chooses here); it exists to test the \
         kernels"
    )
}

/// `Auto`: a real GPU (or the adapter named by `adapter` / `PSAC_ADAPTER`), else `None` for the
/// CPU path.
fn auto(adapter: Option<&str>) -> Result<Option<GpuContext>, DeviceError> {
    let named = adapter
        .map(str::to_string)
        .or_else(|| std::env::var("PSAC_ADAPTER").ok());
    let asked = named.is_some();
    let choice = named
        .map(|a| AdapterChoice::parse(&a))
        .unwrap_or(AdapterChoice::Gpu);
    match GpuContext::new(&choice) {
        Ok(ctx) => {
            eprintln!("adapter: {}", ctx.summary);
            Ok(Some(ctx))
        }
        // Nothing was asked for: say what was found, not which setting failed.
        Err(DeviceError::NoMatch { available, .. }) if !asked => {
            eprintln!(
                "no real GPU (adapters: {}); using the CPU path (--device software runs the GPU path on the software adapter)",
                available.join("; ")
            );
            Ok(None)
        }
        // An adapter was named (--adapter, PSAC_ADAPTER) and none matches: refuse, rather
        // than quietly train somewhere else.
        Err(e @ DeviceError::NoMatch { .. }) => Err(e),
        Err(e) => {
            eprintln!("no real GPU ({e}); using the CPU path");
            Ok(None)
        }
    }
}
