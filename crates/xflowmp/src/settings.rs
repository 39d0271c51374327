use xflowmp_integrate::{SolverConfig, TimeGrid};

pub use crate::guidance::Guidance;
use crate::PlanError;

/// Which drift the sampler integrates (design §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DriftForm {
    /// Probability-flow ODE `dx/ds = v_θ`.
    ProbabilityFlow,
    /// The bridge SDE `dx = [v_θ + ½g² s_θ] ds + g dW` (needs a stochastic solver, and a score
    /// net unless the bridge's diffusion `g` is 0, where the SDE is the probability-flow ODE
    /// integrated by the stochastic scheme); it keeps the bridge's marginals.
    Sde,
    /// The paper's Algorithm 1, `dx/ds = v_θ − ½σ² s_θ` without noise: kept only as an
    /// ablation; `crates/xflowmp-bridge/tests/marginals.rs` shows it does not keep the marginals.
    PaperAlgorithm1,
}

/// The variables of the dynamic-limit projection of the integrated samples.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProjectionSpace {
    /// The `L − 2` free grid samples of each coordinate (design §7).
    #[default]
    Grid,
    /// A spline model's `K − 2` free coefficients of each coordinate: the same objective and
    /// grid limits with `q = B0 c` ([`xflowmp_limits::Projector::in_spline_space`]), so the
    /// projected motion stays a spline. Repaired motions are still projected on the grid.
    Spline,
}

impl ProjectionSpace {
    /// `true` for [`ProjectionSpace::Grid`].
    pub fn is_grid(&self) -> bool {
        *self == Self::Grid
    }
}

/// How the planner samples and post-processes.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SamplerSettings {
    /// The integrator and its settings.
    pub solver: SolverConfig,
    /// Which drift to integrate.
    pub form: DriftForm,
    /// Flow-time range; XFlowMP's drift is singular at 0 and 1, so the default keeps `1e-5` away.
    pub s_range: (f64, f64),
    /// Reset the start and goal samples after every solver step (MPD's inpainting).
    pub inpaint: bool,
    /// Run the dynamic-limit projection after integration.
    pub project: bool,
    /// Repair samples still in collision by SQP with linearised obstacles.
    pub repair: bool,
    /// Weight `w` of `‖q − q̂‖²` against the smoothness term `Σ‖Δ²(q − q̂)‖²` of the repair QP
    /// (`Σ‖Δ²q‖²` when smoothing a detour): a forced change spreads over `≈ (16/w)^¼`
    /// samples. Default 1e-3: on the validation split it matched 1e-2's MMD (1.384 against
    /// 1.385) at less than half the TJ; 1e-4 gave TJ 758 and EC 4.45 at MMD 1.439.
    pub repair_weight: f64,
    /// `β` of the state-tracking projection: the projection minimises
    /// `‖q − q̂‖² + β‖D₁q − q̂'‖²/s_v² + β‖D₂q − q̂''‖²/s_a²` with the generated velocity and
    /// acceleration channels as targets and the model's channel scales `s_v, s_a`
    /// ([`xflowmp_limits::StateTracking::from_channel_scales`]). `0` projects the positions
    /// alone (design §7). The default is 1: on the RobotPointMass validation split (Tsit45) it
    /// gave MMD 1.447, TJ 7.6e3 against 1.590, 2.3e4 for β = 0 (`docs/ablation-rpm-xflowmp.md`;
    /// β = 0.1 and 10 were worse on MMD). Files recorded before this field existed read it as `0`.
    #[serde(default)]
    pub derivative_tracking: f64,
    /// Where a fixed-step solver puts its steps ([`TimeGrid`]). An order-k interpolant's noise
    /// weight `1 − s^k` falls fastest near `s = 1`: there one Euler step from `s` leaves
    /// `(1 − s)²(1 + 2s)` of the noise (k = 3) even with the exact conditional field, where the
    /// linear path leaves none, and a grid with `ρ > 1` shrinks those last steps. Files
    /// recorded before this field existed read it as uniform.
    #[serde(default)]
    pub time_grid: TimeGrid,
    /// `τ`, the prior's scale: the sampler starts from `x0 ~ N(0, τ² I)` in model space
    /// where training drew `N(0, I)` (the temperature of Kingma & Dhariwal's Glow); `1` is the
    /// trained prior and the default. `τ < 1` makes the samples more alike, but in a state of
    /// `D` numbers it also starts them off the shell of radius `√D` where the field was trained:
    /// on LASA's validation split (`D` = 6000) τ = 0.9 raised the MMD from 0.932 to 0.974 and
    /// the EC from 4.51 to 4.67 (`docs/runs/lasa-prior-scale/`). Files recorded before this
    /// field existed read it as `1`.
    #[serde(default = "unit_prior_scale")]
    pub prior_scale: f64,
    /// Cost-guided sampling ([`Guidance`], `crate::guidance`): from flow time `s₀` on, the
    /// drift is bent towards motions whose predicted end point keeps clear of the obstacles.
    /// `None` (the default, and what files recorded before this field existed read) is the
    /// paper's unguided sampler.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub guidance: Option<Guidance>,
    /// The projection's variables ([`ProjectionSpace`]): the grid samples (the default, and
    /// what files recorded before this field existed read) or a spline model's coefficients.
    #[serde(default, skip_serializing_if = "ProjectionSpace::is_grid")]
    pub projection_space: ProjectionSpace,
}

