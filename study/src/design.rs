//! The discrepancy study's design: the two anchors, the one-factor-at-a-time variants,
//! and the cells they expand to. This module decides *what* is trained; running the cells,
//! collecting and reporting are the study runner's job (not written yet).
//!
//! The factors are the real differences between the authors' PyTorch and JAX code (docs/spec.md §6):
//!
//! | factor | torch anchor | jax anchor |
//! |---|---|---|
//! | `param_dtype` | complex | real |
//! | `protocol` (batch, learning rate) | 200, 5e-4 | 1000, 5e-3 |
//! | `init` (random streams) | torch | jax |
//! | `train_acc` (when train accuracy is measured) | before the update | after |
//! | `convention` (an extra, not a torch/jax difference) | code | code |
//!
//! A variant flips exactly one factor of one anchor: to the other anchor's value, or, for
//! `convention` (the same in both), to `paper`. One further variant is not in the default set
//! ([`extra_variants`]): `jax+batch` trains the jax protocol at the batch the paper states (1000)
//! where the authors' JAX code used another (CIFAR-10: 500, docs/spec.md §6); it acts only in a
//! design with [`Design::authors_batch`] and only on CIFAR-10. Epochs are the study's, not the protocol's, so
//! that every cell of a study trains for the same number of epochs.
//!
//! A cell is `(dataset, level, variant, seed)`; its identity string is stable and names every
//! field, and a cell's training configuration is a pure function of it (deterministic cells).
//!
//! A design is a grid (datasets × levels × variants × seeds) followed by any number of further
//! [`Block`]s, each a grid of its own with the design's epochs and samples: the `first-epoch`
//! preset runs both anchors with 5 seeds on every dataset and the one-factor variants with 3 seeds
//! on Fashion-MNIST only. A cell that two blocks name is planned once, where it first appears.
use qcreep_backends::layers::Convention;
use qcreep_train::{AccTiming, Init, ParamDtype, Protocol, TrainConfig};
use serde::{Deserialize, Serialize};

/// The factors, in report order.
pub const FACTORS: [&str; 5] = ["param_dtype", "protocol", "init", "train_acc", "convention"];

/// One value of every factor.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Setting {
    /// Real or complex quantum parameters.
    pub param_dtype: ParamDtype,
    /// Batch and learning rate of this protocol.
    pub protocol: Protocol,
    /// Initialisation stream.
    pub init: Init,
    /// When train accuracy is measured.
    pub train_acc: AccTiming,
    /// `code` or `paper`.
    #[serde(with = "qcreep_train::config::by_name")]
    pub convention: Convention,
    /// The jax protocol at the paper's stated batch (1000) even where the design takes the
    /// authors' code's ([`Design::authors_batch`]); `false` (absent) in every other variant.
    #[serde(default, skip_serializing_if = "is_false")]
    pub paper_batch: bool,
}

fn is_false(b: &bool) -> bool {
    !*b
}

impl Setting {
    /// The torch-faithful (`"torch"`) or jax-faithful (`"jax"`) anchor.
    pub fn anchor(name: &str) -> Option<Self> {
        match name {
            "torch" => Some(Self { param_dtype: ParamDtype::Complex, protocol: Protocol::Torch, init: Init::Torch, train_acc: AccTiming::Before, convention: Convention::Code, paper_batch: false }),
            "jax" => Some(Self { param_dtype: ParamDtype::Real, protocol: Protocol::Jax, init: Init::Jax, train_acc: AccTiming::After, convention: Convention::Code, paper_batch: false }),
            _ => None,
        }
    }

    /// This setting with `factor` flipped (module docs); `None` for an unknown factor.
    pub fn flipped(&self, factor: &str) -> Option<Self> {
        let mut s = self.clone();
        match factor {
            "param_dtype" => s.param_dtype = if s.param_dtype == ParamDtype::Real { ParamDtype::Complex } else { ParamDtype::Real },
            "protocol" => s.protocol = if s.protocol == Protocol::Torch { Protocol::Jax } else { Protocol::Torch },
            "init" => s.init = if s.init == Init::Torch { Init::Jax } else { Init::Torch },
            "train_acc" => s.train_acc = if s.train_acc == AccTiming::Before { AccTiming::After } else { AccTiming::Before },
            "convention" => s.convention = if s.convention == Convention::Code { Convention::Paper } else { Convention::Code },
            "batch" => s.paper_batch = !s.paper_batch,
            _ => return None,
        }
        Some(s)
    }
}

/// An anchor or a one-factor variant of one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Variant {
    /// `torch`, `jax`, or `<anchor>+<factor>` (e.g. `torch+param_dtype`).
    pub name: String,
    /// The anchor it comes from.
    pub anchor: String,
    /// The flipped factor (`None` for the anchor itself).
    pub factor: Option<String>,
    /// The factor values.
    pub setting: Setting,
}

/// Both anchors and every one-factor variant of each: `2 + 2·5 = 12`, anchors first.
pub fn variants() -> Vec<Variant> {
    let mut out = Vec::new();
    for a in ["torch", "jax"] {
        let base = Setting::anchor(a).expect("known anchor");
        out.push(Variant { name: a.into(), anchor: a.into(), factor: None, setting: base.clone() });
    }
    for a in ["torch", "jax"] {
        let base = Setting::anchor(a).expect("known anchor");
        for f in FACTORS {
            let setting = base.flipped(f).expect("known factor");
            out.push(Variant { name: format!("{a}+{f}"), anchor: a.into(), factor: Some(f.into()), setting });
        }
    }
    out
}

