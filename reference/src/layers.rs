//! The HybridNet layers in float64, each with a hand-written backward pass.
//!
//! FlippedQuanv3x3 is computed literally per patch (`Re⟨φ|O(x)|φ⟩` with the 4×4 observable),
//! not through the equivalent convolution that the Burn path uses.
use crate::linalg::{self, ExpIHermitian, ExpISymmetric};
use crate::{C64, Convention, Result, pauli};
use ndarray::{Array1, Array2, Array3, Array4, ArrayView2, Axis, Slice};

/// The 3×3 patch `x[b, c, r..r+3, q..q+3]` (index and slice calls: ndarray's `s!` macro carries
/// `allow(unsafe_code)`, which `forbid(unsafe_code)` rejects).
pub fn patch(x: &Array4<f64>, b: usize, c: usize, r: usize, q: usize) -> ArrayView2<'_, f64> {
    x.view().index_axis_move(Axis(0), b).index_axis_move(Axis(0), c).slice_axis_move(Axis(0), Slice::from(r..r + 3)).slice_axis_move(Axis(1), Slice::from(q..q + 3))
}

/// A quantum parameter tensor: real part and, in the PyTorch complex-parameter mode, an
/// imaginary part of the same shape.
#[derive(Debug, Clone)]
pub struct Quantum<A> {
    /// Real part.
    pub re: A,
    /// Imaginary part (complex-parameter mode) or `None` (real parameters).
    pub im: Option<A>,
}

/// `SU(2^n)(θ) = expm(i Σ θ_j G_j)` with what its backward pass needs.
pub enum SuN {
    /// Real θ: Hermitian generator, eigendecomposition.
    Real {
        /// Number of qubits.
        n: usize,
        /// The decomposition (holds `U`).
        exp: ExpIHermitian,
    },
    /// Complex θ: general generator, Padé 13.
    Complex {
        /// Number of qubits.
        n: usize,
        /// `A = i G`.
        a: Array2<C64>,
        /// `U = exp(A)`.
        u: Array2<C64>,
    },
}

impl SuN {
    /// Build `SU(2^n)(θ)`; `im` selects the complex-parameter mode.
    pub fn new(n: usize, re: &[f64], im: Option<&[f64]>) -> Result<Self> {
        match im {
            None => {
                let theta: Vec<C64> = re.iter().map(|&x| C64::new(x, 0.0)).collect();
                let h = pauli::generator_fast(n, &theta);
                Ok(SuN::Real { n, exp: ExpIHermitian::new(&h)? })
            }
            Some(im) => {
                let theta: Vec<C64> = re.iter().zip(im).map(|(&a, &b)| C64::new(a, b)).collect();
                let a = pauli::generator_fast(n, &theta).mapv(|z| z * C64::new(0.0, 1.0));
                let u = linalg::expm(&a)?;
                Ok(SuN::Complex { n, a, u })
            }
        }
    }

    /// The matrix.
    pub fn u(&self) -> &Array2<C64> {
        match self {
            SuN::Real { exp, .. } => &exp.u,
            SuN::Complex { u, .. } => u,
        }
    }

    /// Gradient w.r.t. θ given `Ū`: `(∂L/∂Re θ, ∂L/∂Im θ)` (the second only in complex mode).
    pub fn backward(&self, ubar: &Array2<C64>) -> Result<(Vec<f64>, Option<Vec<f64>>)> {
        match self {
            SuN::Real { n, exp } => {
                let gbar = exp.backward(ubar);
                let c = pauli::generator_adjoint(*n, &gbar);
                Ok((c.iter().map(|z| z.re).collect(), None))
            }
            SuN::Complex { n, a, .. } => {
                let abar = linalg::expm_adjoint(a, ubar)?;
                let gbar = abar.mapv(|z| z * C64::new(0.0, -1.0));
                let c = pauli::generator_adjoint(*n, &gbar);
                Ok((c.iter().map(|z| z.re).collect(), Some(c.iter().map(|z| z.im).collect())))
            }
        }
    }
}

