//! A seeded Wiener process that can be queried at any time, in any order, and stays one path.
//!
//! Adaptive SDE solvers reject steps. Redrawing the noise of a rejected step would bias the
//! solution (rejections would favour small increments); instead every value ever drawn is kept
//! and a later query between two known values is drawn from the Brownian bridge between them
//! (Rackauckas & Nie 2017, "rejection sampling with memory"):
//!
//! `W(t) | W(a), W(b) ~ N(W(a) + (t−a)/(b−a)·(W(b) − W(a)), (t−a)(b−t)/(b−a))`, `a < t < b`,
//!
//! and after the last known value `W(t) = W(b) + √(t−b)·Z`. The same seed and the same sequence
//! of queries give the same numbers bit for bit.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::{IntegrateError, Real};

/// Two query times closer than this (relative to their magnitude) are the same time, so that
/// grid points computed by different formulas hit the stored value.
const SAME_TIME: f64 = 1e-12;

/// A `dim`-dimensional standard Wiener process `W` with `W(s0) = 0`, sampled lazily.
#[derive(Debug, Clone)]
pub struct BrownianPath<T> {
    dim: usize,
    /// Known values, ascending in time; never empty.
    times: Vec<f64>,
    values: Vec<Vec<T>>,
    /// Buffers of forgotten values, reused to avoid an allocation per step.
    spare: Vec<Vec<T>>,
    rng: ChaCha8Rng,
}

