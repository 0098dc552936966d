//! # qcreep-params — the model's parameters on the host
//!
//! What every qcreep crate shares about parameters, with no Burn, no tensors and no files:
//!
//! - [`state`]: [`HostArray`] and [`StateDict`], the parameters by the authors' PyTorch
//!   `state_dict` names (CLI.md), each level's keys and shapes ([`state::expected_keys`]) and the
//!   validation every importer goes through ([`state::validate`]);
//! - [`precision`]: the working precision ([`Precision`]: f32 or f64, its name and rounding grid);
//! - [`init`]: the initial parameters (SPEC §6) in either code base's order ([`init::Init`]) and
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

pub use error::ParamsError;
pub use precision::Precision;
pub use state::{HostArray, StateDict};
