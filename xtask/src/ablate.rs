//! `cargo xtask ablate`: the sampler ablation that chooses the planner's default settings
//! (ODE or SDE, solver, steps, drift form, inpainting, the projection's derivative tracking β),
//! measured on a validation split whose tasks are in neither the training nor the test set.
//! The rows, the grid and the rule are `xflowmp_bench::ablation`'s.

use std::path::{Path, PathBuf};

use anyhow::Context;
use xflowmp::SamplerSettings;
use xflowmp_bench::ablation::{
    adopt_settings, compared_candidates, decide, decision_markdown, grid, markdown, measure_rows,
    sampler_label, seed_mean_rows, single_base, single_rows, MeasuredOn, Row, RowLists, Subject,
};
use xflowmp_bench::splits::{train_groups, validation_groups};
use xflowmp_bench::{
    file_label, load_planner, shipped_weights, workspace_root, write_atomic, Bench,
};
use xflowmp_bridge::Method;
use xflowmp_data::TaskGroup;
use xflowmp_integrate::TimeGrid;

use crate::args::{
    bench_parser, parse_guidance, parse_projection_space, parse_solver, parse_time_grid,
    GuidanceArg,
};

/// Options of `ablate`.
#[derive(Debug, clap::Args)]
pub struct AblateArgs {
    /// Benchmark (validation splits: [`validation_groups`]; LASA's needs a validation model).
    #[arg(long, value_parser = bench_parser(), default_value = "rpm")]
    pub bench: Bench,
    /// Method whose shipped weights are ablated.
    #[arg(long, default_value = "xflowmp")]
    pub method: Method,
    /// Weights file (default: the shipped weights of the method).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Validation tasks.
    #[arg(long, default_value_t = 10)]
    pub tasks: usize,
    /// Samples per task.
    #[arg(long, default_value_t = 25)]
    pub n: usize,
    /// Write the table to docs/ablation-<bench>-<method>.md (else only print it).
    #[arg(long)]
    pub write: bool,
    /// Record the best row's settings in the weights file (`xflowmp.sampler`), so the planner
    /// and the xtask use them by default.
    #[arg(long)]
    pub adopt: bool,
    /// With `--adopt`: record the choice in this weights file instead of the measured one. LASA's
    /// validation split measures a model trained without it (`train --validation-model`); the
    /// shipped model, of the same method and layout, receives the settings.
    #[arg(long, requires = "adopt")]
    pub adopt_into: Option<PathBuf>,
    /// Evaluate one row only, the settings recorded in the weights file (else the planner's
    /// defaults): compares weights files (order k, σ, steps) on the validation split.
    #[arg(long)]
    pub single: bool,
    /// With `--single`: one row per repair weight `w` (`SamplerSettings::repair_weight`), e.g.
    /// `1e-2,1e-3,1e-4`.
    #[arg(long, value_delimiter = ',')]
    pub repair_weight: Vec<f64>,
    /// With `--single`: one row per projection tracking weight β
    /// (`SamplerSettings::derivative_tracking`), e.g. `0,0.1,1` (with `--repair-weight`, one
    /// row per pair). With the full grid: one value, the β of every solver row (default: the
    /// planner's, 1; LASA's projection needs its own, far smaller, β), the grid's own β rows
    /// aside.
    #[arg(long, value_delimiter = ',')]
    pub tracking: Vec<f64>,
    /// With `--single`: one row per prior scale τ (`SamplerSettings::prior_scale`: the sampler
    /// starts from `N(0, τ² I)`), e.g. `1,0.8,0.6` (with `--tracking` or `--repair-weight`, one
    /// row per combination).
    #[arg(long, value_delimiter = ',', requires = "single")]
    pub prior_scale: Vec<f64>,
    /// With `--single`: one row per guidance setting (`SamplerSettings::guidance`),
    /// `;`-separated, each `off` or JSON as `sample --guidance`, e.g.
    /// `'off;{"start":0.5,"strength":1,"clearance":0.03,"smoothing":12,"iterations":6}'` (with
    /// the other lists, one row per combination). Guided rows must also keep their mean TJ
    /// before repair within [`GUIDED_SMOOTHNESS_GUARD`] × the experts'.
    #[arg(long, value_delimiter = ';', value_parser = parse_guidance, requires = "single")]
    pub guidance: Vec<GuidanceArg>,
    /// With `--single`: one row per projection space (`SamplerSettings::projection_space`),
    /// e.g. `grid,spline` (spline models only; with the other lists, one row per combination).
    #[arg(long, value_delimiter = ',', value_parser = parse_projection_space, requires = "single")]
    pub projection_space: Vec<xflowmp::ProjectionSpace>,
    /// With `--single`: this solver (JSON, as `sample --solver`) instead of the recorded one,
    /// with the probability-flow drift for an ODE solver and the SDE drift for a stochastic one.
    #[arg(long)]
    pub solver: Option<String>,
    /// With `--single`: this time grid (JSON, as `sample --time-grid`).
    #[arg(long, value_parser = parse_time_grid)]
    pub time_grid: Option<TimeGrid>,
    /// Tasks to evaluate on: `validation` (unseen tasks, the default) or `train` (tasks of
    /// the training split, see [`train_groups`], with their training experts as the MMD
    /// reference). The gap between the two separates underfitting from a failure to generalise
    /// to new tasks.
    #[arg(long, value_enum, default_value = "validation")]
    pub split: Split,
    /// Decide (and with `--write` / `--adopt`, write or adopt) from the rows an earlier run
    /// stored (its `target/verify/ablation-<bench>-<method>.json`) instead of measuring them
    /// again, e.g. after the rule changed. `--bench`, `--weights`, `--tasks`, `--n` and
    /// `--split` must be the stored run's: the tasks are rebuilt for the experts' TJ the rule
    /// needs, and a different task count is refused, as is another `--n` where the rows record
    /// theirs. Rows stored by older versions of this command lack the
    /// network passes; they are counted from each row's settings
    /// ([`xflowmp::Planner::evaluates_score`]). Several files, comma-separated, one per
    /// training seed (the same grid measured on each seed's model, rows in the same order):
    /// each row is then the mean over the files, task by task ([`mean_over_seeds`]), so the
    /// rule chooses one sampler over seeds ([`seed_mean_rows`]); `--adopt` records it in
    /// `--weights`.
    #[arg(long, value_delimiter = ',', conflicts_with_all = ["single", "solver", "time_grid", "tracking", "repair_weight", "prior_scale"])]
    pub from_json: Vec<PathBuf>,
    /// Choose among trained models (training lengths, σ, k, …) instead of samplers, from rows
    /// measured earlier with `--single` on the same tasks and stored (copy each run's
    /// `target/verify/ablation-<bench>-<method>.json` away): `LABEL=seed0.json,seed1.json,…`,
    /// once per candidate, one file per training seed. A candidate's row is the mean over its
    /// seeds, task by task ([`mean_over_seeds`]), and the rule ([`rule_stages`]) decides among the
    /// candidates as among samplers. Give every candidate the same seeds, so that the rows
    /// differ by the model alone. `--tasks`, `--n` and `--split` must be the stored runs';
    /// `--write` writes docs/comparison-<bench>-<method>.md.
    #[arg(long, conflicts_with_all = ["single", "solver", "time_grid", "tracking", "repair_weight", "prior_scale", "from_json", "adopt"])]
    pub compare: Vec<String>,
    /// Store the rows in this file as each is measured (the format of
    /// `target/verify/ablation-<bench>-<method>.json`, so `--from-json` reads it) and, when it
    /// already holds rows of this grid, measure only the rows after them: a grid longer than
    /// one sitting (LASA's is ≈ 1.5 h on one core) survives an interruption. The stored rows
    /// must be the first rows of the grid asked for (labels and settings, in order), measured
    /// on the same weights (SHA-256), split, tasks and samples ([`resumed_rows`]); else the run
    /// stops before measuring anything. Two grids run at once need one file each.
    #[arg(long, conflicts_with_all = ["from_json", "compare"])]
    pub rows_file: Option<PathBuf>,
}

