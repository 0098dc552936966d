//! `qcreep train` and `qcreep export`: argument handling, run folder, progress bar, files.
//! The training itself is `qcreep_train`.
use anyhow::{Result, anyhow, bail};
use indicatif::{ProgressBar, ProgressStyle};
use qcreep_data::npz::{NpyArray, Width, write_npz_as};
use qcreep_train::{MetricsFile, ParamDtype, Protocol, RunFiles, SplitRecord, TRAIN_SCHEMA, TrainConfig, Trainer, read_checkpoint};
use qcreep_backends::{DeviceName, Precision};
use qcreep_train::TrainError;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// `qcreep train` flags (docs/cli.md).
#[derive(clap::Args)]
pub struct TrainArgs {
    /// mnist, fashion-mnist or cifar10.
    #[arg(long)]
    dataset: String,
    /// Replacement level: 0, 1 or 2.
    #[arg(long)]
    level: u8,
    /// torch (batch 200, lr 5e-4, 50 epochs) or jax (batch 1000, lr 5e-3, 100 epochs).
    #[arg(long, value_enum)]
    protocol: ProtocolArg,
    #[arg(long)]
    epochs: Option<usize>,
    #[arg(long)]
    batch: Option<usize>,
    #[arg(long)]
    lr: Option<f64>,
    /// Adam ε (default 1e-8, as both of the authors' code bases).
    #[arg(long)]
    eps: Option<f64>,
    /// Seed of the initialisation and the shuffles.
    #[arg(long, default_value_t = qcreep_params::DEFAULT_SEED)]
    seed: u64,
    /// real or complex quantum parameters (default: real).
    #[arg(long, value_enum, default_value = "real")]
    param_dtype: ParamDtypeArg,
    /// Initialisation stream (default: the protocol's).
    #[arg(long, value_enum)]
    init: Option<ProtocolArg>,
    /// When train accuracy is measured: before or after the update (default: the protocol's).
    #[arg(long, value_enum)]
    train_acc: Option<TimingArg>,
    #[arg(long, value_enum, default_value = "code")]
    convention: crate::args::ConventionArg,
    /// A seeded, class-balanced sample of N training images (default: all).
    #[arg(long)]
    limit_train: Option<usize>,
    /// A seeded, class-balanced sample of N test images (default: all).
    #[arg(long)]
    limit_test: Option<usize>,
    /// Seed of the --limit-train / --limit-test samples (default: --seed).
    #[arg(long)]
    subset_seed: Option<u64>,
    #[arg(long, default_value = "flex", value_parser = crate::args::device)]
    device: DeviceName,
    #[command(flatten)]
    prims: crate::args::PrimitiveArgs,
    #[arg(long, default_value = "f32", value_parser = crate::args::dtype)]
    dtype: Precision,
    /// Dataset root (else $QCREEP_DATA, ./data, /usr/share/datasets).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Run folder: metrics.json, metrics.csv (its epochs as a table) and checkpoint.npz.
    #[arg(long, default_value = "runs/train")]
    out: PathBuf,
    /// Continue the run in --out from its last completed epoch.
    #[arg(long)]
    resume: bool,
    /// Level 2: train a learnable output scale s on the readout, z = s·p + b (from s = 1; the
    /// study's readout-scale control).
    #[arg(long)]
    readout_scale: bool,
    /// With --readout-scale: the scale's own Adam learning rate (else the protocol's lr, with
    /// which the scale can grow by only about lr a step).
    #[arg(long, value_name = "LR")]
    readout_scale_lr: Option<f64>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ProtocolArg {
    Torch,
    Jax,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ParamDtypeArg {
    Real,
    Complex,
}

impl From<ParamDtypeArg> for ParamDtype {
    fn from(d: ParamDtypeArg) -> Self {
        match d {
            ParamDtypeArg::Real => ParamDtype::Real,
            ParamDtypeArg::Complex => ParamDtype::Complex,
        }
    }
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum TimingArg {
    Before,
    After,
}

impl TrainArgs {
    fn config(&self) -> TrainConfig {
        let protocol = match self.protocol {
            ProtocolArg::Torch => Protocol::Torch,
            ProtocolArg::Jax => Protocol::Jax,
        };
        let mut c = TrainConfig::new(&self.dataset, self.level, protocol);
        c.epochs = self.epochs.unwrap_or(c.epochs);
        c.batch = self.batch.unwrap_or(c.batch);
        c.lr = self.lr.unwrap_or(c.lr);
        c.eps = self.eps.unwrap_or(c.eps);
        c.seed = self.seed;
        c.param_dtype = self.param_dtype.into();
        if let Some(i) = self.init {
            c.init = match i {
                ProtocolArg::Torch => qcreep_train::Init::Torch,
                ProtocolArg::Jax => qcreep_train::Init::Jax,
            };
        }
        if let Some(t) = self.train_acc {
            c.train_acc = match t {
                TimingArg::Before => qcreep_train::AccTiming::Before,
                TimingArg::After => qcreep_train::AccTiming::After,
            };
        }
        c.convention = self.convention.into();
        c.limit_train = self.limit_train;
        c.limit_test = self.limit_test;
        c.subset_seed = self.subset_seed;
        c.device = self.device.as_str().into();
        c.dtype = self.dtype.name().into();
        (c.embedding, c.expm, c.conv) = self.prims.options();
        c.readout_scale = self.readout_scale;
        c.readout_scale_lr = self.readout_scale_lr;
        c
    }
}

/// The first field where two configurations differ (ignoring `epochs`, which may grow).
fn config_difference(a: &TrainConfig, b: &TrainConfig) -> Option<String> {
    let (mut a, mut b) = (serde_json::to_value(a).ok()?, serde_json::to_value(b).ok()?);
    for v in [&mut a, &mut b] {
        v.as_object_mut()?.remove("epochs");
    }
    let (a, b) = (a.as_object()?, b.as_object()?);
    // Both ways: a field written only where it is set (`readout_scale`) is absent from the other.
    let absent = serde_json::Value::Bool(false);
    a.keys().chain(b.keys()).find(|k| a.get(*k).unwrap_or(&absent) != b.get(*k).unwrap_or(&absent)).map(|k| format!("{k}: the run has {}, the command asks for {}", a.get(k).unwrap_or(&absent), b.get(k).unwrap_or(&absent)))
}

pub fn train(args: TrainArgs) -> Result<ExitCode> {
    let cfg = args.config();
    cfg.validate()?;
    let name = DeviceName::parse(&cfg.device)?;
    let files = RunFiles::new(&args.out);
    std::fs::create_dir_all(&args.out).map_err(|e| anyhow!("--out {}: {e}", args.out.display()))?;
    qcreep_reports::check_writable(&files.metrics)?;
    let has_run = files.checkpoint.exists() || files.metrics.exists();
    if has_run && !args.resume {
        bail!("{}: already holds a run (metrics.json / checkpoint.npz); pass --resume to continue it or choose another --out", args.out.display());
    }
    let previous: Option<MetricsFile> = if args.resume && files.metrics.exists() {
        let text = std::fs::read_to_string(&files.metrics).map_err(|e| anyhow!("{}: {e}", files.metrics.display()))?;
        let m: MetricsFile = serde_json::from_str(&text).map_err(|e| anyhow!("{}: not a qcreep.train/1 metrics file: {e}", files.metrics.display()))?;
        if m.schema != TRAIN_SCHEMA {
            bail!("{}: schema: expected {TRAIN_SCHEMA}, found {}", files.metrics.display(), m.schema);
        }
        if let Some(d) = config_difference(&m.config, &cfg) {
            bail!("{}: --resume with a different configuration ({d})", files.metrics.display());
        }
        Some(m)
    } else {
        None
    };
    let loading = std::time::Instant::now();
    let train_ds = qcreep_data::datasets::load(&cfg.dataset, "train", args.data.as_deref())?;
    let test_ds = qcreep_data::datasets::load(&cfg.dataset, "test", args.data.as_deref())?;
    let load_s = loading.elapsed().as_secs_f64();
    let device = name.probe()?;
    let mut t = Trainer::new(cfg.clone(), train_ds.c, device)?;
    let (mut seconds, mut rates, mut readouts) = (Vec::new(), Vec::new(), Vec::new());
    if args.resume && files.checkpoint.exists() {
        t.load(&files.checkpoint)?;
        if let Some(m) = &previous {
            seconds = m.epoch_seconds.iter().copied().take(t.epoch).collect();
            rates = m.train_samples_per_s.iter().copied().take(t.epoch).collect();
            readouts = m.test_readouts.iter().take(t.epoch).cloned().collect();
        }
        eprintln!("resuming {} at epoch {} of {}", args.out.display(), t.epoch + 1, cfg.epochs);
    } else if args.resume {
        eprintln!("{}: no checkpoint yet, starting from epoch 1", args.out.display());
    }
    let train_idx = cfg.train_subset(&train_ds);
    let test_idx = cfg.test_subset(&test_ds);
    let data = vec![
        SplitRecord::new("train", &train_ds, &train_idx, cfg.subset_seed()),
        SplitRecord::new("test", &test_ds, &test_idx, cfg.subset_seed()),
    ];
    for d in &data {
        eprintln!("{d}");
    }
    eprintln!(
        "training level {} on {} ({} train / {} test images; {} images read in {load_s:.2} s) on {}:{}, protocol {:?}: batch {}, lr {}, {} epochs",
        cfg.level,
        cfg.dataset,
        train_idx.len(),
        test_idx.len(),
        train_ds.n + test_ds.n,
        cfg.device,
        cfg.dtype,
        cfg.protocol,
        cfg.batch,
        cfg.lr,
        cfg.epochs
    );
    let bar = ProgressBar::new(0);
    bar.set_style(ProgressStyle::with_template("epoch {prefix} [{bar:30}] {pos}/{len} steps  {msg}").expect("template").progress_chars("=> "));
    while t.epoch < cfg.epochs {
        let start = std::time::Instant::now();
        let mut rate = 0.0;
        bar.reset();
        let r = t.run_epoch(&train_ds, &test_ds, &mut |p| {
            bar.set_length(p.steps as u64);
            bar.set_prefix(format!("{}/{}", p.epoch, p.epochs));
            bar.set_position(p.step as u64);
            bar.set_message(format!("loss {:.4}  acc {:.2}%  {:.0} samples/s", p.loss, 100.0 * p.acc, p.samples_per_s));
            rate = p.samples_per_s;
        });
        if let Err(e) = r {
            bar.abandon();
            let kept = if files.checkpoint.exists() { format!("last good checkpoint kept: {} (epoch {})", files.checkpoint.display(), t.epoch) } else { "no checkpoint had been written yet".into() };
            eprintln!("qcreep: error: {e}; {kept}");
            return Ok(ExitCode::from(if matches!(e, TrainError::Fault { .. }) { 1 } else { 2 }));
        }
        seconds.push(start.elapsed().as_secs_f64());
        rates.push(rate);
        readouts.extend(t.readout.clone());
        t.save(&files.checkpoint)?;
        let m = MetricsFile {
            schema: TRAIN_SCHEMA.into(),
            revision: qcreep_reports::revision(),
            device: cfg.device.clone(),
            dtype: cfg.dtype.clone(),
            config: cfg.clone(),
            epochs_completed: t.epoch,
            metrics: t.metrics.clone(),
            epoch_seconds: seconds.clone(),
            train_samples_per_s: rates.clone(),
            data: data.clone(),
            test_readouts: readouts.clone(),
        };
        qcreep_reports::write_json(&files.metrics, &m)?;
        qcreep_reports::write_atomic(&files.metrics_csv, m.epochs_csv().render().as_bytes())?;
        let e = t.epoch - 1;
        let scale = t.readout.as_ref().and_then(|r| r.scale).map(|s| format!(" | readout scale {s:.4}")).unwrap_or_default();
        bar.suspend(|| {
            eprintln!(
                "epoch {}/{}: train loss {:.4} acc {:.2}% | test loss {:.4} acc {:.2}%{scale} | {:.1}s, {rate:.0} samples/s",
                t.epoch,
                cfg.epochs,
                t.metrics.train_losses[e],
                100.0 * t.metrics.train_accs[e],
                t.metrics.test_losses[e],
                100.0 * t.metrics.test_accs[e],
                seconds[e]
            )
        });
    }
    bar.finish_and_clear();
    println!("{}: {} epochs, final test accuracy {:.2}%", files.metrics.display(), t.epoch, 100.0 * t.metrics.test_accs.last().copied().unwrap_or(f64::NAN));
    Ok(ExitCode::SUCCESS)
}

/// `qcreep export`: the parameters of a training checkpoint in the P.npz layout (the authors'
/// PyTorch `state_dict` names), float32/complex64 by default as PyTorch holds them.
pub fn export(checkpoint: &Path, out: &Path, dtype: Precision) -> Result<ExitCode> {
    qcreep_reports::check_writable(out)?;
    let path = if checkpoint.is_dir() { RunFiles::new(checkpoint).checkpoint } else { checkpoint.to_path_buf() };
    let width = match dtype {
        Precision::F32 => Width::F32,
        Precision::F64 => Width::F64,
    };
    let dtype = dtype.name();
    let (params, _, epoch, _) = read_checkpoint(&path, None)?;
    if params.contains_key(qcreep_params::state::READOUT_SCALE) {
        bail!("{}: the model has a readout scale ({}, trained with --readout-scale), which the authors' PyTorch model and its state_dict layout do not have; nothing written", path.display(), qcreep_params::state::READOUT_SCALE);
    }
    let level = qcreep_params::state::infer_level(&params);
    let arrays: BTreeMap<String, NpyArray> = params.into_iter().map(|(k, a)| (k, a.into())).collect();
    write_npz_as(out, &arrays, width)?;
    eprintln!("{}: level {level}, epoch {epoch}, {} parameters ({dtype})", out.display(), arrays.len());
    Ok(ExitCode::SUCCESS)
}
