//! Why a config could not be used.

use std::fmt;
use std::path::PathBuf;

/// Why a config could not be used.
#[derive(Debug)]
pub enum ConfigError {
    /// The file could not be read.
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The TOML is malformed, has an unknown key or a value of the wrong type.
    Parse {
        /// The file or text it came from.
        origin: String,
        /// What is wrong, and where.
        message: String,
    },
    /// A `--set` override is malformed or addresses nothing.
    Override {
        /// The `--set` argument.
        arg: String,
        /// What is wrong with it.
        message: String,
    },
    /// Values are out of range; one problem each.
    Invalid(Vec<crate::error::InputError>),
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConfigError::Io { path, source } => {
                write!(f, "cannot read config {}: {source}", path.display())
            }
            ConfigError::Parse { origin, message } => write!(f, "{origin}: {message}"),
            ConfigError::Override { arg, message } => write!(f, "--set {arg}: {message}"),
            ConfigError::Invalid(list) => {
                write!(f, "invalid config:")?;
                for m in list {
                    write!(f, "\n  {m}")?;
                }
                Ok(())
            }
        }
    }
}

impl std::error::Error for ConfigError {}
