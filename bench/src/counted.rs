//! The counted suite: fixed small workloads over every hot path, counted in executed
//! instructions under valgrind's callgrind instead of timed, so that a 1–2% change is visible on a
//! shared, noisy machine. Wall time stays the gate for the gross cases ([`crate::compare`]); counts
//! miss memory stalls and threading, so they complement it.
//!
//! # How a workload is counted
//! `qcreep bench count` starts, per workload, `valgrind --tool=callgrind --collect-atstart=no
//! --toggle-collect=qcreep_bench::counted::measured qcreep bench count --run-one NAME`. The child
//! ([`run_one`]) makes Burn's and the host code's rayon pool one thread, prepares the inputs (not
//! counted), then runs the workload once inside [`measured`], the only function whose
//! instructions callgrind collects. The inputs are
//! fixed (seeded streams), the pool is one thread and the device is `flex` f32, so the count
//! repeats run to run. Whole-process workloads (`train.level*`: `qcreep train` on a tiny IDX
//! dataset, what older revisions can run too) are counted from start to exit instead.
//!
//! Under valgrind the CPU has no AVX-512, so `pulp` and `gemm` take their AVX2 paths: the counts
//! describe the same code on every machine valgrind runs on, not the fastest path of this one.
//! What else a child could learn of the host (the cache hierarchy gemm sizes its blocking from,
//! the number of CPUs) is fixed by [`crate::present`]: every child runs in a mount namespace with
//! two CPUs and a fixed hierarchy, and the report carries what a probe under valgrind saw there.
//!
//! # `qcreep.counts/1` (written atomically by `qcreep bench count --json FILE`)
//! ```text
//! { "schema": "qcreep.counts/1", "revision": String, "valgrind": String,
//!   "extra_pass": bool,                          // the test-only slowdown switch was on
//!   "presented": {                               // what the children saw (absent before
//!       "mode": "fixed" | "host",                //   2026-12-21): crate::present::Presented
//!       "cpu": String, "features": [String], "cpus": u64,
//!       "gemm_019": [ { "level": u8, "bytes": u64, "ways": u64, "line": u64 } ],
//!       "gemm_018": [ ... ] },                   // its signature keys the gate's comparisons
//!   "workloads": [ { "name": String, "what": String,
//!                    "instructions": u64,        // callgrind's Ir of the counted region
//!                    "valgrind_seconds": f64 } ] } // wall time of the counted run, for sizing
//! ```
use crate::BenchError;
use crate::present::{FIXED_CACHES, FIXED_CPUS, Presentation, Presented};
use burn::tensor::{Device, Tensor, TensorData};
use qcreep_backends::PrecisionExt;
use qcreep_params::FLAT_FEATURES;
use qcreep_backends::complex::CTensor;
use qcreep_backends::eigen::{EighExp, eigh_real_ql};
use qcreep_backends::layers::{Convention, DataReUploadingLinear, Primitives};
use qcreep_backends::model::{HybridNet, ModelOptions};
use qcreep_backends::pauli::{ButterflyWht, PauliTransform};
use qcreep_backends::primitives::MatrixExp;
use qcreep_backends::{DeviceName, Precision};
use qcreep_params::init::{Init, ParamDtype, init_params};
use qcreep_params::rng::SplitMix64;
use qcreep_train::{Protocol, TrainConfig, Trainer};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// The schema name.
pub const COUNTS_SCHEMA: &str = "qcreep.counts/1";

/// The environment of every counted or timed child process: one worker thread for every rayon
/// pool (the global one included).
pub const ONE_THREAD: (&str, &str) = ("RAYON_NUM_THREADS", "1");

/// The function whose instructions callgrind collects (`--toggle-collect`).
pub const TOGGLE: &str = "qcreep_bench::counted::measured";

/// A workload of the suite.
pub struct Workload {
    /// Its name (`expm.su4`, …), the key of its history.
    pub name: &'static str,
    /// What it runs, for reports.
    pub what: &'static str,
    /// How it is counted.
    pub kind: Kind,
}

