//! Batched, differentiable matrix exponentials on Burn tensors by Taylor series: the Taylor
//! implementations of the two primitives of [`crate::primitives`]:
//! - [`TaylorExp`] ([`MatrixExp`]): `exp(A)` for a batch of general complex matrices (SU(N), both
//!   parameter modes);
//! - [`TaylorRealEmbedding`] ([`DataEmbedding`]): `exp(i s H)` for a batch of real symmetric
//!   matrices (DataReUploadingLinear).
//!
//! They are Taylor series evaluated by Paterson–Stockmeyer, with scaling and
//! squaring. The plan (degree `m`, squarings `s`) is chosen from the largest 1-norm in the batch
//! (one scalar read back from the device): `θ = ‖A‖₁/2^s ≤ 1` keeps the series' cancellation
//! small (its terms are bounded by `e^θ`), and `m` is the smallest degree whose remainder bound
//! `θ^{m+1}/(m+1)! · 1/(1 − θ/(m+2))` is below the unit roundoff of the working precision.
//! Gradients are Burn's autodiff through this graph.
use crate::complex::CTensor;
use crate::primitives::{DataEmbedding, ExpPrecision, MatrixExp};
use burn::tensor::{DType, Tensor};

/// A Taylor plan: degree and number of squarings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TaylorPlan {
    /// Degree of the truncated series.
    pub degree: usize,
    /// Number of squarings.
    pub squarings: u32,
}

/// Unit roundoff of a dtype.
pub fn unit_roundoff(dtype: DType) -> f64 {
    match dtype {
        DType::F64 => f64::EPSILON / 2.0,
        DType::F16 => 2f64.powi(-11),
        DType::BF16 => 2f64.powi(-8),
        _ => (f32::EPSILON / 2.0) as f64,
    }
}

/// Choose `(m, s)` for a matrix of 1-norm `norm` in a precision with unit roundoff `u`.
pub fn plan(norm: f64, u: f64) -> TaylorPlan {
    let squarings = if norm > 1.0 { norm.log2().ceil() as u32 } else { 0 };
    let theta = norm / 2f64.powi(squarings as i32);
    let mut term = theta; // θ^{m+1}/(m+1)! for m = 0
    let mut degree = 0;
    loop {
        let bound = term / (1.0 - theta / (degree as f64 + 2.0)).max(1e-3);
        if bound <= u || degree >= 40 {
            break;
        }
        degree += 1;
        term *= theta / (degree as f64 + 1.0);
    }
    TaylorPlan { degree: degree.max(1), squarings }
}

fn factorials(m: usize) -> Vec<f64> {
    let mut c = vec![1.0; m + 1];
    for k in 1..=m {
        c[k] = c[k - 1] / k as f64;
    }
    c
}

fn eye_like(t: &Tensor<3>) -> Tensor<3> {
    let [_, n, _] = t.dims();
    let e: Tensor<2> = Tensor::<2>::eye(n, &t.device());
    let e = e.cast(t.dtype());
    e.unsqueeze::<3>()
}

/// Largest 1-norm over a batch of complex matrices, read back to the host.
pub fn max_norm1_c(a: &CTensor<3>) -> f64 {
    let abs = (a.re.clone().powi_scalar(2) + a.im.clone().powi_scalar(2)).sqrt();
    abs.sum_dim(1).max().into_scalar_f64()
}

/// Largest 1-norm over a batch of real matrices, read back to the host.
pub fn max_norm1_r(a: &Tensor<3>) -> f64 {
    a.clone().abs().sum_dim(1).max().into_scalar_f64()
}

trait ScalarF64 {
    fn into_scalar_f64(self) -> f64;
}
impl ScalarF64 for Tensor<1> {
    fn into_scalar_f64(self) -> f64 {
        let v: Vec<f64> = self.into_data().iter::<f64>().collect();
        v.first().copied().unwrap_or(f64::NAN)
    }
}

fn promote(dtype: DType, device: &burn::tensor::Device, precision: ExpPrecision) -> DType {
    match (precision, dtype) {
        (ExpPrecision::PromoteF64, DType::F32 | DType::F16 | DType::BF16) if device.supports_dtype(DType::F64) => {
            DType::F64
        }
        _ => dtype,
    }
}

/// Taylor series with scaling and squaring for general complex matrices.
#[derive(Debug, Clone, Copy)]
pub struct TaylorExp {
    /// Working precision for float32 inputs.
    pub precision: ExpPrecision,
}

impl TaylorExp {
    /// Evaluate with a given plan (exposed for tests and benches).
    pub fn expm_with(&self, a: CTensor<3>, plan: TaylorPlan) -> CTensor<3> {
        let a = a.scale(0.5f64.powi(plan.squarings as i32));
        let c = factorials(plan.degree);
        let mut r = paterson_stockmeyer_c(&a, &c);
        for _ in 0..plan.squarings {
            r = r.clone().matmul(r);
        }
        r
    }
}

