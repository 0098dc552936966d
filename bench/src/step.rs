//! `qcreep bench step`: timed training steps (forward + backward + Adam) of one level on one
//! device, with the FLOP count of the step, the achieved rate, the machine's measured peak and
//! the peak resident memory, written as `qcreep.bench/1`.
//!
//! # `qcreep.bench/1` (written atomically by `qcreep bench step --json FILE`)
//! ```text
//! { "schema": "qcreep.bench/1", "revision": String, "machine": String,
//!   "level": u8, "batch": usize, "device": String, "dtype": String,
//!   "embedding": String, "expm": String, "conv": String,   // the primitives timed
//!   "param_dtype": "real" | "complex",              // quantum parameters (default real)
//!   "steps": usize, "warmup": usize,
//!   "step_seconds": [f64],                          // every timed step, in order
//!   "median_s", "p10_s", "p90_s", "min_s": f64,     // of step_seconds
//!   "samples_per_s": f64,                           // batch / median
//!   "flops_per_step": f64,                          // [`step_flops`], formula documented there
//!   "achieved_gflops": f64,                         // flops_per_step / median / 1e9
//!   "peak_gflops": f64,                             // a 1024² f32 GEMM on the same device, same process
//!   "fraction_of_peak": f64,
//!   "calibration_s": f64,                           // min of 15 timings of the calibration kernel
//!   "normalised_step": f64,                         // min_s / calibration_s
//!   "peak_rss_bytes": u64 }                         // VmHWM of the process after the steps
//! ```
use qcreep_backends::PrecisionExt;
use crate::BenchError;
use burn::tensor::{Device, Tensor, TensorData};
use qcreep_data::datasets::Dataset;
use qcreep_train::{ParamDtype, Protocol, TrainConfig, Trainer};
use qcreep_backends::layers::{ConvPath, Embedding, Expm};
use qcreep_params::FLAT_FEATURES;
use qcreep_backends::{DeviceName, Precision};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The schema name.
pub const BENCH_SCHEMA: &str = "qcreep.bench/1";

/// What to time.
#[derive(Debug, Clone)]
pub struct StepConfig {
    /// Replacement level.
    pub level: u8,
    /// Batch size.
    pub batch: usize,
    /// Device.
    pub device: DeviceName,
    /// Model dtype.
    pub precision: Precision,
    /// Timed steps.
    pub steps: usize,
    /// Untimed steps first.
    pub warmup: usize,
    /// Data embedding.
    pub embedding: Embedding,
    /// SU(N) exponential.
    pub expm: Expm,
    /// Convolution path.
    pub conv: ConvPath,
    /// Real or complex quantum parameters (complex: the authors' PyTorch mode).
    pub param_dtype: ParamDtype,
}

/// A `qcreep.bench/1` report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    /// `qcreep.bench/1`.
    pub schema: String,
    /// Git revision.
    pub revision: String,
    /// CPU model, core count and vector extension ([`machine`]).
    pub machine: String,
    /// Replacement level.
    pub level: u8,
    /// Batch size.
    pub batch: usize,
    /// Device.
    pub device: String,
    /// Dtype.
    pub dtype: String,
    /// Data embedding.
    pub embedding: String,
    /// SU(N) exponential.
    pub expm: String,
    /// Convolution path.
    pub conv: String,
    /// `real` or `complex` quantum parameters (absent in reports older than the field: `real`).
    #[serde(default = "real")]
    pub param_dtype: String,
    /// Timed steps.
    pub steps: usize,
    /// Warm-up steps.
    pub warmup: usize,
    /// Every timed step.
    pub step_seconds: Vec<f64>,
    /// Median step.
    pub median_s: f64,
    /// 10th percentile.
    pub p10_s: f64,
    /// 90th percentile.
    pub p90_s: f64,
    /// Fastest step (what `bench compare` gates on).
    pub min_s: f64,
    /// Samples a second at the median.
    pub samples_per_s: f64,
    /// FLOP of one step ([`step_flops`]).
    pub flops_per_step: f64,
    /// Achieved GFLOP/s at the median.
    pub achieved_gflops: f64,
    /// Measured peak GFLOP/s (f32 GEMM on the device).
    pub peak_gflops: f64,
    /// `achieved / peak`.
    pub fraction_of_peak: f64,
    /// Seconds of the calibration kernel (best of 15), timed in the same process.
    pub calibration_s: f64,
    /// `min_s / calibration_s`: what `bench compare` gates on.
    pub normalised_step: f64,
    /// Peak resident memory of the process.
    pub peak_rss_bytes: u64,
}

