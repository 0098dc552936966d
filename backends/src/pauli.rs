//! The generator `Σ_j θ_j G_j` on Burn tensors through the fast Pauli transform (docs/spec.md §2),
//! never through a dense `(4^n − 1) × 2^n × 2^n` basis:
//! `H[c ⊕ x, c] = Σ_z θ(x, z) · i^{|x∧z|} · (−1)^{|z∧c|}`, a length-`2^n` Walsh–Hadamard
//! transform for each X-mask `x`.
//!
//! [`PauliTransform`] has two implementations: [`ButterflyWht`] (`n` butterfly stages,
//! `O(n·4^n)` work) and [`DenseHadamard`] (one `2^n × 2^n` product per X-mask, `O(8^n)`); the
//! conformance suite checks them against each other and against the reference.
use crate::complex::CTensor;
use burn::tensor::{Int, Tensor, TensorData};
use std::fmt::Debug;

/// Builds the generator of `SU(2^n)` for a batch of parameter vectors.
pub trait PauliTransform: Debug + Send + Sync {
    /// # Shapes
    /// `theta (G, 4^n − 1)` complex → `(G, 2^n, 2^n)` complex.
    fn generator(&self, theta: CTensor<2>, n: usize) -> CTensor<3>;
    /// A short name for reports.
    fn name(&self) -> String;
}

/// Host-side tables of the transform for `n` qubits.
struct Tables {
    /// For flat position `x·D + z`: index into θ padded with a leading zero (`I…I`).
    perm: Vec<i64>,
    /// Real and imaginary parts of `i^{|x∧z|}`.
    phase_re: Vec<f64>,
    phase_im: Vec<f64>,
    /// For flat position `r·D + c` of `H`: flat position `(r ⊕ c)·D + c` of `F[x, c]`.
    gather: Vec<i64>,
}

fn tables(n: usize) -> Tables {
    let d = 1usize << n;
    let mut perm = vec![0i64; d * d];
    let mut phase_re = vec![0.0; d * d];
    let mut phase_im = vec![0.0; d * d];
    for x in 0..d {
        for z in 0..d {
            // Digits per qubit q (most significant first): I=0, X=1, Y=2, Z=3.
            let mut code = 0usize;
            for q in 0..n {
                let bit = 1 << (n - 1 - q);
                let digit = match (x & bit != 0, z & bit != 0) {
                    (false, false) => 0,
                    (true, false) => 1,
                    (true, true) => 2,
                    (false, true) => 3,
                };
                code = code * 4 + digit;
            }
            perm[x * d + z] = code as i64; // θ_pad[0] = 0 stands for I…I.
            let (re, im) = match (x & z).count_ones() % 4 {
                0 => (1.0, 0.0),
                1 => (0.0, 1.0),
                2 => (-1.0, 0.0),
                _ => (0.0, -1.0),
            };
            phase_re[x * d + z] = re;
            phase_im[x * d + z] = im;
        }
    }
    let mut gather = vec![0i64; d * d];
    for r in 0..d {
        for c in 0..d {
            gather[r * d + c] = (((r ^ c) * d) + c) as i64;
        }
    }
    Tables { perm, phase_re, phase_im, gather }
}

/// `a(x, z) = θ(x, z) · i^{|x∧z|}` laid out as `(G·D, D)`, and the gather that finishes `H`.
fn prepare(theta: CTensor<2>, n: usize) -> (CTensor<2>, Tensor<1, Int>, usize) {
    let d = 1usize << n;
    let [g, p] = theta.re.dims();
    assert_eq!(p, d * d - 1, "θ must have 4^n − 1 = {} entries per row, found {p}", d * d - 1);
    let device = theta.re.device();
    let dtype = theta.re.dtype();
    let t = tables(n);
    let zero = Tensor::<2>::zeros([g, 1], (&device, dtype));
    let pad = CTensor::new(
        Tensor::cat(vec![zero.clone(), theta.re], 1),
        Tensor::cat(vec![zero, theta.im], 1),
    );
    let perm = Tensor::<1, Int>::from_data(TensorData::new(t.perm, [d * d]), &device);
    let sel = pad.map(|x| x.select(1, perm.clone()));
    let ph = CTensor::new(
        Tensor::<1>::from_data(TensorData::new(t.phase_re, [d * d]), (&device, dtype)).unsqueeze::<2>(),
        Tensor::<1>::from_data(TensorData::new(t.phase_im, [d * d]), (&device, dtype)).unsqueeze::<2>(),
    );
    let a = sel.mul(ph).map(|x| x.reshape([g * d, d]));
    let gather = Tensor::<1, Int>::from_data(TensorData::new(t.gather, [d * d]), &device);
    (a, gather, g)
}

