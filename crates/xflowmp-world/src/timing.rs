//! Time parametrisation of a polyline route into `L` samples along normalised time `u ∈ [0,1]`.
//!
//! The arc length follows the minimum-jerk rest-to-rest profile
//! `s(u) = S (10u³ − 15u⁴ + 6u⁵)` (zero velocity and acceleration at both ends), so a route
//! starts and stops at rest before smoothing rounds its corners.

use xflowmp_motion::{diff, Channel, MotionLayout};

/// Minimum-jerk profile `σ(u) = 10u³ − 15u⁴ + 6u⁵` on `[0, 1]`.
pub fn min_jerk(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
}

/// Samples the polyline `path` at `len` values `u_l = l/(len−1)`, at arc lengths `S σ(u_l)`;
/// returns the positions flat (`len × d`). The first and last samples are the polyline's ends
/// exactly.
pub fn parametrise(path: &[Vec<f64>], len: usize) -> Vec<f64> {
    let d = path[0].len();
    let fr: Vec<f64> = (0..len)
        .map(|l| min_jerk(l as f64 / (len.max(2) - 1) as f64))
        .collect();
    let mut out = sample_at_fractions(path, &fr);
    out[..d].copy_from_slice(&path[0]);
    out[(len - 1) * d..].copy_from_slice(&path[path.len() - 1]);
    out
}

