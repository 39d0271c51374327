//! `cargo xtask verify`: the evaluation protocol of design §9 on the held-out test tasks, for every
//! method whose weights exist, written to `target/verify/results.json` and `docs/results.md`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Context;
use xflowmp_bench::figures::draw_figures;
use xflowmp_bench::protocol::{class_references, evaluate_planner, MethodResult, Unguided};
use xflowmp_bench::report::{expert_reference, results_markdown};
use xflowmp_bench::sampler::describe_settings;
use xflowmp_bench::training::{train, TrainOptions};
use xflowmp_bench::{load_planner, shipped_weights, workspace_root, write_atomic, Bench};
use xflowmp_bridge::Method;

use crate::args::{bench_parser, SamplerArgs};

/// Options of `verify`.
#[derive(Debug, clap::Args)]
pub struct VerifyArgs {
    /// Benchmarks (default: all three). docs/results.md is written only by a run of all three;
    /// a run of some writes its table to target/verify/results.md.
    #[arg(long, value_parser = bench_parser())]
    pub bench: Vec<Bench>,
    /// Test tasks per benchmark (default: every held-out test task: RobotPointMass 20, LASA 30,
    /// Kinova 12). Ten tasks could not tell most methods apart (FM's lead over XFlowMP on
    /// RobotPointMass was once a tie over 10 tasks and significant over 20).
    #[arg(long)]
    pub tasks: Option<usize>,
    /// Samples per task.
    #[arg(long, default_value_t = 25)]
    pub n: usize,
    /// Fewer tasks (3) and samples (8), for a smoke run; results are not written to docs/.
    #[arg(long)]
    pub quick: bool,
    /// Train every selected method afresh (`cargo xtask train` with its defaults) into the
    /// shipped weights' place before evaluating.
    #[arg(long)]
    pub retrain: bool,
    /// Steps per method for `--retrain`.
    #[arg(long, default_value_t = 4000)]
    pub retrain_steps: u64,
    /// Methods (default: all four).
    #[arg(long)]
    pub method: Vec<Method>,
    /// Folder of `<bench>-<method>.safetensors` files to evaluate instead of the shipped
    /// `fixtures/weights/` (your own training runs, other seeds). The table then goes to
    /// target/verify/results.md, and docs/ and its figures are left alone.
    #[arg(long, conflicts_with = "retrain")]
    pub weights_dir: Option<PathBuf>,
    #[command(flatten)]
    pub sampler: SamplerArgs,
}

impl VerifyArgs {
    /// The weights file `verify` evaluates for `bench` and `method`.
    fn weights(&self, bench: Bench, method: Method) -> PathBuf {
        match &self.weights_dir {
            Some(dir) => dir.join(format!("{}-{}.safetensors", bench.key(), method.key())),
            None => shipped_weights(bench, method),
        }
    }
}

