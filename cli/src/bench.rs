//! `qcreep bench step` and `qcreep bench compare` (CLI.md): argument handling, progress bar,
//! table, files. The timing and the gate are `qcreep_bench`.
use anyhow::{Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use qcreep_backends::{DeviceName, Precision};
use qcreep_bench::compare::{DEFAULT_THRESHOLD_PCT, compare, read_report};
use qcreep_bench::step::{StepConfig, run as run_steps};
use std::path::PathBuf;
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
        #[arg(long, default_value = "flex")]
        device: String,
        #[arg(long, default_value = "f32")]
        dtype: String,
        /// Timed steps (the median and spread are over these).
        #[arg(long, default_value_t = 5)]
        steps: usize,
        /// Untimed steps first.
        #[arg(long, default_value_t = 1)]
        warmup: usize,
        #[command(flatten)]
        prims: crate::args::PrimitiveArgs,
        /// Write the `qcreep.bench/1` report here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Exit 1 when NEW is slower than BASE beyond the threshold (normalised, see the docs).
    Compare {
        base: PathBuf,
        new: PathBuf,
        /// Percent.
        #[arg(long, default_value_t = DEFAULT_THRESHOLD_PCT)]
        threshold: f64,
    },
}

pub fn run(cmd: BenchCmd) -> Result<ExitCode> {
    match cmd {
        BenchCmd::Step { level, batch, device, dtype, steps, warmup, prims, json } => {
            if level > 2 {
                bail!("--level: expected 0, 1 or 2, found {level}");
            }
            if let Some(p) = &json {
                qcreep_reports::check_writable(p)?;
            }
            let cfg = StepConfig { level, batch, device: DeviceName::parse(&device)?, precision: Precision::parse(&dtype)?, steps, warmup, embedding: prims.embedding, expm: prims.expm, conv: prims.conv };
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
            Ok(ExitCode::SUCCESS)
        }
        BenchCmd::Compare { base, new, threshold } => {
            let (b, n) = (read_report(&base)?, read_report(&new)?);
            let c = compare(&b, &n, threshold)?;
            println!("{} → {}: {c}", base.display(), new.display());
            Ok(if c.regression { ExitCode::from(1) } else { ExitCode::SUCCESS })
        }
    }
}
