use xflowmp_motion::{diff, Channel, MotionLayout};

use crate::EvalError;

/// Bandwidths `a` of the Gaussian kernel mixture of the MMD (design §9).
pub const MMD_BANDWIDTHS: [f64; 5] = [0.01, 0.1, 1.0, 10.0, 100.0];

/// The flattened position channel `(q_0, …, q_{L−1})` (`L·d` numbers) of a flat motion.
pub fn positions(layout: &MotionLayout, motion: &[f32]) -> Result<Vec<f64>, EvalError> {
    layout.check_width("motion", motion.len())?;
    let mut out = Vec::with_capacity(layout.len * layout.dof);
    for l in 0..layout.len {
        for j in 0..layout.dof {
            out.push(motion[layout.index(l, Channel::Position, j)] as f64);
        }
    }
    Ok(out)
}

/// The kernel mixture `k(x, y) = Σ_a exp(−‖x − y‖² / (2a))`, `a ∈` [`MMD_BANDWIDTHS`].
///
/// The bandwidth `a` divides the squared distance directly (the multiscale-RBF convention of
/// the MMD code MPD-style evaluations use), so `a = 100` is a length scale of 10.
fn kernel(d2: f64) -> f64 {
    MMD_BANDWIDTHS.iter().map(|a| (-0.5 * d2 / a).exp()).sum()
}

fn mean_kernel(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    let mut total = 0.0;
    for x in a {
        for y in b {
            let d2: f64 = x.iter().zip(y).map(|(p, q)| (p - q) * (p - q)).sum();
            total += kernel(d2);
        }
    }
    total / (a.len() * b.len()) as f64
}

/// The three mean kernels of the biased MMD estimator (paper Eq. 14) of one task, kept apart
/// so a difference in MMD can be read as spread or as distance: with `M` generated motions
/// `q_i` and `N` expert motions `q_j`,
///
/// - `generated = 1/M² Σ_{i,i'} k(q_i, q_i')`: how alike the samples are (high when they
///   cluster, `5/M` at least from the diagonal alone),
/// - `cross = 1/(MN) Σ_{i,j} k(q_i, q_j)`: how close they come to the experts,
/// - `reference = 1/N² Σ_{j,j'} k(q_j, q_j')`: the experts' own (the same for every method).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MmdTerms {
    /// `1/M² Σ_{i,i'} k(q_i, q_i')`.
    pub generated: f64,
    /// `1/(MN) Σ_{i,j} k(q_i, q_j)`.
    pub cross: f64,
    /// `1/N² Σ_{j,j'} k(q_j, q_j')`.
    pub reference: f64,
}

impl MmdTerms {
    /// `MMD = generated − 2 cross + reference`, clamped at 0 against rounding.
    pub fn mmd(&self) -> f64 {
        (self.generated - 2.0 * self.cross + self.reference).max(0.0)
    }
}

/// The [`MmdTerms`] of generated motions against the expert motions of one task, over the
/// flattened positions ([`positions`]).
pub fn mmd_terms(
    layout: &MotionLayout,
    generated: &[Vec<f32>],
    experts: &[Vec<f32>],
) -> Result<MmdTerms, EvalError> {
    if generated.is_empty() {
        return Err(EvalError::Empty("generated motions for MMD"));
    }
    if experts.is_empty() {
        return Err(EvalError::Empty("expert motions for MMD"));
    }
    let flat = |set: &[Vec<f32>]| -> Result<Vec<Vec<f64>>, EvalError> {
        set.iter().map(|m| positions(layout, m)).collect()
    };
    let (g, e) = (flat(generated)?, flat(experts)?);
    if g.iter().chain(&e).flatten().any(|v| !v.is_finite()) {
        return Err(EvalError::NonFinite("MMD input"));
    }
    Ok(MmdTerms {
        generated: mean_kernel(&g, &g),
        cross: mean_kernel(&g, &e),
        reference: mean_kernel(&e, &e),
    })
}

/// Maximum mean discrepancy between generated motions and expert motions of one task (paper
/// Eq. 14, the biased estimator, diagonal terms included):
///
/// `MMD = 1/M² Σ_{i,i'} k(q_i, q_i') − 2/(MN) Σ_{i,j} k(q_i, q_j) + 1/N² Σ_{j,j'} k(q_j, q_j')`
///
/// over the flattened positions ([`positions`]). It is ≥ 0 and 0 for identical sets.
pub fn mmd(
    layout: &MotionLayout,
    generated: &[Vec<f32>],
    experts: &[Vec<f32>],
) -> Result<f64, EvalError> {
    Ok(mmd_terms(layout, generated, experts)?.mmd())
}

/// Trapezoidal `∫₀¹ f(u) du` of samples with step `Δu`.
fn trapezoid(f: &[f64], du: f64) -> f64 {
    let n = f.len();
    let inner: f64 = f.iter().sum();
    du * (inner - 0.5 * (f[0] + f[n - 1]))
}

