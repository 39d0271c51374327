//! What several commands share: the benchmark's value parser, the sampler options of `sample`
//! and `verify`, the parsers of guidance, time grids, projection spaces and points, and
//! printing a table that may also go to a file.

use std::path::Path;

use anyhow::{bail, Context};
use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use xflowmp_bench::{load_planner, write_atomic, Bench, SamplerOverrides};

/// The parser of a `--bench` value: one of [`Bench::ALL`]'s keys, each with its description.
pub fn bench_parser() -> impl TypedValueParser<Value = Bench> {
    PossibleValuesParser::new(Bench::ALL.map(|b| PossibleValue::new(b.key()).help(b.description())))
        .map(|key| key.parse::<Bench>().unwrap_or(Bench::Rpm))
}

/// Sampler options shared by `sample` and `verify`.
#[derive(Debug, Clone, clap::Args)]
pub struct SamplerArgs {
    /// Solver as JSON, e.g. '{"solver":"rk4","steps":50}' or '{"solver":"euler_maruyama","steps":100}'
    /// (default: the one recorded in the weights file, else the planner's RK4 × 10). Replaces
    /// the solver only: β, the repair weight, the time grid and inpainting stay as recorded.
    #[arg(long)]
    pub solver: Option<String>,
    /// Drift form: probability_flow, sde or paper_algorithm1 (default: the recorded one; with
    /// `--solver`, sde for a stochastic solver, else probability_flow).
    #[arg(long)]
    pub form: Option<String>,
    /// β of the state-tracking projection (`SamplerSettings::derivative_tracking`; 0 projects
    /// the positions alone). Overrides the recorded or chosen settings' value.
    #[arg(long)]
    pub tracking: Option<f64>,
    /// Weight `w` of `‖q − q̂‖²` against the smoothness term in the repair QP
    /// (`SamplerSettings::repair_weight`). Overrides the recorded or chosen settings' value.
    #[arg(long)]
    pub repair_weight: Option<f64>,
    /// Where the fixed-step solvers put their steps, as JSON: '{"kind":"uniform"}' or
    /// '{"kind":"power","rho":3}' (steps shrinking towards the data end;
    /// `SamplerSettings::time_grid`). Overrides the recorded or chosen settings' value.
    #[arg(long, value_parser = parse_time_grid)]
    pub time_grid: Option<xflowmp_integrate::TimeGrid>,
    /// τ of the prior `N(0, τ² I)` the sampler starts from (`SamplerSettings::prior_scale`; 1 is
    /// the trained prior). Overrides the recorded or chosen settings' value.
    #[arg(long)]
    pub prior_scale: Option<f64>,
    /// Cost-guided sampling (`SamplerSettings::guidance`): `off` (the paper's unguided sampler)
    /// or its settings as JSON, e.g.
    /// '{"start":0.5,"strength":1,"clearance":0.03,"smoothing":12,"iterations":6}' (optional
    /// "stride": ask the world at every k-th waypoint, default 1).
    /// Overrides the recorded or chosen settings' value; checked before anything runs.
    #[arg(long, value_parser = parse_guidance)]
    pub guidance: Option<GuidanceArg>,
    /// The projection's variables (`SamplerSettings::projection_space`): `grid` samples, or
    /// `spline` coefficients (spline models only).
    #[arg(long, value_parser = parse_projection_space)]
    pub projection_space: Option<xflowmp::ProjectionSpace>,
}

/// Parses `grid` or `spline`.
pub fn parse_projection_space(s: &str) -> anyhow::Result<xflowmp::ProjectionSpace> {
    serde_json::from_value(serde_json::Value::String(s.into()))
        .with_context(|| format!("projection space '{s}' (grid or spline)"))
}

/// A `--guidance` value: off, or guidance settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuidanceArg(pub Option<xflowmp::Guidance>);

/// Parses and checks a `--guidance` value (`off` or JSON of [`xflowmp::Guidance`]).
pub fn parse_guidance(s: &str) -> anyhow::Result<GuidanceArg> {
    if s.trim() == "off" {
        return Ok(GuidanceArg(None));
    }
    let g: xflowmp::Guidance = serde_json::from_str(s).with_context(|| {
        format!(
            "--guidance '{s}': expected off or JSON with start, strength, clearance, \
             smoothing, iterations (and optionally stride)"
        )
    })?;
    g.validate().with_context(|| format!("--guidance '{s}'"))?;
    Ok(GuidanceArg(Some(g)))
}

