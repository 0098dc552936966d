//! # qcreep-data — file formats and datasets
//!
//! Everything qcreep reads from or writes to disk that is not a report, with no Burn:
//!
//! - [`npz`]: `.npy` / `.npz` reading and writing (the authors' PyTorch `state_dict` as P.npz,
//!   inputs, outputs, checkpoints), every header checked before anything is allocated from it;
//! - [`datasets`]: MNIST / Fashion-MNIST IDX, CSV and CIFAR-10 readers, preprocessed as docs/spec.md §7,
//!   the dataset search path and the seeded class-balanced subsets;
//! - [`fetch`]: `qcreep data fetch`, downloads pinned by SHA-256 (the only network code);
//! - [`interop`]: the authors' Equinox checkpoints (docs/spec.md §8) as a state dict.
//!
//! The parameters themselves (names, shapes, validation) are `qcreep-params`; the model that
//! uses them is `qcreep-backends`.
#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod datasets;
pub mod error;
pub mod fetch;
pub mod interop;
pub mod npz;

pub use error::DataError;