pub fn run(args: VerifyArgs) -> anyhow::Result<()> {
    let (tasks, n) = if args.quick {
        (Some(3), 8)
    } else {
        (args.tasks, args.n)
    };
    let benches = if args.bench.is_empty() {
        Bench::ALL.to_vec()
    } else {
        args.bench.clone()
    };
    let threads = rayon::current_num_threads();
    let mut results: BTreeMap<&str, BTreeMap<&str, MethodResult>> = BTreeMap::new();
    let mut references: BTreeMap<&str, String> = BTreeMap::new();
    let mut samplers: BTreeMap<&str, String> = BTreeMap::new();
    let mut missing = Vec::new();
    for bench in benches {
        let wanted = if args.method.is_empty() {
            Method::ALL.to_vec()
        } else {
            args.method.clone()
        };
        if args.retrain {
            for &method in &wanted {
                eprintln!("retraining {} on {}", method.key(), bench.key());
                train(
                    &TrainOptions::defaults(bench, method, args.retrain_steps),
                    |line| eprintln!("{line}"),
                )?;
            }
        }
        let methods: Vec<Method> = wanted
            .into_iter()
            .filter(|m| {
                let ok = args.weights(bench, *m).exists();
                if !ok {
                    missing.push(format!("{}-{}", bench.key(), m.key()));
                }
                ok
            })
            .collect();
        if methods.is_empty() {
            continue;
        }
        let data = bench.dataset(false)?;
        let mut groups = data.test.by_task();
        if let Some(tasks) = tasks {
            groups.truncate(tasks);
        }
        if bench == Bench::Lasa {
            // One test demonstration per task is too few for an MMD reference: compare with all
            // demonstrations of the task's shape (train and test), as the issue asks.
            class_references(&[&data.train, &data.test], &mut groups)?;
        }
        let groups = &groups[..];
        references.insert(bench.key(), expert_reference(groups)?);
        let (settings, source) = protocol_settings(&args, bench)?;
        samplers.insert(bench.key(), describe_settings(&settings, &source)?);
        for method in methods {
            let r = load_planner(bench, &args.weights(bench, method), Some(&settings))
                .map_err(anyhow::Error::from)
                .and_then(|mut planner| {
                    evaluate(
                        &mut planner,
                        bench,
                        method,
                        groups,
                        n,
                        threads,
                        !args.quick && args.weights_dir.is_none(),
                    )
                })
                .with_context(|| format!("verifying {} on {}", method, bench.key()))?;
            eprintln!("{}", r.summary(bench.key(), method.key()));
            results
                .entry(bench.key())
                .or_default()
                .insert(method.key(), r);
        }
    }
    for m in &missing {
        eprintln!("no weights for {m}: not evaluated (train them with cargo xtask train)");
    }
    let out = workspace_root().join("target/verify/results.json");
    std::fs::create_dir_all(out.parent().context("results path has no folder")?)?;
    write_atomic(&out, serde_json::to_string_pretty(&results)?.as_bytes())?;
    eprintln!("results → {}", out.display());
    if !args.quick {
        let weights_note = match &args.weights_dir {
            Some(dir) => format!("; weights from `{}`", dir.display()),
            None => String::new(),
        };
        // docs/results.md is the record of a whole run; a run of some benchmarks only must not
        // replace it with a table that lacks the others.
        let all = results.len() == Bench::ALL.len() && args.weights_dir.is_none();
        let md = workspace_root().join(if all {
            "docs/results.md"
        } else {
            "target/verify/results.md"
        });
        write_atomic(
            &md,
            results_markdown(
                &results,
                &references,
                &samplers,
                &missing,
                n,
                threads,
                &weights_note,
            )
            .as_bytes(),
        )?;
        eprintln!("table → {}", md.display());
    }
    Ok(())
}

/// The sampler every method of `bench` gets ([`xflowmp_bench::protocol_settings`]): the
/// settings recorded in the benchmark's XFlowMP weights, those of `--weights-dir` when they
/// record any, else the shipped ones; else the planner's defaults. Then the command line's
/// options, each replacing one field. Returns the settings and where they came from.
fn protocol_settings(
    args: &VerifyArgs,
    bench: Bench,
) -> anyhow::Result<(xflowmp::SamplerSettings, String)> {
    let candidates = [
        args.weights(bench, Method::XFlowMp),
        shipped_weights(bench, Method::XFlowMp),
    ];
    Ok(xflowmp_bench::protocol_settings(
        &candidates,
        &args.sampler.overrides()?,
    )?)
}

fn evaluate(
    planner: &mut xflowmp::Planner,
    bench: Bench,
    method: Method,
    groups: &[xflowmp_data::TaskGroup],
    n: usize,
    threads: usize,
    figures: bool,
) -> anyhow::Result<MethodResult> {
    if figures {
        let dir = workspace_root().join("docs/img");
        draw_figures(planner, bench, method, groups, &dir)?;
    }
    let evaluation = evaluate_planner(planner, groups, n, threads, Unguided::Compare)?;
    for w in &evaluation.warnings {
        eprintln!("warning: {w}");
    }
    Ok(evaluation.result)
}

