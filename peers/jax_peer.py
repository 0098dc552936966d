"""HybridNet in JAX, the second peer: the fast algorithms of torch_peer.py, so the two differ only
by framework. FlippedQuanv3x3 as a convolution with the derived kernel; DataReUploadingLinear with the
data exponential from one real symmetric eigendecomposition per sample; SU(N) generators from the
sparse Pauli map (segment sum). The training step (forward, backward, optax Adam) is one
jit-compiled XLA program.
Subcommands (as torch_peer.py):
  eval   --level L --params P.npz --input X.npz --out Y.npz [--grad] [--dtype f32|f64]
  bench  LEVEL BATCH STEPS: median seconds per step on the last line (step 0 compiles, not counted).
Real quantum parameters and the `code` convention (docs/spec.md §5) only.
"""
import argparse, itertools, sys, time
import numpy as np

import jax
import jax.numpy as jnp

# eval computes in float64 unless asked for f32 (float64 must be switched on before any array).
if sys.argv[1:2] == ["eval"] and "f32" not in sys.argv:
    jax.config.update("jax_enable_x64", True)

N_FLAT = 12544
DRU_QUBITS, DRU_L = 7, 10


def pauli_sparse(n, cdtype):
    """(flat index r*d+c, phase, string index) of every non-zero of every Pauli string (spec §2)."""
    d = 2 ** n
    cols = np.arange(d)
    f_all, p_all, j_all = [], [], []
    for j, s in enumerate(p for p in itertools.product("IXYZ", repeat=n) if set(p) != {"I"}):
        phase = np.ones(d, dtype=complex)
        xmask = 0
        for q, ch in enumerate(s):
            bit = (cols >> (n - 1 - q)) & 1
            if ch in "XY":
                xmask |= 1 << (n - 1 - q)
            if ch == "Y":
                phase *= np.where(bit == 0, 1j, -1j)
            elif ch == "Z":
                phase *= np.where(bit == 0, 1, -1)
        f_all.append((cols ^ xmask) * d + cols); p_all.append(phase); j_all.append(np.full(d, j))
    return (jnp.asarray(np.concatenate(f_all)), jnp.asarray(np.concatenate(p_all), cdtype),
            jnp.asarray(np.concatenate(j_all)), d)


def sun(pm, theta):
    """theta (..., 4^n - 1) real -> expm(i sum_j theta_j G_j), (..., d, d)."""
    f, ph, j, d = pm
    flat = theta.reshape(-1, theta.shape[-1])
    g = jax.vmap(lambda t: jax.ops.segment_sum(ph * t[j], f, num_segments=d * d))(flat).reshape(-1, d, d)
    return jax.scipy.linalg.expm(1j * g).reshape(*theta.shape[:-1], d, d)


def quanv(p, x, pm):
    phi = sun(pm, p["theta"])[..., :, 0]
    K = (phi[..., :3, None].conj() * phi[..., None, :3]).real / x.shape[1]
    return jax.lax.conv_general_dilated(x, K, (1, 1), "VALID") + p["bias"].reshape(1, -1, 1, 1)


def conv(p, x):
    return jax.lax.conv_general_dilated(x, p["w"], (1, 1), "VALID") + p["b"][None, :, None, None]


def dru(p, v, pm):
    B, d = v.shape[0], 2 ** DRU_QUBITS
    cdtype = pm[1].dtype
    M = jnp.pad(v, ((0, 0), (0, d * d - v.shape[1]))).reshape(B, d, d)
    H = (M + jnp.swapaxes(M, 1, 2)) / 2
    lam, Q = jnp.linalg.eigh(H)
    U = sun(pm, p["omega"])
    Qc, ph = Q.astype(cdtype), jnp.exp(1j * lam / DRU_L).astype(cdtype)
    psi = jnp.full((B, d), 1 / np.sqrt(d), dtype=cdtype)
    for i in range(DRU_L):
        psi = jnp.einsum("bij,bj->bi", Qc, ph * jnp.einsum("bji,bj->bi", Qc, psi))
        psi = psi @ U[i].T
    return jnp.abs(psi[:, :10]) ** 2 + p["bias"]


def forward(level, pm4, pm7, p, x):
    h = conv(p["l2"], conv(p["l1"], x)) if level == 0 else quanv(p["l2"], quanv(p["l1"], x, pm4), pm4)
    h = h.reshape(h.shape[0], -1)
    return h @ p["head"]["w"].T + p["head"]["b"] if level < 2 else dru(p["head"], h, pm7)


