//! The criterion benches of qcreep: one `bench_main`, one group per file under `benchmarks/`,
//! `BenchmarkId::new(device, size)`, the device synchronised inside every timed closure (a host
//! read-back). `cargo bench -p qcreep-bench` times them at full size; `cargo test --workspace`
//! runs each once at a tiny size (criterion's test mode) so that the bench code cannot rot.
use criterion::criterion_main;

mod benchmarks;

criterion_main! {
    benchmarks::expm::group,
    benchmarks::embedding::group,
    benchmarks::quanv::group,
    benchmarks::dru::group,
    benchmarks::step::group,
}
