//! Finite-difference operators along the horizon as sparse rows.
//!
//! The velocity and acceleration operators reproduce [`xflowmp_motion::diff`] stencil for
//! stencil (central inside, second-order one-sided at the ends, the short-horizon rules for
//! `L < 4`), so a motion whose limits hold under these operators still satisfies them when its
//! `q̇, q̈` channels are recomputed with `diff`. Jerk has no counterpart in `diff`; it is the
//! forward third difference `(f_{l+3} − 3f_{l+2} + 3f_{l+1} − f_l)/h³`, `l = 0 … L−4`.

use clarabel::algebra::CscMatrix;

/// One row of a difference operator: `(sample index, coefficient)` pairs.
pub type Stencil = Vec<(usize, f64)>;

/// A linear finite-difference operator `D` over `L` samples with step `h`, stored as rows.
#[derive(Debug, Clone, PartialEq)]
pub struct DiffOperator {
    len: usize,
    rows: Vec<Stencil>,
}

impl DiffOperator {
    /// `D₁`, the first derivative of [`xflowmp_motion::diff::first_derivative`]: `L` rows.
    pub fn velocity(len: usize, h: f64) -> Self {
        let rows = match len {
            0 | 1 => vec![Vec::new(); len],
            2 => vec![vec![(0, -1.0 / h), (1, 1.0 / h)]; 2],
            n => {
                let k = 1.0 / (2.0 * h);
                let mut rows = Vec::with_capacity(n);
                rows.push(vec![(0, -3.0 * k), (1, 4.0 * k), (2, -k)]);
                for l in 1..n - 1 {
                    rows.push(vec![(l - 1, -k), (l + 1, k)]);
                }
                rows.push(vec![(n - 3, k), (n - 2, -4.0 * k), (n - 1, 3.0 * k)]);
                rows
            }
        };
        Self { len, rows }
    }

    /// `D₂`, the second derivative of [`xflowmp_motion::diff::second_derivative`]: `L` rows
    /// (all zero for `L < 3`, which the projection then drops).
    pub fn acceleration(len: usize, h: f64) -> Self {
        let k = 1.0 / (h * h);
        let central = |l: usize| vec![(l - 1, k), (l, -2.0 * k), (l + 1, k)];
        let rows = match len {
            0..=2 => vec![Vec::new(); len],
            3 => vec![central(1); 3],
            n => {
                let mut rows = Vec::with_capacity(n);
                rows.push(vec![(0, 2.0 * k), (1, -5.0 * k), (2, 4.0 * k), (3, -k)]);
                for l in 1..n - 1 {
                    rows.push(central(l));
                }
                rows.push(vec![
                    (n - 4, -k),
                    (n - 3, 4.0 * k),
                    (n - 2, -5.0 * k),
                    (n - 1, 2.0 * k),
                ]);
                rows
            }
        };
        Self { len, rows }
    }

    /// Forward first differences `(f_{l+1} − f_l)/h`, `l = 0 … L−2`: `L − 1` rows. Bounding them
    /// bounds every stencil of [`DiffOperator::velocity`] inside the horizon (a central
    /// difference is the mean of two forward ones) and, unlike the central difference, sees the
    /// alternating mode `f_l = (−1)^l`, which the central rows leave free.
    pub fn forward_velocity(len: usize, h: f64) -> Self {
        let rows = (0..len.saturating_sub(1))
            .map(|l| vec![(l, -1.0 / h), (l + 1, 1.0 / h)])
            .collect();
        Self { len, rows }
    }

    /// `D₃`, forward third difference `(f_{l+3} − 3f_{l+2} + 3f_{l+1} − f_l)/h³`: `L − 3` rows
    /// (none for `L < 4`).
    pub fn jerk(len: usize, h: f64) -> Self {
        let k = 1.0 / (h * h * h);
        let rows = (0..len.saturating_sub(3))
            .map(|l| vec![(l, -k), (l + 1, 3.0 * k), (l + 2, -3.0 * k), (l + 3, k)])
            .collect();
        Self { len, rows }
    }

    /// The identity on `L` samples: `L` rows `f_l`.
    pub fn identity(len: usize) -> Self {
        let rows = (0..len).map(|l| vec![(l, 1.0)]).collect();
        Self { len, rows }
    }

    /// The rows `f_l` of the free samples `l = 1 … L−2` (the position rows of the limits; the
    /// endpoints are fixed by the task).
    pub fn free_samples(len: usize) -> Self {
        let rows = (1..len.saturating_sub(1)).map(|l| vec![(l, 1.0)]).collect();
        Self { len, rows }
    }

    /// `D B` for a basis `B` (`L × K`, row-major) that maps `K` coefficients to the `L`
    /// samples: row `r` is `Σ_l D_{r,l} B[l, ·]`, an operator on the coefficients (`len` = K),
    /// exact zeros dropped. `None` when `basis` is not `L × K`.
    pub fn compose(&self, basis: &[f64], k: usize) -> Option<Self> {
        if k == 0 || basis.len() != self.len * k {
            return None;
        }
        let rows = self
            .rows
            .iter()
            .map(|stencil| {
                let mut row = vec![0.0; k];
                for &(l, c) in stencil {
                    for (r, b) in row.iter_mut().zip(&basis[l * k..(l + 1) * k]) {
                        *r += c * b;
                    }
                }
                row.into_iter()
                    .enumerate()
                    .filter(|&(_, v)| v != 0.0)
                    .collect()
            })
            .collect();
        Some(Self { len: k, rows })
    }