/// Points of a polyline at increasing fractions `f ∈ [0,1]` of its arc length, flat.
fn sample_at_fractions(path: &[Vec<f64>], fractions: &[f64]) -> Vec<f64> {
    let mut cum = vec![0.0];
    for w in path.windows(2) {
        let seg = w[0]
            .iter()
            .zip(&w[1])
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        cum.push(cum.last().copied().unwrap_or(0.0) + seg);
    }
    let total = cum.last().copied().unwrap_or(0.0);
    let mut out = Vec::with_capacity(fractions.len() * path[0].len());
    let mut seg = 0;
    for f in fractions {
        let s = total * f;
        while seg + 2 < cum.len() && cum[seg + 1] < s {
            seg += 1;
        }
        let (a, b) = (&path[seg], &path[(seg + 1).min(path.len() - 1)]);
        let span = if cum.len() > 1 {
            cum[seg + 1] - cum[seg]
        } else {
            0.0
        };
        let t = if span > 0.0 {
            ((s - cum[seg]) / span).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.extend(a.iter().zip(b).map(|(x, y)| x + t * (y - x)));
    }
    out
}

/// Builds a flat motion `[q, q̇, q̈]` in `layout` from positions (`L × d`, normalised units): the
/// positions are copied, `q̇ = dq/du` and `q̈ = d²q/du²` are the finite differences of
/// [`diff::fill_derivatives`] (step `Δu = 1/(L−1)`), so they are consistent with `q` by
/// construction.
pub fn motion_from_positions(
    layout: &MotionLayout,
    positions: &[f64],
) -> Result<Vec<f32>, xflowmp_motion::MotionError> {
    let d = layout.dof;
    if positions.len() != layout.len * d {
        return Err(xflowmp_motion::MotionError::ShapeMismatch {
            what: "positions",
            expected: layout.len * d,
            got: positions.len(),
        });
    }
    let mut m = vec![0.0f32; layout.width()];
    for l in 0..layout.len {
        for j in 0..d {
            m[layout.index(l, Channel::Position, j)] = positions[l * d + j] as f32;
        }
    }
    diff::fill_derivatives(layout, &mut m)?;
    Ok(m)
}

/// Resamples `L × d` positions (flat) to `new_len` samples by linear interpolation in `u`.
pub fn resample_positions(positions: &[f64], d: usize, new_len: usize) -> Vec<f64> {
    let n = positions.len() / d;
    let mut out = Vec::with_capacity(new_len * d);
    for l in 0..new_len {
        let x = if new_len > 1 {
            l as f64 * (n - 1) as f64 / (new_len - 1) as f64
        } else {
            0.0
        };
        let i = (x.floor() as usize).min(n.saturating_sub(2));
        let t = x - i as f64;
        for j in 0..d {
            let a = positions[i * d + j];
            let b = positions[(i + 1).min(n - 1) * d + j];
            out.push(a + t * (b - a));
        }
    }
    out
}

/// Symmetric Hausdorff distance between two routes, each resampled to `n` points at uniform
/// arc length: `max(maxᵢ minₖ ‖aᵢ − bₖ‖, maxₖ minᵢ ‖aᵢ − bₖ‖)`. Routes that pass an obstacle on
/// different sides are at least its width apart; shortcut routes through the same gaps are
/// close.
pub fn route_distance(a: &[Vec<f64>], b: &[Vec<f64>], n: usize) -> f64 {
    let d = a[0].len();
    let pa = parametrise_uniform(a, n);
    let pb = parametrise_uniform(b, n);
    let directed = |x: &[f64], y: &[f64]| -> f64 {
        x.chunks_exact(d)
            .map(|p| {
                y.chunks_exact(d)
                    .map(|q| p.iter().zip(q).map(|(s, t)| (s - t) * (s - t)).sum::<f64>())
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max)
            .sqrt()
    };
    directed(&pa, &pb).max(directed(&pb, &pa))
}

/// `n` points at uniform arc length along a polyline.
fn parametrise_uniform(path: &[Vec<f64>], n: usize) -> Vec<f64> {
    let fr: Vec<f64> = (0..n).map(|i| i as f64 / (n.max(2) - 1) as f64).collect();
    sample_at_fractions(path, &fr)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn min_jerk_profile() {
        assert_eq!(min_jerk(0.0), 0.0);
        assert_eq!(min_jerk(1.0), 1.0);
        assert_relative_eq!(min_jerk(0.5), 0.5, epsilon = 1e-15);
        // σ'(0) = σ'(1) = 0 (rest to rest), by finite differences.
        let h = 1e-6;
        assert!(min_jerk(h) / h < 1e-9);
        assert!((1.0 - min_jerk(1.0 - h)) / h < 1e-9);
    }

    #[test]
    fn parametrise_hits_ends_and_stays_on_the_polyline() {
        let path = vec![vec![0.0, 0.0], vec![1.0, 0.0], vec![1.0, 1.0]];
        let q = parametrise(&path, 101);
        assert_eq!(&q[..2], &[0.0, 0.0]);
        assert_eq!(&q[200..], &[1.0, 1.0]);
        for p in q.chunks_exact(2) {
            // On the L-shaped polyline: y = 0 or x = 1.
            assert!(p[1].abs() < 1e-12 || (p[0] - 1.0).abs() < 1e-12);
        }
        // Half way in time is half way in arc length (σ(½) = ½): the corner.
        assert_relative_eq!(q[100], 1.0, epsilon = 1e-12);
        assert_relative_eq!(q[101], 0.0, epsilon = 1e-12);
    }

    #[test]
    fn route_distance_separates_sides() {
        let above = vec![vec![-1.0, 0.0], vec![0.0, 0.5], vec![1.0, 0.0]];
        let below = vec![vec![-1.0, 0.0], vec![0.0, -0.5], vec![1.0, 0.0]];
        assert_eq!(route_distance(&above, &above, 32), 0.0);
        assert!(route_distance(&above, &below, 32) > 0.4);
    }

    #[test]
    fn resampling_a_line_is_exact() {
        let q: Vec<f64> = (0..11).flat_map(|l| [l as f64, 2.0 * l as f64]).collect();
        let r = resample_positions(&q, 2, 21);
        for (i, p) in r.chunks_exact(2).enumerate() {
            assert_relative_eq!(p[0], i as f64 / 2.0, epsilon = 1e-12);
            assert_relative_eq!(p[1], i as f64, epsilon = 1e-12);
        }
    }
}
