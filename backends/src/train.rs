//! Training (SPEC §6): Adam with β = (0.9, 0.999), ε = 1e-8 under the paper's two protocols,
//! per-epoch metrics with the authors' names, a checkpoint each epoch and an exact resume.
//!
//! # How a step runs
//! 1. The model is built on the (autodiff) device from the host parameters.
//! 2. Forward; the logits come to the host, where the mean cross-entropy and its seed
//!    `∂L/∂logits` are computed in float64 ([`cross_entropy_host`]); the device differentiates
//!    `Σ seed ⊙ logits` (same parameter gradients). This keeps `exp` off the device: wgpu's f64
//!    `exp` is wrong in Burn 0.22.1 on lavapipe.
//! 3. Adam updates the host parameters in float64 and rounds them to the model's dtype, so the
//!    host copy is exactly what the device computes with. Real and imaginary parts of a complex
//!    parameter are two independent reals, as `torch.optim.Adam` treats complex tensors.
//!
//! Everything a later step depends on (parameters, Adam moments, step count, metrics so far)
//! lives on the host and goes into the checkpoint; the order of the training samples in epoch
//! `e` is a permutation drawn from `(seed, e)` alone. So resuming from the checkpoint of epoch
//! `e` replays epochs `e+1…` exactly as an uninterrupted run on the same device would.
//!
//! # Checkpoint (`checkpoint.npz`, written atomically after every epoch)
//! The parameters under their state-dict names (P.npz layout), `adam.m.<key>`, `adam.v.<key>`
//! (complex where the parameter is), `adam.t` (int64 steps), `epoch` (int64 epochs completed),
//! `metrics.<name>` (float64, one value an epoch; `metrics.step_losses` one a step).
use crate::data::{Dataset, balanced_subset};
use crate::layers::Convention;
use crate::model::{HybridNet, ModelOptions, host};
use crate::npz::{NpyArray, NpyData, read_npz, write_npz};
use crate::rng::{Key, SplitMix64};
use crate::state::{HostArray, StateDict, expected_keys};
use crate::{BackendError, Precision};
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The training protocols of the paper's two code bases (SPEC §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    /// PyTorch: batch 200, lr 5e-4, 50 epochs; train accuracy of the outputs before the update.
    Torch,
    /// JAX: batch 1000, lr 5e-3, 100 epochs; train accuracy after the update, on the same batch.
    Jax,
}

impl Protocol {
    /// `(batch, lr, epochs)`.
    pub fn defaults(self) -> (usize, f64, usize) {
        match self {
            Protocol::Torch => (200, 5e-4, 50),
            Protocol::Jax => (1000, 5e-3, 100),
        }
    }
}

/// Which random stream initialises the parameters (same distributions, SPEC §6).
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

/// Real or complex quantum parameters (SPEC §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ParamDtype {
    /// Real θ, ω and quanv bias (JAX).
    Real,
    /// Complex (PyTorch `randn(...).type(cfloat)`: imaginary parts start at 0 and are trained).
    Complex,
}

/// When the train accuracy of a batch is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AccTiming {
    /// On the outputs of the step's forward pass (PyTorch).
    Before,
    /// After the update, on the same batch (JAX).
    After,
}

/// Everything that determines a run. Stored in `metrics.json`; `--resume` refuses a different one
/// (only `epochs` may grow).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// `mnist`, `fashion-mnist` or `cifar10`.
    pub dataset: String,
    /// Replacement level.
    pub level: u8,
    /// The protocol the defaults came from.
    pub protocol: Protocol,
    /// Epochs.
    pub epochs: usize,
    /// Batch size.
    pub batch: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Adam β₁.
    pub beta1: f64,
    /// Adam β₂.
    pub beta2: f64,
    /// Adam ε.
    pub eps: f64,
    /// Seed of the initialisation and of the shuffles.
    pub seed: u64,
    /// Real or complex quantum parameters.
    pub param_dtype: ParamDtype,
    /// Initialisation stream.
    pub init: Init,
    /// `code` or `paper` (level-2 head).
    pub convention: String,
    /// When the train accuracy is measured.
    pub train_acc: AccTiming,
    /// A seeded, class-balanced sample of N training images ([`balanced_subset`]; all when `None`).
    pub limit_train: Option<usize>,
    /// A seeded, class-balanced sample of N test images (all when `None`).
    pub limit_test: Option<usize>,
    /// Seed of the `limit_train` / `limit_test` samples (`seed` when `None`).
    #[serde(default)]
    pub subset_seed: Option<u64>,
    /// Device name.
    pub device: String,
    /// Model dtype (`f32`, `f64`).
    pub dtype: String,
    /// Data embedding ([`crate::layers::EMBEDDINGS`]).
    #[serde(default = "default_embedding")]
    pub embedding: String,
    /// SU(N) exponential ([`crate::layers::EXPMS`]).
    #[serde(default = "default_expm")]
    pub expm: String,
    /// Convolution path ([`crate::layers::CONVS`]).
    #[serde(default = "default_conv")]
    pub conv: String,
}

