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
    /// `eˣ` for the activations of the hot loops: libm's `exp` for `f64` (the gradient checks
    /// stay exact), a branch-free polynomial for `f32` that the compiler vectorises (relative
    /// error below 3e-7 on `[-87, 88]`; arguments outside are clamped into it).
    fn exp_fast(self) -> Self;
    /// `√x`.
    fn sqrt(self) -> Self;
    /// `tanh x`.
    fn tanh(self) -> Self;
    /// `ln(1 + x)`.
    fn ln_1p(self) -> Self;
    /// `|x|`.
    fn abs(self) -> Self;
}

/// `eˣ` in f32 without a libm call: `x = k ln 2 + r` (Cody–Waite, `|r| ≤ ln2/2`),
/// `eʳ` by its degree-7 Taylor polynomial (truncation error < 1e-8 relative), `2ᵏ` from the
/// exponent bits. `k` is rounded with the `1.5·2²³` shift, so everything is plain arithmetic.
#[inline]
fn exp_f32(x: f32) -> f32 {
    const SHIFT: f32 = 12_582_912.0; // 1.5 · 2²³: adding it rounds to an integer
    const LN2_HI: f32 = 0.693_359_4; // 0.693359375, exact in a few bits
    const LN2_LO: f32 = -2.121_944_4e-4;
    let x = x.clamp(-87.0, 88.0);
    let t = x * std::f32::consts::LOG2_E + SHIFT;
    let k = t - SHIFT;
    let ki = (t.to_bits() as i32).wrapping_sub(0x4B40_0000);
    let r = x - k * LN2_HI - k * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0
                        + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
    p * f32::from_bits(((ki + 127) << 23) as u32)
}

macro_rules! real {
    ($t:ty, $fast:expr) => {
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
            fn exp_fast(self) -> Self {
                $fast(self)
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
real!(f32, exp_f32);
real!(f64, f64::exp);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_fast_f32_is_close_to_libm() {
        let mut worst = 0f64;
        for i in -86_990..=87_990 {
            let x = i as f32 * 1e-3;
            let want = (x as f64).exp();
            let got = exp_f32(x) as f64;
            worst = worst.max((got - want).abs() / want);
        }
        assert!(worst < 3e-7, "worst relative error {worst:e}");
        assert!(exp_f32(f32::NAN).is_nan());
        assert!(exp_f32(-1e4) > 0.0 && exp_f32(1e4).is_finite());
    }
}
