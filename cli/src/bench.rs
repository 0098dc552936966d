//! `qcreep bench step`, `compare`, `count`, `gate`, `record` and `report` (docs/cli.md): argument
//! handling, progress bars, tables, files. The timing, the counting and the gates are
//! `qcreep_bench`; the history's schema and rendering are `qcreep_reports::perf`.
use anyhow::{Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use qcreep_backends::{DeviceName, Precision};
use qcreep_bench::compare::{DEFAULT_THRESHOLD_PCT, compare, read_report};
use qcreep_bench::counted::{COUNTS_SCHEMA, CountsReport, Kind, WORKLOADS, Workload, count_all, read_counts, run_one, scratch_dir, workload};
use qcreep_bench::history::{COUNT_THRESHOLD_PCT, Gate, compare_counts, exit_code, gate, records, spread_pct, wall_times};
use qcreep_bench::present::Presentation;
use qcreep_bench::step::{StepConfig, run as run_steps};
use qcreep_bench::tracker::{counts_metrics, step_metrics};
use qcreep_reports::tracker::{TrackerFormat, render};
use qcreep_reports::perf::{append_history, benchmarks, file_stem, markdown, read_history, svg};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Subcommand)]
pub enum BenchCmd {
    /// Time training steps (forward + backward + Adam) and write `qcreep.bench/1`.
    Step {
        /// Replacement level: 0, 1 or 2.
        #[arg(long)]
        level: u8,
        #[arg(long, default_value_t = 200)]
        batch: usize,
        #[arg(long, default_value = "flex", value_parser = crate::args::device)]
        device: DeviceName,
        #[arg(long, default_value = "f32", value_parser = crate::args::dtype)]
        dtype: Precision,
        /// Timed steps (the median and spread are over these).
        #[arg(long, default_value_t = 5)]
        steps: usize,
        /// Untimed steps first.
        #[arg(long, default_value_t = 1)]
        warmup: usize,
        #[command(flatten)]
        prims: crate::args::PrimitiveArgs,
        /// Real or complex quantum parameters (complex: the authors' PyTorch mode, whose
        /// generators drift off Hermitian after the first step).
        #[arg(long, value_enum, default_value = "real")]
        param_dtype: crate::train::ParamDtypeArg,
        /// Write the `qcreep.bench/1` report here.
        #[arg(long)]
        json: Option<PathBuf>,
        #[command(flatten)]
        tracker: TrackerArgs,
    },
    /// Exit 1 when NEW is slower than BASE beyond the threshold (normalised, see the docs).
    /// Exit 1 when NEW is slower than BASE beyond the threshold: two `qcreep.bench/1` reports
    /// (wall time, normalised; default threshold 100%) or two `qcreep.counts/1` reports
    /// (instructions; default threshold the counted gate's).
    Compare {
        base: PathBuf,
        new: PathBuf,
        /// Percent (default: 100 for wall time, the counted gate's for counts).
        #[arg(long)]
        threshold: Option<f64>,
    },
    /// Count the suite's workloads in instructions under callgrind (valgrind) and print them.
    Count {
        /// Only these workloads (comma-separated names).
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        /// Count each workload this many times and print the spread (max − min) / min.
        #[arg(long, default_value_t = 1)]
        repeat: usize,
        /// Valgrind processes at a time.
        #[arg(long, default_value_t = 2)]
        jobs: usize,
        /// Write the `qcreep.counts/1` report here (of the first repetition).
        #[arg(long)]
        json: Option<PathBuf>,
        #[command(flatten)]
        tracker: TrackerArgs,
        /// Test-only slowdown: workloads that have one do a measured extra pass (`eigh.ql`: +2%).
        #[arg(long)]
        extra_pass: bool,
        #[command(flatten)]
        present: PresentArgs,
        /// Internal: run one in-process workload here (what valgrind runs).
        #[arg(long, hide = true)]
        run_one: Option<String>,
        /// Internal: print what this process sees of the CPU as JSON (what the presentation
        /// probe runs under valgrind), naming the presentation it runs under.
        #[arg(long, hide = true, value_enum)]
        probe: Option<PresentArg>,
    },
    /// The counted gate: count the suite (or read `--counts`) and exit 1 when a workload takes more
    /// instructions than its last record in the history beyond the threshold.
    Gate {
        #[arg(long, default_value = "reports/perf/history.jsonl")]
        history: PathBuf,
        /// A `qcreep.counts/1` report instead of counting now.
        #[arg(long)]
        counts: Option<PathBuf>,
        /// Percent.
        #[arg(long, default_value_t = COUNT_THRESHOLD_PCT)]
        threshold: f64,
        #[arg(long, default_value_t = 2)]
        jobs: usize,
        /// Only these workloads.
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        /// Test-only slowdown (see `bench count`).
        #[arg(long)]
        extra_pass: bool,
        #[command(flatten)]
        present: PresentArgs,
    },
    /// Count the suite and time it, and append one record per workload to the history. A count
    /// beyond the gate's threshold above the last record is refused without `--reason`.
    Record {
        #[arg(long, default_value = "reports/perf/history.jsonl")]
        history: PathBuf,
        /// Why a flagged change is accepted (stored in the records).
        #[arg(long)]
        reason: Option<String>,
        /// Count and time another `qcreep` binary (an older revision's); only its whole-process
        /// workloads (`train.*`) can run there.
        #[arg(long)]
        exe: Option<PathBuf>,
        /// The revision to record (with `--exe`).
        #[arg(long)]
        revision: Option<String>,
        /// Only these workloads.
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        /// Native timings per workload (best of).
        #[arg(long, default_value_t = 5)]
        reps: usize,
        #[arg(long, default_value_t = 2)]
        jobs: usize,
        #[command(flatten)]
        present: PresentArgs,
    },
    /// Render the history: `DIR/history.md` and one SVG trend plot per workload in `DIR/plots/`.
    Report {
        #[arg(long, default_value = "reports/perf/history.jsonl")]
        history: PathBuf,
        #[arg(long, default_value = "reports/perf")]
        out: PathBuf,
    },
}

