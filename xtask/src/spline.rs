//! `cargo xtask spline-fit`: how closely splines of K control points reproduce a benchmark's
//! training experts, for choosing `K` (`train --space spline:K`).

use xflowmp_motion::{Channel, SplineCodec, SplineSpace};

use crate::bench::Bench;

/// Options of `spline-fit`.
#[derive(Debug, clap::Args)]
pub struct SplineFitArgs {
    /// Benchmark whose training experts are fitted.
    #[arg(long, value_enum, default_value = "rpm")]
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

/// Order statistics of the per-motion errors.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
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
        let codec = SplineCodec::new(SplineSpace::new(k, args.degree, grid.len)?, grid)?;
        let mut errors = Vec::with_capacity(motions.batch());
        let mut decoded = vec![0.0; grid.width()];
        for (i, task) in tasks.iter().enumerate() {
            let m = motions.row_vec(i);
            codec.decode(&codec.encode(&m, &task.start, &task.goal)?, &mut decoded)?;
            let mut worst = 0.0f64;
            for l in 0..grid.len {
                for j in 0..grid.dof {
                    let ix = grid.index(l, Channel::Position, j);
                    let e = (decoded[ix] - m[ix]).abs() as f64 * normaliser.radius[j];
                    worst = worst.max(e);
                }
            }
            errors.push(worst);
        }
        errors.sort_by(f64::total_cmp);
        println!(
            "| {k} | {} | {:.5} | {:.5} | {:.5} |",
            codec.state_layout().width(),
            quantile(&errors, 0.5),
            quantile(&errors, 0.95),
            quantile(&errors, 1.0)
        );
    }
    Ok(())
}
