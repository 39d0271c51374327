//! The benchmarks as the xtask sees them: where their data and weights live, and how to build
//! their environments.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::ValueEnum;
use xflowmp::{CheckerEnvironment, Environment};
use xflowmp_bridge::Method;
use xflowmp_data::kinova_shelf::{shelf_expert_config, KinovaShelfConfig};
use xflowmp_data::lasa::{load_lasa, LasaConfig};
use xflowmp_data::{Dataset, PointMassConfig};
use xflowmp_limits::Limits;
use xflowmp_motion::Normaliser;
use xflowmp_nets::ArchPreset;
use xflowmp_world::{CollisionChecker, Env2D, ShelfChecker};

/// A benchmark of SPEC §8.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Bench {
    /// RobotPointMass, EnvDense2D, L = 256.
    Rpm,
    /// LASA Handwriting, L = 1000 (real data, fetched into the cache on first use).
    Lasa,
    /// Kinova Gen3 7-DoF reaching a block on a shelf, L = 256, joint and velocity limits.
    Kinova,
}

impl Bench {
    /// Every benchmark, in the order of the results.
    pub const ALL: [Bench; 3] = [Bench::Rpm, Bench::Lasa, Bench::Kinova];

    /// The key used in file names and results.
    pub fn key(self) -> &'static str {
        match self {
            Bench::Rpm => "rpm",
            Bench::Lasa => "lasa",
            Bench::Kinova => "kinova",
        }
    }

    /// Loads the benchmark's dataset from the cache, generating or fetching it on first use.
    /// `quick` selects a small RobotPointMass set for smoke runs.
    pub fn dataset(self, quick: bool) -> anyhow::Result<Dataset> {
        match self {
            Bench::Rpm => {
                let cfg = rpm_config(quick);
                cfg.load_or_generate().with_context(|| {
                    format!("RobotPointMass dataset {}", cfg.cache_path().display())
                })
            }
            Bench::Lasa => load_lasa(&LasaConfig::default()).context("LASA dataset"),
            Bench::Kinova => {
                let cfg = KinovaShelfConfig::default();
                cfg.load_or_generate()
                    .with_context(|| format!("Kinova shelf dataset {}", cfg.cache_path().display()))
            }
        }
    }

    /// LASA's validation split ([`LasaConfig::validation`]): demos 0–4 of each shape train,
    /// demo 5 is held out, the test demo is in neither.
    pub fn lasa_validation_dataset() -> anyhow::Result<Dataset> {
        load_lasa(&LasaConfig::validation()).context("LASA validation split")
    }

    /// The U-Net preset `train` uses unless told otherwise: `deep` on every benchmark. Its
    /// receptive field (819 samples) covers L = 256 and most of LASA's L = 1000; with the default
    /// preset's 91 samples the samples of every method cut through obstacles, at 2000 steps FM's
    /// RobotPointMass validation MMD fell from 1.513 to 1.126 with `deep`, and FM's LASA test
    /// MMD from 2.474 to 1.554 (`docs/results-history.md`). `deep` fits L = 1000 because odd level
    /// lengths are allowed (see `UNetConfig::check_len`).
    pub fn default_preset(self) -> ArchPreset {
        ArchPreset::Deep
    }

    /// The 2-D canvas a plan or the data is drawn over: EnvDense2D for RobotPointMass, for LASA
    /// (no obstacles) an empty box over the data's bounds `[c − r, c + r]`; `None` for the arm.
    pub fn canvas(self, normaliser: &Normaliser) -> Option<Env2D> {
        match self {
            Bench::Rpm => Some(Env2D::default()),
            Bench::Lasa if normaliser.dof() == 2 => Some(Env2D {
                obstacles: Vec::new(),
                lower: [
                    normaliser.center[0] - normaliser.radius[0],
                    normaliser.center[1] - normaliser.radius[1],
                ],
                upper: [
                    normaliser.center[0] + normaliser.radius[0],
                    normaliser.center[1] + normaliser.radius[1],
                ],
                ..Env2D::default()
            }),
            Bench::Lasa | Bench::Kinova => None,
        }
    }

    /// Number of task classes the networks condition on (LASA: 30 shapes).
    pub fn num_classes(self) -> usize {
        match self {
            Bench::Rpm | Bench::Kinova => 0,
            Bench::Lasa => 30,
        }
    }

    /// The environment a plan of this benchmark is judged in.
    pub fn environment(self, normaliser: &Normaliser) -> anyhow::Result<Box<dyn Environment>> {
        Ok(match self {
            Bench::Rpm => Box::new(CheckerEnvironment::new(
                Env2D::default(),
                normaliser.clone(),
                "EnvDense2D",
            )),
            // LASA has no obstacles: only the position bounds and the goal are judged.
            Bench::Lasa => Box::new(CheckerEnvironment::new(
                BoundsOnly::of(normaliser),
                normaliser.clone(),
                "LASA (bounds only)",
            )),
            // The arm: link spheres against the shelf, joint limits, and the Gen3's velocity
            // limits; repair with the experts' SQP settings (linearised sphere distances).
            Bench::Kinova => {
                let checker = gen3_checker()?.clone();
                let v_max = checker.velocity_limits()?;
                Box::new(
                    CheckerEnvironment::new(checker, normaliser.clone(), "Kinova Gen3 shelf")
                        .with_repair_config(shelf_expert_config().repair_config())
                        .with_velocity_limits(v_max)?,
                )
            }
        })
    }

    /// The robot's own dynamic limits in normalised units (`None`: the benchmark has none, use
    /// the demonstration limits recorded with the weights). The arm: the URDF's joint and
    /// velocity limits, with the acceleration limit the demonstrations respect (`demo`; the
    /// URDF gives none) when recorded.
    pub fn limits(
        self,
        normaliser: &Normaliser,
        demo: Option<&Limits>,
    ) -> anyhow::Result<Option<Limits>> {
        match self {
            Bench::Rpm | Bench::Lasa => Ok(None),
            Bench::Kinova => {
                let checker = gen3_checker()?;
                let (lower, upper) = (checker.lower().to_vec(), checker.upper().to_vec());
                let v_max = checker.velocity_limits()?;
                let d = v_max.len();
                let physical = Limits::new(lower, upper, v_max, vec![f64::INFINITY; d])?;
                let mut limits = physical.normalised(normaliser)?;
                if let Some(demo) = demo {
                    limits.a_max.clone_from(&demo.a_max);
                }
                Ok(Some(limits))
            }
        }
    }
}

