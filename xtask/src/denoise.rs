//! `cargo xtask denoise`: a weights file's denoised-endpoint error on its benchmark's training
//! experts at s = 0.3, 0.5, 0.7, 0.9, beside the Bayes-optimal value for the same tasks
//! (`xflowmp::denoising_errors`).

use std::path::PathBuf;

use anyhow::Context;
use xflowmp_bridge::Method;
use xflowmp_nets::Model;

use xflowmp_bench::{check_recorded_bench, file_label, shipped_weights, Bench};

use crate::args::bench_parser;

/// Options of `denoise`.
#[derive(Debug, clap::Args)]
pub struct DenoiseArgs {
    /// Benchmark whose training experts are denoised.
    #[arg(long, value_parser = bench_parser(), default_value = "rpm")]
    pub bench: Bench,
    /// Weights file (default: the benchmark's shipped XFlowMP weights).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// The first this many training tasks, every expert of each.
    #[arg(long, default_value_t = 50)]
    pub tasks: usize,
    /// Flow times, comma-separated, each in [0, 1).
    #[arg(long, value_delimiter = ',', default_value = "0.3,0.5,0.7,0.9")]
    pub flow_times: Vec<f64>,
    /// Seed of the noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

pub fn run(args: DenoiseArgs) -> anyhow::Result<()> {
    let path = args
        .weights
        .clone()
        .unwrap_or_else(|| shipped_weights(args.bench, Method::XFlowMp));
    let model = Model::load(&path).with_context(|| format!("loading {}", path.display()))?;
    check_recorded_bench(&model, args.bench)?;
    let data = args.bench.dataset(false)?;
    let experts: Vec<_> = data
        .train
        .by_task()
        .into_iter()
        .take(args.tasks)
        .map(|g| {
            let rows = (0..g.experts.batch())
                .map(|i| g.experts.row_vec(i))
                .collect();
            (g.task, rows)
        })
        .collect();
    let rows = xflowmp::denoising_errors(&model, &experts, &args.flow_times, args.seed)?;
    println!(
        "{} ({:?} space): denoised end point against the training experts of {} tasks, RMS of \
         the positions, normalised units",
        file_label(&path),
        model.space,
        experts.len()
    );
    println!("| s | model | Bayes-optimal | model / Bayes | motions |");
    println!("|---:|---:|---:|---:|---:|");
    for r in rows {
        println!(
            "| {:.2} | {:.5} | {:.5} | {:.1} | {} |",
            r.s,
            r.model,
            r.bayes,
            r.model / r.bayes,
            r.motions
        );
    }
    Ok(())
}
