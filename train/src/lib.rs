//! # qcreep-train — training the HybridNet
//!
//! Adam under the paper's two protocols (docs/spec.md §6), per-epoch metrics under the authors' names, a
//! checkpoint each epoch and an exact resume, and the drift metrics of the discrepancy study. The
//! model is `qcreep-backends`; the datasets and the checkpoint's file format are `qcreep-data`; the
//! parameters and the random streams are `qcreep-params`.
//!
//! - [`config`]: [`TrainConfig`], [`Protocol`], [`AccTiming`] (and, from `qcreep-params`, the
//!   initialisation [`Init`], [`ParamDtype`] and [`init_params`]);
//! - [`adam`]: [`Adam`] on the host in float64;
//! - [`evaluate`]: loss, accuracy and per-class counts on a dataset ([`evaluate()`]);
//! - [`trainer`]: [`Trainer`] (steps, epochs, checkpoints, resume) and [`read_checkpoint`];
//! - [`metrics`]: [`Metrics`], `metrics.json` ([`MetricsFile`], `qcreep.train/1`), [`SplitRecord`],
//!   [`RunFiles`];
//! - [`drift`]: unitarity, Hermiticity and normalisation drift of a model;
//! - [`readout`]: the level-2 readout over a test set (logit spread, ‖ψ‖²) and the cross-entropy
//!   floor the state's norm puts under the loss.
#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod adam;
pub mod config;
pub mod drift;
pub mod error;
pub mod evaluate;
pub mod metrics;
pub mod readout;
pub mod temperature;
pub mod trainer;

pub use adam::Adam;
pub use config::{AccTiming, Protocol, TrainConfig};
pub use qcreep_params::init::{Init, ParamDtype, init_params};
pub use error::TrainError;
pub use evaluate::{EVALUATE_SCHEMA, EvaluateReport, Evaluation, Scored, batch_tensor, evaluate};
pub use metrics::{Metrics, MetricsFile, RunFiles, SplitRecord, TRAIN_SCHEMA};
pub use trainer::{Progress, Trainer, first_non_finite, read_checkpoint};
