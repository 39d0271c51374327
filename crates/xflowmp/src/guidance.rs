//! Cost-guided sampling: the learned drift is bent, during the last part of the flow, towards
//! motions whose predicted end point keeps clear of the obstacles.
//!
//! At flow time `s ≥ s₀`, for each sample of the batch:
//!
//! 1. read the end point the drift points at, `x̂1 = B(s)⁻¹ (v_θ − A(s) x_s)` (the mean path's
//!    affine map of `xflowmp_bridge::PredictionMap`; for the linear path `x̂1 = x_s + (1 − s) v_θ`),
//!    and set its first and last positions to the task's;
//! 2. find a push `P` (`L × d`, normalised positions, zero at both ends) that moves `x̂1`'s
//!    positions `c` clear of the obstacles, smooth along the horizon, by `n` fixed-point rounds
//!    `P ← P + G_σ ∗ Δ(q̂ + P)`, where `Δ` is the environment's per-waypoint Gauss–Newton step
//!    to clearance `δ + c` ([`crate::Environment::guidance_push`]; asked at every `k`-th
//!    waypoint and interpolated linearly in between) and `G_σ` a Gaussian of `σ` samples (the
//!    experts' routes bend over tens of samples, a per-waypoint push would make kinks);
//! 3. lift the push to the whole state in model space, `δ = [P / s_q, D₁P / s_v, D₂P / s_a]` (the
//!    finite differences of `xflowmp_motion::diff`, so the pushed end point stays a consistent
//!    motion), and add `λ B(s) δ` to the drift: the drift that points at `x̂1 + λ δ`.
//!
//! `B(s)` grows like `1/(1 − s)` (evaluated at `min(s, 1 − 0.05)`), so a push asked for late
//! in the flow is carried out in the steps that remain. Environments without obstacles push
//! nothing, and guidance is then a no-op.

use xflowmp_motion::{diff, Channel, ChannelScale, MotionLayout, SplineCodec};

use crate::PlanError;

/// Largest number of fixed-point rounds [`Guidance::iterations`] may ask for.
pub const MAX_GUIDANCE_ITERATIONS: usize = 100;

/// Settings of cost-guided sampling ([`crate::SamplerSettings::guidance`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Guidance {
    /// `s₀ ∈ [0, 1)`: the flow time from which the drift is guided.
    pub start: f64,
    /// `λ ≥ 0`: how much of the push the drift is bent by (`1`: all of it).
    pub strength: f64,
    /// `c ≥ 0`: the clearance beyond the environment's margin the push aims for, in the
    /// environment's units (metres for RobotPointMass and the arm's link spheres).
    pub clearance: f64,
    /// `σ ≥ 0`: the Gaussian's standard deviation along the horizon, in samples (`0`: no
    /// smoothing).
    pub smoothing: f64,
    /// `n ∈ [1, 100]`: fixed-point rounds of the push.
    pub iterations: usize,
    /// `k ≥ 1`: the world is asked for the per-waypoint step at every `k`-th waypoint (and the
    /// last), and the steps in between are interpolated linearly before smoothing. A clearance
    /// query is cheap for a point robot and costs forward kinematics for an arm; with `k` well
    /// under `σ` the smoothed push barely changes. Files recorded without it read `1`.
    #[serde(default = "every_waypoint")]
    pub stride: usize,
}

fn every_waypoint() -> usize {
    1
}

impl Guidance {
    /// Checks every setting, naming the one that is out of range.
    pub fn validate(&self) -> Result<(), PlanError> {
        let bad = |name: &'static str, value: f64, why: &'static str| {
            Err(PlanError::InvalidSetting { name, value, why })
        };
        if !(self.start.is_finite() && (0.0..1.0).contains(&self.start)) {
            return bad(
                "guidance.start",
                self.start,
                "the flow time guidance starts at must lie in [0, 1)",
            );
        }
        if !(self.strength.is_finite() && self.strength >= 0.0) {
            return bad(
                "guidance.strength",
                self.strength,
                "the guidance strength must be finite and ≥ 0",
            );
        }
        if !(self.clearance.is_finite() && self.clearance >= 0.0) {
            return bad(
                "guidance.clearance",
                self.clearance,
                "the guidance clearance must be finite and ≥ 0",
            );
        }
        if !(self.smoothing.is_finite() && self.smoothing >= 0.0) {
            return bad(
                "guidance.smoothing",
                self.smoothing,
                "the smoothing σ (samples) must be finite and ≥ 0",
            );
        }
        if self.stride == 0 {
            return bad(
                "guidance.stride",
                0.0,
                "the push is evaluated at every k-th waypoint, k ≥ 1",
            );
        }
        if !(1..=MAX_GUIDANCE_ITERATIONS).contains(&self.iterations) {
            return bad(
                "guidance.iterations",
                self.iterations as f64,
                "the push needs between 1 and 100 fixed-point rounds",
            );
        }
        Ok(())
    }

