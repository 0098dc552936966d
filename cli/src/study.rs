//! `qcreep study` (docs/cli.md): the discrepancy study. Argument handling, the progress display and
//! exit codes; running, collecting and the Slurm scripts are `qcreep_study`.
use anyhow::{Result, anyhow, bail};
use indicatif::{ProgressBar, ProgressStyle};
use qcreep_study::claim::{self, Claimed};
use qcreep_study::{self as study, Data, StudyDir, StudySpec};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// `qcreep study` flags.
#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct StudyArgs {
    #[command(subcommand)]
    cmd: Option<StudyCmd>,
    /// quick, first-epoch, horizon, final, final-level2, paper (docs/study.md), or a study file
    /// (TOML; see `qcreep_study`). Optional with --cell, --emit and --resume on a folder that
    /// already holds a study.
    #[arg(long)]
    preset: Option<String>,
    /// Device of every cell (overrides the preset's or file's).
    #[arg(long)]
    device: Option<String>,
    /// f32 or f64 (overrides the preset's or file's).
    #[arg(long)]
    dtype: Option<String>,
    /// Study folder.
    #[arg(long, default_value = "runs/study")]
    out: PathBuf,
    /// Continue the study in --out: skip finished cells, resume the unfinished one from its
    /// last epoch.
    #[arg(long)]
    resume: bool,
    /// Print the cells (JSON) and exit.
    #[arg(long)]
    plan: bool,
    /// Run only cell N (its index in the plan) into --out.
    #[arg(long)]
    cell: Option<usize>,
    /// Write a job-array script for this engine into --out/slurm and exit.
    #[arg(long, value_enum)]
    emit: Option<EmitArg>,
    /// Dataset root (else $QCREEP_DATA, ./data, /usr/share/datasets).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Where the authors' per-epoch logs are (authors-torch/, authors-jax/); default
    /// $QCREEP_FIXTURES, else the repository's own `fixtures/` (vendored) when it exists.
    #[arg(long)]
    fixtures: Option<PathBuf>,
    /// A claim on a cell from another host is stale when its heartbeat is older than this many
    /// seconds (a claim from this host is stale only when its process is gone). A cell claimed
    /// by a live process is skipped (or, with --cell, refused with exit status 3).
    #[arg(long, default_value_t = qcreep_study::claim::STALE_AFTER_S)]
    stale_after: u64,
    /// Run this many cells at a time on this machine: this process and N − 1 more
    /// `qcreep study --resume` workers on the same folder, each claiming its cells, each with the
    /// cores shared out (RAYON_NUM_THREADS, unless set); the others' output goes to
    /// DIR/workers/K.log. The reports are written once all have finished.
    #[arg(long, default_value_t = 1)]
    workers: usize,
    /// A worker started by --workers: write no reports at the end.
    #[arg(long, hide = true)]
    no_collect: bool,
}

/// `study --emit`: the cluster engines a job-array script is written for.
#[derive(Clone, Copy, clap::ValueEnum)]
enum EmitArg {
    Slurm,
}

/// `study collect --x-axis`.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum XAxisArg {
    Epochs,
    Steps,
    Images,
}

impl From<XAxisArg> for qcreep_reports::plot::XAxis {
    fn from(a: XAxisArg) -> Self {
        match a {
            XAxisArg::Epochs => Self::Epochs,
            XAxisArg::Steps => Self::Steps,
            XAxisArg::Images => Self::Images,
        }
    }
}

