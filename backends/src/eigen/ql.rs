//! The per-matrix real symmetric eigensolver: faer's Householder tridiagonalisation, then the
//! implicit QL algorithm with Wilkinson shifts on the tridiagonal matrix (EISPACK's `tql2`, its
//! rotations applied to the eigenvector columns in SIMD), then faer's blocked back-transformation.
//! [`eigh_real`] is the default per-matrix solver; [`super::batched`] solves many at once.
/// `(λ, V)` of a real symmetric `n × n` matrix (row-major, lower triangle read): eigenvalues
/// ascending, `V` row-major with the eigenvectors as columns. The per-matrix solver:
/// [`eigh_real_ql`] (faster than [`eigh_real_faer`](super::faer_evd::eigh_real_faer) for the
/// 128×128 data Hamiltonians: `cargo run -p qcreep-backends --example eigensolvers`,
/// (docs/performance.md, "Design numbers")). Many matrices of one size at once go faster through
/// [`crate::eigen::batched`] (several in the SIMD lanes); all three are checked against each other
/// and for their residuals in `backends/tests/eigen.rs`.
pub fn eigh_real(n: usize, a: &[f64]) -> (Vec<f64>, Vec<f64>) {
    eigh_real_ql(n, a)
}

/// `(λ, V)` of a real symmetric `n × n` matrix (row-major, lower triangle read) by faer's
/// Householder tridiagonalisation, the implicit QL algorithm with Wilkinson shifts on the
/// tridiagonal matrix (EISPACK's `tql2`), its rotations applied to the eigenvector columns in
/// AVX-512 / AVX2 where the CPU has them (detected at run time), and faer's blocked Householder
/// back-transformation. Eigenvalues ascending, `V` row-major with the eigenvectors as columns;
/// non-finite input gives NaN factors (the model's loss is then non-finite, which training
/// reports), as does a QL iteration that does not converge in `30·n` sweeps per eigenvalue.
pub fn eigh_real_ql(n: usize, a: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let (lam, vt) = eigh_real_ql_cols(n, a);
    let mut v = vec![0.0; n * n];
    transpose_square(&vt, &mut v, n);
    (lam, v)
}

/// [`eigh_real_ql`] with `V` column-major (row `j` of the result is eigenvector `j`: `Vᵀ`
/// row-major), as the solver produces it.
pub fn eigh_real_ql_cols(n: usize, a: &[f64]) -> (Vec<f64>, Vec<f64>) {
    use faer::dyn_stack::{MemBuffer, MemStack};
    if n == 0 {
        return (vec![], vec![]);
    }
    let nan = || (vec![f64::NAN; n], vec![f64::NAN; n * n]);
    let scale = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if !scale.is_finite() {
        return nan();
    }
    if scale == 0.0 || n == 1 {
        let mut v = vec![0.0; n * n];
        (0..n).for_each(|i| v[i * n + i] = 1.0);
        return ((0..n).map(|i| a[i * n + i]).collect(), v);
    }
    // Scaled to max |a| = 1: no overflow or underflow in the rotations' square roots.
    let inv = 1.0 / scale;
    let mut t = faer::Mat::<f64>::from_fn(n, n, |i, j| if i >= j { a[i * n + j] * inv } else { 0.0 });
    let par = faer::Par::Seq;
    let bs = faer::linalg::qr::no_pivoting::factor::recommended_block_size::<f64>(n, n);
    let mut hh = faer::Mat::<f64>::zeros(bs, n - 1);
    let req = faer::linalg::evd::tridiag::tridiag_in_place_scratch::<f64>(n, par, Default::default())
        .or(faer::linalg::householder::apply_block_householder_sequence_on_the_left_in_place_scratch::<f64>(n - 1, bs, n));
    let mut mem = MemBuffer::new(req);
    faer::linalg::evd::tridiag::tridiag_in_place(t.as_mut(), hh.as_mut(), par, MemStack::new(&mut mem), Default::default());
    let mut d: Vec<f64> = (0..n).map(|i| t[(i, i)]).collect();
    // e[i] = T[i+1, i], e[n−1] = 0 (tql2's layout after its shift).
    let mut e: Vec<f64> = (0..n).map(|i| if i + 1 < n { t[(i + 1, i)] } else { 0.0 }).collect();
    // Column-major eigenvectors of the tridiagonal matrix, from the identity.
    let mut z = vec![0.0f64; n * n];
    (0..n).for_each(|i| z[i * n + i] = 1.0);
    if !tql2(n, &mut d, &mut e, &mut z) {
        return nan();
    }
    // z is column-major: the Householder sequence is applied to it in place.
    faer::linalg::householder::apply_block_householder_sequence_on_the_left_in_place_with_conj(
        t.as_ref().submatrix(1, 0, n - 1, n - 1),
        hh.as_ref(),
        faer::Conj::No,
        faer::MatMut::from_column_major_slice_mut(&mut z, n, n).subrows_mut(1, n - 1),
        par,
        MemStack::new(&mut mem),
    );
    (d.iter().map(|x| x * scale).collect(), z)
}

