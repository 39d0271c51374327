//! The Cholesky factorisation `P = L Lᵀ` of a symmetric positive definite banded matrix, for
//! the unconstrained minimiser `x = −P⁻¹ c` of the projection's objective `½xᵀPx + cᵀx`.
//!
//! The projection's `P = 2(I + w_v D₁ᵀD₁ + w_a D₂ᵀD₂)` couples samples at most two apart, so
//! its half-bandwidth `b` is 2: factor and solve cost `O(n b²)` and `O(n b)`, against an
//! interior-point setup (ordering, equilibration, an LDL of the KKT system) for the same answer.

use clarabel::algebra::CscMatrix;

/// `L` of `P = L Lᵀ`, row `i` holding `L[i, i−b ..= i]` (entries left of column 0 unused).
#[derive(Debug, Clone)]
pub(crate) struct BandCholesky {
    n: usize,
    /// Half-bandwidth `b`: `P[i, j] = 0` for `|i − j| > b`.
    b: usize,
    l: Vec<f64>,
}

impl BandCholesky {
    /// Factors `p` (its upper triangle, as clarabel reads it; `n × n`). `None` when `p` is not
    /// square, has a non-finite entry, or is not numerically positive definite: the caller
    /// then solves another way.
    pub fn factor(p: &CscMatrix<f64>) -> Option<Self> {
        let n = p.n;
        if p.m != n || p.colptr.len() != n + 1 {
            return None;
        }
        let upper = |col: usize| {
            (p.colptr[col]..p.colptr[col + 1])
                .map(move |k| (p.rowval[k], p.nzval[k]))
                .filter(move |&(row, _)| row <= col)
        };
        let b = (0..n)
            .flat_map(|col| upper(col).map(move |(row, _)| col - row))
            .max()
            .unwrap_or(0);
        let w = b + 1;
        // Lower triangle of P in band storage: P[i, j] (j ≤ i) at i·w + (j + b − i).
        let mut l = vec![0.0; n * w];
        for col in 0..n {
            for (row, v) in upper(col) {
                if !v.is_finite() {
                    return None;
                }
                l[col * w + (row + b - col)] += v;
            }
        }
        for i in 0..n {
            for j in i.saturating_sub(b)..=i {
                let from = i.saturating_sub(b).max(j.saturating_sub(b));
                let mut s = l[i * w + (j + b - i)];
                for k in from..j {
                    s -= l[i * w + (k + b - i)] * l[j * w + (k + b - j)];
                }
                if i == j {
                    if !(s > 0.0 && s.is_finite()) {
                        return None;
                    }
                    l[i * w + b] = s.sqrt();
                } else {
                    l[i * w + (j + b - i)] = s / l[j * w + b];
                }
            }
        }
        Some(Self { n, b, l })
    }

    /// `x = P⁻¹ r` by the two triangular solves `L y = r`, `Lᵀ x = y`. `None` on a length
    /// other than `n`.
    pub fn solve(&self, r: &[f64]) -> Option<Vec<f64>> {
        let (n, b, w) = (self.n, self.b, self.b + 1);
        if r.len() != n {
            return None;
        }
        let mut y = r.to_vec();
        for i in 0..n {
            let lo = i.saturating_sub(b);
            let s: f64 = (lo..i)
                .zip(&y[lo..i])
                .fold(y[i], |s, (k, yk)| s - self.l[i * w + (k + b - i)] * yk);
            y[i] = s / self.l[i * w + b];
        }
        for i in (0..n).rev() {
            let hi = (i + b + 1).min(n);
            let s: f64 = (i + 1..hi)
                .zip(&y[i + 1..hi])
                .fold(y[i], |s, (k, yk)| s - self.l[k * w + (i + b - k)] * yk);
            y[i] = s / self.l[i * w + b];
        }
        Some(y)
    }
}

/// `P x` for `P` given by its upper triangle (symmetric).
pub(crate) fn symmetric_product(p: &CscMatrix<f64>, x: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; p.m];
    for col in 0..p.n {
        for k in p.colptr[col]..p.colptr[col + 1] {
            let (row, v) = (p.rowval[k], p.nzval[k]);
            if row < col {
                out[row] += v * x[col];
                out[col] += v * x[row];
            } else if row == col {
                out[row] += v * x[col];
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The upper triangle of a dense symmetric matrix as CSC.
    fn upper_csc(a: &[Vec<f64>]) -> CscMatrix<f64> {
        let n = a.len();
        let (mut i, mut j, mut v) = (Vec::new(), Vec::new(), Vec::new());
        for (r, row) in a.iter().enumerate() {
            for (c, &x) in row.iter().enumerate() {
                if r <= c && x != 0.0 {
                    i.push(r);
                    j.push(c);
                    v.push(x);
                }
            }
        }
        CscMatrix::new_from_triplets(n, n, i, j, v)
    }

    #[test]
    fn solves_a_pentadiagonal_system_to_rounding() {
        // P = I + 3 D₂ᵀD₂ for the second-difference rows (1, −2, 1): half-bandwidth 2.
        let n = 40;
        let mut a = vec![vec![0.0; n]; n];
        for (i, row) in a.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        for r in 0..n - 2 {
            let d = [(r, 1.0), (r + 1, -2.0), (r + 2, 1.0)];
            for &(u, cu) in &d {
                for &(v, cv) in &d {
                    a[u][v] += 3.0 * cu * cv;
                }
            }
        }
        let p = upper_csc(&a);
        let f = BandCholesky::factor(&p).expect("positive definite");
        assert_eq!(f.b, 2);
        let x_true: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let r = symmetric_product(&p, &x_true);
        let x = f.solve(&r).expect("length n");
        for (a, b) in x.iter().zip(&x_true) {
            assert!((a - b).abs() < 1e-12, "{a} {b}");
        }
        // The product helper against the dense matrix.
        for (i, row) in a.iter().enumerate() {
            let dense: f64 = row.iter().zip(&x_true).map(|(p, x)| p * x).sum();
            assert!((dense - r[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn hand_computed_two_by_two() {
        // P = [[4, 2], [2, 3]] = L Lᵀ with L = [[2, 0], [1, √2]]; P⁻¹ (2, 1) = (0.5, 0).
        let p = upper_csc(&[vec![4.0, 2.0], vec![2.0, 3.0]]);
        let f = BandCholesky::factor(&p).expect("positive definite");
        assert_eq!(f.l[f.b], 2.0);
        assert!((f.l[2 * (f.b + 1) - 2] - 1.0).abs() < 1e-15);
        let x = f.solve(&[2.0, 1.0]).expect("length 2");
        assert!((x[0] - 0.5).abs() < 1e-15 && x[1].abs() < 1e-15, "{x:?}");
        assert!(f.solve(&[1.0]).is_none());
    }

    #[test]
    fn indefinite_or_non_finite_matrices_are_refused() {
        assert!(BandCholesky::factor(&upper_csc(&[vec![1.0, 2.0], vec![2.0, 1.0]])).is_none());
        assert!(BandCholesky::factor(&upper_csc(&[vec![f64::NAN]])).is_none());
        let rect = CscMatrix::new_from_triplets(2, 3, vec![0], vec![0], vec![1.0]);
        assert!(BandCholesky::factor(&rect).is_none());
    }
}
