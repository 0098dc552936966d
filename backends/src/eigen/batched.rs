//! The batched real symmetric eigensolver: matrices of one size in the SIMD lanes, `W` a vector
//! and two vectors a group.
//!
//! The level-2 step eigendecomposes 200 independent 128×128 data Hamiltonians. One matrix at a
//! time ([`crate::eigen::eigh_real_ql`]) the implicit QL algorithm is bound by the scalar
//! recurrence of its rotations (a square root and divisions in one dependent chain per
//! rotation) and by streaming the eigenvector matrix through L2 once per sweep. Here:
//!
//! 1. **Interleaved tridiagonalisation.** `W` matrices (8 in float64, 16 in float32) are stored
//!    element by element with the samples in the innermost index (`a[i·n + j][lane]`), so the
//!    Householder reduction `A ← H A H`, `H = I − τ v vᵀ` (LAPACK `dsytd2`, lower triangle only)
//!    is plain lane-wise arithmetic: no horizontal reductions, every operation a
//!    full vector, the lanes' different norms and signs by selects. One pass over the trailing
//!    matrix a step: the rank-2 update of one step and the next step's product `A₂₂v` share it
//!    (each entry updated where the product reads it; the next reflector is made from the
//!    updated column first), with the product's order of operations kept, so the factors are
//!    those of two passes bit for bit.
//! 2. **Interleaved QL recurrence.** EISPACK `tql2` with Wilkinson shifts on the `W` tridiagonal
//!    matrices in lockstep: the lanes share the deflation index `l` and run their sweeps
//!    together (a lane that has converged at `l`, or whose sweep is shorter, is masked: its
//!    rotations are the identity and its `d`, `e` are kept), so one vector square root and one
//!    vector reciprocal serve `W` rotations. A group is two such vectors ([`Real::GROUP`]
//!    matrices), whose recurrences run side by side in one loop body: each is one dependent
//!    chain (square root, division, multiply-adds), and the second fills the first's latency.
//!    Eigenvalues only: a half with a lane that takes step 4 runs the recurrence again,
//!    recording the rotations (recording every time, the per-lane scatter of each `(c, s)` was
//!    almost half the recurrence's time: phase timers in a scratch build of `cargo run -p
//!    qcreep-backends --example eigensolvers`, docs/performance.md, "Design numbers").
//! 3. **Eigenvectors by inverse iteration, interleaved** (every lane whose eigenvalues are all at
//!    least `√ε‖T‖_∞` apart: the data Hamiltonians always are). Per eigenvalue `σ` (sorted
//!    ascending per lane, so column `j` of every lane is its `j`-th eigenvector): `T − σI = PLU`
//!    with partial pivoting by selects, two solves from a fixed start, then Gram–Schmidt against
//!    the eigenvectors whose eigenvalues lie within `‖T‖_∞/4n` (the only ones an error of
//!    `ε‖T‖/gap` can leave it leaning on by more than `8nu`), two eigenvalues at a time: `n²`
//!    divisions and ~`40n²` lane operations a matrix instead of the rotations' `6n³` flops. Then
//!    `V = Q·Z` by applying the reflectors `H₀⋯H_{n−3}` to `Z` for all lanes at once, a block of
//!    four columns in L1 while the reflectors stream past (`2n³` flops a lane, full-vector FMAs,
//!    each reflector's update and the next one's product in one pass).
//! 4. **Otherwise: explicit `Q` and a per-lane replay of the rotations** (a lane with eigenvalues
//!    closer than `√ε‖T‖` — repeated, clustered — or whose last solve did not grow the vector by
//!    `1/(10³nε‖T‖)`). `Q = H₀H₁⋯H_{n−3}` for all lanes at once, a block of four columns at a
//!    time (column `j` meets only the reflectors `k < j`: `4n³/3` flops a lane); then each such
//!    lane's rotations are replayed onto `Q`'s rows a block of 32 rows at a time (32 KB in
//!    float64: L1, on whole cache lines; every rotation of every sweep before the next block):
//!    `V = Q·G₁G₂⋯` directly, the columns permuted with the sorted eigenvalues.
//!
//! The lanes stay independent, bit for bit: a lane's path, its clusters and its arithmetic do not
//! depend on the other lanes ([`eigh_group`] says which path each lane took).
//!
//! Inputs are scaled per lane to `max |a| = 1` (no overflow or underflow in the square roots);
//! a lane with non-finite input, or whose QL iteration does not converge in `30·n` sweeps per
//! eigenvalue, gives NaN factors (as [`crate::eigen::eigh_real_ql`] does); the other lanes are
//! unaffected. Checked against the two per-matrix solvers, for residuals and orthogonality, on
//! the hard-case catalogue of `backends/tests/eigen.rs`, in float64 and float32.

/// The scalar types the solver runs in.
pub trait Real:
    Copy
    + Default
    + Send
    + Sync
    + PartialOrd
    + std::fmt::Debug
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::ops::Neg<Output = Self>
    + 'static
{
    /// Unit roundoff times two (the machine epsilon).
    const EPS: Self;
    /// `0`.
    const ZERO: Self;
    /// `1`.
    const ONE: Self;
    /// Lanes a vector holds (a 512-bit vector's worth, twice under AVX2).
    const LANES: usize;
    /// Matrices a group holds: two lane vectors, whose QL recurrences run interleaved.
    const GROUP: usize;
    /// Rounded from float64.
    fn of(x: f64) -> Self;
    /// Widened to float64.
    fn f64(self) -> f64;
    /// `√x`.
    fn sqrt_(self) -> Self;
    /// `|x|`.
    fn abs_(self) -> Self;
    /// `self·b + c`, fused where the CPU has FMA (the dispatch enables it).
    fn fma(self, b: Self, c: Self) -> Self;
    /// [`Real::fma`] where `F`, else `self·b + c` unfused: pulp's scalar fallback (a CPU
    /// without AVX2 and FMA) runs outside any `#[target_feature]`, where `mul_add` is a libm
    /// call (a third of the counted `eigh.batched` instructions when valgrind ran this path).
    #[inline(always)]
    fn fma_or<const F: bool>(self, b: Self, c: Self) -> Self {
        if F {
            self.fma(b, c)
        } else {
            self * b + c
        }
    }
}

macro_rules! real {
    ($t:ty, $lanes:expr) => {
        impl Real for $t {
            const EPS: Self = <$t>::EPSILON;
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const LANES: usize = $lanes;
            const GROUP: usize = 2 * $lanes;
            #[inline(always)]
            fn of(x: f64) -> Self {
                x as $t
            }
            #[inline(always)]
            fn f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn sqrt_(self) -> Self {
                self.sqrt()
            }
            #[inline(always)]
            fn abs_(self) -> Self {
                self.abs()
            }
            #[inline(always)]
            fn fma(self, b: Self, c: Self) -> Self {
                self.mul_add(b, c)
            }
        }
    };
}

// 8 × f64 and 16 × f32: one 512-bit vector (two 256-bit ones under AVX2).
real!(f64, 8);
real!(f32, 16);

/// One lane vector.
type V<T, const W: usize> = [T; W];

/// A lane vector on its own cache line (`[f64; 8]` alone is 8-byte aligned: every vector load
/// of an unaligned one straddles two lines).
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Al<T, const W: usize>(V<T, W>);

#[inline(always)]
fn splat<T: Copy, const W: usize>(x: T) -> V<T, W> {
    [x; W]
}

#[inline(always)]
fn zip2<T: Copy, const W: usize>(a: V<T, W>, b: V<T, W>, f: impl Fn(T, T) -> T) -> V<T, W> {
    std::array::from_fn(|k| f(a[k], b[k]))
}

#[inline(always)]
fn sel<T: Copy, const W: usize>(m: [bool; W], a: V<T, W>, b: V<T, W>) -> V<T, W> {
    std::array::from_fn(|k| if m[k] { a[k] } else { b[k] })
}

/// Rows of `V` a replay block holds (32 KB in float64).
const ROWS: usize = 32;

/// A column's [`ROWS`] rows on whole cache lines (unaligned, every vector store of the replay
/// straddles two lines: half the store throughput).
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Rows<T>([T; ROWS]);

/// What the QL recurrence recorded for one lane: its sweeps `(l, m)` and their rotations
/// `(c, s)` in application order (`i = m−1` down to `l`).
#[derive(Default)]
struct Rotations<T> {
    sweeps: Vec<(u32, u32)>,
    cs: Vec<(T, T)>,
}

/// The factors of a group: per lane `λ` ascending (`n`, float64) and `Z = V` column-major
/// (`n·n`: column `j`, the eigenvector of `λ_j`, at `j·n..(j+1)·n`).
pub struct GroupOut<'a> {
    /// `λ`, `n`.
    pub lam: &'a mut [f64],
    /// `V` column-major (= `Vᵀ` row-major), `n·n`.
    pub v_cols: &'a mut [f64],
}

