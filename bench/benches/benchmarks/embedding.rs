//! The data embedding `exp(i s H)` of DataReUploadingLinear (H 128×128 real symmetric, s = 0.1),
//! each implementation: formed `W` by Taylor, formed `W` by eigh, and eigh applied to a state
//! without forming `W` (what the model does).
use super::{devices, full, sync, uniform};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group};
use burn::tensor::Tensor;
use qcreep_backends::complex::CTensor;
use qcreep_backends::eigen::EighEmbedding;
use qcreep_backends::expm::TaylorRealEmbedding;
use qcreep_backends::primitives::{DataEmbedding, ExpPrecision};

fn embedding(c: &mut Criterion) {
    let mut g = c.benchmark_group("data_embedding");
    g.sample_size(10);
    let batches: Vec<usize> = if full() { vec![1, 8, 200] } else { vec![1] };
    for (dev, device) in devices("data_embedding") {
        for &b in &batches {
            let m = uniform([b, 128, 128], 5, &device);
            let h = (m.clone() + m.swap_dims(1, 2)).mul_scalar(0.5);
            g.throughput(Throughput::Elements(b as u64));
            if b <= 8 {
                let t = TaylorRealEmbedding { precision: ExpPrecision::PromoteF64 };
                g.bench_with_input(BenchmarkId::new(format!("{}/taylor", dev.as_str()), b), &h, |bn, h| bn.iter(|| sync(t.exp_i(h.clone(), 0.1).re)));
            }
            g.bench_with_input(BenchmarkId::new(format!("{}/eigh-dense", dev.as_str()), b), &h, |bn, h| bn.iter(|| sync(EighEmbedding.exp_i(h.clone(), 0.1).re)));
            let psi = CTensor::from_real(Tensor::<3>::ones([b, 128, 1], (&device, h.dtype())));
            g.bench_with_input(BenchmarkId::new(format!("{}/eigh-apply", dev.as_str()), b), &h, |bn, h| {
                bn.iter(|| sync(EighEmbedding.embed(h.clone(), 0.1).apply(psi.clone()).re))
            });
        }
    }
    g.finish();
}

criterion_group!(group, embedding);