/// Parses a `--solver` JSON value.
pub fn parse_solver(j: &str) -> anyhow::Result<xflowmp_integrate::SolverConfig> {
    serde_json::from_str(j).with_context(|| format!("--solver '{j}'"))
}

/// Parses and checks a `--time-grid` JSON value.
pub fn parse_time_grid(s: &str) -> anyhow::Result<xflowmp_integrate::TimeGrid> {
    let g: xflowmp_integrate::TimeGrid =
        serde_json::from_str(s).with_context(|| format!("--time-grid '{s}'"))?;
    g.validate()?;
    Ok(g)
}

impl SamplerArgs {
    /// Loads `weights` for `bench` ([`load_planner`]) with the settings recorded in the file
    /// (else the planner's defaults), then this command line's options on top
    /// ([`SamplerArgs::apply_to_settings`]).
    pub fn planner(&self, bench: Bench, weights: &Path) -> anyhow::Result<xflowmp::Planner> {
        let mut planner = load_planner(bench, weights, None)?;
        self.apply_to_settings(&mut planner.settings)?;
        Ok(planner)
    }

    /// The options given, parsed: `--solver` sets the solver and, unless `--form` is given,
    /// the form `default_form` pairs with it; the others set their own field.
    pub fn overrides(&self) -> anyhow::Result<SamplerOverrides> {
        Ok(SamplerOverrides {
            solver: self.solver.as_deref().map(parse_solver).transpose()?,
            form: match &self.form {
                Some(f) => Some(
                    serde_json::from_value(serde_json::Value::String(f.clone()))
                        .with_context(|| format!("--form '{f}'"))?,
                ),
                None => None,
            },
            derivative_tracking: self.tracking,
            repair_weight: self.repair_weight,
            time_grid: self.time_grid,
            prior_scale: self.prior_scale,
            guidance: self.guidance.map(|GuidanceArg(g)| g),
            projection_space: self.projection_space,
        })
    }

    /// Applies the options given to `settings` ([`SamplerOverrides::apply`]); `true` when any
    /// was given.
    pub fn apply_to_settings(
        &self,
        settings: &mut xflowmp::SamplerSettings,
    ) -> anyhow::Result<bool> {
        Ok(self.overrides()?.apply(settings)?)
    }
}

/// Parses `"x,y,…"` into numbers.
pub fn parse_point(s: &str) -> anyhow::Result<Vec<f64>> {
    let v: Result<Vec<f64>, _> = s.split(',').map(|p| p.trim().parse::<f64>()).collect();
    let v = v.with_context(|| format!("'{s}' is not a comma-separated list of numbers"))?;
    if v.is_empty() {
        bail!("empty point");
    }
    Ok(v)
}

/// Prints `table` and, with `out`, also writes it there (atomically).
pub fn print_and_write(table: &str, out: Option<&Path>) -> anyhow::Result<()> {
    print!("{table}");
    if let Some(out) = out {
        write_atomic(out, table.as_bytes())?;
        eprintln!("table → {}", out.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guidance_values_are_checked_when_parsed() {
        assert_eq!(parse_guidance("off").unwrap(), GuidanceArg(None));
        let g = parse_guidance(
            r#"{"start":0.5,"strength":1,"clearance":0.03,"smoothing":24,"iterations":6}"#,
        )
        .unwrap()
        .0
        .unwrap();
        assert_eq!((g.smoothing, g.stride), (24.0, 1));
        let err = parse_guidance(
            r#"{"start":0.5,"strength":-1,"clearance":0.03,"smoothing":24,"iterations":6}"#,
        )
        .unwrap_err();
        assert!(format!("{err:#}").contains("guidance.strength"), "{err:#}");
        assert!(parse_guidance("{}").is_err());
        let mut settings = xflowmp::SamplerSettings::default();
        let args = SamplerArgs {
            solver: None,
            form: None,
            tracking: Some(-1.0),
            repair_weight: None,
            time_grid: None,
            prior_scale: None,
            guidance: None,
            projection_space: None,
        };
        let err = args.apply_to_settings(&mut settings).unwrap_err();
        assert!(
            format!("{err:#}").contains("derivative_tracking = -1"),
            "{err:#}"
        );
        let args = SamplerArgs {
            tracking: None,
            repair_weight: Some(f64::NAN),
            ..args
        };
        let err = args.apply_to_settings(&mut settings).unwrap_err();
        assert!(format!("{err:#}").contains("repair_weight"), "{err:#}");
        assert_eq!(
            parse_projection_space("spline").unwrap(),
            xflowmp::ProjectionSpace::Spline
        );
        assert!(parse_projection_space("coefficients").is_err());
    }
}