fn real() -> String {
    "real".into()
}

/// The report's name of a parameter dtype.
pub fn param_dtype_name(d: ParamDtype) -> &'static str {
    match d {
        ParamDtype::Real => "real",
        ParamDtype::Complex => "complex",
    }
}

/// Quantile `q ∈ [0, 1]` of a sample (linear interpolation).
pub fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() {
        return f64::NAN;
    }
    let x = q * (s.len() - 1) as f64;
    let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
    s[lo] + (s[hi] - s[lo]) * (x - lo as f64)
}

/// FLOP of one training step (forward + backward + Adam) at `level` with `batch` images, real
/// multiply-adds counted as 2 FLOP:
/// - conv / quanv layers as convolutions: forward `2·B·Ho·Wo·C_out·9·C_in` each
///   (30²·32·9·1 and 28²·16·9·32); backward twice the forward for the second layer (input and
///   weight gradients) and once for the first (weight gradient only): `3·F₂ + 2·F₁`;
/// - Linear head (levels 0, 1): `2·B·12544·10` forward, ×3 with the backward;
/// - DataReUploadingLinear (level 2, the `eigh` and `eigh-tensor` embeddings with the deferred
///   adjoint that training uses, `HybridNet::loss_and_grads`: the same products, on the host or
///   as device tensors): per sample one 128×128 symmetric eigendecomposition (`9N³`,
///   the usual estimate for tridiagonalisation + divide and conquer + back-transformation); per
///   re-upload 2 products of `V` or `Vᵀ` with the real and imaginary parts (`2·2·2N²`) forward
///   and 2 backward, and the `U_i ψ` product (4 real matrix–vector products, `4·2N²`) ×3 with the
///   backward (on the host, `Ū_i` as products over the batch: the same count); the adjoint
///   `V (s·S ∘ (P·Qᵀ)) Vᵀ` (`2·N·2L·N + 2·2N³`). Per sample
///   `13N³ + 44·L·N²`. Per step `L = 10` Hermitian eigendecompositions (`4·9N³`) and, for each,
///   4 complex matrix products (`4·8N³`) forward and 4 backward. The `taylor` embedding instead
///   costs the series of [`crate::embedding_flop`] per sample, ×3.
/// - Adam: ~10 FLOP per parameter.
/// - `conv = "collapsed"` at levels 0 and 1 (the training step's affine map on the host,
///   `qcreep_backends::hostaffine`): instead of the convolutions and the head above, the two
///   feature kernels composed into one 5×5 kernel (`2·32·16·81`, ×3 with its backward), the head's
///   10 rows pushed back through it (`2·10·16·25·784`) and met by the batch (`2·B·1024·10`);
///   backward `2·B·1024·10` for the rows' gradient and twice the push-back (the head's and the
///   composed kernel's gradients). 28.4 MFLOP at batch 200 with Adam, against 0.24 GFLOP for the
///   device's layered push-back (`HybridNet::forward_collapsed`) it replaces in training. At
///   level 1 the derived kernels of the 544 quanv groups (`32·1 + 16·32`) on the host
///   (`qcreep_backends::hostquanv`) add per group a 4×4 complex Hermitian eigendecomposition
///   (`4·9·4³`, the real estimate with complex arithmetic at 4 real FLOP a multiply–add), the
///   state (`8·4²`) and kernel, and the adjoint (`V†φ̄`, `V·N`, `(V·N)·V†`: `8·(4² + 2·4³)`,
///   plus the Hadamard product): ~3.8k FLOP a group, 2.1 MFLOP a step.
/// - The multiply–adds of every host path are float64 whatever the model's dtype.
/// - `conv = "collapsed"` at level 2 (`HybridNet::features_composed`): the two feature layers as
///   one 5×5 convolution of the image, `2·B·28²·16·25·C` forward and once more for its weight
///   gradient (the images are not tracked, and the intermediate map does not exist), plus the
///   kernel composition (`2·C·32·16·81`, negligible).
pub fn step_flops(level: u8, batch: usize, embedding: Embedding, conv: ConvPath) -> f64 {
    let b = batch as f64;
    let f1 = 2.0 * b * 900.0 * 32.0 * 9.0;
    let f2 = 2.0 * b * 784.0 * 16.0 * 9.0 * 32.0;
    let convs = 3.0 * f2 + 2.0 * f1;
    let n = 128f64;
    if level < 2 && conv == ConvPath::Collapsed {
        let push_back = 2.0 * 10.0 * 16.0 * 25.0 * 784.0;
        let compose = 2.0 * 32.0 * 16.0 * 81.0;
        let params = 125_450.0 + 32.0 * 9.0 + 16.0 * 288.0;
        let quanv = if level == 1 {
            let d = 4.0f64;
            let per_group = 4.0 * 9.0 * d.powi(3) + 8.0 * d * d + 2.0 * 9.0 * 4.0 * 2.0 + 8.0 * (d * d + 2.0 * d.powi(3)) + 6.0 * d * d;
            544.0 * per_group
        } else {
            0.0
        };
        return 3.0 * compose + 3.0 * push_back + 2.0 * 2.0 * b * 1024.0 * 10.0 + 10.0 * params + quanv;
    }
    let (head, params) = if level < 2 {
        (3.0 * 2.0 * b * FLAT_FEATURES as f64 * 10.0, 125_450.0 + 32.0 * 9.0 + 16.0 * 288.0)
    } else {
        let per_sample = match embedding {
            Embedding::Taylor => 3.0 * crate::embedding_flop(128, crate::plan_f64(10.0)),
            _ => 13.0 * n.powi(3) + (2.0 * 2.0 * 2.0 * 2.0 + 2.0 * 2.0) * 10.0 * n * n,
        } + 3.0 * 10.0 * 4.0 * 2.0 * n * n;
        let su = 10.0 * (4.0 * 9.0 * n.powi(3) + 8.0 * 8.0 * n.powi(3));
        (b * per_sample + su, 163_830.0 + 10.0 + 32.0 * 15.0 + 512.0 * 15.0)
    };
    let convs = if level == 2 && conv == ConvPath::Collapsed { 2.0 * (2.0 * b * 784.0 * 16.0 * 25.0) + 2.0 * 32.0 * 16.0 * 81.0 } else { convs };
    convs + head + 10.0 * params
}

