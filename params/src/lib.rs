//! # qcreep-params — the model's parameters on the host
//!
//! What every qcreep crate shares about parameters, with no Burn, no tensors and no files:
//!
//! - [`state`]: [`HostArray`] and [`StateDict`], the parameters by the authors' PyTorch
//!   `state_dict` names (docs/cli.md), each level's keys and shapes ([`state::expected_keys`]) and the
//!   validation every importer goes through ([`state::validate`]);
//! - [`precision`]: the working precision ([`Precision`]: f32 or f64, its name and rounding grid);
//! - [`init`]: the initial parameters (docs/spec.md §6) in either code base's order ([`init::Init`]) and
//!   parameter mode ([`init::ParamDtype`]);
//! - [`rng`]: the deterministic random streams (SplitMix64 and split keys) that initialise
//!   parameters, shuffle epochs and draw the seeded dataset subsets.
//!
//! The model on Burn (`qcreep-backends`), the file formats (`qcreep-data`) and training
//! (`qcreep-train`) all build on these; none of them is needed here.
#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod error;
pub mod init;
pub mod precision;
pub mod rng;
pub mod state;

/// The flattened feature vector the head reads: 16 channels × 28 × 28 after two valid 3×3 layers
/// on 32 × 32 images (docs/spec.md §1). The data re-uploading head pads it to 128² = 16384.
pub const FLAT_FEATURES: usize = 16 * 28 * 28;

/// The default seed of initialisations, shuffles and dataset samples: the one the authors' JAX
/// notebooks start from (`PRNGKey(1701)`, docs/spec.md §6).
pub const DEFAULT_SEED: u64 = 1701;

pub use error::ParamsError;
pub use precision::Precision;
pub use state::{HostArray, StateDict};