/// `B = Aᵀ` for a row-major `n × n` matrix, in 16 × 16 tiles (a plain strided loop was a
/// visible part of the host re-upload pass).
pub fn transpose_square<T: Copy>(a: &[T], b: &mut [T], n: usize) {
    const T_: usize = 16;
    for i0 in (0..n).step_by(T_) {
        for j0 in (0..n).step_by(T_) {
            for i in i0..(i0 + T_).min(n) {
                for j in j0..(j0 + T_).min(n) {
                    b[j * n + i] = a[i * n + j];
                }
            }
        }
    }
}

/// The implicit QL algorithm with Wilkinson shifts (EISPACK `tql2`, Bowdler–Martin–Reinsch–
/// Wilkinson 1968) on the symmetric tridiagonal `(d, e)` (`e[i] = T[i+1, i]`, `e[n−1] = 0`),
/// accumulating its rotations into the column-major `z`; eigenvalues sorted ascending with their
/// columns. `false` when an eigenvalue takes more than `30·n` sweeps.
fn tql2(n: usize, d: &mut [f64], e: &mut [f64], z: &mut [f64]) -> bool {
    struct Op<'a>(usize, &'a mut [f64], &'a mut [f64], &'a mut [f64]);
    impl pulp::WithSimd for Op<'_> {
        type Output = bool;
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _: S) -> bool {
            // Inlined into pulp's `#[target_feature]` entry point: the rotation loop is
            // vectorised for the CPU's widest instruction set. Pulp's scalar fallback (a CPU
            // without AVX2) has no FMA enabled, where `mul_add` is a libm call: products and sums there.
            if S::IS_SCALAR {
                tql2_body::<false>(self.0, self.1, self.2, self.3)
            } else {
                tql2_body::<true>(self.0, self.1, self.2, self.3)
            }
        }
    }
    pulp::Arch::new().dispatch(Op(n, d, e, z))
}

