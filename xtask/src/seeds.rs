//! `cargo xtask seeds`: one benchmark's test results over several training seeds of every
//! method, as the table in `docs/results.md` ("Training seeds"): each seed's MMD, TJ and EC,
//! their means, a paired t of one method against each other over the per-task seed means (the
//! trained models held fixed), and a Welch t over the seeds' values (whether a gap exceeds what
//! retraining moves).
//!
//! The inputs are the `results.json` files `cargo xtask verify` writes, one per seed (seed 0 the
//! shipped weights' run, the others `verify --weights-dir DIR`), so the table is computed from
//! the stored measurements and anyone can recompute it.

use std::path::PathBuf;

use xflowmp_bench::tables::{read_stage, seed_table, table_label};
use xflowmp_bench::Bench;
use xflowmp_bridge::Method;

use crate::args::{bench_parser, print_and_write};

/// Options of `seeds`.
#[derive(Debug, clap::Args)]
pub struct SeedsArgs {
    /// Benchmark whose results are read.
    #[arg(long, value_parser = bench_parser(), default_value = "rpm")]
    pub bench: Bench,
    /// `results.json` files written by `cargo xtask verify`, one per training seed, in seed
    /// order (`verify` always writes `target/verify/results.json`: copy it away between runs).
    #[arg(required = true, num_args = 1..)]
    pub results: Vec<PathBuf>,
    /// The metrics before the repair (after integration and projection) instead of after.
    #[arg(long)]
    pub before_repair: bool,
    /// The method compared with each of the others.
    #[arg(long, default_value = "xflowmp")]
    pub against: Method,
    /// Also write the table to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: SeedsArgs) -> anyhow::Result<()> {
    let runs = args
        .results
        .iter()
        .map(|path| read_stage(path, args.bench, args.before_repair))
        .collect::<Result<Vec<_>, _>>()?;
    let table = seed_table(
        &table_label(args.bench, args.before_repair),
        &runs,
        args.against,
    )?;
    print_and_write(&table, args.out.as_deref())
}
