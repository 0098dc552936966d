//! # qcreep-bench — benchmarks of the quantum primitives and of training steps
//!
//! - [`step`]: `qcreep bench step`, timed training steps with FLOP counts, peak and memory
//!   (`qcreep.bench/1`);
//! - [`compare`]: `qcreep bench compare`, the wall-time regression gate for noisy machines;
//! - [`counted`]: the counted suite, instructions under callgrind (`qcreep bench count`);
//! - [`present`]: what the counted workloads see of the CPU (two CPUs, a fixed cache hierarchy),
//!   and the probe that reports it;
//! - [`history`]: the counted gate against the committed history and its records
//!   (`qcreep bench gate`, `record`; the history's schema and rendering are
//!   `qcreep_reports::perf`);
//! - [`tracker`]: the counted suite and the step bench in benchmark trackers' JSON;
//! - criterion benches (`cargo bench -p qcreep-bench`) time the primitives that dominate a
//!   training step, per device, with the device synchronised inside the timed closure (a host
//!   read-back of one element).
//!
//! FLOP counts (real multiply-adds counted as 2 FLOP):
//! - data embedding `exp(i s H)`, `N = 128`, Taylor plan `(m, s)`: Paterson–Stockmeyer with
//!   `q = ⌈√m⌉` uses `q − 1` real powers, `⌊m/q⌋` complex-by-real Horner steps (2 real products
//!   each) and 3 real products per squaring: `(q − 1 + 2⌊m/q⌋ + 3s)·2N³` per matrix.
#![warn(missing_docs)]
// `deny`, not `forbid`: `present` alone allows it (the counted children's mount namespace is set
// up between fork and exec, `CommandExt::pre_exec`, which is unsafe by contract).
#![deny(unsafe_code)]

use qcreep_backends::expm::{TaylorPlan, plan, unit_roundoff};

pub mod compare;
pub mod counted;
pub mod history;
pub mod present;
pub mod step;
pub mod tracker;

/// Everything that can go wrong in a benchmark.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A bad option or incomparable reports.
    #[error("{what}")]
    Config {
        /// What is wrong.
        what: String,
    },
    /// A file that could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// A malformed report.
    #[error("{path}: {what}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        what: String,
    },
    /// From the model.
    #[error(transparent)]
    Backend(#[from] qcreep_backends::BackendError),
    /// From training (configuration, a run, its checkpoint).
    #[error(transparent)]
    Train(#[from] qcreep_train::TrainError),
    /// From reading a dataset or a file.
    #[error(transparent)]
    Data(#[from] qcreep_data::DataError),
    /// Parameters or a precision that do not fit.
    #[error(transparent)]
    Params(#[from] qcreep_params::ParamsError),
    /// Writing a report or a study file.
    #[error(transparent)]
    Report(#[from] qcreep_reports::ReportError),
}

/// FLOP of one `exp(i s H)` with the real-arithmetic Taylor embedding for an `n × n` matrix.
pub fn embedding_flop(n: usize, p: TaylorPlan) -> f64 {
    let q = ((p.degree as f64).sqrt().ceil() as usize).max(1);
    let products = (q - 1) + 2 * (p.degree / q) + 3 * p.squarings as usize;
    products as f64 * 2.0 * (n as f64).powi(3)
}

/// The plan for `‖sH‖₁ = norm` in float64 working precision.
pub fn plan_f64(norm: f64) -> TaylorPlan {
    plan(norm, unit_roundoff(burn::tensor::DType::F64))
}
