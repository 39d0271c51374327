//! Couplings of noise and data minibatches: which `x0` is paired with which `x1` (design §3).
//!
//! * independent: `(x0_i, x1_i)` as drawn;
//! * exact minibatch OT (Tong et al. 2023): the assignment minimising `Σ_i ‖x0_i − x1_σ(i)‖²`,
//!   an assignment problem because both marginals are uniform with equal sizes. Solved by the
//!   `lsap` crate, a port of SciPy's `linear_sum_assignment` (shortest augmenting path,
//!   O(n³)): it is exact, dependency-light and fast enough (see `benches/coupling.rs`);
//! * entropic OT (XFlowMP's Schrödinger-bridge coupling): the Sinkhorn plan of
//!   `min ⟨π, C⟩ − reg·H(π)` with uniform marginals, in the log domain (stable for the large
//!   squared distances of 1536-wide motions, where `exp(−C/reg)` underflows), then `B` pairs
//!   drawn from `π` with replacement, as torchcfm's `OTPlanSampler` does.

use faer::Mat;
use rand::Rng;

use crate::{BridgeError, Real};

/// How noise and data are paired within a minibatch.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Coupling {
    /// `x0_i` with `x1_i`.
    Independent,
    /// Exact minibatch optimal transport (squared Euclidean cost).
    ExactOt,
    /// Entropic OT with regulariser `reg` (XFlowMP uses `reg = 2σ²`).
    Sinkhorn {
        /// The entropic regulariser, > 0.
        reg: f64,
    },
}

/// Which rows of a minibatch a [`Coupling`] may pair.
///
/// The networks are conditional, `v_θ(x, s | 𝒯)`, and at sampling time the noise is drawn
/// independently of the task: `x0 ~ N(0, I)` for every 𝒯. An OT coupling over a minibatch of
/// *different* tasks hands each task the noise rows that lie closest to its motions, so the
/// training noise given 𝒯 is no longer `N(0, I)` but skewed towards the task's motions, and the
/// field learns to start from noise it never sees when planning (Cheng et al. 2025, "The curse
/// of conditions", C²OT). Pairing only within a task keeps `p(x0 | 𝒯) = N(0, I)` exactly.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CouplingScope {
    /// Any noise row may pair with any data row (torchcfm's minibatch OT; files written before
    /// this setting existed read as this).
    #[default]
    Batch,
    /// Noise row `i` is drawn for data row `i`'s task and pairs only with rows of that task.
    Task,
}

impl std::str::FromStr for CouplingScope {
    type Err = BridgeError;
    /// `batch` or `task` (case-insensitive), the serde names.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "batch" => Ok(CouplingScope::Batch),
            "task" => Ok(CouplingScope::Task),
            _ => Err(BridgeError::InvalidParameter {
                name: "coupling scope",
                value: f64::NAN,
                why: "expected batch or task",
            }),
        }
    }
}

/// Settings of the log-domain Sinkhorn iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SinkhornSettings {
    /// Stop when the largest relative row-marginal error `max_i |n·Σ_j π_ij − 1|` is below
    /// this (measured every few iterations).
    pub tol: f64,
    /// Iteration cap.
    pub max_iter: usize,
}

impl Default for SinkhornSettings {
    fn default() -> Self {
        Self {
            // 1e-4 relative: far below what drawing B pairs from the plan can resolve.
            tol: 1e-4,
            max_iter: 1000,
        }
    }
}

/// A Sinkhorn plan with its convergence record.
#[derive(Debug, Clone)]
pub struct SinkhornPlan {
    /// The plan `π` (`n × m`, sums to 1, rows sum to `1/n`, columns to `1/m`).
    pub plan: Mat<f64>,
    /// Iterations used.
    pub iterations: usize,
    /// Final largest relative row-marginal error `max_i |n·Σ_j π_ij − 1|`.
    pub marginal_error: f64,
}

