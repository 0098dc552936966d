//! The loss: the mean softmax cross-entropy of the logits, computed on the host in float64, and
//! its seed gradient `∂L/∂logits` for the device's backward. Keeping `exp` on the host keeps it off
//! the device (wgpu's f64 `exp` is wrong in Burn 0.22.1 on lavapipe); the device differentiates
//! `Σ seed ⊙ logits`, which has the same parameter gradients.
use crate::device::{Precision, PrecisionExt, host};
use burn::tensor::{Device, Tensor, TensorData};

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

/// The index of the first maximum of a row.
pub fn argmax(row: &[f64]) -> usize {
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

