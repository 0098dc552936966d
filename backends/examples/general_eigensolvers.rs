//! The two general eigensolvers of `qcreep_backends::eigen::GeneralEig` side by side on the
//! complex-parameter mode's drifted SU(128) generators: `A = iG`, `G = Σ_j θ_j P_j` over the
//! 16383 Pauli strings (the Pauli transform on flex, float64), `Re θ ~ N(0, 1)` as the torch
//! initialisation draws them and `Im θ ~ δ·N(0, 1)`. Training reaches `‖G − Gᴴ‖/‖G + Gᴴ‖ ≈ 1e-3`
//! within five steps of `qcreep bench step --param-dtype complex` and ~6e-3 after 300 (dumps of
//! its generators, 2026-12-17), hence δ = 1e-3 and 6e-3. Ten generators each, one thread, three
//! rounds: milliseconds per matrix, how many the Newton refinement accepted, and the worst
//! `‖AV − VΛ‖_F/‖A‖_F` of each. Then the same for SU(4) … SU(64) at δ = 1e-3 (where the
//! refinement stops paying: `eigen::NEWTON_MIN_SIZE`), best of three rounds.
//!
//! `cargo run -p qcreep-backends --example general_eigensolvers` (the dev profile compiles this
//! crate at opt-level 3, like the model's own solver calls).
use burn::tensor::{Tensor, TensorData};
use qcreep_backends::PrecisionExt;
use qcreep_backends::complex::CTensor;
use qcreep_backends::eigen::eig_general;
use qcreep_backends::eigen::nearly_normal::eig_nearly_normal;
use qcreep_backends::pauli::{ButterflyWht, PauliTransform};
use qcreep_backends::{DeviceName, Precision};
use qcreep_params::rng::SplitMix64;
use std::time::Instant;

type Solver = fn(usize, &[f64], &[f64]) -> Option<([Vec<f64>; 6], f64)>;

fn main() {
    let (qubits, b) = (7usize, 10usize);
    let n = 1usize << qubits;
    let device = DeviceName::Flex.device().expect("flex is always compiled in");
    let mut r = SplitMix64(7);
    let host = |t: Tensor<3>| -> Vec<f64> { t.into_data().iter::<f64>().collect() };
    let residual = |re: &[f64], im: &[f64], [lr, li, vr, vi, ..]: &[Vec<f64>; 6]| -> f64 {
        let (mut res, mut norm) = (0.0, 0.0);
        for i in 0..n {
            for j in 0..n {
                let (mut x, mut y) = (0.0, 0.0);
                for k in 0..n {
                    let (a, c, s, t) = (re[i * n + k], im[i * n + k], vr[k * n + j], vi[k * n + j]);
                    x += a * s - c * t;
                    y += a * t + c * s;
                }
                let (s, t) = (vr[i * n + j], vi[i * n + j]);
                res += (x - (s * lr[j] - t * li[j])).powi(2) + (y - (s * li[j] + t * lr[j])).powi(2);
                norm += re[i * n + j].powi(2) + im[i * n + j].powi(2);
            }
        }
        (res / norm).sqrt()
    };
    let mut generators = |qubits: usize, b: usize, delta: f64| -> (Vec<f64>, Vec<f64>) {
        let p = (1usize << (2 * qubits)) - 1;
        let mut theta = |scale: f64| Tensor::<2>::from_data(TensorData::new((0..b * p).map(|_| scale * r.normal()).collect::<Vec<f64>>(), [b, p]), (&device, Precision::F64.dtype()));
        let (tr, ti) = (theta(1.0), theta(delta));
        let a = ButterflyWht.generator(CTensor::new(tr, ti), qubits).mul_i();
        (host(a.re), host(a.im))
    };
    for delta in [1e-3, 6e-3] {
        let (re, im) = generators(qubits, b, delta);
        for round in 1..=3 {
            let mut line = format!("δ = {delta:e}, round {round}:");
            for (name, f) in [("faer", eig_general as Solver), ("newton", eig_nearly_normal as Solver)] {
                let t = Instant::now();
                let out: Vec<_> = (0..b).map(|g| f(n, &re[g * n * n..(g + 1) * n * n], &im[g * n * n..(g + 1) * n * n])).collect();
                let ms = t.elapsed().as_secs_f64() / b as f64 * 1e3;
                let accepted = out.iter().filter(|o| o.is_some()).count();
                let worst = out.iter().enumerate().filter_map(|(g, o)| o.as_ref().map(|(f, _)| residual(&re[g * n * n..(g + 1) * n * n], &im[g * n * n..(g + 1) * n * n], f))).fold(0.0f64, f64::max);
                line += &format!("  {name} {ms:.2} ms/matrix ({accepted}/{b} solved, residual {worst:.1e})");
            }
            println!("{line}");
        }
    }
    for q in 2..7 {
        let (n, b) = (1usize << q, 2048 >> q);
        let (re, im) = generators(q, b, 1e-3);
        let mut best = [f64::INFINITY; 2];
        let mut accepted = 0;
        for _ in 0..3 {
            for (k, f) in [eig_general as Solver, eig_nearly_normal as Solver].into_iter().enumerate() {
                let t = Instant::now();
                let ok = (0..b).filter(|&g| f(n, &re[g * n * n..(g + 1) * n * n], &im[g * n * n..(g + 1) * n * n]).is_some()).count();
                best[k] = best[k].min(t.elapsed().as_secs_f64() / b as f64 * 1e6);
                if k == 1 {
                    accepted = ok;
                }
            }
        }
        println!("SU({n}), δ = 1e-3, {b} generators: faer {:.1} µs, newton {:.1} µs ({accepted}/{b} accepted)", best[0], best[1]);
    }
}