/// Squared Euclidean cost `C_ij = ‖a_i − b_j‖²` between the rows of two `n × w` and `m × w`
/// matrices, as `‖a_i‖² + ‖b_j‖² − 2 a_i·b_j` with one matrix product (clamped at 0 against
/// round-off).
pub fn squared_distances<T: Real>(a: &Mat<T>, b: &Mat<T>) -> Result<Mat<f64>, BridgeError> {
    if a.ncols() != b.ncols() {
        return Err(BridgeError::ShapeMismatch {
            what: "coupling x1 width",
            expected: a.ncols(),
            got: b.ncols(),
        });
    }
    let a64 = Mat::<f64>::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)].to_f64());
    let b64 = Mat::<f64>::from_fn(b.nrows(), b.ncols(), |i, j| b[(i, j)].to_f64());
    // faer is column-major: accumulate the row norms column by column.
    let row_norms = |m: &Mat<f64>| {
        let mut n = vec![0.0; m.nrows()];
        for j in 0..m.ncols() {
            for (i, v) in m.col(j).iter().enumerate() {
                n[i] += v * v;
            }
        }
        n
    };
    let (na, nb) = (row_norms(&a64), row_norms(&b64));
    let ab = &a64 * b64.transpose();
    Ok(Mat::from_fn(a.nrows(), b.nrows(), |i, j| {
        (na[i] + nb[j] - 2.0 * ab[(i, j)]).max(0.0)
    }))
}

/// Exact OT between two equal-size uniform minibatches: the permutation `σ` minimising
/// `Σ_i C_{i σ(i)}`; `result[i] = σ(i)`.
pub fn exact_assignment(cost: &Mat<f64>) -> Result<Vec<usize>, BridgeError> {
    let (n, m) = (cost.nrows(), cost.ncols());
    if n != m {
        return Err(BridgeError::ShapeMismatch {
            what: "exact OT needs a square cost; columns",
            expected: n,
            got: m,
        });
    }
    if n == 0 {
        return Err(BridgeError::EmptyBatch("exact OT coupling"));
    }
    let mut flat = Vec::with_capacity(n * n);
    for i in 0..n {
        for j in 0..n {
            let c = cost[(i, j)];
            if !c.is_finite() {
                return Err(BridgeError::NonFinite("OT cost matrix"));
            }
            flat.push(c);
        }
    }
    let (rows, cols) =
        lsap::solve(n, n, &flat, false).map_err(|e| BridgeError::Assignment(format!("{e:?}")))?;
    let mut sigma = vec![0; n];
    for (r, c) in rows.into_iter().zip(cols) {
        sigma[r] = c;
    }
    Ok(sigma)
}

/// `log Σ_k exp(v_k)`, shifted by the maximum against overflow.
fn log_sum_exp(values: &[f64]) -> f64 {
    let m = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if m == f64::NEG_INFINITY {
        return m;
    }
    m + values.iter().map(|v| (v - m).exp()).sum::<f64>().ln()
}

/// One dual update `f_i = reg·(log a − LSE_j((g_j − C_ij)/reg))` over the rows of a
/// row-major `n × m` cost.
fn dual_update(
    cost: &[f64],
    m: usize,
    g: &[f64],
    reg: f64,
    log_a: f64,
    f: &mut [f64],
    buf: &mut [f64],
) {
    for (i, fi) in f.iter_mut().enumerate() {
        let row = &cost[i * m..(i + 1) * m];
        for ((b, c), gj) in buf.iter_mut().zip(row).zip(g) {
            *b = (gj - c) / reg;
        }
        *fi = reg * (log_a - log_sum_exp(buf));
    }
}