/// Which tasks `ablate` evaluates on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Split {
    /// Tasks drawn with seed 1 ([`validation_groups`]): in neither the training nor the test
    /// set.
    Validation,
    /// Tasks of the training split (seen in training; [`train_groups`]).
    Train,
}

impl From<Split> for xflowmp_bench::splits::Split {
    fn from(split: Split) -> Self {
        match split {
            Split::Validation => Self::Validation,
            Split::Train => Self::Train,
        }
    }
}

pub fn run(args: AblateArgs) -> anyhow::Result<()> {
    let weights = args
        .weights
        .clone()
        .unwrap_or_else(|| shipped_weights(args.bench, args.method));
    anyhow::ensure!(
        args.split == Split::Validation || args.bench == Bench::Lasa || !(args.write || args.adopt),
        "--write and --adopt choose the planner's defaults, which must be measured on the \
         validation split, not on training tasks (only LASA may choose on its training tasks: \
         its validation split measures models trained without it, not the shipped ones)"
    );
    anyhow::ensure!(
        args.single || (args.solver.is_none() && args.time_grid.is_none()),
        "--solver and --time-grid choose the row of --single; the full grid has its own rows"
    );
    let groups = match args.split {
        Split::Validation => validation_groups(args.bench, args.tasks, &weights)?,
        Split::Train => train_groups(args.bench, args.tasks)?,
    };
    let mut planner = load_planner(args.bench, &weights, Some(&SamplerSettings::default()))?;
    if !args.from_json.is_empty() {
        let rows = seed_mean_rows(&args.from_json, &mut planner, groups.len(), args.n)?;
        let seeds = args.from_json.len();
        return finish(&args, &weights, &planner, &groups, rows, seeds);
    }
    if !args.compare.is_empty() {
        let (rows, seeds) = compared_candidates(&args.compare, &mut planner, groups.len(), args.n)?;
        return finish(&args, &weights, &planner, &groups, rows, seeds);
    }
    let threads = rayon::current_num_threads();
    let measured_on = MeasuredOn::new(&weights, args.split.into())?;
    let to_run = rows_to_run(&args, &weights, planner.bridge().has_score())?;
    let rows = measure_rows(
        &mut planner,
        &groups,
        args.n,
        threads,
        to_run,
        &measured_on,
        args.rows_file.as_deref(),
        |progress| eprintln!("{progress}"),
    )?;
    finish(&args, &weights, &planner, &groups, rows, 1)
}

