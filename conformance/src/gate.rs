//! The conformance gate: every check × device × dtype, every failure collected before the
//! verdict, into a `qcreep.conformance/1` report.
use qcreep_backends::PrecisionExt;
use crate::checks::{Check, Ctx, catalogue};
use qcreep_backends::{DeviceName, Precision};
use qcreep_reports::{CONFORMANCE_SCHEMA, CheckResult, ConformanceReport, MissingDevice, ToleranceJson};

/// What to run.
#[derive(Debug, Clone)]
pub struct GateConfig {
    /// Devices (a missing one is reported and fails the gate).
    pub devices: Vec<DeviceName>,
    /// Dtypes.
    pub dtypes: Vec<Precision>,
    /// Random cases per check.
    pub cases: usize,
    /// Seed.
    pub seed: u64,
    /// Only the checks this selects (all when `None`).
    pub filter: Option<CheckFilter>,
}

/// Which checks of the catalogue a gate runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CheckFilter {
    /// Those whose name contains this (`qcreep conform --filter`).
    Contains(String),
    /// The one with exactly this name (one check as one test, `tests/checks.rs`).
    Exact(String),
}

impl CheckFilter {
    /// Whether the check named `name` is selected.
    pub fn matches(&self, name: &str) -> bool {
        match self {
            CheckFilter::Contains(s) => name.contains(s.as_str()),
            CheckFilter::Exact(s) => name == s,
        }
    }
}

fn panic_message(e: Box<dyn std::any::Any + Send>) -> String {
    e.downcast_ref::<String>()
        .cloned()
        .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "panic".into())
}

/// A failed result with no measurement: `reason` stands in the tolerance, `detail` says why.
fn unmeasured(check: &str, family: &str, device: DeviceName, dtype: &str, reason: &str, detail: String) -> CheckResult {
    CheckResult {
        check: check.into(),
        family: family.into(),
        device: device.as_str().into(),
        dtype: dtype.into(),
        cases: 0,
        max_abs_err: f64::NAN,
        max_rel_err: f64::NAN,
        tolerance: ToleranceJson { rel: 0.0, abs: 0.0, reason: reason.into() },
        margin: None,
        passed: false,
        detail,
    }
}

fn run_one(check: &Check, ctx: &Ctx) -> CheckResult {
    let failed = |detail: String| unmeasured(check.name, check.family, ctx.device_name, ctx.precision.name(), "not reached", detail);
    let run = check.run;
    let ctx2 = ctx.clone();
    match std::panic::catch_unwind(move || run(&ctx2)) {
        Ok(Ok(m)) => {
            let passed = m.cases > 0 && m.tol.passes(m.abs, m.rel);
            CheckResult {
                check: check.name.into(),
                family: check.family.into(),
                device: ctx.device_name.as_str().into(),
                dtype: ctx.precision.name().into(),
                cases: m.cases,
                max_abs_err: m.abs,
                max_rel_err: m.rel,
                margin: m.tol.margin(m.abs, m.rel),
                tolerance: m.tol.json(),
                passed,
                detail: m.detail,
            }
        }
        Ok(Err(e)) => failed(format!("error: {e}")),
        Err(p) => failed(format!("panicked (a bug): {}", panic_message(p))),
    }
}

/// Every dtype and check on one device, in catalogue order, each result sent to `tx` with the
/// device's index `k` as it lands.
fn run_device(k: usize, name: DeviceName, device: &burn::tensor::Device, checks: &[Check], cfg: &GateConfig, tx: &std::sync::mpsc::Sender<(usize, CheckResult)>) {
    // The receiver lives until every thread has ended, so a send cannot fail.
    let emit = |r: CheckResult| {
        let _ = tx.send((k, r));
    };
    for &p in &cfg.dtypes {
        if !device.supports_dtype(p.dtype()) {
            for c in checks {
                emit(unmeasured(c.name, c.family, name, p.name(), "not run", format!("dtype {} is not supported on {}", p.name(), name.as_str())));
            }
            continue;
        }
        let ctx = Ctx { device_name: name, device: device.clone(), precision: p, cases: cfg.cases.max(1), seed: cfg.seed };
        for c in checks {
            emit(run_one(c, &ctx));
        }
    }
}

/// Run the gate: the devices side by side, one thread each; `progress` is told about each result
/// as it comes (its index counts arrivals, across devices).
pub fn run(cfg: &GateConfig, mut progress: impl FnMut(&CheckResult, usize, usize)) -> ConformanceReport {
    let checks: Vec<Check> = catalogue()
        .into_iter()
        .filter(|c| cfg.filter.as_ref().is_none_or(|f| f.matches(c.name)))
        .collect();
    let mut missing = Vec::new();
    let mut present = Vec::new();
    for &d in &cfg.devices {
        match d.probe() {
            Ok(dev) => present.push((d, dev)),
            Err(e) => missing.push(MissingDevice { device: d.as_str().into(), reason: e.to_string() }),
        }
    }
    let total = checks.len() * present.len() * cfg.dtypes.len();
    // Silence panic output while checks run: panics are caught and reported as failures. The hook
    // is process-wide, so it is set once here around all the threads.
    let prev = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    // One thread per device: the devices share nothing but the host's cores (and the reference
    // results, `crate::refcache`), and a device that leaves a core idle (flex's small kernels)
    // leaves it to the others. Each device runs its dtypes and checks in order; results come back
    // in the report in device order, whatever order they finish in, and `progress` hears of each
    // as it lands (on this thread, so it needs no `Send`). A thread per dtype as well would add
    // little on 2 cores: lavapipe's wgpu, the longest, kept 1.7 of them busy on its own (`top`
    // during the gate's wgpu-only tail, 2026-12-17).
    let (tx, rx) = std::sync::mpsc::channel::<(usize, CheckResult)>();
    let mut per_device: Vec<Vec<CheckResult>> = vec![Vec::new(); present.len()];
    std::thread::scope(|s| {
        let handles: Vec<_> = present
            .iter()
            .enumerate()
            .map(|(k, (name, device))| {
                let tx = tx.clone();
                let checks = &checks;
                s.spawn(move || run_device(k, *name, device, checks, cfg, &tx))
            })
            .collect();
        drop(tx);
        for (done, (k, r)) in rx.iter().enumerate() {
            progress(&r, done + 1, total);
            per_device[k].push(r);
        }
        for (k, h) in handles.into_iter().enumerate() {
            if let Err(p) = h.join() {
                let detail = format!("the device's thread panicked outside a check (a bug): {}", panic_message(p));
                per_device[k].push(unmeasured("gate.device_thread", "gate", present[k].0, "", "not reached", detail));
            }
        }
    });
    std::panic::set_hook(prev);
    crate::refcache::clear();
    let results: Vec<CheckResult> = per_device.into_iter().flatten().collect();
    ConformanceReport {
        schema: CONFORMANCE_SCHEMA.into(),
        revision: qcreep_reports::revision(),
        devices: present.iter().map(|(d, _)| d.as_str().to_string()).collect(),
        dtypes: cfg.dtypes.iter().map(|p| p.name().to_string()).collect(),
        seed: cfg.seed,
        cases: cfg.cases,
        missing_devices: missing,
        results,
    }
}