/// `Σ_j` over coordinates of the squared finite-difference derivative of the positions.
fn squared_norms(layout: &MotionLayout, motion: &[f32], order: u8) -> Result<Vec<f64>, EvalError> {
    layout.check_width("motion", motion.len())?;
    let h = layout.du();
    let mut acc = vec![0.0; layout.len];
    for j in 0..layout.dof {
        let q = layout.extract_f64(motion, Channel::Position, j);
        let d = if order == 1 {
            diff::first_derivative(&q, h)
        } else {
            diff::second_derivative(&q, h)
        };
        for (a, v) in acc.iter_mut().zip(d) {
            *a += v * v;
        }
    }
    if acc.iter().any(|v| !v.is_finite()) {
        return Err(EvalError::NonFinite("motion positions"));
    }
    Ok(acc)
}

/// Trajectory jerkiness `TJ = ∫₀¹ ‖q̈(u)‖² du` (paper Eq. 15 in normalised time), with `q̈` the
/// central second difference of the position channel and the trapezoidal rule over the `L`
/// samples (`Δu = 1/(L−1)`).
pub fn jerkiness(layout: &MotionLayout, motion: &[f32]) -> Result<f64, EvalError> {
    Ok(trapezoid(&squared_norms(layout, motion, 2)?, layout.du()))
}

/// Energy `EC = ∫₀¹ ‖q̇(u)‖² du` (paper Eq. 16 in normalised time), with `q̇` the central first
/// difference of the position channel and the trapezoidal rule.
pub fn energy(layout: &MotionLayout, motion: &[f32]) -> Result<f64, EvalError> {
    Ok(trapezoid(&squared_norms(layout, motion, 1)?, layout.du()))
}

