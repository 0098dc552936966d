//! Scoring a model on a dataset: loss, accuracy and per-class counts, in batches, and at level 2
//! the readout of the same pass ([`crate::readout`]); the `qcreep.evaluate/1` report of it.
//!
//! # `qcreep.evaluate/1` (written atomically by `qcreep evaluate --json FILE`)
//! ```text
//! { "schema": "qcreep.evaluate/1", "revision": str, "device": str, "dtype": "f32" | "f64",
//!   "params": str (the P.npz path), "level": 0 | 1 | 2,
//!   "dataset": str, "split": "train" | "test", "images": usize,
//!   "data": SplitRecord,                    // the files read, the sample and its seed
//!   "loss": f64, "accuracy": f64 (a fraction),
//!   "per_class_accuracy": [f64 | null; 10], // null: no image of that class in the sample
//!   "per_class_images": [usize; 10],
//!   "readout": ReadoutRecord | null }       // level 2: ‖ψ‖², the floor, the logits' spread
//! ```
use crate::TrainError;
use qcreep_backends::{Precision, PrecisionExt};
use qcreep_backends::device::host;
use qcreep_backends::loss::{argmax, cross_entropy_host};
use qcreep_backends::hostaffine::HostModel;
use qcreep_backends::model::{Head, HybridNet};
use qcreep_data::datasets::Dataset;
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

/// Schema tag of [`EvaluateReport`].
pub const EVALUATE_SCHEMA: &str = "qcreep.evaluate/1";

/// `qcreep evaluate --json`: an [`Evaluation`] with what was scored, where and how.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvaluateReport {
    /// `qcreep.evaluate/1`.
    pub schema: String,
    /// Git revision of the binary.
    pub revision: String,
    /// Device name.
    pub device: String,
    /// Dtype name.
    pub dtype: String,
    /// The parameters file.
    pub params: String,
    /// Replacement level.
    pub level: u8,
    /// Dataset name.
    pub dataset: String,
    /// `train` or `test`.
    pub split: String,
    /// Images scored.
    pub images: usize,
    /// The files read and the sample.
    pub data: crate::SplitRecord,
    /// Mean cross-entropy.
    pub loss: f64,
    /// Fraction correct.
    pub accuracy: f64,
    /// Per class; `None` for a class with no image in the sample.
    pub per_class_accuracy: [Option<f64>; 10],
    /// Images per class.
    pub per_class_images: [usize; 10],
    /// Level 2: the readout.
    pub readout: Option<crate::readout::Readout>,
}

/// What an evaluation was run on, for its report.
pub struct Scored<'a> {
    /// Device name.
    pub device: &'a str,
    /// Dtype name.
    pub dtype: &'a str,
    /// The parameters file.
    pub params: String,
    /// Replacement level.
    pub level: u8,
    /// Dataset name.
    pub dataset: &'a str,
    /// Split name.
    pub split: &'a str,
    /// The files read and the sample.
    pub data: crate::SplitRecord,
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
    /// At level 2, the readout of the same images ([`crate::readout`]); `None` below.
    pub readout: Option<crate::readout::Readout>,
}

impl Evaluation {
    /// The accuracy of each class; `None` for a class with no image in the sample.
    pub fn per_class_accuracy(&self) -> [Option<f64>; 10] {
        self.per_class.map(|(ok, all)| (all > 0).then(|| ok as f64 / all as f64))
    }

    /// The `qcreep.evaluate/1` report of this evaluation.
    pub fn report(&self, what: Scored<'_>) -> EvaluateReport {
        EvaluateReport {
            schema: EVALUATE_SCHEMA.into(),
            revision: qcreep_reports::revision(),
            device: what.device.into(),
            dtype: what.dtype.into(),
            params: what.params,
            level: what.level,
            dataset: what.dataset.into(),
            split: what.split.into(),
            images: self.n,
            data: what.data,
            loss: self.loss,
            accuracy: self.accuracy,
            per_class_accuracy: self.per_class_accuracy(),
            per_class_images: self.per_class.map(|(_, all)| all),
            readout: self.readout.clone(),
        }
    }
}

/// A batch of images as a tensor.
///
/// # Shapes
/// `idx.len()` images of `ds` → `(B, C, 32, 32)`.
pub fn batch_tensor(ds: &Dataset, idx: &[usize], device: &Device, p: Precision) -> Tensor<4> {
    Tensor::from_data(TensorData::new(host_images(ds, idx), [idx.len(), ds.c, 32, 32]), (device, p.dtype()))
}

/// The images `idx` of `ds` on the host, `(B, C·32·32)` row-major float64: the values
/// [`batch_tensor`] puts on the device (the dataset's float32, exact in either dtype).
pub fn host_images(ds: &Dataset, idx: &[usize]) -> Vec<f64> {
    let m = ds.c * 1024;
    let mut x = Vec::with_capacity(idx.len() * m);
    for &i in idx {
        x.extend(ds.images[i * m..(i + 1) * m].iter().map(|&v| v as f64));
    }
    x
}

