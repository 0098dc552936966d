"""Run qcreep's step bench beside the PyTorch and JAX peers on this machine, interleaved, and write
one versioned comparison report (`qcreep.peers/1`, schema below) with the ratios.

Usage (from the repository root, after `cargo build`):
  python3 peers/compare.py [--levels 0,1,2] [--batch 200] [--steps 5] [--reps 3]
                           [--qcreep PATH] [--out reports/peers]
Each repetition runs, per level: `qcreep bench step --level L --batch B --steps S --warmup 1`,
`torch_peer.py bench L B S` and `jax_peer.py bench L B S` (each prints its median seconds a step,
warm-up or compile step excluded), one after the other on the same machine, so a ratio compares
runs made minutes apart under the same load. The ratio of a repetition is qcreep's median over
the peer's; the report keeps every repetition and their median.

qcreep.peers/1:
{ "schema": "qcreep.peers/1", "date": "YYYY-MM-DD", "revision": str, "machine": str,
  "command": str, "versions": {"python", "torch", "jax", "numpy"},
  "batch": int, "steps": int, "reps": int,
  "levels": [ { "level": int, "flops_per_step": f64,   // qcreep's count of its own step

                "seconds": {"qcreep": [f64; reps], "torch": [...], "jax": [...]},  // median s/step
                "ratio_to_torch": [f64; reps], "ratio_to_jax": [f64; reps],      // qcreep / peer
                "median_ratio_to_torch": f64, "median_ratio_to_jax": f64 } ] }
Files are written atomically (temporary file, then rename).
"""
import argparse, datetime, json, os, platform, re, statistics, subprocess, sys, tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def run(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{' '.join(cmd)} exited {p.returncode}:\n{p.stderr[-2000:]}")
    return p.stdout


def peer_seconds(script, level, batch, steps):
    out = run([sys.executable, os.path.join(HERE, script), "bench", str(level), str(batch), str(steps)])
    m = re.search(r"median ([0-9.]+) s/step", out.strip().splitlines()[-1])
    if not m:
        sys.exit(f"{script}: no median on its last line:\n{out[-500:]}")
    return float(m.group(1))


def qcreep_seconds(qcreep, level, batch, steps):
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "step.json")
        run([qcreep, "bench", "step", "--level", str(level), "--batch", str(batch), "--steps", str(steps), "--warmup", "1", "--json", path])
        with open(path) as f:
            r = json.load(f)
    return r["median_s"], r["revision"], r["machine"], r["flops_per_step"]


def write_atomic(path, text):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def markdown(rep):
    v = rep["versions"]
    lines = [f"# qcreep beside PyTorch and JAX ({rep['date']})", "",
             f"Machine: {rep['machine']}; qcreep {rep['revision']}; PyTorch {v['torch']}, JAX {v['jax']}, "
             f"Python {v['python']}. Batch {rep['batch']}, {rep['steps']} timed steps after one warm-up, "
             f"{rep['reps']} interleaved repetitions. Seconds are each run's median step (forward + backward + Adam); "
             "a ratio is qcreep's over the peer's in the same repetition (below 1: qcreep is faster).", "",
             f"Command: `{rep['command']}`", "",
             "| level | qcreep GFLOP/step | qcreep s/step | PyTorch s/step | JAX s/step | qcreep / PyTorch | qcreep / JAX |",
             "|---|---|---|---|---|---|---|"]
    fmt = lambda xs: " / ".join(f"{x:.4g}" for x in xs)
    for l in rep["levels"]:
        s = l["seconds"]
        lines.append(f"| {l['level']} | {l['flops_per_step'] / 1e9:.3g} | {fmt(s['qcreep'])} | {fmt(s['torch'])} | {fmt(s['jax'])} | "
                     f"{fmt(l['ratio_to_torch'])} (median **{l['median_ratio_to_torch']:.3f}**) | "
                     f"{fmt(l['ratio_to_jax'])} (median **{l['median_ratio_to_jax']:.3f}**) |")
    lines += ["", "GFLOP/step is qcreep's count of the work its own step does (the formula in `bench/src/step.rs`); "
              "the peers do more for the same result (docs/spec.md §9). Schema `qcreep.peers/1`: `peers/compare.py`. "
              "Ratios hold for this machine only."]
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--levels", default="0,1,2")
    ap.add_argument("--batch", type=int, default=200)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--qcreep", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")), "debug", "qcreep"))
    ap.add_argument("--out", default=os.path.join(ROOT, "reports", "peers"))
    a = ap.parse_args()
    if not os.access(a.qcreep, os.X_OK):
        sys.exit(f"{a.qcreep}: no qcreep binary (build it with `cargo build`, or pass --qcreep)")
    import numpy, torch, jax  # fail here, before any timing, when a peer is missing
    levels = [int(x) for x in a.levels.split(",")]
    sec = {l: {"qcreep": [], "torch": [], "jax": []} for l in levels}
    revision = machine = None
    flops = {}
    for r in range(a.reps):
        for l in levels:
            q, revision, machine, flops[l] = qcreep_seconds(a.qcreep, l, a.batch, a.steps)
            sec[l]["qcreep"].append(q)
            sec[l]["torch"].append(peer_seconds("torch_peer.py", l, a.batch, a.steps))
            sec[l]["jax"].append(peer_seconds("jax_peer.py", l, a.batch, a.steps))
            print(f"rep {r + 1}/{a.reps} level {l}: qcreep {q:.4f} s, torch {sec[l]['torch'][-1]:.4f} s, jax {sec[l]['jax'][-1]:.4f} s", flush=True)
    out = []
    for l in levels:
        s = sec[l]
        rt = [q / t for q, t in zip(s["qcreep"], s["torch"])]
        rj = [q / j for q, j in zip(s["qcreep"], s["jax"])]
        out.append({"level": l, "flops_per_step": flops[l], "seconds": s, "ratio_to_torch": rt, "ratio_to_jax": rj,
                    "median_ratio_to_torch": statistics.median(rt), "median_ratio_to_jax": statistics.median(rj)})
    rep = {"schema": "qcreep.peers/1", "date": datetime.date.today().isoformat(), "revision": revision,
           "machine": machine, "command": " ".join(["python3 peers/compare.py"] + sys.argv[1:]),
           "versions": {"python": platform.python_version(), "torch": torch.__version__, "jax": jax.__version__, "numpy": numpy.__version__},
           "batch": a.batch, "steps": a.steps, "reps": a.reps, "levels": out}
    os.makedirs(a.out, exist_ok=True)
    write_atomic(os.path.join(a.out, "comparison.json"), json.dumps(rep, indent=1) + "\n")
    write_atomic(os.path.join(a.out, "comparison.md"), markdown(rep))
    print(markdown(rep))


if __name__ == "__main__":
    main()
