//! `cargo xtask plot`: pictures from what the other commands wrote — a plan file
//! (`sample --out`), a benchmark's expert demonstrations, and training curves (the `.loss.csv`
//! beside every checkpoint). `sample` draws its plan through `xflowmp_bench::plots::draw_plan`
//! too, so a plan and its redrawing from the file are the same picture.

use std::path::PathBuf;

use anyhow::Context;
use clap::ValueEnum;
use xflowmp_bench::plots::{draw_experts, loss_svg, run_name, DataSplit, LossLog, PlanFile};
use xflowmp_bench::{read_text, write_atomic, Bench};

use crate::args::bench_parser;

/// Options of `plot`.
#[derive(Debug, clap::Args)]
pub struct PlotArgs {
    #[command(subcommand)]
    pub what: PlotWhat,
}

/// What to draw.
#[derive(Debug, clap::Subcommand)]
pub enum PlotWhat {
    /// Redraw a plan file written by `cargo xtask sample --out` (2-D: every sample, grey as
    /// integrated, orange projected, blue final; Kinova: the arm along the first feasible sample).
    Plan {
        /// The plan file (JSON).
        file: PathBuf,
        /// Picture (SVG).
        #[arg(long, default_value = "plan.svg")]
        out: PathBuf,
    },
    /// A benchmark's expert demonstrations over its environment, with their starts (green) and
    /// goals (red); Kinova: the arm along the first expert of the first task drawn.
    Data {
        /// Benchmark.
        #[arg(long, value_parser = bench_parser(), default_value = "rpm")]
        bench: Bench,
        /// Which split.
        #[arg(long, value_enum, default_value = "train")]
        split: SplitName,
        /// Index of the first task drawn.
        #[arg(long, default_value_t = 0)]
        first: usize,
        /// Number of tasks drawn.
        #[arg(long, default_value_t = 5)]
        tasks: usize,
        /// The small smoke-test RobotPointMass dataset.
        #[arg(long)]
        quick: bool,
        /// Picture (SVG).
        #[arg(long, default_value = "experts.svg")]
        out: PathBuf,
    },
    /// Training curves from loss logs (`target/xflowmp-train/*.loss.csv`): the field loss (solid)
    /// and, where a score head trained, the score loss (thin), as trailing moving averages on a
    /// log scale.
    Loss {
        /// One or more loss logs, drawn in one chart.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Moving-average window in steps.
        #[arg(long, default_value_t = 100)]
        window: usize,
        /// Picture (SVG).
        #[arg(long, default_value = "loss.svg")]
        out: PathBuf,
    },
}

/// A dataset split.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SplitName {
    /// The training split.
    Train,
    /// The held-out test split.
    Test,
}

impl From<SplitName> for DataSplit {
    fn from(split: SplitName) -> Self {
        match split {
            SplitName::Train => DataSplit::Train,
            SplitName::Test => DataSplit::Test,
        }
    }
}

pub fn run(args: PlotArgs) -> anyhow::Result<()> {
    let out = match args.what {
        PlotWhat::Plan { file, out } => {
            let text = read_text(&file)?;
            let plan = PlanFile::parse(&text)
                .map_err(anyhow::Error::from)
                .with_context(|| format!("plan file {}", file.display()))?;
            plan.draw(&out)?;
            out
        }
        PlotWhat::Data {
            bench,
            split,
            first,
            tasks,
            quick,
            out,
        } => {
            draw_experts(bench, split.into(), first, tasks, quick, &out)?;
            out
        }
        PlotWhat::Loss { files, window, out } => {
            let logs = files
                .iter()
                .map(|f| LossLog::read(f))
                .collect::<Result<Vec<_>, _>>()?;
            let names: Vec<String> = files.iter().map(|f| run_name(f)).collect();
            write_atomic(&out, loss_svg(&logs, &names, window)?.as_bytes())?;
            out
        }
    };
    eprintln!("picture → {}", out.display());
    Ok(())
}