/// How the counted children see the CPU (`qcreep_bench::present`).
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum PresentArg {
    /// Two CPUs and a fixed cache hierarchy in a mount namespace per child: the same counts on
    /// every host with two CPUs or more (needs root or unprivileged user namespaces).
    Fixed,
    /// The host's own CPUs and caches: counts compare only with this host's.
    Host,
}

impl From<PresentArg> for Presentation {
    fn from(p: PresentArg) -> Self {
        match p {
            PresentArg::Fixed => Presentation::Fixed,
            PresentArg::Host => Presentation::Host,
        }
    }
}

#[derive(clap::Args)]
pub struct PresentArgs {
    /// What the counted children see of the CPU: `fixed` (the default; host-independent counts)
    /// or `host`.
    #[arg(long = "present", value_enum, default_value = "fixed")]
    mode: PresentArg,
}

/// Which benchmark tracker's JSON `--tracker` writes.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum TrackerFormatArg {
    /// github-action-benchmark, tool `customSmallerIsBetter`.
    Github,
    /// Bencher Metric Format (BMF).
    Bencher,
}

impl From<TrackerFormatArg> for TrackerFormat {
    fn from(f: TrackerFormatArg) -> Self {
        match f {
            TrackerFormatArg::Github => TrackerFormat::Github,
            TrackerFormatArg::Bencher => TrackerFormat::Bencher,
        }
    }
}

/// `--tracker FILE [--tracker-format github|bencher]`.
#[derive(clap::Args)]
pub struct TrackerArgs {
    /// Also write the results in a benchmark tracker's JSON here (docs/ci.md).
    #[arg(long)]
    tracker: Option<PathBuf>,
    /// The tracker's format.
    #[arg(long, value_enum, default_value = "github", requires = "tracker")]
    tracker_format: TrackerFormatArg,
}

