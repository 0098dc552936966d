//! Scoring a model on a dataset: loss, accuracy and per-class counts, in batches, and at level 2
//! the readout of the same pass ([`crate::readout`]).
use crate::TrainError;
use qcreep_backends::{Precision, PrecisionExt};
use qcreep_backends::device::host;
use qcreep_backends::loss::{argmax, cross_entropy_host};
use qcreep_backends::model::{Head, HybridNet};
use qcreep_data::datasets::Dataset;
use burn::tensor::{Device, Tensor, TensorData};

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
///
/// At level 2 the logits come from the head's final states, `readout(state(features))`, which is
/// what `HybridNet::forward` computes, so the states' norms for the readout cost nothing more.
pub fn evaluate(model: &HybridNet, ds: &Dataset, idx: &[usize], batch: usize, device: &Device, p: Precision, progress: &mut dyn FnMut(usize, usize, usize)) -> Result<Evaluation, TrainError> {
    let n = idx.len();
    let (mut loss, mut ok) = (0.0, 0usize);
    let mut per_class = [(0usize, 0usize); 10];
    let dru = match &model.head {
        Head::Dru(d) => Some(d),
        Head::Linear(_) => None,
    };
    let mut readout = dru.map(|d| crate::readout::ReadoutAcc::new(host(&d.bias_re.val())));
    for (c, chunk) in idx.chunks(batch.max(1)).enumerate() {
        let (lo, hi) = (c * batch.max(1), c * batch.max(1) + chunk.len());
        let x = batch_tensor(ds, chunk, device, p);
        let (logits, norms) = match dru {
            Some(d) => {
                let psi = d.state(model.features(x).flatten(1, 3));
                let norms = host(&psi.clone().norm_sqr().sum_dim(1));
                (host(&d.readout(psi)), norms)
            }
            None => (host(&model.forward(x)), Vec::new()),
        };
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

