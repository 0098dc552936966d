//! Criterion benches of the data embedding `exp(i s H)` (the level-2 hot path), per device
//! and batch size. One group, `BenchmarkId::new(device, batch)`, device synchronised inside the
//! timed closure.
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use burn::tensor::{Tensor, TensorData};
use qcreep_backends::expm::{DataEmbedding, ExpPrecision, TaylorRealEmbedding};
use qcreep_backends::{DeviceName, Precision};

fn data_embedding(c: &mut Criterion) {
    let mut g = c.benchmark_group("data_embedding");
    g.sample_size(10);
    for name in DeviceName::compiled_all() {
        let Ok(device) = name.probe() else {
            eprintln!("data_embedding: device {} absent, not benched", name.as_str());
            continue;
        };
        for batch in [1usize, 8] {
            let n = 128;
            let mut s = 1u64;
            let v: Vec<f64> = (0..batch * n * n)
                .map(|_| {
                    s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
                })
                .collect();
            let h = Tensor::<3>::from_data(TensorData::new(v, [batch, n, n]), (&device, Precision::F32.dtype()));
            let h = (h.clone() + h.swap_dims(1, 2)).mul_scalar(0.5);
            let emb = TaylorRealEmbedding { precision: ExpPrecision::PromoteF64 };
            g.throughput(Throughput::Elements(batch as u64));
            g.bench_with_input(BenchmarkId::new(name.as_str(), batch), &h, |b, h| {
                b.iter(|| {
                    let w = emb.exp_i(h.clone(), 0.1);
                    // Synchronise: read one element back.
                    w.re.slice([0..1, 0..1, 0..1]).into_data()
                })
            });
        }
    }
    g.finish();
}

criterion_group!(bench_main, data_embedding);
criterion_main!(bench_main);
