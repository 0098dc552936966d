//! A whole training step (forward + backward + Adam) per level, as `qcreep bench step` runs it.
use super::{devices, full};
use criterion::{BenchmarkId, Criterion, criterion_group};
use qcreep_train::{Protocol, TrainConfig, Trainer};
use qcreep_bench::step::synthetic;

fn step(c: &mut Criterion) {
    let mut g = c.benchmark_group("train_step");
    g.sample_size(10);
    let batch = if full() { 200 } else { 2 };
    for (dev, device) in devices("train_step") {
        for level in 0..=2u8 {
            let mut cfg = TrainConfig::new("synthetic", level, Protocol::Torch);
            cfg.batch = batch;
            let mut t = Trainer::new(cfg, 1, device.clone()).expect("a valid configuration");
            let data = synthetic(batch, 0);
            let idx: Vec<usize> = (0..batch).collect();
            let labels: Vec<usize> = data.labels.iter().map(|&l| l as usize).collect();
            g.bench_function(BenchmarkId::new(dev.as_str(), format!("level{level}/b{batch}")), |b| {
                // `step` reads loss and gradients back to the host: synchronised.
                b.iter(|| t.step(&data, &idx, &labels, (0, 0)).expect("a finite step").0)
            });
        }
    }
    g.finish();
}

criterion_group!(group, step);
