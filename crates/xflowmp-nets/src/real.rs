//! The scalar types the networks run in: `f32` for training and sampling, `f64` for the
//! finite-difference gradient checks (dfdx's Cpu supports both).

use std::fmt::Debug;

/// A floating-point element type (`E::ONE` comes from dfdx's `Unit`) usable by the kernels, the gemm crate and dfdx's Cpu tape.
///
/// Written here rather than taken from `num-traits` because only these few functions are needed
/// and the workspace does not pin `num-traits`.
pub trait Real:
    dfdx::shapes::Dtype
    + Copy
    + Default
    + Debug
    + PartialOrd
    + Send
    + Sync
    + 'static
    + std::ops::Neg<Output = Self>
{
    /// `0`.
    const ZERO: Self;
    /// Conversion from `f64` (rounding for `f32`).
    fn of(v: f64) -> Self;
    /// Conversion to `f64`.
    fn f64(self) -> f64;
    /// `eˣ`.
    fn exp(self) -> Self;
    /// `√x`.
    fn sqrt(self) -> Self;
    /// `tanh x`.
    fn tanh(self) -> Self;
    /// `ln(1 + x)`.
    fn ln_1p(self) -> Self;
    /// `|x|`.
    fn abs(self) -> Self;
}

macro_rules! real {
    ($t:ty) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            #[inline]
            fn of(v: f64) -> Self {
                v as $t
            }
            #[inline]
            fn f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn exp(self) -> Self {
                <$t>::exp(self)
            }
            #[inline]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline]
            fn tanh(self) -> Self {
                <$t>::tanh(self)
            }
            #[inline]
            fn ln_1p(self) -> Self {
                <$t>::ln_1p(self)
            }
            #[inline]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
        }
    };
}
real!(f32);
real!(f64);
