//! Pauli strings in docs/spec.md §2 order and the generator `Σ_j θ_j G_j`, densely and by the fast
//! `O(n·4^n)` Walsh–Hadamard construction, plus the adjoint of the fast construction.
//!
//! String `j` (0-based, `I…I` removed) is the base-4 number `j + 1` with digits `I=0, X=1, Y=2,
//! Z=3`, qubit 0 the most significant digit and the most significant bit of the basis index.
use crate::C64;
use ndarray::{Array1, Array2};

/// The letters of Pauli string `index` on `n` qubits, qubit 0 first (0=I, 1=X, 2=Y, 3=Z).
pub fn letters(n: usize, index: usize) -> Vec<u8> {
    let mut code = index + 1;
    let mut out = vec![0u8; n];
    for q in (0..n).rev() {
        out[q] = (code % 4) as u8;
        code /= 4;
    }
    out
}

/// The (x-mask, z-mask) of a string: bit `n-1-q` of each mask belongs to qubit `q`.
pub fn masks(n: usize, index: usize) -> (usize, usize) {
    let mut x = 0;
    let mut z = 0;
    for (q, l) in letters(n, index).into_iter().enumerate() {
        let bit = 1 << (n - 1 - q);
        if l == 1 || l == 2 {
            x |= bit;
        }
        if l == 2 || l == 3 {
            z |= bit;
        }
    }
    (x, z)
}

/// The string's name, e.g. `"IX"`.
pub fn name(n: usize, index: usize) -> String {
    letters(n, index).into_iter().map(|l| ['I', 'X', 'Y', 'Z'][l as usize]).collect()
}

fn single(l: u8) -> Array2<C64> {
    let z = C64::new(0.0, 0.0);
    let o = C64::new(1.0, 0.0);
    let i = C64::new(0.0, 1.0);
    match l {
        0 => ndarray::arr2(&[[o, z], [z, o]]),
        1 => ndarray::arr2(&[[z, o], [o, z]]),
        2 => ndarray::arr2(&[[z, -i], [i, z]]),
        _ => ndarray::arr2(&[[o, z], [z, -o]]),
    }
}

fn kron(a: &Array2<C64>, b: &Array2<C64>) -> Array2<C64> {
    let (ar, ac) = a.dim();
    let (br, bc) = b.dim();
    Array2::from_shape_fn((ar * br, ac * bc), |(r, c)| a[[r / br, c / bc]] * b[[r % br, c % bc]])
}

/// Pauli string `index` as a dense matrix by Kronecker products (`P_0 ⊗ P_1 ⊗ …`).
pub fn dense_string(n: usize, index: usize) -> Array2<C64> {
    let ls = letters(n, index);
    let mut m = single(ls[0]);
    for &l in &ls[1..] {
        m = kron(&m, &single(l));
    }
    m
}

/// `Σ_j θ_j G_j` by dense Kronecker products: the slow definition, for small `n` only.
pub fn generator_dense(n: usize, theta: &[C64]) -> Array2<C64> {
    let dim = 1 << n;
    let mut h = Array2::<C64>::zeros((dim, dim));
    for (j, &t) in theta.iter().enumerate() {
        h.scaled_add(t, &dense_string(n, j));
    }
    h
}

fn i_pow(k: u32) -> C64 {
    match k % 4 {
        0 => C64::new(1.0, 0.0),
        1 => C64::new(0.0, 1.0),
        2 => C64::new(-1.0, 0.0),
        _ => C64::new(0.0, -1.0),
    }
}

/// In-place Walsh–Hadamard transform `f(c) = Σ_z a(z) (−1)^{|z∧c|}` (unnormalised).
pub fn wht(a: &mut [C64]) {
    let len = a.len();
    let mut h = 1;
    while h < len {
        for start in (0..len).step_by(2 * h) {
            for k in start..start + h {
                let (u, v) = (a[k], a[k + h]);
                a[k] = u + v;
                a[k + h] = u - v;
            }
        }
        h *= 2;
    }
}

/// Precomputed index of string `j` by masks: `table[x][z] = Some(j)`.
fn mask_table(n: usize) -> Vec<Vec<Option<usize>>> {
    let dim = 1 << n;
    let mut t = vec![vec![None; dim]; dim];
    for j in 0..(dim * dim - 1) {
        let (x, z) = masks(n, j);
        t[x][z] = Some(j);
    }
    t
}

/// `Σ_j θ_j G_j` by the fast transform: `H[c ⊕ x, c] = Σ_z θ(x,z) i^{|x∧z|} (−1)^{|z∧c|}`.
pub fn generator_fast(n: usize, theta: &[C64]) -> Array2<C64> {
    let dim = 1 << n;
    assert_eq!(theta.len(), dim * dim - 1, "θ has 4^n − 1 entries");
    let table = mask_table(n);
    let mut h = Array2::<C64>::zeros((dim, dim));
    let mut buf = vec![C64::new(0.0, 0.0); dim];
    for x in 0..dim {
        for z in 0..dim {
            buf[z] = match table[x][z] {
                Some(j) => theta[j] * i_pow((x & z).count_ones()),
                None => C64::new(0.0, 0.0),
            };
        }
        wht(&mut buf);
        for c in 0..dim {
            h[[c ^ x, c]] = buf[c];
        }
    }
    h
}

/// The adjoint of [`generator_fast`]: `c_j = ⟨G_j, Ḡ⟩_F = Σ_ab conj(G_j)_ab Ḡ_ab`.
///
/// For real θ the gradient is `Re c_j`; for complex θ = α + iβ it is `∂/∂α = Re c_j`,
/// `∂/∂β = Im c_j`.
pub fn generator_adjoint(n: usize, gbar: &Array2<C64>) -> Array1<C64> {
    let dim = 1 << n;
    let table = mask_table(n);
    let mut out = Array1::<C64>::zeros(dim * dim - 1);
    let mut buf = vec![C64::new(0.0, 0.0); dim];
    for x in 0..dim {
        for c in 0..dim {
            buf[c] = gbar[[c ^ x, c]];
        }
        // Σ_c (−1)^{z·c} h(c): the WHT is its own transpose.
        wht(&mut buf);
        for z in 0..dim {
            if let Some(j) = table[x][z] {
                out[j] = i_pow((x & z).count_ones()).conj() * buf[z];
            }
        }
    }
    out
}
