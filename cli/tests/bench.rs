//! `qcreep bench step` and `qcreep bench compare` as CI calls them: the report carries
//! what the schema promises, ten repeated runs of the same build raise no false alarm at the
//! default threshold, and a genuinely slower configuration is flagged. Sizes are tiny: this
//! checks the gate's logic and its robustness to noise, it times nothing that matters.
use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::bin;

fn tmpdir(name: &str) -> PathBuf {
    common::tmpdir(&format!("bench-{name}"))
}

fn step(json: &Path, args: &[&str]) {
    let o = bin().args(["bench", "step"]).args(args).arg("--json").arg(json).output().unwrap();
    assert!(o.status.success(), "bench step {args:?}: {}", String::from_utf8_lossy(&o.stderr));
}

fn compare(a: &Path, b: &Path) -> Output {
    bin().args(["bench", "compare"]).arg(a).arg(b).output().unwrap()
}

#[test]
fn repeated_runs_raise_no_false_alarm_and_a_slower_configuration_is_flagged() {
    let d = tmpdir("gate");
    let same = ["--level", "1", "--batch", "8", "--steps", "9", "--warmup", "1"];
    let runs: Vec<PathBuf> = (0..10).map(|i| d.join(format!("run{i}.json"))).collect();
    for r in &runs {
        step(r, &same);
    }
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&runs[0]).unwrap()).unwrap();
    assert_eq!(v["schema"], "qcreep.bench/1");
    for k in ["median_s", "p10_s", "p90_s", "min_s", "samples_per_s", "flops_per_step", "achieved_gflops", "peak_gflops", "calibration_s", "peak_rss_bytes"] {
        assert!(v[k].as_f64().is_some_and(|x| x > 0.0), "{k} positive: {v}");
    }
    assert_eq!(v["step_seconds"].as_array().unwrap().len(), 9);
    assert!(v["p10_s"].as_f64() <= v["median_s"].as_f64() && v["median_s"].as_f64() <= v["p90_s"].as_f64());
    // Every ordered pair of the ten runs: no regression at the default threshold.
    let mut alarms = Vec::new();
    for a in &runs {
        for b in &runs {
            if a != b {
                let o = compare(a, b);
                if o.status.code() != Some(0) {
                    alarms.push(format!("{}: {}", o.status.code().unwrap_or(-1), String::from_utf8_lossy(&o.stdout)));
                }
            }
        }
    }
    assert!(alarms.is_empty(), "{} false alarms of 90 comparisons:\n{}", alarms.len(), alarms.join(""));
    // The machine names its vector extension; a report of another machine is compared with a
    // warning, one of the same machine without.
    let machine = v["machine"].as_str().unwrap().to_string();
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        assert!(machine.ends_with(", AVX2") || machine.ends_with(", AVX-512"), "machine names the vector extension: {machine}");
    }
    let mut other = v.clone();
    other["machine"] = serde_json::Value::from("Another CPU, 64 cores, AVX-512");
    let other_p = d.join("other-machine.json");
    std::fs::write(&other_p, serde_json::to_string(&other).unwrap()).unwrap();
    let o = compare(&runs[1], &other_p);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains(&format!("warning: BASE ran on {machine}, NEW on Another CPU, 64 cores, AVX-512")), "the machines named: {text}");
    let o = compare(&runs[1], &runs[0]);
    assert!(!String::from_utf8_lossy(&o.stdout).contains("warning"), "one machine: no warning");
    // The Taylor primitives at level 2 against the eigh ones (several times slower): flagged, exit 1.
    let fast = d.join("eigh.json");
    let slow = d.join("taylor.json");
    let l2 = ["--level", "2", "--batch", "2", "--steps", "3", "--warmup", "1"];
    step(&fast, &l2);
    step(&slow, &[&l2[..], &["--embedding", "taylor", "--expm", "taylor"]].concat());
    let o = compare(&fast, &slow);
    assert_eq!(o.status.code(), Some(1), "taylor flagged against eigh: {}", String::from_utf8_lossy(&o.stdout));
    assert!(String::from_utf8_lossy(&o.stdout).contains("REGRESSION"));
    // And the other way round it is an improvement, not a regression.
    assert_eq!(compare(&slow, &fast).status.code(), Some(0));
    // Incomparable reports and bad files exit 2.
    assert_eq!(compare(&runs[0], &fast).status.code(), Some(2), "level 1 vs level 2");
    let bad = d.join("bad.json");
    std::fs::write(&bad, b"{\"schema\": \"qcreep.bench/1\"").unwrap();
    assert_eq!(compare(&runs[0], &bad).status.code(), Some(2));
}
