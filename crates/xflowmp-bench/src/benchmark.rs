//! The benchmarks: where their data and weights live, their environments and limits, and the
//! planner a weights file of one of them plans with.

use std::cmp::Ordering;
use std::path::{Path, PathBuf};

use xflowmp::{CheckerEnvironment, Environment, Planner, SamplerSettings};
use xflowmp_bridge::Method;
use xflowmp_data::kinova_shelf::{shelf_expert_config, KinovaShelfConfig};
use xflowmp_data::lasa::{load_lasa, LasaConfig};
use xflowmp_data::{Dataset, PointMassConfig};
use xflowmp_limits::Limits;
use xflowmp_motion::Normaliser;
use xflowmp_nets::{ArchPreset, Model};
use xflowmp_world::{CollisionChecker, Env2D, ShelfChecker};

use crate::error::{BenchError, OptionExt, Result, ResultExt};

/// Info key of the weights' training record (the command's settings, the data set's config,
/// the machine), written by training and read to check what a model has seen and which
/// benchmark it belongs to.
pub const TRAINING_INFO_KEY: &str = "xflowmp.training";

/// A benchmark of design §8 (`docs/design.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Bench {
    /// RobotPointMass, EnvDense2D, L = 256.
    Rpm,
    /// LASA Handwriting, L = 1000 (real data, fetched into the cache on first use).
    Lasa,
    /// Kinova Gen3 7-DoF reaching a block on a shelf, L = 256, joint and velocity limits.
    Kinova,
}

impl std::str::FromStr for Bench {
    type Err = BenchError;

    /// Parses a key of [`Bench::key`] (`rpm`, `lasa`, `kinova`), ignoring ASCII case.
    fn from_str(s: &str) -> Result<Self> {
        Bench::ALL
            .into_iter()
            .find(|b| b.key().eq_ignore_ascii_case(s))
            .ok_or_else(|| BenchError::UnknownBenchmark(s.to_string()))
    }
}