/// Gradients of a quantum layer: `(θ̄_re, θ̄_im, bias̄)`.
pub type QuantumGrads<A> = (Quantum<A>, Array1<f64>);

/// The states `φ_oc = SU(4)(θ_oc)|00⟩` of a FlippedQuanv3x3 layer, `(C_out, C_in)` of them.
pub fn quanv_states(theta: &Quantum<Array3<f64>>) -> Result<Vec<Vec<(SuN, [C64; 4])>>> {
    let (co, ci, _) = theta.re.dim();
    let mut out = Vec::with_capacity(co);
    for o in 0..co {
        let mut row = Vec::with_capacity(ci);
        for c in 0..ci {
            let re: Vec<f64> = theta.re.index_axis(Axis(0), o).index_axis(Axis(0), c).to_vec();
            let im: Option<Vec<f64>> = theta.im.as_ref().map(|t| t.index_axis(Axis(0), o).index_axis(Axis(0), c).to_vec());
            let su = SuN::new(2, &re, im.as_deref())?;
            let u = su.u();
            let phi = [u[[0, 0]], u[[1, 0]], u[[2, 0]], u[[3, 0]]];
            row.push((su, phi));
        }
        out.push(row);
    }
    Ok(out)
}

/// The observable of a 3×3 patch: zero-padded to 4×4 (right, bottom), `(M + Mᵀ)/2`.
pub fn observable(patch: ArrayView2<f64>) -> [[f64; 4]; 4] {
    let mut m = [[0.0; 4]; 4];
    for j in 0..4 {
        for k in 0..4 {
            let a = if j < 3 && k < 3 { patch[[j, k]] } else { 0.0 };
            let b = if j < 3 && k < 3 { patch[[k, j]] } else { 0.0 };
            m[j][k] = 0.5 * (a + b);
        }
    }
    m
}

/// `Re⟨φ|O|φ⟩`.
pub fn expectation(phi: &[C64; 4], o: &[[f64; 4]; 4]) -> f64 {
    let mut acc = C64::new(0.0, 0.0);
    for j in 0..4 {
        for k in 0..4 {
            acc += phi[j].conj() * o[j][k] * phi[k];
        }
    }
    acc.re
}

/// FlippedQuanv3x3 forward, per patch.
///
/// # Shapes
/// `x (B, C_in, H, W)`, `θ (C_out, C_in, 15)`, `bias (C_out,)` → `(B, C_out, H−2, W−2)`.
pub fn quanv_forward(
    x: &Array4<f64>,
    states: &[Vec<(SuN, [C64; 4])>],
    bias: &Array1<f64>,
) -> Array4<f64> {
    let (b, ci, h, w) = x.dim();
    let co = states.len();
    let (ho, wo) = (h - 2, w - 2);
    let mut y = Array4::<f64>::zeros((b, co, ho, wo));
    for bi in 0..b {
        for c in 0..ci {
            for r in 0..ho {
                for q in 0..wo {
                    let o_mat = observable(patch(x, bi, c, r, q));
                    for o in 0..co {
                        y[[bi, o, r, q]] += expectation(&states[o][c].1, &o_mat) / ci as f64;
                    }
                }
            }
        }
        for o in 0..co {
            y.index_axis_mut(Axis(0), bi).index_axis_mut(Axis(0), o).mapv_inplace(|v| v + bias[o]);
        }
    }
    y
}