    /// Number of samples `L` the operator acts on.
    pub fn len(&self) -> usize {
        self.len
    }

    /// `true` for an operator on zero samples.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The rows of `D`.
    pub fn rows(&self) -> &[Stencil] {
        &self.rows
    }

    /// `(D f)_r = Σ_k D_{r,k} f_k`; `f` must have length `L` (shorter input yields an error
    /// rather than a panic).
    pub fn apply(&self, f: &[f64]) -> Result<Vec<f64>, crate::LimitsError> {
        if f.len() != self.len {
            return Err(crate::LimitsError::ShapeMismatch {
                what: "difference operator input",
                expected: self.len,
                got: f.len(),
            });
        }
        Ok(self
            .rows
            .iter()
            .map(|r| r.iter().map(|&(k, c)| c * f[k]).sum())
            .collect())
    }

    /// `D` as a sparse `rows × L` CSC matrix.
    pub fn to_csc(&self) -> CscMatrix<f64> {
        let (mut i, mut j, mut v) = (Vec::new(), Vec::new(), Vec::new());
        for (r, row) in self.rows.iter().enumerate() {
            for &(k, c) in row {
                i.push(r);
                j.push(k);
                v.push(c);
            }
        }
        CscMatrix::new_from_triplets(self.rows.len(), self.len, i, j, v)
    }
}

/// Jerk `D₃ f` of a trajectory sampled with step `h` (`L − 3` values, see the module docs).
pub fn third_difference(f: &[f64], h: f64) -> Vec<f64> {
    let k = 1.0 / (h * h * h);
    f.windows(4)
        .map(|w| (w[3] - 3.0 * w[2] + 3.0 * w[1] - w[0]) * k)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use xflowmp_motion::diff;

    #[test]
    fn only_the_forward_rows_see_the_alternating_mode() {
        let zigzag: Vec<f64> = (0..8)
            .map(|l| if l % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let central = DiffOperator::velocity(8, 0.5).apply(&zigzag).unwrap();
        assert!(central[1..7].iter().all(|v| *v == 0.0), "{central:?}");
        let forward = DiffOperator::forward_velocity(8, 0.5)
            .apply(&zigzag)
            .unwrap();
        assert_eq!(forward.len(), 7);
        assert!(forward.iter().all(|v| v.abs() == 4.0), "{forward:?}");
    }

    proptest! {
        #[test]
        fn operators_match_motion_diff(f in proptest::collection::vec(-3.0f64..3.0, 2..40), h in 0.01f64..1.0) {
            let n = f.len();
            let v = DiffOperator::velocity(n, h).apply(&f).unwrap();
            let a = DiffOperator::acceleration(n, h).apply(&f).unwrap();
            let j = DiffOperator::jerk(n, h).apply(&f).unwrap();
            for (x, y) in v.iter().zip(diff::first_derivative(&f, h)) {
                prop_assert!((x - y).abs() <= 1e-9 * (1.0 + y.abs()));
            }
            for (x, y) in a.iter().zip(diff::second_derivative(&f, h)) {
                prop_assert!((x - y).abs() <= 1e-9 * (1.0 + y.abs()));
            }
            prop_assert_eq!(j.len(), n.saturating_sub(3));
            for (x, y) in j.iter().zip(third_difference(&f, h)) {
                prop_assert!((x - y).abs() <= 1e-9 * (1.0 + y.abs()));
            }
        }

        #[test]
        fn jerk_is_exact_on_cubics(a in -3.0f64..3.0, b in -3.0f64..3.0, n in 4usize..30) {
            let h = 1.0 / (n as f64 - 1.0);
            let f: Vec<f64> = (0..n).map(|l| { let x = l as f64 * h; a * x * x * x + b * x * x }).collect();
            for j in third_difference(&f, h) {
                prop_assert!((j - 6.0 * a).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn a_composed_operator_acts_on_the_coefficients() {
        // B maps 3 coefficients to 4 samples; (D₁B)c = D₁(Bc).
        let basis = [1.0, 0.0, 0.0, 0.5, 0.5, 0.0, 0.0, 0.5, 0.5, 0.0, 0.0, 1.0];
        let c = [0.3, -1.2, 2.0];
        let samples: Vec<f64> = (0..4)
            .map(|l| (0..3).map(|k| basis[l * 3 + k] * c[k]).sum())
            .collect();
        let d1 = DiffOperator::velocity(4, 0.25);
        let composed = d1.compose(&basis, 3).unwrap();
        assert_eq!(composed.len(), 3);
        let via = composed.apply(&c).unwrap();
        for (a, b) in via.iter().zip(d1.apply(&samples).unwrap()) {
            assert!((a - b).abs() < 1e-12, "{a} {b}");
        }
        let id = DiffOperator::identity(4).compose(&basis, 3).unwrap();
        assert_eq!(id.apply(&c).unwrap(), samples);
        assert!(d1.compose(&basis, 4).is_none());
    }

    #[test]
    fn csc_has_the_rows() {
        let d = DiffOperator::acceleration(5, 0.5).to_csc();
        assert_eq!((d.m, d.n), (5, 5));
        // 4 + 3·3 + 4 entries.
        assert_eq!(d.nnz(), 17);
        assert!(d.check_format().is_ok());
        assert!(DiffOperator::velocity(3, 1.0).apply(&[1.0]).is_err());
    }
}
