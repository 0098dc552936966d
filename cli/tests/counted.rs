//! The counted gate (issue 18), as CI runs it: the whole counted suite under callgrind against the
//! committed history (`reports/perf/history.jsonl`) raises no alarm; repeated identical counts of
//! one workload stay within the measured spread and never alarm; a deliberate +2% (the `eigh.ql`
//! workload's test-only extra pass, one more of its 50 eigendecompositions) is flagged. Needs
//! valgrind (`.ci/run` installs it); without it these tests fail, they are not skipped.
use std::path::{Path, PathBuf};

mod common;
use common::bin;

fn history() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../reports/perf/history.jsonl")
}

fn count(json: &Path, only: &str, extra: bool) -> u64 {
    let mut c = bin();
    c.args(["bench", "count", "--only", only, "--jobs", "1", "--json"]).arg(json);
    if extra {
        c.arg("--extra-pass");
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "bench count {only}: {}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
    assert_eq!(v["schema"], "qcreep.counts/1");
    v["workloads"][0]["instructions"].as_u64().expect("an instruction count")
}

/// `qcreep bench compare` on two counts files: its exit code, and what it printed.
fn compare(a: &Path, b: &Path) -> (i32, String) {
    let o = bin().args(["bench", "compare"]).arg(a).arg(b).output().unwrap();
    (o.status.code().unwrap_or(-1), String::from_utf8_lossy(&o.stdout).into_owned())
}

#[test]
fn the_counted_suite_raises_no_alarm_against_the_committed_history() {
    let o = bin().args(["bench", "gate", "--history"]).arg(history()).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    eprintln!("{out}");
    assert!(o.status.success(), "the gate alarmed (or failed) against the committed history:\n{out}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(!out.contains("new workload"), "every workload of the suite has a committed record:\n{out}");
    assert!(out.contains("step.level2") && out.contains("eigh.ql"), "{out}");
}

#[test]
fn identical_counts_never_alarm_and_a_two_percent_extra_pass_is_flagged() {
    let d = common::tmpdir("counted");
    let runs: Vec<PathBuf> = (0..3).map(|i| d.join(format!("same{i}.json"))).collect();
    let counts: Vec<u64> = runs.iter().map(|r| count(r, "eigh.ql", false)).collect();
    let slow = d.join("extra.json");
    let extra = count(&slow, "eigh.ql", true);
    let (lo, hi) = (*counts.iter().min().unwrap(), *counts.iter().max().unwrap());
    let spread = 100.0 * (hi - lo) as f64 / lo as f64;
    let change = 100.0 * (extra as f64 / lo as f64 - 1.0);
    eprintln!("eigh.ql: identical runs {counts:?} (spread {spread:.4}%), extra pass {extra} ({change:+.3}%)");
    // The threshold is 0.5%: identical runs must sit far inside it, the extra pass far beyond.
    assert!(spread < 0.05, "identical runs spread {spread:.4}% (counts {counts:?})");
    assert!((1.5..2.5).contains(&change), "the extra pass adds one of 50 decompositions: {change:+.3}%");
    for a in &runs {
        for b in &runs {
            let (code, out) = compare(a, b);
            assert_eq!(code, 0, "identical runs alarmed: {out}");
        }
    }
    let (code, out) = compare(&runs[0], &slow);
    assert_eq!(code, 1, "+2% was not flagged: {out}");
    assert!(out.contains("REGRESSION"), "{out}");
    let _ = std::fs::remove_dir_all(&d);
}