/// FlippedQuanv3x3 backward: `(x̄, θ̄, bias̄)` from `ȳ`, per patch.
pub fn quanv_backward(
    x: &Array4<f64>,
    states: &[Vec<(SuN, [C64; 4])>],
    ybar: &Array4<f64>,
) -> Result<(Array4<f64>, QuantumGrads<Array3<f64>>)> {
    let (b, ci, h, w) = x.dim();
    let co = states.len();
    let (ho, wo) = (h - 2, w - 2);
    let mut xbar = Array4::<f64>::zeros((b, ci, h, w));
    let complex = matches!(states[0][0].0, SuN::Complex { .. });
    let mut g_re = Array3::<f64>::zeros((co, ci, 15));
    let mut g_im = complex.then(|| Array3::<f64>::zeros((co, ci, 15)));
    for o in 0..co {
        for c in 0..ci {
            let phi = &states[o][c].1;
            let mut kp = [[0.0; 3]; 3];
            for j in 0..3 {
                for k in 0..3 {
                    kp[j][k] = (phi[j].conj() * phi[k]).re;
                }
            }
            // Σ_patches ȳ · O(x) / C_in: the adjoint observable.
            let mut obar = [[0.0; 4]; 4];
            for bi in 0..b {
                for r in 0..ho {
                    for q in 0..wo {
                        let g = ybar[[bi, o, r, q]] / ci as f64;
                        if g == 0.0 {
                            continue;
                        }
                        let om = observable(patch(x, bi, c, r, q));
                        for j in 0..4 {
                            for k in 0..4 {
                                obar[j][k] += g * om[j][k];
                            }
                        }
                        for j in 0..3 {
                            for k in 0..3 {
                                xbar[[bi, c, r + j, q + k]] += g * kp[j][k];
                            }
                        }
                    }
                }
            }
            // f = Re φ†Oφ ⇒ φ̄ = 2 Ō φ; U e_0 = φ ⇒ Ū = φ̄ e_0ᵀ.
            let mut ubar = Array2::<C64>::zeros((4, 4));
            for j in 0..4 {
                let mut acc = C64::new(0.0, 0.0);
                for k in 0..4 {
                    acc += phi[k] * (2.0 * obar[j][k]);
                }
                ubar[[j, 0]] = acc;
            }
            let (dre, dim) = states[o][c].0.backward(&ubar)?;
            g_re.index_axis_mut(Axis(0), o).index_axis_mut(Axis(0), c).assign(&Array1::from(dre));
            if let (Some(g), Some(d)) = (g_im.as_mut(), dim) {
                g.index_axis_mut(Axis(0), o).index_axis_mut(Axis(0), c).assign(&Array1::from(d));
            }
        }
    }
    let gbias = ybar.sum_axis(Axis(3)).sum_axis(Axis(2)).sum_axis(Axis(0));
    Ok((xbar, (Quantum { re: g_re, im: g_im }, gbias)))
}

/// Conv2d (cross-correlation, stride 1, no padding).
///
/// # Shapes
/// `x (B, C_in, H, W)`, `w (C_out, C_in, 3, 3)`, `b (C_out,)` → `(B, C_out, H−2, W−2)`.
pub fn conv_forward(x: &Array4<f64>, w: &Array4<f64>, bias: &Array1<f64>) -> Array4<f64> {
    let (b, ci, h, wd) = x.dim();
    let (co, _, kh, kw) = w.dim();
    let (ho, wo) = (h - kh + 1, wd - kw + 1);
    let mut y = Array4::<f64>::zeros((b, co, ho, wo));
    for bi in 0..b {
        for o in 0..co {
            for r in 0..ho {
                for q in 0..wo {
                    let mut acc = bias[o];
                    for c in 0..ci {
                        for j in 0..kh {
                            for k in 0..kw {
                                acc += w[[o, c, j, k]] * x[[bi, c, r + j, q + k]];
                            }
                        }
                    }
                    y[[bi, o, r, q]] = acc;
                }
            }
        }
    }
    y
}

