//! One criterion group a file, and what they share.
pub mod dru;
pub mod embedding;
pub mod expm;
pub mod quanv;
pub mod step;

use qcreep_backends::PrecisionExt;
use burn::tensor::{Device, Tensor, TensorData};
use qcreep_backends::{DeviceName, Precision};

/// Full sizes under `cargo bench` (`--bench` on the command line), tiny ones in test mode.
pub fn full() -> bool {
    std::env::args().any(|a| a == "--bench")
}

/// Every compiled device that is present (an absent one is said loudly, then left out).
pub fn devices(group: &str) -> Vec<(DeviceName, Device)> {
    DeviceName::compiled_all()
        .into_iter()
        .filter_map(|n| match n.probe() {
            Ok(d) => Some((n, d)),
            Err(e) => {
                eprintln!("{group}: device {} absent, not benched: {e}", n.as_str());
                None
            }
        })
        .collect()
}

/// Uniform values in [−1, 1) on the device, f32.
pub fn uniform<const D: usize>(shape: [usize; D], seed: u64, device: &Device) -> Tensor<D> {
    let mut r = qcreep_params::rng::SplitMix64(seed);
    let n = shape.iter().product();
    let v: Vec<f64> = (0..n).map(|_| 2.0 * r.uniform() - 1.0).collect();
    Tensor::from_data(TensorData::new(v, shape), (device, Precision::F32.dtype()))
}

/// Synchronise: read one element back.
pub fn sync<const D: usize>(t: Tensor<D>) -> f64 {
    t.flatten::<1>(0, D - 1).slice([0..1]).into_data().iter::<f64>().next().unwrap_or(0.0)
}
