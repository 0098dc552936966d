//! # qcreep-backends — the HybridNet on Burn tensors
//!
//! One model, written once against Burn 0.22's tensor API, run on any Burn device
//! (`flex`, `ndarray`, `wgpu`; `cpu` and `cuda` behind opt-in features). The backend is carried
//! by the [`burn::tensor::Device`], so several devices live side by side in one process.
//!
//! - [`complex`]: complex tensors as `(re, im)` pairs;
//! - [`expm`]: the matrix exponential and the data embedding (traits + Taylor implementations);
//! - [`eigen`]: the same two by eigendecomposition, with a Daleckii–Krein backward;
//! - [`pauli`]: the fast Pauli transform (two implementations);
//! - [`layers`], [`model`]: FlippedQuanv3x3, DataReUploadingLinear, HybridNet;
//! - [`state`], [`npz`]: parameters by the authors' PyTorch `state_dict` names, `.npy`/`.npz` I/O;
//! - [`data`]: IDX, CSV and CIFAR-10 readers (SPEC §7); [`interop`]: Equinox checkpoints;
//! - [`train`]: Adam, the two protocols, checkpoints and resume; [`rng`]: the random streams;
//! - [`drift`]: unitarity, Hermiticity and normalisation drift of a model (the study's metrics);
//! - [`device`]: the device catalogue.
#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod complex;
pub mod data;
pub mod device;
pub mod drift;
pub mod eigen;
pub mod expm;
pub mod fetch;
pub mod hostdru;
pub mod interop;
pub mod layers;
pub mod model;
pub mod npz;
pub mod pauli;
pub mod rng;
pub mod state;
pub mod train;

pub use device::{DeviceName, Precision};

/// Everything that can go wrong in this crate.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    /// A required parameter is missing.
    #[error("missing key {key}")]
    MissingKey {
        /// The state-dict name.
        key: String,
    },
    /// A key that the level does not have.
    #[error("unknown key {key} (level {level} has only: {expected})")]
    UnknownKey {
        /// The key found.
        key: String,
        /// The level.
        level: u8,
        /// The keys the level has.
        expected: String,
    },
    /// A parameter or input has the wrong shape.
    #[error("{key}: expected shape {expected}, found {found:?}")]
    Shape {
        /// The key or field.
        key: String,
        /// What was expected.
        expected: String,
        /// What was found.
        found: Vec<usize>,
    },
    /// A complex value where only real ones are allowed.
    #[error("{key}: complex values are only allowed for quantum parameters and their biases")]
    ComplexNotAllowed {
        /// The key.
        key: String,
    },
    /// NaN or Inf.
    #[error("{key}: non-finite value (NaN or Inf) at flat index {index}")]
    NonFinite {
        /// The key.
        key: String,
        /// Flat index of the first bad value.
        index: usize,
    },
    /// Level not 0, 1 or 2.
    #[error("level must be 0, 1 or 2, found {level}")]
    Level {
        /// The level given.
        level: u8,
    },
    /// Dtype not available on the device.
    #[error("dtype {dtype} is not supported on this device")]
    DtypeUnsupported {
        /// The dtype.
        dtype: &'static str,
    },
    /// Unknown device name.
    #[error("unknown device {name:?} (known: flex, ndarray, wgpu, cpu, cuda)")]
    UnknownDevice {
        /// The name given.
        name: String,
    },
    /// Unknown dtype name.
    #[error("unknown dtype {name:?} (known: f32, f64)")]
    UnknownDtype {
        /// The name given.
        name: String,
    },
    /// The device kind is not compiled into this build.
    #[error("device {name} is not compiled into this build (enable the cargo feature `{name}`)")]
    NotCompiled {
        /// The device.
        name: &'static str,
    },
    /// The device is compiled in but cannot be opened here.
    #[error("device {name} is not available on this machine: {why}")]
    DeviceUnavailable {
        /// The device.
        name: &'static str,
        /// Why.
        why: String,
    },
    /// An I/O error on a file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// NaN or Inf during training.
    #[error("non-finite values in training at epoch {epoch}, step {step}: {what}")]
    Fault {
        /// Epoch (1-based).
        epoch: usize,
        /// Step within the epoch (1-based).
        step: usize,
        /// What was non-finite and where.
        what: String,
    },
    /// NaN or Inf loss while scoring a dataset.
    #[error("non-finite loss {loss} on images {lo}..{hi}")]
    NonFiniteLoss {
        /// First image of the batch.
        lo: usize,
        /// One past the last.
        hi: usize,
        /// The loss.
        loss: f64,
    },
    /// A download whose SHA-256 is not the pinned one.
    #[error("{url}: SHA-256 mismatch: expected {expected}, found {found}; the file was deleted")]
    Checksum {
        /// Where it came from.
        url: String,
        /// The pinned digest.
        expected: String,
        /// The digest of what arrived.
        found: String,
    },
    /// A report could not be written.
    #[error(transparent)]
    Report(#[from] qcreep_reports::ReportError),
    /// A malformed file.
    #[error("{path}: {what}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong: the field, what was expected, what was found.
        what: String,
    },
}

impl BackendError {
    /// A malformed-file error: `path` (any displayable: a path or a name), and what is wrong.
    pub fn format(path: impl std::fmt::Display, what: impl Into<String>) -> Self {
        BackendError::Format { path: path.to_string(), what: what.into() }
    }
    /// An I/O error on a file.
    pub fn io(path: impl std::fmt::Display, source: std::io::Error) -> Self {
        BackendError::Io { path: path.to_string(), source }
    }
}
