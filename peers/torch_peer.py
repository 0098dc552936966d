"""HybridNet in PyTorch, the peer qcreep is diffed and timed against.

Two algorithms for the quantum layers (docs/spec.md §2-4), chosen with --algorithm:
  authors  the authors' own way: FlippedQuanv3x3 as a per-patch expectation <phi|O(x)|phi> over
           unfolded patches; SU(N) from the dense Pauli basis and torch.linalg.matrix_exp; the data
           exponential W = expm(i H/L) recomputed inside the L loop (10x per sample, as their code).
  fast     the strongest CPU implementation we could write: quanv as conv2d with the derived
           kernel; W from one real symmetric eigendecomposition per sample; SU(N) generators from a
           sparse Pauli map. The speed comparison (peers/compare.py) times this one.
Subcommands:
  eval   --level L --params P.npz --input X.npz --out Y.npz [--grad] [--dtype f32|f64] [--algorithm A]
         qcreep's eval layout (docs/cli.md): logits, loss (with labels), grad.<key> (with --grad).
  bench  LEVEL BATCH STEPS [--algorithm A]: trains on random data (Adam, lr 5e-4) and prints the
         median seconds per step (forward + backward + Adam) on its last line.
Real quantum parameters and the `code` convention (docs/spec.md §5) only.
"""
import argparse, itertools, time
import numpy as np
import torch
import torch.nn.functional as F

N_FLAT = 12544          # 16 channels x 28 x 28 after two valid 3x3 layers on 32x32
DRU_QUBITS, DRU_L = 7, 10


def pauli_strings(n):
    return [s for s in itertools.product("IXYZ", repeat=n) if set(s) != {"I"}]


def pauli_sparse(n):
    """(rows, cols, phases, string index) of every non-zero of every Pauli string (spec §2 order)."""
    d = 2 ** n
    cols = np.arange(d)
    r_all, c_all, p_all, j_all = [], [], [], []
    for j, s in enumerate(pauli_strings(n)):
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
        r_all.append(cols ^ xmask); c_all.append(cols); p_all.append(phase); j_all.append(np.full(d, j))
    return tuple(np.concatenate(a) for a in (r_all, c_all, p_all, j_all))


def pauli_dense(n, cdtype):
    """The (4^n - 1, d, d) basis as Kronecker products, the authors' construction."""
    P = {"I": np.eye(2), "X": np.array([[0, 1], [1, 0]]), "Y": np.array([[0, -1j], [1j, 0]]), "Z": np.diag([1, -1])}
    out = []
    for s in pauli_strings(n):
        m = np.array([[1.0 + 0j]])
        for ch in s:
            m = np.kron(m, P[ch])
        out.append(m)
    return torch.tensor(np.stack(out), dtype=cdtype)


class SUN(torch.nn.Module):
    """theta (..., 4^n - 1) real -> SU(2^n) = expm(i sum_j theta_j G_j)."""

    def __init__(self, n, algorithm, cdtype):
        super().__init__()
        self.d, self.algorithm, self.cdtype = 2 ** n, algorithm, cdtype
        if algorithm == "authors":
            self.basis = pauli_dense(n, cdtype)
        else:
            r, c, p, j = pauli_sparse(n)
            idx = torch.tensor(np.stack([r * self.d + c, j]), dtype=torch.long)
            self.S = torch.sparse_coo_tensor(idx, torch.tensor(p, dtype=cdtype), (self.d ** 2, 4 ** n - 1)).coalesce()

    def forward(self, theta):
        if self.algorithm == "authors":
            G = torch.einsum("...j,jab->...ab", theta.to(self.cdtype), self.basis)
        else:
            flat = theta.reshape(-1, theta.shape[-1]).to(self.cdtype)
            G = torch.sparse.mm(self.S, flat.T).T.reshape(*theta.shape[:-1], self.d, self.d)
        return torch.linalg.matrix_exp(1j * G)


class Quanv(torch.nn.Module):
    def __init__(self, cin, cout, algorithm, dtype, cdtype):
        super().__init__()
        self.theta = torch.nn.Parameter(torch.randn(cout, cin, 15, dtype=dtype))
        self.bias = torch.nn.Parameter(torch.randn(cout, 1, dtype=dtype))
        self.su4, self.algorithm = SUN(2, algorithm, cdtype), algorithm

    def forward(self, x):
        phi = self.su4(self.theta)[..., :, 0]  # (O, C, 4): SU(4)|00>
        B, C, H, W = x.shape
        if self.algorithm == "fast":
            K = (phi[..., :3, None].conj() * phi[..., None, :3]).real / C
            return F.conv2d(x, K, self.bias[:, 0])
        # Patches (B, C, 9, L) -> 4x4 M zero-padded right and bottom, O = (M + M^T)/2, Re<phi|O|phi>.
        p = F.unfold(x, 3).reshape(B, C, 3, 3, -1)
        M = torch.zeros(B, C, 4, 4, p.shape[-1], dtype=x.dtype)
        M[:, :, :3, :3] = p
        O = (M + M.transpose(2, 3)) / 2
        f = torch.einsum("ocj,bcjkl,ock->bocl", phi.conj(), O.to(phi.dtype), phi).real
        return (f.mean(2) + self.bias).reshape(B, -1, H - 2, W - 2)