    /// Whether the drift is guided at flow time `s`.
    pub fn active_at(&self, s: f64) -> bool {
        self.strength > 0.0 && s >= self.start
    }
}

/// A Gaussian smoother along the horizon that keeps both ends at zero:
/// `(G_σ ∗ p)_l = Σ_{|k| ≤ ⌈3σ⌉} w_k p̃_{l+k} / Σ_k w_k` with `w_k = exp(−k²/2σ²)`, where `p̃` is
/// `p` extended oddly about the first and last samples (`p̃_{−m} = −p_m`,
/// `p̃_{L−1+m} = −p_{L−1−m}`). A push that is zero at the ends stays zero there, and so does its
/// second difference, so the pushed motion bends smoothly away from the fixed start and goal
/// (clamping a smoothed push to zero there instead leaves a kink whose second difference, at
/// `L = 256`, is ≈ 6·10⁴ times the push).
pub(crate) struct Smoother {
    weights: Vec<f64>,
}

impl Smoother {
    /// The smoother of standard deviation `sigma` samples (`≤ 0`: the identity).
    pub(crate) fn new(sigma: f64) -> Self {
        if sigma.is_nan() || sigma <= 0.0 {
            return Self { weights: vec![1.0] };
        }
        let radius = (3.0 * sigma).ceil() as usize;
        let weights = (0..=radius)
            .map(|k| (-((k * k) as f64) / (2.0 * sigma * sigma)).exp())
            .collect();
        Self { weights }
    }

    /// Smooths each of the `d` columns of `p` (`L × d`, row-major) into `out` (same length);
    /// leaves `out` alone when the shapes do not fit.
    pub(crate) fn apply(&self, p: &[f64], d: usize, out: &mut [f64]) {
        if d == 0 || p.len() != out.len() || !p.len().is_multiple_of(d) || p.is_empty() {
            return;
        }
        let len = p.len() / d;
        let radius = self.weights.len() - 1;
        let total: f64 = self.weights[0] + 2.0 * self.weights[1..].iter().sum::<f64>();
        // Each column's odd extension, padded by r on both sides, and the kernel w_{|k|},
        // k = −r..=r, accumulated tap by tap over all outputs at once: every output still sums
        // its terms in the order k = −r..=r, and the inner loop runs over independent outputs.
        let mut column = vec![0.0; len + 2 * radius];
        let mut acc = vec![0.0; len];
        for j in 0..d {
            for (i, c) in column.iter_mut().enumerate() {
                *c = odd_extension(p, d, j, i as isize - radius as isize);
            }
            acc.fill(0.0);
            for tap in 0..=2 * radius {
                let w = self.weights[tap.abs_diff(radius)];
                for (a, x) in acc.iter_mut().zip(&column[tap..tap + len]) {
                    *a += w * x;
                }
            }
            for (l, a) in acc.iter().enumerate() {
                out[l * d + j] = a / total;
            }
        }
    }
}

/// Column `j` of `p` (`L × d`, row-major) at index `m` (any integer), extended oddly about both
/// ends: each reflection about an end flips the sign, so the extension is zero-mean about the
/// ends and a smoothed push that is zero there stays zero.
fn odd_extension(p: &[f64], d: usize, j: usize, m: isize) -> f64 {
    let last = (p.len() / d) as isize - 1;
    let (mut m, mut sign) = (m, 1.0);
    for _ in 0..64 {
        if m < 0 {
            m = -m;
            sign = -sign;
        } else if m > last {
            m = 2 * last - m;
            sign = -sign;
        } else {
            return sign * p[m as usize * d + j];
        }
    }
    0.0
}

/// Where a model's end points live: grid motions of `layout`, and for a spline model the
/// codec of its states; `channel_scale` converts model units to normalised ones.
pub(crate) struct PushSpace<'a> {
    pub layout: &'a MotionLayout,
    pub codec: Option<&'a SplineCodec>,
    pub channel_scale: &'a ChannelScale,
}

