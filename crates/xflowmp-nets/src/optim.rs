//! Adam with global-norm gradient clipping, and the EMA of the weights.
//!
//! Written here rather than taken from dfdx because dfdx 0.13's `Adam` keeps its moments and
//! step count private, so it cannot be checkpointed and resumed.

use serde::{Deserialize, Serialize};

/// Adam hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    /// Learning rate `η`.
    pub lr: f64,
    /// `β₁`.
    pub beta1: f64,
    /// `β₂`.
    pub beta2: f64,
    /// `ε` of the denominator.
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 2e-4,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

/// The learning rate over training, as a factor of Adam's `η`.
///
/// `Cooldown` is the warm-up–stable–decay form without the warm-up (Hägele et al. 2024, "Scaling
/// laws and compute-optimal training beyond fixed training durations"): constant until step
/// `from`, then linear to zero at step `to`. Because the constant phase does not depend on the
/// length of the run, a run can be trained at constant rate, checkpointed, and cooled down
/// later by resuming with a schedule.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum LrSchedule {
    /// `η` throughout.
    #[default]
    Constant,
    /// `η` for the steps before `from`; then the `t`-th step (0-based, `from ≤ t < to`) uses
    /// `η (to − t)/(to − from)`; after `to`, 0.
    Cooldown {
        /// First step of the decay (0-based count of the steps already taken).
        from: u64,
        /// Step count at which the rate reaches 0.
        to: u64,
    },
}

impl LrSchedule {
    /// The factor of `η` for the step taken after `t` steps.
    pub fn factor(self, t: u64) -> f64 {
        match self {
            LrSchedule::Constant => 1.0,
            LrSchedule::Cooldown { from, to } => {
                if t < from {
                    1.0
                } else if t >= to {
                    0.0
                } else {
                    (to - t) as f64 / (to - from) as f64
                }
            }
        }
    }

    /// Checks that a cooldown ends after it starts.
    pub fn validate(self) -> Result<(), String> {
        match self {
            LrSchedule::Cooldown { from, to } if to <= from => Err(format!(
                "a learning-rate cooldown must end after it starts (from {from}, to {to})"
            )),
            _ => Ok(()),
        }
    }
}

/// Adam state: step `t`, first and second moments `m`, `v` (one buffer per parameter tensor).
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    /// Hyper-parameters.
    pub cfg: AdamConfig,
    /// Steps taken.
    pub t: u64,
    /// First moments.
    pub m: Vec<Vec<f32>>,
    /// Second moments.
    pub v: Vec<Vec<f32>>,
}

impl Adam {
    /// Zero moments for parameters shaped like `params`.
    pub fn new(cfg: AdamConfig, params: &[Vec<f32>]) -> Self {
        let z: Vec<Vec<f32>> = params.iter().map(|p| vec![0.0; p.len()]).collect();
        Self {
            cfg,
            t: 0,
            m: z.clone(),
            v: z,
        }
    }

    /// One step: `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`,
    /// `θ ← θ − η m̂ / (√v̂ + ε)` with `m̂ = m/(1−β₁ᵗ)`, `v̂ = v/(1−β₂ᵗ)`.
    pub fn step(&mut self, params: &mut [Vec<f32>], grads: &[Vec<f32>]) {
        self.step_scaled(params, grads, 1.0);
    }

    /// [`Adam::step`] with the learning rate `η · factor` (a schedule's factor, see
    /// [`LrSchedule`]); the moments update as always.
    pub fn step_scaled(&mut self, params: &mut [Vec<f32>], grads: &[Vec<f32>], factor: f64) {
        self.t += 1;
        let c = self.cfg;
        let bc1 = 1.0 - c.beta1.powi(self.t as i32);
        let bc2 = 1.0 - c.beta2.powi(self.t as i32);
        let (b1, b2) = (c.beta1 as f32, c.beta2 as f32);
        let step = (c.lr * factor / bc1) as f32;
        let inv_bc2 = (1.0 / bc2) as f32;
        let eps = c.eps as f32;
        for (((p, g), m), v) in params
            .iter_mut()
            .zip(grads)
            .zip(&mut self.m)
            .zip(&mut self.v)
        {
            for k in 0..p.len() {
                m[k] = b1 * m[k] + (1.0 - b1) * g[k];
                v[k] = b2 * v[k] + (1.0 - b2) * g[k] * g[k];
                p[k] -= step * m[k] / ((v[k] * inv_bc2).sqrt() + eps);
            }
        }
    }
}