/// Synthetic training data like `torch_fast.py`'s: uniform images in [−1, 1], labels 0..10.
pub fn synthetic(n: usize, seed: u64) -> Dataset {
    let mut r = qcreep_params::rng::SplitMix64(seed);
    let images = (0..n * 1024).map(|_| (2.0 * r.uniform() - 1.0) as f32).collect();
    let labels = (0..n).map(|_| r.below(10) as u8).collect();
    Dataset { n, c: 1, images, labels, sources: vec![] }
}

/// Median seconds of an `n × n` f32 GEMM on `device` (read back inside the timed region).
pub fn time_gemm(device: &Device, n: usize, reps: usize) -> f64 {
    let mut r = qcreep_params::rng::SplitMix64(7);
    let v: Vec<f64> = (0..n * n).map(|_| r.uniform()).collect();
    let a = Tensor::<2>::from_data(TensorData::new(v.clone(), [n, n]), (device, Precision::F32.dtype()));
    let b = Tensor::<2>::from_data(TensorData::new(v, [n, n]), (device, Precision::F32.dtype()));
    let mut t = Vec::new();
    for _ in 0..reps + 1 {
        let s = Instant::now();
        let c = a.clone().matmul(b.clone());
        // Read a value, not only `into_data()`: with its result dropped unread, a 1024² GEMM on
        // wgpu (lavapipe) timed 0.03 ms, 61,500 GFLOP/s on 2 cores, where reading the value
        // takes ~200 ms (~10 GFLOP/s; 2026-12-25, `cargo run -p qcreep-bench --example gemm_sync -- wgpu`). The
        // `% peak` of `bench step` on wgpu was that impossible peak's until then.
        std::hint::black_box(c.slice([0..1, 0..1]).into_data().iter::<f64>().next());
        t.push(s.elapsed().as_secs_f64());
    }
    quantile(&t[1..], 0.5)
}

/// The calibration kernel `bench compare` normalises by: a 256² f32 GEMM repeated 8 times (about
/// 0.27 GFLOP), timed in the same process as the steps, so that a machine that is slower today (a
/// lower clock, a busy neighbour for the whole run) slows both alike. The minimum of 15 timings:
/// interruptions only ever add time, so the minimum is the stable estimate of the machine's speed
/// (a median of 7 moved by a third between identical runs).
pub fn calibration(device: &Device) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..15 {
        let s = Instant::now();
        for _ in 0..8 {
            let _ = time_gemm_once(device, 256);
        }
        best = best.min(s.elapsed().as_secs_f64());
    }
    best
}