/// Steps 1–3 for one predicted end point: `y` holds `x̂1` (model units, the model's state
/// layout) on entry. Its ends are set to the task's, a spline state is decoded to its grid
/// motion, and when any waypoint needs a push, `y` becomes the lifted push `δ` (model units)
/// and the result is `true`; otherwise `false`, and `y` holds no direction.
pub(crate) fn push_endpoint(
    env: &dyn crate::Environment,
    space: &PushSpace<'_>,
    task: &xflowmp_motion::Task,
    guidance: &Guidance,
    smoother: &Smoother,
    y: &mut [f32],
) -> Result<bool, PlanError> {
    let layout = space.layout;
    let state_layout = match space.codec {
        Some(codec) => codec.state_layout(),
        None => *layout,
    };
    space.channel_scale.from_model(&state_layout, y);
    crate::planner::set_endpoints(&state_layout, task, y);
    let pushed = match space.codec {
        None => push(env, layout, y, guidance, smoother)?
            .map(|p| lift(layout, &p, space.channel_scale.scale, y))
            .transpose()?,
        Some(codec) => {
            let mut grid = vec![0.0; layout.width()];
            codec.decode(y, &mut grid)?;
            push(env, layout, &grid, guidance, smoother)?
                .map(|p| lift_to_spline(codec, &p, space.channel_scale.scale, y))
                .transpose()?
        }
    };
    Ok(pushed.is_some())
}

/// The push of step 2 for one predicted motion `x1_hat` (normalised, model space: only the
/// position channel is read): `n` rounds of `P ← P + G_σ ∗ Δ(q̂ + P)` with the steps `Δ` of
/// the end samples set to zero, so `P_0 = P_{L−1} = 0`.
/// Returns `P` (`L × d`) and whether any waypoint needed a push.
pub(crate) fn push(
    env: &dyn crate::Environment,
    layout: &MotionLayout,
    x1_hat: &[f32],
    guidance: &Guidance,
    smoother: &Smoother,
) -> Result<Option<Vec<f64>>, PlanError> {
    let (len, d) = (layout.len, layout.dof);
    let q_hat: Vec<f64> = (0..len)
        .flat_map(|l| (0..d).map(move |j| (l, j)))
        .map(|(l, j)| x1_hat[layout.index(l, Channel::Position, j)] as f64)
        .collect();
    // The waypoints the world is asked about: every k-th, and the last.
    let mut at: Vec<usize> = (0..len).step_by(guidance.stride.max(1)).collect();
    if at.last() != Some(&(len - 1)) {
        at.push(len - 1);
    }
    let sub = MotionLayout::new(at.len(), d)?;
    let mut p = vec![0.0; len * d];
    let (mut y, mut y_sub, mut step_sub) = (
        vec![0.0; len * d],
        vec![0.0; at.len() * d],
        vec![0.0; at.len() * d],
    );
    let (mut step, mut smooth) = (vec![0.0; len * d], vec![0.0; len * d]);
    let mut any = false;
    for _ in 0..guidance.iterations {
        for ((yi, q), pi) in y.iter_mut().zip(&q_hat).zip(&p) {
            *yi = q + pi;
        }
        for (row, &l) in y_sub.chunks_exact_mut(d).zip(&at) {
            row.copy_from_slice(&y[l * d..(l + 1) * d]);
        }
        if env.guidance_push(&sub, &y_sub, guidance.clearance, &mut step_sub)? == 0 {
            break;
        }
        interpolate(&at, &step_sub, d, &mut step);
        any = true;
        // The ends are the task's and never move.
        step[..d].fill(0.0);
        step[(len - 1) * d..].fill(0.0);
        smoother.apply(&step, d, &mut smooth);
        for (pi, s) in p.iter_mut().zip(&smooth) {
            *pi += s;
        }
    }
    Ok(any.then_some(p))
}

/// Linear interpolation along the horizon of values `v` (`|at| × d`) known at the increasing
/// waypoints `at` (first 0, last `L − 1`) into `out` (`L × d`).
fn interpolate(at: &[usize], v: &[f64], d: usize, out: &mut [f64]) {
    for (i, w) in at.windows(2).enumerate() {
        let (a, b) = (w[0], w[1]);
        for l in a..=b {
            let t = (l - a) as f64 / (b - a).max(1) as f64;
            for j in 0..d {
                out[l * d + j] = (1.0 - t) * v[i * d + j] + t * v[(i + 1) * d + j];
            }
        }
    }
    if at.len() == 1 {
        out[..d].copy_from_slice(&v[..d]);
    }
}