/// Global gradient norm `‖g‖₂` over all tensors.
pub fn global_norm(grads: &[&[Vec<f32>]]) -> f64 {
    grads
        .iter()
        .flat_map(|g| g.iter())
        .flat_map(|t| t.iter())
        .map(|&x| (x as f64) * (x as f64))
        .sum::<f64>()
        .sqrt()
}

/// Scales gradients by `min(1, c/‖g‖)` so their global norm is at most `c`; returns the factor.
pub fn clip(grads: &mut [&mut Vec<Vec<f32>>], max_norm: f64, norm: f64) -> f64 {
    if max_norm.is_nan() || max_norm <= 0.0 || norm <= max_norm || norm == 0.0 {
        return 1.0;
    }
    let f = max_norm / norm;
    for g in grads.iter_mut() {
        for t in g.iter_mut() {
            for x in t.iter_mut() {
                *x *= f as f32;
            }
        }
    }
    f
}

/// EMA update `θ̄ ← d θ̄ + (1 − d) θ` with warm-up `d = min(decay, (1 + t)/(10 + t))`, so early
/// averages are not dominated by the random initialisation.
pub fn ema_update(ema: &mut [Vec<f32>], params: &[Vec<f32>], decay: f64, t: u64) {
    let d = decay.min((1.0 + t as f64) / (10.0 + t as f64)) as f32;
    for (e, p) in ema.iter_mut().zip(params) {
        for (a, &b) in e.iter_mut().zip(p) {
            *a = d * *a + (1.0 - d) * b;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adam_first_step_moves_by_lr_times_sign() {
        // after one step m̂ = g, v̂ = g², so Δθ = −η g/(|g| + ε) ≈ −η sign(g)
        let cfg = AdamConfig {
            lr: 0.1,
            ..Default::default()
        };
        let mut p = vec![vec![1.0f32, -2.0, 0.5]];
        let g = vec![vec![3.0f32, -0.5, 1e-3]];
        let mut a = Adam::new(cfg, &p);
        a.step(&mut p, &g);
        assert!((p[0][0] - 0.9).abs() < 1e-6 && (p[0][1] + 1.9).abs() < 1e-6);
        assert!((p[0][2] - (0.5 - 0.1 * 1e-3 / (1e-3 + 1e-8))).abs() < 1e-6);
    }

    #[test]
    fn clipping_caps_the_global_norm() {
        let mut a = vec![vec![3.0f32], vec![0.0]];
        let mut b = vec![vec![4.0f32]];
        let n = global_norm(&[&a, &b]);
        assert!((n - 5.0).abs() < 1e-12);
        let f = clip(&mut [&mut a, &mut b], 1.0, n);
        assert!((f - 0.2).abs() < 1e-12);
        assert!((global_norm(&[&a, &b]) - 1.0).abs() < 1e-6);
        assert_eq!(clip(&mut [&mut a], 10.0, 0.6), 1.0);
    }

    #[test]
    fn cooldown_is_constant_then_linear_to_zero() {
        let c = LrSchedule::Cooldown { from: 10, to: 14 };
        let f: Vec<f64> = (8..16).map(|t| c.factor(t)).collect();
        assert_eq!(f, vec![1.0, 1.0, 1.0, 0.75, 0.5, 0.25, 0.0, 0.0]);
        assert_eq!(LrSchedule::Constant.factor(1_000_000), 1.0);
        assert!(LrSchedule::Cooldown { from: 5, to: 5 }.validate().is_err());
        assert!(c.validate().is_ok());
    }

    #[test]
    fn a_scaled_step_moves_by_the_scaled_rate_and_a_zero_factor_not_at_all() {
        let cfg = AdamConfig {
            lr: 0.1,
            ..AdamConfig::default()
        };
        let mut p = vec![vec![1.0f32]];
        let mut adam = Adam::new(cfg, &p);
        adam.step_scaled(&mut p, &[vec![2.0]], 0.5);
        assert!((p[0][0] - 0.95).abs() < 1e-6, "{}", p[0][0]);
        adam.step_scaled(&mut p, &[vec![2.0]], 0.0);
        assert!((p[0][0] - 0.95).abs() < 1e-6);
        assert_eq!(adam.t, 2, "the moments advance even at rate 0");
    }

    #[test]
    fn ema_warm_up_then_decay() {
        let mut e = vec![vec![0.0f32]];
        ema_update(&mut e, &[vec![1.0]], 0.999, 0); // d = 0.1
        assert!((e[0][0] - 0.9).abs() < 1e-6);
        let mut e = vec![vec![0.0f32]];
        ema_update(&mut e, &[vec![1.0]], 0.5, 1000); // d = 0.5
        assert!((e[0][0] - 0.5).abs() < 1e-6);
    }
}
