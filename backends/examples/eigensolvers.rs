//! The two real symmetric eigensolvers of `qcreep_backends::eigen` side by side on the data
//! Hamiltonians' shape (200 matrices 128×128, 98 of 128 rows of the zero-padded features filled,
//! symmetrised), one thread, three rounds: milliseconds per matrix and the worst residual
//! `max |AV − VΛ|` and orthogonality `max |VᵀV − I|` over the first 20.
//!
//! `cargo run -p qcreep-backends --example eigensolvers` (the dev profile compiles this crate at
//! opt-level 3, like the model's own solver calls).
use qcreep_backends::eigen::{eigh_real_faer, eigh_real_ql};
use qcreep_backends::eigen::batched::eigh_real_batch_cols;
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
        for (name, f32_) in [("batched f64", false), ("batched f32", true)] {
            let flat: Vec<f64> = mats.concat();
            let t = Instant::now();
            let (lam, vc) = if f32_ { eigh_real_batch_cols::<f32>(n, &flat) } else { eigh_real_batch_cols::<f64>(n, &flat) };
            let ms = t.elapsed().as_secs_f64() / b as f64 * 1e3;
            let nn = n * n;
            let (res, orth) = (0..20)
                .map(|g| {
                    let mut v = vec![0.0; nn];
                    for i in 0..n { for j in 0..n { v[i * n + j] = vc[g * nn + j * n + i]; } }
                    check(&mats[g], &lam[g * n..(g + 1) * n], &v)
                })
                .fold((0.0f64, 0.0f64), |a, c| (a.0.max(c.0), a.1.max(c.1)));
            line += &format!("  {name} {ms:.3} ms/matrix (residual {res:.1e}, orthogonality {orth:.1e})");
        }
        println!("{line}");
    }
    // Can float32 factors serve the float32 model? The accuracy goal's measure
    // (`expm.accuracy_goal.eigh`: ≤ 1e-6 relative Frobenius error of W = exp(isH) and
    // max |W†W − I|) for factors from the batched solver run in float32 against float64, on
    // the goal's matrices (data Hamiltonians of 12544 normal features, ‖H‖₁ = 100, s = 0.1);
    // W formed in float64 from either set of factors, so only the factors differ.
    let s_ = 0.1;
    let goal: Vec<f64> = (0..3)
        .flat_map(|_| {
            let v: Vec<f64> = (0..12544).map(|_| r.normal()).collect();
            let m = |i: usize, j: usize| if i * n + j < 12544 { v[i * n + j] } else { 0.0 };
            let h: Vec<f64> = (0..n * n).map(|k| 0.5 * (m(k / n, k % n) + m(k % n, k / n))).collect();
            let norm1 = (0..n).map(|j| (0..n).map(|i| h[i * n + j].abs()).sum::<f64>()).fold(0.0, f64::max);
            h.into_iter().map(move |x| x * 100.0 / norm1)
        })
        .collect();
    let w_of = |lam: &[f64], vc: &[f64]| -> (Vec<f64>, Vec<f64>) {
        // W[i][k] = Σ_j V[i][j] e^{isλ_j} V[k][j]; vc column-major: V[i][j] = vc[j n + i].
        let (mut wr, mut wi) = (vec![0.0; n * n], vec![0.0; n * n]);
        for j in 0..n {
            let (sn, cs) = (s_ * lam[j]).sin_cos();
            let col = &vc[j * n..(j + 1) * n];
            for i in 0..n {
                for k in 0..n {
                    let x = col[i] * col[k];
                    wr[i * n + k] += cs * x;
                    wi[i * n + k] += sn * x;
                }
            }
        }
        (wr, wi)
    };
    let (l64, v64) = eigh_real_batch_cols::<f64>(n, &goal);
    let (l32, v32) = eigh_real_batch_cols::<f32>(n, &goal);
    for g in 0..3 {
        let nn = n * n;
        let (ar, ai) = w_of(&l64[g * n..(g + 1) * n], &v64[g * nn..(g + 1) * nn]);
        let (br, bi) = w_of(&l32[g * n..(g + 1) * n], &v32[g * nn..(g + 1) * nn]);
        let num: f64 = (0..nn).map(|k| (ar[k] - br[k]).powi(2) + (ai[k] - bi[k]).powi(2)).sum();
        let den: f64 = (0..nn).map(|k| ar[k].powi(2) + ai[k].powi(2)).sum();
        // max |W†W − I| of the float32-factor W.
        let mut unit = 0.0f64;
        for i in 0..n {
            for k in 0..n {
                let (mut re, mut im) = (0.0, 0.0);
                for t in 0..n {
                    // conj(W[t][i]) W[t][k]
                    re += br[t * n + i] * br[t * n + k] + bi[t * n + i] * bi[t * n + k];
                    im += br[t * n + i] * bi[t * n + k] - bi[t * n + i] * br[t * n + k];
                }
                let d = if i == k { re - 1.0 } else { re };
                unit = unit.max((d * d + im * im).sqrt());
            }
        }
        println!("goal case {g}: float32 factors: ‖W32 − W64‖_F/‖W64‖_F = {:.2e}, max |W32†W32 − I| = {unit:.2e} (goal ≤ 1e-6 on both)", (num / den).sqrt());
    }
}
