//! Training (docs/spec.md §6): Adam with β = (0.9, 0.999), ε = 1e-8 under the paper's two protocols,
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
use crate::TrainError;
use crate::adam::Adam;
use crate::config::{AccTiming, TrainConfig};
use crate::evaluate::{batch_tensor, evaluate, evaluate_host, host_images};
use qcreep_params::init::init_params;
use crate::metrics::Metrics;
use qcreep_backends::{Precision, PrecisionExt};
use qcreep_backends::device::host;
use qcreep_backends::loss::correct;
use qcreep_backends::hostaffine::HostModel;
use qcreep_backends::model::{HybridNet, ModelOptions};
use qcreep_data::datasets::Dataset;
use qcreep_data::npz::{NpyArray, NpyData, read_npz, write_npz};
use qcreep_params::rng::{SplitMix64, mix};
use qcreep_params::state::{HostArray, StateDict, infer_level, validate};
use burn::tensor::{Device, Tensor};
use std::collections::BTreeMap;
use std::path::Path;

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
    /// At level 2, the readout of the last epoch's test evaluation ([`crate::readout`]).
    pub readout: Option<crate::readout::Readout>,
    device: Device,
    precision: Precision,
    opts: ModelOptions,
}

impl Trainer {
    /// A fresh run with initial parameters for `c` input channels on `device` (already probed).
    pub fn new(cfg: TrainConfig, c: usize, device: Device) -> Result<Self, TrainError> {
        cfg.validate()?;
        let precision = Precision::parse(&cfg.dtype)?;
        if !device.supports_dtype(precision.dtype()) {
            return Err(qcreep_backends::BackendError::DtypeUnsupported { dtype: precision.name() }.into());
        }
        let mut params = init_params(cfg.level, c, cfg.param_dtype, cfg.init, cfg.seed, precision);
        if cfg.readout_scale {
            // s = 1: the run starts as the authors' model and learns the scale (the init streams
            // of every other parameter are untouched, so it pairs with the run without it).
            params.insert(qcreep_params::state::READOUT_SCALE.into(), HostArray::real(vec![1], vec![1.0]));
        }
        let opts = ModelOptions { convention: cfg.convention, prims: cfg.primitives() };
        Ok(Self { adam: Adam::new(&params), params, epoch: 0, metrics: Metrics::default(), readout: None, precision, opts, device, cfg })
    }

    /// The model with the current parameters on the plain (non-autodiff) device.
    pub fn model(&self) -> Result<HybridNet, TrainError> {
        self.model_on(&self.device)
    }

    /// The drift measures of the current parameters ([`crate::drift`]), `psi_norm` over the
    /// images `idx` of `ds` (one batch: the caller picks it).
    pub fn drift(&self, ds: &Dataset, idx: &[usize]) -> Result<crate::drift::Drift, TrainError> {
        let m = self.model()?;
        Ok(crate::drift::drift(&m, batch_tensor(ds, idx, &self.device, self.precision)))
    }

    /// The training order of epoch `e` (0-based) over `n` samples: a function of `(seed, e)` only.
    pub fn order(&self, e: usize, n: usize) -> Vec<usize> {
        SplitMix64(mix(self.cfg.seed ^ 0xE90C_4A1D_3B7F_2E65).wrapping_add(e as u64)).permutation(n)
    }

