//! `cargo xtask fuzz`: seeded mutations of real inputs fed to the project's loaders
//! (`xflowmp_bench::fuzz`: the targets, their corpora and mutations).
//!
//! In the default mode the inputs run in a worker process (this binary, with the hidden
//! `--worker` flag) with a watchdog (`--timeout-s`) and an allocation cap: the counting global
//! allocator refuses any single allocation over [`ALLOC_CAP`] (1 GiB) while a worker fuzzes. A
//! refused allocation or a timeout ends the worker; the parent records it against the input and
//! starts a new worker at the next input. The counts are printed as a table and, with `--json`,
//! as JSON.

use std::path::PathBuf;

use anyhow::Context;
use xflowmp_bench::fuzz::{supervise, worker, CappedAlloc, Corpus, Target, ALLOC_CAP};

#[global_allocator]
static GLOBAL: CappedAlloc = CappedAlloc;

/// The parser of a `--target` value: one of [`Target::ALL`]'s names.
fn target_parser() -> impl clap::builder::TypedValueParser<Value = Target> {
    use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
    PossibleValuesParser::new(Target::ALL.map(|t| PossibleValue::new(t.key()).help(t.loader())))
        .map(|key| {
            Target::ALL
                .into_iter()
                .find(|t| t.key() == key)
                .unwrap_or(Target::Weights)
        })
}

/// Options of `fuzz`.
#[derive(Debug, clap::Args)]
pub struct FuzzArgs {
    /// The loader (default: all six, `--inputs` each).
    #[arg(long, value_parser = target_parser())]
    pub target: Option<Target>,
    /// Mutated inputs per target.
    #[arg(long, default_value_t = 1000)]
    pub inputs: u64,
    /// Seed of the mutations.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Time limit of one input, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub timeout_s: f64,
    /// Also print the counts as JSON.
    #[arg(long)]
    pub json: bool,
    /// Internal: run inputs `[from, to)` of `--target` in this process and report each.
    #[arg(long, hide = true)]
    pub worker: bool,
    /// Internal: first input of a worker.
    #[arg(long, hide = true, default_value_t = 0)]
    pub from: u64,
    /// Write input `--from` of `--target` to this file and stop (to reproduce a finding).
    #[arg(long)]
    pub dump: Option<PathBuf>,
}

pub fn run(args: FuzzArgs) -> anyhow::Result<()> {
    if args.worker {
        let target = args.target.context("--worker needs --target")?;
        return Ok(worker(
            target,
            args.seed,
            args.from,
            args.inputs,
            args.timeout_s,
        )?);
    }
    if let Some(path) = &args.dump {
        let target = args.target.context("--dump needs --target")?;
        let bytes = Corpus::new(target)?.input(args.seed, args.from);
        std::fs::write(path, &bytes)?;
        eprintln!(
            "input {} of {} → {}",
            args.from,
            target.key(),
            path.display()
        );
        return Ok(());
    }
    anyhow::ensure!(
        args.timeout_s.is_finite() && args.timeout_s > 0.0,
        "--timeout-s {} must be positive",
        args.timeout_s
    );
    let targets: Vec<Target> = match args.target {
        Some(t) => vec![t],
        None => Target::ALL.to_vec(),
    };
    let mut all = Vec::new();
    println!(
        "{:<11} {:>9} {:>9} {:>9} {:>7} {:>8} {:>8} {:>7} {:>8}",
        "target", "inputs", "ok", "errors", "panics", "timeouts", "over-cap", "crashes", "seconds"
    );
    for t in targets {
        let exe = std::env::current_exe()?;
        let c = supervise(t, args.inputs, args.timeout_s, |from| {
            let mut worker = std::process::Command::new(&exe);
            worker
                .args(["fuzz", "--worker", "--target", t.key()])
                .args(["--inputs", &args.inputs.to_string()])
                .args(["--seed", &args.seed.to_string()])
                .args(["--from", &from.to_string()])
                .args(["--timeout-s", &args.timeout_s.to_string()]);
            worker
        })?;
        println!(
            "{:<11} {:>9} {:>9} {:>9} {:>7} {:>8} {:>8} {:>7} {:>8.1}",
            t.key(),
            c.inputs,
            c.ok,
            c.errors,
            c.panics,
            c.timeouts,
            c.over_cap,
            c.crashes,
            c.seconds
        );
        for m in &c.panic_messages {
            println!("    {m}");
        }
        all.push((t.key(), c));
    }
    if args.json {
        let map: serde_json::Map<String, serde_json::Value> = all
            .iter()
            .map(|(k, c)| Ok(((*k).to_string(), serde_json::to_value(c)?)))
            .collect::<anyhow::Result<_>>()?;
        println!("{}", serde_json::to_string_pretty(&map)?);
    }
    let bad: u64 = all
        .iter()
        .map(|(_, c)| c.panics + c.timeouts + c.over_cap + c.crashes)
        .sum();
    anyhow::ensure!(
        bad == 0,
        "{bad} inputs panicked, hung, crashed or asked for over {} bytes",
        ALLOC_CAP
    );
    Ok(())
}
