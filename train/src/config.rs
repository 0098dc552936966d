//! The training configuration (docs/spec.md §6): the paper's two protocols, the initialisation streams, the
//! parameter dtype, when the train accuracy is read, and every knob of a run, with its checks.
use crate::TrainError;
use qcreep_backends::Precision;
use qcreep_params::init::{Init, ParamDtype};
use qcreep_backends::layers::{ConvPath, Convention, DEFAULT_CONV, DEFAULT_EMBEDDING, DEFAULT_EXPM, Embedding, Expm, Primitives};
use qcreep_data::datasets::{Dataset, balanced_subset};
use qcreep_params::ParamsError;
use serde::{Deserialize, Serialize};

/// The training protocols of the paper's two code bases (docs/spec.md §6).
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
    #[serde(with = "by_name")]
    pub convention: Convention,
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
    /// Data embedding of the level-2 head.
    #[serde(default = "default_embedding", with = "by_name")]
    pub embedding: Embedding,
    /// SU(N) exponential.
    #[serde(default = "default_expm", with = "by_name")]
    pub expm: Expm,
    /// Convolution path.
    #[serde(default = "default_conv", with = "by_name")]
    pub conv: ConvPath,
    /// The readout-scale control (level 2 only): a learnable output scale `s` on the head's
    /// readout, `z = s·p + b`, starting at 1 and trained with the rest (`layers.3.scale`). Absent
    /// (false) in every file written before it existed and in the authors' model.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub readout_scale: bool,
    /// The readout scale's own Adam learning rate (with `readout_scale` only; `None`: the
    /// protocol's `lr`). Adam moves a parameter by about its learning rate a step whatever the
    /// gradient's size, so at the torch protocol's 5e-4 the scale can grow by only ~0.15 an
    /// epoch of 300 steps: the trained control's scale rose at that rate for all 50 epochs
    /// (`reports/study/readout-scale/`). A larger rate lets it reach its optimum within an epoch
    /// or two. Absent in every file written before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub readout_scale_lr: Option<f64>,
}

// Files written before these fields existed were trained with the defaults of their day, which
// are today's.
fn default_conv() -> ConvPath {
    DEFAULT_CONV
}

fn default_embedding() -> Embedding {
    DEFAULT_EMBEDDING
}

fn default_expm() -> Expm {
    DEFAULT_EXPM
}

/// Serde of an option enum by the name users type (`FromStr` and `Display`), so that
/// `metrics.json`, study files and cell records hold `"code"`, `"eigh-tensor"`, … as before the
/// fields were typed, and an unknown name is an error that lists the known ones.
pub mod by_name {
    use serde::{Deserialize, Deserializer, Serializer, de::Error};
    use std::fmt::Display;
    use std::str::FromStr;

    /// Write the option's name.
    pub fn serialize<T: Display, S: Serializer>(v: &T, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(v)
    }

    /// Read an option from its name.
    pub fn deserialize<'de, T, D>(d: D) -> Result<T, D::Error>
    where
        T: FromStr,
        T::Err: Display,
        D: Deserializer<'de>,
    {
        String::deserialize(d)?.parse().map_err(D::Error::custom)
    }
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
            seed: qcreep_params::DEFAULT_SEED,
            param_dtype: ParamDtype::Real,
            init: match protocol {
                Protocol::Torch => Init::Torch,
                Protocol::Jax => Init::Jax,
            },
            convention: Convention::Code,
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
            readout_scale: false,
            readout_scale_lr: None,
        }
    }

    /// The quantum primitives of the run.
    pub fn primitives(&self) -> Primitives {
        Primitives::new(self.embedding, self.expm, self.conv)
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
    pub fn validate(&self) -> Result<(), TrainError> {
        let bad = |field: &str, what: String| Err(TrainError::format(format!("--{field}"), what));
        if self.level > 2 {
            return Err(TrainError::Params(ParamsError::Level { level: self.level }));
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
        if self.readout_scale && self.level != 2 {
            return bad("readout-scale", format!("the readout scale is a level-2 head's (its readout of a normalised state); level {} has a linear head", self.level));
        }
        if let Some(lr) = self.readout_scale_lr {
            if !self.readout_scale {
                return bad("readout-scale-lr", "the readout scale's learning rate needs --readout-scale".into());
            }
            if !(lr.is_finite() && lr > 0.0) {
                return bad("readout-scale-lr", format!("expected a positive finite number, found {lr}"));
            }
        }
        Precision::parse(&self.dtype)?;
        Ok(())
    }
}

