//! The formats other tools read: `conform --junit` validates against the JUnit schema
//! (`docs/schemas/junit.xsd`, with `xmllint`, Debian's `libxml2-utils`: `.ci/run` installs it and a
//! missing one fails here), also for a report with a failed check and an absent device; and
//! `bench count --tracker` / `bench step --tracker` parse as github-action-benchmark's
//! `customSmallerIsBetter` and as Bencher's BMF, with the numbers of the run's own report.
use qcreep_reports::tracker::{BencherFile, GithubEntry};
use qcreep_reports::{CheckResult, ConformanceReport, MissingDevice, ToleranceJson};
use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::{bin, tmpdir};

fn schema() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/schemas/junit.xsd")
}

fn validate(xml: &Path) {
    let o = Command::new("xmllint").arg("--noout").arg("--schema").arg(schema()).arg(xml).output();
    let o = o.unwrap_or_else(|e| panic!("xmllint is needed to validate JUnit XML (apt-get install libxml2-utils): {e}"));
    assert!(o.status.success(), "{} does not validate against docs/schemas/junit.xsd:\n{}", xml.display(), String::from_utf8_lossy(&o.stderr));
}

#[test]
fn conform_writes_junit_that_validates_one_testcase_per_row() {
    let d = tmpdir("formats-junit");
    let (x, j) = (d.join("c.xml"), d.join("c.json"));
    let o = bin().args(["conform", "--device", "flex,ndarray", "--dtype", "f64", "--filter", "pauli"]).arg("--junit").arg(&x).arg("--json").arg(&j).output().unwrap();
    assert!(o.status.success(), "conform: {}", String::from_utf8_lossy(&o.stderr));
    validate(&x);
    let report: ConformanceReport = serde_json::from_str(&std::fs::read_to_string(&j).unwrap()).unwrap();
    let xml = std::fs::read_to_string(&x).unwrap();
    assert!(report.results.len() >= 4, "the filter ran {} rows", report.results.len());
    assert_eq!(xml.matches("<testcase ").count(), report.results.len(), "one testcase per check × device × dtype");
    for r in &report.results {
        let needle = format!("<testcase classname=\"qcreep.conformance.{}.{}\" name=\"{}\">", r.device, r.dtype, r.check);
        assert!(xml.contains(&needle), "no {needle}");
    }
}

#[test]
fn a_failed_check_and_an_absent_device_validate_and_carry_their_numbers() {
    let row = |check: &str, passed: bool| CheckResult {
        check: check.into(),
        family: "grad".into(),
        device: "wgpu".into(),
        dtype: "f64".into(),
        cases: 2,
        max_abs_err: 0.5,
        max_rel_err: 0.25,
        tolerance: ToleranceJson { rel: 1e-9, abs: 1e-12, reason: "f64 <error model> & margin".into() },
        margin: if passed { None } else { Some(4e-9) },
        passed,
        detail: "‖g − g_ref‖_F / ‖g_ref‖_F".into(),
    };
    let report = ConformanceReport {
        schema: qcreep_reports::CONFORMANCE_SCHEMA.into(),
        revision: "r\"1".into(),
        devices: vec!["wgpu".into(), "cuda".into()],
        dtypes: vec!["f64".into()],
        seed: 1,
        cases: 2,
        missing_devices: vec![MissingDevice { device: "cuda".into(), reason: "no NVIDIA driver".into() }],
        results: vec![row("grad.level2", false), row("forward.level2", true)],
    };
    let d = tmpdir("formats-junit-fail");
    let x = d.join("f.xml");
    std::fs::write(&x, report.junit()).unwrap();
    validate(&x);
    let xml = std::fs::read_to_string(&x).unwrap();
    assert!(xml.contains("failures=\"1\" errors=\"1\""), "{xml}");
    assert!(xml.contains("<failure message=\"max abs err 5.000e-1, max rel err 2.500e-1; tolerance rel 1.0e-9 abs 1.0e-12; margin 0.000×; 2 cases\""), "{xml}");
    assert!(xml.contains("no NVIDIA driver"), "{xml}");
}