fn default_conv() -> String {
    crate::layers::DEFAULT_CONV.into()
}

fn default_embedding() -> String {
    crate::layers::DEFAULT_EMBEDDING.into()
}

fn default_expm() -> String {
    crate::layers::DEFAULT_EXPM.into()
}

impl TrainConfig {
    /// A configuration with the protocol's defaults.
    pub fn new(dataset: &str, level: u8, protocol: Protocol) -> Self {
        let (batch, lr, epochs) = protocol.defaults();
        Self {
            dataset: dataset.into(),
            level,
            protocol,
            epochs,
            batch,
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            seed: 1701,
            param_dtype: ParamDtype::Real,
            init: match protocol {
                Protocol::Torch => Init::Torch,
                Protocol::Jax => Init::Jax,
            },
            convention: "code".into(),
            train_acc: match protocol {
                Protocol::Torch => AccTiming::Before,
                Protocol::Jax => AccTiming::After,
            },
            limit_train: None,
            limit_test: None,
            subset_seed: None,
            device: "flex".into(),
            dtype: "f32".into(),
            embedding: default_embedding(),
            expm: default_expm(),
            conv: default_conv(),
        }
    }

    /// The convention.
    pub fn convention(&self) -> Result<Convention, BackendError> {
        match self.convention.as_str() {
            "code" => Ok(Convention::Code),
            "paper" => Ok(Convention::Paper),
            c => Err(BackendError::format("convention", format!("expected code or paper, found {c:?}"))),
        }
    }

    /// The seed of the training and test subsets.
    pub fn subset_seed(&self) -> u64 {
        self.subset_seed.unwrap_or(self.seed)
    }

    /// The training images of the run: a seeded class-balanced sample of `limit_train` of them,
    /// or all (ascending indices into `train`).
    pub fn train_subset(&self, train: &Dataset) -> Vec<usize> {
        balanced_subset(&train.labels, self.limit_train, self.subset_seed())
    }

    /// The test images scored after each epoch (the same sample every epoch; the same images as
    /// `qcreep evaluate --limit N --subset-seed S` picks from the same file).
    pub fn test_subset(&self, test: &Dataset) -> Vec<usize> {
        balanced_subset(&test.labels, self.limit_test, self.subset_seed())
    }

    /// Check the values before any work starts.
    pub fn validate(&self) -> Result<(), BackendError> {
        let bad = |field: &str, what: String| Err(BackendError::format(format!("--{field}"), what));
        if self.level > 2 {
            return Err(BackendError::Level { level: self.level });
        }
        if self.batch == 0 {
            return bad("batch", "expected at least 1, found 0".into());
        }
        if self.epochs == 0 {
            return bad("epochs", "expected at least 1, found 0".into());
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("lr", format!("expected a positive finite number, found {}", self.lr));
        }
        for (f, v) in [("beta1", self.beta1), ("beta2", self.beta2)] {
            if !(0.0..1.0).contains(&v) {
                return bad(f, format!("expected a value in [0, 1), found {v}"));
            }
        }
        if !(self.eps.is_finite() && self.eps > 0.0) {
            return bad("eps", format!("expected a positive finite number, found {}", self.eps));
        }
        if self.limit_train == Some(0) || self.limit_test == Some(0) {
            return bad("limit-train/--limit-test", "expected at least 1, found 0".into());
        }
        self.convention()?;
        Precision::parse(&self.dtype)?;
        crate::layers::Primitives::named(&self.embedding, &self.expm, &self.conv)?;
        Ok(())
    }
}

