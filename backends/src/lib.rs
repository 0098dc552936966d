//! # qcreep-backends — the HybridNet on Burn tensors
//!
//! One model, written once against Burn 0.22's tensor API, run on any Burn device
//! (`flex`, `ndarray`, `wgpu`; `cpu` and `cuda` behind opt-in features). The backend is carried
//! by the [`burn::tensor::Device`], so several devices live side by side in one process.
//! The model and nothing else: file formats and datasets are `qcreep-data`, training is
//! `qcreep-train`, and the host-side parameters (state-dict names, validation, random streams)
//! are `qcreep-params`.
//!
//! - [`complex`]: complex tensors as `(re, im)` pairs;
//! - [`primitives`]: the interfaces of the quantum primitives ([`primitives::MatrixExp`],
//!   [`primitives::DataEmbedding`]) and the embedded operator they hand to the layers;
//! - [`expm`]: their Taylor implementations;
//! - [`eigen`]: the eigensolvers grouped by algorithm (the per-matrix QL, the batched solver in
//!   the SIMD lanes, faer's, the nearly-normal Newton refinement of drifted complex generators)
//!   and the primitives' eigendecomposition implementations on them (Daleckii–Krein backward);
//!   [`factored`]: `W = V e^{isΛ} Vᵀ` in factors and its deferred adjoint;
//! - [`hostaffine`]: levels 0 and 1 as the affine map they are, its loss gradient in closed form
//!   on the host (the training step); [`hostquanv`]: FlippedQuanv3x3's derived kernel and its
//!   adjoint on the host (level 1's part of it);
//! - [`hostdru`]: the level-2 re-upload loop on the host with its hand-written adjoint;
//!   [`hostcheb`]: its forward alone without eigenvectors (Chebyshev on the tridiagonal form);
//!   [`hostconv`]: the composed feature convolution per sample inside it;
//! - [`pauli`]: the fast Pauli transform (two implementations);
//! - [`layers`], [`model`]: FlippedQuanv3x3, DataReUploadingLinear, HybridNet;
//! - [`loss`]: the cross-entropy on the host and the seed gradient of the backward;
//! - [`device`]: the device catalogue and the working precision.
#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod complex;
pub mod device;
pub mod eigen;
pub mod error;
pub mod expm;
pub mod factored;
pub mod hostaffine;
pub mod hostcheb;
pub mod hostconv;
pub mod hostdru;
pub mod hostquanv;
pub mod layers;
pub mod loss;
pub mod model;
pub mod pauli;
pub mod primitives;

pub use device::{DeviceName, Precision, PrecisionExt};
pub use error::BackendError;
