//! What a command returns: [`Error`], and [`Error::exit_code`], the one place a failure
//! becomes an exit code: 2 for bad input (an [`InputError`], or a config that does not load),
//! 130 for a stop on a signal, 1 for everything else (the machine, the files, the run).

use psac::config::ConfigError;
pub use psac::error::InputError;
use std::fmt;

/// Why a command failed.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Bad input (exit 2).
    #[error(transparent)]
    Input(#[from] InputError),
    /// A config that does not load or validate (exit 2).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Stopped by SIGINT / SIGTERM after a checkpoint; says how to continue (exit 130).
    #[error("{0}")]
    Interrupted(String),
    /// The machine, a file or the run failed (exit 1).
    #[error("{0:#}")]
    Failed(anyhow::Error),
}

impl Error {
    /// The process exit code: the one place it is decided.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Input(_) | Error::Config(_) => 2,
            Error::Interrupted(_) => 130,
            Error::Failed(_) => 1,
        }
    }

    /// A failure that is not the user's input (exit 1).
    pub fn failed(e: impl fmt::Display) -> Error {
        Error::Failed(anyhow::anyhow!("{e}"))
    }
}

impl From<std::io::Error> for Error {
    fn from(e: std::io::Error) -> Self {
        Error::Failed(e.into())
    }
}

impl From<psac::gpu::DeviceError> for Error {
    /// An adapter the user named that matches none is their input to fix (exit 2); no
    /// adapter at all, or one that refuses the device, is a failure of the machine (exit 1).
    fn from(e: psac::gpu::DeviceError) -> Self {
        match e {
            psac::gpu::DeviceError::NoMatch { choice, available } => {
                use psac::gpu::AdapterChoice;
                let value = match choice {
                    AdapterChoice::Auto => "auto".to_string(),
                    AdapterChoice::Gpu => "gpu".to_string(),
                    AdapterChoice::Software => "software".to_string(),
                    AdapterChoice::Named(name) => name,
                };
                Error::Input(InputError::new(
                    "--adapter (or PSAC_ADAPTER)",
                    value,
                    format!("matches no adapter; available: {}", available.join("; ")),
                ))
            }
            e => Error::Failed(e.into()),
        }
    }
}

impl From<psac::train::TrainError> for Error {
    fn from(e: psac::train::TrainError) -> Self {
        use psac::train::TrainError;
        match e {
            TrainError::Input(e) => Error::Input(e),
            // A run's config.toml that does not load is bad input, as for `psac check`.
            TrainError::Config(e) => Error::Config(e),
            // A checkpoint that fails its checks is the user's file to fix or replace.
            TrainError::Checkpoint(psac::train::checkpoint::CheckpointError::Invalid {
                path,
                message,
            }) => Error::Input(InputError::about(
                format!("checkpoint {}", path.display()),
                message,
            )),
            // A FIFO, directory or oversized file where the checkpoint belongs (refused by
            // name when opened) is the user's to fix too; said once (the cause is the message).
            TrainError::Checkpoint(psac::train::checkpoint::CheckpointError::Io {
                path,
                source,
            }) if source.kind() == std::io::ErrorKind::InvalidInput => Error::Input(
                InputError::about(format!("checkpoint {}", path.display()), source.to_string()),
            ),
            TrainError::Checkpoint(psac::train::checkpoint::CheckpointError::Io {
                path,
                source,
            }) => Error::failed(format!("checkpoint {}: {source}", path.display())),
            e @ (TrainError::Interrupted { .. } | TrainError::PrefillInterrupted { .. }) => {
                Error::Interrupted(e.to_string())
            }
            other => Error::Failed(anyhow::anyhow!(other)),
        }
    }
}