impl<T: Real> BrownianPath<T> {
    /// A path of dimension `dim` starting at `W(s0) = 0`, driven by `ChaCha8(seed)`.
    pub fn new(dim: usize, s0: f64, seed: u64) -> Self {
        Self {
            dim,
            times: vec![s0],
            values: vec![vec![T::ZERO; dim]],
            spare: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// Dimension of the process.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The earliest time still known.
    pub fn earliest(&self) -> f64 {
        self.times[0]
    }

    fn same(a: f64, b: f64) -> bool {
        (a - b).abs() <= SAME_TIME * a.abs().max(b.abs()).max(1.0)
    }

    /// Index of the known value at time `t`, drawing it (and inserting it) if needed.
    fn locate(&mut self, t: f64) -> Result<usize, IntegrateError> {
        if !t.is_finite() || (t < self.times[0] && !Self::same(t, self.times[0])) {
            return Err(IntegrateError::BrownianPast {
                s: t,
                earliest: self.times[0],
            });
        }
        // first known time >= t (up to SAME_TIME)
        let k = self.times.partition_point(|&u| u < t && !Self::same(u, t));
        if k < self.times.len() && Self::same(self.times[k], t) {
            return Ok(k);
        }
        let mut v = self.spare.pop().unwrap_or_default();
        v.clear();
        v.reserve(self.dim);
        let a = k - 1; // k ≥ 1 because t > times[0]
        let (ta, wa) = (self.times[a], &self.values[a]);
        if k == self.times.len() {
            let sd = T::of((t - ta).sqrt());
            for w in wa {
                v.push(*w + sd * T::standard_normal(&mut self.rng));
            }
        } else {
            let (tb, wb) = (self.times[k], &self.values[k]);
            let r = T::of((t - ta) / (tb - ta));
            let sd = T::of(((t - ta) * (tb - t) / (tb - ta)).sqrt());
            for (a, b) in wa.iter().zip(wb) {
                v.push(*a + r * (*b - *a) + sd * T::standard_normal(&mut self.rng));
            }
        }
        self.times.insert(k, t);
        self.values.insert(k, v);
        Ok(k)
    }

    /// Writes `W(t)` into `out` (length [`dim`](Self::dim)).
    pub fn value_at(&mut self, t: f64, out: &mut [T]) -> Result<(), IntegrateError> {
        self.check_len(out.len())?;
        let k = self.locate(t)?;
        out.copy_from_slice(&self.values[k]);
        Ok(())
    }

    /// Writes the increment `W(b) − W(a)` into `out`.
    pub fn increment(&mut self, a: f64, b: f64, out: &mut [T]) -> Result<(), IntegrateError> {
        self.check_len(out.len())?;
        self.locate(a)?;
        let kb = self.locate(b)?;
        // drawing W(b) may have shifted W(a)'s index: look it up again (no new draw)
        let ka = self.locate(a)?;
        for ((o, wb), wa) in out.iter_mut().zip(&self.values[kb]).zip(&self.values[ka]) {
            *o = *wb - *wa;
        }
        Ok(())
    }

    /// Forgets every value before the latest known time `≤ t` (that one is kept as the base of
    /// later queries). Bounds memory during a long solve; queries before it then fail.
    pub fn forget_before(&mut self, t: f64) {
        let keep = self
            .times
            .partition_point(|&u| u <= t || Self::same(u, t))
            .saturating_sub(1);
        if keep > 0 {
            self.times.drain(..keep);
            self.spare.extend(self.values.drain(..keep));
        }
    }

    fn check_len(&self, len: usize) -> Result<(), IntegrateError> {
        if len != self.dim {
            return Err(IntegrateError::BrownianDimension {
                path: self.dim,
                state: len,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn query_order_does_not_change_known_values() {
        let mut p = BrownianPath::<f64>::new(3, 0.0, 7);
        let mut w1 = [0.0; 3];
        let mut again = [0.0; 3];
        p.value_at(1.0, &mut w1).unwrap();
        let mut mid = [0.0; 3];
        p.value_at(0.5, &mut mid).unwrap();
        p.value_at(1.0, &mut again).unwrap();
        assert_eq!(w1, again);
        let mut inc = [0.0; 3];
        p.increment(0.5, 1.0, &mut inc).unwrap();
        for i in 0..3 {
            assert_eq!(inc[i], w1[i] - mid[i]);
        }
        // 3·(1/3) in floating point is a hair off 1.0: still the same time
        p.value_at(3.0 * (1.0 / 3.0), &mut again).unwrap();
        assert_eq!(w1, again);
    }

    #[test]
    fn bridge_has_the_right_moments() {
        // W(1) fixed by the first query; W(0.25) | W(1) has mean W(1)/4, variance 3/16
        let n = 20_000;
        let mut p = BrownianPath::<f64>::new(n, 0.0, 11);
        let mut w1 = vec![0.0; n];
        let mut q = vec![0.0; n];
        p.value_at(1.0, &mut w1).unwrap();
        p.value_at(0.25, &mut q).unwrap();
        let res: Vec<f64> = q.iter().zip(&w1).map(|(q, w)| q - 0.25 * w).collect();
        let mean = res.iter().sum::<f64>() / n as f64;
        let var = res.iter().map(|r| (r - mean) * (r - mean)).sum::<f64>() / (n - 1) as f64;
        assert!(
            mean.abs() < 4.0 * (3.0f64 / 16.0 / n as f64).sqrt(),
            "{mean}"
        );
        assert!((var - 3.0 / 16.0).abs() < 4.0 * 3.0 / 16.0 * (2.0 / n as f64).sqrt());
        let wvar = w1.iter().map(|w| w * w).sum::<f64>() / n as f64;
        assert!((wvar - 1.0).abs() < 4.0 * (2.0 / n as f64).sqrt(), "{wvar}");
    }

    #[test]
    fn forgetting_keeps_the_base_and_rejects_the_past() {
        let mut p = BrownianPath::<f32>::new(2, 0.0, 1);
        let mut a = [0.0f32; 2];
        let mut b = [0.0f32; 2];
        p.value_at(0.3, &mut a).unwrap();
        p.value_at(0.6, &mut a).unwrap();
        p.forget_before(0.45);
        assert_eq!(p.earliest(), 0.3);
        p.value_at(0.3, &mut b).unwrap();
        assert!(matches!(
            p.value_at(0.1, &mut b),
            Err(IntegrateError::BrownianPast { .. })
        ));
        assert!(matches!(
            p.value_at(0.5, &mut [0.0f32; 3]),
            Err(IntegrateError::BrownianDimension { .. })
        ));
    }
}