/// Per-epoch metrics under the authors' PyTorch names, plus the loss of every step.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Mean over the epoch's batches of the batch-mean cross-entropy.
    pub train_losses: Vec<f64>,
    /// Test-set mean cross-entropy after the epoch.
    pub test_losses: Vec<f64>,
    /// Mean over the epoch's batches of the batch accuracy (timing per [`AccTiming`]).
    pub train_accs: Vec<f64>,
    /// Test-set accuracy after the epoch.
    pub test_accs: Vec<f64>,
    /// The loss of every step, in order.
    pub step_losses: Vec<f64>,
}

impl Metrics {
    fn fields(&self) -> [(&'static str, &Vec<f64>); 5] {
        [
            ("train_losses", &self.train_losses),
            ("test_losses", &self.test_losses),
            ("train_accs", &self.train_accs),
            ("test_accs", &self.test_accs),
            ("step_losses", &self.step_losses),
        ]
    }
}

/// Mean softmax cross-entropy of row-major `(B, K)` logits in float64, and its gradient
/// `∂L/∂logits = (softmax − onehot)/B`.
pub fn cross_entropy_host(logits: &[f64], labels: &[usize]) -> (f64, Vec<f64>) {
    let b = labels.len();
    let k = logits.len() / b.max(1);
    let mut loss = 0.0;
    let mut grad = vec![0.0; logits.len()];
    for (i, &l) in labels.iter().enumerate() {
        let row = &logits[i * k..(i + 1) * k];
        let m = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let lse = m + row.iter().map(|x| (x - m).exp()).sum::<f64>().ln();
        loss += lse - row[l];
        for j in 0..k {
            grad[i * k + j] = ((row[j] - lse).exp() - if j == l { 1.0 } else { 0.0 }) / b as f64;
        }
    }
    (loss / b as f64, grad)
}

/// Number of rows whose argmax (first maximum) is the label.
pub fn correct(logits: &[f64], labels: &[usize]) -> usize {
    let k = logits.len() / labels.len().max(1);
    labels.iter().enumerate().filter(|&(i, &y)| argmax(&logits[i * k..(i + 1) * k]) == y).count()
}

fn argmax(row: &[f64]) -> usize {
    (0..row.len()).fold(0, |b, j| if row[j] > row[b] { j } else { b })
}

/// Backward pass of the mean cross-entropy: loss and seed on the host in float64, then the device
/// differentiates `Σ seed ⊙ logits`. Returns the host logits too.
pub fn backward_cross_entropy(logits: Tensor<2>, labels: &[usize], device: &Device, p: Precision) -> (f64, Vec<f64>, burn::tensor::Gradients) {
    let [b, k] = logits.dims();
    let h = host(&logits);
    let (loss, seed) = cross_entropy_host(&h, labels);
    let seed = Tensor::<2>::from_data(TensorData::new(seed, [b, k]), (device, p.dtype()));
    (loss, h, (logits * seed).sum().backward())
}

/// Initial parameters (SPEC §6): classical weights and biases U(−1/√fan_in, 1/√fan_in), quantum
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
            (0..n).map(|_| r.normal_in(p)).collect()
        } else {
            let fan_in: usize = match i / 2 {
                0 => c * 9,
                1 => 32 * 9,
                _ => 12544,
            };
            let bound = 1.0 / (fan_in as f64).sqrt();
            (0..n).map(|_| p.round((2.0 * r.uniform() - 1.0) * bound)).collect()
        };
        let im = (s.quantum && dtype == ParamDtype::Complex).then(|| vec![0.0; n]);
        sd.insert(s.name.to_string(), HostArray { shape: s.shape.clone(), re, im });
    }
    sd
}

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
    /// `p ← p − lr·(m/(1−β₁ᵗ)) / (√(v/(1−β₂ᵗ)) + ε)`, then `p` rounded to the model dtype.
    pub fn step(&mut self, params: &mut StateDict, grads: &StateDict, cfg: &TrainConfig, prec: Precision) {
        self.t += 1;
        let (b1, b2) = (cfg.beta1, cfg.beta2);
        let bc1 = 1.0 - b1.powi(self.t as i32);
        let bc2 = 1.0 - b2.powi(self.t as i32);
        for (k, p) in params.iter_mut() {
            let g = &grads[k];
            let (m, v) = (self.m.get_mut(k).expect("moments for every parameter"), self.v.get_mut(k).expect("moments"));
            let upd = |p: &mut [f64], g: &[f64], m: &mut [f64], v: &mut [f64]| {
                for j in 0..p.len() {
                    m[j] = b1 * m[j] + (1.0 - b1) * g[j];
                    v[j] = b2 * v[j] + (1.0 - b2) * g[j] * g[j];
                    p[j] = prec.round(p[j] - cfg.lr * (m[j] / bc1) / ((v[j] / bc2).sqrt() + cfg.eps));
                }
            };
            upd(&mut p.re, &g.re, &mut m.re, &mut v.re);
            if let (Some(pi), Some(gi), Some(mi), Some(vi)) = (p.im.as_mut(), g.im.as_ref(), m.im.as_mut(), v.im.as_mut()) {
                upd(pi, gi, mi, vi);
            }
        }
    }
}

