//! The counted suite and the step bench as benchmark-tracker metrics
//! (`qcreep_reports::tracker`): `qcreep bench count --tracker FILE` and `bench step --tracker FILE`.
use crate::counted::CountsReport;
use crate::step::BenchReport;
use qcreep_reports::tracker::Metric;

/// One metric a workload: its instruction count, with the revision and the presentation it was
/// counted under (counts compare only under equal presentations).
pub fn counts_metrics(r: &CountsReport) -> Vec<Metric> {
    let presented = r.signature().unwrap_or_else(|| "not probed".into());
    r.workloads
        .iter()
        .map(|w| Metric {
            name: w.name.clone(),
            measure: "instructions".into(),
            unit: "instructions".into(),
            value: w.instructions as f64,
            bounds: None,
            extra: format!("revision {}; presented {presented}; {}", r.revision, w.what),
        })
        .collect()
}

/// The step's median seconds, with p10 and p90, named by level, device, dtype and batch.
pub fn step_metrics(r: &BenchReport) -> Vec<Metric> {
    vec![Metric {
        name: format!("step.level{}.{}.{}.b{}", r.level, r.device, r.dtype, r.batch),
        measure: "latency".into(),
        unit: "s".into(),
        value: r.median_s,
        bounds: Some((r.p10_s, r.p90_s)),
        extra: format!("revision {}; {}; {} steps after {} warm-up; {:.2} GFLOP a step", r.revision, r.machine, r.steps, r.warmup, r.flops_per_step / 1e9),
    }]
}
