//! # qcreep-reference — float64 ground truth
//!
//! An independent float64 implementation of the HybridNet of *Let the Quantum Creep In*
//! (see `docs/spec.md`). It deliberately uses **different algorithms** from the Burn path, so that
//! agreement between the two means something:
//!
//! | quantity | Burn path (`qcreep-backends`) | this crate |
//! |---|---|---|
//! | `SU(N)(θ)`, real θ | Taylor series, scaling and squaring | Hermitian eigendecomposition |
//! | `SU(N)(θ)`, complex θ | Taylor series, scaling and squaring | Padé 13, scaling and squaring |
//! | data embedding `exp(i s H)` | real-arithmetic Taylor series | real symmetric eigendecomposition |
//! | FlippedQuanv3x3 | conv2d with the derived kernel | `⟨φ|O(x)|φ⟩` per patch, literally |
//! | gradients | Burn autodiff through the series | hand-written adjoints (Daleckii–Krein, Fréchet block) |
//!
//! Every decomposition checks its own residuals (`‖AV − VΛ‖_F`, `‖V†V − I‖_F`) and refuses to
//! answer when they are bad (see [`ReferenceError::Residual`]).
#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod layers;
pub mod linalg;
pub mod model;
pub mod pauli;

pub use num_complex::Complex64 as C64;

/// Everything that can go wrong in the reference.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    /// A decomposition's residual was above its threshold: the answer would be wrong.
    #[error("{what}: residual {residual:.3e} exceeds {threshold:.1e} (matrix {n}x{n})")]
    Residual {
        /// Which decomposition and which residual.
        what: &'static str,
        /// The measured residual (relative, Frobenius norm).
        residual: f64,
        /// The largest accepted residual.
        threshold: f64,
        /// Matrix size.
        n: usize,
    },
    /// LAPACK reported a failure.
    #[error("LAPACK failed in {what}: {message}")]
    Lapack {
        /// The routine.
        what: &'static str,
        /// LAPACK's message.
        message: String,
    },
    /// A shape did not match what the layer expects.
    #[error("shape mismatch for {what}: expected {expected:?}, found {found:?}")]
    Shape {
        /// The array.
        what: String,
        /// The expected shape.
        expected: Vec<usize>,
        /// The shape found.
        found: Vec<usize>,
    },
    /// A non-finite number appeared.
    #[error("non-finite value in {what}")]
    NonFinite {
        /// Where.
        what: String,
    },
}

/// Result alias for this crate.
pub type Result<T> = std::result::Result<T, ReferenceError>;

/// Which of the two published conventions to follow (docs/spec.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Convention {
    /// The paper: `W = expm(−i H_M t/2)`, `t = 1/L`, readout `⟨ψ|(P_k ⊗ I_8)|ψ⟩`.
    Paper,
    /// The authors' code: `W = expm(+i H_M / L)`, readout `|ψ_k|²`.
    Code,
}

impl Convention {
    /// The factor `s` in `W = expm(i · s · H_M)` for `L` re-uploading layers.
    pub fn embedding_scale(self, layers: usize) -> f64 {
        match self {
            Convention::Paper => -0.5 / layers as f64,
            Convention::Code => 1.0 / layers as f64,
        }
    }
}
