//! The one error enum of this crate.

/// A state dict that does not fit a level, or a precision or level that does not exist.
#[derive(Debug, thiserror::Error)]
pub enum ParamsError {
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
    /// A parameter has the wrong shape.
    #[error("{key}: expected shape {expected}, found {found:?}")]
    Shape {
        /// The key.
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
    /// Unknown dtype name.
    #[error("unknown dtype {name:?} (known: f32, f64)")]
    UnknownDtype {
        /// The name given.
        name: String,
    },
    /// Level not 0, 1 or 2.
    #[error("level must be 0, 1 or 2, found {level}")]
    Level {
        /// The level given.
        level: u8,
    },
}
