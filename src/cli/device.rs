//! Opening what a command runs on: `--device` and `--adapter` (else `PSAC_ADAPTER`) to a wgpu
//! context, or to the CPU path; the adapter chosen is said on stderr.

use super::{CliError, Device};
use crate::gpu::{AdapterChoice, GpuContext};

/// Opens the wgpu device for `device` (`--adapter` beats `PSAC_ADAPTER`).
pub fn open_device(device: Device, adapter: Option<&str>) -> Result<GpuContext, CliError> {
    let choice = match (device, adapter) {
        (Device::Software, _) => AdapterChoice::Software,
        (_, Some(a)) => AdapterChoice::parse(a),
        _ => AdapterChoice::from_env(),
    };
    let ctx = GpuContext::new(&choice).map_err(device_error)?;
    eprintln!("adapter: {}", ctx.summary);
    Ok(ctx)
}

/// An adapter the user named that matches none is their input to fix (exit 2); no adapter
/// at all, or one that refuses the device, is a failure of the machine (exit 1).
fn device_error(e: crate::gpu::DeviceError) -> CliError {
    match e {
        e @ crate::gpu::DeviceError::NoMatch { .. } => CliError::Invalid(e.to_string()),
        e => CliError::Failed(e.into()),
    }
}

/// `--device auto`: a real GPU (or the adapter named by --adapter / PSAC_ADAPTER), else `None`
/// for the CPU path.
pub fn auto_device(adapter: Option<&str>) -> Result<Option<GpuContext>, CliError> {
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
        Err(crate::gpu::DeviceError::NoMatch { available, .. }) if !asked => {
            eprintln!(
                "no real GPU (adapters: {}); using the CPU path (--device software runs the GPU path on the software adapter)",
                available.join("; ")
            );
            Ok(None)
        }
        // An adapter was named (--adapter, PSAC_ADAPTER) and none matches: refuse, rather
        // than quietly train somewhere else.
        Err(e @ crate::gpu::DeviceError::NoMatch { .. }) => Err(device_error(e)),
        Err(e) => {
            eprintln!("no real GPU ({e}); using the CPU path");
            Ok(None)
        }
    }
}

/// The swarm backend for `device`.
pub(crate) fn pso_backend(
    device: Device,
    adapter: Option<&str>,
) -> Result<crate::planner::Backend, CliError> {
    use crate::planner::Backend;
    Ok(match device {
        Device::Cpu => Backend::Cpu,
        Device::Auto => auto_device(adapter)?.map_or(Backend::Cpu, Backend::Gpu),
        Device::Gpu | Device::Software => Backend::Gpu(open_device(device, adapter)?),
    })
}