fn time_gemm_once(device: &Device, n: usize) -> f64 {
    let a = Tensor::<2>::ones([n, n], (device, Precision::F32.dtype()));
    let c = a.clone().matmul(a);
    c.slice([0..1, 0..1]).into_data().iter::<f64>().next().unwrap_or(0.0)
}

/// Peak resident memory of this process (`VmHWM`), 0 where `/proc` is not there.
pub fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok()))
        .map(|kb| kb * 1024)
        .unwrap_or(0)
}

/// The CPU model, core count and widest vector instructions ("AMD EPYC, 2 cores, AVX2"). The
/// vector width belongs in it: the host kernels' speed and the GEMM peak follow it, and a
/// VM may name its CPU only "AMD EPYC" or "Intel Xeon" (the reference machine of
/// `reports/baselines/` was an AVX-512 Xeon; bench/README.md has an AVX2 EPYC's numbers).
pub fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string()))
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    match vector_isa() {
        Some(isa) => format!("{cpu}, {cores} cores, {isa}"),
        None => format!("{cpu}, {cores} cores"),
    }
}

/// The widest x86 vector extension this CPU runs (`AVX-512`, `AVX2`), `None` elsewhere.
pub fn vector_isa() -> Option<&'static str> {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return Some("AVX-512");
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            return Some("AVX2");
        }
    }
    None
}

/// Time `cfg.warmup + cfg.steps` training steps; `progress(done, total)` after each.
pub fn run(cfg: &StepConfig, progress: &mut dyn FnMut(usize, usize)) -> Result<BenchReport, BenchError> {
    if cfg.batch == 0 || cfg.steps == 0 {
        return Err(BenchError::Config { what: format!("--batch and --steps must be at least 1 (found {} and {})", cfg.batch, cfg.steps) });
    }
    let device = cfg.device.probe()?;
    let mut tc = TrainConfig::new("synthetic", cfg.level, Protocol::Torch);
    tc.batch = cfg.batch;
    tc.device = cfg.device.as_str().into();
    tc.dtype = cfg.precision.name().into();
    (tc.embedding, tc.expm, tc.conv) = (cfg.embedding, cfg.expm, cfg.conv);
    tc.param_dtype = cfg.param_dtype;
    let mut trainer = Trainer::new(tc, 1, device.clone())?;
    let data = synthetic(cfg.batch, 0);
    let idx: Vec<usize> = (0..cfg.batch).collect();
    let labels: Vec<usize> = data.labels.iter().map(|&l| l as usize).collect();
    let total = cfg.warmup + cfg.steps;
    let mut times = Vec::with_capacity(cfg.steps);
    for i in 0..total {
        let start = Instant::now();
        // `step` reads the loss and gradients back to the host: the device is synchronised.
        trainer.step(&data, &idx, &labels, (0, i))?;
        if i >= cfg.warmup {
            times.push(start.elapsed().as_secs_f64());
        }
        progress(i + 1, total);
    }
    let median = quantile(&times, 0.5);
    let fastest = quantile(&times, 0.0);
    let flops = step_flops(cfg.level, cfg.batch, cfg.embedding, cfg.conv);
    let gemm_n = 1024;
    let peak = 2.0 * (gemm_n as f64).powi(3) / time_gemm(&device, gemm_n, 5) / 1e9;
    let cal = calibration(&device);
    let achieved = flops / median / 1e9;
    Ok(BenchReport {
        schema: BENCH_SCHEMA.into(),
        revision: qcreep_reports::revision(),
        machine: machine(),
        level: cfg.level,
        batch: cfg.batch,
        device: cfg.device.as_str().into(),
        dtype: cfg.precision.name().into(),
        embedding: cfg.embedding.name().into(),
        expm: cfg.expm.name().into(),
        conv: cfg.conv.name().into(),
        param_dtype: param_dtype_name(cfg.param_dtype).into(),
        steps: cfg.steps,
        warmup: cfg.warmup,
        median_s: median,
        p10_s: quantile(&times, 0.1),
        p90_s: quantile(&times, 0.9),
        min_s: fastest,
        step_seconds: times,
        samples_per_s: cfg.batch as f64 / median,
        flops_per_step: flops,
        achieved_gflops: achieved,
        peak_gflops: peak,
        fraction_of_peak: achieved / peak,
        calibration_s: cal,
        normalised_step: fastest / cal,
        peak_rss_bytes: peak_rss_bytes(),
    })
}