fn unit_prior_scale() -> f64 {
    1.0
}

impl Default for SamplerSettings {
    fn default() -> Self {
        Self {
            solver: SolverConfig::Rk4 { steps: 10 },
            form: DriftForm::ProbabilityFlow,
            s_range: (xflowmp_bridge::S_CLAMP, 1.0 - xflowmp_bridge::S_CLAMP),
            inpaint: false,
            project: true,
            repair: true,
            repair_weight: 1e-3,
            derivative_tracking: 1.0,
            time_grid: TimeGrid::Uniform,
            prior_scale: 1.0,
            guidance: None,
            projection_space: ProjectionSpace::Grid,
        }
    }
}

impl SamplerSettings {
    /// Checks every numeric setting before anything is integrated, naming the one out of
    /// range: the flow-time range `0 ≤ s_a < s_b ≤ 1`, the repair weight `w > 0`, the tracking
    /// `β ≥ 0`, the prior scale `τ > 0` (all finite) and the guidance
    /// ([`Guidance::validate`]). Called when settings are loaded from a weights file and by
    /// every plan; the solver checks its own settings when it starts.
    pub fn validate(&self) -> Result<(), PlanError> {
        let bad = |name: &'static str, value: f64, why: &'static str| {
            Err(PlanError::InvalidSetting { name, value, why })
        };
        let (a, b) = self.s_range;
        if !(a.is_finite() && b.is_finite() && 0.0 <= a && a < b && b <= 1.0) {
            return bad(
                "s_range",
                if (0.0..=1.0).contains(&a) { b } else { a },
                "the flow-time range must satisfy 0 ≤ start < end ≤ 1",
            );
        }
        if !(self.repair_weight.is_finite() && self.repair_weight > 0.0) {
            return bad(
                "repair_weight",
                self.repair_weight,
                "the repair's tracking weight must be finite and > 0",
            );
        }
        if !(self.derivative_tracking.is_finite() && self.derivative_tracking >= 0.0) {
            return bad(
                "derivative_tracking",
                self.derivative_tracking,
                "the projection's tracking β must be finite and ≥ 0",
            );
        }
        if !(self.prior_scale.is_finite() && self.prior_scale > 0.0) {
            return bad(
                "prior_scale",
                self.prior_scale,
                "the prior N(0, τ² I) needs a finite τ > 0",
            );
        }
        if let Some(g) = &self.guidance {
            g.validate()?;
        }
        Ok(())
    }
}