/// The rows the options ask for: `--single`'s (the recorded settings, else the defaults, with
/// `--solver` and `--time-grid`, crossed with the listed values), else the full grid at one β.
fn rows_to_run(
    args: &AblateArgs,
    weights: &Path,
    has_score: bool,
) -> anyhow::Result<Vec<(String, SamplerSettings)>> {
    if !args.single {
        anyhow::ensure!(
            args.tracking.len() <= 1 && args.repair_weight.is_empty(),
            "the full grid takes one --tracking value (its rows' β) and no --repair-weight; \
             one row per value is --single's"
        );
        let beta = args
            .tracking
            .first()
            .copied()
            .unwrap_or(SamplerSettings::default().derivative_tracking);
        return Ok(grid(has_score, beta));
    }
    let solver = match &args.solver {
        Some(j) => Some((parse_solver(j)?, j.as_str())),
        None => None,
    };
    let (label, settings) = single_base(weights, solver, args.time_grid)?;
    Ok(single_rows(&row_lists(args), &settings, &label))
}

/// The lists `--single` crosses.
fn row_lists(args: &AblateArgs) -> RowLists {
    RowLists {
        repair_weight: args.repair_weight.clone(),
        tracking: args.tracking.clone(),
        prior_scale: args.prior_scale.clone(),
        guidance: args.guidance.iter().map(|g| g.0).collect(),
        projection_space: args.projection_space.clone(),
    }
}

