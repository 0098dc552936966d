//! Unitarity and normalisation drift of a model (the discrepancy study).
//!
//! With complex quantum parameters (the authors' PyTorch mode) the imaginary parts train, the
//! generators `G = Σ θ_j P_j` stop being Hermitian, the "unitaries" `exp(iG)` stop being unitary
//! and the level-2 state stops being normalised. Three numbers measure how far:
//!
//! - `hermiticity`: `max ‖G − G†‖_F` over every generator of every quantum layer (the SU(4)s of
//!   both quanv layers and the SU(128)s of the DRU head). For Pauli coefficients θ,
//!   `‖G − G†‖_F = 2·√N·‖Im θ‖₂` (the Paulis are orthogonal, `Tr(P_i P_j) = N·δ_ij`);
//!   [`hermiticity_closed_form`] computes that, and a test holds the two together.
//! - `unitarity`: `max ‖U†U − I‖_F` over the same matrices `U = exp(iG)`, computed with the
//!   model's own primitives (Pauli transform and exponential) in the model's dtype.
//! - `psi_norm`: `max_b |‖ψ_L(x_b)‖² − 1|` over a batch of images, `ψ_L` the DRU head's final
//!   state (level 2 only).
//!
//! A layer that does not exist at a level gives `None` (level 0 has no quantum layer; only level 2
//! has a state). Every number is a max over matrices or images, never a mean, so a single layer
//! that drifts shows.
use qcreep_backends::complex::CTensor;
use qcreep_backends::device::host;
use qcreep_backends::layers::{DataReUploadingLinear, FlippedQuanv3x3};
use qcreep_backends::model::{Feature, Head, HybridNet};
use burn::tensor::Tensor;
use serde::{Deserialize, Serialize};

/// The three drift measures of a model (module docs); `None` where the level has no such layer.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Drift {
    /// `max_b |‖ψ_L‖² − 1|` over the batch (level 2).
    pub psi_norm: Option<f64>,
    /// `max ‖U†U − I‖_F` over the SU layers (levels 1, 2).
    pub unitarity: Option<f64>,
    /// `max ‖G − G†‖_F` over the generators (levels 1, 2).
    pub hermiticity: Option<f64>,
}

fn max_opt(a: Option<f64>, b: f64) -> Option<f64> {
    Some(a.map_or(b, |a| a.max(b)))
}

/// `‖G − G†‖_F` and `‖U†U − I‖_F` of every matrix, maximised.
///
/// # Shapes
/// `θ (M, 4^n − 1)` complex, `n` qubits.
fn su_drift(theta: CTensor<2>, n: usize, layers_prims: &qcreep_backends::layers::Primitives) -> (f64, f64) {
    let d = 1usize << n;
    let [m, _] = theta.re.dims();
    let g = layers_prims.pauli.generator(theta, n);
    let herm = g.clone().sub(g.clone().adjoint()).norm_sqr().sum_dim(2).sum_dim(1).reshape([m]);
    let u = layers_prims.expm.expm(g.mul_i());
    let eye = Tensor::<2>::eye(d, &u.re.device()).cast(u.re.dtype()).unsqueeze::<3>();
    let uu = u.clone().adjoint().matmul(u);
    let dev = CTensor::new(uu.re - eye, uu.im).norm_sqr().sum_dim(2).sum_dim(1).reshape([m]);
    let maxsqrt = |t: Tensor<1>| host(&t).into_iter().fold(0.0f64, |a, v| a.max(v.sqrt()));
    (maxsqrt(herm), maxsqrt(dev))
}

fn quanv_theta(q: &FlippedQuanv3x3) -> CTensor<2> {
    let [co, ci, p] = q.theta_re.dims();
    let re = q.theta_re.val().reshape([co * ci, p]);
    let im = match &q.theta_im {
        Some(t) => t.val().reshape([co * ci, p]),
        None => re.zeros_like(),
    };
    CTensor::new(re, im)
}

fn dru_theta(h: &DataReUploadingLinear) -> CTensor<2> {
    let re = h.omega_re.val();
    let im = match &h.omega_im {
        Some(t) => t.val(),
        None => re.zeros_like(),
    };
    CTensor::new(re, im)
}

/// The drift of `model`, with `psi_norm` over the images `x` (module docs).
///
/// # Shapes
/// `x (B, C, 32, 32)`.
pub fn drift(model: &HybridNet, x: Tensor<4>) -> Drift {
    let mut out = Drift::default();
    for f in [&model.layer0, &model.layer1] {
        if let Feature::Quanv(q) = f {
            let (h, u) = su_drift(quanv_theta(q), 2, &q.prims);
            out.hermiticity = max_opt(out.hermiticity, h);
            out.unitarity = max_opt(out.unitarity, u);
        }
    }
    if let Head::Dru(d) = &model.head {
        let (h, u) = su_drift(dru_theta(d), d.qubits, &d.prims);
        out.hermiticity = max_opt(out.hermiticity, h);
        out.unitarity = max_opt(out.unitarity, u);
        let y = model.layer1.forward(model.layer0.forward(x));
        let norms = d.state(y.flatten(1, 3)).norm_sqr().sum_dim(1);
        out.psi_norm = Some(host(&norms).into_iter().fold(0.0f64, |a, v| a.max((v - 1.0).abs())));
    }
    out
}

/// `max ‖G − G†‖_F = 2·√N·‖Im θ‖₂` over the rows of a `(M, 4^n − 1)` imaginary-part array
/// (row-major, `N = 2^n`): the closed form the Pauli orthogonality gives (module docs).
pub fn hermiticity_closed_form(im: &[f64], n: usize) -> f64 {
    let p = (1usize << (2 * n)) - 1;
    let root_n = ((1usize << n) as f64).sqrt();
    im.chunks(p).map(|r| 2.0 * root_n * r.iter().map(|v| v * v).sum::<f64>().sqrt()).fold(0.0, f64::max)
}