    /// Train one epoch and score the test set; appends to [`Trainer::metrics`].
    pub fn run_epoch(&mut self, train: &Dataset, test: &Dataset, progress: &mut dyn FnMut(&Progress)) -> Result<(), TrainError> {
        let e = self.epoch;
        let subset = self.cfg.train_subset(train);
        let n = subset.len();
        let order: Vec<usize> = self.order(e, n).into_iter().map(|j| subset[j]).collect();
        let steps = n.div_ceil(self.cfg.batch);
        let (mut sum_loss, mut sum_acc) = (0.0, 0.0);
        let start = std::time::Instant::now();
        for (s, idx) in order.chunks(self.cfg.batch).enumerate() {
            let labels: Vec<usize> = idx.iter().map(|&i| train.labels[i] as usize).collect();
            let (loss, logits) = self.step(train, idx, &labels, (e, s))?;
            let acc = match self.cfg.train_acc {
                AccTiming::Before => correct(&logits, &labels),
                AccTiming::After => {
                    let after = match self.host_model([train.c, 32, 32]) {
                        Some(m) => m.logits(&host_images(train, idx)),
                        None => host(&self.model()?.forward(batch_tensor(train, idx, &self.device, self.precision))),
                    };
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
        let (test_idx, test_batch) = (self.cfg.test_subset(test), self.cfg.batch.clamp(1, 500));
        let ev = match self.host_model([test.c, 32, 32]) {
            Some(m) => evaluate_host(&m, test, &test_idx, test_batch, &mut |_, _, _| {}),
            None => evaluate(&self.model()?, test, &test_idx, test_batch, &self.device, self.precision, &mut |_, _, _| {}),
        }
        .map_err(|err| TrainError::Fault { epoch: e + 1, step: steps, what: format!("test evaluation: {err}") })?;
        self.metrics.train_losses.push(sum_loss / steps as f64);
        self.metrics.train_accs.push(sum_acc / steps as f64);
        self.metrics.test_losses.push(ev.loss);
        self.metrics.test_accs.push(ev.accuracy);
        self.readout = ev.readout;
        self.epoch += 1;
        Ok(())
    }

    /// One training step on the images `idx` of `ds`: forward, loss and seed on the host,
    /// backward, Adam. Returns the loss and the host logits (before the update). `at` is
    /// `(epoch, step)`, 0-based, for the fault message.
    ///
    /// Levels 0 and 1 with real parameters take the whole step on the host from the host
    /// parameters ([`Trainer::host_model`]; `HybridNet::loss_and_grads` would take the same path
    /// after building the model on the device and reading its parameters back), and the images
    /// never go to the device. Otherwise the batch goes to the autodiff device and
    /// `HybridNet::loss_and_grads` runs there.
    pub fn step(&mut self, ds: &Dataset, idx: &[usize], labels: &[usize], at: (usize, usize)) -> Result<(f64, Vec<f64>), TrainError> {
        let (e, s) = at;
        let ad = self.device.clone().autodiff();
        let (loss, logits, g) = match self.host_model([ds.c, 32, 32]) {
            Some(m) => m.loss_and_grads(&host_images(ds, idx), labels),
            None => self.model_on(&ad)?.loss_and_grads(batch_tensor(ds, idx, &ad, self.precision), labels, self.precision),
        };
        if !loss.is_finite() {
            // The fault's layer-by-layer trace runs on the device either way (a rare path).
            let model = self.model_on(&ad)?;
            return Err(self.fault(e, s, &model, batch_tensor(ds, idx, &ad, self.precision), format!("loss is {loss}")));
        }
        if let Some((k, i)) = first_non_finite(&g) {
            return Err(TrainError::Fault { epoch: e + 1, step: s + 1, what: format!("gradient of {k} is non-finite at flat index {i}") });
        }
        self.adam.step(&mut self.params, &g, &self.cfg, self.precision);
        if let Some((k, i)) = first_non_finite(&self.params) {
            return Err(TrainError::Fault { epoch: e + 1, step: s + 1, what: format!("parameter {k} became non-finite at flat index {i} after the update") });
        }
        Ok((loss, logits))
    }

    /// The model with the current parameters on `device`.
    fn model_on(&self, device: &Device) -> Result<HybridNet, TrainError> {
        Ok(HybridNet::from_state(self.cfg.level, &self.params, device, self.precision, &self.opts)?)
    }

    /// The current parameters as the host model of levels 0 and 1 for images `(C, H, W)`, where
    /// the configuration takes that path (`Primitives::affine_on_host`: `--conv collapsed`, and
    /// at level 1 an exponential taken on the host) and the parameters are real; `None`
    /// otherwise.
    pub fn host_model(&self, image: [usize; 3]) -> Option<HostModel> {
        if self.opts.prims.affine_on_host(self.cfg.level) { HostModel::new(self.cfg.level, &self.params, image, self.precision) } else { None }
    }

    /// Name the first layer whose output is non-finite.
    fn fault(&self, e: usize, s: usize, model: &HybridNet, x: Tensor<4>, why: String) -> TrainError {
        let (_, acts) = model.forward_traced(x);
        let layer = acts
            .iter()
            .find(|(_, a)| a.to_data().iter::<f64>().any(|v| !v.is_finite()))
            .map(|(k, _)| format!("first non-finite output: {k}"))
            .unwrap_or_else(|| "every layer's output is finite: the logits overflow the softmax".into());
        let params = first_non_finite(&self.params).map(|(k, i)| format!("; parameter {k} non-finite at {i}")).unwrap_or_default();
        TrainError::Fault { epoch: e + 1, step: s + 1, what: format!("{why} ({layer}{params})") }
    }

    /// Write the checkpoint (atomically).
    pub fn save(&self, path: &Path) -> Result<(), TrainError> {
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
        Ok(write_npz(path, &a)?)
    }

    /// Restore parameters, optimiser, epoch and metrics from a checkpoint written by
    /// [`Trainer::save`] for the same configuration.
    pub fn load(&mut self, path: &Path) -> Result<(), TrainError> {
        let (params, adam, epoch, metrics) = read_checkpoint(path, Some(self.cfg.level))?;
        let bad = |what: String| TrainError::format(path.display(), what);
        if let Some(k) = params.keys().filter(|k| !self.params.contains_key(*k)).chain(self.params.keys().filter(|k| !params.contains_key(*k))).next() {
            return Err(bad(format!("{k}: in one of the checkpoint and this run but not the other (--readout-scale differs?)")));
        }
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
pub fn read_checkpoint(path: &Path, level: Option<u8>) -> Result<(StateDict, Adam, usize, Metrics), TrainError> {
    let arrays = read_npz(path)?;
    let bad = |what: String| TrainError::format(path.display(), what);
    let host = |k: &str, a: &NpyArray| a.clone().into_host().ok_or_else(|| bad(format!("{k}: expected a float array, found integers")));
    let int = |k: &str| -> Result<i64, TrainError> {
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
    let level = level.unwrap_or_else(|| infer_level(&params));
    validate(level, &params).map_err(|e| bad(e.to_string()))?;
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

