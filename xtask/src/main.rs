//! `cargo xtask <command>`: the project's automation (the rust-analyzer pattern). Each
//! subcommand is a thin driver over the library crates (the experiments are `xflowmp-bench`'s):
//! it parses its options, calls the library and prints; nothing here is needed to use them.

mod ablate;
mod args;
mod compare;
mod denoise;
mod fuzz;
mod losses;
mod perf;
mod plot;
mod reflow;
mod sample;
mod seeds;
mod spline;
mod train;
mod verify;

use anyhow::Context;
use clap::{Parser, Subcommand};
use xflowmp_bench::Bench;
use xflowmp_bridge::{Bridge, Method};
use xflowmp_motion::MotionLayout;

#[derive(Parser)]
#[command(name = "cargo xtask", about = "xflowmp project automation")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print the four bridge presets (coupling, mean path, noise, score head) and their
    /// targets for one small motion at a few flow times.
    Presets {
        /// Print JSON only.
        #[arg(long)]
        json: bool,
    },
    /// Generate (RobotPointMass) or fetch (LASA) a benchmark's dataset into the cache.
    Data {
        /// Benchmark.
        #[arg(long, value_parser = args::bench_parser(), default_value = "rpm")]
        bench: Bench,
        /// The small smoke-test dataset.
        #[arg(long)]
        quick: bool,
    },
    /// Train one method on one benchmark.
    Train(train::TrainArgs),
    /// Plan one task and write the plan (JSON) and a picture (SVG).
    Sample(sample::SampleArgs),
    /// Evaluate every method with weights on the held-out test tasks (design §9).
    Verify(verify::VerifyArgs),
    /// Draw a plan file, a benchmark's experts, or training curves (SVG).
    Plot(plot::PlotArgs),
    /// Compare sampler settings on the validation split (chooses the planner's defaults).
    Ablate(ablate::AblateArgs),
    /// One benchmark's test results over several training seeds (from `verify`'s results.json
    /// files): per-seed values, means, and paired t of one method against the others.
    Seeds(seeds::SeedsArgs),
    /// Two test runs of the same methods (say two training lengths): each metric before →
    /// after and the paired t over the tasks of after − before.
    Compare(compare::CompareArgs),
    /// Training loss logs over a step range: each loss's mean and standard error, the gradient
    /// clip's share of steps and which loss came with them.
    Losses(losses::LossesArgs),
    /// Opt-in benchmark against a PyTorch re-implementation of the U-Net on the same weights
    /// (creates target/bench-venv with torch from PyPI when missing: several GB).
    Bench(perf::BenchArgs),
    /// Seeded mutations of real inputs fed to the loaders (weights, checkpoint, urdf, dataset,
    /// plan, mat) under catch_unwind, a time limit and an allocation cap; prints the counts.
    Fuzz(fuzz::FuzzArgs),
    /// A weights file's denoised-endpoint error on the training experts, beside the
    /// Bayes-optimal value.
    Denoise(denoise::DenoiseArgs),
    /// The fit error of splines of K control points on a benchmark's training experts.
    SplineFit(spline::SplineFitArgs),
    /// Train a reflow student on a weights file's own flow pairs, for fewer solver steps.
    Reflow(reflow::ReflowArgs),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Presets { json } => presets(json),
        Command::Data { bench, quick } => {
            let d = bench.dataset(quick)?;
            eprintln!(
                "{}: {} train / {} test motions, L = {}, d = {}",
                bench.key(),
                d.train.motions.batch(),
                d.test.motions.batch(),
                d.train.motions.layout().len,
                d.train.motions.layout().dof
            );
            Ok(())
        }
        Command::Train(args) => train::run(args),
        Command::Sample(args) => sample::run(args),
        Command::Verify(args) => verify::run(args),
        Command::Plot(args) => plot::run(args),
        Command::Ablate(args) => ablate::run(args),
        Command::Seeds(args) => seeds::run(args),
        Command::Compare(args) => compare::run(args),
        Command::Losses(args) => losses::run(args),
        Command::Bench(args) => perf::run(args),
        Command::Fuzz(args) => fuzz::run(args),
        Command::SplineFit(args) => spline::run(args),
        Command::Denoise(args) => denoise::run(args),
        Command::Reflow(args) => reflow::run(args),
    }
}

fn presets(json: bool) -> anyhow::Result<()> {
    let layout = MotionLayout::new(2, 1)?;
    let x0 = [1.0f64, 2.0, 3.0, 4.0, 5.0, 6.0];
    let x1 = [10.0f64, 20.0, 30.0, 40.0, 50.0, 60.0];
    let eps = [0.5f64; 6];
    let mut all = serde_json::Map::new();
    for m in Method::ALL {
        let bridge = Bridge::preset(m);
        let text = serde_json::to_value(bridge).context("serialising a preset")?;
        if !json {
            println!("{} ({})\n  {}", m.key(), m.paper_name(), text);
            for s in [0.25, 0.5, 0.75] {
                let t = bridge.sample_at(&layout, s, &x0, &x1, &eps)?;
                println!(
                    "  s = {s:.2}: x_s[q] = {:9.4}  u[q] = {:9.4}  σ_s = {:.4}  score = {}",
                    t.x_s[0],
                    t.drift[0],
                    t.sigma,
                    t.score.map_or("none".into(), |v| format!("{:.4}", v[0]))
                );
            }
        }
        all.insert(m.key().into(), text);
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&all)?);
    }
    Ok(())
}