/// Conv2d backward: `(x̄, w̄, b̄)`.
pub fn conv_backward(
    x: &Array4<f64>,
    w: &Array4<f64>,
    ybar: &Array4<f64>,
) -> (Array4<f64>, Array4<f64>, Array1<f64>) {
    let (b, ci, h, wd) = x.dim();
    let (co, _, kh, kw) = w.dim();
    let (ho, wo) = (h - kh + 1, wd - kw + 1);
    let mut xbar = Array4::<f64>::zeros((b, ci, h, wd));
    let mut wbar = Array4::<f64>::zeros(w.dim());
    for bi in 0..b {
        for o in 0..co {
            for r in 0..ho {
                for q in 0..wo {
                    let g = ybar[[bi, o, r, q]];
                    for c in 0..ci {
                        for j in 0..kh {
                            for k in 0..kw {
                                wbar[[o, c, j, k]] += g * x[[bi, c, r + j, q + k]];
                                xbar[[bi, c, r + j, q + k]] += g * w[[o, c, j, k]];
                            }
                        }
                    }
                }
            }
        }
    }
    let bbar = ybar.sum_axis(Axis(3)).sum_axis(Axis(2)).sum_axis(Axis(0));
    (xbar, wbar, bbar)
}

/// DataReUploadingLinear: everything one sample's backward pass needs.
pub struct DruSample {
    exp: ExpISymmetric,
    /// `u_i = W ψ_{i−1}`, i = 1..L.
    u: Vec<Array1<C64>>,
    /// `ψ_0 … ψ_L`.
    psi: Vec<Array1<C64>>,
}

/// The number of qubits and input features of the paper's DataReUploadingLinear.
pub const DRU_QUBITS: usize = 7;

/// `H_M = (M + Mᵀ)/2` from an input vector zero-padded to `4^n` and reshaped row-major.
pub fn data_hamiltonian(v: ndarray::ArrayView1<f64>, n: usize) -> Array2<f64> {
    let dim = 1 << n;
    let mut m = Array2::<f64>::zeros((dim, dim));
    for (i, &x) in v.iter().enumerate() {
        m[[i / dim, i % dim]] = x;
    }
    (&m + &m.t()) * 0.5
}

/// Readout of the first `k` outputs of a state, in a convention.
pub fn readout(psi: &Array1<C64>, k: usize, conv: Convention) -> Vec<f64> {
    match conv {
        Convention::Code => (0..k).map(|i| psi[i].norm_sqr()).collect(),
        Convention::Paper => {
            let block = psi.len() / 16;
            (0..k).map(|i| (0..block).map(|m| psi[block * i + m].norm_sqr()).sum()).collect()
        }
    }
}

/// DataReUploadingLinear forward for a batch.
///
/// # Shapes
/// `v (B, F)` with `F ≤ 4^n`, `U_i` `L` matrices `2^n × 2^n`, `bias (K,)` → `(B, K)`.
pub fn dru_forward(
    v: &Array2<f64>,
    unitaries: &[SuN],
    bias: &Array1<f64>,
    n: usize,
    conv: Convention,
) -> Result<(Array2<f64>, Vec<DruSample>)> {
    let (b, _) = v.dim();
    let k = bias.len();
    let dim = 1 << n;
    let s = conv.embedding_scale(unitaries.len());
    let mut out = Array2::<f64>::zeros((b, k));
    let mut samples = Vec::with_capacity(b);
    for bi in 0..b {
        let h = data_hamiltonian(v.row(bi), n);
        let exp = ExpISymmetric::new(&h, s)?;
        let mut psi = vec![Array1::from_elem(dim, C64::new(1.0 / (dim as f64).sqrt(), 0.0))];
        let mut us = Vec::new();
        for su in unitaries {
            let u = exp.w.dot(psi.last().expect("ψ_0 exists"));
            psi.push(su.u().dot(&u));
            us.push(u);
        }
        let p = readout(psi.last().expect("ψ_L exists"), k, conv);
        for j in 0..k {
            out[[bi, j]] = p[j] + bias[j];
        }
        samples.push(DruSample { exp, u: us, psi });
    }
    Ok((out, samples))
}