fn finish(f: CTensor<2>, gather: Tensor<1, Int>, g: usize, d: usize) -> CTensor<3> {
    f.map(|x| x.reshape([g, d * d]).select(1, gather.clone()).reshape([g, d, d]))
}

/// The Walsh–Hadamard transform as `n` butterfly stages of reshapes, slices and adds.
#[derive(Debug, Clone, Copy, Default)]
pub struct ButterflyWht;

/// `f(c) = Σ_z a(z)(−1)^{|z∧c|}` along the last axis of `(R, 2^n)`.
pub fn wht_butterfly(a: Tensor<2>, n: usize) -> Tensor<2> {
    let [rows, d] = a.dims();
    let mut x = a;
    for k in 0..n {
        let h = 1usize << k;
        let blocks = d / (2 * h);
        let v = x.reshape([rows, blocks, 2, h]);
        let lo = v.clone().slice([0..rows, 0..blocks, 0..1, 0..h]);
        let hi = v.slice([0..rows, 0..blocks, 1..2, 0..h]);
        x = Tensor::cat(vec![lo.clone() + hi.clone(), lo - hi], 2).reshape([rows, d]);
    }
    x
}

impl PauliTransform for ButterflyWht {
    fn generator(&self, theta: CTensor<2>, n: usize) -> CTensor<3> {
        let (a, gather, g) = prepare(theta, n);
        let f = a.map(|x| wht_butterfly(x, n));
        finish(f, gather, g, 1 << n)
    }
    fn name(&self) -> String {
        "butterfly-wht".into()
    }
}

/// The Walsh–Hadamard transform as a product with the dense `±1` Hadamard matrix.
#[derive(Debug, Clone, Copy, Default)]
pub struct DenseHadamard;