/// Eigendecompose `out.len()` (at most `T::GROUP`) real symmetric `n × n` matrices given by
/// `entry(lane, i, j)` (read for `j ≤ i`) at once, in `T`'s precision; `out[lane]` gets the
/// factors. Returns per lane whether its eigenvectors came from inverse iteration (`true`) or
/// from the QL rotations (`false`: eigenvalues closer than `√ε‖T‖`, a failed inverse iteration,
/// or non-finite input).
pub fn eigh_group<T: Real>(n: usize, entry: impl Fn(usize, usize, usize) -> f64, out: &mut [GroupOut<'_>]) -> Vec<bool> {
    eigh_group_rows::<T>(
        n,
        |lane, buf| {
            for i in 0..n {
                for j in 0..=i {
                    buf[i * n + j] = entry(lane, i, j);
                }
            }
        },
        out,
    )
}

/// [`eigh_group`] with the matrices given a lane at a time: `rows(lane, buf)` writes matrix
/// `lane`'s lower triangle into `buf` (`n·n`, row-major; the upper triangle is not read). One
/// call a matrix instead of one an entry (the model's loader, 8 256 entries a matrix through
/// two `dyn` calls each, was a measurable share of a matrix's time, (docs/performance.md, "Design numbers")).
pub fn eigh_group_rows<T: Real>(n: usize, rows: impl Fn(usize, &mut [f64]), out: &mut [GroupOut<'_>]) -> Vec<bool> {
    let count = out.len();
    assert!(count <= T::GROUP, "a group holds at most {} matrices, not {count}", T::GROUP);
    match T::LANES {
        8 => solve::<T, 8>(n, count, &rows, out),
        16 => solve::<T, 16>(n, count, &rows, out),
        w => unreachable!("no {w}-lane instantiation"),
    }
}

/// The tridiagonal form `A = Q T Qᵀ` of one lane ([`tridiagonal_group_rows`]).
pub struct TridiagOut<'a> {
    /// `diag T`, `n`.
    pub d: &'a mut [f64],
    /// The subdiagonal `e_i = T[i+1, i]`, `n` (the last entry 0).
    pub e: &'a mut [f64],
    /// The reflectors `H_k = I − τ_k v_k v_kᵀ` of `Q = H₀H₁⋯H_{n−3}`: `v_k` at `ys[k·n + i]` for
    /// `i ≥ k+1` (`v_k[k+1] = 1`; the entries below are not written), `n·n`.
    pub ys: &'a mut [f64],
    /// `τ_k`, `n − 2`.
    pub tau: &'a mut [f64],
}

/// Steps 1–2 of the solver ([`reduce`]): the tridiagonal form and its reflectors alone, for what
/// needs `exp(isA)` applied to a few vectors rather than `A`'s eigenvectors.
struct TridiagPhase<'a, 'b, T, const W: usize> {
    n: usize,
    count: usize,
    rows: &'a dyn Fn(usize, &mut [f64]),
    out: &'a mut [TridiagOut<'b>],
    _t: std::marker::PhantomData<T>,
}

impl<T: Real, const W: usize> Phase for TridiagPhase<'_, '_, T, W> {
    type Output = ();
    #[inline(always)]
    fn run<const F: bool>(self) {
        let n = self.n;
        let r = reduce::<T, W, F>(n, self.count, self.rows);
        for (lane, o) in self.out.iter_mut().enumerate() {
            let (sc, bad) = (r.scale[lane], r.bad[lane]);
            for i in 0..n {
                o.d[i] = if bad { f64::NAN } else { r.d[i][lane].f64() * sc };
                o.e[i] = if bad { f64::NAN } else if i + 1 < n { r.e[i][lane].f64() * sc } else { 0.0 };
            }
            for k in 0..n.saturating_sub(2) {
                o.tau[k] = if bad { f64::NAN } else { r.tau[k][lane].f64() };
                for i in k + 1..n {
                    o.ys[k * n + i] = r.ys[k * n + i].0[lane].f64();
                }
            }
        }
    }
}

/// The tridiagonal forms `A = Q T Qᵀ` (`Q = H₀⋯H_{n−3}`, Householder, as reflectors) of up to
/// `T::GROUP` real symmetric matrices at once, given as in [`eigh_group_rows`], in `T`'s
/// precision: steps 1–2 of [`eigh_group`] (the same reduction, bit for bit), without the QL
/// recurrence, the eigenvectors and `Q` formed. A lane with non-finite input gets NaN.
pub fn tridiagonal_group_rows<T: Real>(n: usize, rows: impl Fn(usize, &mut [f64]), out: &mut [TridiagOut<'_>]) {
    let count = out.len();
    assert!(count <= T::GROUP, "a group holds at most {} matrices, not {count}", T::GROUP);
    fn halves<T: Real, const W: usize>(n: usize, rows: &dyn Fn(usize, &mut [f64]), out: &mut [TridiagOut<'_>]) {
        for (h, half) in out.chunks_mut(W).enumerate() {
            let first = h * W;
            let count = half.len();
            simd(TridiagPhase::<T, W> { n, count, rows: &|lane, buf| rows(first + lane, buf), out: half, _t: std::marker::PhantomData });
        }
    }
    if n == 0 || count == 0 {
        return;
    }
    match T::LANES {
        8 => halves::<T, 8>(n, &rows, out),
        16 => halves::<T, 16>(n, &rows, out),
        w => unreachable!("no {w}-lane instantiation"),
    }
}

/// `(λ, V column-major)` of every `n × n` matrix of `mats` (row-major, lower triangle read,
/// concatenated): the layout of [`crate::eigen::eigh_real_ql_cols`] per matrix, in groups of
/// `T::GROUP` on the calling thread.
pub fn eigh_real_batch_cols<T: Real>(n: usize, mats: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let nn = n * n;
    let b = mats.len().checked_div(nn).unwrap_or(0);
    let (mut lam, mut v) = (vec![0.0; b * n], vec![0.0; b * nn]);
    let w = T::GROUP;
    for (g, (lg, vg)) in lam.chunks_mut((w * n).max(1)).zip(v.chunks_mut((w * nn).max(1))).enumerate() {
        let mut out: Vec<GroupOut<'_>> = lg.chunks_mut(n).zip(vg.chunks_mut(nn)).map(|(lam, v_cols)| GroupOut { lam, v_cols }).collect();
        let base = g * w;
        eigh_group::<T>(n, |lane, i, j| mats[(base + lane) * nn + i * n + j], &mut out);
    }
    (lam, v)
}

/// [`eigh_real_batch_cols`] in float64, compiled here: callers in crates built at a lower
/// opt-level (the dev profile's 1 for `qcreep-bench`) would otherwise monomorphise the solver
/// with their own settings (the counted `eigh.batched` ran 3× slower that way).
pub fn eigh_real_batch_cols_f64(n: usize, mats: &[f64]) -> (Vec<f64>, Vec<f64>) {
    eigh_real_batch_cols::<f64>(n, mats)
}

/// `(λ, V)` of one real symmetric matrix (row-major, lower triangle read) by this solver, laid
/// out as [`crate::eigen::eigh_real`] (`V` row-major, eigenvectors as columns): a group of one,
/// for comparisons with the per-matrix solvers.
pub fn eigh_real_batched(n: usize, a: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let (lam, cols) = eigh_real_batch_cols_f64(n, a);
    let mut v = vec![0.0; n * n];
    crate::eigen::transpose_square(&cols, &mut v, n);
    (lam, v)
}

/// One phase of the solver, run inside pulp's `#[target_feature]` entry point ([`simd`]):
/// `run` is inlined there, so the lane arrays become the CPU's widest vectors (`F`: fused
/// multiply-adds, see [`Real::fma_or`]). Each phase has an entry point of its own: with all of
/// them in one body, LLVM stopped inlining `array::from_fn` into it (the float32 instance ran
/// 10× slower, every multiply-add a libm call). Nothing inside `run` may sit in a closure that
/// is not inlined either: a closure is a function of its own, outside the entry point.
trait Phase {
    type Output;
    fn run<const F: bool>(self) -> Self::Output;
}

struct Simd<P>(P);

impl<P: Phase> pulp::WithSimd for Simd<P> {
    type Output = P::Output;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) -> P::Output {
        if S::IS_SCALAR {
            self.0.run::<false>()
        } else {
            self.0.run::<true>()
        }
    }
}

/// Run `phase` at the CPU's widest vectors.
fn simd<P: Phase>(phase: P) -> P::Output {
    pulp::Arch::new().dispatch(Simd(phase))
}

/// Steps 1–2 ([`reduce`]).
struct ReducePhase<'a, T, const W: usize> {
    n: usize,
    count: usize,
    rows: &'a dyn Fn(usize, &mut [f64]),
    _t: std::marker::PhantomData<T>,
}