/// The variants outside the default set (module docs): `jax+batch`.
pub fn extra_variants() -> Vec<Variant> {
    let base = Setting::anchor("jax").expect("known anchor");
    vec![Variant { name: "jax+batch".into(), anchor: "jax".into(), factor: Some("batch".into()), setting: base.flipped("batch").expect("known factor") }]
}

/// [`variants`] then [`extra_variants`]: every name a design may list.
pub fn all_variants() -> Vec<Variant> {
    let mut v = variants();
    v.extend(extra_variants());
    v
}

/// The batch of the authors' JAX code where it differs from the paper's 1000: CIFAR-10's
/// notebook sets `BATCH_SIZE = 500` (docs/spec.md §6), and their CIFAR-10 logs match it.
pub fn authors_jax_batch(dataset: &str) -> Option<usize> {
    (dataset == "cifar10").then_some(500)
}

/// What a study trains, besides the variants.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Design {
    /// Datasets (`fashion-mnist`, `mnist`, `cifar10`).
    pub datasets: Vec<String>,
    /// Replacement levels.
    pub levels: Vec<u8>,
    /// Seeds (part of every cell's identity).
    pub seeds: Vec<u64>,
    /// Epochs of every cell (`None`: each protocol's own, torch 50 and jax 100).
    pub epochs: Option<usize>,
    /// Seeded class-balanced training sample size (`None`: all images).
    pub limit_train: Option<usize>,
    /// Seeded class-balanced test sample size (`None`: all images).
    pub limit_test: Option<usize>,
    /// Seed of those samples, the same for every cell (so every cell sees the same images).
    pub subset_seed: u64,
    /// The variants to run, by name (`None`: all of [`variants`], anchors included).
    #[serde(default)]
    pub variants: Option<Vec<String>>,
    /// Further grids after this one (module docs); empty for a plain grid.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub blocks: Vec<Block>,
    /// Train the jax protocol at the authors' code's batch where it differs from the paper's
    /// ([`authors_jax_batch`]: CIFAR-10 at 500); `false` (absent): the paper's 1000 everywhere.
    #[serde(default, skip_serializing_if = "is_false")]
    pub authors_batch: bool,
}

/// A further grid of cells of a [`Design`]: its own datasets, levels, variants and seeds, the
/// design's epochs and samples.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Block {
    /// Datasets.
    pub datasets: Vec<String>,
    /// Levels.
    pub levels: Vec<u8>,
    /// Variants by name ([`variants`]).
    pub variants: Vec<String>,
    /// Seeds.
    pub seeds: Vec<u64>,
}

/// One training run of a study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Position in the plan (`--cell N`).
    pub index: usize,
    /// Stable identity: `<dataset>/level<L>/<variant>/seed<S>`.
    pub id: String,
    /// Dataset.
    pub dataset: String,
    /// Level.
    pub level: u8,
    /// The variant.
    pub variant: Variant,
    /// Seed of the initialisation and the shuffles.
    pub seed: u64,
}

/// The grid's block followed by [`Design::blocks`].
pub fn blocks(d: &Design) -> Vec<Block> {
    let names = d.variants.clone().unwrap_or_else(|| variants().into_iter().map(|v| v.name).collect());
    let mut out = vec![Block { datasets: d.datasets.clone(), levels: d.levels.clone(), variants: names, seeds: d.seeds.clone() }];
    out.extend(d.blocks.iter().cloned());
    out
}

/// Every cell, in a fixed order: block by block (the grid first), and within a block dataset,
/// level, variant (in [`variants`] order), seed. A cell already planned is not planned again.
pub fn plan(d: &Design) -> Vec<Cell> {
    let mut out: Vec<Cell> = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    for b in blocks(d) {
        let vs: Vec<Variant> = all_variants().into_iter().filter(|v| b.variants.contains(&v.name)).collect();
        for ds in &b.datasets {
            for &level in &b.levels {
                for v in &vs {
                    for &seed in &b.seeds {
                        let id = format!("{ds}/level{level}/{}/seed{seed}", v.name);
                        if seen.insert(id.clone()) {
                            out.push(Cell { index: out.len(), id, dataset: ds.clone(), level, variant: v.clone(), seed });
                        }
                    }
                }
            }
        }
    }
    out
}

/// The training configuration of a cell: the protocol's batch and learning rate (the jax batch
/// the authors' code's where [`Design::authors_batch`] says so and the variant does not flip
/// `batch`), the design's epochs and subsets, the variant's factors, the cell's seed; flex f32
/// and the default primitives.
pub fn config(d: &Design, c: &Cell) -> TrainConfig {
    let s = &c.variant.setting;
    let mut cfg = TrainConfig::new(&c.dataset, c.level, s.protocol);
    cfg.epochs = d.epochs.unwrap_or(cfg.epochs);
    cfg.seed = c.seed;
    cfg.param_dtype = s.param_dtype;
    cfg.init = s.init;
    cfg.train_acc = s.train_acc;
    cfg.convention = s.convention;
    cfg.limit_train = d.limit_train;
    cfg.limit_test = d.limit_test;
    cfg.subset_seed = Some(d.subset_seed);
    if d.authors_batch && s.protocol == Protocol::Jax && !s.paper_batch {
        if let Some(b) = authors_jax_batch(&c.dataset) {
            cfg.batch = b;
        }
    }
    cfg
}