impl PauliTransform for DenseHadamard {
    fn generator(&self, theta: CTensor<2>, n: usize) -> CTensor<3> {
        let d = 1usize << n;
        let device = theta.re.device();
        let dtype = theta.re.dtype();
        let had: Vec<f64> = (0..d * d)
            .map(|i| if ((i / d) & (i % d)).count_ones() % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let had = Tensor::<2>::from_data(TensorData::new(had, [d, d]), (&device, dtype));
        let (a, gather, g) = prepare(theta, n);
        let f = a.map(|x| x.matmul(had.clone()));
        finish(f, gather, g, d)
    }
    fn name(&self) -> String {
        "dense-hadamard".into()
    }
}

/// The adjoint of the generator map `θ ↦ Σ_j θ_j P_j` on the host, float64: for a cotangent
/// `Ḡ (L, 2^n, 2^n)` (row-major real pairs `(∂L/∂Re G, ∂L/∂Im G)`), `θ̄_j = ⟨P_j, Ḡ⟩ =
/// Σ_{r,c} conj(P_j[r, c]) Ḡ[r, c]` (real part: `∂L/∂Re θ_j`, imaginary: `∂L/∂Im θ_j`), `(L, 4^n − 1)`
/// each. The same fast transform read backwards: `F̄[x, c] = Ḡ[c ⊕ x, c]`, one length-`2^n`
/// Walsh–Hadamard transform over `c` for each X-mask `x` (it is its own transpose), times
/// `conj(i^{|x∧z|})`; `O(L·n·4^n)` work. Both [`PauliTransform`]s compute the generator map, so
/// this is the adjoint of either (checked against autodiff through both by the tests below).
///
/// # Panics
/// If a length is not `L·4^n`.
pub fn generator_adjoint(gbar_re: &[f64], gbar_im: &[f64], n: usize) -> (Vec<f64>, Vec<f64>) {
    let d = 1usize << n;
    let dd = d * d;
    assert!(gbar_re.len() % dd == 0 && gbar_re.len() == gbar_im.len(), "Ḡ must be L·{dd} entries a part");
    let layers = gbar_re.len() / dd;
    let t = tables(n);
    let (mut out_re, mut out_im) = (vec![0.0; layers * (dd - 1)], vec![0.0; layers * (dd - 1)]);
    let (mut fr, mut fi) = (vec![0.0; d], vec![0.0; d]);
    for l in 0..layers {
        let (gr, gi) = (&gbar_re[l * dd..(l + 1) * dd], &gbar_im[l * dd..(l + 1) * dd]);
        for x in 0..d {
            for c in 0..d {
                fr[c] = gr[(c ^ x) * d + c];
                fi[c] = gi[(c ^ x) * d + c];
            }
            wht_in_place(&mut fr);
            wht_in_place(&mut fi);
            for z in 0..d {
                let k = x * d + z;
                let code = t.perm[k] as usize;
                if code == 0 {
                    continue; // I…I is not a parameter
                }
                // conj(φ)·(fr + i fi), φ = phase_re + i phase_im.
                let (pr, pi) = (t.phase_re[k], t.phase_im[k]);
                out_re[l * (dd - 1) + code - 1] = pr * fr[z] + pi * fi[z];
                out_im[l * (dd - 1) + code - 1] = pr * fi[z] - pi * fr[z];
            }
        }
    }
    (out_re, out_im)
}

/// The generator map `θ ↦ Σ_j θ_j P_j` on the host, float64: `theta (G, 4^n − 1)` as real and
/// (optional) imaginary parts → `H (G, 2^n, 2^n)` row-major `(re, im)`. The transform of the
/// module docs on slices: for each X-mask `x`, `F[z] = θ(x, z)·i^{|x∧z|}`, one length-`2^n`
/// Walsh–Hadamard transform over `z`, `H[c ⊕ x, c] = f(c)`; `O(G·n·4^n)` work. The host twin of
/// both [`PauliTransform`]s ([`generator_adjoint`] is its adjoint; checked against
/// [`ButterflyWht`] below).
///
/// # Panics
/// If a length is not `G·(4^n − 1)`.
pub fn generator_host(theta_re: &[f64], theta_im: Option<&[f64]>, n: usize) -> (Vec<f64>, Vec<f64>) {
    let d = 1usize << n;
    let (dd, p) = (d * d, d * d - 1);
    assert!(theta_re.len() % p == 0 && theta_im.is_none_or(|t| t.len() == theta_re.len()), "θ must be G·{p} entries a part");
    let groups = theta_re.len() / p;
    let t = tables(n);
    let (mut hr, mut hi) = (vec![0.0; groups * dd], vec![0.0; groups * dd]);
    let (mut fr, mut fi) = (vec![0.0; d], vec![0.0; d]);
    for g in 0..groups {
        let at = |code: usize, part: Option<&[f64]>| if code == 0 { 0.0 } else { part.map_or(0.0, |v| v[g * p + code - 1]) };
        for x in 0..d {
            for z in 0..d {
                let k = x * d + z;
                let code = t.perm[k] as usize;
                let (a, b) = (at(code, Some(theta_re)), at(code, theta_im));
                let (pr, pi) = (t.phase_re[k], t.phase_im[k]);
                fr[z] = pr * a - pi * b;
                fi[z] = pr * b + pi * a;
            }
            wht_in_place(&mut fr);
            wht_in_place(&mut fi);
            for c in 0..d {
                hr[g * dd + (c ^ x) * d + c] = fr[c];
                hi[g * dd + (c ^ x) * d + c] = fi[c];
            }
        }
    }
    (hr, hi)
}

/// `f(c) ← Σ_z f(z)(−1)^{|z∧c|}` in place (length a power of two).
fn wht_in_place(f: &mut [f64]) {
    let d = f.len();
    let mut h = 1;
    while h < d {
        for blk in (0..d).step_by(2 * h) {
            for i in blk..blk + h {
                let (a, b) = (f[i], f[i + h]);
                f[i] = a + b;
                f[i + h] = a - b;
            }
        }
        h *= 2;
    }
}

#[cfg(test)]
mod adjoint_tests {
    use super::*;
    use crate::device::DeviceName;