impl MatrixExp for TaylorExp {
    fn expm(&self, a: CTensor<3>) -> CTensor<3> {
        let dtype = a.re.dtype();
        let work = promote(dtype, &a.re.device(), self.precision);
        let a = if work != dtype { a.map(|t| t.cast(work)) } else { a };
        let p = plan(max_norm1_c(&a), unit_roundoff(work));
        let r = self.expm_with(a, p);
        if work != dtype { r.map(|t| t.cast(dtype)) } else { r }
    }
    fn name(&self) -> String {
        format!("taylor-ps/{:?}", self.precision)
    }
}

/// `Σ_k c_k A^k` by Paterson–Stockmeyer for complex `A`.
fn paterson_stockmeyer_c(a: &CTensor<3>, c: &[f64]) -> CTensor<3> {
    let m = c.len() - 1;
    let q = ((m as f64).sqrt().ceil() as usize).max(1);
    let id = CTensor::from_real(eye_like(&a.re));
    let mut pw: Vec<CTensor<3>> = vec![id, a.clone()];
    for k in 2..=q {
        let next = pw[k - 1].clone().matmul(a.clone());
        pw.push(next);
    }
    let block = |j: usize| -> Option<CTensor<3>> {
        let mut acc: Option<CTensor<3>> = None;
        for i in 0..q {
            let k = j * q + i;
            if k > m {
                break;
            }
            let term = pw[i].clone().scale(c[k]);
            acc = Some(match acc {
                None => term,
                Some(s) => s.add(term),
            });
        }
        acc
    };
    let r = m / q;
    let mut res = block(r).expect("the top block has at least one term");
    for j in (0..r).rev() {
        res = res.matmul(pw[q].clone()).add(block(j).expect("lower blocks are full"));
    }
    res
}

/// `exp(i s H)` for real symmetric `H` by a Taylor series in real arithmetic: the even powers of
/// `sH` build the cosine, the odd powers the sine, and each squaring
/// `(C + iS)² = (C² − S²) + 2i·CS` (C and S commute) costs three real products.
#[derive(Debug, Clone, Copy)]
pub struct TaylorRealEmbedding {
    /// Working precision for float32 inputs.
    pub precision: ExpPrecision,
}

impl TaylorRealEmbedding {
    /// Evaluate with a given plan.
    pub fn exp_i_with(&self, x: Tensor<3>, plan: TaylorPlan) -> CTensor<3> {
        let x = x.mul_scalar(0.5f64.powi(plan.squarings as i32));
        let m = plan.degree;
        let c = factorials(m);
        // Coefficients of (iX)^k: i^k/k!.
        let coef = |k: usize| -> (f64, f64) {
            match k % 4 {
                0 => (c[k], 0.0),
                1 => (0.0, c[k]),
                2 => (-c[k], 0.0),
                _ => (0.0, -c[k]),
            }
        };
        let q = ((m as f64).sqrt().ceil() as usize).max(1);
        let mut pw: Vec<Tensor<3>> = vec![eye_like(&x), x.clone()];
        for k in 2..=q {
            let next = pw[k - 1].clone().matmul(x.clone());
            pw.push(next);
        }
        let block = |j: usize| -> CTensor<3> {
            let mut re: Option<Tensor<3>> = None;
            let mut im: Option<Tensor<3>> = None;
            for i in 0..q {
                let k = j * q + i;
                if k > m {
                    break;
                }
                let (a, b) = coef(k);
                if a != 0.0 {
                    let t = pw[i].clone().mul_scalar(a);
                    re = Some(match re { None => t, Some(s) => s + t });
                }
                if b != 0.0 {
                    let t = pw[i].clone().mul_scalar(b);
                    im = Some(match im { None => t, Some(s) => s + t });
                }
            }
            let z = || pw[0].clone().zeros_like() + x.clone().zeros_like();
            CTensor::new(re.unwrap_or_else(z), im.unwrap_or_else(z))
        };
        let r = m / q;
        let mut res = block(r);
        for j in (0..r).rev() {
            res = res.matmul_real(pw[q].clone()).add(block(j));
        }
        for _ in 0..plan.squarings {
            let cc = res.re.clone().matmul(res.re.clone());
            let ss = res.im.clone().matmul(res.im.clone());
            let cs = res.re.clone().matmul(res.im.clone());
            res = CTensor::new(cc - ss, cs.mul_scalar(2.0));
        }
        res
    }
}

impl DataEmbedding for TaylorRealEmbedding {
    fn exp_i(&self, h: Tensor<3>, s: f64) -> CTensor<3> {
        let dtype = h.dtype();
        let work = promote(dtype, &h.device(), self.precision);
        let h = if work != dtype { h.cast(work) } else { h };
        let x = h.mul_scalar(s);
        let p = plan(max_norm1_r(&x), unit_roundoff(work));
        let r = self.exp_i_with(x, p);
        if work != dtype { r.map(|t| t.cast(dtype)) } else { r }
    }
    fn name(&self) -> String {
        format!("taylor-real/{:?}", self.precision)
    }
}