impl TrackerArgs {
    fn check(&self) -> Result<()> {
        Ok(if let Some(p) = &self.tracker { qcreep_reports::check_writable(p)? })
    }

    fn write(&self, metrics: &[qcreep_reports::tracker::Metric]) -> Result<()> {
        Ok(if let Some(p) = &self.tracker { qcreep_reports::write_atomic(p, render(self.tracker_format.into(), metrics).as_bytes())? })
    }
}

fn selected(only: &[String]) -> Result<Vec<&'static Workload>> {
    if only.is_empty() {
        return Ok(WORKLOADS.iter().collect());
    }
    only.iter().map(|n| Ok(workload(n)?)).collect()
}

fn counted_bar(total: usize) -> ProgressBar {
    let bar = ProgressBar::new(total as u64);
    bar.set_style(ProgressStyle::with_template("bench count [{bar:30}] {pos}/{len} workloads {elapsed} {msg}").expect("template").progress_chars("=> "));
    bar
}

fn count_suite(ws: &[&Workload], exe: &Path, extra_pass: bool, jobs: usize, mode: Presentation) -> Result<CountsReport> {
    let bar = counted_bar(ws.len());
    let scratch = scratch_dir();
    let r = count_all(ws, exe, &std::env::current_exe()?, &scratch, extra_pass, jobs, mode, &|name, done, _| {
        bar.set_position(done as u64);
        bar.set_message(name.to_string());
    });
    bar.finish_and_clear();
    let _ = std::fs::remove_dir_all(&scratch);
    Ok(r?)
}

fn print_counts(r: &CountsReport) {
    println!("{:<18} {:>16} {:>10}  what", "workload", "instructions", "valgrind s");
    for w in &r.workloads {
        println!("{:<18} {:>16} {:>10.1}  {}", w.name, w.instructions, w.valgrind_seconds, w.what);
    }
    println!("revision {}, {}{}", r.revision, r.valgrind, if r.extra_pass { ", extra pass ON (test-only slowdown)" } else { "" });
    print_presented(r);
}

fn print_presented(r: &CountsReport) {
    match &r.presented {
        Some(p) => println!("presented ({}): {}", p.mode, p.signature()),
        None => println!("presented: not probed (a report from before the presentation existed)"),
    }
}

/// The gate's table; `recording`: the rows are a record's (an incomparable row starts a baseline,
/// no error).
fn print_gate(g: &Gate, recording: bool) {
    println!("{:<18} {:>16} {:>16} {:>9} {:>9}  verdict", "workload", "recorded", "now", "change", "threshold");
    for r in &g.rows {
        let (base, change, verdict) = match (r.base, r.change_pct) {
            (Some(b), Some(c)) => (b.to_string(), format!("{c:+.3}%"), if r.regression { "REGRESSION" } else if c < -r.threshold_pct { "faster (record it)" } else { "ok" }),
            _ if r.incomparable => ("—".into(), "—".into(), "INCOMPARABLE: records only under another presentation"),
            _ => ("—".into(), "—".into(), "new workload: no record, not gated (record it)"),
        };
        println!("{:<18} {:>16} {:>16} {:>9} {:>8}%  {verdict}{}", r.name, base, r.new, change, r.threshold_pct, r.base_revision.as_ref().map(|v| format!(" (vs {v})")).unwrap_or_default());
    }
    if g.incomparable() && !recording {
        println!(
            "error: counts are compared only under the same presentation (CPU, CPU count and the cache hierarchy gemm reads); \
             these have no record under this one. Count with the default --present fixed, or record a baseline of the base \
             revision under this presentation (`qcreep bench record`)"
        );
    }
}