#[derive(clap::Subcommand)]
enum StudyCmd {
    /// Merge the finished cells of one or more study folders and write study.json, report.md,
    /// epochs.csv (every epoch of every cell and of the authors' runs, one row each) and the
    /// plots. Exits 1 when planned cells are missing (the reports are written anyway).
    Collect {
        /// Study folders holding the same study.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Where to write (default: the first folder).
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long)]
        fixtures: Option<PathBuf>,
        /// The plots' x-axis: epochs, or optimizer steps or training images seen (the
        /// protocols' batches differ, 200 against 1000).
        #[arg(long, value_enum, default_value = "epochs")]
        x_axis: XAxisArg,
        /// Copy each unfinished cell's last epoch checkpoint and progress file to
        /// OUT/work/NNNN/, so that a committed report can be continued on another machine
        /// (`qcreep study restore OUT/study.json --out DIR` puts them back).
        #[arg(long)]
        with_checkpoints: bool,
    },
    /// Rebuild a study folder from a collected study.json (a committed report): design.json and
    /// one cell record per cell, so that `collect` re-derives the reports and `--resume` trains
    /// the cells still missing, on any machine.
    Restore {
        /// The study.json.
        study_json: PathBuf,
        /// The (new, empty) study folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// The readout-scale control: `qcreep train --readout-scale` runs beside the study cell each
    /// pairs with (the same configuration without the scale; finished, in progress or planned), that
    /// cell's anchor and the authors' runs, epoch by epoch: OUT/control.json (qcreep.control/3),
    /// OUT/report.md, OUT/epochs.csv (one row per run, epoch and side) and OUT/plots/*.svg.
    Control {
        /// The study.json holding the pairs (a collected study).
        #[arg(long)]
        study: PathBuf,
        /// A run folder (metrics.json) trained with --readout-scale; repeat for more.
        #[arg(long, required = true)]
        run: Vec<PathBuf>,
        /// Where to write.
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        fixtures: Option<PathBuf>,
    },
    /// Score every authors' JAX checkpoint of a folder on its dataset's whole test split, beside
    /// the log published with it (copies found by SHA-256 and scored once): a markdown table and
    /// `qcreep.checkpoints/1` JSON.
    Checkpoints {
        /// The folder of `.eqx` checkpoints and their `.json` logs (default: the vendored
        /// `fixtures/authors-jax`).
        #[arg(long)]
        folder: Option<PathBuf>,
        /// Write `qcreep.checkpoints/1` here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write the markdown table here.
        #[arg(long)]
        markdown: Option<PathBuf>,
        /// Dataset root (else $QCREEP_DATA, ./data, /usr/share/datasets).
        #[arg(long)]
        data: Option<PathBuf>,
        /// A class-balanced sample of N test images per checkpoint (default: the whole split).
        #[arg(long)]
        limit: Option<usize>,
        /// At level 2, the readout-scale control: refit the readout with a free output scale
        /// and biases on the training split, then score the test split with them.
        #[arg(long)]
        temperature: bool,
        /// With --temperature: fit on a class-balanced sample of N training images (default: all).
        #[arg(long, requires = "temperature")]
        temperature_train: Option<usize>,
        #[arg(long, default_value = "flex", value_parser = crate::args::device)]
        device: qcreep_backends::DeviceName,
        #[arg(long, default_value = "f32", value_parser = crate::args::dtype)]
        dtype: qcreep_backends::Precision,
    },
}