/// Entropic OT with uniform marginals by Sinkhorn in the log domain, with ε-scaling.
///
/// Dual potentials `f, g` with `π_ij = exp((f_i + g_j − C_ij)/reg)` are updated alternately:
/// `f_i = reg·(log a_i − LSE_j((g_j − C_ij)/reg))`, `g_j = reg·(log b_j − LSE_i((f_i − C_ij)/reg))`,
/// `a_i = 1/n`, `b_j = 1/m`. After each `g` update the column marginals are exact; iteration stops
/// when the row marginals are within `tol` (relative) or at `max_iter`.
///
/// When `reg` is small next to the costs (XFlowMP's `2σ²` against squared distances of
/// 1536-wide motions), plain Sinkhorn needs thousands of iterations; the potentials are therefore
/// warm-started along a geometric schedule `reg_k = max(reg, C_max / 4^k)` (ε-scaling,
/// Schmitzer 2019), a few iterations per stage, and only the last stage, at `reg`, iterates to
/// the tolerance. The fixed point is the same; only the path to it is shorter.
pub fn sinkhorn(
    cost: &Mat<f64>,
    reg: f64,
    settings: SinkhornSettings,
) -> Result<SinkhornPlan, BridgeError> {
    if !(reg.is_finite() && reg > 0.0) {
        return Err(BridgeError::InvalidParameter {
            name: "reg",
            value: reg,
            why: "the entropic regulariser must be finite and > 0",
        });
    }
    let (n, m) = (cost.nrows(), cost.ncols());
    if n == 0 || m == 0 {
        return Err(BridgeError::EmptyBatch("Sinkhorn coupling"));
    }
    let mut c = Vec::with_capacity(n * m);
    let mut ct = vec![0.0; n * m];
    for i in 0..n {
        for j in 0..m {
            let v = cost[(i, j)];
            if !v.is_finite() {
                return Err(BridgeError::NonFinite("OT cost matrix"));
            }
            c.push(v);
            ct[j * n + i] = v;
        }
    }
    let (log_a, log_b) = (-(n as f64).ln(), -(m as f64).ln());
    let (mut f, mut g) = (vec![0.0; n], vec![0.0; m]);
    let mut buf = vec![0.0; n.max(m)];
    let c_max = c.iter().copied().fold(0.0, f64::max);
    let mut stage_reg = c_max.max(reg);
    let mut iterations = 0;
    while stage_reg > reg && iterations < settings.max_iter {
        for _ in 0..STAGE_ITERATIONS {
            dual_update(&c, m, &g, stage_reg, log_a, &mut f, &mut buf[..m]);
            dual_update(&ct, n, &f, stage_reg, log_b, &mut g, &mut buf[..n]);
            iterations += 1;
        }
        stage_reg = (stage_reg / 4.0).max(reg);
    }
    let mut marginal_error = f64::INFINITY;
    while iterations < settings.max_iter {
        iterations += 1;
        dual_update(&c, m, &g, reg, log_a, &mut f, &mut buf[..m]);
        dual_update(&ct, n, &f, reg, log_b, &mut g, &mut buf[..n]);
        // The check costs as much as an update: do it every few iterations.
        if iterations % CHECK_EVERY != 0 && iterations < settings.max_iter {
            continue;
        }
        marginal_error = 0.0;
        for i in 0..n {
            for j in 0..m {
                buf[j] = (f[i] + g[j] - c[i * m + j]) / reg;
            }
            let row = log_sum_exp(&buf[..m]);
            marginal_error = f64::max(marginal_error, ((row - log_a).exp() - 1.0).abs());
        }
        if marginal_error < settings.tol {
            break;
        }
    }
    let plan = Mat::from_fn(n, m, |i, j| ((f[i] + g[j] - c[i * m + j]) / reg).exp());
    Ok(SinkhornPlan {
        plan,
        iterations,
        marginal_error,
    })
}

/// Iterations per ε-scaling stage of [`sinkhorn`].
const STAGE_ITERATIONS: usize = 10;
/// How often [`sinkhorn`] measures the row-marginal error.
const CHECK_EVERY: usize = 5;

/// Draws `count` index pairs `(i, j)` from a plan `π` (any non-negative matrix; normalised here),
/// with replacement.
pub fn sample_pairs<R: Rng + ?Sized>(
    plan: &Mat<f64>,
    count: usize,
    rng: &mut R,
) -> Result<Vec<(usize, usize)>, BridgeError> {
    let m = plan.ncols();
    let mut cdf = Vec::with_capacity(plan.nrows() * m);
    let mut acc = 0.0;
    for i in 0..plan.nrows() {
        for j in 0..m {
            let p = plan[(i, j)];
            if !(p.is_finite() && p >= 0.0) {
                return Err(BridgeError::NonFinite("transport plan"));
            }
            acc += p;
            cdf.push(acc);
        }
    }
    if acc <= 0.0 {
        return Err(BridgeError::EmptyBatch("transport plan with no mass"));
    }
    Ok((0..count)
        .map(|_| {
            let u = rng.gen::<f64>() * acc;
            let k = cdf.partition_point(|&c| c <= u).min(cdf.len() - 1);
            (k / m, k % m)
        })
        .collect())
}