/// Loss, accuracy and per-class counts of a model on a dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// Images scored.
    pub n: usize,
    /// Mean cross-entropy.
    pub loss: f64,
    /// Fraction correct.
    pub accuracy: f64,
    /// `(correct, total)` per class.
    pub per_class: [(usize, usize); 10],
}

impl Evaluation {
    /// The accuracy of each class; `None` for a class with no image in the sample.
    pub fn per_class_accuracy(&self) -> [Option<f64>; 10] {
        self.per_class.map(|(ok, all)| (all > 0).then(|| ok as f64 / all as f64))
    }
}

/// A batch of images as a tensor.
///
/// # Shapes
/// `idx.len()` images of `ds` → `(B, C, 32, 32)`.
pub fn batch_tensor(ds: &Dataset, idx: &[usize], device: &Device, p: Precision) -> Tensor<4> {
    let m = ds.c * 1024;
    let mut x = Vec::with_capacity(idx.len() * m);
    for &i in idx {
        x.extend(ds.images[i * m..(i + 1) * m].iter().map(|&v| v as f64));
    }
    Tensor::from_data(TensorData::new(x, [idx.len(), ds.c, 32, 32]), (device, p.dtype()))
}

/// Score the images `idx` of `ds` in batches; `progress(done, n, correct)` after each batch.
pub fn evaluate(model: &HybridNet, ds: &Dataset, idx: &[usize], batch: usize, device: &Device, p: Precision, progress: &mut dyn FnMut(usize, usize, usize)) -> Result<Evaluation, BackendError> {
    let n = idx.len();
    let (mut loss, mut ok) = (0.0, 0usize);
    let mut per_class = [(0usize, 0usize); 10];
    for (c, chunk) in idx.chunks(batch.max(1)).enumerate() {
        let (lo, hi) = (c * batch.max(1), c * batch.max(1) + chunk.len());
        let logits = host(&model.forward(batch_tensor(ds, chunk, device, p)));
        let labels: Vec<usize> = chunk.iter().map(|&i| ds.labels[i] as usize).collect();
        let (l, _) = cross_entropy_host(&logits, &labels);
        if !l.is_finite() {
            return Err(BackendError::NonFiniteLoss { lo, hi, loss: l });
        }
        loss += l * (hi - lo) as f64;
        for (i, &y) in labels.iter().enumerate() {
            per_class[y].1 += 1;
            if argmax(&logits[i * 10..(i + 1) * 10]) == y {
                ok += 1;
                per_class[y].0 += 1;
            }
        }
        progress(hi, n, ok);
    }
    Ok(Evaluation { n, loss: loss / n.max(1) as f64, accuracy: ok as f64 / n.max(1) as f64, per_class })
}

