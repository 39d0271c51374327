//! The planner's cost guidance as a training guide ([`xflowmp_nets::DriftGuide`]): the drift
//! change guided sampling would make at a training row, so that training can pull the field
//! towards it and the field learns to keep clear by itself.
//!
//! At a row `(x_s, s, 𝒯)` with `s ≥ s₀` and the field's drift `v`, exactly as in sampling
//! ([`crate::Guidance`]): the end point `x̂1 = B(s)⁻¹ (v − A(s) x_s)` (with the task's ends),
//! the push `δ` that moves it clear (decoded to grid motions for a spline model, lifted back to
//! its states), and the change `Δv = λ B(s) δ`.

use xflowmp_bridge::{MeanPath, DATA_PARAM_GAP};
use xflowmp_motion::{ChannelScale, MotionLayout, MotionSpace, SplineCodec, Task};
use xflowmp_nets::{DriftGuide, Model, NetError};

use crate::guidance::{self, PushSpace, Smoother};
use crate::planner::{check_environment_dof, state_tracking};
use crate::{Environment, Guidance, PlanError, SamplerSettings};

/// A model's cost guidance over one environment, as a [`DriftGuide`] of its training.
pub struct GuidedDrift {
    environment: Box<dyn Environment>,
    guidance: Guidance,
    smoother: Smoother,
    path: MeanPath,
    layout: MotionLayout,
    state_layout: MotionLayout,
    codec: Option<SplineCodec>,
    channel_scale: ChannelScale,
}

impl GuidedDrift {
    /// The guidance of `settings` (which must have one) for `model`'s motions in
    /// `environment`, decoding a spline model's states as `settings`' sampler does (its
    /// derivative tracking).
    pub fn new(
        model: &Model,
        settings: &SamplerSettings,
        environment: Box<dyn Environment>,
    ) -> Result<Self, PlanError> {
        let guidance = settings.guidance.ok_or(PlanError::InvalidSetting {
            name: "guidance",
            value: f64::NAN,
            why: "a guided training needs the sampler's guidance settings",
        })?;
        guidance.validate()?;
        let layout = model.layout;
        check_environment_dof(environment.as_ref(), &layout)?;
        let codec = match model.space {
            MotionSpace::Grid => None,
            MotionSpace::Spline(space) => {
                let tracking = state_tracking(&model.channel_scale, settings);
                Some(
                    SplineCodec::new(space, layout)?
                        .with_tracking(tracking.velocity, tracking.acceleration)?,
                )
            }
        };
        Ok(Self {
            environment,
            smoother: Smoother::new(guidance.smoothing),
            guidance,
            path: model.bridge.path,
            layout,
            state_layout: model.state_layout()?,
            codec,
            channel_scale: model.channel_scale,
        })
    }
}

impl DriftGuide for GuidedDrift {
    fn active_at(&self, s: f64) -> bool {
        self.guidance.active_at(s)
    }

    fn drift_shift(
        &self,
        s: f64,
        x_s: &[f32],
        v: &[f32],
        task: &Task,
        shift: &mut [f32],
    ) -> Result<bool, NetError> {
        if v.len() != self.state_layout.width() || shift.len() != v.len() {
            return Err(NetError::Guide(format!(
                "a drift of {} values and a shift of {}, the model's states have {}",
                v.len(),
                shift.len(),
                self.state_layout.width()
            )));
        }
        let mut pushed = || -> Result<bool, PlanError> {
            let map = self.path.prediction_map(s, DATA_PARAM_GAP);
            let mut y = vec![0f32; v.len()];
            map.endpoint(&self.state_layout, x_s, v, &mut y)?;
            let space = PushSpace {
                layout: &self.layout,
                codec: self.codec.as_ref(),
                channel_scale: &self.channel_scale,
            };
            let env = self.environment.as_ref();
            if !guidance::push_endpoint(env, &space, task, &self.guidance, &self.smoother, &mut y)?
            {
                return Ok(false);
            }
            shift.fill(0.0);
            map.shift_endpoint(&self.state_layout, &y, self.guidance.strength, shift);
            Ok(true)
        };
        pushed().map_err(|e| NetError::Guide(e.to_string()))
    }
}
