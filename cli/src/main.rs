//! `qcreep` — the command line (see `CLI.md`). A thin layer over the library crates: argument
//! parsing, file formats, exit codes. Bad input exits 2 with one line on stderr; a numerical or
//! conformance failure exits 1.
#![forbid(unsafe_code)]

use anyhow::{Context, Result, anyhow, bail};
use clap::{Parser, Subcommand, ValueEnum};
use ndarray::Array4;
use qcreep_backends::layers::Convention;
use qcreep_backends::npz::{NpyArray, NpyData, read_npz, write_npz};
use qcreep_backends::state::{HostArray, StateDict};
use qcreep_backends::{DeviceName, Precision};
use qcreep_conformance::diff::{self, Inputs, Side};
use qcreep_conformance::gate::{self, GateConfig};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "qcreep", version, about = "Reproducible, fast, numerically trustworthy hybrid quantum-classical networks (Let the Quantum Creep In) on every Burn backend")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Clone, Copy, ValueEnum)]
enum ConventionArg {
    Code,
    Paper,
}

impl From<ConventionArg> for Convention {
    fn from(c: ConventionArg) -> Self {
        match c {
            ConventionArg::Code => Convention::Code,
            ConventionArg::Paper => Convention::Paper,
        }
    }
}

#[derive(Subcommand)]
enum Cmd {
    /// Run every conformance check on every device and dtype against the float64 reference.
    Conform {
        /// `all` (every compiled device; an absent one fails the gate) or a comma list.
        #[arg(long, default_value = "all")]
        device: String,
        /// Comma list of f32, f64.
        #[arg(long, default_value = "f32,f64")]
        dtype: String,
        /// Random cases per check (whole-model checks run at most 2).
        #[arg(long, default_value_t = 2)]
        cases: usize,
        /// Seed of the cases.
        #[arg(long, default_value_t = 1701)]
        seed: u64,
        /// Only checks whose name contains this.
        #[arg(long)]
        filter: Option<String>,
        /// Write the `qcreep.conformance/1` JSON report here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write the markdown report here.
        #[arg(long)]
        markdown: Option<PathBuf>,
    },
    /// Forward pass (loss, gradients) from external parameters in the PyTorch state_dict layout.
    Eval {
        /// 0, 1 or 2.
        #[arg(long)]
        level: u8,
        /// Parameters (.npz with the authors' state_dict key names).
        #[arg(long)]
        params: PathBuf,
        /// Inputs (.npz with `images` (B, C, 32, 32) and optional `labels` (B,)).
        #[arg(long)]
        input: PathBuf,
        /// Output .npz.
        #[arg(long)]
        out: PathBuf,
        /// A device name or `reference`.
        #[arg(long, default_value = "flex")]
        device: String,
        /// f32 or f64.
        #[arg(long, default_value = "f32")]
        dtype: String,
        #[arg(long, value_enum, default_value = "code")]
        convention: ConventionArg,
        /// Also write `grad.<key>` for every parameter (needs labels).
        #[arg(long)]
        grad: bool,
    },
    /// Run the same model on two sides and report, layer by layer, where they part ways.
    Diff {
        #[arg(long)]
        level: u8,
        #[arg(long)]
        params: PathBuf,
        #[arg(long)]
        input: PathBuf,
        /// DEV[:DTYPE].
        #[arg(long)]
        a: String,
        /// DEV[:DTYPE], `reference`, or a Y.npz written in the `eval` layout.
        #[arg(long)]
        b: String,
        #[arg(long, value_enum, default_value = "code")]
        convention: ConventionArg,
        #[arg(long)]
        grad: bool,
        /// Write the `qcreep.diff/1` JSON report here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// List the devices compiled into this build and whether each is present.
    Devices,
}

fn parse_devices(s: &str) -> Result<Vec<DeviceName>> {
    if s == "all" {
        return Ok(DeviceName::compiled_all());
    }
    s.split(',').map(|d| DeviceName::parse(d.trim()).map_err(|e| anyhow!("--device: {e}"))).collect()
}

fn parse_dtypes(s: &str) -> Result<Vec<Precision>> {
    s.split(',').map(|d| Precision::parse(d.trim()).map_err(|e| anyhow!("--dtype: {e}"))).collect()
}

fn state_from_npz(path: &Path) -> Result<StateDict> {
    let arrays = read_npz(path)?;
    let mut sd = StateDict::new();
    for (k, a) in arrays {
        let (re, im) = match a.data {
            NpyData::Real(v) => (v, None),
            NpyData::Complex(re, im) => (re, Some(im)),
            NpyData::Int(_) => bail!("{}: {k}: expected a floating-point array, found integers", path.display()),
        };
        sd.insert(k, HostArray { shape: a.shape, re, im });
    }
    Ok(sd)
}

fn inputs_from_npz(path: &Path) -> Result<Inputs> {
    let p = path.display();
    let arrays = read_npz(path)?;
    for k in arrays.keys() {
        if k != "images" && k != "labels" {
            bail!("{p}: unknown key {k} (expected images and optionally labels)");
        }
    }
    let img = arrays.get("images").ok_or_else(|| anyhow!("{p}: missing key images (B, C, 32, 32)"))?;
    let NpyData::Real(v) = &img.data else { bail!("{p}: images: expected a real floating-point array, found {}", img.kind()) };
    if img.shape.len() != 4 || img.shape[2] != 32 || img.shape[3] != 32 || !(img.shape[1] == 1 || img.shape[1] == 3) {
        bail!("{p}: images: expected shape (B, C, 32, 32) with C = 1 or 3, found {:?}", img.shape);
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        bail!("{p}: images: non-finite value (NaN or Inf) at flat index {i}");
    }
    let s = &img.shape;
    let images = Array4::from_shape_vec((s[0], s[1], s[2], s[3]), v.clone()).context("images")?;
    let labels = match arrays.get("labels") {
        None => None,
        Some(l) => {
            let NpyData::Int(v) = &l.data else { bail!("{p}: labels: expected integers (int64), found {}", l.kind()) };
            if l.shape != [s[0]] {
                bail!("{p}: labels: expected shape ({},), found {:?}", s[0], l.shape);
            }
            if let Some(bad) = v.iter().find(|&&x| !(0..10).contains(&x)) {
                bail!("{p}: labels: expected values in 0..=9, found {bad}");
            }
            Some(v.iter().map(|&x| x as usize).collect())
        }
    };
    Ok(Inputs { images, labels })
}

fn real(shape: Vec<usize>, v: Vec<f64>) -> NpyArray {
    NpyArray { shape, data: NpyData::Real(v) }
}

fn eval_side(device: &str, dtype: &str) -> Result<Side> {
    if device == "reference" {
        return Ok(Side::Reference);
    }
    Ok(Side::Device(DeviceName::parse(device)?, Precision::parse(dtype)?))
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.cmd {
        Cmd::Devices => {
            for d in DeviceName::ALL {
                let status = if !d.compiled() {
                    "not compiled (opt-in feature)".to_string()
                } else {
                    match d.probe() {
                        Ok(dev) => format!("present (f64: {})", if dev.supports_dtype(Precision::F64.dtype()) { "yes" } else { "no" }),
                        Err(e) => format!("absent: {e}"),
                    }
                };
                println!("{:<8} {status}", d.as_str());
            }
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Conform { device, dtype, cases, seed, filter, json, markdown } => {
            let cfg = GateConfig { devices: parse_devices(&device)?, dtypes: parse_dtypes(&dtype)?, cases, seed, filter };
            for p in json.iter().chain(markdown.iter()) {
                qcreep_reports::check_writable(p)?;
            }
            let start = std::time::Instant::now();
            let report = gate::run(&cfg, |r, i, n| {
                eprintln!(
                    "[{i:>3}/{n}] {:<5} {:<32} {:<8} {} rel {:.1e} abs {:.1e} ({:.0}s)",
                    if r.passed { "pass" } else { "FAIL" },
                    r.check,
                    r.device,
                    r.dtype,
                    r.max_rel_err,
                    r.max_abs_err,
                    start.elapsed().as_secs_f64()
                );
                if !r.passed {
                    eprintln!("        {}", r.detail);
                }
            });
            let md = report.markdown();
            println!("{md}");
            if let Some(p) = &json {
                qcreep_reports::write_json(p, &report)?;
            }
            if let Some(p) = &markdown {
                qcreep_reports::write_atomic(p, md.as_bytes())?;
            }
            Ok(if report.passed() { ExitCode::SUCCESS } else { ExitCode::from(1) })
        }
        Cmd::Eval { level, params, input, out, device, dtype, convention, grad } => {
            qcreep_reports::check_writable(&out)?;
            let sd = state_from_npz(&params)?;
            qcreep_backends::state::validate(level, &sd).map_err(|e| anyhow!("{}: {e}", params.display()))?;
            let inputs = inputs_from_npz(&input)?;
            let side = eval_side(&device, &dtype)?;
            let o = diff::evaluate(&side, level, &sd, &inputs, convention.into(), grad)?;
            let b = inputs.images.dim().0;
            let mut arrays = BTreeMap::new();
            arrays.insert("logits".to_string(), real(vec![b, 10], o.logits.clone()));
            if let Some(l) = o.loss {
                arrays.insert("loss".to_string(), real(vec![], vec![l]));
            }
            for (k, a) in &o.acts[..o.acts.len().saturating_sub(1)] {
                arrays.insert(format!("act.{k}"), real(vec![b, a.len() / b.max(1)], a.clone()));
            }
            if let Some(g) = o.grads {
                for (k, a) in g {
                    let data = match a.im {
                        Some(im) => NpyData::Complex(a.re, im),
                        None => NpyData::Real(a.re),
                    };
                    arrays.insert(format!("grad.{k}"), NpyArray { shape: a.shape, data });
                }
            }
            write_npz(&out, &arrays)?;
            match o.loss {
                Some(l) => eprintln!("{}: logits ({b}, 10), loss {l:.6} on {}", out.display(), side.label()),
                None => eprintln!("{}: logits ({b}, 10) on {}", out.display(), side.label()),
            }
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Diff { level, params, input, a, b, convention, grad, json } => {
            if let Some(p) = &json {
                qcreep_reports::check_writable(p)?;
            }
            let sd = state_from_npz(&params)?;
            qcreep_backends::state::validate(level, &sd).map_err(|e| anyhow!("{}: {e}", params.display()))?;
            let inputs = inputs_from_npz(&input)?;
            let sa = Side::parse(&a)?;
            let sb = Side::parse(&b)?;
            if matches!(sa, Side::Saved(_)) {
                bail!("--a must be a device (DEV[:DTYPE]) or reference; saved outputs go in --b");
            }
            let oa = diff::evaluate(&sa, level, &sd, &inputs, convention.into(), grad)?;
            let ob = diff::evaluate(&sb, level, &sd, &inputs, convention.into(), grad)?;
            let rep = diff::compare(&oa, &ob, level, sa.precision(), sb.precision(), (sa.label(), sb.label()));
            println!("{} vs {} (level {level})", rep.a, rep.b);
            println!("{:<28} {:>10} {:>10} {:>9}  ", "layer / parameter", "max abs", "rel (2)", "tol rel");
            let mut marked = false;
            for r in &rep.rows {
                let mark = if !r.within && !marked {
                    marked = true;
                    "  <-- first divergence"
                } else if !r.within {
                    "  (outside)"
                } else {
                    ""
                };
                println!("{:<28} {:>10.3e} {:>10.3e} {:>9.1e}{mark}", r.name, r.max_abs, r.max_rel, r.tolerance.rel);
            }
            if let Some(p) = &json {
                qcreep_reports::write_json(p, &rep)?;
            }
            Ok(if rep.first_divergence.is_none() { ExitCode::SUCCESS } else { ExitCode::from(1) })
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("qcreep: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
