//! The two real symmetric eigensolvers of `qcreep_backends::eigen` side by side on the data
//! Hamiltonians' shape (200 matrices 128×128, 98 of 128 rows of the zero-padded features filled,
//! symmetrised), one thread, three rounds: milliseconds per matrix and the worst residual
//! `max |AV − VΛ|` and orthogonality `max |VᵀV − I|` over the first 20.
//!
//! `cargo run -p qcreep-backends --example eigensolvers` (the dev profile compiles this crate at
//! opt-level 3, like the model's own solver calls).
use qcreep_backends::eigen::{eigh_real_faer, eigh_real_ql};
use qcreep_params::rng::SplitMix64;
use std::time::Instant;

type Solver = fn(usize, &[f64]) -> (Vec<f64>, Vec<f64>);

fn main() {
    let (n, b) = (128, 200);
    let mut r = SplitMix64(1);
    let mats: Vec<Vec<f64>> = (0..b)
        .map(|_| {
            let m: Vec<f64> = (0..n * n).map(|k| if k / n < 98 { 3.0 * (2.0 * r.uniform() - 1.0) + 0.3 } else { 0.0 }).collect();
            (0..n * n).map(|k| 0.5 * (m[k] + m[(k % n) * n + k / n])).collect()
        })
        .collect();
    let check = |m: &[f64], lam: &[f64], v: &[f64]| {
        let (mut res, mut orth) = (0.0f64, 0.0f64);
        for j in 0..n {
            for i in 0..n {
                let av: f64 = (0..n).map(|k| m[i * n + k] * v[k * n + j]).sum();
                res = res.max((av - lam[j] * v[i * n + j]).abs());
                let g: f64 = (0..n).map(|k| v[k * n + i] * v[k * n + j]).sum();
                orth = orth.max((g - if i == j { 1.0 } else { 0.0 }).abs());
            }
        }
        (res, orth)
    };
    for round in 1..=3 {
        let mut line = format!("round {round}:");
        for (name, f) in [("faer", eigh_real_faer as Solver), ("ql", eigh_real_ql as Solver)] {
            let t = Instant::now();
            let out: Vec<_> = mats.iter().map(|m| f(n, m)).collect();
            let ms = t.elapsed().as_secs_f64() / b as f64 * 1e3;
            let (res, orth) = mats.iter().zip(&out).take(20).map(|(m, (l, v))| check(m, l, v)).fold((0.0f64, 0.0f64), |a, c| (a.0.max(c.0), a.1.max(c.1)));
            line += &format!("  {name} {ms:.3} ms/matrix (residual {res:.1e}, orthogonality {orth:.1e})");
        }
        println!("{line}");
    }
}
