//! Dense matrix products for the hand-written kernels (the editor's jets in
//! `idrag-field`, the fused training step in `idrag-train`), through `gemm`
//! (AVX-512 or FMA micro-kernels, chosen at run time).

use gemm::{Parallelism, gemm};

/// Rows per parallel chunk of the batched kernels (meshing's values, the fused
/// training step): large enough for efficient products, small enough that a chunk's
/// activations stay in cache; fixed, so that sums do not depend on the thread count.
pub const ROW_CHUNK: usize = 256;

/// On how many threads a [`product`] runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Threads {
    /// This thread (the caller already runs in parallel, one chunk per task).
    One,
    /// All of rayon's threads.
    All,
    /// All of them when the product has more than 2²¹ multiply-adds; this thread
    /// below, where the threads' start-up costs more than it saves (measured on the
    /// edit kernel's products, 4 × 256).
    BySize,
}

/// `f32` or `f64`.
pub trait Element: Copy + Send + Sync + 'static {
    const ZERO: Self;
    const ONE: Self;
    /// The nearest value to `v` (weights are kept in `f64` and converted once).
    fn of(v: f64) -> Self;
}

impl Element for f32 {
    const ZERO: f32 = 0.0;
    const ONE: f32 = 1.0;
    fn of(v: f64) -> f32 {
        v as f32
    }
}

impl Element for f64 {
    const ZERO: f64 = 0.0;
    const ONE: f64 = 1.0;
    fn of(v: f64) -> f64 {
        v
    }
}

/// `dst[m, n] (row-major) = [dst +] lhs · rhs` (`+` with `accumulate`), each operand
/// given as `(values, row stride, column stride)`, so transposes are strides; on
/// `threads`.
///
/// Panics if a slice is too short for its dimensions and strides (a caller's bug).
pub fn product<T: Element>(
    (m, n, k): (usize, usize, usize),
    dst: &mut [T],
    accumulate: bool,
    (lhs, lhs_rs, lhs_cs): (&[T], usize, usize),
    (rhs, rhs_rs, rhs_cs): (&[T], usize, usize),
    threads: Threads,
) {
    if m == 0 || n == 0 {
        return;
    }
    let last = |rows: usize, cols: usize, rs: usize, cs: usize| (rows - 1) * rs + (cols - 1) * cs;
    assert!(dst.len() > last(m, n, n, 1), "product: dst too short");
    if k == 0 {
        if !accumulate {
            dst[..m * n].fill(T::ZERO);
        }
        return;
    }
    assert!(
        lhs.len() > last(m, k, lhs_rs, lhs_cs),
        "product: lhs too short"
    );
    assert!(
        rhs.len() > last(k, n, rhs_rs, rhs_cs),
        "product: rhs too short"
    );
    let parallel = match threads {
        Threads::One => false,
        Threads::All => true,
        Threads::BySize => m * n * k > 1 << 21,
    };
    let parallelism = if parallel {
        Parallelism::Rayon(0)
    } else {
        Parallelism::None
    };
    // SAFETY: the asserts above keep every index the strides reach inside the
    // slices, and `dst` does not alias `lhs` or `rhs` (it is borrowed mutably).
    unsafe {
        gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            lhs.as_ptr(),
            lhs_cs as isize,
            lhs_rs as isize,
            rhs.as_ptr(),
            rhs_cs as isize,
            rhs_rs as isize,
            if accumulate { T::ONE } else { T::ZERO },
            T::ONE,
            false,
            false,
            false,
            parallelism,
        );
    }
}

/// Factors a symmetric positive definite `A` (row-major `[n, n]`) in place: its
/// lower triangle becomes `L` with `A = L Lᵀ` (the upper triangle is left as it
/// was); `None` when `A` is not numerically positive definite.
pub fn cholesky(a: &mut [f64], n: usize) -> Option<()> {
    for i in 0..n {
        for k in 0..=i {
            let s = a[i * n + k] - (0..k).map(|p| a[i * n + p] * a[k * n + p]).sum::<f64>();
            if i == k {
                if !(s > 0.0 && s.is_finite()) {
                    return None;
                }
                a[i * n + i] = s.sqrt();
            } else {
                a[i * n + k] = s / a[k * n + k];
            }
        }
    }
    Some(())
}

/// Solves `L y = b` by forward substitution, `L` the lower triangle of `l`
/// (row-major `[n, n]`, as [`cholesky`] leaves it; the upper triangle is not read).
pub fn solve_lower(l: &[f64], n: usize, mut b: Vec<f64>) -> Vec<f64> {
    for i in 0..n {
        b[i] = (b[i] - (0..i).map(|p| l[i * n + p] * b[p]).sum::<f64>()) / l[i * n + i];
    }
    b
}

/// Solves `A x = b` for a symmetric positive definite `A` (row-major `[n, n]`,
/// overwritten by its Cholesky factor `L`, `A = L Lᵀ`); `None` when `A` is not
/// numerically positive definite. For the small normal equations of
/// Levenberg–Marquardt (edits, reconstruction): a few hundred unknowns at most.
pub fn cholesky_solve(a: &mut [f64], n: usize, b: Vec<f64>) -> Option<Vec<f64>> {
    cholesky(a, n)?;
    let b = solve_lower(a, n, b);
    Some(solve_lower_transposed(a, n, b))
}

/// Solves `Lᵀ x = b` by back substitution, `L` the lower triangle of `l` (as
/// [`cholesky`] leaves it).
pub fn solve_lower_transposed(l: &[f64], n: usize, mut b: Vec<f64>) -> Vec<f64> {
    for i in (0..n).rev() {
        b[i] = (b[i] - (i + 1..n).map(|p| l[p * n + i] * b[p]).sum::<f64>()) / l[i * n + i];
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_with_strides_match_the_definition() {
        // a [2, 3], b [3, 2]; bᵀ stored as [2, 3].
        let a = [1.0f64, 2.0, 3.0, 4.0, 5.0, 6.0];
        let bt = [7.0f64, 9.0, 11.0, 8.0, 10.0, 12.0];
        let mut c = [1.0f64; 4];
        let one = Threads::One;
        product((2, 2, 3), &mut c, false, (&a, 3, 1), (&bt, 1, 3), one);
        assert_eq!(c, [58.0, 64.0, 139.0, 154.0]);
        // aᵀ · aᵀᵀ = aᵀ a, accumulated onto what is there.
        let mut d = [1.0f64; 9];
        let all = Threads::All;
        product((3, 3, 2), &mut d, true, (&a, 1, 3), (&a, 3, 1), all);
        assert_eq!(d[0], 1.0 + 1.0 + 16.0);
        assert_eq!(d[5], 1.0 + 2.0 * 3.0 + 5.0 * 6.0);
    }
}