#[allow(clippy::too_many_arguments)]
fn checkpoints(folder: Option<PathBuf>, json: Option<PathBuf>, markdown: Option<PathBuf>, data: Option<PathBuf>, limit: Option<usize>, temperature: Option<Option<usize>>, device: qcreep_backends::DeviceName, dtype: qcreep_backends::Precision) -> Result<ExitCode> {
    for p in json.iter().chain(&markdown) {
        qcreep_reports::check_writable(p)?;
    }
    if limit == Some(0) {
        bail!("--limit: expected at least 1, found 0");
    }
    let folder = match folder {
        Some(f) => f,
        None => fixtures(None).map(|f| f.join("authors-jax")).ok_or_else(|| anyhow!("--folder: required (no vendored fixtures/ beside this build)"))?,
    };
    let start = std::time::Instant::now();
    let r = qcreep_study::checkpoints::score(&folder, data.as_deref(), &device, dtype, limit, temperature, &mut |done, n, file| {
        eprintln!("[{:>4.0} s] {done}/{n} {file}", start.elapsed().as_secs_f64());
    })?;
    let mut command = format!("qcreep study checkpoints --folder {}", folder.display());
    if let Some(l) = limit {
        command += &format!(" --limit {l}");
    }
    if let Some(t) = temperature {
        command += " --temperature";
        if let Some(n) = t {
            command += &format!(" --temperature-train {n}");
        }
    }
    let md = qcreep_study::checkpoints::markdown(&r, &command);
    if let Some(p) = &json {
        qcreep_reports::write_atomic(p, (serde_json::to_string_pretty(&r)? + "\n").as_bytes())?;
    }
    match &markdown {
        Some(p) => qcreep_reports::write_atomic(p, md.as_bytes())?,
        None => print!("{md}"),
    }
    let copies = r.rows.iter().filter(|x| x.duplicate_of.is_some()).count();
    eprintln!("{} checkpoints ({} distinct, {copies} copies) scored in {:.0} s", r.rows.len(), r.rows.len() - copies, start.elapsed().as_secs_f64());
    Ok(ExitCode::SUCCESS)
}

fn fixtures(arg: Option<PathBuf>) -> Option<PathBuf> {
    // The vendored logs of the checkout this binary was built from (`cargo run` and the tests
    // run from a checkout; an installed binary without it takes --fixtures or the variable).
    let vendored = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../fixtures"));
    arg.or_else(|| std::env::var_os("QCREEP_FIXTURES").map(PathBuf::from)).or_else(|| Some(vendored).filter(|p| p.is_dir()))
}

fn load_spec(args: &StudyArgs, dir: &StudyDir) -> Result<StudySpec> {
    let mut spec = match &args.preset {
        Some(p) => match StudySpec::preset(p) {
            Some(s) => s,
            None if p.ends_with(".toml") || Path::new(p).is_file() => {
                let text = std::fs::read_to_string(p).map_err(|e| anyhow!("--preset {p}: {e}"))?;
                StudySpec::from_toml(&text, p)?
            }
            None => bail!("--preset: expected {} or a .toml study file, found {p:?}", study::PRESETS.join(", ")),
        },
        None => match dir.read_design()? {
            Some(d) => d.spec,
            None => bail!("--preset: required ({} holds no study yet)", dir.root.display()),
        },
    };
    if let Some(d) = &args.device {
        spec.device = d.clone();
    }
    if let Some(d) = &args.dtype {
        spec.dtype = d.clone();
    }
    spec.validate()?;
    Ok(spec)
}

/// Print a line above the bar, or plainly when the bar is hidden (stderr not a terminal: Slurm
/// output files, CI logs), where indicatif would drop it.
fn line(bar: &ProgressBar, s: String) {
    if bar.is_hidden() { eprintln!("{s}") } else { bar.println(s) }
}

fn print_conclusion(c: &study::Collected, out: &Path) {
    let r = &c.report;
    println!("{}: {} of {} cells; report {}, epochs.csv, {} plots", out.join("study.json").display(), r.cells_done, r.cells_planned, out.join("report.md").display(), c.plots.len());
    for s in &r.conclusion {
        println!("- {s}");
    }
    for p in &r.in_progress {
        println!("- in progress (in no statistic): {} at epoch {} of {}", p.id, p.epochs.len(), p.epochs_planned);
    }
    for s in &c.skipped_logs {
        eprintln!("warning: authors' log skipped: {s}");
    }
}