/// Score the images `idx` of `ds` in batches; `progress(done, n, correct)` after each batch.
///
/// At level 2 the logits come from the head's final states, `readout(ψ_L)`, which is what
/// `HybridNet::forward` computes, so the states' norms for the readout cost nothing more; the
/// unitaries and the composed kernel are made once for the whole pass ([`HybridNet::frozen`]),
/// and with the default `eigh` embedding the features and the re-upload loop run on the host, as
/// in a training step's forward.
pub fn evaluate(model: &HybridNet, ds: &Dataset, idx: &[usize], batch: usize, device: &Device, p: Precision, progress: &mut dyn FnMut(usize, usize, usize)) -> Result<Evaluation, TrainError> {
    let dru = match &model.head {
        Head::Dru(d) => Some(d),
        Head::Linear(_) => None,
    };
    let readout = dru.map(|d| crate::readout::ReadoutAcc::new(host(&d.bias_re.val()), d.scale.as_ref().map(|s| host(&s.val())[0])));
    let frozen = model.frozen();
    score(ds, idx, batch, readout, progress, &mut |chunk| {
        let x = batch_tensor(ds, chunk, device, p);
        match (dru, &frozen) {
            (Some(d), Some(f)) => {
                let psi = model.states_frozen(f, x).expect("a level-2 model has states");
                let norms = host(&psi.clone().norm_sqr().sum_dim(1));
                (host(&d.readout(psi)), norms)
            }
            _ => (host(&model.forward(x)), Vec::new()),
        }
    })
}

/// The level-2 readout masses `p = z − b` (the head's logits less its biases, `(n, 10)` row-major)
/// of the images `idx`, by the same frozen pass as [`evaluate`]; `None` below level 2. The
/// temperature control ([`crate::temperature`]) refits a scale and biases on them.
pub fn readout_masses(model: &HybridNet, ds: &Dataset, idx: &[usize], batch: usize, device: &Device, p: Precision) -> Option<Vec<f64>> {
    let Head::Dru(d) = &model.head else { return None };
    let bias = host(&d.bias_re.val());
    let frozen = model.frozen()?;
    let mut out = Vec::with_capacity(idx.len() * bias.len());
    for chunk in idx.chunks(batch.max(1)) {
        let psi = model.states_frozen(&frozen, batch_tensor(ds, chunk, device, p))?;
        let z = host(&d.readout(psi));
        out.extend(z.chunks(bias.len()).flat_map(|row| row.iter().zip(&bias).map(|(z, b)| z - b).collect::<Vec<f64>>()));
    }
    Some(out)
}

/// [`evaluate`] of a level-0/1 model on the host ([`HostModel::logits`]: the affine map's logits
/// `X·U₀ᵀ + o`, `2·B·C·1024·10` FLOP a batch, float64), the images never on a device.
pub fn evaluate_host(model: &HostModel, ds: &Dataset, idx: &[usize], batch: usize, progress: &mut dyn FnMut(usize, usize, usize)) -> Result<Evaluation, TrainError> {
    score(ds, idx, batch, None, progress, &mut |chunk| (model.logits(&host_images(ds, chunk)), Vec::new()))
}

/// The loop of [`evaluate`]: `logits_of(chunk)` gives a batch's logits `(B, 10)` and, where there
/// is a readout, the states' squared norms `(B)`.
fn score(
    ds: &Dataset,
    idx: &[usize],
    batch: usize,
    mut readout: Option<crate::readout::ReadoutAcc>,
    progress: &mut dyn FnMut(usize, usize, usize),
    logits_of: &mut dyn FnMut(&[usize]) -> (Vec<f64>, Vec<f64>),
) -> Result<Evaluation, TrainError> {
    let n = idx.len();
    let (mut loss, mut ok) = (0.0, 0usize);
    let mut per_class = [(0usize, 0usize); 10];
    for (c, chunk) in idx.chunks(batch.max(1)).enumerate() {
        let (lo, hi) = (c * batch.max(1), c * batch.max(1) + chunk.len());
        let (logits, norms) = logits_of(chunk);
        let labels: Vec<usize> = chunk.iter().map(|&i| ds.labels[i] as usize).collect();
        let (l, _) = cross_entropy_host(&logits, &labels);
        if !l.is_finite() {
            return Err(TrainError::NonFiniteLoss { lo, hi, loss: l });
        }
        loss += l * (hi - lo) as f64;
        for (i, &y) in labels.iter().enumerate() {
            per_class[y].1 += 1;
            if argmax(&logits[i * 10..(i + 1) * 10]) == y {
                ok += 1;
                per_class[y].0 += 1;
            }
        }
        if let Some(r) = readout.as_mut() {
            r.add(&logits, &norms, &labels);
        }
        progress(hi, n, ok);
    }
    Ok(Evaluation { n, loss: loss / n.max(1) as f64, accuracy: ok as f64 / n.max(1) as f64, per_class, readout: readout.map(crate::readout::ReadoutAcc::finish) })
}