# Our parameter tree and the authors' PyTorch state_dict names (docs/cli.md).
def keys(level):
    layer = [("w", "weight"), ("b", "bias")] if level == 0 else [("theta", "weight"), ("bias", "bias")]
    head = [("w", "weight"), ("b", "bias")] if level < 2 else [("omega", "params"), ("bias", "bias")]
    return [(l, k, f"layers.{i}.{n}") for l, i, ks in (("l1", 0, layer), ("l2", 1, layer), ("head", 3, head)) for k, n in ks]


def cross_entropy(logits, y):
    return -jnp.mean(jnp.take_along_axis(jax.nn.log_softmax(logits), y[:, None], axis=1))


def evaluate(a):
    dtype = jnp.float64 if a.dtype == "f64" else jnp.float32
    cdtype = jnp.complex128 if a.dtype == "f64" else jnp.complex64
    P, X = np.load(a.params), np.load(a.input)
    p = {"l1": {}, "l2": {}, "head": {}}
    for l, k, name in keys(a.level):
        if np.iscomplexobj(P[name]):
            raise SystemExit(f"{a.params}: {name} is complex; this peer takes real parameters only")
        p[l][k] = jnp.asarray(P[name], dtype)
    pm4 = pauli_sparse(2, cdtype)
    pm7 = pauli_sparse(DRU_QUBITS, cdtype) if a.level == 2 else None
    x = jnp.asarray(X["images"], dtype)
    logits = forward(a.level, pm4, pm7, p, x)
    out = {"logits": np.asarray(logits, np.float64)}
    if "labels" in X.files:
        y = jnp.asarray(X["labels"])
        loss, g = jax.value_and_grad(lambda q: cross_entropy(forward(a.level, pm4, pm7, q, x), y))(p)
        out["loss"] = np.float64(loss)
        if a.grad:
            for l, k, name in keys(a.level):
                out["grad." + name] = np.asarray(g[l][k], np.float64)
    np.savez(a.out, **out)


def bench(a):
    import optax
    level, B = a.level, a.batch
    pm4 = pauli_sparse(2, jnp.complex64)
    pm7 = pauli_sparse(DRU_QUBITS, jnp.complex64) if level == 2 else None
    ks = jax.random.split(jax.random.PRNGKey(0), 8)
    n = jax.random.normal
    if level == 0:
        params = {"l1": {"w": n(ks[0], (32, 1, 3, 3)) / 3, "b": jnp.zeros(32)},
                  "l2": {"w": n(ks[1], (16, 32, 3, 3)) / 17, "b": jnp.zeros(16)}}
    else:
        params = {"l1": {"theta": n(ks[0], (32, 1, 15)), "bias": n(ks[1], (32, 1))},
                  "l2": {"theta": n(ks[2], (16, 32, 15)), "bias": n(ks[3], (16, 1))}}
    params["head"] = ({"w": n(ks[4], (10, N_FLAT)) / 112, "b": jnp.zeros(10)} if level < 2
                      else {"omega": n(ks[5], (DRU_L, 4 ** DRU_QUBITS - 1)), "bias": n(ks[6], (10,))})
    opt = optax.adam(5e-4)
    state = opt.init(params)
    rng = np.random.default_rng(0)
    x = jnp.asarray(rng.uniform(-1, 1, (B, 1, 32, 32)), jnp.float32)
    y = jnp.asarray(rng.integers(0, 10, B))

    @jax.jit
    def step(p, s):
        loss, g = jax.value_and_grad(lambda q: cross_entropy(forward(level, pm4, pm7, q, x), y))(p)
        u, s = opt.update(g, s, p)
        return optax.apply_updates(p, u), s, loss

    times = []
    for it in range(a.steps + 1):
        t = time.perf_counter()
        params, state, loss = step(params, state)
        loss.block_until_ready()
        times.append(time.perf_counter() - t)
        print(f"step {it}: {times[-1]:.3f} s loss {float(loss):.4f}", flush=True)
    print(f"jax fast level {level} batch {B}: median {np.median(times[1:]):.4f} s/step")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("eval")
    e.add_argument("--level", type=int, choices=[0, 1, 2], required=True)
    e.add_argument("--params", required=True)
    e.add_argument("--input", required=True)
    e.add_argument("--out", required=True)
    e.add_argument("--grad", action="store_true")
    e.add_argument("--dtype", choices=["f32", "f64"], default="f64")
    b = sub.add_parser("bench")
    b.add_argument("level", type=int, choices=[0, 1, 2])
    b.add_argument("batch", type=int)
    b.add_argument("steps", type=int)
    a = ap.parse_args()
    evaluate(a) if a.cmd == "eval" else bench(a)