/// How a workload is counted.
#[derive(Debug, Clone, Copy)]
pub enum Kind {
    /// In process: prepared, warmed, then the call inside [`measured`] (`--toggle-collect`).
    InProcess(fn(extra_pass: bool) -> Result<Box<dyn FnMut() -> f64>, BenchError>),
    /// A whole `qcreep train` process at this level on [`tiny_dataset`], start to exit.
    Train(u8),
}

/// The suite. Sized so that all of it runs in under three minutes here (`qcreep bench count`
/// prints the time of each).
pub const WORKLOADS: &[Workload] = &[
    Workload { name: "expm.su4", what: "SU(4) exp(iG), 64 generators (eigh), forward + backward", kind: Kind::InProcess(su4) },
    Workload { name: "expm.su128", what: "SU(128) exp(iG), 2 generators (eigh), forward + backward", kind: Kind::InProcess(su128) },
    Workload { name: "expm.su128.drifted", what: "SU(128) exp(iG), 1 generator with imaginary parameters (the general eigendecomposition, Newton refinement), forward + backward", kind: Kind::InProcess(su128_drifted) },
    Workload { name: "eigh.ql", what: "QL eigendecomposition of 8 data-shaped 128×128 symmetric matrices (host, f64)", kind: Kind::InProcess(eigh_batch) },
    Workload { name: "eigh.batched", what: "the same 8 matrices as one group of the batched (SIMD-lane) eigensolver (host, f64)", kind: Kind::InProcess(eigh_group) },
    Workload { name: "eigh.batched.16", what: "16 matrices shaped like the model's data Hamiltonians, separated spectra, as one group of the batched eigensolver: two halves, recurrences interleaved, inverse iteration (host, f64)", kind: Kind::InProcess(eigh_group16) },
    Workload { name: "hostdru", what: "the level-2 re-upload loop on the host and its adjoint, batch 2", kind: Kind::InProcess(hostdru) },
    Workload { name: "collapsed.level0", what: "the collapsed level-0 map (one affine map), forward, batch 8", kind: Kind::InProcess(collapsed0) },
    Workload { name: "collapsed.level1", what: "the collapsed level-1 map (one affine map), forward, batch 8", kind: Kind::InProcess(collapsed1) },
    Workload { name: "step.level0", what: "one training step (forward, backward, Adam), level 0, batch 2", kind: Kind::InProcess(step0) },
    Workload { name: "step.level1", what: "one training step (forward, backward, Adam), level 1, batch 2", kind: Kind::InProcess(step1) },
    Workload { name: "step.level2", what: "one training step (forward, backward, Adam), level 2, batch 2", kind: Kind::InProcess(step2) },
    Workload { name: "train.level0", what: "qcreep train, level 0, one step of 2 images and a 1-image test (whole process)", kind: Kind::Train(0) },
    Workload { name: "train.level2", what: "qcreep train, level 2, one step of 2 images and a 1-image test (whole process)", kind: Kind::Train(2) },
];

/// The workload of this name.
pub fn workload(name: &str) -> Result<&'static Workload, BenchError> {
    WORKLOADS.iter().find(|w| w.name == name).ok_or_else(|| BenchError::Config { what: format!("unknown counted workload {name:?} (known: {})", names().join(", ")) })
}

/// Every workload's name, in suite order.
pub fn names() -> Vec<&'static str> {
    WORKLOADS.iter().map(|w| w.name).collect()
}

/// The counted region: callgrind collects exactly the instructions executed inside this call.
#[inline(never)]
pub fn measured(f: &mut dyn FnMut() -> f64) -> f64 {
    std::hint::black_box(f())
}

/// Run one in-process workload here: on a one-thread rayon pool (the host eigendecompositions
/// and Burn's flex kernels run on it, so all of the work is on the thread callgrind follows),
/// prepared, then once inside [`measured`]. There is no warm-up call: under valgrind it would
/// double the suite's time, and what a first call initialises (allocations, dispatch caches) is
/// as deterministic as the rest and part of what a step costs. Returns the workload's result (a checksum
/// that keeps the work from being optimised away) and the seconds of the measured call.
pub fn run_one(name: &str, extra_pass: bool) -> Result<(f64, f64), BenchError> {
    let Kind::InProcess(prepare) = workload(name)?.kind else {
        return Err(BenchError::Config { what: format!("{name} is a whole-process workload: it is counted from outside, not run with --run-one") });
    };
    // The global pool, one thread: a second `build_global` (a second workload in one process)
    // fails harmlessly and keeps the first.
    let _ = rayon::ThreadPoolBuilder::new().num_threads(1).build_global();
    let mut out = Ok((0.0, 0.0));
    rayon::scope(|_| {
        out = (|| {
            let mut f = prepare(extra_pass)?;
            let t = Instant::now();
            let v = measured(&mut *f);
            Ok((v, t.elapsed().as_secs_f64()))
        })();
    });
    out
}