class DRU(torch.nn.Module):
    def __init__(self, algorithm, dtype, cdtype):
        super().__init__()
        self.params = torch.nn.Parameter(torch.randn(DRU_L, 4 ** DRU_QUBITS - 1, dtype=dtype))
        self.bias = torch.nn.Parameter(torch.randn(10, dtype=dtype))
        self.su, self.algorithm, self.cdtype = SUN(DRU_QUBITS, algorithm, cdtype), algorithm, cdtype

    def forward(self, v):
        B, d = v.shape[0], 2 ** DRU_QUBITS
        M = F.pad(v, (0, d * d - v.shape[1])).reshape(B, d, d)
        H = (M + M.transpose(1, 2)) / 2
        U = self.su(self.params)  # (L, d, d)
        psi = torch.full((B, d), 1 / np.sqrt(d), dtype=self.cdtype)
        if self.algorithm == "fast":
            lam, Q = torch.linalg.eigh(H)
            Qc, ph = Q.to(self.cdtype), torch.exp(1j * lam / DRU_L).to(self.cdtype)
        for i in range(DRU_L):
            if self.algorithm == "fast":
                psi = torch.einsum("bij,bj->bi", Qc, ph * torch.einsum("bji,bj->bi", Qc, psi))
            else:  # the authors recompute the data exponential inside the loop
                W = torch.linalg.matrix_exp(1j * H.to(self.cdtype) / DRU_L)
                psi = torch.einsum("bij,bj->bi", W, psi)
            psi = psi @ U[i].T
        return psi[:, :10].abs() ** 2 + self.bias


class HybridNet(torch.nn.Module):
    def __init__(self, level, channels=1, algorithm="fast", dtype=torch.float32):
        super().__init__()
        cdtype = torch.complex128 if dtype == torch.float64 else torch.complex64
        if level == 0:
            l1, l2 = torch.nn.Conv2d(channels, 32, 3, dtype=dtype), torch.nn.Conv2d(32, 16, 3, dtype=dtype)
        else:
            l1, l2 = Quanv(channels, 32, algorithm, dtype, cdtype), Quanv(32, 16, algorithm, dtype, cdtype)
        head = torch.nn.Linear(N_FLAT, 10, dtype=dtype) if level < 2 else DRU(algorithm, dtype, cdtype)
        self.layers = torch.nn.Sequential(l1, l2, torch.nn.Flatten(), head)

    def forward(self, x):
        return self.layers(x)


def npz_key(name):
    """Our attribute names to the authors' state_dict names (their quanv weight is `weight`)."""
    return name.replace(".theta", ".weight")


def evaluate(a):
    dtype = torch.float64 if a.dtype == "f64" else torch.float32
    P, X = np.load(a.params), np.load(a.input)
    images = torch.tensor(X["images"], dtype=dtype)
    net = HybridNet(a.level, images.shape[1], a.algorithm, dtype)
    with torch.no_grad():
        for name, p in net.named_parameters():
            v = P[npz_key(name)]
            if np.iscomplexobj(v):
                raise SystemExit(f"{a.params}: {npz_key(name)} is complex; this peer takes real parameters only")
            if tuple(v.shape) != tuple(p.shape):
                raise SystemExit(f"{a.params}: {npz_key(name)} has shape {v.shape}, expected {tuple(p.shape)}")
            p.copy_(torch.tensor(v, dtype=dtype))
    logits = net(images)
    out = {"logits": logits.detach().to(torch.float64).numpy()}
    if "labels" in X.files:
        loss = F.cross_entropy(logits, torch.tensor(X["labels"], dtype=torch.long))
        out["loss"] = np.float64(loss.item())
        if a.grad:
            loss.backward()
            for name, p in net.named_parameters():
                out["grad." + npz_key(name)] = p.grad.to(torch.float64).numpy()
    np.savez(a.out, **out)


def bench(a):
    torch.manual_seed(0)
    m = HybridNet(a.level, 1, a.algorithm)
    opt = torch.optim.Adam(m.parameters(), lr=5e-4)
    x = torch.rand(a.batch, 1, 32, 32) * 2 - 1
    y = torch.randint(0, 10, (a.batch,))
    times = []
    for it in range(a.steps + 1):
        t = time.perf_counter()
        opt.zero_grad()
        loss = F.cross_entropy(m(x), y)
        loss.backward()
        opt.step()
        times.append(time.perf_counter() - t)
        print(f"step {it}: {times[-1]:.3f} s loss {loss.item():.4f}", flush=True)
    print(f"torch {a.algorithm} level {a.level} batch {a.batch}: median {np.median(times[1:]):.4f} s/step")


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
    e.add_argument("--algorithm", choices=["authors", "fast"], default="fast")
    b = sub.add_parser("bench")
    b.add_argument("level", type=int, choices=[0, 1, 2])
    b.add_argument("batch", type=int)
    b.add_argument("steps", type=int)
    b.add_argument("--algorithm", choices=["authors", "fast"], default="fast")
    a = ap.parse_args()
    evaluate(a) if a.cmd == "eval" else bench(a)
