//! The interfaces of the quantum primitives, so that a faster implementation (a custom op with an
//! analytic backward, a host eigendecomposition on CPU devices) slots in without touching the
//! layers, and every implementation stays benchmarkable and diffable against the others:
//! - [`MatrixExp`]: `exp(A)` for a batch of general complex matrices (SU(N), both parameter
//!   modes); implemented by [`crate::expm::TaylorExp`] and [`crate::eigen::EighExp`];
//! - [`DataEmbedding`]: `exp(i s H)` for a batch of real symmetric matrices
//!   (DataReUploadingLinear); implemented by [`crate::expm::TaylorRealEmbedding`],
//!   [`crate::eigen::EighEmbedding`] and [`crate::hostdru::EighHostLoop`];
//! - [`Embedded`]: what an embedding hands to the layer: `W` formed, or in factors
//!   ([`crate::factored::EigenEmbedded`]).
//!
//! The layers ([`crate::layers`]) hold the primitives as trait objects, chosen by name
//! ([`crate::layers::Primitives::new`]).
use crate::complex::CTensor;
use crate::factored::EigenEmbedded;
use burn::tensor::Tensor;
use std::fmt::Debug;

/// Where the exponential is evaluated when the input is `f32`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ExpPrecision {
    /// In the input's own precision.
    Native,
    /// In float64 when the device supports it (input and output stay in their own dtype).
    /// `exp` of a matrix of 1-norm `ν` needs about `log2 ν` squarings, each of which doubles the
    /// rounding error already present: in float32 that gives `~2^s·u ≈ 1e-4` relative error for
    /// the SU(128) generators at initialisation (`‖·‖₁ ≈ 1450`, `s = 11`).
    PromoteF64,
}

/// `exp(A)` for a batch `A (G, N, N)` of complex matrices.
pub trait MatrixExp: Debug + Send + Sync {
    /// # Shapes
    /// `a (G, N, N)` → `(G, N, N)`.
    fn expm(&self, a: CTensor<3>) -> CTensor<3>;
    /// `exp(A)` untracked with its adjoint deferred ([`crate::factored::ExpDeferred::cotangent`]),
    /// or, where the implementation has no deferred adjoint or `a` does not suit it (for
    /// [`crate::eigen::EighExp`]: a nearly defective generator, the Taylor fallback), the value
    /// of [`Self::expm`], tracked, and `None` (the default). Either way `a` is exponentiated
    /// once.
    ///
    /// # Shapes
    /// `a (G, N, N)` → `(G, N, N)`.
    fn expm_deferred(&self, a: CTensor<3>) -> (CTensor<3>, Option<crate::factored::ExpDeferred>) {
        (self.expm(a), None)
    }
    /// Whether this implementation takes the exponentials of Hermitian generators by a host
    /// eigendecomposition, so that a training step may take the whole real-parameter map and its
    /// adjoint to the host instead ([`crate::hostquanv`]; levels 0 and 1). `false` by default: a
    /// device-resident implementation (Taylor) keeps its work on the device.
    fn hermitian_on_host(&self) -> bool {
        false
    }
    /// A short name for reports.
    fn name(&self) -> String;
}

/// `exp(i s H)` for a batch `H (B, N, N)` of real symmetric matrices.
pub trait DataEmbedding: Debug + Send + Sync {
    /// `W = exp(i s H)` formed.
    ///
    /// # Shapes
    /// `h (B, N, N)` → `(B, N, N)` complex.
    fn exp_i(&self, h: Tensor<3>, s: f64) -> CTensor<3>;
    /// `W` ready to be applied to states (as many times as needed); by default `W` formed.
    ///
    /// # Shapes
    /// `h (B, N, N)`.
    fn embed(&self, h: Tensor<3>, s: f64) -> Embedded {
        Embedded::Dense(self.exp_i(h, s))
    }
    /// `W` in factors whose adjoint with respect to `H` is deferred until after the loss's
    /// backward ([`crate::factored::EigenEmbedded::run_deferred`], [`crate::factored::Deferred`]);
    /// `None` (the default) where the embedding has none, and the model differentiates through
    /// [`Self::embed`] instead.
    ///
    /// # Shapes
    /// `h (B, N, N)`.
    fn embed_deferred(&self, h: Tensor<3>, s: f64) -> Option<EigenEmbedded> {
        let _ = (h, s);
        None
    }
    /// Whether DataReUploadingLinear runs its whole re-upload loop on the host with this
    /// embedding ([`crate::hostdru`]); `false` (the default) keeps the loop in device tensors.
    fn host_loop(&self) -> bool {
        false
    }
    /// A short name for reports.
    fn name(&self) -> String;
}

/// `W = exp(i s H)` in a form that can be applied to states.
#[derive(Debug, Clone)]
pub enum Embedded {
    /// `W` as a matrix.
    Dense(CTensor<3>),
    /// `W = V e^{isΛ} Vᵀ` in factors, never formed.
    Eigen(EigenEmbedded),
}

impl Embedded {
    /// `W ψ` for every sample.
    ///
    /// # Shapes
    /// `psi (B, N, 1)` → `(B, N, 1)`.
    pub fn apply(&self, psi: CTensor<3>) -> CTensor<3> {
        match self {
            Embedded::Dense(w) => w.clone().matmul(psi),
            Embedded::Eigen(e) => e.apply(psi),
        }
    }

    /// The re-upload loop `ψ ← step(i, W ψ)` for `i = 0..layers`, from `psi`.
    ///
    /// `step(i, u, detached)` applies layer `i` to `u`; with `detached` it must not track its
    /// parameters (a values-only pre-pass, see [`crate::factored::EigenEmbedded::run`]).
    ///
    /// # Shapes
    /// `psi (B, N, 1)` → `(B, N, 1)`.
    pub fn run(&self, psi: CTensor<3>, layers: usize, step: &dyn Fn(usize, CTensor<3>, bool) -> CTensor<3>) -> CTensor<3> {
        match self {
            Embedded::Eigen(e) => e.run(psi, layers, step),
            Embedded::Dense(_) => (0..layers).fold(psi, |psi, i| step(i, self.apply(psi), false)),
        }
    }
}

