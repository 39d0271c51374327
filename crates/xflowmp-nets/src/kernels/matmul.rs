//! A bounds-checked, safe wrapper over `gemm::gemm` (gemm 0.19, AVX-512 with `x86-v4`).

use super::Par;
use crate::Real;

/// A strided view of an `rows × cols` matrix inside a slice: element `(i, j)` is at
/// `i·rs + j·cs`.
#[derive(Clone, Copy)]
pub struct View<'a, E> {
    /// The storage.
    pub data: &'a [E],
    /// Row stride.
    pub rs: usize,
    /// Column stride.
    pub cs: usize,
}

impl<'a, E> View<'a, E> {
    /// Row-major `rows × cols` (`rs = cols`, `cs = 1`).
    pub fn rm(data: &'a [E], cols: usize) -> Self {
        Self {
            data,
            rs: cols,
            cs: 1,
        }
    }
    /// The transpose of a row-major matrix with `cols` columns.
    pub fn rm_t(data: &'a [E], cols: usize) -> Self {
        Self {
            data,
            rs: 1,
            cs: cols,
        }
    }
    fn check(&self, rows: usize, cols: usize) {
        if rows > 0 && cols > 0 {
            let last = (rows - 1) * self.rs + (cols - 1) * self.cs;
            assert!(last < self.data.len(), "matmul operand too small");
        }
    }
}

/// `dst (m × n, row-major, row stride dst_rs) ← [dst +] lhs (m × k) · rhs (k × n)`.
///
/// Panics only on an internal shape bug (operands smaller than the stated extents), never on
/// user input: callers validate shapes first.
#[allow(clippy::too_many_arguments)]
pub fn matmul<E: Real>(
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [E],
    dst_rs: usize,
    accumulate: bool,
    lhs: View<'_, E>,
    rhs: View<'_, E>,
    par: Par,
) {
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            for i in 0..m {
                dst[i * dst_rs..i * dst_rs + n].fill(E::ZERO);
            }
        }
        return;
    }
    assert!(
        (m - 1) * dst_rs + n <= dst.len(),
        "matmul destination too small"
    );
    lhs.check(m, k);
    rhs.check(k, n);
    let parallelism = match par {
        Par::Seq => gemm::Parallelism::None,
        Par::Rayon => gemm::Parallelism::Rayon(0),
    };
    // SAFETY: the extents of all three operands were checked against their slices above, the
    // destination is uniquely borrowed and does not alias the (shared) operands.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            dst_rs as isize,
            accumulate,
            lhs.data.as_ptr(),
            lhs.cs as isize,
            lhs.rs as isize,
            rhs.data.as_ptr(),
            rhs.cs as isize,
            rhs.rs as isize,
            E::ONE,
            E::ONE,
            false,
            false,
            false,
            parallelism,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_product_and_transposes() {
        // a = [[1,2,3],[4,5,6]] (2×3), b = [[1,0],[0,1],[1,1]] (3×2)
        let a = [1.0f64, 2., 3., 4., 5., 6.];
        let b = [1.0f64, 0., 0., 1., 1., 1.];
        let mut c = [0.0f64; 4];
        matmul(
            2,
            2,
            3,
            &mut c,
            2,
            false,
            View::rm(&a, 3),
            View::rm(&b, 2),
            Par::Seq,
        );
        assert_eq!(c, [4., 5., 10., 11.]);
        // accumulate aᵀ-side: (aᵀ)ᵀ = a via rm_t of the transpose storage
        let at = [1.0f64, 4., 2., 5., 3., 6.]; // 3×2 row-major = aᵀ
        matmul(
            2,
            2,
            3,
            &mut c,
            2,
            true,
            View::rm_t(&at, 2),
            View::rm(&b, 2),
            Par::Rayon,
        );
        assert_eq!(c, [8., 10., 20., 22.]);
    }
}