/// Stores `rows`, chooses the best, prints the table and, as asked, writes it and adopts the
/// choice.
fn finish(
    args: &AblateArgs,
    weights: &Path,
    planner: &xflowmp::Planner,
    groups: &[TaskGroup],
    rows: Vec<Row>,
    seeds: usize,
) -> anyhow::Result<()> {
    let kind = if args.compare.is_empty() {
        "ablation"
    } else {
        "comparison"
    };
    let name = format!("{kind}-{}-{}", args.bench.key(), args.method.key());
    let json = workspace_root().join(format!("target/verify/{name}.json"));
    std::fs::create_dir_all(json.parent().context("no folder")?)?;
    write_atomic(&json, serde_json::to_string_pretty(&rows)?.as_bytes())?;
    let decision = decide(&rows, groups, args.n, seeds)?;
    let subject = if args.compare.is_empty() {
        Subject::Samplers {
            weights: file_label(weights),
            seeds,
            adopted_into: args.adopt_into.as_deref().map(file_label),
        }
    } else {
        Subject::Models {
            sampler: sampler_label(&rows[0].settings)?,
        }
    };
    let mut md = markdown(
        args.bench,
        args.split.into(),
        &subject,
        &rows,
        groups.len(),
        args.n,
        &producing_command(args),
    );
    md.push_str(&decision_markdown(&rows, &decision));
    let best = &rows[decision.best];
    if args.adopt {
        let target = args.adopt_into.as_deref().unwrap_or(weights);
        adopt_settings(planner, weights, target, &best.settings)?;
        eprintln!("adopted '{}' → {}", best.label, target.display());
    }
    println!("{md}");
    if args.write {
        let path = workspace_root().join(format!("docs/{name}.md"));
        write_atomic(&path, md.as_bytes())?;
        eprintln!("table → {}", path.display());
    }
    Ok(())
}

/// The `ablate` invocation that produced a table, by its mode flags (values elided): the
/// table says whether its rows were measured, read back (`--from-json`) or compared, and
/// whether it was written to `docs/`.
fn producing_command(args: &AblateArgs) -> String {
    let mode = if !args.compare.is_empty() {
        " --compare …"
    } else if !args.from_json.is_empty() {
        " --from-json …"
    } else if args.single {
        " --single"
    } else {
        ""
    };
    let write = if args.write { " --write" } else { "" };
    format!("cargo xtask ablate{mode}{write}")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `ablate`'s options parsed from a command line, as clap gives them to `run`.
    #[test]
    fn the_table_names_the_mode_it_was_made_in() {
        let command = |argv: &[&str]| producing_command(&parse_ablate(argv).unwrap());
        assert_eq!(command(&["ablate"]), "cargo xtask ablate");
        assert_eq!(
            command(&["ablate", "--write"]),
            "cargo xtask ablate --write"
        );
        assert_eq!(
            command(&["ablate", "--single", "--tracking", "0,1"]),
            "cargo xtask ablate --single"
        );
        // A decision read back from stored rows that writes nothing says so (such a table once
        // claimed `--write`).
        assert_eq!(
            command(&["ablate", "--from-json", "a.json,b.json"]),
            "cargo xtask ablate --from-json …"
        );
        assert_eq!(
            command(&["ablate", "--from-json", "a.json", "--write"]),
            "cargo xtask ablate --from-json … --write"
        );
        assert_eq!(
            command(&["ablate", "--compare", "a=s0.json", "--write"]),
            "cargo xtask ablate --compare … --write"
        );
    }

    fn parse_ablate(argv: &[&str]) -> Result<AblateArgs, clap::Error> {
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            args: AblateArgs,
        }
        use clap::Parser;
        Cli::try_parse_from(argv.iter().copied()).map(|cli| cli.args)
    }

    #[test]
    fn the_lists_of_the_command_line_are_the_rows_lists() {
        let args = parse_ablate(&[
            "ablate",
            "--single",
            "--tracking",
            "0,0.001",
            "--prior-scale",
            "1,0.7",
        ])
        .unwrap();
        assert_eq!(
            row_lists(&args),
            RowLists {
                tracking: vec![0.0, 0.001],
                prior_scale: vec![1.0, 0.7],
                ..RowLists::default()
            }
        );
        assert_eq!(
            row_lists(&parse_ablate(&["ablate", "--single"]).unwrap()),
            RowLists::default()
        );
        // A prior scale is a --single row, not part of the full grid or a stored run.
        assert!(parse_ablate(&["ablate", "--prior-scale", "0.5"]).is_err());
        assert!(
            parse_ablate(&["ablate", "--from-json", "a.json", "--prior-scale", "0.5"]).is_err()
        );
        // --from-json takes a comma-separated list.
        let args = parse_ablate(&["ablate", "--from-json", "a.json,b.json"]).unwrap();
        assert_eq!(args.from_json.len(), 2);
    }
}