impl<T: Real, const W: usize> Phase for ReducePhase<'_, T, W> {
    type Output = Reduced<T, W>;
    #[inline(always)]
    fn run<const F: bool>(self) -> Reduced<T, W> {
        reduce::<T, W, F>(self.n, self.count, self.rows)
    }
}

/// Step 3 ([`ql_lanes`]).
struct QlPhase<'a, T, const W: usize, const H: usize, const REC: bool> {
    n: usize,
    count: usize,
    d: &'a mut [[V<T, W>; H]],
    e: &'a mut [[V<T, W>; H]],
    rots: &'a mut [Rotations<T>],
    failed: &'a mut [[bool; W]; H],
}

impl<T: Real, const W: usize, const H: usize, const REC: bool> Phase for QlPhase<'_, T, W, H, REC> {
    type Output = ();
    #[inline(always)]
    fn run<const F: bool>(self) {
        ql_lanes::<T, W, H, REC>(self.n, self.count, self.d, self.e, self.rots, self.failed)
    }
}

/// Step 4 ([`finish`]).
struct FinishPhase<'a, 'b, T, const W: usize> {
    n: usize,
    count: usize,
    r: Reduced<T, W>,
    d: &'a [V<T, W>],
    failed: [bool; W],
    out: &'a mut [GroupOut<'b>],
}

impl<T: Real, const W: usize> Phase for FinishPhase<'_, '_, T, W> {
    type Output = [bool; W];
    #[inline(always)]
    fn run<const F: bool>(self) -> [bool; W] {
        finish::<T, W, F>(self.n, self.count, self.r, self.d, self.failed, self.out)
    }
}

/// A half-group after steps 1–2: its tridiagonal matrices, the reflectors, each lane's scale
/// and whether its input was finite.
struct Reduced<T, const W: usize> {
    scale: [f64; W],
    bad: [bool; W],
    d: Vec<V<T, W>>,
    e: Vec<V<T, W>>,
    ys: Vec<Al<T, W>>,
    tau: Vec<V<T, W>>,
}

/// Steps 1–4 on up to `2W` matrices: each half of `W` lanes reduced to tridiagonal form, their
/// QL recurrences interleaved ([`ql_lanes`] with two halves: two independent dependency chains
/// for the CPU to overlap), then each half's eigenvectors. Returns per matrix the path of
/// [`eigh_group`].
fn solve<T: Real, const W: usize>(n: usize, count: usize, rows: &dyn Fn(usize, &mut [f64]), out: &mut [GroupOut<'_>]) -> Vec<bool> {
    if n == 0 || count == 0 {
        return vec![false; count];
    }
    let reduced: Vec<Reduced<T, W>> = (0..count.div_ceil(W))
        .map(|h| {
            let first = h * W;
            simd(ReducePhase::<T, W> { n, count: (count - first).min(W), rows: &|lane, buf| rows(first + lane, buf), _t: std::marker::PhantomData })
        })
        .collect();
    let zero = splat::<T, W>(T::ZERO);
    let (mut d, mut e) = (vec![[zero; 2]; n], vec![[zero; 2]; n]);
    let mut failed = [[true; W]; 2];
    for (h, r) in reduced.iter().enumerate() {
        for i in 0..n {
            d[i][h] = r.d[i];
            e[i][h] = r.e[i];
        }
        failed[h] = r.bad;
    }
    if reduced.len() == 2 {
        simd(QlPhase::<T, W, 2, false> { n, count, d: &mut d, e: &mut e, rots: &mut [], failed: &mut failed });
    } else {
        // One half: its recurrence alone (an empty second half would double the instructions).
        let one = |x: &[V<T, W>; 2]| [x[0]];
        let (mut d1, mut e1, mut f1) = (d.iter().map(one).collect::<Vec<_>>(), e.iter().map(one).collect::<Vec<_>>(), [failed[0]]);
        simd(QlPhase::<T, W, 1, false> { n, count, d: &mut d1, e: &mut e1, rots: &mut [], failed: &mut f1 });
        for (x, y) in d.iter_mut().zip(&d1) {
            x[0] = y[0];
        }
        failed[0] = f1[0];
    }
    let mut paths = Vec::with_capacity(count);
    for ((h, r), out) in reduced.into_iter().enumerate().zip(out.chunks_mut(W)) {
        let count = out.len();
        let lam: Vec<V<T, W>> = d.iter().map(|x| x[h]).collect();
        paths.extend_from_slice(&simd(FinishPhase::<T, W> { n, count, r, d: &lam, failed: failed[h], out })[..count]);
    }
    paths
}

/// Steps 1–2 for `count ≤ W` matrices.
#[inline(always)]
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0)` is true for NaN, on purpose
fn reduce<T: Real, const W: usize, const F: bool>(n: usize, count: usize, rows: &dyn Fn(usize, &mut [f64])) -> Reduced<T, W> {
    // 1. Load each lane's lower triangle scaled to max |a| = 1; a lane with a non-finite entry
    // stays zero.
    let mut scale = [1.0f64; W];
    let mut bad = [false; W];
    let zero = splat::<T, W>(T::ZERO);
    let mut a: Vec<Al<T, W>> = vec![Al(zero); n * n];
    let mut buf = vec![0.0f64; n * n];
    for lane in 0..count {
        rows(lane, &mut buf);
        let (mut m, mut finite) = (0.0f64, true);
        for i in 0..n {
            for &x in &buf[i * n..=i * n + i] {
                finite &= x.is_finite();
                m = m.max(x.abs());
            }
        }
        bad[lane] = !finite;
        if !finite {
            continue;
        }
        if m > 0.0 {
            scale[lane] = m;
        }
        let inv = T::of(1.0 / scale[lane]);
        for i in 0..n {
            for (x, &y) in a[i * n..=i * n + i].iter_mut().zip(&buf[i * n..=i * n + i]) {
                x.0[lane] = T::of(y) * inv;
            }
        }
    }
    // 2. Householder tridiagonalisation, all lanes at once.
    let mut d: Vec<V<T, W>> = vec![zero; n];
    let mut e: Vec<V<T, W>> = vec![zero; n];
    // Reflector k acts on rows k+1..n: v at ys[k·n + i], i ≥ k+1 (v[k+1] = 1); τ at tau[k].
    let mut ys: Vec<Al<T, W>> = vec![Al(zero); n * n];
    let mut tau: Vec<V<T, W>> = vec![zero; n.saturating_sub(2)];
    let mut p: Vec<V<T, W>> = vec![zero; n];
    let mut pn: Vec<V<T, W>> = vec![zero; n];
    let m = n.saturating_sub(2);
    // Each step's product `p = τ A₂₂ v` is accumulated in the pass that applies the previous
    // step's update (one pass over the trailing matrix a step instead of two); the first has a
    // pass of its own. The arithmetic and its order are those of a product after the update, so
    // the factors are the same bit for bit.
    if m > 0 {
        make_reflector::<T, W, F>(n, &a, 0, &mut ys, &mut tau, &mut d, &mut e);
        sym_product::<T, W, F>(n, &a, &ys[..n], 1, &mut p);
    }
    for k in 0..m {
        let lo = k + 1;
        let tl = tau[k];
        let v = &ys[k * n..(k + 1) * n];
        for x in p[lo..n].iter_mut() {
            *x = zip2(*x, tl, |x, t| x * t);
        }
        // w = p − (τ/2)(pᵀv) v, in place of p.
        let mut pv = zero;
        for j in lo..n {
            pv = std::array::from_fn(|q| p[j][q].fma_or::<F>(v[j].0[q], pv[q]));
        }
        let kap: V<T, W> = std::array::from_fn(|q| T::of(0.5) * tl[q] * pv[q]);
        for j in lo..n {
            p[j] = std::array::from_fn(|q| (-kap[q]).fma_or::<F>(v[j].0[q], p[j][q]));
        }
        if k + 1 == m {
            // A₂₂ −= v wᵀ + w vᵀ, its lower triangle: the last update.
            for i in lo..n {
                let (vi, wi) = (v[i].0, p[i]);
                let row = &mut a[i * n + lo..i * n + i + 1];
                for (x, (vj, wj)) in row.iter_mut().zip(v[lo..n].iter().zip(&p[lo..n])) {
                    x.0 = std::array::from_fn(|q| (-wi[q]).fma_or::<F>(vj.0[q], (-vi[q]).fma_or::<F>(wj[q], x.0[q])));
                }
            }
            break;
        }
        // The update of column `lo` first: the next reflector is made from it.
        let (vl, wl) = (v[lo].0, p[lo]);
        for i in lo..n {
            let (vi, wi) = (v[i].0, p[i]);
            let x = &mut a[i * n + lo].0;
            *x = std::array::from_fn(|q| (-wi[q]).fma_or::<F>(vl[q], (-vi[q]).fma_or::<F>(wl[q], x[q])));
        }
        let (done, rest) = ys.split_at_mut((k + 1) * n);
        make_reflector::<T, W, F>(n, &a, k + 1, rest, &mut tau, &mut d, &mut e);
        fused_update_product::<T, W, F>(n, &mut a, &done[k * n..], &p, &rest[..n], lo + 1, &mut pn);
        std::mem::swap(&mut p, &mut pn);
    }
    if n >= 2 {
        d[n - 2] = a[(n - 2) * n + n - 2].0;
        e[n - 2] = a[(n - 1) * n + n - 2].0;
    }
    d[n - 1] = a[(n - 1) * n + n - 1].0;
    Reduced { scale, bad, d, e, ys, tau }
}

/// Householder reflector `k` of the tridiagonalisation from column `k` of `a` (rows `k+1..n`):
/// `d[k]`, `e[k]`, `τ_k` into `tau[k]`, `v` into `ys` (reflector `k`'s column, `ys[i]` for
/// `i ≥ k+1`, `v[k+1] = 1`; `ys` starts at reflector `k`).
#[inline(always)]
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0)` is true for NaN, on purpose
fn make_reflector<T: Real, const W: usize, const F: bool>(n: usize, a: &[Al<T, W>], k: usize, ys: &mut [Al<T, W>], tau: &mut [V<T, W>], d: &mut [V<T, W>], e: &mut [V<T, W>]) {
    let zero = splat::<T, W>(T::ZERO);
    d[k] = a[k * n + k].0;
    let head = a[(k + 1) * n + k].0;
    let mut tail2 = zero;
    for i in k + 2..n {
        let x = a[i * n + k].0;
        tail2 = std::array::from_fn(|q| x[q].fma_or::<F>(x[q], tail2[q]));
    }
    let ident: [bool; W] = std::array::from_fn(|q| !(tail2[q] > T::ZERO));
    let norm: V<T, W> = std::array::from_fn(|q| (head[q] * head[q] + tail2[q]).sqrt_());
    let sign: V<T, W> = std::array::from_fn(|q| if head[q] < T::ZERO { -T::ONE } else { T::ONE });
    let hwb: V<T, W> = std::array::from_fn(|q| head[q] + sign[q] * norm[q]);
    let inv: V<T, W> = std::array::from_fn(|q| if ident[q] { T::ZERO } else { T::ONE / hwb[q] });
    e[k] = std::array::from_fn(|q| if ident[q] { head[q] } else { -sign[q] * norm[q] });
    // τ_faer = ‖v‖²/2 = (1 + ‖tail‖²/hwb²)/2; the LAPACK τ = 1/τ_faer (0 for the identity).
    let tf: V<T, W> = std::array::from_fn(|q| (T::ONE + tail2[q] * inv[q] * inv[q]) * T::of(0.5));
    tau[k] = std::array::from_fn(|q| if ident[q] { T::ZERO } else { T::ONE / tf[q] });
    let col = &mut ys[..n];
    col[k + 1] = Al(splat(T::ONE));
    for i in k + 2..n {
        col[i] = Al(zip2(a[i * n + k].0, inv, |x, s| x * s));
    }
}

