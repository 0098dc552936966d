//! The counted gate, as CI runs it: the whole counted suite under callgrind against the
//! committed history (`reports/perf/history.jsonl`) raises no alarm; repeated identical counts of
//! one workload stay within the measured spread and never alarm; a deliberate +2% (the `eigh.ql`
//! workload's test-only extra pass, one more of its 50 eigendecompositions) is flagged; and the
//! counts do not depend on the host's cache hierarchy (two simulated hosts count the same under
//! the fixed presentation, and differ, refused by the gate, under their own). Needs valgrind
//! (`.ci/run` installs it) and a mount namespace (root, or unprivileged user namespaces); without
//! them these tests fail, they are not skipped.
use qcreep_bench::history::{COUNT_THRESHOLD_PCT, MEASURED_SPREAD_PCT};
use qcreep_bench::present::{CacheLevel, write_sysfs_tree};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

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

/// Whether this process runs as root (`id -u`).
fn is_root() -> bool {
    Command::new("id").arg("-u").output().map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0").unwrap_or(false)
}

/// `qcreep ARGS` on a simulated host: in a mount namespace of its own (util-linux `unshare`; a
/// user namespace too when not root) with `tree` bind-mounted over `/sys/devices/system/cpu`, so
/// that everything the process starts reads that cache hierarchy as the host's.
fn on_host(tree: &Path, args: &[&str]) -> Output {
    let mut c = Command::new("unshare");
    if !is_root() {
        c.arg("--map-root-user");
    }
    c.args(["--mount", "--propagation", "private", "--", "sh", "-c", r#"mount --bind "$0" /sys/devices/system/cpu && exec "$@""#]);
    c.arg(tree).arg(env!("CARGO_BIN_EXE_qcreep")).args(args);
    let o = c.output().expect("unshare (util-linux) runs");
    assert!(o.status.success(), "qcreep {args:?} on the host of {}: {}\n{}", tree.display(), String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    o
}

fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn counts_of(v: &serde_json::Value) -> Vec<(String, u64)> {
    v["workloads"].as_array().unwrap().iter().map(|w| (w["name"].as_str().unwrap().to_string(), w["instructions"].as_u64().unwrap())).collect()
}

/// Two simulated hosts, this kind of AVX-512 EPYC (L1d 48 KiB 12-way, L2 1 MiB, L3 32 MiB) and a
/// small desktop part (L1d 32 KiB, L2 256 KiB 4-way, L3 8 MiB), each counting the workloads whose
/// counts moved between real machines (`expm.su4` +65%, `collapsed.level1` +13% at the same
/// revision). Under the default fixed presentation both count the same, bit for bit, and name the
/// same presentation; under `--present host` each child sees its own host (the signatures differ,
/// so the simulation reached gemm), the counts differ, and the gate refuses to compare them.
#[test]
fn counts_do_not_depend_on_the_hosts_cache_hierarchy() {
    let d = common::tmpdir("hosts");
    let level = |level, kib: usize, ways| CacheLevel { level, bytes: kib << 10, ways, line: 64 };
    let hosts = [("epyc", [level(1, 48, 12), level(2, 1024, 8), level(3, 32 << 10, 16)]), ("desktop", [level(1, 32, 8), level(2, 256, 4), level(3, 8 << 10, 16)])];
    let only = "expm.su4,collapsed.level1";
    let mut runs = Vec::new();
    for (host, caches) in &hosts {
        let tree = d.join(format!("{host}-sysfs"));
        write_sysfs_tree(&tree, caches, 2).unwrap();
        for mode in ["fixed", "host"] {
            let json = d.join(format!("{host}-{mode}.json"));
            on_host(&tree, &["bench", "count", "--only", only, "--jobs", "2", "--present", mode, "--json", json.to_str().unwrap()]);
            let v = read_json(&json);
            eprintln!("{host}, --present {mode}: {:?}; {}", counts_of(&v), v["presented"]);
            runs.push((json, v));
        }
    }
    let sig = |v: &serde_json::Value| v["presented"].clone();
    let (epyc_fixed, epyc_host, desk_fixed, desk_host) = (&runs[0].1, &runs[1].1, &runs[2].1, &runs[3].1);
    // Equal within the run-to-run spread of identical runs on one host (the autodiff graph's
    // hash maps move a few hundred instructions of `expm.su4`), far inside the gate's threshold.
    let within = |a: &serde_json::Value, b: &serde_json::Value| counts_of(a).iter().zip(counts_of(b)).map(|((n, x), (_, y))| (n.clone(), 100.0 * (*x as f64 / y as f64 - 1.0).abs())).collect::<Vec<_>>();
    let same = within(epyc_fixed, desk_fixed);
    assert!(same.iter().all(|(_, d)| *d <= MEASURED_SPREAD_PCT), "fixed presentation: the same counts on both hosts, within the measured spread {MEASURED_SPREAD_PCT}%: {same:?}");
    assert_eq!(sig(epyc_fixed), sig(desk_fixed));
    assert_eq!(epyc_fixed["presented"]["cpus"], qcreep_bench::present::FIXED_CPUS);
    for g in ["gemm_019", "gemm_018"] {
        assert_eq!(epyc_fixed["presented"][g][1]["bytes"], 512 << 10, "gemm read the fixed L2: {}", epyc_fixed["presented"]);
        assert_eq!(epyc_host["presented"][g][1]["bytes"], 1 << 20, "gemm read the simulated host's L2: {}", epyc_host["presented"]);
        assert_eq!(desk_host["presented"][g][1]["bytes"], 256 << 10, "{}", desk_host["presented"]);
    }
    let apart = within(epyc_host, desk_host);
    assert!(apart.iter().any(|(_, d)| *d > COUNT_THRESHOLD_PCT), "the hosts' own hierarchies give counts beyond the gate's threshold apart (else this test shows nothing): {apart:?}");
    let (code, out) = compare(&runs[1].0, &runs[3].0);
    assert_eq!(code, 2, "counts of two presentations are refused, not compared: {out}");
    assert!(out.contains("INCOMPARABLE"), "{out}");
    let (code, out) = compare(&runs[0].0, &runs[2].0);
    assert_eq!(code, 0, "the fixed presentation compares across hosts: {out}");
    let _ = std::fs::remove_dir_all(&d);
}
