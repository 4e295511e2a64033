//! Opening what a command runs on: `--device` and `--adapter` (else `PSAC_ADAPTER`) to the one
//! [`Backend`] (or, for the GPU-only commands, a wgpu context), with the exit code of a
//! failure: an adapter the user named that matches none is bad input.

use super::{CliError, DeviceArgs};
use crate::device::{Backend, Device};
use crate::gpu::{DeviceError, GpuContext};

impl DeviceArgs {
    /// The backend of `--device` (else the command's `default`) and `--adapter`, opened once.
    pub fn backend(&self, default: Device) -> Result<Backend, CliError> {
        Backend::open(self.device_or(default), self.adapter()).map_err(device_error)
    }
}

/// The wgpu context for `device` (`gpu` or `software`; `adapter` beats `PSAC_ADAPTER`).
pub fn open_context(device: Device, adapter: Option<&str>) -> Result<GpuContext, CliError> {
    crate::device::open_context(device, adapter).map_err(device_error)
}

/// An adapter the user named that matches none is their input to fix (exit 2); no adapter
/// at all, or one that refuses the device, is a failure of the machine (exit 1).
fn device_error(e: DeviceError) -> CliError {
    match e {
        e @ DeviceError::NoMatch { .. } => CliError::Invalid(e.to_string()),
        e => CliError::Failed(e.into()),
    }
}