pub fn run(cmd: BenchCmd) -> Result<ExitCode> {
    match cmd {
        BenchCmd::Step { level, batch, device, dtype, steps, warmup, prims, param_dtype, json, tracker } => {
            if level > 2 {
                bail!("--level: expected 0, 1 or 2, found {level}");
            }
            if let Some(p) = &json {
                qcreep_reports::check_writable(p)?;
            }
            tracker.check()?;
            let (embedding, expm, conv) = prims.options();
            let cfg = StepConfig { level, batch, device, precision: dtype, steps, warmup, embedding, expm, conv, param_dtype: param_dtype.into() };
            let bar = ProgressBar::new((steps + warmup) as u64);
            bar.set_style(ProgressStyle::with_template("bench step [{bar:30}] {pos}/{len} steps {elapsed}").expect("template").progress_chars("=> "));
            let r = run_steps(&cfg, &mut |done, _| bar.set_position(done as u64));
            bar.finish_and_clear();
            let r = r?;
            println!("{:<6} {:>5} {:<8} {:<4} {:<12} {:>9} {:>9} {:>9} {:>10} {:>9} {:>8} {:>7} {:>9}", "level", "batch", "device", "dtype", "prims", "median s", "p10 s", "p90 s", "samples/s", "GFLOP/st", "GFLOP/s", "% peak", "RSS MB");
            println!(
                "{:<6} {:>5} {:<8} {:<4} {:<12} {:>9.4} {:>9.4} {:>9.4} {:>10.1} {:>9.2} {:>8.2} {:>6.1}% {:>9.0}",
                r.level,
                r.batch,
                r.device,
                r.dtype,
                format!("{}/{}/{}", r.embedding, r.expm, r.conv),
                r.median_s,
                r.p10_s,
                r.p90_s,
                r.samples_per_s,
                r.flops_per_step / 1e9,
                r.achieved_gflops,
                100.0 * r.fraction_of_peak,
                r.peak_rss_bytes as f64 / 1e6
            );
            println!("peak (1024² f32 GEMM on {}): {:.1} GFLOP/s; calibration kernel {:.4} s; {}", r.device, r.peak_gflops, r.calibration_s, r.machine);
            if let Some(p) = &json {
                qcreep_reports::write_json(p, &r)?;
            }
            tracker.write(&step_metrics(&r))?;
            Ok(ExitCode::SUCCESS)
        }
        BenchCmd::Compare { base, new, threshold } => {
            let is_counts = |p: &Path| std::fs::read_to_string(p).map(|t| t.contains(COUNTS_SCHEMA)).unwrap_or(false);
            if is_counts(&base) || is_counts(&new) {
                let (b, n) = (read_counts(&base)?, read_counts(&new)?);
                let g = compare_counts(&b, &n, threshold.unwrap_or(COUNT_THRESHOLD_PCT));
                print_presented(&b);
                print_presented(&n);
                print_gate(&g, false);
                return Ok(ExitCode::from(exit_code(&g)));
            }
            let (b, n) = (read_report(&base)?, read_report(&new)?);
            let c = compare(&b, &n, threshold.unwrap_or(DEFAULT_THRESHOLD_PCT))?;
            println!("{} → {}: {c}", base.display(), new.display());
            Ok(if c.regression { ExitCode::from(1) } else { ExitCode::SUCCESS })
        }
        BenchCmd::Count { only, repeat, jobs, json, tracker, extra_pass, present, run_one: one, probe } => {
            if let Some(mode) = probe {
                println!("{}", serde_json::to_string(&qcreep_bench::present::observe(mode.into()))?);
                return Ok(ExitCode::SUCCESS);
            }
            if let Some(name) = one {
                let (v, secs) = run_one(&name, extra_pass)?;
                eprintln!("{name}: result {v:.6e}, {secs:.3} s");
                return Ok(ExitCode::SUCCESS);
            }
            if let Some(p) = &json {
                qcreep_reports::check_writable(p)?;
            }
            tracker.check()?;
            let ws = selected(&only)?;
            let exe = std::env::current_exe()?;
            let mut runs = Vec::new();
            for i in 0..repeat.max(1) {
                if repeat > 1 {
                    eprintln!("repetition {}/{repeat}", i + 1);
                }
                runs.push(count_suite(&ws, &exe, extra_pass, jobs, present.mode.into())?);
            }
            print_counts(&runs[0]);
            if repeat > 1 {
                println!("\n{:<18} {:>16} {:>16} {:>10}  ({repeat} identical runs)", "workload", "min", "max", "spread");
                for (i, w) in runs[0].workloads.iter().enumerate() {
                    let c: Vec<u64> = runs.iter().map(|r| r.workloads[i].instructions).collect();
                    println!("{:<18} {:>16} {:>16} {:>9.4}%", w.name, c.iter().min().unwrap_or(&0), c.iter().max().unwrap_or(&0), spread_pct(&c));
                }
            }
            if let Some(p) = &json {
                qcreep_reports::write_json(p, &runs[0])?;
            }
            tracker.write(&counts_metrics(&runs[0]))?;
            Ok(ExitCode::SUCCESS)
        }
        BenchCmd::Gate { history, counts, threshold, jobs, only, extra_pass, present } => {
            let h = read_history(&history)?;
            let c = match counts {
                Some(p) => read_counts(&p)?,
                None => count_suite(&selected(&only)?, &std::env::current_exe()?, extra_pass, jobs, present.mode.into())?,
            };
            let g = gate(&c, &h, threshold);
            print_presented(&c);
            print_gate(&g, false);
            Ok(ExitCode::from(exit_code(&g)))
        }
        BenchCmd::Record { history, reason, exe, revision, only, reps, jobs, present } => {
            let h = read_history(&history)?;
            qcreep_reports::check_writable(&history)?;
            let own = std::env::current_exe()?;
            let foreign = exe.is_some();
            let exe = exe.unwrap_or(own);
            let mut ws = selected(&only)?;
            if foreign {
                ws.retain(|w| matches!(w.kind, Kind::Train(_)));
                if revision.is_none() {
                    bail!("--exe: name the revision it was built from with --revision");
                }
            }
            let c = count_suite(&ws, &exe, false, jobs, present.mode.into())?;
            let g = gate(&c, &h, COUNT_THRESHOLD_PCT);
            print_presented(&c);
            print_gate(&g, true);
            if g.incomparable() {
                eprintln!("note: recording a first baseline under this presentation; later counts under it are gated against these records");
            }
            if g.regression() && reason.is_none() {
                eprintln!("error: a workload is slower than its last record beyond its threshold; record it only with --reason \"why this slowdown is intended\"");
                return Ok(ExitCode::from(1));
            }
            let scratch = scratch_dir();
            let walls = wall_times(&c, &exe, &scratch, reps)?;
            let _ = std::fs::remove_dir_all(&scratch);
            let cal = qcreep_bench::step::calibration(&DeviceName::Flex.probe()?);
            let recs = records(&c, Some((&walls, cal)), revision.as_deref(), reason.as_deref());
            append_history(&history, &recs)?;
            println!("appended {} records for {} to {}", recs.len(), recs.first().map(|r| r.revision.as_str()).unwrap_or("?"), history.display());
            Ok(ExitCode::SUCCESS)
        }
        BenchCmd::Report { history, out } => {
            let h = read_history(&history)?;
            if h.is_empty() {
                bail!("{}: no records", history.display());
            }
            let plots = out.join("plots");
            std::fs::create_dir_all(&plots)?;
            for b in benchmarks(&h) {
                let text = svg(&b, &h, COUNT_THRESHOLD_PCT).map_err(|e| anyhow::anyhow!("plot of {b}: {e}"))?;
                qcreep_reports::write_atomic(&plots.join(format!("{}.svg", file_stem(&b))), text.as_bytes())?;
            }
            let md = markdown(&h, COUNT_THRESHOLD_PCT, Some("plots"));
            qcreep_reports::write_atomic(&out.join("history.md"), md.as_bytes())?;
            println!("wrote {} and {} plots in {}", out.join("history.md").display(), benchmarks(&h).len(), plots.display());
            Ok(ExitCode::SUCCESS)
        }
    }
}
