//! How far a motion is from satisfying its endpoints and limits.

use xflowmp_motion::diff;

use crate::operators::third_difference;
use crate::Limits;

/// Largest amount by which each family of constraints is exceeded (0 when it holds), in the
/// units of the limits (normalised units inside the [`Projector`](crate::Projector)):
///
/// * `endpoints = max_j max(|q_{0,j} − start_j|, |q_{L−1,j} − goal_j|)`;
/// * `position = max_{l,j} max(q_{l,j} − upper_j, lower_j − q_{l,j}, 0)`;
/// * `velocity = max_{l,j} max(|(D₁q_j)_l| − v_max_j, 0)`, likewise `acceleration` with `D₂`,
///   `jerk` with `D₃` (0 without a jerk limit). The operators are those of
///   [`DiffOperator`](crate::DiffOperator), step `h`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Violations {
    /// Endpoint mismatch.
    pub endpoints: f64,
    /// Position-bound excess.
    pub position: f64,
    /// Velocity excess.
    pub velocity: f64,
    /// Acceleration excess.
    pub acceleration: f64,
    /// Jerk excess.
    pub jerk: f64,
}

impl Violations {
    /// The largest of the five (mixed units; `0` means every constraint holds).
    pub fn max(&self) -> f64 {
        [
            self.endpoints,
            self.position,
            self.velocity,
            self.acceleration,
            self.jerk,
        ]
        .into_iter()
        .fold(0.0, f64::max)
    }

    /// Measures positions `q` (`L·d`, sample-major) against `limits` with step `h`. Shapes are
    /// the caller's responsibility (checked by the public entry points).
    pub(crate) fn measure(
        limits: &Limits,
        h: f64,
        len: usize,
        q: &[f64],
        start: &[f64],
        goal: &[f64],
    ) -> Self {
        let d = limits.dof();
        let mut v = Self::default();
        let excess = |x: f64, b: f64| (x.abs() - b).max(0.0);
        for j in 0..d {
            let qj: Vec<f64> = (0..len).map(|l| q[l * d + j]).collect();
            v.endpoints = v
                .endpoints
                .max((qj[0] - start[j]).abs())
                .max((qj[len - 1] - goal[j]).abs());
            for &x in &qj {
                v.position = v.position.max(x - limits.upper[j]).max(limits.lower[j] - x);
            }
            for x in diff::first_derivative(&qj, h) {
                v.velocity = v.velocity.max(excess(x, limits.v_max[j]));
            }
            for x in diff::second_derivative(&qj, h) {
                v.acceleration = v.acceleration.max(excess(x, limits.a_max[j]));
            }
            if let Some(jm) = &limits.j_max {
                for x in third_difference(&qj, h) {
                    v.jerk = v.jerk.max(excess(x, jm[j]));
                }
            }
        }
        v
    }
}