/// The best of `reps` native timings of an in-process workload (after one warm-up), for the
/// history's wall-time column. Runs on the one-thread pool too, so that it times what is counted.
pub fn time_one(name: &str, reps: usize) -> Result<f64, BenchError> {
    let mut best = f64::INFINITY;
    for _ in 0..reps.max(1) {
        best = best.min(run_one(name, false)?.1);
    }
    Ok(best)
}

fn flex() -> Result<Device, BenchError> {
    Ok(DeviceName::Flex.probe()?)
}

fn values(n: usize, seed: u64, scale: f64) -> Vec<f64> {
    let mut r = SplitMix64(seed);
    (0..n).map(|_| Precision::F32.round(scale * (2.0 * r.uniform() - 1.0))).collect()
}

fn tensor<const D: usize>(v: Vec<f64>, shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(v, shape), (device, Precision::F32.dtype()))
}

fn first(t: Tensor<1>) -> f64 {
    t.into_data().iter::<f64>().next().unwrap_or(0.0)
}

/// `exp(iΣθP)` for `count` SU(2^n) generators with the default (eigh) primitive, and the
/// backward of `Σ Re U + Σ Im U` to `Re θ`; `Im θ` fixed values of size `drift` (0: Hermitian
/// generators).
fn su(n: usize, count: usize, drift: f64) -> Result<Box<dyn FnMut() -> f64>, BenchError> {
    let ad = flex()?.autodiff();
    let shape = [count, (1 << (2 * n)) - 1];
    let theta = tensor(values(count * shape[1], 3, 1.7), shape, &ad).require_grad();
    let theta_im = (drift != 0.0).then(|| tensor(values(count * shape[1], 4, drift), shape, &ad));
    let e = EighExp::default();
    Ok(Box::new(move || {
        let th = match &theta_im {
            Some(im) => CTensor::new(theta.clone(), im.clone()),
            None => CTensor::from_real(theta.clone()),
        };
        let u = e.expm(ButterflyWht.generator(th, n).mul_i());
        let g = (u.re.sum() + u.im.sum()).backward();
        theta.grad(&g).map(|t| first(t.sum())).unwrap_or(f64::NAN)
    }))
}

fn su4(_: bool) -> Result<Box<dyn FnMut() -> f64>, BenchError> {
    su(2, 64, 0.0)
}

fn su128(_: bool) -> Result<Box<dyn FnMut() -> f64>, BenchError> {
    su(7, 2, 0.0)
}

/// Imaginary parts 3e-3·U(−1, 1) against real ones 1.7·U(−1, 1): a drift the Newton refinement
/// takes, as training's generators reach within a few steps.
fn su128_drifted(_: bool) -> Result<Box<dyn FnMut() -> f64>, BenchError> {
    su(7, 1, 3e-3)
}

/// The eigen workloads' 8 symmetric `n × n` matrices (row-major): a 98 × 98 block of the fixed
/// values, symmetrised and offset by 0.3, the rest zero.
fn eigh_matrices(n: usize) -> Vec<Vec<f64>> {
    (0..8u64)
        .map(|s| {
            let m = values(n * n, 100 + s, 3.0);
            (0..n * n).map(|k| if k / n < 98 && k % n < 98 { 0.5 * (m[k] + m[(k % n) * n + k / n]) + 0.3 } else { 0.0 }).collect()
        })
        .collect()
}

