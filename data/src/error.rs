//! The one error enum of this crate.

/// A file that cannot be read, parsed, downloaded or written.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// An I/O error on a file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// A malformed file.
    #[error("{path}: {what}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong: the field, what was expected, what was found.
        what: String,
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
    /// Parameters that do not fit their level.
    #[error(transparent)]
    Params(#[from] qcreep_params::ParamsError),
    /// A file could not be written atomically.
    #[error(transparent)]
    Report(#[from] qcreep_reports::ReportError),
}

impl DataError {
    /// A malformed-file error: `path` (any displayable: a path or a name), and what is wrong.
    pub fn format(path: impl std::fmt::Display, what: impl Into<String>) -> Self {
        DataError::Format { path: path.to_string(), what: what.into() }
    }
    /// An I/O error on a file.
    pub fn io(path: impl std::fmt::Display, source: std::io::Error) -> Self {
        DataError::Io { path: path.to_string(), source }
    }
}
