//! The HybridNet (levels 0, 1, 2) in float64, with a full reverse pass.
//!
//! Parameters are keyed by the authors' PyTorch `state_dict` names (docs/cli.md): `layers.0.weight`,
//! `layers.0.bias`, `layers.1.weight`, `layers.1.bias`, `layers.3.weight` / `layers.3.params`,
//! `layers.3.bias`.
use crate::layers::{self, DruSample, Quantum, SuN};
use crate::{Convention, ReferenceError, Result};
use ndarray::{Array1, Array2, Array4, ArrayD, Ix1, Ix2, Ix3, Ix4, IxDyn};
use std::collections::BTreeMap;

/// One named parameter: real part and, for a complex parameter, its imaginary part.
#[derive(Debug, Clone)]
pub struct Param {
    /// Real part.
    pub re: ArrayD<f64>,
    /// Imaginary part, for a complex parameter.
    pub im: Option<ArrayD<f64>>,
}

impl Param {
    /// A real parameter.
    pub fn real(re: ArrayD<f64>) -> Self {
        Self { re, im: None }
    }
}

/// Parameters by state-dict name.
pub type Params = BTreeMap<String, Param>;

/// The expected `(key, shape, may be complex)` list of a level with `c` input channels.
pub fn expected_keys(level: u8, c: usize) -> Vec<(&'static str, Vec<usize>, bool)> {
    let mut v = Vec::new();
    if level == 0 {
        v.push(("layers.0.weight", vec![32, c, 3, 3], false));
        v.push(("layers.0.bias", vec![32], false));
        v.push(("layers.1.weight", vec![16, 32, 3, 3], false));
        v.push(("layers.1.bias", vec![16], false));
    } else {
        v.push(("layers.0.weight", vec![32, c, 15], true));
        v.push(("layers.0.bias", vec![32, 1], true));
        v.push(("layers.1.weight", vec![16, 32, 15], true));
        v.push(("layers.1.bias", vec![16, 1], true));
    }
    if level == 2 {
        v.push(("layers.3.params", vec![10, 16383], true));
        v.push(("layers.3.bias", vec![10], true));
    } else {
        v.push(("layers.3.weight", vec![10, 12544], false));
        v.push(("layers.3.bias", vec![10], false));
    }
    v
}

/// Activations of one forward pass, by name, and what the backward pass needs.
pub struct Forward {
    /// `("layers.0", y0)`, `("layers.1", y1)`, `("flatten", f)`, `("layers.3", logits)`.
    pub acts: Vec<(String, ArrayD<f64>)>,
    /// The logits `(B, 10)`.
    pub logits: Array2<f64>,
    tape: Tape,
}

struct Tape {
    x: Array4<f64>,
    y0: Array4<f64>,
    y1: Array4<f64>,
    first: [LayerTape; 2],
    head: HeadTape,
}

enum LayerTape {
    Conv,
    Quanv(Vec<Vec<(SuN, [crate::C64; 4])>>),
}

enum HeadTape {
    Linear,
    Dru(Vec<SuN>, Vec<DruSample>),
}

/// The float64 HybridNet.
pub struct HybridNet {
    /// Replacement level 0, 1 or 2.
    pub level: u8,
    /// Embedding and readout convention (level 2).
    pub convention: Convention,
    /// Parameters by state-dict name.
    pub params: Params,
}

fn get<'a>(p: &'a Params, key: &str) -> Result<&'a Param> {
    p.get(key).ok_or_else(|| ReferenceError::Shape {
        what: format!("missing parameter {key}"),
        expected: vec![],
        found: vec![],
    })
}

fn dim<D: ndarray::Dimension>(a: &ArrayD<f64>, key: &str) -> Result<ndarray::Array<f64, D>> {
    a.clone().into_dimensionality::<D>().map_err(|_| ReferenceError::Shape {
        what: key.to_string(),
        expected: vec![],
        found: a.shape().to_vec(),
    })
}

fn quantum<D: ndarray::Dimension>(p: &Param, key: &str) -> Result<Quantum<ndarray::Array<f64, D>>> {
    Ok(Quantum {
        re: dim::<D>(&p.re, key)?,
        im: p.im.as_ref().map(|a| dim::<D>(a, key)).transpose()?,
    })
}