/// What the progress callback sees after each training step.
#[derive(Debug, Clone)]
pub struct Progress {
    /// Epoch (1-based).
    pub epoch: usize,
    /// Epochs in the run.
    pub epochs: usize,
    /// Step within the epoch (1-based).
    pub step: usize,
    /// Steps in the epoch.
    pub steps: usize,
    /// Running mean loss of the epoch.
    pub loss: f64,
    /// Running mean train accuracy of the epoch.
    pub acc: f64,
    /// Training samples a second in this epoch so far.
    pub samples_per_s: f64,
}

/// A training run: configuration, host state, device.
pub struct Trainer {
    /// The configuration.
    pub cfg: TrainConfig,
    /// Current parameters (what the device computes with).
    pub params: StateDict,
    /// Optimiser state.
    pub adam: Adam,
    /// Epochs completed.
    pub epoch: usize,
    /// Metrics so far.
    pub metrics: Metrics,
    device: Device,
    precision: Precision,
    opts: ModelOptions,
}

impl Trainer {
    /// A fresh run with initial parameters for `c` input channels on `device` (already probed).
    pub fn new(cfg: TrainConfig, c: usize, device: Device) -> Result<Self, BackendError> {
        cfg.validate()?;
        let precision = Precision::parse(&cfg.dtype)?;
        if !device.supports_dtype(precision.dtype()) {
            return Err(BackendError::DtypeUnsupported { dtype: precision.name() });
        }
        let params = init_params(cfg.level, c, cfg.param_dtype, cfg.init, cfg.seed, precision);
        let opts = ModelOptions { convention: cfg.convention()?, prims: crate::layers::Primitives::named(&cfg.embedding, &cfg.expm, &cfg.conv)? };
        Ok(Self { adam: Adam::new(&params), params, epoch: 0, metrics: Metrics::default(), precision, opts, device, cfg })
    }

    /// The model with the current parameters on the plain (non-autodiff) device.
    pub fn model(&self) -> Result<HybridNet, BackendError> {
        HybridNet::from_state(self.cfg.level, &self.params, &self.device, self.precision, &self.opts)
    }

    /// The drift measures of the current parameters ([`crate::drift`]), `psi_norm` over the
    /// images `idx` of `ds` (one batch: the caller picks it).
    pub fn drift(&self, ds: &Dataset, idx: &[usize]) -> Result<crate::drift::Drift, BackendError> {
        let m = self.model()?;
        Ok(crate::drift::drift(&m, batch_tensor(ds, idx, &self.device, self.precision)))
    }

    /// The training order of epoch `e` (0-based) over `n` samples: a function of `(seed, e)` only.
    pub fn order(&self, e: usize, n: usize) -> Vec<usize> {
        SplitMix64(crate::rng::mix(self.cfg.seed ^ 0xE90C_4A1D_3B7F_2E65).wrapping_add(e as u64)).permutation(n)
    }

    /// Train one epoch and score the test set; appends to [`Trainer::metrics`].
    pub fn run_epoch(&mut self, train: &Dataset, test: &Dataset, progress: &mut dyn FnMut(&Progress)) -> Result<(), BackendError> {
        let e = self.epoch;
        let subset = self.cfg.train_subset(train);
        let n = subset.len();
        let order: Vec<usize> = self.order(e, n).into_iter().map(|j| subset[j]).collect();
        let steps = n.div_ceil(self.cfg.batch);
        let ad = self.device.clone().autodiff();
        let (mut sum_loss, mut sum_acc) = (0.0, 0.0);
        let start = std::time::Instant::now();
        for (s, idx) in order.chunks(self.cfg.batch).enumerate() {
            let labels: Vec<usize> = idx.iter().map(|&i| train.labels[i] as usize).collect();
            let x = batch_tensor(train, idx, &ad, self.precision);
            let (loss, logits) = self.step(x, &labels, (e, s))?;
            let acc = match self.cfg.train_acc {
                AccTiming::Before => correct(&logits, &labels),
                AccTiming::After => {
                    let m = self.model()?;
                    let after = host(&m.forward(batch_tensor(train, idx, &self.device, self.precision)));
                    correct(&after, &labels)
                }
            } as f64
                / idx.len() as f64;
            sum_loss += loss;
            sum_acc += acc;
            self.metrics.step_losses.push(loss);
            let done = ((s + 1) * self.cfg.batch).min(n);
            progress(&Progress {
                epoch: e + 1,
                epochs: self.cfg.epochs,
                step: s + 1,
                steps,
                loss: sum_loss / (s + 1) as f64,
                acc: sum_acc / (s + 1) as f64,
                samples_per_s: done as f64 / start.elapsed().as_secs_f64().max(1e-9),
            });
        }
        let ev = evaluate(&self.model()?, test, &self.cfg.test_subset(test), self.cfg.batch.clamp(1, 500), &self.device, self.precision, &mut |_, _, _| {})
            .map_err(|err| BackendError::Fault { epoch: e + 1, step: steps, what: format!("test evaluation: {err}") })?;
        self.metrics.train_losses.push(sum_loss / steps as f64);
        self.metrics.train_accs.push(sum_acc / steps as f64);
        self.metrics.test_losses.push(ev.loss);
        self.metrics.test_accs.push(ev.accuracy);
        self.epoch += 1;
        Ok(())
    }

