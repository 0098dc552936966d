//! SU(4) and SU(128) exponentials `exp(iΣθG)` from N(0,1) parameters: Taylor (f64 on the device)
//! and eigh (host Hermitian eigendecomposition), forward only; and the same with drifted complex
//! parameters (imaginary parts 0.3·U(−1, 1)), where eigh takes its general (non-normal) path.
use super::{devices, full, sync, uniform};
use criterion::{BenchmarkId, Criterion, criterion_group};
use qcreep_backends::complex::CTensor;
use qcreep_backends::eigen::EighExp;
use qcreep_backends::expm::TaylorExp;
use qcreep_backends::primitives::{ExpPrecision, MatrixExp};
use qcreep_backends::pauli::{ButterflyWht, PauliTransform};

fn expm(c: &mut Criterion) {
    let mut g = c.benchmark_group("expm");
    g.sample_size(10);
    let sizes: Vec<(usize, usize)> = if full() { vec![(2, 544), (7, 10)] } else { vec![(2, 4), (7, 1)] };
    for (dev, device) in devices("expm") {
        for &(n, count) in &sizes {
            let re = uniform([count, (1 << (2 * n)) - 1], 3, &device).mul_scalar(1.7);
            let im = uniform([count, (1 << (2 * n)) - 1], 4, &device).mul_scalar(0.3);
            for (label, theta) in [("", CTensor::from_real(re.clone())), (" drifted", CTensor::new(re, im))] {
                let a_gen = ButterflyWht.generator(theta, n).mul_i();
                let imps: [(&str, Box<dyn MatrixExp>); 2] = [("taylor", Box::new(TaylorExp { precision: ExpPrecision::PromoteF64 })), ("eigh", Box::new(EighExp::default()))];
                for (name, e) in imps {
                    g.bench_with_input(BenchmarkId::new(format!("{}/{name}", dev.as_str()), format!("SU({})x{count}{label}", 1 << n)), &a_gen, |b, a| b.iter(|| sync(e.expm(a.clone()).re)));
                }
            }
        }
    }
    g.finish();
}

criterion_group!(group, expm);
