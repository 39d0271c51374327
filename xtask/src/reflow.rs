//! `cargo xtask reflow`: trains the reflow student of a weights file on its own flow pairs
//! (`xflowmp_bench::reflow`), for sampling with fewer solver steps.

use std::path::PathBuf;

use xflowmp_bench::reflow::{reflow, ReflowOptions};
use xflowmp_integrate::SolverConfig;

/// Options of `reflow`.
#[derive(Debug, clap::Args)]
pub struct ReflowArgs {
    /// The teacher's weights file.
    #[arg(long)]
    pub teacher: PathBuf,
    /// Where the student's weights go.
    #[arg(long)]
    pub out: PathBuf,
    /// Pairs drawn per training task.
    #[arg(long, default_value_t = 4)]
    pub pairs_per_task: usize,
    /// Draw the pairs without the teacher's recorded guidance.
    #[arg(long)]
    pub unguided: bool,
    /// Training steps of the student.
    #[arg(long, default_value_t = 3000)]
    pub steps: u64,
    /// Cool the learning rate down linearly to zero from this step.
    #[arg(long)]
    pub lr_cooldown_from: Option<u64>,
    /// Minibatch size.
    #[arg(long, default_value_t = 32)]
    pub batch: usize,
    /// Adam's learning rate.
    #[arg(long, default_value_t = 1e-4)]
    pub lr: f64,
    /// Seed of the pairs and of the training run.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The student's recorded solver, as JSON.
    #[arg(long, default_value = r#"{"solver":"euler","steps":2}"#)]
    pub solver: String,
}

pub fn run(args: ReflowArgs) -> anyhow::Result<()> {
    let solver: SolverConfig = serde_json::from_str(&args.solver)
        .map_err(|e| anyhow::anyhow!("--solver '{}': {e}", args.solver))?;
    let opts = ReflowOptions {
        teacher: args.teacher,
        pairs_per_task: args.pairs_per_task,
        guided: !args.unguided,
        steps: args.steps,
        lr_cooldown_from: args.lr_cooldown_from,
        batch: args.batch,
        lr: args.lr,
        seed: args.seed,
        solver,
        out: args.out,
    };
    reflow(&opts, |line| eprintln!("{line}"))?;
    Ok(())
}