/// Step 3: the push `p` (`L × d`) lifted to a model-space motion
/// `δ = [P / s_q, D₁P / s_v, D₂P / s_a]` (the model's channel scales; `s_q = 1` for every
/// shipped model), written into `delta` (`L·3d`).
pub(crate) fn lift(
    layout: &MotionLayout,
    p: &[f64],
    channel_scale: [f32; 3],
    delta: &mut [f32],
) -> Result<(), PlanError> {
    let d = layout.dof;
    delta.fill(0.0);
    for l in 0..layout.len {
        for j in 0..d {
            delta[layout.index(l, Channel::Position, j)] = p[l * d + j] as f32;
        }
    }
    diff::fill_derivatives(layout, delta)?;
    to_model_units(layout, channel_scale, delta);
    Ok(())
}

/// Divides each channel of a flat direction by the model's scale of that channel.
fn to_model_units(layout: &MotionLayout, channel_scale: [f32; 3], delta: &mut [f32]) {
    for l in 0..layout.len {
        for c in Channel::ALL {
            for j in 0..layout.dof {
                delta[layout.index(l, c, j)] /= channel_scale[c as usize];
            }
        }
    }
}

/// Step 3 for a spline model: the push `p` (`L × d`) as a direction of its states,
/// `δ = [δc, G1 δc, G2 δc]` with `δc` the least-squares spline of `p` with zero end control
/// points (`SplineCodec::encode_positions`), each channel divided by the model's scale, into
/// `delta` (`K·3d`).
pub(crate) fn lift_to_spline(
    codec: &SplineCodec,
    p: &[f64],
    channel_scale: [f32; 3],
    delta: &mut [f32],
) -> Result<(), PlanError> {
    codec.encode_positions(p, delta)?;
    to_model_units(&codec.state_layout(), channel_scale, delta);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn guidance() -> Guidance {
        Guidance {
            start: 0.5,
            strength: 1.0,
            clearance: 0.03,
            smoothing: 12.0,
            iterations: 6,
            stride: 1,
        }
    }

    #[test]
    fn interpolation_is_exact_on_lines_and_keeps_the_known_values() {
        let at = [0, 3, 4, 9];
        let v = [0.0, 3.0, 4.0, -1.0];
        let mut out = vec![f64::NAN; 10];
        interpolate(&at, &v, 1, &mut out);
        assert_eq!(out[..5], [0.0, 1.0, 2.0, 3.0, 4.0]);
        assert_eq!(out[9], -1.0);
        assert!((out[6] - (4.0 - 2.0)).abs() < 1e-12);
    }

    #[test]
    fn every_setting_out_of_range_is_named() {
        assert!(guidance().validate().is_ok());
        let cases: [(&str, Guidance); 9] = [
            (
                "guidance.stride",
                Guidance {
                    stride: 0,
                    ..guidance()
                },
            ),
            (
                "guidance.start",
                Guidance {
                    start: 1.0,
                    ..guidance()
                },
            ),
            (
                "guidance.start",
                Guidance {
                    start: -0.1,
                    ..guidance()
                },
            ),
            (
                "guidance.strength",
                Guidance {
                    strength: -1.0,
                    ..guidance()
                },
            ),
            (
                "guidance.strength",
                Guidance {
                    strength: f64::NAN,
                    ..guidance()
                },
            ),
            (
                "guidance.clearance",
                Guidance {
                    clearance: -0.01,
                    ..guidance()
                },
            ),
            (
                "guidance.smoothing",
                Guidance {
                    smoothing: f64::INFINITY,
                    ..guidance()
                },
            ),
            (
                "guidance.iterations",
                Guidance {
                    iterations: 0,
                    ..guidance()
                },
            ),
            (
                "guidance.iterations",
                Guidance {
                    iterations: 101,
                    ..guidance()
                },
            ),
        ];
        for (name, g) in cases {
            match g.validate() {
                Err(PlanError::InvalidSetting { name: n, .. }) => assert_eq!(n, name),
                other => panic!("{g:?}: {other:?}"),
            }
        }
    }

    /// The smoother's definition, one output at a time: `Σ_k w_|k| ext(l + k) / Σ_k w_|k|`.
    fn smoothed_by_definition(s: &Smoother, p: &[f64], d: usize) -> Vec<f64> {
        let len = p.len() / d;
        let r = s.weights.len() as isize - 1;
        let total: f64 = s.weights[0] + 2.0 * s.weights[1..].iter().sum::<f64>();
        (0..len * d)
            .map(|i| {
                let (l, j) = ((i / d) as isize, i % d);
                let num: f64 = (-r..=r)
                    .map(|k| s.weights[k.unsigned_abs()] * odd_extension(p, d, j, l + k))
                    .sum();
                num / total
            })
            .collect()
    }

    #[test]
    fn the_windowed_smoother_equals_its_definition_bit_for_bit() {
        // Radii below, near and above the horizon (several reflections).
        for (sigma, len) in [(2.0, 41), (18.0, 256), (18.0, 30), (40.0, 9)] {
            let s = Smoother::new(sigma);
            let p: Vec<f64> = (0..2 * len)
                .map(|i| ((i * 37 % 101) as f64 / 101.0 - 0.5) * (1.0 + i as f64))
                .collect();
            let mut out = vec![0.0; p.len()];
            s.apply(&p, 2, &mut out);
            assert_eq!(out, smoothed_by_definition(&s, &p, 2), "σ {sigma}, L {len}");
        }
    }

    #[test]
    fn the_smoother_spreads_a_spike_symmetrically_and_keeps_the_ends_at_zero() {
        let s = Smoother::new(2.0);
        let mut spike = vec![0.0; 41];
        spike[20] = 1.0;
        let mut out = vec![0.0; 41];
        s.apply(&spike, 1, &mut out);
        for k in 1..=6 {
            assert!((out[20 - k] - out[20 + k]).abs() < 1e-15);
            assert!(out[20 + k] < out[20 + k - 1]);
        }
        // Interior weights: w_k / Σ w, Σ over |k| ≤ 6 of exp(−k²/8).
        let total: f64 = (-6i32..=6).map(|k| (-(k * k) as f64 / 8.0).exp()).sum();
        assert!((out[20] - 1.0 / total).abs() < 1e-15);
        // A push near an end: the smoothed push is zero at the end, odd about it, so its
        // second difference there is zero too.
        let mut near = vec![0.0; 41];
        near[2] = 1.0;
        s.apply(&near, 1, &mut out);
        assert_eq!(out[0], 0.0);
        assert!(out[1] > 0.0);
        assert!((out[2] - 2.0 * out[1] + out[0]).abs() < 0.7 * out[2]);
        // Two columns are smoothed independently; an odd function about the ends
        // (a sine over the horizon) is nearly kept.
        let len = 101;
        let sine: Vec<f64> = (0..len)
            .flat_map(|l| {
                let v = (std::f64::consts::PI * l as f64 / (len - 1) as f64).sin();
                [v, -v]
            })
            .collect();
        let mut out = vec![0.0; 2 * len];
        s.apply(&sine, 2, &mut out);
        for (a, b) in out.iter().zip(&sine) {
            assert!((a - b).abs() < 2e-3, "{a} {b}");
        }
        // σ = 0 is the identity; mismatched shapes leave the output alone.
        let mut same = vec![0.0; 41];
        Smoother::new(0.0).apply(&spike, 1, &mut same);
        assert_eq!(same, spike);
        let mut untouched = vec![7.0; 3];
        s.apply(&spike, 1, &mut untouched);
        assert_eq!(untouched, vec![7.0; 3]);
    }

    #[test]
    fn the_lifted_push_is_a_consistent_motion_in_model_space() {
        let layout = MotionLayout::new(16, 2).unwrap();
        let p: Vec<f64> = (0..32).map(|i| ((i / 2) as f64 * 0.3).sin()).collect();
        let mut delta = vec![0.0f32; layout.width()];
        lift(&layout, &p, [0.5, 2.0, 4.0], &mut delta).unwrap();
        let mut reference = vec![0.0f32; layout.width()];
        for l in 0..16 {
            for j in 0..2 {
                reference[layout.index(l, Channel::Position, j)] = p[l * 2 + j] as f32;
            }
        }
        diff::fill_derivatives(&layout, &mut reference).unwrap();
        for l in 0..16 {
            for j in 0..2 {
                let (q, v, a) = (
                    layout.index(l, Channel::Position, j),
                    layout.index(l, Channel::Velocity, j),
                    layout.index(l, Channel::Acceleration, j),
                );
                assert_eq!(delta[q], reference[q] / 0.5);
                assert_eq!(delta[v], reference[v] / 2.0);
                assert_eq!(delta[a], reference[a] / 4.0);
            }
        }
    }
}