fn tracker_files(args: &[&str], name: &str) -> (Vec<GithubEntry>, BencherFile, serde_json::Value) {
    let d = tmpdir(name);
    let (g, b, j) = (d.join("g.json"), d.join("b.json"), d.join("r.json"));
    for (file, format) in [(&g, "github"), (&b, "bencher")] {
        let mut c = bin();
        c.args(args).arg("--tracker").arg(file).args(["--tracker-format", format]).arg("--json").arg(&j);
        let o = c.output().unwrap();
        assert!(o.status.success(), "{args:?} --tracker-format {format}: {}", String::from_utf8_lossy(&o.stderr));
    }
    let github: Vec<GithubEntry> = serde_json::from_str(&std::fs::read_to_string(&g).unwrap()).expect("customSmallerIsBetter: an array of {name, unit, value, range?, extra?}");
    let bencher: BencherFile = serde_json::from_str(&std::fs::read_to_string(&b).unwrap()).expect("BMF: {name: {measure: {value, lower_value?, upper_value?}}}");
    let report = serde_json::from_str(&std::fs::read_to_string(&j).unwrap()).unwrap();
    for e in &github {
        assert!(!e.name.is_empty() && !e.unit.is_empty() && e.value.is_finite() && e.value > 0.0, "{e:?}");
    }
    for (name, measures) in &bencher {
        assert!(!name.is_empty() && !measures.is_empty());
        for (slug, m) in measures {
            assert!(slug.chars().all(|c| c.is_ascii_lowercase() || c == '-'), "measure slug {slug}");
            assert!(m.value.is_finite() && m.lower_value.is_none_or(|l| l <= m.value) && m.upper_value.is_none_or(|u| u >= m.value), "{name} {slug}: {m:?}");
        }
    }
    (github, bencher, report)
}

#[test]
fn the_counted_suite_in_both_tracker_formats() {
    let (github, bencher, report) = tracker_files(&["bench", "count", "--only", "expm.su4,collapsed.level1"], "formats-count");
    let counted = report["workloads"].as_array().unwrap();
    assert_eq!(github.len(), counted.len());
    for w in counted {
        let (name, n) = (w["name"].as_str().unwrap(), w["instructions"].as_f64().unwrap());
        let g = github.iter().find(|e| e.name == name).unwrap_or_else(|| panic!("{name} missing"));
        assert_eq!(g.unit, "instructions");
        // Two valgrind runs of the same workload (one a format): equal to the gate's precision.
        assert!((g.value - n).abs() / n < 0.005, "{name}: github {}, report {n}", g.value);
        assert!(g.extra.as_deref().is_some_and(|e| e.contains("presented")), "{g:?}");
        let b = bencher[name]["instructions"].value;
        assert!((b - n).abs() / n < 0.005, "{name}: bencher {b}, report {n}");
    }
}

#[test]
fn the_step_bench_in_both_tracker_formats() {
    let (github, bencher, report) = tracker_files(&["bench", "step", "--level", "0", "--batch", "4", "--steps", "2", "--warmup", "1"], "formats-step");
    assert_eq!(github.len(), 1);
    assert_eq!((github[0].name.as_str(), github[0].unit.as_str()), ("step.level0.flex.f32.b4", "s"));
    assert!(github[0].range.is_some());
    let l = &bencher["step.level0.flex.f32.b4"]["latency"];
    let median = report["median_s"].as_f64().unwrap();
    // The Bencher file came from the second run: a latency in nanoseconds of the same order.
    assert!(l.value > 0.0 && l.lower_value.is_some() && l.upper_value.is_some(), "{l:?}");
    assert!((1e6..1e11).contains(&l.value) && median > 0.0, "latency {} ns, median {median} s", l.value);
}
