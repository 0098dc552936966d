//! Eigendecompositions and the exponentials built on them, grouped by what they compute (as
//! faer groups its `linalg/evd`):
//!
//! | module | computes | algorithm |
//! |---|---|---|
//! | [`ql`] | real symmetric `A = VΛVᵀ`, one matrix | Householder tridiagonalisation (faer), implicit QL with Wilkinson shifts (`tql2`), blocked back-transformation |
//! | [`batched`] | real symmetric, many matrices of one size | interleaved tridiagonalisation, lockstep QL in the SIMD lanes, inverse iteration, `V = Q·Z` by the reflectors |
//! | [`faer_evd`] | real symmetric and complex Hermitian (faer's divide and conquer), general complex `A = VΛV⁻¹` | faer's solvers, tuned cut-over |
//! | [`nearly_normal`] | general complex `A = VΛV⁻¹` close to normal (drifted generators) | Newton refinement from the Hermitian part's eigenvectors, self-checked |
//! | [`exp`] | `exp(i s H)` and `exp(A)` from those factors, with the Daleckii–Krein backward | the [`DataEmbedding`](crate::primitives::DataEmbedding) and [`MatrixExp`](crate::primitives::MatrixExp) implementations |
//!
//! Every solver is checked against the others and for its residuals (`‖AV − VΛ‖_F / ‖A‖_F`,
//! `‖VᵀV − I‖_F`) in `backends/tests/eigen.rs`. The common entry points are re-exported here.
pub mod batched;
pub mod exp;
pub mod faer_evd;
pub mod nearly_normal;
pub mod ql;

pub use exp::{EighEmbedding, EighExp, GeneralEig, MAX_EIGENVECTOR_CONDITION, NEWTON_MIN_SIZE, exp_divided_differences, par_map, phases_and_divided_differences, sinc_of_difference};
pub use faer_evd::{eig_general, eigh_hermitian, eigh_real_faer};
pub use ql::{eigh_real, eigh_real_ql, eigh_real_ql_cols, transpose_square};
