//! `cargo xtask compare`: two `verify` runs of the same methods on the same test tasks (say the
//! 3000- and the 4500-step models of one seed), each method's MMD, TJ and EC before → after with
//! the paired t of `after − before` over the tasks: did the change move a method, task by task?
//! Given several such pairs (one per training seed), it tabulates each metric's change per pair
//! and over the pairs' means.
//!
//! `seeds` compares methods within runs; this compares runs within a method, so the claims the
//! docs make about a retraining ("SI's MMD fell significantly, t −3.14") are recomputed from the
//! stored results files by one command.

use std::fmt::Write as _;
use std::path::PathBuf;

use xflowmp_bench::tables::{change_table, pairs_change_table, read_stage, table_label, Run};
use xflowmp_bench::Bench;

use crate::args::{bench_parser, print_and_write};

/// Options of `compare`.
#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// Benchmark whose results are read.
    #[arg(long, value_parser = bench_parser(), default_value = "rpm")]
    pub bench: Bench,
    /// `results.json` files (written by `cargo xtask verify`) in pairs, each the earlier run
    /// then the later one on the same test tasks: `BEFORE AFTER`, or one pair per training seed
    /// `BEFORE0 AFTER0 BEFORE1 AFTER1 …`.
    #[arg(required = true, num_args = 2.., value_names = ["BEFORE", "AFTER"])]
    pub runs: Vec<PathBuf>,
    /// With several pairs: the pairs' column headings, comma-separated (default: `pair 1`, …).
    #[arg(long, value_delimiter = ',')]
    pub labels: Vec<String>,
    /// The metrics before the repair (after integration and projection) instead of after.
    #[arg(long)]
    pub before_repair: bool,
    /// Also write the table to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: CompareArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.runs.len().is_multiple_of(2),
        "compare takes results files in BEFORE AFTER pairs; {} files were given",
        args.runs.len()
    );
    let runs = args
        .runs
        .iter()
        .map(|path| read_stage(path, args.bench, args.before_repair))
        .collect::<Result<Vec<_>, _>>()?;
    let pairs: Vec<(&Run, &Run)> = runs.chunks(2).map(|p| (&p[0], &p[1])).collect();
    let label = table_label(args.bench, args.before_repair);
    let mut table = if let [(before, after)] = pairs[..] {
        change_table(&label, before, after)?
    } else {
        let labels = if args.labels.is_empty() {
            (1..=pairs.len()).map(|p| format!("pair {p}")).collect()
        } else {
            args.labels.clone()
        };
        pairs_change_table(&label, &pairs, &labels)?
    };
    let _ = writeln!(table);
    for (p, files) in args.runs.chunks(2).enumerate() {
        let lead = if pairs.len() > 1 {
            format!("Pair {}: before", p + 1)
        } else {
            "Before".to_string()
        };
        let _ = writeln!(
            table,
            "{lead}: `{}`; after: `{}`.",
            files[0].display(),
            files[1].display()
        );
    }
    print_and_write(&table, args.out.as_deref())
}
