//! `W = exp(i s H) = V e^{isΛ} Vᵀ` in factors, on the model's device: applied to states without
//! forming `W` ([`EigenEmbedded::apply`]), the re-upload loop ([`EigenEmbedded::run`]) and the
//! loop with its Daleckii–Krein adjoint deferred until after the loss's backward
//! ([`EigenEmbedded::run_deferred`], [`Deferred::adjoint`]). The factors are made by
//! [`crate::eigen::EighEmbedding`] (see that module for the mathematics); this module only
//! applies them, with ordinary Burn tensor arithmetic.
use crate::complex::CTensor;
use burn::tensor::Tensor;

/// The factors of `exp(i s H)` for a batch, in the model's dtype on the model's device.
#[derive(Debug, Clone)]
pub struct EigenEmbedded {
    /// `V (B, N, N)`.
    pub v: Tensor<3>,
    /// `Vᵀ (B, N, N)`.
    pub vt: Tensor<3>,
    /// `e^{isλ} (B, N, 1)`.
    pub phase: CTensor<3>,
    /// `F ∘ (Vᵀ Δ V) (B, N, N)`: zero-valued, carries the gradient to `H`; `None` when `H` is
    /// not tracked by autodiff (inference), which saves its products.
    pub k: Option<CTensor<3>>,
    /// For the deferred adjoint ([`crate::eigen::EighEmbedding::factors_deferred`]): `S (B, N, N)`, the half
    /// phases `e^{ia} (B, N, 1)`, and `s`.
    pub sinc: Option<(Tensor<3>, CTensor<3>, f64)>,
}

impl EigenEmbedded {
    /// `W ψ`.
    ///
    /// # Shapes
    /// `psi (B, N, 1)` → `(B, N, 1)`.
    pub fn apply(&self, psi: CTensor<3>) -> CTensor<3> {
        // Real and imaginary parts side by side, `(B, N, 2)`: every per-sample matrix is read
        // once per product instead of once per part (the products are memory-bound).
        let [b, n, _] = psi.re.dims();
        let split = |t: Tensor<3>| CTensor::new(t.clone().slice([0..b, 0..n, 0..1]), t.slice([0..b, 0..n, 1..2]));
        let a2 = self.vt.clone().matmul(Tensor::cat(vec![psi.re, psi.im], 2));
        let a = split(a2.clone());
        let mut z = self.phase.clone().mul(a);
        if let Some(k) = &self.k {
            // `K` is zero-valued, so `∂(K a)/∂a = K = 0`: the detached `a` leaves that gradient
            // out instead of computing `Kᵀ ā = 0` (two products per re-upload in the backward).
            let a2 = a2.detach();
            let kr = split(k.re.clone().matmul(a2.clone()));
            let ki = split(k.im.clone().matmul(a2));
            // K a = (K_re a_re − K_im a_im) + i (K_re a_im + K_im a_re)
            z = z.add(CTensor::new(kr.re - ki.im, kr.im + ki.re));
        }
        split(self.v.clone().matmul(Tensor::cat(vec![z.re, z.im], 2)))
    }

    /// The re-upload loop `ψ ← step(i, W ψ)`, `i = 0..layers` ([`crate::primitives::Embedded::run`]).
    ///
    /// With the Daleckii–Krein factor present (training), the zero-valued `K a_i` terms of all
    /// re-uploads are formed in one product `K·[a_1 … a_L]` instead of one per re-upload: a
    /// values-only pre-pass (no graph) gives every `a_i = Vᵀψ_{i−1}` (`K a` is zero, so the
    /// values do not depend on it), and the tracked pass adds column pair `i` of `K·A` to `z_i`.
    /// The backward then forms `K̄ = S̄ Aᵀ` once (`(B, N, 2L) × (B, 2L, N)`) instead of summing L
    /// rank-2 outer products. Same values and gradients as [`Self::apply`] in a loop.
    ///
    /// # Shapes
    /// `psi (B, N, 1)` → `(B, N, 1)`.
    pub fn run(&self, psi: CTensor<3>, layers: usize, step: &dyn Fn(usize, CTensor<3>, bool) -> CTensor<3>) -> CTensor<3> {
        let Some(k) = &self.k else {
            return (0..layers).fold(psi, |psi, i| step(i, self.apply(psi), false));
        };
        let [b, n, _] = psi.re.dims();
        let split = |t: Tensor<3>, c: usize| CTensor::new(t.clone().slice([0..b, 0..n, c..c + 1]), t.slice([0..b, 0..n, c + 1..c + 2]));
        let stack = |p: CTensor<3>| Tensor::cat(vec![p.re, p.im], 2);
        // Values only: a_i for every re-upload.
        let mut cols = Vec::with_capacity(layers);
        let mut p = psi.clone().map(|t| t.detach());
        for i in 0..layers {
            let a2 = self.vt.clone().matmul(stack(p));
            let z = self.phase.clone().mul(split(a2.clone(), 0));
            cols.push(a2);
            p = step(i, split(self.v.clone().matmul(stack(z)), 0), true).map(|t| t.detach());
        }
        let a = Tensor::cat(cols, 2); // (B, N, 2L), not tracked
        let (sr, si) = (k.re.clone().matmul(a.clone()), k.im.clone().matmul(a));
        let mut psi = psi;
        for i in 0..layers {
            let a2 = self.vt.clone().matmul(stack(psi));
            let (r, m) = (split(sr.clone(), 2 * i), split(si.clone(), 2 * i));
            // K a = (K_re a_re − K_im a_im) + i (K_re a_im + K_im a_re)
            let ka = CTensor::new(r.re - m.im, r.im + m.re);
            let z = self.phase.clone().mul(split(a2, 0)).add(ka);
            psi = step(i, split(self.v.clone().matmul(stack(z)), 0), false);
        }
        psi
    }

