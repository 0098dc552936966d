//! The one error enum of this crate.

/// Everything that can go wrong building or running the model on a device.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    /// Parameters that do not fit their level (missing or unknown keys, shapes, complex values,
    /// NaN or Inf).
    #[error(transparent)]
    Params(#[from] qcreep_params::ParamsError),
    /// Dtype not available on the device.
    #[error("dtype {dtype} is not supported on this device")]
    DtypeUnsupported {
        /// The dtype.
        dtype: &'static str,
    },
    /// Unknown device name.
    #[error("unknown device {name:?} (known: flex, ndarray, wgpu, wgpu-fusion, cpu, cuda)")]
    UnknownDevice {
        /// The name given.
        name: String,
    },
    /// The device kind is not compiled into this build.
    #[error("device {name} is not compiled into this build: {why}")]
    NotCompiled {
        /// The device.
        name: &'static str,
        /// Why, and which build has it.
        why: &'static str,
    },
    /// The device is compiled in but cannot be opened here.
    #[error("device {name} is not available on this machine: {why}")]
    DeviceUnavailable {
        /// The device.
        name: &'static str,
        /// Why.
        why: String,
    },
    /// A primitive or convolution path that does not exist (`--embedding`, `--expm`, `--conv`).
    #[error("{path}: {what}")]
    Format {
        /// The option.
        path: String,
        /// What was expected and what was found.
        what: String,
    },
}

impl BackendError {
    /// An unknown-name error: the option (or field) and what is wrong.
    pub fn format(path: impl std::fmt::Display, what: impl Into<String>) -> Self {
        BackendError::Format { path: path.to_string(), what: what.into() }
    }
}
