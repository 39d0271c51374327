//! The settings of the SQP smoother and of the repair of colliding motions.

use serde::{Deserialize, Serialize};

use crate::rrt::RrtConfig;
use crate::WorldError;

/// Settings of the SQP smoothing and repair ([`crate::sqp`]) and of the RRT detours
/// ([`crate::repair`]). The defaults are the RobotPointMass expert planner's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RepairConfig {
    /// RRT-Connect settings of the detours (the resolution also spaces the detours' checks).
    pub rrt: RrtConfig,
    /// Tracking weight `w` of the smoothing objective.
    pub smoothing_weight: f64,
    /// Extra clearance `b` the smoother asks for beyond the margin `δ`.
    pub clearance_buffer: f64,
    /// Samples with clearance below `δ + b + influence` get a half-space.
    pub influence: f64,
    /// SQP rounds before a motion is given up.
    pub sqp_rounds: usize,
}

impl Default for RepairConfig {
    fn default() -> Self {
        Self {
            rrt: RrtConfig::default(),
            smoothing_weight: 1e-4,
            clearance_buffer: 0.015,
            influence: 0.05,
            sqp_rounds: 8,
        }
    }
}

impl RepairConfig {
    /// Checks every setting: a valid [`RrtConfig`], non-negative finite weight, buffer and
    /// influence, and at least one SQP round.
    pub fn validate(&self) -> Result<(), WorldError> {
        self.rrt.validate()?;
        let pos = |v: f64| v.is_finite() && v >= 0.0;
        if !pos(self.smoothing_weight)
            || !pos(self.clearance_buffer)
            || !pos(self.influence)
            || self.sqp_rounds == 0
        {
            return Err(WorldError::InvalidConfig(format!(
                "repair: need non-negative finite weight {}, buffer {} and influence {}, and at \
                 least one SQP round (got {})",
                self.smoothing_weight, self.clearance_buffer, self.influence, self.sqp_rounds
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_valid_and_bad_settings_are_typed_errors() {
        assert!(RepairConfig::default().validate().is_ok());
        let bad = [
            RepairConfig {
                sqp_rounds: 0,
                ..RepairConfig::default()
            },
            RepairConfig {
                influence: f64::NAN,
                ..RepairConfig::default()
            },
            RepairConfig {
                smoothing_weight: -1.0,
                ..RepairConfig::default()
            },
        ];
        for cfg in bad {
            assert!(matches!(cfg.validate(), Err(WorldError::InvalidConfig(_))));
        }
    }
}