#[cfg(test)]
mod tests {
    use super::*;
    use xflowmp_bench::sampler::first_recorded_settings;

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        verify: VerifyArgs,
    }

    #[test]
    fn every_method_gets_the_sampler_recorded_for_xflowmp_unless_told_otherwise() {
        use clap::Parser;
        use xflowmp_integrate::SolverConfig;
        let parse = |extra: &[&str]| {
            let mut argv = vec!["verify"];
            argv.extend_from_slice(extra);
            Cli::try_parse_from(argv).unwrap().verify
        };
        // The shipped RobotPointMass XFlowMP records the ablation's choice.
        let model =
            xflowmp_nets::Model::load(&shipped_weights(Bench::Rpm, Method::XFlowMp)).unwrap();
        let recorded = xflowmp::recorded_settings(&model).unwrap().unwrap();
        let (settings, source) = protocol_settings(&parse(&[]), Bench::Rpm).unwrap();
        assert_eq!(settings, recorded);
        assert!(source.contains("rpm-xflowmp.safetensors"), "{source}");
        // A solver on the command line replaces the recorded solver and nothing else.
        let (cli, source) = protocol_settings(
            &parse(&["--solver", r#"{"solver":"heun","steps":7}"#]),
            Bench::Rpm,
        )
        .unwrap();
        assert_ne!(recorded.solver, SolverConfig::Heun { steps: 7 });
        assert_eq!(cli.solver, SolverConfig::Heun { steps: 7 });
        assert_eq!(
            cli,
            xflowmp::SamplerSettings {
                solver: SolverConfig::Heun { steps: 7 },
                form: xflowmp::DriftForm::ProbabilityFlow,
                ..recorded.clone()
            }
        );
        assert!(source.contains("command line"), "{source}");
        // LASA records β = 0.001; a stochastic solver named on the command line keeps it and
        // takes the SDE form.
        let lasa =
            xflowmp_nets::Model::load(&shipped_weights(Bench::Lasa, Method::XFlowMp)).unwrap();
        let lasa_recorded = xflowmp::recorded_settings(&lasa).unwrap().unwrap();
        assert_ne!(
            lasa_recorded.derivative_tracking,
            xflowmp::SamplerSettings::default().derivative_tracking
        );
        let (lasa_cli, _) = protocol_settings(
            &parse(&["--solver", r#"{"solver":"euler_maruyama","steps":9}"#]),
            Bench::Lasa,
        )
        .unwrap();
        assert_eq!(
            lasa_cli.derivative_tracking,
            lasa_recorded.derivative_tracking
        );
        assert_eq!(lasa_cli.form, xflowmp::DriftForm::Sde);
        // A form alone keeps the recorded solver (RobotPointMass's RK4, which Algorithm 1 takes).
        let (formed, _) =
            protocol_settings(&parse(&["--form", "paper_algorithm1"]), Bench::Rpm).unwrap();
        assert_eq!(formed.form, xflowmp::DriftForm::PaperAlgorithm1);
        assert_eq!(formed.solver, recorded.solver);
        let (tracked, source) =
            protocol_settings(&parse(&["--tracking", "0.25"]), Bench::Rpm).unwrap();
        assert_eq!(tracked.derivative_tracking, 0.25);
        assert_eq!(tracked.solver, recorded.solver);
        assert!(source.contains("overrides"), "{source}");
        // A weights folder without an XFlowMP record: the shipped record still applies.
        let empty = std::env::temp_dir().join("xflowmp-verify-no-weights");
        let (from_shipped, _) = protocol_settings(
            &parse(&["--weights-dir", empty.to_str().unwrap()]),
            Bench::Rpm,
        )
        .unwrap();
        assert_eq!(from_shipped, recorded);
        // No file records any: the defaults (the caller says so).
        assert!(first_recorded_settings(&[empty.join("none.safetensors")])
            .unwrap()
            .is_none());
        let line = describe_settings(&settings, &source).unwrap();
        let solver = serde_json::to_string(&recorded.solver).unwrap();
        assert!(line.starts_with(&format!("`{solver}`")), "{line}");
        let inpainted = xflowmp::SamplerSettings {
            inpaint: true,
            ..recorded.clone()
        };
        let line = describe_settings(&inpainted, &source).unwrap();
        assert!(line.contains("inpainted"), "{line}");
        assert!(!describe_settings(&xflowmp::SamplerSettings::default(), "")
            .unwrap()
            .contains("inpainted"));
    }

    #[test]
    fn a_weights_folder_replaces_the_shipped_files_and_excludes_retraining() {
        use clap::Parser;
        let shipped = Cli::try_parse_from(["verify"]).unwrap().verify;
        assert_eq!(
            shipped.weights(Bench::Lasa, Method::Si),
            shipped_weights(Bench::Lasa, Method::Si)
        );
        let own = Cli::try_parse_from(["verify", "--weights-dir", "runs/seed1"])
            .unwrap()
            .verify;
        assert_eq!(
            own.weights(Bench::Rpm, Method::XFlowMp),
            PathBuf::from("runs/seed1/rpm-xflowmp.safetensors")
        );
        assert!(Cli::try_parse_from(["verify", "--weights-dir", "d", "--retrain"]).is_err());
    }
}
