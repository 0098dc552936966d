//! The initial parameters (docs/spec.md §6), drawn from qcreep's random streams in the order of either
//! code base: one sequential stream (PyTorch) or split keys per layer (the authors' Equinox code),
//! in real or complex mode.
use crate::precision::Precision;
use crate::rng::{Key, SplitMix64};
use crate::state::{HostArray, StateDict, expected_keys};
use serde::{Deserialize, Serialize};

/// Which random stream initialises the parameters (same distributions, docs/spec.md §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Init {
    /// One sequential generator seeded by `--seed`, drawn in state-dict order (PyTorch's global
    /// generator).
    Torch,
    /// `Key(seed)` split in 3 (one key a layer), each layer's key split in 2 (weight, bias), as
    /// `HybridNet(level, key)` in the authors' Equinox code.
    Jax,
}

/// Real or complex quantum parameters (docs/spec.md §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ParamDtype {
    /// Real θ, ω and quanv bias (JAX).
    Real,
    /// Complex (PyTorch `randn(...).type(cfloat)`: imaginary parts start at 0 and are trained).
    Complex,
}


/// Initial parameters (docs/spec.md §6): classical weights and biases U(−1/√fan_in, 1/√fan_in), quantum
/// θ, ω and biases N(0, 1); complex parameters start with zero imaginary parts. Rounded to `p`.
pub fn init_params(level: u8, c: usize, dtype: ParamDtype, init: Init, seed: u64, p: Precision) -> StateDict {
    let specs = expected_keys(level, c);
    // One stream per state-dict entry: sequential (torch) or from the split keys (jax).
    let mut torch = SplitMix64(seed);
    let layer_keys = Key(seed).split(3);
    let mut sd = StateDict::new();
    for (i, s) in specs.iter().enumerate() {
        let mut jax;
        let r: &mut SplitMix64 = match init {
            Init::Torch => &mut torch,
            Init::Jax => {
                jax = layer_keys[i / 2].split(2)[i % 2].stream();
                &mut jax
            }
        };
        let n: usize = s.shape.iter().product();
        let re: Vec<f64> = if s.quantum {
            (0..n).map(|_| p.round(r.normal())).collect()
        } else {
            let fan_in: usize = match i / 2 {
                0 => c * 9,
                1 => 32 * 9,
                _ => crate::FLAT_FEATURES,
            };
            let bound = 1.0 / (fan_in as f64).sqrt();
            (0..n).map(|_| p.round((2.0 * r.uniform() - 1.0) * bound)).collect()
        };
        let im = (s.quantum && dtype == ParamDtype::Complex).then(|| vec![0.0; n]);
        sd.insert(s.name.to_string(), HostArray { shape: s.shape.clone(), re, im });
    }
    sd
}

