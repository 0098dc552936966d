//! SU(4) and SU(128) exponentials `exp(iΣθG)` from 1.7·U(−1, 1) parameters: Taylor (f64 on the
//! device) and eigh (host Hermitian eigendecomposition), forward only; and the same with drifted
//! complex parameters, where eigh takes its general (non-normal) path: imaginary parts
//! 3e-3·U(−1, 1) (as training drifts them: the Newton refinement) and 0.3·U(−1, 1) (far from
//! normal: faer's general solver), `eigh-faer` beside them (faer's solver for every drifted
//! generator).
use super::{devices, full, sync, uniform};
use criterion::{BenchmarkId, Criterion, criterion_group};
use qcreep_backends::complex::CTensor;
use qcreep_backends::eigen::{EighExp, GeneralEig};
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
            let im = uniform([count, (1 << (2 * n)) - 1], 4, &device);
            let cases = [("", CTensor::from_real(re.clone())), (" drift 3e-3", CTensor::new(re.clone(), im.clone().mul_scalar(3e-3))), (" drift 0.3", CTensor::new(re, im.mul_scalar(0.3)))];
            for (label, theta) in cases {
                let a_gen = ButterflyWht.generator(theta, n).mul_i();
                let faer = EighExp { general: GeneralEig::Faer, ..EighExp::default() };
                let imps: [(&str, Box<dyn MatrixExp>); 3] = [("taylor", Box::new(TaylorExp { precision: ExpPrecision::PromoteF64 })), ("eigh", Box::new(EighExp::default())), ("eigh-faer", Box::new(faer))];
                for (name, e) in imps {
                    if name == "eigh-faer" && label.is_empty() {
                        continue; // the same Hermitian path as eigh
                    }
                    g.bench_with_input(BenchmarkId::new(format!("{}/{name}", dev.as_str()), format!("SU({})x{count}{label}", 1 << n)), &a_gen, |b, a| b.iter(|| sync(e.expm(a.clone()).re)));
                }
            }
        }
    }
    g.finish();
}

criterion_group!(group, expm);