/// The Gen3 shelf scene, built once per process (the environment and the limits both need it).
pub fn gen3_checker() -> anyhow::Result<&'static ShelfChecker> {
    static CHECKER: std::sync::OnceLock<ShelfChecker> = std::sync::OnceLock::new();
    if let Some(c) = CHECKER.get() {
        return Ok(c);
    }
    let built = ShelfChecker::gen3().context("Kinova Gen3 scene")?;
    Ok(CHECKER.get_or_init(|| built))
}

/// A planner over a weights file with the benchmark's environment.
/// `settings: None` uses the settings recorded in the weights file (or the planner's defaults).
/// The projection's limits: the robot's own where the benchmark has them (merged with the
/// recorded demonstration limits, see [`Bench::limits`]), else the recorded ones.
pub fn load_planner(
    bench: Bench,
    weights: &std::path::Path,
    settings: Option<&xflowmp::SamplerSettings>,
) -> anyhow::Result<xflowmp::Planner> {
    let model = xflowmp_nets::Model::load(weights)
        .with_context(|| format!("loading {}", weights.display()))?;
    check_recorded_bench(&model, bench)
        .with_context(|| format!("loading {}", weights.display()))?;
    let recorded = xflowmp::recorded_limits(&model)?;
    let mut planner = xflowmp::Planner::from_model_recorded(model)?;
    if let Some(s) = settings {
        planner.settings = s.clone();
    }
    let normaliser = planner
        .normaliser()
        .cloned()
        .context("weights without a normaliser")?;
    let mut planner = planner.with_environment(bench.environment(&normaliser)?)?;
    if let Some(limits) = bench.limits(&normaliser, recorded.as_ref())? {
        planner = planner.with_limits(limits)?;
    }
    Ok(planner)
}

/// Refuses a model whose training record names another benchmark than `bench` (a LASA model
/// and a RobotPointMass one have the same `d`, so nothing else would tell them apart). Files
/// without a training record, or one without a benchmark, pass.
pub fn check_recorded_bench(model: &xflowmp_nets::Model, bench: Bench) -> anyhow::Result<()> {
    let Some(text) = model.info.get(crate::train::TRAINING_INFO_KEY) else {
        return Ok(());
    };
    let record: serde_json::Value =
        serde_json::from_str(text).context("the training record is not JSON")?;
    match record.get("bench").and_then(|b| b.as_str()) {
        Some(trained) if trained != bench.key() => bail!(
            "the weights were trained on --bench {trained}, not --bench {}",
            bench.key()
        ),
        _ => Ok(()),
    }
}