    /// One training step on a batch already on the autodiff device: forward, loss and seed on the
    /// host, backward, Adam. Returns the loss and the host logits (before the update). `at` is
    /// `(epoch, step)`, 0-based, for the fault message.
    ///
    /// # Shapes
    /// `x (B, C, 32, 32)`, `labels (B)`.
    pub fn step(&mut self, x: Tensor<4>, labels: &[usize], at: (usize, usize)) -> Result<(f64, Vec<f64>), BackendError> {
        let (e, s) = at;
        let device = x.device();
        let model = HybridNet::from_state(self.cfg.level, &self.params, &device, self.precision, &self.opts)?;
        let (loss, logits, g) = model.loss_and_grads(x.clone(), labels, self.precision);
        if !loss.is_finite() {
            return Err(self.fault(e, s, &model, x, format!("loss is {loss}")));
        }
        if let Some((k, i)) = first_non_finite(&g) {
            return Err(BackendError::Fault { epoch: e + 1, step: s + 1, what: format!("gradient of {k} is non-finite at flat index {i}") });
        }
        self.adam.step(&mut self.params, &g, &self.cfg, self.precision);
        if let Some((k, i)) = first_non_finite(&self.params) {
            return Err(BackendError::Fault { epoch: e + 1, step: s + 1, what: format!("parameter {k} became non-finite at flat index {i} after the update") });
        }
        Ok((loss, logits))
    }

    /// Name the first layer whose output is non-finite.
    fn fault(&self, e: usize, s: usize, model: &HybridNet, x: Tensor<4>, why: String) -> BackendError {
        let (_, acts) = model.forward_traced(x);
        let layer = acts
            .iter()
            .find(|(_, a)| a.to_data().iter::<f64>().any(|v| !v.is_finite()))
            .map(|(k, _)| format!("first non-finite output: {k}"))
            .unwrap_or_else(|| "every layer's output is finite: the logits overflow the softmax".into());
        let params = first_non_finite(&self.params).map(|(k, i)| format!("; parameter {k} non-finite at {i}")).unwrap_or_default();
        BackendError::Fault { epoch: e + 1, step: s + 1, what: format!("{why} ({layer}{params})") }
    }

    /// Write the checkpoint (atomically).
    pub fn save(&self, path: &Path) -> Result<(), BackendError> {
        let mut a: BTreeMap<String, NpyArray> = BTreeMap::new();
        for (k, p) in &self.params {
            a.insert(k.clone(), p.clone().into());
            a.insert(format!("adam.m.{k}"), self.adam.m[k].clone().into());
            a.insert(format!("adam.v.{k}"), self.adam.v[k].clone().into());
        }
        a.insert("adam.t".into(), NpyArray { shape: vec![], data: NpyData::Int(vec![self.adam.t as i64]) });
        a.insert("epoch".into(), NpyArray { shape: vec![], data: NpyData::Int(vec![self.epoch as i64]) });
        for (k, v) in self.metrics.fields() {
            a.insert(format!("metrics.{k}"), NpyArray { shape: vec![v.len()], data: NpyData::Real(v.clone()) });
        }
        write_npz(path, &a)
    }