/// `p[lo..n] = A[lo..n, lo..n] v` from the lower triangle only (`A` is symmetric; the upper one
/// is never read or updated): row i's `a_ij`, `j < i`, adds `a_ij v_j` to `p_i` and `a_ij v_i`
/// to `p_j`, four rows at a time (independent accumulators, one load and store of `p_j` per four).
#[inline(always)]
fn sym_product<T: Real, const W: usize, const F: bool>(n: usize, a: &[Al<T, W>], v: &[Al<T, W>], lo: usize, p: &mut [V<T, W>]) {
    let zero = splat::<T, W>(T::ZERO);
    for x in p[lo..n].iter_mut() {
        *x = zero;
    }
    let mut i = lo;
    while i + 4 <= n {
        let vi = [v[i].0, v[i + 1].0, v[i + 2].0, v[i + 3].0];
        let mut acc = [zero; 4];
        for j in lo..i {
            let vj = v[j].0;
            let mut pj = p[j];
            for (r, ac) in acc.iter_mut().enumerate() {
                let x = a[(i + r) * n + j].0;
                *ac = std::array::from_fn(|q| x[q].fma_or::<F>(vj[q], ac[q]));
                pj = std::array::from_fn(|q| x[q].fma_or::<F>(vi[r][q], pj[q]));
            }
            p[j] = pj;
        }
        // The 4 × 4 diagonal block, its lower triangle.
        diagonal_block::<T, W, F>(n, a, i, &vi, &mut acc, p);
        i += 4;
    }
    while i < n {
        let vi = v[i].0;
        let mut ac = zero;
        for j in lo..i {
            let (x, vj) = (a[i * n + j].0, v[j].0);
            ac = std::array::from_fn(|q| x[q].fma_or::<F>(vj[q], ac[q]));
            p[j] = std::array::from_fn(|q| x[q].fma_or::<F>(vi[q], p[j][q]));
        }
        let x = a[i * n + i].0;
        ac = std::array::from_fn(|q| x[q].fma_or::<F>(vi[q], ac[q]));
        p[i] = zip2(p[i], ac, |x, y| x + y);
        i += 1;
    }
}

/// The end of a four-row block of [`sym_product`]: its 4 × 4 diagonal block's lower triangle
/// (rows and columns `i..i+4`) into the rows' accumulators `acc`, then those into `p`.
#[inline(always)]
fn diagonal_block<T: Real, const W: usize, const F: bool>(n: usize, a: &[Al<T, W>], i: usize, vi: &[V<T, W>; 4], acc: &mut [V<T, W>; 4], p: &mut [V<T, W>]) {
    for r in 0..4 {
        for c in 0..=r {
            let x = a[(i + r) * n + i + c].0;
            acc[r] = std::array::from_fn(|q| x[q].fma_or::<F>(vi[c][q], acc[r][q]));
            if c < r {
                acc[c] = std::array::from_fn(|q| x[q].fma_or::<F>(vi[r][q], acc[c][q]));
            }
        }
    }
    for (r, ac) in acc.iter().enumerate() {
        p[i + r] = zip2(p[i + r], *ac, |x, y| x + y);
    }
}

/// `A[lo..n, lo..n] −= u wᵀ + w uᵀ` (lower triangle, the update of the reflector `u` before)
/// and, in the same pass, `p = A[lo..n, lo..n] v` of the updated entries for the next reflector
/// `v`: [`sym_product`]'s loop, each entry updated where it is read.
#[inline(always)]
fn fused_update_product<T: Real, const W: usize, const F: bool>(n: usize, a: &mut [Al<T, W>], u: &[Al<T, W>], w: &[V<T, W>], v: &[Al<T, W>], lo: usize, p: &mut [V<T, W>]) {
    let zero = splat::<T, W>(T::ZERO);
    for x in p[lo..n].iter_mut() {
        *x = zero;
    }
    let mut i = lo;
    while i + 4 <= n {
        let vi = [v[i].0, v[i + 1].0, v[i + 2].0, v[i + 3].0];
        let ui = [u[i].0, u[i + 1].0, u[i + 2].0, u[i + 3].0];
        let wi = [w[i], w[i + 1], w[i + 2], w[i + 3]];
        let mut acc = [zero; 4];
        for j in lo..i {
            let (vj, uj, wj) = (v[j].0, u[j].0, w[j]);
            let mut pj = p[j];
            for (r, ac) in acc.iter_mut().enumerate() {
                let y = &mut a[(i + r) * n + j].0;
                let x: V<T, W> = std::array::from_fn(|q| (-wi[r][q]).fma_or::<F>(uj[q], (-ui[r][q]).fma_or::<F>(wj[q], y[q])));
                *y = x;
                *ac = std::array::from_fn(|q| x[q].fma_or::<F>(vj[q], ac[q]));
                pj = std::array::from_fn(|q| x[q].fma_or::<F>(vi[r][q], pj[q]));
            }
            p[j] = pj;
        }
        // The 4 × 4 diagonal block, its lower triangle: updated, then read as `sym_product` does.
        for r in 0..4 {
            for c in 0..=r {
                let y = &mut a[(i + r) * n + i + c].0;
                *y = std::array::from_fn(|q| (-wi[r][q]).fma_or::<F>(ui[c][q], (-ui[r][q]).fma_or::<F>(wi[c][q], y[q])));
            }
        }
        diagonal_block::<T, W, F>(n, a, i, &vi, &mut acc, p);
        i += 4;
    }
    while i < n {
        let (vi, ui, wi) = (v[i].0, u[i].0, w[i]);
        let mut ac = zero;
        for j in lo..=i {
            let (vj, uj, wj) = (v[j].0, u[j].0, w[j]);
            let y = &mut a[i * n + j].0;
            let x: V<T, W> = std::array::from_fn(|q| (-wi[q]).fma_or::<F>(uj[q], (-ui[q]).fma_or::<F>(wj[q], y[q])));
            *y = x;
            ac = std::array::from_fn(|q| x[q].fma_or::<F>(vj[q], ac[q]));
            if j < i {
                p[j] = std::array::from_fn(|q| x[q].fma_or::<F>(vi[q], p[j][q]));
            }
        }
        p[i] = zip2(p[i], ac, |x, y| x + y);
        i += 1;
    }
}

