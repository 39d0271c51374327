//! The floating-point types a state may hold.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

mod sealed {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}

/// A state scalar: `f32` (what the networks use) or `f64` (for tests that observe high orders of
/// convergence without rounding noise).
///
/// Sealed: the solvers rely on diffsol supporting exactly these two types.
pub trait Real:
    sealed::Sealed
    + diffsol::Scalar
    + diffsol::NalgebraScalar
    + Default
    + core::ops::Add<Output = Self>
    + core::ops::Sub<Output = Self>
    + core::ops::Mul<Output = Self>
    + core::ops::Div<Output = Self>
    + core::ops::Neg<Output = Self>
{
    /// Zero.
    const ZERO: Self;
    /// Converts from `f64` (rounding to nearest for `f32`).
    fn of(v: f64) -> Self;
    /// Widens to `f64`.
    fn as_f64(self) -> f64;
    /// `true` unless NaN or ±∞.
    fn finite(self) -> bool;
    /// One draw of `N(0, 1)`.
    fn standard_normal<R: Rng + ?Sized>(rng: &mut R) -> Self;
}

impl Real for f32 {
    const ZERO: Self = 0.0;
    #[inline]
    fn of(v: f64) -> Self {
        v as f32
    }
    #[inline]
    fn as_f64(self) -> f64 {
        self as f64
    }
    #[inline]
    fn finite(self) -> bool {
        self.is_finite()
    }
    #[inline]
    fn standard_normal<R: Rng + ?Sized>(rng: &mut R) -> Self {
        StandardNormal.sample(rng)
    }
}

impl Real for f64 {
    const ZERO: Self = 0.0;
    #[inline]
    fn of(v: f64) -> Self {
        v
    }
    #[inline]
    fn as_f64(self) -> f64 {
        self
    }
    #[inline]
    fn finite(self) -> bool {
        self.is_finite()
    }
    #[inline]
    fn standard_normal<R: Rng + ?Sized>(rng: &mut R) -> Self {
        StandardNormal.sample(rng)
    }
}

/// `true` when every entry of `x` is finite.
///
/// Written as a branch-free multi-lane reduction (`v·0` is NaN exactly when `v` is NaN or ±∞) so
/// that it vectorises: it runs on every field output, and a short-circuiting `all` does not.
pub fn all_finite<T: Real>(x: &[T]) -> bool {
    const LANES: usize = 16;
    let mut acc = [T::ZERO; LANES];
    let chunks = x.chunks_exact(LANES);
    let rest = chunks.remainder();
    for c in chunks {
        for i in 0..LANES {
            acc[i] += c[i] * T::ZERO;
        }
    }
    let mut total = T::ZERO;
    for v in rest {
        total += *v * T::ZERO;
    }
    for a in acc {
        total += a;
    }
    total == T::ZERO
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_finite_finds_every_bad_entry() {
        for n in [0usize, 1, 15, 16, 17, 100] {
            let x = vec![1.5f32; n];
            assert!(all_finite(&x));
            for k in 0..n {
                for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
                    let mut y = x.clone();
                    y[k] = bad;
                    assert!(!all_finite(&y), "n={n} k={k} bad={bad}");
                }
            }
        }
        assert!(all_finite(&[f64::MAX, -f64::MAX]));
    }
}
