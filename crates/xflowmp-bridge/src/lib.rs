//! # xflowmp-bridge
//!
//! The bridge mathematics of XFlowMP and of the three flow-matching baselines it is compared
//! with (design §3). A bridge is
//!
//! * a [`Coupling`] of noise and data minibatches `(x0, x1)`, over the whole batch or only
//!   within each task ([`CouplingScope`]),
//! * a [`MeanPath`] `μ_s(x0, x1)` with `μ_0 = x0`, `μ_1 = x1`,
//! * a [`NoiseSchedule`] `σ_s ≥ 0`,
//! * and optionally a score head.
//!
//! With `ε ~ N(0, I)`, [`Bridge::sample_at`] returns
//!
//! ```text
//! x_s = μ_s + σ_s ε
//! u   = μ̇_s + (σ̇_s/σ_s)(x_s − μ_s) = μ̇_s + σ̇_s ε          (drift target)
//! ∇log p_s(x_s | x0, x1) = −(x_s − μ_s)/σ_s² = −ε/σ_s     (score target, where σ_s > 0)
//! λ(s) = σ_s²                                              (score-loss weight)
//! ```
//!
//! | [`Method`] | coupling | μ_s | σ_s | score |
//! |---|---|---|---|---|
//! | `Fm` | independent | `(1 − (1 − σ_min)s) x0 + s x1` | 0 | no |
//! | `OtCfm` | exact minibatch OT, batch-wide | linear | 0 | no |
//! | `Si` | independent | `cos(πs/2) x0 + sin(πs/2) x1` | 0 | no |
//! | `XFlowMp` | Sinkhorn, reg `2σ²`, within each task | order-k motion interpolant | `σ √(s(1−s))` | yes |
//!
//! Sampling uses the probability-flow ODE `dx/ds = v_θ` or the SDE
//! `dx = [v_θ + ½ g² s_θ] ds + g dW` with `g` = [`Bridge::diffusion`]; the test
//! `tests/marginals.rs` shows that this SDE keeps the bridge's marginals and the paper's
//! Algorithm-1 form `v_θ − ½σ² s_θ` (no noise) does not.
//!
//! No neural code lives here: plain f32/f64 arithmetic over `faer` matrices.
//!
//! ```
//! use xflowmp_bridge::prelude::*;
//! use xflowmp_motion::MotionLayout;
//!
//! let bridge = Bridge::preset(Method::XFlowMp);
//! let layout = MotionLayout::new(4, 2).unwrap();
//! let x0 = vec![0.5f32; layout.width()];
//! let x1 = vec![1.0f32; layout.width()];
//! let eps = vec![0.1f32; layout.width()];
//! let t = bridge.sample_at(&layout, 0.5, &x0, &x1, &eps).unwrap();
//! assert_eq!(t.x_s.len(), layout.width());
//! assert!(t.score.is_some());
//! ```

#![warn(missing_docs)]
mod bridge;
pub mod coupling;
mod error;
mod method;
pub mod noise;
pub mod path;
pub mod prediction;

pub use bridge::{Bridge, BridgeSample, TrainingBatch, S_CLAMP};
pub use coupling::{Coupling, CouplingScope};
pub use error::BridgeError;
pub use method::{Method, XFLOWMP_DEFAULT_ORDER, XFLOWMP_DEFAULT_SIGMA};
pub use noise::NoiseSchedule;
pub use path::{MeanPath, PathCoefficients, FM_SIGMA_MIN};
pub use prediction::{FieldParam, PredictionMap, DATA_PARAM_GAP};

/// The scalar types the bridge computes with: arithmetic is always done in f64.
pub trait Real: Copy + Send + Sync + 'static {
    /// Widen to f64.
    fn to_f64(self) -> f64;
    /// Narrow from f64.
    fn from_f64(v: f64) -> Self;
}

impl Real for f32 {
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
    #[inline]
    fn from_f64(v: f64) -> Self {
        v as f32
    }
}

impl Real for f64 {
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline]
    fn from_f64(v: f64) -> Self {
        v
    }
}

/// The types most users need.
pub mod prelude {
    pub use crate::{
        Bridge, BridgeError, BridgeSample, Coupling, CouplingScope, MeanPath, Method,
        NoiseSchedule, TrainingBatch,
    };
}