    /// Restore parameters, optimiser, epoch and metrics from a checkpoint written by
    /// [`Trainer::save`] for the same configuration.
    pub fn load(&mut self, path: &Path) -> Result<(), BackendError> {
        let (params, adam, epoch, metrics) = read_checkpoint(path, Some(self.cfg.level))?;
        let bad = |what: String| BackendError::format(path.display(), what);
        for (k, p) in &params {
            let mine = &self.params[k];
            if p.shape != mine.shape || p.im.is_some() != mine.im.is_some() {
                return Err(bad(format!("{k}: the checkpoint has shape {:?} ({}), this run needs {:?} ({})", p.shape, kind(p), mine.shape, kind(mine))));
            }
        }
        self.params = params;
        self.adam = adam;
        self.epoch = epoch;
        self.metrics = metrics;
        Ok(())
    }
}

fn kind(a: &HostArray) -> &'static str {
    if a.im.is_some() { "complex" } else { "real" }
}

/// The first non-finite value of a state dict: `(key, flat index)`.
pub fn first_non_finite(sd: &StateDict) -> Option<(String, usize)> {
    sd.iter().find_map(|(k, a)| a.re.iter().chain(a.im.iter().flatten()).position(|v| !v.is_finite()).map(|i| (k.clone(), i % a.len().max(1))))
}

/// Read a checkpoint: parameters (validated for `level`, or for the level their keys imply),
/// Adam state, epochs completed, metrics.
pub fn read_checkpoint(path: &Path, level: Option<u8>) -> Result<(StateDict, Adam, usize, Metrics), BackendError> {
    let arrays = read_npz(path)?;
    let bad = |what: String| BackendError::format(path.display(), what);
    let host = |k: &str, a: &NpyArray| a.clone().into_host().ok_or_else(|| bad(format!("{k}: expected a float array, found integers")));
    let int = |k: &str| -> Result<i64, BackendError> {
        match arrays.get(k).map(|a| (&a.shape[..], &a.data)) {
            Some(([], NpyData::Int(v))) if v[0] >= 0 => Ok(v[0]),
            Some(_) => Err(bad(format!("{k}: expected a non-negative int64 scalar"))),
            None => Err(bad(format!("missing key {k} (not a qcreep training checkpoint?)"))),
        }
    };
    let (mut params, mut m, mut v) = (StateDict::new(), StateDict::new(), StateDict::new());
    let mut metrics = Metrics::default();
    for (k, a) in &arrays {
        if let Some(p) = k.strip_prefix("adam.m.") {
            m.insert(p.to_string(), host(k, a)?);
        } else if let Some(p) = k.strip_prefix("adam.v.") {
            v.insert(p.to_string(), host(k, a)?);
        } else if let Some(name) = k.strip_prefix("metrics.") {
            let NpyData::Real(vals) = &a.data else { return Err(bad(format!("{k}: expected float64 values"))) };
            let slot = match name {
                "train_losses" => &mut metrics.train_losses,
                "test_losses" => &mut metrics.test_losses,
                "train_accs" => &mut metrics.train_accs,
                "test_accs" => &mut metrics.test_accs,
                "step_losses" => &mut metrics.step_losses,
                _ => return Err(bad(format!("unknown key {k}"))),
            };
            *slot = vals.clone();
        } else if k != "adam.t" && k != "epoch" {
            params.insert(k.clone(), host(k, a)?);
        }
    }
    let level = level.unwrap_or_else(|| crate::state::infer_level(&params));
    crate::state::validate(level, &params).map_err(|e| bad(e.to_string()))?;
    for (what, st) in [("adam.m", &m), ("adam.v", &v)] {
        for (k, p) in &params {
            let s = st.get(k).ok_or_else(|| bad(format!("missing key {what}.{k}")))?;
            if s.shape != p.shape || s.im.is_some() != p.im.is_some() {
                return Err(bad(format!("{what}.{k}: expected shape {:?} ({}), found {:?} ({})", p.shape, kind(p), s.shape, kind(s))));
            }
        }
        if let Some(k) = st.keys().find(|k| !params.contains_key(*k)) {
            return Err(bad(format!("unknown key {what}.{k}")));
        }
    }
    let epoch = int("epoch")? as usize;
    let t = int("adam.t")? as u64;
    let lens = [metrics.train_losses.len(), metrics.test_losses.len(), metrics.train_accs.len(), metrics.test_accs.len()];
    if lens.iter().any(|&l| l != epoch) {
        return Err(bad(format!("metrics: expected {epoch} values each (epoch = {epoch}), found {lens:?}")));
    }
    if metrics.step_losses.len() as u64 != t {
        return Err(bad(format!("metrics.step_losses: expected {t} values (adam.t = {t}), found {}", metrics.step_losses.len())));
    }
    Ok((params, Adam { t, m, v }, epoch, metrics))
}