/// Steps 3–4 for a half-group: `d` the eigenvalues the recurrence left (unsorted), `r` the
/// tridiagonal matrices as [`reduce`] left them (inverse iteration reads them), `failed` the
/// lanes the recurrence (or bad input) failed.
#[inline(always)]
fn finish<T: Real, const W: usize, const F: bool>(n: usize, count: usize, r: Reduced<T, W>, d: &[V<T, W>], failed: [bool; W], out: &mut [GroupOut<'_>]) -> [bool; W] {
    let Reduced { scale, bad, d: d0, e: e0, ys, tau } = r;
    let zero = splat::<T, W>(T::ZERO);
    // Each lane's ‖T‖_∞.
    let tnorm: V<T, W> = std::array::from_fn(|q| {
        let mut m = T::ZERO;
        for i in 0..n {
            let t = d0[i][q].abs_() + e0[i][q].abs_() + if i > 0 { e0[i - 1][q].abs_() } else { T::ZERO };
            if t > m {
                m = t;
            }
        }
        m
    });
    // 4. Per lane: the eigenvalues sorted, and the path its eigenvectors take.
    let mut orders: Vec<Vec<usize>> = vec![Vec::new(); count];
    let mut sorted: Vec<V<T, W>> = vec![zero; n];
    let mut inverse = [false; W];
    let floor = T::EPS.sqrt_();
    for lane in 0..count {
        if failed[lane] {
            continue;
        }
        let lam: Vec<f64> = d.iter().map(|x| x[lane].f64() * scale[lane]).collect();
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&x, &y| lam[x].total_cmp(&lam[y]));
        for (j, &k) in order.iter().enumerate() {
            sorted[j][lane] = d[k][lane];
            out[lane].lam[j] = lam[k];
        }
        let t = tnorm[lane];
        inverse[lane] = t > T::ZERO && (1..n).all(|j| sorted[j][lane] - sorted[j - 1][lane] >= floor * t);
        orders[lane] = order;
    }
    // 4a. Inverse iteration in the lanes whose gaps allow it, then V = Q·Z by the reflectors.
    let mut z: Vec<Al<T, W>> = Vec::new();
    if inverse.iter().any(|&x| x) {
        z = vec![Al(zero); n * n];
        let ok = inverse_iteration::<T, W, F>(n, &d0, &e0, &sorted, tnorm, inverse, &mut z);
        for (x, ok) in inverse.iter_mut().zip(ok) {
            *x &= ok;
        }
        apply_q::<T, W, F>(n, &ys, &tau, &mut z);
    }
    // 4b. The other lanes: Q explicitly, all lanes at once; the rotations replayed onto its rows.
    let replayed = (0..count).any(|q| !failed[q] && !inverse[q]);
    let mut q: Vec<Al<T, W>> = Vec::new();
    let mut rots: Vec<Rotations<T>> = Vec::new();
    if replayed {
        // The rotations, from the recurrence run again on the same tridiagonal matrices: the
        // same operations on the same inputs, so the eigenvalues sorted in 4 are these
        // rotations' bit for bit.
        rots = (0..count).map(|_| Rotations::default()).collect();
        let (mut d2, mut e2, mut failed2) = (d0.iter().map(|x| [*x]).collect::<Vec<_>>(), e0.iter().map(|x| [*x]).collect::<Vec<_>>(), [bad]);
        simd(QlPhase::<T, W, 1, true> { n, count, d: &mut d2, e: &mut e2, rots: &mut rots, failed: &mut failed2 });
        debug_assert!(failed2[0] == failed && (0..n).all(|i| (0..count).all(|l| failed[l] || d2[i][0][l].f64().to_bits() == d[i][l].f64().to_bits())), "the recorded recurrence differs from the first");
        q = vec![Al(zero); n * n];
        form_q::<T, W, F>(n, &ys, &tau, &mut q);
    }
    drop(ys);
    let mut zl = if replayed { vec![T::ZERO; n * n] } else { Vec::new() };
    for (lane, o) in out.iter_mut().enumerate() {
        if failed[lane] {
            o.lam.fill(f64::NAN);
            o.v_cols.fill(f64::NAN);
            continue;
        }
        if inverse[lane] {
            for (o, x) in o.v_cols.iter_mut().zip(&z) {
                *o = x.0[lane].f64();
            }
        } else {
            replay::<T, W, F>(n, &rots[lane], &orders[lane], &q, lane, &mut zl);
            for (o, x) in o.v_cols.iter_mut().zip(&zl) {
                *o = x.f64();
            }
        }
    }
    inverse
}

/// An eigenvector is orthogonalised against those of the eigenvalues within `‖T‖_∞/(ORTOL_N·n)`
/// of its own (pairwise, not chained into clusters as in LAPACK `dstein`): its `ε‖T‖/gap` error
/// leaves it leaning on the others by at most `ORTOL_N·n·ε = 8·n·u`, the residual bound the
/// solvers are held to (`backends/tests/eigen.rs`). For `n = 128` the window is `0.00195‖T‖`.
/// `‖T‖` counts the outliers: the model's data Hamiltonians have their bulk within ±11 and two
/// eigenvalues at −81 and 51. The window was chosen from scratch measurements of `max |VᵀV − I|`
/// and the inverse iteration's time on eight of them (from `bench step --level 2`), by window
/// (docs/performance.md, "Design numbers"); a fixed `0.002‖T‖` left small matrices short of `8·n·u`.
const ORTOL_N: f64 = 4.0;

/// Solves per eigenvector: the first from a fixed start, the second from its normalised result.
const SOLVES: usize = 2;