/// DataReUploadingLinear backward: `(v̄, ω̄, bias̄)`.
pub fn dru_backward(
    samples: &[DruSample],
    unitaries: &[SuN],
    ybar: &Array2<f64>,
    features: usize,
    conv: Convention,
) -> Result<(Array2<f64>, QuantumGrads<Array2<f64>>)> {
    let (b, k) = ybar.dim();
    let layers = unitaries.len();
    let dim = unitaries[0].u().nrows();
    let mut vbar = Array2::<f64>::zeros((b, features));
    let mut ubars = vec![Array2::<C64>::zeros((dim, dim)); layers];
    for (bi, smp) in samples.iter().enumerate() {
        let psi_l = &smp.psi[layers];
        let mut psibar = Array1::<C64>::zeros(dim);
        match conv {
            Convention::Code => {
                for j in 0..k {
                    psibar[j] = psi_l[j] * (2.0 * ybar[[bi, j]]);
                }
            }
            Convention::Paper => {
                let block = dim / 16;
                for j in 0..k {
                    for m in 0..block {
                        psibar[block * j + m] = psi_l[block * j + m] * (2.0 * ybar[[bi, j]]);
                    }
                }
            }
        }
        let mut wbar = Array2::<C64>::zeros((dim, dim));
        for i in (0..layers).rev() {
            let u = &smp.u[i];
            outer_acc(&mut ubars[i], &psibar, u);
            let ubar_vec = linalg::adjoint(unitaries[i].u()).dot(&psibar);
            outer_acc(&mut wbar, &ubar_vec, &smp.psi[i]);
            psibar = linalg::adjoint(&smp.exp.w).dot(&ubar_vec);
        }
        let hbar = smp.exp.backward(&wbar);
        for f in 0..features {
            vbar[[bi, f]] = hbar[[f / dim, f % dim]];
        }
    }
    let npar = dim * dim - 1;
    let mut g_re = Array2::<f64>::zeros((layers, npar));
    let complex = matches!(unitaries[0], SuN::Complex { .. });
    let mut g_im = complex.then(|| Array2::<f64>::zeros((layers, npar)));
    for i in 0..layers {
        let (dre, dim_) = unitaries[i].backward(&ubars[i])?;
        g_re.row_mut(i).assign(&Array1::from(dre));
        if let (Some(g), Some(d)) = (g_im.as_mut(), dim_) {
            g.row_mut(i).assign(&Array1::from(d));
        }
    }
    let gbias = ybar.sum_axis(Axis(0));
    Ok((vbar, (Quantum { re: g_re, im: g_im }, gbias)))
}

/// `acc += a b†`.
fn outer_acc(acc: &mut Array2<C64>, a: &Array1<C64>, b: &Array1<C64>) {
    for (r, &ar) in a.iter().enumerate() {
        for (c, &bc) in b.iter().enumerate() {
            acc[[r, c]] += ar * bc.conj();
        }
    }
}

/// Mean softmax cross-entropy (natural log) and its gradient w.r.t. the logits.
pub fn cross_entropy(logits: &Array2<f64>, labels: &[usize]) -> (f64, Array2<f64>) {
    let (b, _) = logits.dim();
    let mut grad = Array2::<f64>::zeros(logits.dim());
    let mut loss = 0.0;
    for (bi, row) in logits.rows().into_iter().enumerate() {
        let m = row.fold(f64::NEG_INFINITY, |a, &x| a.max(x));
        let z: f64 = row.iter().map(|&x| (x - m).exp()).sum();
        let lse = m + z.ln();
        loss += lse - row[labels[bi]];
        for (j, &x) in row.iter().enumerate() {
            grad[[bi, j]] = (x - lse).exp() / b as f64;
        }
        grad[[bi, labels[bi]]] -= 1.0 / b as f64;
    }
    (loss / b as f64, grad)
}