/// `metrics.json` (schema `qcreep.train/1`), rewritten atomically after every epoch:
/// ```text
/// { "schema": "qcreep.train/1", "revision", "device", "dtype",
///   "config": { TrainConfig },            // everything that determines the run
///   "epochs_completed": usize,
///   "train_losses": [f64], "test_losses": [f64], "train_accs": [f64], "test_accs": [f64],
///                                         // one an epoch, the authors' PyTorch names and meaning
///   "step_losses": [f64],                 // one a step
///   "epoch_seconds": [f64],               // wall time of each epoch (not part of the identity
///                                         // of a run: everything else is bit-identical on resume)
///   "train_samples_per_s": [f64],
///   "data": [ { "split": "train"|"test", "files": [{ "path", "bytes", "sha256_prefix" }],
///               "images_available", "images_used", "subset_seed": u64|null } ] }
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricsFile {
    /// `qcreep.train/1`.
    pub schema: String,
    /// Git revision.
    pub revision: String,
    /// Device.
    pub device: String,
    /// Dtype.
    pub dtype: String,
    /// The configuration.
    pub config: TrainConfig,
    /// Epochs completed.
    pub epochs_completed: usize,
    /// The metrics.
    #[serde(flatten)]
    pub metrics: Metrics,
    /// Wall time of each epoch.
    pub epoch_seconds: Vec<f64>,
    /// Training throughput of each epoch.
    pub train_samples_per_s: Vec<f64>,
    /// The data the run used: files, counts, subset seeds (train, then test).
    #[serde(default)]
    pub data: Vec<SplitRecord>,
}

/// Which data a split of a run (or an evaluation) really used: the files, how many images they
/// hold, how many were used and, for a sample, its seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitRecord {
    /// `train` or `test`.
    pub split: String,
    /// The files read.
    pub files: Vec<crate::data::SourceFile>,
    /// Images in the files.
    pub images_available: usize,
    /// Images used.
    pub images_used: usize,
    /// Seed of the class-balanced sample ([`balanced_subset`]); `None` when every image was used.
    pub subset_seed: Option<u64>,
}

impl SplitRecord {
    /// The record of `idx` drawn from `ds` with `seed`.
    pub fn new(split: &str, ds: &Dataset, idx: &[usize], seed: u64) -> Self {
        Self {
            split: split.into(),
            files: ds.sources.clone(),
            images_available: ds.n,
            images_used: idx.len(),
            subset_seed: (idx.len() < ds.n).then_some(seed),
        }
    }
}

impl std::fmt::Display for SplitRecord {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.subset_seed {
            Some(s) => write!(f, "{} split: {} of {} images (class-balanced sample, seed {s}) from", self.split, self.images_used, self.images_available)?,
            None => write!(f, "{} split: all {} images from", self.split, self.images_available)?,
        }
        for file in &self.files {
            write!(f, "\n  {file}")?;
        }
        Ok(())
    }
}

/// The schema of `metrics.json`.
pub const TRAIN_SCHEMA: &str = "qcreep.train/1";

/// The files of a run folder.
#[derive(Debug, Clone)]
pub struct RunFiles {
    /// `DIR/checkpoint.npz`.
    pub checkpoint: PathBuf,
    /// `DIR/metrics.json`.
    pub metrics: PathBuf,
}

impl RunFiles {
    /// The files in `dir`.
    pub fn new(dir: &Path) -> Self {
        Self { checkpoint: dir.join("checkpoint.npz"), metrics: dir.join("metrics.json") }
    }
}