/// The eigenvectors of `W` tridiagonal matrices (`d`, `e` as for [`ql_lanes`], before it) for
/// their eigenvalues `lam` (ascending per lane) by inverse iteration, in the lanes of `use_`;
/// column `j` of `z` (column-major, lane-interleaved) gets lane `q`'s eigenvector of `lam[j][q]`.
///
/// Per eigenvalue `σ`: `T − σI = PLU` by Gaussian elimination with partial pivoting (pivots
/// below `ε‖T‖_∞` raised to it), then [`SOLVES`] solves, each result normalised; then
/// Gram–Schmidt against the earlier eigenvectors within `‖T‖/(ORTOL_N·n)` ([`ORTOL_N`]) and
/// normalised again. (No
/// orthogonalisation between the solves: with every gap at least `√ε‖T‖` one solve already
/// amplifies the wanted eigenvector `1/√ε` times more than any other.)
/// `n²` divisions and ~`40n²` lane operations a matrix, against `6n³` flops for replaying
/// the QL rotations. The caller gives this path only lanes whose gaps are all at least
/// `√ε‖T‖_∞`, so an eigenvector's error before orthogonalisation (`ε‖T‖/gap`) stays below
/// `√ε`. Returns the lanes whose last solve grew the unit vector by at least
/// `1/(10³·n·ε‖T‖_∞)` (the eigenvalue is one of `T` to within `10³·n·ε‖T‖_∞`) with a finite
/// result: the others must take the QL path.
#[inline(always)]
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(gap < tol)`: a NaN gap leaves the window
fn inverse_iteration<T: Real, const W: usize, const F: bool>(n: usize, d: &[V<T, W>], e: &[V<T, W>], lam: &[V<T, W>], tnorm: V<T, W>, use_: [bool; W], z: &mut [Al<T, W>]) -> [bool; W] {
    let zero = splat::<T, W>(T::ZERO);
    let pert: V<T, W> = std::array::from_fn(|q| T::EPS * tnorm[q]);
    let ortol: V<T, W> = std::array::from_fn(|q| tnorm[q] / T::of(ORTOL_N * n as f64));
    let least: V<T, W> = std::array::from_fn(|q| T::ONE / (T::of(1e3 * n as f64) * T::EPS * tnorm[q]));
    // A fixed start, the same for every eigenvector: a hash of the row, uniform in (−1, 1), unit.
    let raw: Vec<f64> = (0..n as u64)
        .map(|i| {
            let mut h = (i + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            h = (h ^ (h >> 31)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            h ^= h >> 29;
            (h >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        })
        .collect();
    let rn = raw.iter().map(|x| x * x).sum::<f64>().sqrt();
    let start: Vec<T> = raw.iter().map(|x| T::of(x / rn)).collect();
    let mut st = Factors::<T, W, 2>::new(n);
    let mut xs: [Vec<Al<T, W>>; 2] = [vec![Al(zero); n], vec![Al(zero); n]];
    let mut ok = use_;
    let mut c = [0usize; W];
    let mut j = 0;
    while j < n {
        // Two eigenvalues at once where there are two left (their recurrences are independent
        // dependency chains: the pair fills the pipeline one alone leaves idle).
        let pair = j + 1 < n;
        let growth: [V<T, W>; 2] = if pair {
            factor_and_solve::<T, W, F, 2>(n, d, e, [lam[j], lam[j + 1]], pert, &start, &mut st, &mut xs)
        } else {
            let mut one = Factors::<T, W, 1>::new(n);
            let g = factor_and_solve::<T, W, F, 1>(n, d, e, [lam[j]], pert, &start, &mut one, std::array::from_mut(&mut xs[0]));
            [g[0], zero]
        };
        for (p, g) in growth.iter().enumerate().take(if pair { 2 } else { 1 }) {
            let jj = j + p;
            // Lane q's eigenvectors c[q]..jj have eigenvalues within ‖T‖/(ORTOL_N·n) of σ (c[q] = jj:
            // none, or a lane not on this path).
            for q in 0..W {
                if !use_[q] {
                    c[q] = jj;
                }
                while c[q] < jj && !(lam[jj][q] - lam[c[q]][q] < ortol[q]) {
                    c[q] += 1;
                }
                // NaN or ∞ growth fails the lane.
                if !(g[q] >= least[q] && g[q].f64().is_finite()) {
                    ok[q] = false;
                }
            }
            let lo = *c.iter().min().expect("W ≥ 1");
            let x = &mut xs[p];
            if lo < jj {
                orthogonalise::<T, W, F>(n, z, lo, jj, &c, x);
                normalise::<T, W, F>(x, std::array::from_fn(|q| c[q] < jj));
            }
            z[jj * n..(jj + 1) * n].copy_from_slice(x);
        }
        j += if pair { 2 } else { 1 };
    }
    ok
}

/// `T − σ_p I = P_p L_p U_p` for `P` shifts at once: row `k` of `U_p` is `(u0, u1, u2)` at
/// columns `k, k+1, k+2` (`u0i = 1/u0`), `mlt` the multipliers, `swp` the row interchanges.
struct Factors<T, const W: usize, const P: usize> {
    u0i: Vec<[V<T, W>; P]>,
    u1: Vec<[V<T, W>; P]>,
    u2: Vec<[V<T, W>; P]>,
    mlt: Vec<[V<T, W>; P]>,
    swp: Vec<[[bool; W]; P]>,
}

impl<T: Real, const W: usize, const P: usize> Factors<T, W, P> {
    fn new(n: usize) -> Self {
        let z = [splat::<T, W>(T::ZERO); P];
        Factors { u0i: vec![z; n], u1: vec![z; n], u2: vec![z; n], mlt: vec![z; n], swp: vec![[[false; W]; P]; n] }
    }
}

/// For `P` shifts `s`: factor `T − σI` (pivots below `pert` raised to it), then [`SOLVES`]
/// solves from `start`, each result normalised into `xs[p]`; returns the last solve's growth.
#[inline(always)]
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)] // `p` indexes several arrays at once
fn factor_and_solve<T: Real, const W: usize, const F: bool, const P: usize>(n: usize, d: &[V<T, W>], e: &[V<T, W>], s: [V<T, W>; P], pert: V<T, W>, start: &[T], st: &mut Factors<T, W, P>, xs: &mut [Vec<Al<T, W>>; P]) -> [V<T, W>; P] {
    let zero = splat::<T, W>(T::ZERO);
    let neg: V<T, W> = std::array::from_fn(|q| -pert[q]);
    let raise = |p: V<T, W>| -> V<T, W> {
        let small: [bool; W] = std::array::from_fn(|q| p[q].abs_() < pert[q]);
        let below: [bool; W] = std::array::from_fn(|q| p[q] < T::ZERO);
        sel(small, sel(below, neg, pert), p)
    };
    let mut alpha: [V<T, W>; P] = std::array::from_fn(|p| std::array::from_fn(|q| d[0][q] - s[p][q]));
    let mut beta = [e[0]; P];
    for k in 0..n - 1 {
        let (cc, en) = (e[k], e[k + 1]);
        for p in 0..P {
            let an: V<T, W> = std::array::from_fn(|q| d[k + 1][q] - s[p][q]);
            let al = alpha[p];
            let sw: [bool; W] = std::array::from_fn(|q| cc[q].abs_() > al[q].abs_());
            let pv = raise(sel(sw, cc, al));
            let pi: V<T, W> = std::array::from_fn(|q| T::ONE / pv[q]);
            let m: V<T, W> = zip2(sel(sw, al, cc), pi, |a, r| a * r);
            st.u0i[k][p] = pi;
            st.u1[k][p] = sel(sw, an, beta[p]);
            st.u2[k][p] = sel(sw, en, zero);
            st.mlt[k][p] = m;
            st.swp[k][p] = sw;
            let b = beta[p];
            // Swapped: (β − m·a_{k+1}, −m·e_{k+1}); not: (a_{k+1} − m·β, e_{k+1}).
            let (f1, f2) = (sel(sw, an, b), sel(sw, b, an));
            alpha[p] = std::array::from_fn(|q| (-m[q]).fma_or::<F>(f1[q], f2[q]));
            let me: V<T, W> = std::array::from_fn(|q| -(m[q] * en[q]));
            beta[p] = sel(sw, me, en);
        }
    }
    for p in 0..P {
        st.u0i[n - 1][p] = std::array::from_fn(|q| T::ONE / raise(alpha[p])[q]);
    }
    for x in xs.iter_mut() {
        for (xi, &b) in x.iter_mut().zip(start) {
            xi.0 = splat(b);
        }
    }
    let mut growth = [zero; P];
    for _ in 0..SOLVES {
        for k in 0..n - 1 {
            for p in 0..P {
                let x = &mut xs[p];
                let (a, b, m, sw) = (x[k].0, x[k + 1].0, st.mlt[k][p], st.swp[k][p]);
                let (hi, lo) = (sel(sw, b, a), sel(sw, a, b));
                x[k].0 = hi;
                x[k + 1].0 = std::array::from_fn(|q| (-m[q]).fma_or::<F>(hi[q], lo[q]));
            }
        }
        for p in 0..P {
            let x = &mut xs[p];
            x[n - 1].0 = zip2(x[n - 1].0, st.u0i[n - 1][p], |x, r| x * r);
            if n >= 2 {
                let k = n - 2;
                let x1 = x[k + 1].0;
                x[k].0 = std::array::from_fn(|q| (-st.u1[k][p][q]).fma_or::<F>(x1[q], x[k].0[q]) * st.u0i[k][p][q]);
            }
        }
        for k in (0..n.saturating_sub(2)).rev() {
            for p in 0..P {
                let x = &mut xs[p];
                let (x1, x2) = (x[k + 1].0, x[k + 2].0);
                let (u1, u2, r) = (st.u1[k][p], st.u2[k][p], st.u0i[k][p]);
                x[k].0 = std::array::from_fn(|q| (-u2[q]).fma_or::<F>(x2[q], (-u1[q]).fma_or::<F>(x1[q], x[k].0[q])) * r[q]);
            }
        }
        for p in 0..P {
            growth[p] = normalise::<T, W, F>(&mut xs[p], [true; W]);
        }
    }
    growth
}

/// `x ← x / ‖x‖₂` in the lanes of `m` (the others unchanged, bit for bit: a lane's result must
/// not depend on what its neighbours' clusters ask for); returns the norms.
#[inline(always)]
fn normalise<T: Real, const W: usize, const F: bool>(x: &mut [Al<T, W>], m: [bool; W]) -> V<T, W> {
    let mut ss = splat::<T, W>(T::ZERO);
    for v in x.iter() {
        ss = std::array::from_fn(|q| v.0[q].fma_or::<F>(v.0[q], ss[q]));
    }
    let norm: V<T, W> = std::array::from_fn(|q| ss[q].sqrt_());
    let inv: V<T, W> = std::array::from_fn(|q| if m[q] { T::ONE / norm[q] } else { T::ONE });
    for v in x.iter_mut() {
        v.0 = zip2(v.0, inv, |x, s| x * s);
    }
    norm
}

/// Gram–Schmidt of `x` against columns `lo..j` of `z`, in lane `q` only against the columns
/// from `c[q]` on, in blocks of four columns aligned to multiples of four (classical within a
/// block: four independent dot products in one pass over the rows; modified between blocks).
/// The blocks do not depend on `lo`, and a lane with nothing to remove in a block is selected
/// through unchanged, so a lane's result does not depend on its neighbours' clusters, bit for
/// bit.
#[inline(always)]
fn orthogonalise<T: Real, const W: usize, const F: bool>(n: usize, z: &[Al<T, W>], lo: usize, j: usize, c: &[usize; W], x: &mut [Al<T, W>]) {
    let mut b = lo - lo % 4;
    while b < j {
        match (j - b).min(4) {
            4 => ortho_block::<T, W, F, 4>(n, z, b, c, x),
            3 => ortho_block::<T, W, F, 3>(n, z, b, c, x),
            2 => ortho_block::<T, W, F, 2>(n, z, b, c, x),
            _ => ortho_block::<T, W, F, 1>(n, z, b, c, x),
        }
        b += 4;
    }
}

/// One block of [`orthogonalise`]: columns `b..b + M` of `z`.
#[inline(always)]
fn ortho_block<T: Real, const W: usize, const F: bool, const M: usize>(n: usize, z: &[Al<T, W>], b: usize, c: &[usize; W], x: &mut [Al<T, W>]) {
    let live: [[bool; W]; M] = std::array::from_fn(|m| std::array::from_fn(|q| b + m >= c[q]));
    let any: [bool; W] = std::array::from_fn(|q| live.iter().any(|l| l[q]));
    if !any.iter().any(|&a| a) {
        return;
    }
    let mut dot = [splat::<T, W>(T::ZERO); M];
    for r in 0..n {
        let xr = x[r].0;
        for m in 0..M {
            let v = z[(b + m) * n + r].0;
            dot[m] = std::array::from_fn(|q| v[q].fma_or::<F>(xr[q], dot[m][q]));
        }
    }
    let coef: [V<T, W>; M] = std::array::from_fn(|m| std::array::from_fn(|q| if live[m][q] { -dot[m][q] } else { T::ZERO }));
    for r in 0..n {
        let mut y = x[r].0;
        for m in 0..M {
            let v = z[(b + m) * n + r].0;
            y = std::array::from_fn(|q| coef[m][q].fma_or::<F>(v[q], y[q]));
        }
        x[r].0 = sel(any, y, x[r].0);
    }
}

/// Columns of `Q` a block of [`form_q`] holds (32 KB of lane vectors: L1).
const QCOLS: usize = 4;

/// `Q = H₀H₁⋯H_{n−3}` (`H_k = I − τ_k v_k v_kᵀ`, `v_k` on rows `k+1..n` with `v_k[k+1] = 1`,
/// `τ_k = tau[k]`, 0 for the identity) explicitly for all lanes at once, column-major
/// (`q[j·n + i]` = `Q_ij`), a block of [`QCOLS`] columns at a time: the block stays in L1 while
/// the reflectors stream past it, and column `j` meets only the reflectors `k < j`
/// (`H_k e_j = e_j` for `k ≥ j`): `4n³/3` flops a lane, every one a full-vector FMA. Each
/// reflector's update of the block and the block's product with the next reflector are one pass.
#[inline(always)]
fn form_q<T: Real, const W: usize, const F: bool>(n: usize, ys: &[Al<T, W>], tau: &[V<T, W>], q: &mut [Al<T, W>]) {
    let zero = splat::<T, W>(T::ZERO);
    let one = splat::<T, W>(T::ONE);
    for j0 in (0..n).step_by(QCOLS) {
        let c = QCOLS.min(n - j0);
        let blk = &mut q[j0 * n..(j0 + c) * n];
        for (jj, col) in blk.chunks_mut(n).enumerate() {
            for (i, x) in col.iter_mut().enumerate() {
                x.0 = if i == j0 + jj { one } else { zero };
            }
        }
        // Reflectors k ≤ j0 + c − 2 (the block's last column) and k ≤ n − 3.
        let kend = (j0 + c).saturating_sub(1).min(n.saturating_sub(2));
        reflect_block::<T, W, F>(n, ys, tau, blk, kend);
    }
}

/// `Z ← Q·Z = H₀H₁⋯H_{n−3} Z` in place (`z` column-major, lane-interleaved, as [`form_q`]'s
/// `q`), a block of [`QCOLS`] columns at a time: every column meets every reflector, `2n³`
/// flops a lane, all full-vector FMAs.
#[inline(always)]
fn apply_q<T: Real, const W: usize, const F: bool>(n: usize, ys: &[Al<T, W>], tau: &[V<T, W>], z: &mut [Al<T, W>]) {
    for blk in z.chunks_mut(QCOLS * n) {
        reflect_block::<T, W, F>(n, ys, tau, blk, n.saturating_sub(2));
    }
}

/// The block's columns (`blk`: `blk.len() / n` of them, at most [`QCOLS`], column-major) ←
/// `H₀H₁⋯H_{kend−1}` times them, the last reflector first: dispatched to a const column count so
/// the per-column accumulators live in registers (a loop over a runtime count kept them on the
/// stack, (docs/performance.md, "Design numbers")).
#[inline(always)]
fn reflect_block<T: Real, const W: usize, const F: bool>(n: usize, ys: &[Al<T, W>], tau: &[V<T, W>], blk: &mut [Al<T, W>], kend: usize) {
    match blk.len() / n {
        4 => reflect_cols::<T, W, F, 4>(n, ys, tau, blk, kend),
        3 => reflect_cols::<T, W, F, 3>(n, ys, tau, blk, kend),
        2 => reflect_cols::<T, W, F, 2>(n, ys, tau, blk, kend),
        1 => reflect_cols::<T, W, F, 1>(n, ys, tau, blk, kend),
        c => unreachable!("a block of {c} columns"),
    }
}

/// [`reflect_block`] for `C` columns. Each reflector's update of the block and the block's
/// product with the next reflector are one pass (rows ≥ k + 1 are read once a reflector instead
/// of twice; row k is not touched by reflector k).
#[inline(always)]
fn reflect_cols<T: Real, const W: usize, const F: bool, const C: usize>(n: usize, ys: &[Al<T, W>], tau: &[V<T, W>], blk: &mut [Al<T, W>], kend: usize) {
    let zero = splat::<T, W>(T::ZERO);
    if kend == 0 {
        return;
    }
    let blk = &mut blk[..C * n];
    // acc_c = Σ_i v_k[i] Z_ic for the next reflector k; the first one's by itself, each later
    // one's in the same pass as the update by the reflector before it.
    let mut acc = [zero; C];
    let k = kend - 1;
    for i in k + 1..n {
        let vi = ys[k * n + i].0;
        for cc in 0..C {
            let x = blk[cc * n + i].0;
            acc[cc] = std::array::from_fn(|l| vi[l].fma_or::<F>(x[l], acc[cc][l]));
        }
    }
    for k in (0..kend).rev() {
        // Z_ic −= τ_k acc_c v_k[i]
        let t: [V<T, W>; C] = std::array::from_fn(|cc| std::array::from_fn(|l| -(acc[cc][l] * tau[k][l])));
        let v = &ys[k * n..(k + 1) * n];
        if k == 0 {
            for cc in 0..C {
                let tc = t[cc];
                for (x, vi) in blk[cc * n + k + 1..(cc + 1) * n].iter_mut().zip(&v[k + 1..]) {
                    x.0 = std::array::from_fn(|l| tc[l].fma_or::<F>(vi.0[l], x.0[l]));
                }
            }
            break;
        }
        let u = &ys[(k - 1) * n..k * n];
        let uk = u[k].0;
        for cc in 0..C {
            let x = blk[cc * n + k].0;
            acc[cc] = std::array::from_fn(|l| uk[l] * x[l]);
        }
        for i in k + 1..n {
            let (vi, ui) = (v[i].0, u[i].0);
            for cc in 0..C {
                let x: V<T, W> = std::array::from_fn(|l| t[cc][l].fma_or::<F>(vi[l], blk[cc * n + i].0[l]));
                blk[cc * n + i].0 = x;
                acc[cc] = std::array::from_fn(|l| ui[l].fma_or::<F>(x[l], acc[cc][l]));
            }
        }
    }
}

/// EISPACK `tql2` on `H·W` tridiagonal matrices `(d, e)` (`e[i] = T[i+1, i]`, `e[n−1] = 0`;
/// matrix `h·W + q` in half `h`, lane `q`) in lockstep; eigenvalues left unsorted in `d`, the
/// rotations in `rots` (indexed by matrix) where `REC` (`rots` is not touched otherwise). A lane
/// that takes more than `30·n` sweeps for one eigenvalue is marked in `failed` and stops
/// rotating.
///
/// The halves are two `W`-lane vectors whose rotations are computed side by side in one loop
/// body: the recurrence is one dependent chain of a square root, a division and four
/// multiply-adds per rotation, so a second, independent chain fills the latency (one `2W`-lane
/// array instead made LLVM spill or scalarise). Recording is the other cost: scattering every
/// lane's `(c, s)` into its own list was almost half the recurrence's time (the module docs), so
/// the solver runs without it, and again with it only for a half that has a lane to replay.
#[inline(always)]
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > tol)`: NaN counts as converged (and fails later)
#[allow(clippy::needless_range_loop)] // `h` indexes several arrays of halves at once
fn ql_lanes<T: Real, const W: usize, const H: usize, const REC: bool>(n: usize, count: usize, d: &mut [[V<T, W>; H]], e: &mut [[V<T, W>; H]], rots: &mut [Rotations<T>], failed: &mut [[bool; W]; H]) {
    let zero = splat::<T, W>(T::ZERO);
    let one = splat::<T, W>(T::ONE);
    let used = |h: usize, q: usize| h * W + q < count;
    let mut f = [zero; H];
    let mut tst1 = [zero; H];
    let (mut rc, mut rs) = if REC { (vec![[one; H]; n], vec![[zero; H]; n]) } else { (Vec::new(), Vec::new()) };
    for l in 0..n {
        for h in 0..H {
            tst1[h] = std::array::from_fn(|q| {
                let t = d[l][h][q].abs_() + e[l][h][q].abs_();
                if t > tst1[h][q] { t } else { tst1[h][q] }
            });
        }
        // Each lane's split point m ≥ l; m = l: converged (or a lane that is not in use).
        let mut m = [[l; W]; H];
        for h in 0..H {
            for q in 0..W {
                if !used(h, q) || failed[h][q] {
                    continue;
                }
                let mq = &mut m[h][q];
                while *mq < n - 1 && e[*mq][h][q].abs_() > T::EPS * tst1[h][q] {
                    *mq += 1;
                }
            }
        }
        let mut sweeps = [[0usize; W]; H];
        loop {
            // Count the sweep of every lane still working at l; one past the limit fails it.
            for h in 0..H {
                for q in 0..W {
                    if m[h][q] > l {
                        sweeps[h][q] += 1;
                        if sweeps[h][q] > 30 * n {
                            failed[h][q] = true;
                            m[h][q] = l;
                        }
                    }
                }
            }
            let active: [[bool; W]; H] = std::array::from_fn(|h| std::array::from_fn(|q| m[h][q] > l));
            if !active.iter().flatten().any(|&x| x) {
                break;
            }
            // The implicit shift.
            let mut dl1 = [zero; H];
            for h in 0..H {
                let g = d[l][h];
                let el = e[l][h];
                let pp: V<T, W> = std::array::from_fn(|q| (d[l + 1][h][q] - g[q]) / (T::of(2.0) * el[q]));
                let r: V<T, W> = std::array::from_fn(|q| {
                    let r = (pp[q] * pp[q] + T::ONE).sqrt_();
                    if pp[q] < T::ZERO { -r } else { r }
                });
                let dl: V<T, W> = std::array::from_fn(|q| el[q] / (pp[q] + r[q]));
                dl1[h] = std::array::from_fn(|q| el[q] * (pp[q] + r[q]));
                let hv: V<T, W> = std::array::from_fn(|q| if active[h][q] { g[q] - dl[q] } else { T::ZERO });
                d[l][h] = sel(active[h], dl, d[l][h]);
                d[l + 1][h] = sel(active[h], dl1[h], d[l + 1][h]);
                for x in d[l + 2..n].iter_mut() {
                    x[h] = zip2(x[h], hv, |x, h| x - h);
                }
                f[h] = zip2(f[h], hv, |f, h| f + h);
            }
            // The sweep i = m−1 … l, masked per lane, both halves in one loop body.
            let mut p: [V<T, W>; H] = std::array::from_fn(|h| std::array::from_fn(|q| d[m[h][q]][h][q]));
            let (mut c, mut c2, mut c3) = ([one; H], [one; H], [one; H]);
            let (mut s, mut s2) = ([zero; H], [zero; H]);
            let el1 = e[l + 1];
            let mmax = *m.iter().flatten().max().expect("W ≥ 1");
            for i in (l..mmax).rev() {
                let ei = e[i];
                let di = d[i];
                for h in 0..H {
                    let act: [bool; W] = std::array::from_fn(|q| i < m[h][q]);
                    let (ei, di, c_, s_, p_) = (ei[h], di[h], c[h], s[h], p[h]);
                    let gg: V<T, W> = std::array::from_fn(|q| c_[q] * ei[q]);
                    let hh: V<T, W> = std::array::from_fn(|q| c_[q] * p_[q]);
                    let rr: V<T, W> = std::array::from_fn(|q| (p_[q] * p_[q] + ei[q] * ei[q]).sqrt_());
                    let inv: V<T, W> = std::array::from_fn(|q| T::ONE / rr[q]);
                    let e1: V<T, W> = std::array::from_fn(|q| s_[q] * rr[q]);
                    let sn: V<T, W> = std::array::from_fn(|q| ei[q] * inv[q]);
                    let cn: V<T, W> = std::array::from_fn(|q| p_[q] * inv[q]);
                    let pn: V<T, W> = std::array::from_fn(|q| cn[q] * di[q] - sn[q] * gg[q]);
                    let d1: V<T, W> = std::array::from_fn(|q| hh[q] + sn[q] * (cn[q] * gg[q] + sn[q] * di[q]));
                    c3[h] = sel(act, c2[h], c3[h]);
                    c2[h] = sel(act, c_, c2[h]);
                    s2[h] = sel(act, s_, s2[h]);
                    e[i + 1][h] = sel(act, e1, e[i + 1][h]);
                    d[i + 1][h] = sel(act, d1, d[i + 1][h]);
                    c[h] = sel(act, cn, c_);
                    s[h] = sel(act, sn, s_);
                    p[h] = sel(act, pn, p_);
                    if REC {
                        rc[i][h] = c[h];
                        rs[i][h] = s[h];
                    }
                }
            }
            for h in 0..H {
                let pe: V<T, W> = std::array::from_fn(|q| -s[h][q] * s2[h][q] * c3[h][q] * el1[h][q] * e[l][h][q] / dl1[h][q]);
                e[l][h] = sel(active[h], zip2(s[h], pe, |s, p| s * p), e[l][h]);
                d[l][h] = sel(active[h], zip2(c[h], pe, |c, p| c * p), d[l][h]);
            }
            for h in 0..H {
                for q in 0..W {
                    if !used(h, q) || !active[h][q] {
                        continue;
                    }
                    if REC {
                        let rot = &mut rots[h * W + q];
                        rot.sweeps.push((l as u32, m[h][q] as u32));
                        for i in (l..m[h][q]).rev() {
                            rot.cs.push((rc[i][h][q], rs[i][h][q]));
                        }
                    }
                    if !(e[l][h][q].abs_() > T::EPS * tst1[h][q]) {
                        m[h][q] = l;
                    }
                }
            }
        }
        for h in 0..H {
            d[l][h] = zip2(d[l][h], f[h], |x, f| x + f);
            e[l][h] = zero;
        }
    }
    for h in 0..H {
        for q in 0..W {
            if used(h, q) && d.iter().any(|x| !x[h][q].f64().is_finite()) {
                failed[h][q] = true;
            }
        }
    }
}