/// Cost `Σ_i C_{i σ(i)}` of an assignment.
pub fn assignment_cost(cost: &Mat<f64>, sigma: &[usize]) -> f64 {
    sigma.iter().enumerate().map(|(i, &j)| cost[(i, j)]).sum()
}

impl Coupling {
    /// Checks the regulariser.
    pub fn validate(&self) -> Result<(), BridgeError> {
        if let Coupling::Sinkhorn { reg } = *self {
            if !(reg.is_finite() && reg > 0.0) {
                return Err(BridgeError::InvalidParameter {
                    name: "reg",
                    value: reg,
                    why: "the entropic regulariser must be finite and > 0",
                });
            }
        }
        Ok(())
    }

    /// Pairs the rows of `x0` (`B × w`) with those of `x1` (`B × w`): `B` pairs `(i, j)`
    /// meaning `x0_i` goes with `x1_j`.
    pub fn pair<T: Real, R: Rng + ?Sized>(
        &self,
        x0: &Mat<T>,
        x1: &Mat<T>,
        rng: &mut R,
    ) -> Result<Vec<(usize, usize)>, BridgeError> {
        let b = x0.nrows();
        if b == 0 {
            return Err(BridgeError::EmptyBatch("coupling"));
        }
        if x1.nrows() != b {
            return Err(BridgeError::ShapeMismatch {
                what: "coupling x1 rows",
                expected: b,
                got: x1.nrows(),
            });
        }
        match *self {
            Coupling::Independent => Ok((0..b).map(|i| (i, i)).collect()),
            Coupling::ExactOt => {
                let sigma = exact_assignment(&squared_distances(x0, x1)?)?;
                Ok(sigma.into_iter().enumerate().collect())
            }
            Coupling::Sinkhorn { reg } => {
                let plan = sinkhorn(
                    &squared_distances(x0, x1)?,
                    reg,
                    SinkhornSettings::default(),
                )?;
                sample_pairs(&plan.plan, b, rng)
            }
        }
    }
}

