//! Least-squares objectives over the free samples (endpoints eliminated), assembled as
//! clarabel's `½xᵀPx + cᵀx`.
//!
//! Every term has the form `w Σ_r (a_r·x + e_r)²`, where `a_r` holds the row's coefficients
//! on free samples and `e_r` its constant part (endpoint contributions minus the target).
//! Its gradient and Hessian give `P += 2w a_r a_rᵀ` and `c += 2w e_r a_r`; the constant
//! `w e_r²` is dropped, so `½xᵀPx + cᵀx = J(x) − const`.

use clarabel::algebra::CscMatrix;

use crate::constraints::Indexer;
use crate::DiffOperator;

/// An objective `J(x) = Σ_terms w Σ_r (a_r·x + e_r)²` under assembly.
#[derive(Debug, Clone)]
pub(crate) struct LeastSquares {
    n: usize,
    pi: Vec<usize>,
    pj: Vec<usize>,
    pv: Vec<f64>,
    c: Vec<f64>,
}

impl LeastSquares {
    /// The zero objective over `n` free variables.
    pub fn new(n: usize) -> Self {
        Self {
            n,
            pi: Vec::new(),
            pj: Vec::new(),
            pv: Vec::new(),
            c: vec![0.0; n],
        }
    }

    /// Adds `w Σ_r ((D q_j)_r − t_r)²` over the rows of `op` (`target = None`: `t = 0`), with
    /// the endpoint vector `ends = [start…, goal…]` supplying the fixed samples.
    pub fn add_operator(
        &mut self,
        idx: &Indexer,
        j: usize,
        op: &DiffOperator,
        w: f64,
        target: Option<&[f64]>,
        ends: &[f64],
    ) {
        if w == 0.0 {
            return;
        }
        let mut free = Vec::new();
        for (r, row) in op.rows().iter().enumerate() {
            free.clear();
            let mut e = -target.map_or(0.0, |t| t[r]);
            for &(l, coef) in row {
                match idx.locate(l, j) {
                    Ok(v) => free.push((v, coef)),
                    Err(k) => e += coef * ends[k],
                }
            }
            for &(u, cu) in &free {
                self.c[u] += 2.0 * w * e * cu;
                for &(v, cv) in &free {
                    // Upper triangle only: clarabel reads P's upper triangle.
                    if u <= v {
                        self.pi.push(u);
                        self.pj.push(v);
                        self.pv.push(2.0 * w * cu * cv);
                    }
                }
            }
        }
    }

    /// Adds `w Σ_{free l} (q_{l,j} − t_l)²`, `target` indexed by sample `l = 0 … L−1`.
    pub fn add_tracking(&mut self, idx: &Indexer, j: usize, w: f64, target: &[f64]) {
        for (l, &t) in target.iter().enumerate() {
            if let Ok(v) = idx.locate(l, j) {
                self.pi.push(v);
                self.pj.push(v);
                self.pv.push(2.0 * w);
                self.c[v] -= 2.0 * w * t;
            }
        }
    }

    /// `P` (upper triangle, duplicates summed) and `c`.
    pub fn build(self) -> (CscMatrix<f64>, Vec<f64>) {
        (
            CscMatrix::new_from_triplets(self.n, self.n, self.pi, self.pj, self.pv),
            self.c,
        )
    }
}