impl HybridNet {
    /// Forward pass.
    ///
    /// # Shapes
    /// `x (B, C, 32, 32)` → logits `(B, 10)`.
    pub fn forward(&self, x: &Array4<f64>) -> Result<Forward> {
        let c = x.dim().1;
        for (key, shape, _) in expected_keys(self.level, c) {
            let p = get(&self.params, key)?;
            if p.re.shape() != shape.as_slice() {
                return Err(ReferenceError::Shape {
                    what: key.to_string(),
                    expected: shape,
                    found: p.re.shape().to_vec(),
                });
            }
        }
        let mut first = Vec::new();
        let mut h = x.clone();
        let mut outs = Vec::new();
        for l in 0..2 {
            let wk = format!("layers.{l}.weight");
            let bk = format!("layers.{l}.bias");
            if self.level == 0 {
                let w = dim::<Ix4>(&get(&self.params, &wk)?.re, &wk)?;
                let b = dim::<Ix1>(&get(&self.params, &bk)?.re, &bk)?;
                h = layers::conv_forward(&h, &w, &b);
                first.push(LayerTape::Conv);
            } else {
                let theta = quantum::<Ix3>(get(&self.params, &wk)?, &wk)?;
                let b = get(&self.params, &bk)?.re.iter().copied().collect::<Array1<f64>>();
                let states = layers::quanv_states(&theta)?;
                h = layers::quanv_forward(&h, &states, &b);
                first.push(LayerTape::Quanv(states));
            }
            outs.push(h.clone());
        }
        let bsz = h.dim().0;
        let flat = h.clone().into_shape_with_order((bsz, 16 * 28 * 28)).map_err(|_| {
            ReferenceError::Shape { what: "flatten".into(), expected: vec![16, 28, 28], found: h.shape().to_vec() }
        })?;
        let bias = dim::<Ix1>(&get(&self.params, "layers.3.bias")?.re, "layers.3.bias")?;
        let (logits, head) = if self.level == 2 {
            let omega = quantum::<Ix2>(get(&self.params, "layers.3.params")?, "layers.3.params")?;
            let sus = (0..omega.re.nrows())
                .map(|i| {
                    let re = omega.re.row(i).to_vec();
                    let im = omega.im.as_ref().map(|m| m.row(i).to_vec());
                    SuN::new(layers::DRU_QUBITS, &re, im.as_deref())
                })
                .collect::<Result<Vec<_>>>()?;
            let (y, samples) = layers::dru_forward(&flat, &sus, &bias, layers::DRU_QUBITS, self.convention)?;
            (y, HeadTape::Dru(sus, samples))
        } else {
            let w = dim::<Ix2>(&get(&self.params, "layers.3.weight")?.re, "layers.3.weight")?;
            (flat.dot(&w.t()) + &bias, HeadTape::Linear)
        };
        if logits.iter().any(|v| !v.is_finite()) {
            return Err(ReferenceError::NonFinite { what: "logits".into() });
        }
        let mut it = outs.into_iter();
        let y0 = it.next().expect("two layers");
        let y1 = it.next().expect("two layers");
        let acts = vec![
            ("layers.0".to_string(), y0.clone().into_dyn()),
            ("layers.1".to_string(), y1.clone().into_dyn()),
            ("flatten".to_string(), flat.into_dyn()),
            ("layers.3".to_string(), logits.clone().into_dyn()),
        ];
        let mut fi = first.into_iter();
        let tape = Tape {
            x: x.clone(),
            y0,
            y1,
            first: [fi.next().expect("layer 0"), fi.next().expect("layer 1")],
            head,
        };
        Ok(Forward { acts, logits, tape })
    }

