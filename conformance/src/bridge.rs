//! Moving parameters and arrays between the reference (ndarray, float64) and the Burn side.
use qcreep_backends::PrecisionExt;
use qcreep_backends::complex::CTensor;
use qcreep_params::state::{HostArray, StateDict};
use qcreep_backends::Precision;
use qcreep_reference::model::{Param, Params};
use qcreep_reference::C64;
use burn::tensor::{Device, Tensor, TensorData};
use ndarray::{Array2, ArrayD, IxDyn};

/// Reference parameters → host state dict.
pub fn to_state(p: &Params) -> StateDict {
    p.iter()
        .map(|(k, v)| {
            let shape = v.re.shape().to_vec();
            (k.clone(), HostArray { shape, re: v.re.iter().copied().collect(), im: v.im.as_ref().map(|a| a.iter().copied().collect()) })
        })
        .collect()
}

/// Host state dict → reference parameters.
pub fn from_state(sd: &StateDict) -> Params {
    sd.iter()
        .map(|(k, v)| {
            let arr = |x: &Vec<f64>| ArrayD::from_shape_vec(IxDyn(&v.shape), x.clone()).expect("validated shape");
            (k.clone(), Param { re: arr(&v.re), im: v.im.as_ref().map(arr) })
        })
        .collect()
}

/// Host values of a tensor.
pub fn host<const D: usize>(t: &Tensor<D>) -> Vec<f64> {
    t.to_data().iter::<f64>().collect()
}

/// A tensor from host values.
pub fn tensor<const D: usize>(v: Vec<f64>, shape: [usize; D], device: &Device, p: Precision) -> Tensor<D> {
    Tensor::from_data(TensorData::new(v, shape.to_vec()), (device, p.dtype()))
}

/// A batch of one complex matrix on the device.
pub fn cmat(a: &Array2<C64>, device: &Device, p: Precision) -> CTensor<3> {
    let (r, c) = a.dim();
    CTensor::new(
        tensor(a.iter().map(|z| z.re).collect(), [1, r, c], device, p),
        tensor(a.iter().map(|z| z.im).collect(), [1, r, c], device, p),
    )
}

/// Back to host: the `i`-th matrix of a batch.
pub fn host_cmat(t: &CTensor<3>, i: usize) -> Array2<C64> {
    let [_, r, c] = t.re.dims();
    let re = host(&t.re);
    let im = host(&t.im);
    Array2::from_shape_fn((r, c), |(a, b)| {
        let k = i * r * c + a * c + b;
        C64::new(re[k], im[k])
    })
}

/// The 2-norm of a sequence of magnitudes, scaled by the largest one first so that the squares
/// cannot overflow (values up to f64::MAX) or underflow (LAPACK's `dnrm2` idea).
pub fn norm2_scaled(v: impl Iterator<Item = f64> + Clone) -> f64 {
    let m = v.clone().fold(0.0, |m: f64, x| if x.is_nan() { f64::NAN } else { m.max(x.abs()) });
    if m == 0.0 || !m.is_finite() {
        return m;
    }
    m * v.map(|x| (x / m).powi(2)).sum::<f64>().sqrt()
}

/// `(max |a − b|, ‖a − b‖_F / ‖b‖_F)` for complex matrices (scaled norms).
pub fn err_c(a: &Array2<C64>, b: &Array2<C64>) -> (f64, f64) {
    let d = a - b;
    let max = d.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let fro = norm2_scaled(d.iter().map(|z| z.norm()));
    let nb = norm2_scaled(b.iter().map(|z| z.norm()));
    (max, fro / nb.max(f64::MIN_POSITIVE))
}

/// `(max |a − b|, ‖a − b‖₂ / ‖b‖₂)` for real vectors (scaled norms: no NaN from overflowing
/// squares when the values exceed ~1e154).
pub fn err_r(a: &[f64], b: &[f64]) -> (f64, f64) {
    assert_eq!(a.len(), b.len(), "compared arrays have the same length");
    let max = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, |m: f64, v| if v.is_nan() { f64::NAN } else { m.max(v) });
    let num = norm2_scaled(a.iter().zip(b).map(|(x, y)| x - y));
    let den = norm2_scaled(b.iter().copied());
    (max, num / den.max(f64::MIN_POSITIVE))
}

/// The deterministic generator of the cases (SplitMix64, shared with training's streams).
pub use qcreep_params::rng::SplitMix64 as Rng;

/// Round to the precision's grid.
pub fn round(x: f64, p: Precision) -> f64 {
    p.round(x)
}

/// Round every parameter to the precision's grid.
pub fn round_params(p: &mut Params, prec: Precision) {
    for v in p.values_mut() {
        v.re.mapv_inplace(|x| round(x, prec));
        if let Some(im) = v.im.as_mut() {
            im.mapv_inplace(|x| round(x, prec));
        }
    }
}