/// Consistency of a motion's own velocity channel with its positions: the root mean square of
/// `q̇_l − (Dq)_l` over samples and coordinates, `D` the finite difference of
/// [`xflowmp_motion::diff`].
pub fn consistency_error(layout: &MotionLayout, motion: &[f32]) -> Result<f64, EvalError> {
    layout.check_width("motion", motion.len())?;
    let h = layout.du();
    let mut sum = 0.0;
    for j in 0..layout.dof {
        let q = layout.extract_f64(motion, Channel::Position, j);
        let v = layout.extract(motion, Channel::Velocity, j);
        for (dq, vl) in diff::first_derivative(&q, h).iter().zip(v) {
            sum += (dq - vl as f64).powi(2);
        }
    }
    let rms = (sum / (layout.len * layout.dof) as f64).sqrt();
    if !rms.is_finite() {
        return Err(EvalError::NonFinite("motion"));
    }
    Ok(rms)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn line(layout: &MotionLayout, from: [f32; 2], to: [f32; 2]) -> Vec<f32> {
        let mut m = vec![0.0; layout.width()];
        for l in 0..layout.len {
            let u = l as f32 / (layout.len - 1) as f32;
            for j in 0..2 {
                m[layout.index(l, Channel::Position, j)] = from[j] + (to[j] - from[j]) * u;
            }
        }
        diff::fill_derivatives(layout, &mut m).unwrap();
        m
    }

    #[test]
    fn mmd_of_a_set_with_itself_is_zero_and_grows_with_a_shift() {
        let lay = MotionLayout::new(16, 2).unwrap();
        let set: Vec<Vec<f32>> = (0..5)
            .map(|i| line(&lay, [-1.0, i as f32 / 5.0], [1.0, 0.0]))
            .collect();
        assert_relative_eq!(mmd(&lay, &set, &set).unwrap(), 0.0, epsilon = 1e-12);
        let mut last = 0.0;
        for shift in [0.01f32, 0.05, 0.2, 0.5] {
            let moved: Vec<Vec<f32>> = set
                .iter()
                .map(|m| {
                    let mut m = m.clone();
                    for l in 0..lay.len {
                        m[lay.index(l, Channel::Position, 1)] += shift;
                    }
                    m
                })
                .collect();
            let v = mmd(&lay, &moved, &set).unwrap();
            assert!(v > last, "MMD {v} at shift {shift} should exceed {last}");
            last = v;
        }
    }

    #[test]
    fn mmd_terms_of_one_sample_against_one_expert_are_the_kernel_values() {
        // One motion each: generated = reference = k(0) = 5 (five bandwidths), cross = k(d²).
        let lay = MotionLayout::new(2, 2).unwrap();
        let (a, mut b) = (vec![0.0f32; lay.width()], vec![0.0f32; lay.width()]);
        b[lay.index(1, Channel::Position, 0)] = 1.0;
        let t = mmd_terms(&lay, std::slice::from_ref(&a), std::slice::from_ref(&b)).unwrap();
        let k1: f64 = MMD_BANDWIDTHS.iter().map(|w| (-0.5 / w).exp()).sum();
        assert_relative_eq!(t.generated, 5.0, epsilon = 1e-12);
        assert_relative_eq!(t.reference, 5.0, epsilon = 1e-12);
        assert_relative_eq!(t.cross, k1, epsilon = 1e-12);
        assert_relative_eq!(t.mmd(), 10.0 - 2.0 * k1, epsilon = 1e-12);
        assert_relative_eq!(t.mmd(), mmd(&lay, &[a], &[b]).unwrap(), epsilon = 1e-15);
    }

    #[test]
    fn mmd_hand_value() {
        // One motion each, L = 2, d = 1: positions (0, 0) and (1, 1), ‖x − y‖² = 2.
        // MMD = k(0) − 2k(2) + k(0) = 2 Σ_a (1 − exp(−1/a)).
        let lay = MotionLayout::new(2, 1).unwrap();
        let a = vec![0.0f32, 0.0, 0.0, 0.0, 0.0, 0.0];
        let b = vec![1.0f32, 0.0, 0.0, 1.0, 0.0, 0.0];
        let expect: f64 = MMD_BANDWIDTHS
            .iter()
            .map(|w| 2.0 * (1.0 - (-1.0 / w).exp()))
            .sum();
        assert_relative_eq!(mmd(&lay, &[a], &[b]).unwrap(), expect, epsilon = 1e-12);
    }

    #[test]
    fn jerkiness_of_a_constant_velocity_line_is_zero() {
        // L = 65 and dyadic end points: every sample and difference is exact in f32, so the
        // second difference is exactly 0.
        let lay = MotionLayout::new(65, 2).unwrap();
        let m = line(&lay, [-0.5, 0.25], [0.5, -0.25]);
        assert_eq!(jerkiness(&lay, &m).unwrap(), 0.0);
    }

    #[test]
    fn energy_of_constant_speed_is_speed_squared() {
        let lay = MotionLayout::new(101, 2).unwrap();
        // From (−0.3, 0) to (0.3, 0.8): speed v = ‖Δq‖ = 1 per unit u.
        let m = line(&lay, [-0.3, 0.0], [0.3, 0.8]);
        assert_relative_eq!(energy(&lay, &m).unwrap(), 1.0, epsilon = 1e-5);
    }

    #[test]
    fn jerkiness_of_a_parabola() {
        // q(u) = u²: q̈ = 2 ⇒ TJ = 4 (the second difference is exact on quadratics).
        let lay = MotionLayout::new(50, 1).unwrap();
        let mut m = vec![0.0f32; lay.width()];
        for l in 0..lay.len {
            let u = l as f32 / 49.0;
            m[lay.index(l, Channel::Position, 0)] = u * u;
        }
        assert_relative_eq!(jerkiness(&lay, &m).unwrap(), 4.0, epsilon = 1e-3);
    }

    #[test]
    fn consistency_error_sees_a_wrong_velocity_channel() {
        let lay = MotionLayout::new(32, 2).unwrap();
        let mut m = line(&lay, [0.0, 0.0], [1.0, 1.0]);
        assert!(consistency_error(&lay, &m).unwrap() < 1e-6);
        for l in 0..lay.len {
            m[lay.index(l, Channel::Velocity, 0)] += 0.5;
        }
        // Off by 0.5 in one of two coordinates: RMS = 0.5/√2.
        assert_relative_eq!(
            consistency_error(&lay, &m).unwrap(),
            0.5 / 2f64.sqrt(),
            epsilon = 1e-5
        );
    }

    #[test]
    fn errors() {
        let lay = MotionLayout::new(4, 1).unwrap();
        assert!(mmd(&lay, &[], &[vec![0.0; 12]]).is_err());
        assert!(mmd(&lay, &[vec![0.0; 11]], &[vec![0.0; 12]]).is_err());
        let mut nan = vec![0.0f32; 12];
        nan[0] = f32::NAN;
        assert!(jerkiness(&lay, &nan).is_err());
        assert!(mmd(&lay, &[nan], &[vec![0.0; 12]]).is_err());
    }

    proptest! {
        #[test]
        fn mmd_is_symmetric_and_nonnegative(vals in proptest::collection::vec(-1.0f32..1.0, 4 * 24)) {
            let lay = MotionLayout::new(4, 2).unwrap();
            let sets: Vec<Vec<f32>> = vals.chunks(24).map(|c| c.to_vec()).collect();
            let (a, b) = (&sets[..2], &sets[2..]);
            let ab = mmd(&lay, a, b).unwrap();
            let ba = mmd(&lay, b, a).unwrap();
            prop_assert!(ab >= 0.0);
            prop_assert!((ab - ba).abs() < 1e-10);
        }
    }
}
