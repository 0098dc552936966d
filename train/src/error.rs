//! The one error enum of this crate.

/// Everything that can go wrong configuring, running, scoring or resuming a training run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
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
    /// A malformed configuration value or checkpoint.
    #[error("{path}: {what}")]
    Format {
        /// The option, field or file.
        path: String,
        /// What is wrong: what was expected, what was found.
        what: String,
    },
    /// The model or the device.
    #[error(transparent)]
    Backend(#[from] qcreep_backends::BackendError),
    /// A data file or checkpoint file.
    #[error(transparent)]
    Data(#[from] qcreep_data::DataError),
    /// Parameters that do not fit their level.
    #[error(transparent)]
    Params(#[from] qcreep_params::ParamsError),
    /// A report could not be written.
    #[error(transparent)]
    Report(#[from] qcreep_reports::ReportError),
}

impl TrainError {
    /// A malformed-value error: `path` (an option, a field or a file), and what is wrong.
    pub fn format(path: impl std::fmt::Display, what: impl Into<String>) -> Self {
        TrainError::Format { path: path.to_string(), what: what.into() }
    }
}
