//! # qcreep-conformance — every check written once, run per device and dtype
//!
//! The catalogue ([`checks::catalogue`]) holds each check once; the gate ([`gate::run`]) runs it
//! on every requested device and dtype against the float64 reference (`qcreep-reference`),
//! collects every result before deciding, and produces a `qcreep.conformance/1` report.
//! A tolerance ([`tolerance::Tolerance`]) is a value with a reason, chosen per check and dtype
//! and scaled with the problem size; the report shows error and margin.
//! [`diff`] compares two sides layer by layer.
#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod bridge;
pub mod checks;
pub mod diff;
pub mod gate;
mod refcache;
pub mod tolerance;

/// Errors of the conformance crate.
#[derive(Debug, thiserror::Error)]
pub enum ConformanceError {
    /// From the Burn side.
    #[error(transparent)]
    Backend(#[from] qcreep_backends::BackendError),
    /// From reading an input file (`.npz`).
    #[error(transparent)]
    Data(#[from] qcreep_data::DataError),
    /// Parameters or a precision that do not fit.
    #[error(transparent)]
    Params(#[from] qcreep_params::ParamsError),
    /// From the reference.
    #[error("reference: {0}")]
    Reference(#[from] qcreep_reference::ReferenceError),
    /// A report could not be written.
    #[error(transparent)]
    Report(#[from] qcreep_reports::ReportError),
    /// Inputs that do not fit together.
    #[error("{0}")]
    Input(String),
}