    /// The re-upload loop `ψ ← step(i, W ψ)` with the adjoint with respect to `H` deferred
    /// (factors from [`crate::eigen::EighEmbedding::factors_deferred`]).
    ///
    /// Every `z_i = e^{isΛ} ∘ a_i` (`a_i = Vᵀψ_{i−1}`) gets a zero-valued leaf `ε_i` added, so the
    /// loss's backward leaves `z̄_i` in the leaves' gradients, and `a_i` is kept (without a graph).
    /// One pass, `2L` batched products, nothing formed from `H`; [`Deferred::adjoint`] then gives
    /// `∂L/∂H` from those gradients. `None` when the factors were not made for it or the states
    /// are not on an autodiff device.
    ///
    /// # Shapes
    /// `psi (B, N, 1)` → `(B, N, 1)`.
    pub fn run_deferred(&self, psi: CTensor<3>, layers: usize, step: &dyn Fn(usize, CTensor<3>, bool) -> CTensor<3>) -> Option<(CTensor<3>, Deferred)> {
        let (sinc, half, s) = self.sinc.clone()?;
        if !psi.re.is_autodiff() {
            return None;
        }
        let [b, n, _] = psi.re.dims();
        let split = |t: Tensor<3>| CTensor::new(t.clone().slice([0..b, 0..n, 0..1]), t.slice([0..b, 0..n, 1..2]));
        let stack = |p: CTensor<3>| Tensor::cat(vec![p.re, p.im], 2);
        let (dev, dtype) = (psi.re.device(), psi.re.dtype());
        let (mut a_re, mut a_im, mut eps) = (Vec::with_capacity(layers), Vec::with_capacity(layers), Vec::with_capacity(layers));
        let mut psi = psi;
        for i in 0..layers {
            let a = split(self.vt.clone().matmul(stack(psi)));
            a_re.push(a.re.clone().inner());
            a_im.push(a.im.clone().inner());
            let leaf = || Tensor::<3>::zeros([b, n, 1], (&dev, dtype)).require_grad();
            let e = CTensor::new(leaf(), leaf());
            let z = self.phase.clone().mul(a).add(e.clone());
            eps.push(e);
            psi = step(i, split(self.v.clone().matmul(stack(z))), false);
        }
        let a = CTensor::new(Tensor::cat(a_re, 2), Tensor::cat(a_im, 2));
        Some((psi, Deferred { v: self.v.clone().inner(), sinc: sinc.inner(), half: half.map(|t| t.inner()), s, a, eps }))
    }

    /// `W` itself (for checks and benches).
    ///
    /// # Shapes
    /// → `(B, N, N)`.
    pub fn dense(&self) -> CTensor<3> {
        let [b, n, _] = self.v.dims();
        let eye = Tensor::<2>::eye(n, &self.v.device()).cast(self.v.dtype()).unsqueeze::<3>();
        let diag = self.phase.clone().map(|t| t.reshape([b, n, 1]).expand([b, n, n]) * eye.clone());
        let mid = match &self.k {
            Some(k) => diag.add(k.clone()),
            None => diag,
        };
        CTensor::new(self.v.clone().matmul(mid.re), self.v.clone().matmul(mid.im)).map(|t| t.matmul(self.vt.clone()))
    }
}

/// The Daleckii–Krein adjoint of an embedding run by [`EigenEmbedded::run_deferred`], waiting for
/// the loss's backward.
///
/// With `f(x) = e^{isx}` and `K̄ = Σ_i z̄_i a_iᴴ` (complex; `z̄` the cotangent of `z = Re + i Im`
/// as the real pair `(∂L/∂Re z, ∂L/∂Im z)`), the adjoint of `Df(H)` is
/// `H̄ = V Re(conj(F) ∘ K̄) Vᵀ`, and with `F = i s D_h S D_h` (`h = e^{ia}`, `a = sλ/2`, `S_jk =
/// sinc(a_j − a_k)` real symmetric):
/// `Re(conj(F) ∘ K̄) = s · S ∘ Im(Σ_i p_i q_iᵀ)`, `p_i = conj(h) ∘ z̄_i`, `q_i = conj(h ∘ a_i)`,
/// i.e. `s · S ∘ ([P_im, P_re] · [Q_re, Q_im]ᵀ)`: one `(B, N, 2L) × (B, 2L, N)` product, one
/// Hadamard product and `V · Vᵀ`, the two `N³` products per sample that the backward of the
/// zero-valued term costs too, without its two forward products, its `L` re-upload pre-pass and
/// the upload of the complex `F`. Same values as that term's autodiff up to rounding
/// (conformance `grad.level2` and `grad.level2.single_pass` against the reference).
#[derive(Debug)]
pub struct Deferred {
    v: Tensor<3>,
    sinc: Tensor<3>,
    half: CTensor<3>,
    s: f64,
    a: CTensor<3>,
    eps: Vec<CTensor<3>>,
}