/// A checker without obstacles: free means inside the normaliser's box `[c − r, c + r]`.
pub struct BoundsOnly {
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl BoundsOnly {
    /// The box of the data's normaliser.
    pub fn of(n: &Normaliser) -> Self {
        Self {
            lower: n.center.iter().zip(&n.radius).map(|(c, r)| c - r).collect(),
            upper: n.center.iter().zip(&n.radius).map(|(c, r)| c + r).collect(),
        }
    }
}

impl CollisionChecker for BoundsOnly {
    fn dof(&self) -> usize {
        self.lower.len()
    }
    fn lower(&self) -> &[f64] {
        &self.lower
    }
    fn upper(&self) -> &[f64] {
        &self.upper
    }
    fn margin(&self) -> f64 {
        0.0
    }
    fn clearance(&self, _q: &[f64]) -> f64 {
        f64::INFINITY
    }
}

/// The RobotPointMass dataset settings (`quick`: 12 train and 10 test tasks × 4 experts).
pub fn rpm_config(quick: bool) -> PointMassConfig {
    let mut cfg = PointMassConfig::default();
    if quick {
        cfg.train_tasks = 12;
        cfg.test_tasks = 10;
        cfg.experts_per_task = 4;
    }
    cfg
}

/// Where the shipped weights of a benchmark and method live.
pub fn shipped_weights(bench: Bench, method: Method) -> PathBuf {
    workspace_root().join("fixtures/weights").join(format!(
        "{}-{}.safetensors",
        bench.key(),
        method.key()
    ))
}

/// A path's file name for a table or message (the whole path when it has none).
pub fn file_label(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |f| f.to_string_lossy().into_owned(),
    )
}

/// The workspace root (the xtask crate's parent).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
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

/// The drift a solver gets when no `--form` is given: the SDE for a stochastic solver, else the
/// probability flow.
pub fn default_form(solver: &xflowmp_integrate::SolverConfig) -> xflowmp::DriftForm {
    if solver.is_stochastic() {
        xflowmp::DriftForm::Sde
    } else {
        xflowmp::DriftForm::ProbabilityFlow
    }
}

/// Parses and checks a `--time-grid` JSON value.
pub fn parse_time_grid(s: &str) -> anyhow::Result<xflowmp_integrate::TimeGrid> {
    let g: xflowmp_integrate::TimeGrid =
        serde_json::from_str(s).with_context(|| format!("--time-grid '{s}'"))?;
    g.validate()?;
    Ok(g)
}

impl SamplerArgs {
    /// Loads `weights` for `bench` (see [`load_planner`]) with the settings recorded in the file
    /// (else the planner's defaults), then this command line's options on top
    /// ([`SamplerArgs::apply_to_settings`]).
    pub fn planner(&self, bench: Bench, weights: &Path) -> anyhow::Result<xflowmp::Planner> {
        let mut planner = load_planner(bench, weights, None)?;
        self.apply_to_settings(&mut planner.settings)?;
        Ok(planner)
    }

    /// Applies the options given to `settings`, each replacing one field and leaving the rest
    /// (β, repair weight, time grid, inpainting) as recorded: `--solver` sets the solver and,
    /// unless `--form` is given, the form [`default_form`] pairs with it; `--form`, `--tracking`,
    /// `--repair-weight`, `--time-grid` and `--prior-scale` set their own field. `true` when any
    /// was given.
    ///
    /// Why not start a named solver from the planner's defaults: a recorded β (LASA's 0.001)
    /// would then silently revert to 1 and change the result far more than the solver does
    /// (LASA's validation split measured MMD 1.881 against 0.942 that way).
    pub fn apply_to_settings(
        &self,
        settings: &mut xflowmp::SamplerSettings,
    ) -> anyhow::Result<bool> {
        if let Some(j) = &self.solver {
            settings.solver = parse_solver(j)?;
            settings.form = default_form(&settings.solver);
        }
        if let Some(f) = &self.form {
            settings.form = serde_json::from_value(serde_json::Value::String(f.clone()))
                .with_context(|| format!("--form '{f}'"))?;
        }
        if let Some(beta) = self.tracking {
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
        if let Some(GuidanceArg(g)) = self.guidance {
            settings.guidance = g;
        }
        if let Some(space) = self.projection_space {
            settings.projection_space = space;
        }
        settings
            .validate()
            .context("the sampler settings with the command line's options")?;
        Ok(self.solver.is_some()
            || self.form.is_some()
            || self.tracking.is_some()
            || self.repair_weight.is_some()
            || self.time_grid.is_some()
            || self.prior_scale.is_some()
            || self.guidance.is_some()
            || self.projection_space.is_some())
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_of_another_benchmark_are_refused_by_name() {
        let rpm = shipped_weights(Bench::Rpm, Method::Fm);
        let err = load_planner(Bench::Lasa, &rpm, None)
            .err()
            .expect("an RPM model must not load as LASA's")
            .to_string();
        assert!(err.contains("loading"), "{err}");
        let model = xflowmp_nets::Model::load(&rpm).unwrap();
        let err = check_recorded_bench(&model, Bench::Lasa).unwrap_err();
        assert!(err.to_string().contains("--bench rpm"), "{err}");
        assert!(check_recorded_bench(&model, Bench::Rpm).is_ok());
    }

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