pub fn study(args: StudyArgs) -> Result<ExitCode> {
    if let Some(StudyCmd::Checkpoints { .. }) = &args.cmd {
        let Some(StudyCmd::Checkpoints { folder, json, markdown, data, limit, temperature, temperature_train, device, dtype }) = args.cmd else { unreachable!() };
        if temperature_train == Some(0) {
            bail!("--temperature-train: expected at least 1, found 0");
        }
        return checkpoints(folder, json, markdown, data, limit, temperature.then_some(temperature_train), device, dtype);
    }
    if let Some(StudyCmd::Control { study, run, out, fixtures: fx }) = &args.cmd {
        let command = format!("qcreep study control --study {} {} --out {}", study.display(), run.iter().map(|r| format!("--run {}", r.display())).collect::<Vec<_>>().join(" "), out.display());
        let (r, plots) = study::control::control(study, run, fixtures(fx.clone()).as_deref(), out, &command)?;
        for run in &r.runs {
            let e = run.epochs.last().expect("a run has an epoch");
            println!(
                "{}: epoch {} of {}, test accuracy {:.2}% (pair {}: {}), scale {}",
                run.run,
                run.epochs_reached,
                run.epochs_planned,
                100.0 * e.control.test_acc,
                run.pair,
                e.pair.map_or("–".into(), |p| format!("{:.2}%", 100.0 * p.test_acc)),
                e.scale.map_or("–".into(), |s| format!("{s:.3}"))
            );
        }
        println!("{}: report.md, control.json, epochs.csv, {} plots", out.display(), plots.len());
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(StudyCmd::Restore { study_json, out }) = &args.cmd {
        let r = study::restore(study_json, out)?;
        let resumable = if r.resumable.is_empty() {
            String::new()
        } else {
            format!(" and {} unfinished with their last checkpoint ({})", r.resumable.len(), r.resumable.iter().map(|(i, e)| format!("cell {i} at epoch {e}")).collect::<Vec<_>>().join(", "))
        };
        println!("{}: {} cells restored{resumable} from {}; `qcreep study collect {}` writes the reports, `qcreep study --out {} --resume` trains the rest", out.display(), r.cells, study_json.display(), out.display(), out.display());
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(StudyCmd::Collect { dirs, out, fixtures: fx, x_axis, with_checkpoints }) = args.cmd {
        let axis: qcreep_reports::plot::XAxis = x_axis.into();
        let out = out.unwrap_or_else(|| dirs[0].clone());
        let command = format!("qcreep study collect {}", dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(" "));
        let command = if x_axis == XAxisArg::Epochs { command } else { format!("{command} --x-axis {}", axis.name()) };
        let command = if with_checkpoints { format!("{command} --with-checkpoints") } else { command };
        let c = study::collect_with(&dirs, &out, fixtures(fx).as_deref(), &command, axis, with_checkpoints)?;
        print_conclusion(&c, &out);
        if !c.report.missing.is_empty() {
            eprintln!("qcreep: {} planned cells have no result (first: {})", c.report.missing.len(), c.report.missing[0]);
            return Ok(ExitCode::from(1));
        }
        return Ok(ExitCode::SUCCESS);
    }
    let dir = StudyDir::new(&args.out);
    let spec = load_spec(&args, &dir)?;
    let cells = spec.plan();
    if args.plan {
        // Epochs reached: all of a finished cell's, an unfinished one's from its last checkpoint
        // (a progress file that names another cell counts for nothing, as for `--resume`).
        let progress = dir.progress(&cells);
        let reached: Vec<usize> = cells.iter().map(|c| if dir.cell(c.index).exists() { spec.config(c).epochs } else { progress.get(&c.index).map_or(0, |p| p.epochs) }).collect();
        let rows: Vec<serde_json::Value> = cells.iter().map(|c| serde_json::json!({ "index": c.index, "id": c.id, "epochs_reached": reached[c.index], "config": spec.config(c) })).collect();
        for c in cells.iter().filter(|c| !dir.cell(c.index).exists() && reached[c.index] > 0) {
            eprintln!("cell {} ({}): unfinished, {} of {} epochs checkpointed", c.index, c.id, reached[c.index], spec.config(c).epochs);
        }
        // Measured cell costs from --out when it holds this study, else the built-in rates.
        let (done, progress) = match dir.read_design() {
            Ok(Some(d)) if d.spec == spec => (dir.finished().unwrap_or_default(), progress),
            _ => Default::default(),
        };
        let est = study::estimate(&spec, &done, &progress);
        for e in &est {
            let from = match (e.measured_cells, e.in_progress) {
                (0, 0) => "built-in rates (qcreep_study::default_rate)".to_string(),
                (f, p) => format!("rates from {f} finished and {p} unfinished cells in {}, the built-in ones for kinds none ran", dir.root.display()),
            };
            let partial = if e.in_progress > 0 { format!(", {} in progress (their epochs done credited)", e.in_progress) } else { String::new() };
            eprintln!("level {}: {} cells ({} finished{partial}), estimated CPU time {:.2} h in all, {:.2} h left ({from})", e.level, e.cells, e.done, e.cpu_hours, e.cpu_hours_left);
        }
        let (all, left): (f64, f64) = (est.iter().map(|e| e.cpu_hours).sum(), est.iter().map(|e| e.cpu_hours_left).sum());
        eprintln!("all levels: {:.2} CPU hours, {:.2} left (wall time: divide by the cores that run cells at once)", all, left);
        println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "schema": study::DESIGN_SCHEMA, "spec": spec, "cells": rows, "estimate": est }))?);
        return Ok(ExitCode::SUCCESS);
    }
    let had_results = dir.prepare(&spec)?;
    if args.emit.is_some() {
        let exe = std::env::current_exe()?;
        let files = study::emit_slurm(&spec, &dir, &exe)?;
        for f in &files {
            eprintln!("wrote {}", f.display());
        }
        println!("{} cells; submit with: bash {}", cells.len(), dir.root.join("slurm/submit.sh").display());
        return Ok(ExitCode::SUCCESS);
    }
    let mut data = Data::new(args.data.as_deref());
    if let Some(n) = args.cell {
        let Some(cell) = cells.get(n) else { bail!("--cell: expected 0..{}, found {n}", cells.len()) };
        if dir.cell(n).exists() {
            eprintln!("{}: already finished ({})", cell.id, dir.cell(n).display());
            return Ok(ExitCode::SUCCESS);
        }
        let mut held = match claim::claim(&dir.root, n, &cell.id, std::time::Duration::from_secs(args.stale_after))? {
            Claimed::Mine(c) => c,
            Claimed::Held { holder, beat_age_s } => {
                eprintln!("qcreep: cell {n} ({}) not started: it is claimed by {}, heartbeat {beat_age_s} s ago (claim file {}). A claim is stale once its process has exited (same host) or its heartbeat is older than --stale-after {} s.", cell.id, holder.describe(), claim::path(&dir.root, n).display(), args.stale_after);
                return Ok(ExitCode::from(3));
            }
        };
        if dir.cell(n).exists() {
            eprintln!("{}: already finished ({})", cell.id, dir.cell(n).display());
            return Ok(ExitCode::SUCCESS);
        }
        if let Some(h) = &held.took_over {
            eprintln!("cell {n}: took over a stale claim of {}", h.describe());
        }
        eprintln!("cell {n}: {} (claimed by {})", cell.id, claim::Holder::me(&cell.id).describe());
        return match study::run_cell(&spec, cell, &dir, &mut data, &mut |p| {
            held.beat();
            if let Some(d) = &p.done {
                eprintln!("{}", epoch_line(&cell.id, p, d));
            }
        }) {
            Ok(r) => {
                eprintln!("{}", summary(&r));
                Ok(ExitCode::SUCCESS)
            }
            Err(e) => fault(e),
        };
    }
    if had_results && !args.resume {
        bail!("{}: already holds results of this study; pass --resume to continue it or choose another --out", dir.root.display());
    }
    if args.workers == 0 {
        bail!("--workers: expected at least 1, found 0");
    }
    let mut children = Vec::new();
    if args.workers > 1 {
        let threads = std::env::var("RAYON_NUM_THREADS").ok().and_then(|v| v.parse().ok()).unwrap_or_else(|| study::threads_per_worker(args.workers));
        if let Err(e) = study::set_threads(threads) {
            eprintln!("warning: this process keeps its thread pool ({e})");
        }
        let logs = dir.root.join("workers");
        std::fs::create_dir_all(&logs)?;
        let exe = std::env::current_exe()?;
        for k in 1..args.workers {
            let log = logs.join(format!("{k}.log"));
            let f = std::fs::File::create(&log).map_err(|e| anyhow!("{}: {e}", log.display()))?;
            let mut cmd = std::process::Command::new(&exe);
            cmd.arg("study").arg("--out").arg(&args.out).arg("--resume").arg("--no-collect").arg("--stale-after").arg(args.stale_after.to_string());
            if let Some(d) = &args.data {
                cmd.arg("--data").arg(d);
            }
            cmd.env("RAYON_NUM_THREADS", threads.to_string()).stdout(f.try_clone()?).stderr(f);
            children.push((k, log, cmd.spawn().map_err(|e| anyhow!("starting worker {k}: {e}"))?));
            // Let each worker claim its first cell before the next one looks.
            std::thread::sleep(std::time::Duration::from_millis(300));
        }
        eprintln!("{} workers, {threads} thread(s) each; the others' output in {}", args.workers, logs.display());
    }
    let done = dir.finished()?;
    // Each cell weighs its expected CPU time (milliseconds; study::default_rate).
    let weight = |c: &qcreep_study::design::Cell| (1e3 * study::default_cost(&spec.config(c))).ceil() as u64;
    let total: u64 = cells.iter().map(weight).sum();
    let bar = ProgressBar::new(total);
    bar.set_style(ProgressStyle::with_template("[{elapsed_precise}] [{bar:30}] {percent:>3}% ETA {eta_precise}  {prefix}  {msg}").expect("template").progress_chars("=> "));
    let before: u64 = cells.iter().filter(|c| done.contains_key(&c.index)).map(weight).sum();
    bar.set_position(before);
    bar.reset_eta();
    let todo: Vec<_> = cells.iter().filter(|c| !done.contains_key(&c.index)).collect();
    if !done.is_empty() {
        line(&bar, format!("resuming: {} of {} cells finished", done.len(), cells.len()));
    }
    let mut finished = done.len();
    let started = std::time::Instant::now();
    let mut skipped: Vec<String> = Vec::new();
    for cell in todo {
        let base = bar.position();
        let w = weight(cell);
        // Another process (a second worker, a Slurm task) may hold the cell or have finished it.
        let mut held = match claim::claim(&dir.root, cell.index, &cell.id, std::time::Duration::from_secs(args.stale_after))? {
            Claimed::Mine(c) => c,
            Claimed::Held { holder, beat_age_s } => {
                line(&bar, format!("     {}: skipped, claimed by {} (heartbeat {beat_age_s} s ago)", cell.id, holder.describe()));
                skipped.push(cell.id.clone());
                bar.set_position(base + w);
                continue;
            }
        };
        if dir.cell(cell.index).exists() {
            bar.set_position(base + w);
            continue;
        }
        if let Some(h) = &held.took_over {
            line(&bar, format!("     {}: took over a stale claim of {}", cell.id, h.describe()));
        }
        bar.set_prefix(format!("cell {}/{}", finished + 1, cells.len()));
        let mut said_resumed = false;
        let r = study::run_cell(&spec, cell, &dir, &mut data, &mut |p| {
            held.beat();
            if p.resumed_from > 0 && !said_resumed {
                said_resumed = true;
                line(&bar, format!("     {}: resumed from epoch {} of {} (its checkpoint)", cell.id, p.resumed_from, p.epochs));
            }
            // A log (the bar hidden: Slurm output, CI) gets each checkpointed epoch; a terminal
            // has the bar's message.
            if let Some(d) = p.done.as_ref().filter(|_| bar.is_hidden()) {
                eprintln!("     {}", epoch_line(&cell.id, p, d));
            }
            let frac = ((p.epoch - 1) as f64 + p.step as f64 / p.steps.max(1) as f64) / p.epochs.max(1) as f64;
            bar.set_position(base + (frac * w as f64) as u64);
            bar.set_message(format!("{} epoch {}/{} step {}/{}", cell.id, p.epoch, p.epochs, p.step, p.steps));
        });
        match r {
            Ok(r) => {
                finished += 1;
                bar.set_position(base + w);
                // The ETA weighs the cells still to run by their expected CPU time.
                let (run, left) = ((base + w - before) as f64, (total - base - w) as f64);
                let eta = started.elapsed().as_secs_f64() * left / run.max(1.0);
                line(&bar, format!("{:>4}/{} {}; ETA {}", finished, cells.len(), summary(&r), hms(eta)));
            }
            Err(e) => {
                bar.abandon();
                eprintln!("qcreep: cell {} failed; finished cells are kept, rerun with --resume", cell.id);
                return fault(e);
            }
        }
    }
    bar.finish_and_clear();
    let mut worker_failed = false;
    for (k, log, mut child) in children {
        let status = child.wait()?;
        if !status.success() {
            worker_failed = true;
            eprintln!("qcreep: worker {k} exited with {status}; its output: {}", log.display());
        }
    }
    // Cells the other workers held are done now, unless one of them failed.
    let skipped: Vec<String> = skipped.into_iter().filter(|id| cells.iter().find(|c| &c.id == id).is_none_or(|c| !dir.cell(c.index).exists())).collect();
    if args.no_collect {
        return Ok(ExitCode::SUCCESS);
    }
    if !skipped.is_empty() {
        eprintln!("qcreep: {} cells were held by other processes and not run here (first: {}); collect when they finish, or rerun with --resume", skipped.len(), skipped[0]);
    }
    let command = format!("qcreep study --preset {} --out {}", args.preset.as_deref().unwrap_or(&spec.name), args.out.display());
    let c = study::collect(&[args.out.clone()], &args.out, fixtures(args.fixtures.clone()).as_deref(), &command, qcreep_reports::plot::XAxis::Epochs)?;
    print_conclusion(&c, &args.out);
    Ok(if worker_failed { ExitCode::from(1) } else { ExitCode::SUCCESS })
}