impl Coupling {
    /// Pairs within groups: `groups[i]` is the group (task) of data row `i`, and noise row `i`
    /// belongs to the same group. Each group is coupled on its own by [`Coupling::pair`], so
    /// every pair `(i, j)` has `groups[i] == groups[j]` and each group keeps as many pairs as it
    /// has rows. Pairs come group by group, in order of each group's first row.
    pub fn pair_in_groups<T: Real, R: Rng + ?Sized>(
        &self,
        x0: &Mat<T>,
        x1: &Mat<T>,
        groups: &[usize],
        rng: &mut R,
    ) -> Result<Vec<(usize, usize)>, BridgeError> {
        if groups.len() != x1.nrows() {
            return Err(BridgeError::ShapeMismatch {
                what: "coupling groups (one per data row)",
                expected: x1.nrows(),
                got: groups.len(),
            });
        }
        let mut members: Vec<(usize, Vec<usize>)> = Vec::new();
        for (row, &g) in groups.iter().enumerate() {
            match members.iter_mut().find(|(id, _)| *id == g) {
                Some((_, rows)) => rows.push(row),
                None => members.push((g, vec![row])),
            }
        }
        let mut pairs = Vec::with_capacity(groups.len());
        for (_, rows) in &members {
            if rows.len() == 1 {
                pairs.push((rows[0], rows[0]));
                continue;
            }
            let pick =
                |m: &Mat<T>| Mat::<T>::from_fn(rows.len(), m.ncols(), |i, j| m[(rows[i], j)]);
            let local = self.pair(&pick(x0), &pick(x1), rng)?;
            pairs.extend(local.into_iter().map(|(i, j)| (rows[i], rows[j])));
        }
        Ok(pairs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};

    fn mat_from(n: usize, w: usize, v: &[f64]) -> Mat<f64> {
        Mat::from_fn(n, w, |i, j| v[i * w + j])
    }

    #[test]
    fn hand_computed_assignment() {
        // Points on a line: x0 = {0, 10}, x1 = {11, 1}: the optimal pairing is 0↔1, 10↔11.
        let a = mat_from(2, 1, &[0.0, 10.0]);
        let b = mat_from(2, 1, &[11.0, 1.0]);
        let c = squared_distances(&a, &b).unwrap();
        assert_eq!(c[(0, 0)], 121.0);
        assert_eq!(exact_assignment(&c).unwrap(), vec![1, 0]);
        assert_eq!(assignment_cost(&c, &[1, 0]), 2.0);
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(sinkhorn(&Mat::zeros(2, 2), 0.0, SinkhornSettings::default()).is_err());
        assert!(exact_assignment(&Mat::zeros(2, 3)).is_err());
        assert!(exact_assignment(&Mat::zeros(0, 0)).is_err());
        let mut c = Mat::<f64>::zeros(2, 2);
        c[(0, 1)] = f64::NAN;
        assert!(exact_assignment(&c).is_err());
        assert!(squared_distances(&Mat::<f64>::zeros(2, 3), &Mat::<f64>::zeros(2, 4)).is_err());
        assert!(Coupling::Sinkhorn { reg: -1.0 }.validate().is_err());
    }

    #[test]
    fn scopes_parse_by_their_serde_names() {
        for scope in [CouplingScope::Batch, CouplingScope::Task] {
            let name = serde_json::to_value(scope).unwrap();
            assert_eq!(name.as_str().unwrap().parse::<CouplingScope>(), Ok(scope));
        }
        assert_eq!("TASK".parse::<CouplingScope>(), Ok(CouplingScope::Task));
        assert!("tasks".parse::<CouplingScope>().is_err());
    }

    #[test]
    fn grouped_pairs_stay_in_their_group() {
        // Rows 0, 2, 3 are task 7 and rows 1, 4 task 9. Noise row 1 (0.2, task 9) lies next to
        // data row 0 (0.0, task 7): batch-wide OT pairs across the tasks, grouped OT may not.
        let x1 = mat_from(5, 1, &[0.0, 50.0, 10.0, 20.0, 60.0]);
        let x0 = mat_from(5, 1, &[20.1, 0.2, 0.1, 10.1, 50.1]);
        let groups = [7, 9, 7, 7, 9];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let batch = Coupling::ExactOt.pair(&x0, &x1, &mut rng).unwrap();
        assert!(batch.iter().any(|&(i, j)| groups[i] != groups[j]));
        let mut pairs = Coupling::ExactOt
            .pair_in_groups(&x0, &x1, &groups, &mut rng)
            .unwrap();
        pairs.sort_unstable();
        // Task 7: 20.1→20, 0.1→0, 10.1→10. Task 9: 0.2→50 and 50.1→60 (cost 49.8² + 9.9²)
        // beats 0.2→60 and 50.1→50 (59.8² + 0.1²).
        assert_eq!(pairs, vec![(0, 3), (1, 1), (2, 0), (3, 2), (4, 4)]);
        let solo = Coupling::ExactOt
            .pair_in_groups(&x0, &x1, &[0, 1, 2, 3, 4], &mut rng)
            .unwrap();
        assert_eq!(solo, (0..5).map(|i| (i, i)).collect::<Vec<_>>());
        assert!(Coupling::ExactOt
            .pair_in_groups(&x0, &x1, &[0, 1], &mut rng)
            .is_err());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn grouped_couplings_never_cross_groups(n in 2usize..12, seed in 0u64..1000, vals in proptest::collection::vec(-3.0f64..3.0, 48)) {
            let x0 = mat_from(n, 2, &vals[..2 * n]);
            let x1 = mat_from(n, 2, &vals[24..24 + 2 * n]);
            let groups: Vec<usize> = (0..n).map(|i| (i * 7 + seed as usize) % 3).collect();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            for c in [Coupling::Independent, Coupling::ExactOt, Coupling::Sinkhorn { reg: 0.5 }] {
                let pairs = c.pair_in_groups(&x0, &x1, &groups, &mut rng).unwrap();
                prop_assert_eq!(pairs.len(), n);
                for &(i, j) in &pairs {
                    prop_assert_eq!(groups[i], groups[j]);
                }
                for g in 0..3 {
                    let rows = groups.iter().filter(|&&h| h == g).count();
                    let got = pairs.iter().filter(|&&(i, _)| groups[i] == g).count();
                    prop_assert_eq!(got, rows);
                }
            }
        }

        #[test]
        fn exact_ot_is_optimal(n in 2usize..9, w in 1usize..5, vals in proptest::collection::vec(-3.0f64..3.0, 64)) {
            let a = mat_from(n, w, &vals[..n * w]);
            let b = mat_from(n, w, &vals[32..32 + n * w]);
            let c = squared_distances(&a, &b).unwrap();
            let sigma = exact_assignment(&c).unwrap();
            let best = assignment_cost(&c, &sigma);
            let identity: Vec<usize> = (0..n).collect();
            prop_assert!(best <= assignment_cost(&c, &identity) + 1e-9);
            for i in 0..n {
                for k in i + 1..n {
                    let mut swapped = sigma.clone();
                    swapped.swap(i, k);
                    prop_assert!(assignment_cost(&c, &swapped) >= best - 1e-9);
                }
            }
            let mut seen = sigma.clone();
            seen.sort_unstable();
            prop_assert_eq!(seen, identity);
        }

        #[test]
        fn sinkhorn_plans_have_uniform_marginals(n in 2usize..10, reg in 0.05f64..5.0, vals in proptest::collection::vec(-2.0f64..2.0, 40)) {
            let a = mat_from(n, 2, &vals[..2 * n]);
            let b = mat_from(n, 2, &vals[20..20 + 2 * n]);
            let p = sinkhorn(&squared_distances(&a, &b).unwrap(), reg, SinkhornSettings { tol: 1e-9, max_iter: 100_000 }).unwrap();
            for i in 0..n {
                let row: f64 = (0..n).map(|j| p.plan[(i, j)]).sum();
                let col: f64 = (0..n).map(|j| p.plan[(j, i)]).sum();
                prop_assert!((row * n as f64 - 1.0).abs() < 1e-4, "row {} sums to {}", i, row);
                prop_assert!((col * n as f64 - 1.0).abs() < 1e-4, "col {} sums to {}", i, col);
            }
        }
    }

    #[test]
    fn sinkhorn_approaches_the_exact_plan() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let n = 6;
        let a = Mat::<f64>::from_fn(n, 3, |_, _| rng.gen_range(-1.0..1.0));
        let b = Mat::<f64>::from_fn(n, 3, |_, _| rng.gen_range(-1.0..1.0));
        let c = squared_distances(&a, &b).unwrap();
        let sigma = exact_assignment(&c).unwrap();
        let exact = Mat::<f64>::from_fn(
            n,
            n,
            |i, j| if sigma[i] == j { 1.0 / n as f64 } else { 0.0 },
        );
        let mut last = f64::INFINITY;
        for reg in [1.0, 0.1, 0.01, 0.002] {
            let p = sinkhorn(
                &c,
                reg,
                SinkhornSettings {
                    tol: 1e-10,
                    max_iter: 200_000,
                },
            )
            .unwrap();
            let dist: f64 = (0..n)
                .flat_map(|i| (0..n).map(move |j| (i, j)))
                .map(|(i, j)| (p.plan[(i, j)] - exact[(i, j)]).abs())
                .sum();
            assert!(
                dist < last,
                "‖π_reg − π_exact‖₁ = {dist} did not shrink at reg = {reg}"
            );
            last = dist;
        }
        assert!(
            last < 1e-3,
            "plan at the smallest reg is {last} from the exact one"
        );
    }

    #[test]
    fn pairs_follow_the_plan() {
        let plan = mat_from(2, 2, &[0.0, 0.5, 0.5, 0.0]);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for (i, j) in sample_pairs(&plan, 100, &mut rng).unwrap() {
            assert_ne!(i, j);
        }
    }
}
