//! `cargo xtask losses`: what training loss logs (the `.loss.csv` beside every checkpoint) say
//! over a range of steps, one row per log: the field and score losses' means with their
//! standard errors, how often the gradient clip acted, and which loss the clipped steps came
//! with. The analysis's figures on XFlowMP's heavy-tailed field loss are this command's output.

use std::path::PathBuf;

use anyhow::{bail, Context};
use xflowmp_bench::losses::{summary_table, LossSummary};
use xflowmp_bench::plots::{run_name, LossLog};

/// Options of `losses`.
#[derive(Debug, clap::Args)]
pub struct LossesArgs {
    /// One or more loss logs (`target/xflowmp-train/*.loss.csv`).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// First step counted (steps are numbered from 1).
    #[arg(long, default_value_t = 1)]
    pub from: u64,
    /// Last step counted (default: the log's last).
    #[arg(long)]
    pub to: Option<u64>,
    /// The clip's maximum gradient norm the runs trained with (the trainer's default is 1):
    /// a step with a larger norm was scaled down to it.
    #[arg(long, default_value_t = 1.0)]
    pub clip: f64,
}

pub fn run(args: LossesArgs) -> anyhow::Result<()> {
    if let Some(to) = args.to.filter(|&to| to < args.from) {
        bail!("--to {to} is before --from {}", args.from);
    }
    let mut rows = Vec::with_capacity(args.files.len());
    for f in &args.files {
        let log = LossLog::read(f)?;
        let summary = LossSummary::of(&log, args.from, args.to, args.clip)
            .map_err(anyhow::Error::from)
            .with_context(|| format!("loss log {}", f.display()))?;
        rows.push((run_name(f), summary));
    }
    print!("{}", summary_table(&rows, args.clip));
    Ok(())
}