/// 8 symmetric matrices shaped like the data Hamiltonians ([`eigh_matrices`]); with
/// `extra_pass` the leading 45 × 45 block of the first is decomposed as well, about +2% of the
/// work (measured: `cli/tests/counted.rs` prints it), the deliberate slowdown the gate's test
/// must flag.
fn eigh_batch(extra_pass: bool) -> Result<Box<dyn FnMut() -> f64>, BenchError> {
    let n = 128;
    let mats = eigh_matrices(n);
    let h = 45;
    let block: Vec<f64> = (0..h * h).map(|k| mats[0][(k / h) * n + k % h]).collect();
    Ok(Box::new(move || {
        let mut acc = 0.0;
        for a in &mats {
            acc += eigh_real_ql(n, a).0[n - 1];
        }
        if extra_pass {
            acc += eigh_real_ql(h, &block).0[h - 1];
        }
        acc
    }))
}

/// The matrices of [`eigh_batch`] as one group of `eigen_batch` (8 float64 lanes), the level-2
/// step's solver.
fn eigh_group(_: bool) -> Result<Box<dyn FnMut() -> f64>, BenchError> {
    let n = 128;
    let flat: Vec<f64> = eigh_matrices(n).concat();
    Ok(Box::new(move || {
        let (lam, _) = qcreep_backends::eigen::batched::eigh_real_batch_cols_f64(n, &flat);
        (0..8).map(|g| lam[g * n + n - 1]).sum()
    }))
}

/// 16 matrices as the level-2 step builds them, `(M + Mᵀ)/2` with the first 98 of 128 rows of
/// `M` filled (the zero-padded features; unlike [`eigh_matrices`], whose zero block gives a
/// 30-fold eigenvalue and so the rotation replay, these have separated spectra and take inverse
/// iteration, the model's path), as one full group of `eigen_batch`: two halves of eight lanes.
fn eigh_group16(_: bool) -> Result<Box<dyn FnMut() -> f64>, BenchError> {
    let n = 128;
    let flat: Vec<f64> = (0..16u64)
        .flat_map(|s| {
            let m: Vec<f64> = values(n * n, 200 + s, 3.0).into_iter().enumerate().map(|(k, x)| if k / n < 98 { x + 0.3 } else { 0.0 }).collect();
            (0..n * n).map(move |k| 0.5 * (m[k] + m[(k % n) * n + k / n]))
        })
        .collect();
    Ok(Box::new(move || {
        let (lam, _) = qcreep_backends::eigen::batched::eigh_real_batch_cols_f64(n, &flat);
        (0..16).map(|g| lam[g * n + n - 1]).sum()
    }))
}

/// The host re-upload loop (`hostdru::HostRun`) forward and its hand-written adjoint, batch 2.
fn hostdru(_: bool) -> Result<Box<dyn FnMut() -> f64>, BenchError> {
    let ad = flex()?.autodiff();
    let layer = DataReUploadingLinear {
        omega_re: burn::module::Param::from_tensor(tensor(values(10 * 16383, 1, 1.0), [10, 16383], &ad)),
        omega_im: None,
        bias_re: burn::module::Param::from_tensor(tensor(values(10, 2, 1.0), [10], &ad)),
        bias_im: None,
        scale: None,
        qubits: 7,
        convention: Convention::Code,
        prims: Primitives::default(),
    };
    let v = tensor(values(2 * FLAT_FEATURES, 3, 1.0), [2, FLAT_FEATURES], &ad).require_grad();
    Ok(Box::new(move || {
        let (psi, run, _) = qcreep_backends::hostdru::HostRun::forward(&v, || (layer.unitaries(), ()), 7, 10, 0.1);
        let (vbar, ubar) = run.backward(&psi, &v, |u| first(u.re.sum()));
        ubar + first(vbar.into_features().expect("features given as a tensor").sum())
    }))
}

fn model(level: u8, device: &Device) -> Result<HybridNet, BenchError> {
    let sd = init_params(level, 1, ParamDtype::Real, Init::Torch, 11 + level as u64, Precision::F32);
    Ok(HybridNet::from_state(level, &sd, device, Precision::F32, &ModelOptions { convention: Convention::Code, prims: Primitives::default() })?)
}