    /// Reverse pass from `∂L/∂logits`: gradients by state-dict name (complex parameters get an
    /// imaginary part holding `∂L/∂Im`; the imaginary part of a bias gets zero, as it is ignored).
    pub fn backward(&self, fwd: &Forward, gl: &Array2<f64>) -> Result<Params> {
        let t = &fwd.tape;
        let mut g = Params::new();
        let bsz = gl.nrows();
        let flat = t.y1.clone().into_shape_with_order((bsz, 12544)).expect("flatten of (B,16,28,28)");
        let gflat = match &t.head {
            HeadTape::Linear => {
                let w = dim::<Ix2>(&get(&self.params, "layers.3.weight")?.re, "layers.3.weight")?;
                g.insert("layers.3.weight".into(), Param::real(gl.t().dot(&flat).into_dyn()));
                g.insert("layers.3.bias".into(), Param::real(gl.sum_axis(ndarray::Axis(0)).into_dyn()));
                gl.dot(&w)
            }
            HeadTape::Dru(sus, samples) => {
                let (vbar, (om, gb)) = layers::dru_backward(samples, sus, gl, 12544, self.convention)?;
                g.insert("layers.3.params".into(), Param { re: om.re.into_dyn(), im: om.im.map(|a| a.into_dyn()) });
                let bim = get(&self.params, "layers.3.bias")?.im.as_ref().map(|a| ArrayD::zeros(a.raw_dim()));
                g.insert("layers.3.bias".into(), Param { re: gb.into_dyn(), im: bim });
                vbar
            }
        };
        let mut gy = gflat.into_shape_with_order((bsz, 16, 28, 28)).expect("unflatten");
        for l in (0..2).rev() {
            let input = if l == 0 { &t.x } else { &t.y0 };
            let wk = format!("layers.{l}.weight");
            let bk = format!("layers.{l}.bias");
            match &t.first[l] {
                LayerTape::Conv => {
                    let w = dim::<Ix4>(&get(&self.params, &wk)?.re, &wk)?;
                    let (gx, gw, gb) = layers::conv_backward(input, &w, &gy);
                    g.insert(wk, Param::real(gw.into_dyn()));
                    g.insert(bk, Param::real(gb.into_dyn()));
                    gy = gx;
                }
                LayerTape::Quanv(states) => {
                    let (gx, (th, gb)) = layers::quanv_backward(input, states, &gy)?;
                    g.insert(wk, Param { re: th.re.into_dyn(), im: th.im.map(|a| a.into_dyn()) });
                    let bp = get(&self.params, &bk)?;
                    let gb = gb.into_shape_with_order(IxDyn(bp.re.shape())).expect("bias (C_out, 1)");
                    let bim = bp.im.as_ref().map(|a| ArrayD::zeros(a.raw_dim()));
                    g.insert(bk, Param { re: gb, im: bim });
                    gy = gx;
                }
            }
        }
        Ok(g)
    }

    /// Loss and gradients for labelled inputs.
    pub fn loss_and_grads(&self, x: &Array4<f64>, labels: &[usize]) -> Result<(Forward, f64, Params)> {
        let fwd = self.forward(x)?;
        let (loss, gl) = layers::cross_entropy(&fwd.logits, labels);
        let g = self.backward(&fwd, &gl)?;
        Ok((fwd, loss, g))
    }
}

/// Random parameters with the model's initial distributions (classical `U(±1/√fan_in)`,
/// quantum `N(0, 1)`; in complex mode an imaginary part `N(0, σ²)` with `σ = 0.1·√(15/(4^n−1))`,
/// so that the non-Hermitian part of every generator has a spectral norm of about 0.8 whatever
/// `n` is and the complex paths are exercised without overflowing), from a caller-supplied source of uniform numbers in `[0, 1)`.
pub fn random_params(level: u8, c: usize, complex: bool, unif: &mut impl FnMut() -> f64) -> Params {
    let normal = |u: &mut dyn FnMut() -> f64| {
        let (u1, u2) = (u().max(1e-300), u());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    };
    let mut p = Params::new();
    for (key, shape, quantum_param) in expected_keys(level, c) {
        let n: usize = shape.iter().product();
        let re: Vec<f64> = if quantum_param {
            (0..n).map(|_| normal(unif)).collect()
        } else {
            let fan_in: usize = match key {
                "layers.0.weight" | "layers.0.bias" => c * 9,
                "layers.1.weight" | "layers.1.bias" => 32 * 9,
                _ => 12544,
            };
            let bound = 1.0 / (fan_in as f64).sqrt();
            (0..n).map(|_| (2.0 * unif() - 1.0) * bound).collect()
        };
        let strings = shape.last().copied().unwrap_or(1).max(15);
        let sigma = 0.1 * (15.0 / strings as f64).sqrt();
        let im = (complex && quantum_param).then(|| {
            ArrayD::from_shape_vec(IxDyn(&shape), (0..n).map(|_| sigma * normal(unif)).collect())
                .expect("shape")
        });
        p.insert(key.to_string(), Param { re: ArrayD::from_shape_vec(IxDyn(&shape), re).expect("shape"), im });
    }
    p
}
