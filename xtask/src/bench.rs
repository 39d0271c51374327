//! The benchmarks as the xtask sees them: where their data and weights live, and how to build
//! their environments.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::ValueEnum;
use xflowmp::{CheckerEnvironment, Environment};
use xflowmp_bridge::Method;
use xflowmp_data::lasa::{load_lasa, LasaConfig};
use xflowmp_data::{CollisionChecker, Dataset, Env2D, PointMassConfig};
use xflowmp_motion::Normaliser;

/// A benchmark of SPEC §8.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Bench {
    /// RobotPointMass, EnvDense2D, L = 256.
    Rpm,
    /// LASA Handwriting, L = 1000 (real data, fetched into the cache on first use).
    Lasa,
}

impl Bench {
    /// The key used in file names and results.
    pub fn key(self) -> &'static str {
        match self {
            Bench::Rpm => "rpm",
            Bench::Lasa => "lasa",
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
        }
    }

    /// Number of task classes the networks condition on (LASA: 30 shapes).
    pub fn num_classes(self) -> usize {
        match self {
            Bench::Rpm => 0,
            Bench::Lasa => 30,
        }
    }

    /// The environment a plan of this benchmark is judged in.
    pub fn environment(self, normaliser: &Normaliser) -> Box<dyn Environment> {
        match self {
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
        }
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
    /// (default: the planner's, RK4 × 10).
    #[arg(long)]
    pub solver: Option<String>,
    /// Drift form: probability_flow, sde or paper_algorithm1 (default: sde for a stochastic
    /// solver, else probability_flow).
    #[arg(long)]
    pub form: Option<String>,
}

impl SamplerArgs {
    /// The planner settings these options select.
    pub fn settings(&self) -> anyhow::Result<xflowmp::SamplerSettings> {
        let mut s = xflowmp::SamplerSettings::default();
        if let Some(j) = &self.solver {
            s.solver = serde_json::from_str(j).with_context(|| format!("--solver '{j}'"))?;
        }
        s.form = match &self.form {
            Some(f) => serde_json::from_value(serde_json::Value::String(f.clone()))
                .with_context(|| format!("--form '{f}'"))?,
            None if s.solver.is_stochastic() => xflowmp::DriftForm::Sde,
            None => xflowmp::DriftForm::ProbabilityFlow,
        };
        Ok(s)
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