/// The collapsed level-0/1 map (the default `--conv collapsed`), forward, batch 8, untracked.
fn collapsed(level: u8) -> Result<Box<dyn FnMut() -> f64>, BenchError> {
    let device = flex()?;
    let m = model(level, &device)?;
    let x = tensor(values(8 * 1024, 5, 1.0), [8, 1, 32, 32], &device);
    Ok(Box::new(move || first(m.forward(x.clone()).sum())))
}

fn collapsed0(_: bool) -> Result<Box<dyn FnMut() -> f64>, BenchError> {
    collapsed(0)
}

fn collapsed1(_: bool) -> Result<Box<dyn FnMut() -> f64>, BenchError> {
    collapsed(1)
}

/// One `Trainer::step` (what training runs: forward, loss and seed on the host, backward, Adam)
/// on two synthetic images, the torch protocol's settings otherwise. (A level-2 step with
/// complex parameters, the second one so that the generators have drifted, took 195 s under
/// valgrind, too long for the suite's 3 minutes: `expm.su128.drifted` covers its general
/// eigendecomposition.)
fn step(level: u8) -> Result<Box<dyn FnMut() -> f64>, BenchError> {
    let device = flex()?;
    let mut tc = TrainConfig::new("synthetic", level, Protocol::Torch);
    tc.batch = 2;
    tc.device = "flex".into();
    tc.dtype = "f32".into();
    let mut trainer = Trainer::new(tc, 1, device.clone())?;
    let data = crate::step::synthetic(2, 0);
    let labels: Vec<usize> = data.labels.iter().map(|&l| l as usize).collect();
    let mut i = 0;
    Ok(Box::new(move || {
        i += 1;
        trainer.step(&data, &[0, 1], &labels, (0, i)).map(|(loss, _)| loss).unwrap_or(f64::NAN)
    }))
}

fn step0(_: bool) -> Result<Box<dyn FnMut() -> f64>, BenchError> {
    step(0)
}

fn step1(_: bool) -> Result<Box<dyn FnMut() -> f64>, BenchError> {
    step(1)
}

fn step2(_: bool) -> Result<Box<dyn FnMut() -> f64>, BenchError> {
    step(2)
}

/// A Fashion-MNIST-shaped IDX dataset of 2 training images and 1 test image (fixed pixels and labels)
/// in `dir`, for the whole-process `train.level*` workloads: every revision since `--data`
/// exists reads it, so the history can be seeded from older revisions.
pub fn tiny_dataset(dir: &Path) -> Result<(), BenchError> {
    let io = |p: &Path, e| BenchError::Io { path: p.display().to_string(), source: e };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    for (prefix, n) in [("train", 2u32), ("t10k", 1u32)] {
        let mut images = vec![0, 0, 8, 3];
        for d in [n, 28, 28] {
            images.extend(d.to_be_bytes());
        }
        let mut r = SplitMix64(40 + n as u64);
        images.extend((0..n as usize * 784).map(|_| r.below(256) as u8));
        let mut labels = vec![0, 0, 8, 1];
        labels.extend(n.to_be_bytes());
        labels.extend((0..n as u8).map(|i| (3 * i + 1) % 10));
        for (name, bytes) in [(format!("{prefix}-images-idx3-ubyte"), images), (format!("{prefix}-labels-idx1-ubyte"), labels)] {
            let p = dir.join(name);
            std::fs::write(&p, bytes).map_err(|e| io(&p, e))?;
        }
    }
    Ok(())
}

/// The `qcreep train` arguments of a `train.level*` workload, ready to run: the tiny dataset
/// written under `scratch` and the run folder `scratch/run-{tag}` cleared (flags every revision
/// with `--data` has). Counting and timing both start the process from these.
pub fn train_run(level: u8, scratch: &Path, tag: &str) -> Result<Vec<String>, BenchError> {
    let data = scratch.join("tiny-fashion-mnist");
    tiny_dataset(&data)?;
    let run = scratch.join(format!("run-{tag}"));
    let _ = std::fs::remove_dir_all(&run);
    Ok(train_args(level, &data, &run))
}