impl std::fmt::Display for Bench {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.key())
    }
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

    /// One line describing the benchmark (the command line's help for its key).
    pub fn description(self) -> &'static str {
        match self {
            Bench::Rpm => "RobotPointMass, EnvDense2D, L = 256",
            Bench::Lasa => {
                "LASA Handwriting, L = 1000 (real data, fetched into the cache on first use)"
            }
            Bench::Kinova => {
                "Kinova Gen3 7-DoF reaching a block on a shelf, L = 256, joint and velocity limits"
            }
        }
    }

    /// Loads the benchmark's dataset from the cache, generating or fetching it on first use.
    /// `quick` selects a small RobotPointMass set for smoke runs.
    pub fn dataset(self, quick: bool) -> Result<Dataset> {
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
    pub fn lasa_validation_dataset() -> Result<Dataset> {
        load_lasa(&LasaConfig::validation()).context("LASA validation split")
    }

    /// The U-Net preset training uses unless told otherwise: `deep` on every benchmark. Its
    /// receptive field (819 samples) covers L = 256 and most of LASA's L = 1000; with the default
    /// preset's 91 samples the samples of every method cut through obstacles, at 2000 steps FM's
    /// RobotPointMass validation MMD fell from 1.513 to 1.126 with `deep`, and FM's LASA test
    /// MMD from 2.474 to 1.554 (`docs/decisions/2026-12-13-deep-preset.md`). `deep` fits L = 1000 because odd level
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

    /// The environment a plan of this benchmark is judged in: RobotPointMass's EnvDense2D,
    /// LASA's bounds (no obstacles), or the Gen3 shelf with the arm's velocity limits and the
    /// experts' repair settings.
    pub fn environment(self, normaliser: &Normaliser) -> Result<Box<dyn Environment>> {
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
    pub fn limits(self, normaliser: &Normaliser, demo: Option<&Limits>) -> Result<Option<Limits>> {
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

    /// A planner of this benchmark's weights with the benchmark's environment
    /// ([`Bench::environment`]) and, where the robot has its own, its limits ([`Bench::limits`]
    /// merged with `recorded`, the demonstration limits recorded with the weights); the
    /// planner's sampler settings are kept.
    pub fn equip(self, planner: Planner, recorded: Option<&Limits>) -> Result<Planner> {
        let normaliser = planner
            .normaliser()
            .cloned()
            .or_missing("weights without a normaliser")?;
        let mut planner = planner.with_environment(self.environment(&normaliser)?)?;
        if let Some(limits) = self.limits(&normaliser, recorded)? {
            planner = planner.with_limits(limits)?;
        }
        Ok(planner)
    }

    /// The benchmark a model's training record names (`None`: no record, or one without a
    /// benchmark).
    pub fn recorded_in(model: &Model) -> Result<Option<Bench>> {
        let Some(text) = model.info.get(TRAINING_INFO_KEY) else {
            return Ok(None);
        };
        let record: serde_json::Value =
            serde_json::from_str(text).context("the training record is not JSON")?;
        match record.get("bench").and_then(|b| b.as_str()) {
            Some(key) => Ok(Some(key.parse()?)),
            None => Ok(None),
        }
    }
}

/// The Gen3 shelf scene, built once per process (the environment and the limits both need it).
pub fn gen3_checker() -> Result<&'static ShelfChecker> {
    static CHECKER: std::sync::OnceLock<ShelfChecker> = std::sync::OnceLock::new();
    if let Some(c) = CHECKER.get() {
        return Ok(c);
    }
    let built = ShelfChecker::gen3().context("Kinova Gen3 scene")?;
    Ok(CHECKER.get_or_init(|| built))
}

/// The planner a weights file of `bench` plans with: its networks, the benchmark's environment
/// ([`Bench::environment`]) and the projection's limits (the robot's own where the benchmark
/// has them, merged with the recorded demonstration limits, see [`Bench::limits`]; else the
/// recorded ones). `settings: None` keeps the sampler settings recorded in the weights file
/// (or the planner's defaults). Weights whose training record names another benchmark are
/// refused ([`check_recorded_bench`]).
pub fn load_planner(
    bench: Bench,
    weights: &Path,
    settings: Option<&SamplerSettings>,
) -> Result<Planner> {
    let model = Model::load(weights).with_context(|| format!("loading {}", weights.display()))?;
    check_recorded_bench(&model, bench)
        .with_context(|| format!("loading {}", weights.display()))?;
    planner_of_model(bench, model, settings)
}

/// [`load_planner`] of a model already loaded (its benchmark not checked).
pub(crate) fn planner_of_model(
    bench: Bench,
    model: Model,
    settings: Option<&SamplerSettings>,
) -> Result<Planner> {
    let recorded = xflowmp::recorded_limits(&model)?;
    let mut planner = Planner::from_model_recorded(model)?;
    if let Some(s) = settings {
        planner.settings = s.clone();
    }
    bench.equip(planner, recorded.as_ref())
}

/// The planner `cargo xtask sample` plans with, from a weights file alone: the sampler
/// settings and limits recorded in it and the environment of the benchmark its training record
/// names (RobotPointMass's EnvDense2D, LASA's bounds, the Gen3 shelf with its repair settings),
/// i.e. [`load_planner`]`(recorded benchmark, weights, None)`. Fails on weights that record no
/// benchmark.
pub fn recorded_planner(weights: &Path) -> Result<Planner> {
    let model = Model::load(weights).with_context(|| format!("loading {}", weights.display()))?;
    let bench = Bench::recorded_in(&model)
        .and_then(|b| {
            b.or_missing("the training record names no benchmark (pass one to load_planner)")
        })
        .with_context(|| format!("loading {}", weights.display()))?;
    planner_of_model(bench, model, None)
}

/// Refuses a model whose training record names another benchmark than `bench` (a LASA model
/// and a RobotPointMass one have the same `d`, so nothing else would tell them apart). Files
/// without a training record, or one without a benchmark, pass.
pub fn check_recorded_bench(model: &Model, bench: Bench) -> Result<()> {
    let Some(text) = model.info.get(TRAINING_INFO_KEY) else {
        return Ok(());
    };
    let record: serde_json::Value =
        serde_json::from_str(text).context("the training record is not JSON")?;
    match record.get("bench").and_then(|b| b.as_str()) {
        Some(trained) if trained != bench.key() => Err(BenchError::OtherBenchmark {
            trained: trained.to_string(),
            asked: bench.key(),
        }),
        _ => Ok(()),
    }
}

/// A checker without obstacles: free means inside the normaliser's box `[c − r, c + r]`; the
/// signed distance is `+∞` everywhere and its gradient zero.
#[derive(Debug, Clone)]
pub struct BoundsOnly {
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl BoundsOnly {
    /// The box `[lower, upper]`; refuses bounds of different lengths, none, or a `lower[j]`
    /// not below `upper[j]`.
    pub fn new(lower: Vec<f64>, upper: Vec<f64>) -> Result<Self> {
        if lower.is_empty() || lower.len() != upper.len() {
            return Err(BenchError::Invalid(format!(
                "a box needs bounds of one length d ≥ 1, got {} lower and {} upper",
                lower.len(),
                upper.len()
            )));
        }
        if let Some(j) =
            (0..lower.len()).find(|&j| lower[j].partial_cmp(&upper[j]) != Some(Ordering::Less))
        {
            return Err(BenchError::Invalid(format!(
                "upper[{j}] = {} is not above lower[{j}] = {}",
                upper[j], lower[j]
            )));
        }
        Ok(Self { lower, upper })
    }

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
    // The default central difference of `+∞ − +∞` would be NaN.
    fn clearance_grad(&self, _q: &[f64], grad: &mut [f64]) -> f64 {
        grad.fill(0.0);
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

/// The first held-out test task of the default RobotPointMass dataset (rounded), across
/// EnvDense2D's middle, in physical units: `(start, goal)`. (The corner-to-corner task
/// (−0.9, −0.9) → (0.9, 0.9) is harder than the training tasks: no shipped model plans it
/// feasibly yet.)
pub const RPM_DEFAULT_TASK: ([f64; 2], [f64; 2]) = ([0.305, -0.142], [-0.700, 0.131]);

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

/// The workspace root (two folders above this crate's manifest).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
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
        let model = Model::load(&rpm).unwrap();
        let err = check_recorded_bench(&model, Bench::Lasa).unwrap_err();
        assert!(err.to_string().contains("--bench rpm"), "{err}");
        assert!(check_recorded_bench(&model, Bench::Rpm).is_ok());
    }

    #[test]
    fn the_recorded_benchmark_chooses_the_environment() {
        for bench in [Bench::Rpm, Bench::Kinova] {
            let weights = shipped_weights(bench, Method::XFlowMp);
            let model = Model::load(&weights).unwrap();
            assert_eq!(Bench::recorded_in(&model).unwrap(), Some(bench));
            let planner = recorded_planner(&weights).unwrap();
            let cli = load_planner(bench, &weights, None).unwrap();
            assert_eq!(planner.settings, cli.settings);
            assert_eq!(
                planner.environment().map(|e| e.name().to_string()),
                cli.environment().map(|e| e.name().to_string())
            );
        }
        let mut model = Model::load(&shipped_weights(Bench::Rpm, Method::Fm)).unwrap();
        model.info.remove(TRAINING_INFO_KEY);
        assert_eq!(Bench::recorded_in(&model).unwrap(), None);
        assert_eq!("Kinova".parse::<Bench>().unwrap(), Bench::Kinova);
        assert!("shelf".parse::<Bench>().is_err());
    }

    #[test]
    fn a_box_is_free_inside_with_infinite_clearance_and_a_zero_gradient() {
        let b = BoundsOnly::new(vec![-1.0, 0.0], vec![1.0, 2.0]).unwrap();
        assert_eq!(
            (b.dof(), b.lower(), b.upper()),
            (2, &[-1.0, 0.0][..], &[1.0, 2.0][..])
        );
        let mut grad = [f64::NAN; 2];
        assert_eq!(b.clearance_grad(&[0.3, 1.0], &mut grad), f64::INFINITY);
        assert_eq!(grad, [0.0, 0.0]);
        for (lower, upper) in [
            (vec![], vec![]),
            (vec![0.0], vec![1.0, 2.0]),
            (vec![0.0, 1.0], vec![1.0, 1.0]),
            (vec![f64::NAN], vec![1.0]),
        ] {
            assert!(matches!(
                BoundsOnly::new(lower, upper),
                Err(BenchError::Invalid(_))
            ));
        }
        let n = Normaliser {
            center: vec![1.0, -2.0],
            radius: vec![0.5, 3.0],
            duration: 1.0,
        };
        let of = BoundsOnly::of(&n);
        assert_eq!(
            (of.lower(), of.upper()),
            (&[0.5, -5.0][..], &[1.5, 1.0][..])
        );
    }
}
