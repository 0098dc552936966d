//! Adam on the host in float64, as `torch.optim.Adam` and `optax.adam` update (docs/spec.md §6); real and
//! imaginary parts of a complex parameter are two independent reals.
use crate::config::TrainConfig;
use qcreep_backends::Precision;
use qcreep_params::state::{HostArray, StateDict};

/// Adam on host float64 state (torch.optim.Adam / optax.adam update rule).
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    /// Steps taken.
    pub t: u64,
    /// First moments, by parameter name (same layout as the parameters).
    pub m: StateDict,
    /// Second moments.
    pub v: StateDict,
}

impl Adam {
    /// Zero moments for these parameters.
    pub fn new(params: &StateDict) -> Self {
        let zero = |a: &HostArray| HostArray { shape: a.shape.clone(), re: vec![0.0; a.len()], im: a.im.as_ref().map(|_| vec![0.0; a.len()]) };
        let m: StateDict = params.iter().map(|(k, a)| (k.clone(), zero(a))).collect();
        Self { t: 0, v: m.clone(), m }
    }

    /// One update: `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`,
    /// `p ← p − lr·(m/(1−β₁ᵗ)) / (√(v/(1−β₂ᵗ)) + ε)`, then `p` rounded to the model dtype;
    /// `lr` is the configuration's, or for the readout scale its own where one is set
    /// ([`TrainConfig::readout_scale_lr`]).
    pub fn step(&mut self, params: &mut StateDict, grads: &StateDict, cfg: &TrainConfig, prec: Precision) {
        self.t += 1;
        let (b1, b2) = (cfg.beta1, cfg.beta2);
        let bc1 = 1.0 - b1.powi(self.t as i32);
        let bc2 = 1.0 - b2.powi(self.t as i32);
        for (k, p) in params.iter_mut() {
            let g = &grads[k];
            let (m, v) = (self.m.get_mut(k).expect("moments for every parameter"), self.v.get_mut(k).expect("moments"));
            // Zipped slices (no bounds checks) and the rounding chosen outside the loop, so the
            // loop vectorises; each element's arithmetic is the same expression as before, so the
            // updates are bit-identical. It was a third of a level-0 step (perf, 2026-12-22).
            fn upd(p: &mut [f64], g: &[f64], m: &mut [f64], v: &mut [f64], c: [f64; 6], round: impl Fn(f64) -> f64) {
                let [b1, b2, bc1, bc2, lr, eps] = c;
                for (((p, g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
                    *m = b1 * *m + (1.0 - b1) * g;
                    *v = b2 * *v + (1.0 - b2) * g * g;
                    *p = round(*p - lr * (*m / bc1) / ((*v / bc2).sqrt() + eps));
                }
            }
            let lr = match cfg.readout_scale_lr {
                Some(lr) if k == qcreep_params::state::READOUT_SCALE => lr,
                _ => cfg.lr,
            };
            let c = [b1, b2, bc1, bc2, lr, cfg.eps];
            let upd = |p: &mut [f64], g: &[f64], m: &mut [f64], v: &mut [f64]| match prec {
                Precision::F32 => upd(p, g, m, v, c, |x| x as f32 as f64),
                Precision::F64 => upd(p, g, m, v, c, |x| x),
            };
            upd(&mut p.re, &g.re, &mut m.re, &mut v.re);
            if let (Some(pi), Some(gi), Some(mi), Some(vi)) = (p.im.as_mut(), g.im.as_ref(), m.im.as_mut(), v.im.as_mut()) {
                upd(pi, gi, mi, vi);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Adam's first step moves every parameter by its learning rate (`m̂ = g`, `v̂ = g²`, so the
    /// step is `lr·g/(|g| + ε)`): the readout scale by its own rate where one is set, every other
    /// parameter by the configuration's.
    #[test]
    fn the_readout_scale_takes_its_own_learning_rate() {
        let key = qcreep_params::state::READOUT_SCALE;
        let one = |v: f64| HostArray::real(vec![1], vec![v]);
        let params: StateDict = [(key.to_string(), one(1.0)), ("layers.3.bias_re".to_string(), one(0.0))].into_iter().collect();
        let grads: StateDict = [(key.to_string(), one(-2.0)), ("layers.3.bias_re".to_string(), one(3.0))].into_iter().collect();
        let mut failures = Vec::new();
        for (own, want_s) in [(None, 1.0 + 1e-3), (Some(0.25), 1.25)] {
            let mut cfg = TrainConfig::new("fashion-mnist", 2, crate::config::Protocol::Torch);
            cfg.lr = 1e-3;
            cfg.readout_scale = true;
            cfg.readout_scale_lr = own;
            let mut p = params.clone();
            Adam::new(&p).step(&mut p, &grads, &cfg, Precision::F64);
            let (s, b) = (p[key].re[0], p["layers.3.bias_re"].re[0]);
            // ε = 1e-8 against |g| = 2 and 3 leaves the steps short by ~lr·ε/|g|.
            if (s - want_s).abs() > 1e-8 || (b + 1e-3).abs() > 1e-8 {
                failures.push(format!("own rate {own:?}: scale {s} (expected {want_s}), bias {b} (expected -1e-3)"));
            }
        }
        assert!(failures.is_empty(), "{failures:#?}");
    }
}