impl Deferred {
    /// `∂L/∂H` from the gradients of the loss's backward, without autodiff.
    ///
    /// # Shapes
    /// → `(B, N, N)`.
    pub fn adjoint(&self, grads: &burn::tensor::Gradients) -> Tensor<3> {
        let grad = |t: &Tensor<3>| t.grad(grads).unwrap_or_else(|| t.clone().inner().zeros_like()).inner();
        let zr = Tensor::cat(self.eps.iter().map(|e| grad(&e.re)).collect(), 2);
        let zi = Tensor::cat(self.eps.iter().map(|e| grad(&e.im)).collect(), 2);
        let (hr, hi) = (self.half.re.clone(), self.half.im.clone());
        let (ar, ai) = (self.a.re.clone(), self.a.im.clone());
        // p = conj(h) ∘ z̄, q = conj(h ∘ a)
        let p_re = hr.clone() * zr.clone() + hi.clone() * zi.clone();
        let p_im = hr.clone() * zi - hi.clone() * zr;
        let q_re = hr.clone() * ar.clone() - hi.clone() * ai.clone();
        let q_im = (hr * ai + hi * ar).neg();
        let lhs = Tensor::cat(vec![p_im, p_re], 2);
        let rhs = Tensor::cat(vec![q_re, q_im], 2).swap_dims(1, 2);
        let mbar = (self.sinc.clone() * lhs.matmul(rhs)).mul_scalar(self.s);
        self.v.clone().matmul(mbar).matmul(self.v.clone().swap_dims(1, 2))
    }
}

/// `U = exp(A) = V e^{iΛ} V⁻¹` of generators `A = iG` with the Daleckii–Krein adjoint deferred
/// ([`crate::primitives::MatrixExp::expm_deferred`]): the value is made untracked by one complex
/// product a matrix instead of the zero-valued surrogate `V (e^{iΛ} + F ∘ (V⁻¹ Δ V)) V⁻¹` (four
/// products forward and eight in its backward, and autodiff back through the Pauli transform),
/// and [`ExpDeferred::cotangent`] carries `Ū` back to the generators in four. `V⁻¹ = Vᴴ` for
/// anti-Hermitian `A` (real parameters); drifted complex ones keep their `V⁻¹`.
#[derive(Debug, Clone)]
pub struct ExpDeferred {
    /// `V (L, N, N)`, untracked.
    pub v: CTensor<3>,
    /// The divided differences `F_jk = (e^{iλ_j} − e^{iλ_k})/(λ_j − λ_k)` of `e^{ix}` at the
    /// eigenvalues `λ` of `G` (the derivative `i e^{iλ_j}` on the diagonal) `(L, N, N)`,
    /// untracked.
    pub f: CTensor<3>,
    /// `V⁻¹ (L, N, N)` where `V` is not unitary (`None`: `V⁻¹ = Vᴴ`), untracked.
    pub vinv: Option<CTensor<3>>,
}

impl ExpDeferred {
    /// The generators' cotangent `Ḡ = V⁻ᴴ (conj(F) ∘ (Vᴴ Ū V⁻ᴴ)) Vᴴ` (`V (conj(F) ∘ (Vᴴ Ū V))
    /// Vᴴ` for unitary `V`), untracked: the adjoint of `dU = V (F ∘ (V⁻¹ dG V)) V⁻¹` under the
    /// real inner product `Σ Re·Re + Im·Im` (the real pairs autodiff works in). The host loop
    /// carries it to `ω` by the Pauli transform's adjoint
    /// ([`crate::layers::DataReUploadingLinear::unitaries_seed`]).
    ///
    /// # Shapes
    /// `ubar (L, N, N)` complex, as real pairs `(∂L/∂Re U, ∂L/∂Im U)` → `(L, N, N)`.
    pub fn cotangent(&self, ubar: CTensor<3>) -> CTensor<3> {
        let inner = |c: &CTensor<3>| CTensor::new(c.re.clone().inner(), c.im.clone().inner());
        let v = inner(&self.v);
        let vh = v.clone().adjoint();
        // V⁻ᴴ, or V itself where V⁻¹ = Vᴴ.
        let wh = self.vinv.as_ref().map(|w| inner(w).adjoint()).unwrap_or_else(|| v.clone());
        let m = vh.clone().matmul(ubar).matmul(wh.clone()).mul(inner(&self.f).conj());
        wh.matmul(m).matmul(vh)
    }
}