/// A finished cell in one line: its final test loss and accuracy, its wall time.
fn summary(r: &qcreep_reports::study::CellRecord) -> String {
    let last = r.epochs.last();
    format!("{}: test loss {:.4}, acc {:.2}% ({:.1} s)", r.id, last.map_or(f64::NAN, |e| e.test_loss), 100.0 * last.map_or(f64::NAN, |e| e.test_acc), r.seconds.unwrap_or(0.0))
}

/// A cell's epoch, trained, tested and checkpointed: what a log of a long cell (a `--cell` run, a
/// Slurm task's output) shows, and when it may be killed without losing the epoch.
fn epoch_line(id: &str, p: &study::CellProgress, d: &study::EpochDone) -> String {
    let eta = if d.epochs_left == 0 { "the last epoch".to_string() } else { format!("{} to go, ETA {}", d.epochs_left, hms(d.eta_seconds())) };
    format!(
        "{id}: epoch {}/{} done (checkpointed): train loss {:.4} acc {:.2}% | test loss {:.4} acc {:.2}% | {:.1} s ({:.1} s an epoch in this run); {eta}",
        p.epoch,
        p.epochs,
        d.train_loss,
        100.0 * d.train_acc,
        d.test_loss,
        100.0 * d.test_acc,
        d.seconds,
        d.mean_seconds
    )
}

fn hms(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// A training fault exits 1; bad input or data exits 2.
fn fault(e: qcreep_study::StudyError) -> Result<ExitCode> {
    match e {
        qcreep_study::StudyError::Train(b @ qcreep_train::TrainError::Fault { .. }) => {
            eprintln!("qcreep: error: {b}");
            Ok(ExitCode::from(1))
        }
        e => Err(e.into()),
    }
}