/// Apply the rotations `G_i` on columns `(i, i+1)`, `i = m−1` down to `l`, to the column-major
/// `z` (`n` rows): `z_{i+1} ← s_i z_i + c_i z_{i+1}`, `z_i ← c_i z_i − s_i z_{i+1}`. Rows go in
/// blocks of 32 (four AVX-512 vectors: four independent chains) with the column that the next
/// rotation reads kept in registers, so each rotation costs one load and one store per row
/// instead of two of each.
#[inline(always)]
fn apply_rotations<const F: bool>(n: usize, l: usize, m: usize, rc: &[f64], rs: &[f64], z: &mut [f64]) {
    const W: usize = 32;
    let full = n / W * W;
    for k0 in (0..full).step_by(W) {
        let mut carry: [f64; W] = z[m * n + k0..m * n + k0 + W].try_into().expect("W rows");
        for i in (l..m).rev() {
            let (c, s) = (rc[i], rs[i]);
            let zi: [f64; W] = z[i * n + k0..i * n + k0 + W].try_into().expect("W rows");
            // Fused multiply–adds (the dispatch enables FMA wherever the CPU has it; `F` false
            // on pulp's scalar path).
            let fma = |a: f64, b: f64, c: f64| if F { a.mul_add(b, c) } else { a * b + c };
            let up: [f64; W] = std::array::from_fn(|j| fma(s, zi[j], c * carry[j]));
            z[(i + 1) * n + k0..(i + 1) * n + k0 + W].copy_from_slice(&up);
            carry = std::array::from_fn(|j| fma(c, zi[j], -(s * carry[j])));
        }
        z[l * n + k0..l * n + k0 + W].copy_from_slice(&carry);
    }
    for k in full..n {
        let mut carry = z[m * n + k];
        for i in (l..m).rev() {
            let (c, s) = (rc[i], rs[i]);
            let zi = z[i * n + k];
            z[(i + 1) * n + k] = s * zi + c * carry;
            carry = c * zi - s * carry;
        }
        z[l * n + k] = carry;
    }
}

#[inline(always)]
fn tql2_body<const F: bool>(n: usize, d: &mut [f64], e: &mut [f64], z: &mut [f64]) -> bool {
    let eps = f64::EPSILON;
    let (mut f, mut tst1) = (0.0f64, 0.0f64);
    let (mut rc, mut rs) = (vec![0.0f64; n], vec![0.0f64; n]);
    for l in 0..n {
        tst1 = tst1.max(d[l].abs() + e[l].abs());
        let mut m = l;
        while m < n - 1 && e[m].abs() > eps * tst1 {
            m += 1;
        }
        if m > l {
            let mut sweeps = 0;
            loop {
                sweeps += 1;
                if sweeps > 30 * n {
                    return false;
                }
                // The implicit shift.
                let g = d[l];
                let mut p = (d[l + 1] - g) / (2.0 * e[l]);
                let mut r = (p * p + 1.0).sqrt();
                if p < 0.0 {
                    r = -r;
                }
                d[l] = e[l] / (p + r);
                d[l + 1] = e[l] * (p + r);
                let dl1 = d[l + 1];
                let h = g - d[l];
                for x in d[l + 2..n].iter_mut() {
                    *x -= h;
                }
                f += h;
                // The implicit QL transformation: the rotations of the sweep first (a scalar
                // recurrence), then all of them applied to the columns l..=m of z at once.
                p = d[m];
                let (mut c, mut c2, mut c3) = (1.0f64, 1.0f64, 1.0f64);
                let el1 = e[l + 1];
                let (mut s, mut s2) = (0.0f64, 0.0f64);
                for i in (l..m).rev() {
                    c3 = c2;
                    c2 = c;
                    s2 = s;
                    let g = c * e[i];
                    let h = c * p;
                    r = (p * p + e[i] * e[i]).sqrt();
                    e[i + 1] = s * r;
                    s = e[i] / r;
                    c = p / r;
                    p = c * d[i] - s * g;
                    d[i + 1] = h + s * (c * g + s * d[i]);
                    rc[i] = c;
                    rs[i] = s;
                }
                apply_rotations::<F>(n, l, m, &rc, &rs, z);
                p = -s * s2 * c3 * el1 * e[l] / dl1;
                e[l] = s * p;
                d[l] = c * p;
                if e[l].abs() <= eps * tst1 {
                    break;
                }
            }
        }
        d[l] += f;
        e[l] = 0.0;
    }
    // Ascending, columns with them (selection sort: n swaps at most).
    for i in 0..n.saturating_sub(1) {
        let mut k = i;
        for j in i + 1..n {
            if d[j] < d[k] {
                k = j;
            }
        }
        if k != i {
            d.swap(i, k);
            let (lo, hi) = z.split_at_mut(k * n);
            lo[i * n..(i + 1) * n].swap_with_slice(&mut hi[..n]);
        }
    }
    d.iter().all(|x| x.is_finite())
}

