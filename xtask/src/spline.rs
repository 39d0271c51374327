//! `cargo xtask spline-fit`: how closely splines of K control points reproduce a benchmark's
//! training experts, for choosing `K` (`train --space spline:K`).

use xflowmp_bench::spline_fit::spline_fit_errors;
use xflowmp_bench::Bench;

use crate::args::bench_parser;

/// Options of `spline-fit`.
#[derive(Debug, clap::Args)]
pub struct SplineFitArgs {
    /// Benchmark whose training experts are fitted.
    #[arg(long, value_parser = bench_parser(), default_value = "rpm")]
    pub bench: Bench,
    /// Control-point counts K to measure, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "32,48,64,96,128")]
    pub control_points: Vec<usize>,
    /// Spline degree p (3, 4 or 5).
    #[arg(long, default_value_t = 3)]
    pub degree: usize,
    /// Use the small smoke-test dataset.
    #[arg(long)]
    pub quick: bool,
}

pub fn run(args: SplineFitArgs) -> anyhow::Result<()> {
    let data = args.bench.dataset(args.quick)?;
    let (motions, tasks, normaliser) = data.train_batch();
    let grid = motions.layout();
    println!(
        "{}: {} training motions, L = {}, d = {}; per motion the largest position error of the \
         fit in physical units (|q − B0 c| × the normaliser's radius {:?}), degree {}",
        args.bench.key(),
        motions.batch(),
        grid.len,
        grid.dof,
        normaliser.radius,
        args.degree
    );
    println!("| K | state numbers (K·3d) | median | p95 | max |");
    println!("|---:|---:|---:|---:|---:|");
    for &k in &args.control_points {
        let errors = spline_fit_errors(&motions, &tasks, &normaliser, k, args.degree)?;
        println!(
            "| {k} | {} | {:.5} | {:.5} | {:.5} |",
            errors.state_width,
            errors.quantile(0.5),
            errors.quantile(0.95),
            errors.quantile(1.0)
        );
    }
    Ok(())
}