/// `V = Q·G₁G₂⋯` (every recorded rotation applied to the rows of the lane's `Q`) with its
/// columns in `order`, column-major, a block of [`ROWS`] rows at a time (the block stays in L1
/// for all rotations).
#[inline(always)]
fn replay<T: Real, const W: usize, const F: bool>(n: usize, rot: &Rotations<T>, order: &[usize], q: &[Al<T, W>], lane: usize, z: &mut [T]) {
    let mut buf: Vec<Rows<T>> = vec![Rows([T::ZERO; ROWS]); n];
    for k0 in (0..n).step_by(ROWS) {
        for (j, Rows(col)) in buf.iter_mut().enumerate() {
            *col = [T::ZERO; ROWS];
            for (x, y) in col.iter_mut().zip(&q[j * n + k0..(j + 1) * n]) {
                *x = y.0[lane];
            }
        }
        let mut at = 0;
        for &(l, m) in &rot.sweeps {
            let (l, m) = (l as usize, m as usize);
            let mut carry = buf[m].0;
            for (i, &(c, s)) in (l..m).rev().zip(&rot.cs[at..at + (m - l)]) {
                let zi = buf[i].0;
                let next = &mut buf[i + 1].0;
                // Plain loops (`array::from_fn` of 32 is not always inlined into the SIMD entry
                // point, and outside it `mul_add` is a libm call). The carried column's chain is
                // one FMA a rotation (`c·z_i` first, off the chain).
                for r in 0..ROWS {
                    let (x, y) = (zi[r], carry[r]);
                    next[r] = c.fma_or::<F>(y, s * x);
                    carry[r] = (-s).fma_or::<F>(y, c * x);
                }
            }
            buf[l] = Rows(carry);
            at += m - l;
        }
        let rows = ROWS.min(n - k0);
        for (j, &k) in order.iter().enumerate() {
            z[j * n + k0..j * n + k0 + rows].copy_from_slice(&buf[k].0[..rows]);
        }
    }
}
