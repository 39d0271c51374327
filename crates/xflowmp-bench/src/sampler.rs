//! Sampler settings as the experiments give them: overrides of recorded settings, the
//! settings every method of a benchmark is evaluated with, and their one-line description.

use std::path::PathBuf;

use xflowmp::{DriftForm, Guidance, ProjectionSpace, SamplerSettings};
use xflowmp_integrate::{SolverConfig, TimeGrid};

use crate::benchmark::file_label;
use crate::error::{Result, ResultExt};

/// Fields to replace in a planner's sampler settings, each left as it is when `None`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SamplerOverrides {
    /// The solver; unless [`SamplerOverrides::form`] is given it also sets the drift form
    /// [`default_form`] pairs with it.
    pub solver: Option<SolverConfig>,
    /// The drift form.
    pub form: Option<DriftForm>,
    /// β of the state-tracking projection (`SamplerSettings::derivative_tracking`).
    pub derivative_tracking: Option<f64>,
    /// The repair weight `w` (`SamplerSettings::repair_weight`).
    pub repair_weight: Option<f64>,
    /// The fixed-step solvers' time grid.
    pub time_grid: Option<TimeGrid>,
    /// τ of the prior `N(0, τ² I)`.
    pub prior_scale: Option<f64>,
    /// Guidance: `Some(None)` turns it off, `Some(Some(g))` sets it.
    pub guidance: Option<Option<Guidance>>,
    /// The projection's variables.
    pub projection_space: Option<ProjectionSpace>,
}

impl SamplerOverrides {
    /// Whether any field is given.
    pub fn any(&self) -> bool {
        *self != Self::default()
    }

    /// Applies the given fields to `settings`, each replacing one field and leaving the rest
    /// (β, repair weight, time grid, inpainting) as recorded, then checks the result
    /// (`SamplerSettings::validate`). `true` when any field was given.
    ///
    /// Why not start a named solver from the planner's defaults: a recorded β (LASA's 0.001)
    /// would then silently revert to 1 and change the result far more than the solver does
    /// (LASA's validation split measured MMD 1.881 against 0.942 that way).
    pub fn apply(&self, settings: &mut SamplerSettings) -> Result<bool> {
        if let Some(solver) = &self.solver {
            settings.solver = *solver;
            settings.form = default_form(&settings.solver);
        }
        if let Some(form) = self.form {
            settings.form = form;
        }
        if let Some(beta) = self.derivative_tracking {
            settings.derivative_tracking = beta;
        }
        if let Some(w) = self.repair_weight {
            settings.repair_weight = w;
        }
        if let Some(g) = self.time_grid {
            settings.time_grid = g;
        }
        if let Some(tau) = self.prior_scale {
            settings.prior_scale = tau;
        }
        if let Some(g) = self.guidance {
            settings.guidance = g;
        }
        if let Some(space) = self.projection_space {
            settings.projection_space = space;
        }
        settings
            .validate()
            .context("the sampler settings with the command line's options")?;
        Ok(self.any())
    }
}

/// The drift a solver gets when no form is given: the SDE for a stochastic solver, else the
/// probability flow.
pub fn default_form(solver: &SolverConfig) -> DriftForm {
    if solver.is_stochastic() {
        DriftForm::Sde
    } else {
        DriftForm::ProbabilityFlow
    }
}

/// The sampler every method of a benchmark gets: the settings recorded in the first of
/// `xflowmp_weights` (the benchmark's XFlowMP weights, say those of a weights folder, then the
/// shipped ones) that records any (the ones `cargo xtask ablate --adopt` chose for it); else
/// the planner's defaults. Then `overrides`, each replacing one field
/// ([`SamplerOverrides::apply`]). Returns the settings and where they came from.
pub fn protocol_settings(
    xflowmp_weights: &[PathBuf],
    overrides: &SamplerOverrides,
) -> Result<(SamplerSettings, String)> {
    let (mut settings, source) = match first_recorded_settings(xflowmp_weights)? {
        Some((s, name)) => (
            s,
            format!("XFlowMP's, recorded in `{name}` by `cargo xtask ablate --adopt`"),
        ),
        None => (
            SamplerSettings::default(),
            "the planner's defaults (no XFlowMP weights record a sampler)".to_string(),
        ),
    };
    let source = if overrides.apply(&mut settings)? {
        format!("{source}, with the command line's overrides")
    } else {
        source
    };
    Ok((settings, source))
}

/// The sampler settings recorded in the first of `paths` that exists and records some, with
/// that file's name.
pub fn first_recorded_settings(paths: &[PathBuf]) -> Result<Option<(SamplerSettings, String)>> {
    for path in paths.iter().filter(|p| p.exists()) {
        let model = xflowmp_nets::Model::load(path)
            .with_context(|| format!("loading {}", path.display()))?;
        if let Some(s) = xflowmp::recorded_settings(&model)? {
            return Ok(Some((s, file_label(path))));
        }
    }
    Ok(None)
}

/// One line naming a sampler's settings and their source, for the results table.
pub fn describe_settings(s: &SamplerSettings, source: &str) -> Result<String> {
    let mut text = format!(
        "`{}` ({:?} form, projection β {}, repair weight {:e}",
        serde_json::to_string(&s.solver)?,
        s.form,
        s.derivative_tracking,
        s.repair_weight
    );
    if s.time_grid != TimeGrid::Uniform {
        text += &format!(", time grid `{}`", serde_json::to_string(&s.time_grid)?);
    }
    if s.inpaint {
        text += ", endpoints inpainted after every step";
    }
    if s.prior_scale != 1.0 {
        text += &format!(", prior N(0, τ² I) with τ = {}", s.prior_scale);
    }
    if let Some(g) = &s.guidance {
        text += &format!(
            ", guided from s = {} (strength {}, clearance {}, smoothing σ {} samples, {} rounds",
            g.start, g.strength, g.clearance, g.smoothing, g.iterations
        );
        if g.stride != 1 {
            text += &format!(", the world asked at every {}th waypoint", g.stride);
        }
        text += ")";
    }
    Ok(format!("{text}): {source}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_are_checked_after_they_are_applied() {
        let mut settings = SamplerSettings::default();
        let err = SamplerOverrides {
            derivative_tracking: Some(-1.0),
            ..SamplerOverrides::default()
        }
        .apply(&mut settings)
        .unwrap_err();
        assert!(
            crate::error::chain(&err).contains("derivative_tracking = -1"),
            "{err}"
        );
        assert!(!SamplerOverrides::default()
            .apply(&mut SamplerSettings::default())
            .unwrap());
    }
}
