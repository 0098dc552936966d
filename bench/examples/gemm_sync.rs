//! Why `bench step`'s GEMM peak reads a value back (`qcreep_bench::step::time_gemm`): a 1024²
//! f32 GEMM on a device timed two ways, the result's `into_data()` dropped unread, and one value
//! of it read. On wgpu (lavapipe, 2-core EPYC, 2026-12-25) the first gave 0.03 ms (61,500
//! GFLOP/s, impossible on 2 cores), the second ~200 ms (~10 GFLOP/s).
//!
//! `cargo run -p qcreep-bench --example gemm_sync -- wgpu` (or `flex`, `ndarray`).
use burn::tensor::{Tensor, TensorData};
use qcreep_backends::{DeviceName, Precision, PrecisionExt};
use std::time::Instant;

fn main() {
    let name = std::env::args().nth(1).unwrap_or_else(|| "flex".into());
    let device = match DeviceName::parse(&name).and_then(|d| d.probe()) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("gemm_sync: {e}");
            std::process::exit(2);
        }
    };
    let n = 1024;
    let mut r = qcreep_params::rng::SplitMix64(7);
    let v: Vec<f64> = (0..n * n).map(|_| r.uniform()).collect();
    let a = Tensor::<2>::from_data(TensorData::new(v.clone(), [n, n]), (&device, Precision::F32.dtype()));
    let b = Tensor::<2>::from_data(TensorData::new(v, [n, n]), (&device, Precision::F32.dtype()));
    let flop = 2.0 * (n as f64).powi(3);
    // The first GEMM compiles and tunes its kernel: not timed.
    std::hint::black_box(a.clone().matmul(b.clone()).slice([0..1, 0..1]).into_data().iter::<f64>().next());
    for read in [false, true] {
        let mut t = Vec::new();
        for _ in 0..5 {
            let s = Instant::now();
            let c = a.clone().matmul(b.clone()).slice([0..1, 0..1]).into_data();
            if read {
                std::hint::black_box(c.iter::<f64>().next());
            } else {
                drop(c);
            }
            t.push(s.elapsed().as_secs_f64());
        }
        t.sort_by(f64::total_cmp);
        let how = if read { "a value read" } else { "into_data() unread" };
        println!("{name}, {how}: median {:.4} ms, {:.1} GFLOP/s", t[2] * 1e3, flop / t[2] / 1e9);
    }
    println!("{name}, time_gemm: {:.1} GFLOP/s", flop / qcreep_bench::step::time_gemm(&device, n, 5) / 1e9);
}