fn train_args(level: u8, data: &Path, out: &Path) -> Vec<String> {
    let mut a: Vec<String> = ["train", "--dataset", "fashion-mnist", "--protocol", "torch", "--level"].iter().map(|s| s.to_string()).collect();
    a.push(level.to_string());
    a.extend(["--epochs", "1", "--batch", "2", "--device", "flex", "--dtype", "f32"].iter().map(|s| s.to_string()));
    a.push("--data".into());
    a.push(data.display().to_string());
    a.push("--out".into());
    a.push(out.display().to_string());
    a
}

/// One counted workload of a `qcreep.counts/1` report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Counted {
    /// Workload name.
    pub name: String,
    /// What it runs.
    pub what: String,
    /// Instructions executed in the counted region (callgrind's `Ir`).
    pub instructions: u64,
    /// Wall time of the counted run under valgrind.
    pub valgrind_seconds: f64,
}

/// A `qcreep.counts/1` report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CountsReport {
    /// `qcreep.counts/1`.
    pub schema: String,
    /// Git revision of the binary that ran the workloads.
    pub revision: String,
    /// `valgrind --version`.
    pub valgrind: String,
    /// Whether the test-only extra pass was on.
    pub extra_pass: bool,
    /// The workloads, in suite order.
    pub workloads: Vec<Counted>,
    /// What the counted children saw of the CPU (`None` in reports made before it was probed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub presented: Option<Presented>,
}

impl CountsReport {
    /// The presentation's signature (`None`: not probed, an older report), the key under which
    /// counts are compared.
    pub fn signature(&self) -> Option<String> {
        self.presented.as_ref().map(Presented::signature)
    }
}

/// `valgrind --version`, or an error saying that valgrind is needed.
pub fn valgrind_version() -> Result<String, BenchError> {
    let o = Command::new("valgrind").arg("--version").output().map_err(|e| BenchError::Config { what: format!("the counted suite needs valgrind on PATH (apt-get install valgrind): {e}") })?;
    Ok(String::from_utf8_lossy(&o.stdout).trim().to_string())
}

/// The instruction total of a callgrind output file (`summary:`, else `totals:`).
pub fn parse_callgrind(text: &str, path: &Path) -> Result<u64, BenchError> {
    let field = |key: &str| text.lines().find_map(|l| l.strip_prefix(key)).map(|v| v.split_whitespace().next().unwrap_or("").to_string());
    let v = field("summary:").or_else(|| field("totals:")).ok_or_else(|| BenchError::Format { path: path.display().to_string(), what: "no summary: or totals: line (not a callgrind output file?)".into() })?;
    v.parse::<u64>().map_err(|_| BenchError::Format { path: path.display().to_string(), what: format!("summary: expected an instruction count, found {v:?}") })
}

/// How a counting run presents the machine: the mode and the sysfs tree of
/// [`Presentation::Fixed`] (written by [`Presenter::new`]).
pub struct Presenter {
    /// Fixed or host.
    pub mode: Presentation,
    /// The tree bind-mounted over `/sys/devices/system/cpu` (fixed mode).
    pub tree: PathBuf,
}

impl Presenter {
    /// Write the fixed tree under `scratch` (in fixed mode).
    pub fn new(mode: Presentation, scratch: &Path) -> Result<Self, BenchError> {
        let tree = scratch.join("presented-cpu");
        if mode == Presentation::Fixed {
            crate::present::write_sysfs_tree(&tree, &FIXED_CACHES, FIXED_CPUS)?;
        }
        Ok(Self { mode, tree })
    }
}