    /// [`generator_host`] against [`ButterflyWht`] on the device in float64, n = 1, 2, 3, three
    /// groups, complex θ; max absolute entry error.
    #[test]
    fn the_host_generator_is_the_transforms_generator() {
        let device = DeviceName::parse("flex").unwrap().device().unwrap();
        let mut failures = Vec::new();
        for n in 1..=3usize {
            let (d, g) = (1usize << n, 3usize);
            let p = d * d - 1;
            let mut s = 11u64 + n as u64;
            let mut rnd = |k: usize| -> Vec<f64> { (0..k).map(|_| { s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0 }).collect() };
            let (tr, ti) = (rnd(g * p), rnd(g * p));
            let up = |v: &Vec<f64>| Tensor::<2>::from_data(TensorData::new(v.clone(), [g, p]), (&device, burn::tensor::DType::F64));
            let want = ButterflyWht.generator(CTensor::new(up(&tr), up(&ti)), n);
            let (hr, hi) = generator_host(&tr, Some(&ti), n);
            let (wr, wi): (Vec<f64>, Vec<f64>) = (want.re.to_data().iter::<f64>().collect(), want.im.to_data().iter::<f64>().collect());
            let err = hr.iter().zip(&wr).chain(hi.iter().zip(&wi)).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            if !(err <= 1e-14) {
                failures.push(format!("n = {n}: max |host − device| = {err:.2e}"));
            }
        }
        assert!(failures.is_empty(), "{}", failures.join("\n"));
    }

    /// `⟨generator(θ), Ḡ⟩` differentiated by autodiff through both transforms against
    /// [`generator_adjoint`], for n = 1, 2, 3 and two layers, complex θ and Ḡ; relative 2-norm
    /// error of the whole gradient (re and im parts together).
    #[test]
    fn generator_adjoint_is_the_vjp_of_both_transforms() {
        let device = DeviceName::parse("flex").unwrap().device().unwrap().autodiff();
        let mut failures = Vec::new();
        let mut s = 7u64;
        let mut rnd = |k: usize| -> Vec<f64> {
            (0..k)
                .map(|_| {
                    s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
                })
                .collect()
        };
        for n in 1..=3usize {
            let (d, l) = (1usize << n, 2usize);
            let p = d * d - 1;
            let (tr, ti, gr, gi) = (rnd(l * p), rnd(l * p), rnd(l * d * d), rnd(l * d * d));
            let (wr, wi) = generator_adjoint(&gr, &gi, n);
            let transforms: [&dyn PauliTransform; 2] = [&ButterflyWht, &DenseHadamard];
            for tf in transforms {
                let up = |v: &Vec<f64>, shape: [usize; 2]| Tensor::<2>::from_data(TensorData::new(v.clone(), shape), (&device, burn::tensor::DType::F64));
                let (a, b) = (up(&tr, [l, p]).require_grad(), up(&ti, [l, p]).require_grad());
                let g = tf.generator(CTensor::new(a.clone(), b.clone()), n);
                let gb = |v: &Vec<f64>| Tensor::<3>::from_data(TensorData::new(v.clone(), [l, d, d]), (&device, burn::tensor::DType::F64));
                let root = (g.re * gb(&gr)).sum() + (g.im * gb(&gi)).sum();
                let grads = root.backward();
                let got: Vec<f64> = [a.grad(&grads).unwrap(), b.grad(&grads).unwrap()].iter().flat_map(|t| t.to_data().iter::<f64>().collect::<Vec<_>>()).collect();
                let want: Vec<f64> = wr.iter().chain(&wi).copied().collect();
                let err = got.iter().zip(&want).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt() / want.iter().map(|y| y * y).sum::<f64>().sqrt();
                if !(err <= 1e-13) {
                    failures.push(format!("n = {n}, {}: ‖Δ‖₂/‖θ̄‖₂ = {err:.2e}", tf.name()));
                }
            }
        }
        assert!(failures.is_empty(), "{}", failures.join("\n"));
    }
}
