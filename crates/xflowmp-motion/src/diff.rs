//! Finite differences along the horizon, shared by data generation, projection and metrics.
//!
//! With step `h` and samples `f_0 … f_{L−1}`:
//!
//! * first derivative, interior: central `(f_{l+1} − f_{l−1}) / 2h`; at the two ends the
//!   second-order one-sided rule `(−3f_0 + 4f_1 − f_2) / 2h` (mirrored at the end), so the
//!   operator is exact for quadratics everywhere. With `L = 2` both ends use `(f_1 − f_0)/h`.
//! * second derivative, interior: central `(f_{l+1} − 2f_l + f_{l−1}) / h²`; at the ends the
//!   second-order one-sided rule `(2f_0 − 5f_1 + 4f_2 − f_3) / h²` (mirrored), exact for cubics
//!   everywhere. With `L < 4` every sample takes the central value of the nearest interior
//!   sample (`L = 3`) or zero (`L = 2`).

use crate::{Channel, MotionError, MotionLayout};

/// First derivative of `f` sampled with step `h` (rules in the [module docs](self)).
pub fn first_derivative(f: &[f64], h: f64) -> Vec<f64> {
    let n = f.len();
    let mut d = vec![0.0; n];
    match n {
        0 | 1 => {}
        2 => {
            let s = (f[1] - f[0]) / h;
            d[0] = s;
            d[1] = s;
        }
        _ => {
            d[0] = (-3.0 * f[0] + 4.0 * f[1] - f[2]) / (2.0 * h);
            d[n - 1] = (3.0 * f[n - 1] - 4.0 * f[n - 2] + f[n - 3]) / (2.0 * h);
            for l in 1..n - 1 {
                d[l] = (f[l + 1] - f[l - 1]) / (2.0 * h);
            }
        }
    }
    d
}

/// Second derivative of `f` sampled with step `h` (rules in the [module docs](self)).
pub fn second_derivative(f: &[f64], h: f64) -> Vec<f64> {
    let n = f.len();
    let mut d = vec![0.0; n];
    let h2 = h * h;
    if n < 3 {
        return d;
    }
    for l in 1..n - 1 {
        d[l] = (f[l + 1] - 2.0 * f[l] + f[l - 1]) / h2;
    }
    if n == 3 {
        d[0] = d[1];
        d[2] = d[1];
    } else {
        d[0] = (2.0 * f[0] - 5.0 * f[1] + 4.0 * f[2] - f[3]) / h2;
        d[n - 1] = (2.0 * f[n - 1] - 5.0 * f[n - 2] + 4.0 * f[n - 3] - f[n - 4]) / h2;
    }
    d
}

/// Overwrites the velocity and acceleration channels of a flat motion with the finite
/// differences of its position channel, step `Δu = 1/(L−1)` (normalised time).
pub fn fill_derivatives(layout: &MotionLayout, motion: &mut [f32]) -> Result<(), MotionError> {
    layout.check_width("motion", motion.len())?;
    let h = layout.du();
    for j in 0..layout.dof {
        let q = layout.extract_f64(motion, Channel::Position, j);
        let v: Vec<f32> = first_derivative(&q, h).iter().map(|&x| x as f32).collect();
        let a: Vec<f32> = second_derivative(&q, h).iter().map(|&x| x as f32).collect();
        layout.insert(motion, Channel::Velocity, j, &v);
        layout.insert(motion, Channel::Acceleration, j, &a);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn first_is_exact_on_quadratics(a in -5.0f64..5.0, b in -5.0f64..5.0, c in -5.0f64..5.0, n in 3usize..40) {
            let h = 1.0 / (n as f64 - 1.0);
            let f: Vec<f64> = (0..n).map(|l| { let x = l as f64 * h; a * x * x + b * x + c }).collect();
            let d = first_derivative(&f, h);
            for (l, dl) in d.iter().enumerate() {
                let x = l as f64 * h;
                prop_assert!((dl - (2.0 * a * x + b)).abs() < 1e-8);
            }
        }

        #[test]
        fn second_is_exact_on_cubics(a in -5.0f64..5.0, b in -5.0f64..5.0, c in -5.0f64..5.0, n in 4usize..40) {
            let h = 1.0 / (n as f64 - 1.0);
            let f: Vec<f64> = (0..n).map(|l| { let x = l as f64 * h; a * x * x * x + b * x * x + c * x }).collect();
            let d = second_derivative(&f, h);
            for (l, dl) in d.iter().enumerate() {
                let x = l as f64 * h;
                prop_assert!((dl - (6.0 * a * x + 2.0 * b)).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn short_horizons() {
        assert_eq!(first_derivative(&[1.0, 3.0], 0.5), vec![4.0, 4.0]);
        assert_eq!(second_derivative(&[1.0, 3.0], 0.5), vec![0.0, 0.0]);
        assert_eq!(
            second_derivative(&[0.0, 1.0, 4.0], 1.0),
            vec![2.0, 2.0, 2.0]
        );
    }

    #[test]
    fn fill_derivatives_of_a_parabola() {
        let lay = MotionLayout::new(11, 1).unwrap();
        let mut m = vec![0.0f32; lay.width()];
        for l in 0..11 {
            let u = l as f32 / 10.0;
            m[lay.index(l, Channel::Position, 0)] = u * u;
        }
        fill_derivatives(&lay, &mut m).unwrap();
        for l in 0..11 {
            let u = l as f64 / 10.0;
            assert_relative_eq!(
                m[lay.index(l, Channel::Velocity, 0)] as f64,
                2.0 * u,
                epsilon = 1e-5
            );
            assert_relative_eq!(
                m[lay.index(l, Channel::Acceleration, 0)] as f64,
                2.0,
                epsilon = 1e-4
            );
        }
    }
}