/// Count one workload with `exe` (a `qcreep` binary) under callgrind, presented as `presenter`
/// says (on its `slot`-th group of CPUs, `present::apply`); `scratch` holds the callgrind file and, for a whole-process
/// workload, its dataset and run folder.
pub fn count(w: &Workload, exe: &Path, scratch: &Path, extra_pass: bool, presenter: &Presenter, slot: usize) -> Result<Counted, BenchError> {
    let io = |p: &Path, e| BenchError::Io { path: p.display().to_string(), source: e };
    std::fs::create_dir_all(scratch).map_err(|e| io(scratch, e))?;
    let out = scratch.join(format!("callgrind.{}.out", w.name));
    let mut cmd = Command::new("valgrind");
    cmd.args(["--tool=callgrind", "--dump-instr=no", "--dump-line=no"]).arg(format!("--callgrind-out-file={}", out.display()));
    cmd.env(ONE_THREAD.0, ONE_THREAD.1);
    match w.kind {
        Kind::InProcess(_) => {
            cmd.args(["--collect-atstart=no", &format!("--toggle-collect={TOGGLE}")]);
            cmd.arg(exe).args(["bench", "count", "--run-one", w.name]);
            if extra_pass {
                cmd.arg("--extra-pass");
            }
        }
        Kind::Train(level) => {
            cmd.arg(exe).args(train_run(level, scratch, w.name)?);
        }
    }
    crate::present::apply(&mut cmd, presenter.mode, &presenter.tree, slot)?;
    let t = Instant::now();
    let o = cmd.output().map_err(|e| BenchError::Config { what: format!("valgrind could not be started: {}", crate::present::explain(presenter.mode, &e)) })?;
    let secs = t.elapsed().as_secs_f64();
    if !o.status.success() {
        let err = String::from_utf8_lossy(&o.stderr);
        let tail: Vec<&str> = err.lines().rev().take(8).collect::<Vec<_>>().into_iter().rev().collect();
        return Err(BenchError::Config { what: format!("{} under callgrind exited with {}:\n{}", w.name, o.status, tail.join("\n")) });
    }
    let text = std::fs::read_to_string(&out).map_err(|e| io(&out, e))?;
    let instructions = parse_callgrind(&text, &out)?;
    if instructions == 0 {
        return Err(BenchError::Format { path: out.display().to_string(), what: format!("zero instructions collected for {}: the toggle function {TOGGLE} was never entered (inlined?)", w.name) });
    }
    let _ = std::fs::remove_file(&out);
    Ok(Counted { name: w.name.into(), what: w.what.into(), instructions, valgrind_seconds: secs })
}

/// Count `workloads` with `exe`, `jobs` at a time (each is one single-threaded valgrind
/// process, job `j` on the `j`-th group of CPUs), presented in `mode`, after a probe of what that
/// presentation shows (`probe_exe`, this binary: an older `exe` has no probe);
/// `progress(name, done, total)` after each.
#[allow(clippy::too_many_arguments)]
pub fn count_all(workloads: &[&Workload], exe: &Path, probe_exe: &Path, scratch: &Path, extra_pass: bool, jobs: usize, mode: Presentation, progress: &(dyn Fn(&str, usize, usize) + Sync)) -> Result<CountsReport, BenchError> {
    let presenter = Presenter::new(mode, scratch)?;
    let presented = crate::present::probe(probe_exe, mode, &presenter.tree)?;
    let next = std::sync::atomic::AtomicUsize::new(0);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let results: std::sync::Mutex<Vec<Option<Result<Counted, BenchError>>>> = std::sync::Mutex::new((0..workloads.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for slot in 0..jobs.max(1).min(workloads.len().max(1)) {
            let (next, done, results, presenter) = (&next, &done, &results, &presenter);
            s.spawn(move || loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let Some(w) = workloads.get(i) else { break };
                let r = count(w, exe, &scratch.join(format!("job-{i}")), extra_pass, presenter, slot);
                results.lock().expect("no panic holds the lock")[i] = Some(r);
                progress(w.name, done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1, workloads.len());
            });
        }
    });
    let mut out = Vec::new();
    for r in results.into_inner().expect("no panic holds the lock") {
        out.push(r.expect("every workload ran")?);
    }
    Ok(CountsReport { schema: COUNTS_SCHEMA.into(), revision: qcreep_reports::revision(), valgrind: valgrind_version()?, extra_pass, workloads: out, presented: Some(presented) })
}

/// Read a `qcreep.counts/1` report.
pub fn read_counts(path: &Path) -> Result<CountsReport, BenchError> {
    Ok(qcreep_reports::read_versioned(path, COUNTS_SCHEMA, |r: &CountsReport| &r.schema)?)
}

/// A scratch folder for one counting run.
pub fn scratch_dir() -> PathBuf {
    std::env::temp_dir().join(format!("qcreep-counted-{}", std::process::id()))
}
