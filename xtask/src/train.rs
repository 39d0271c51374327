//! `cargo xtask train`: trains the field (and score) networks of one method on one benchmark
//! (`xflowmp_bench::training`).

use std::path::PathBuf;

use anyhow::Context;
use xflowmp_bench::training::{parse_space, train, TrainOptions};
use xflowmp_bench::Bench;
use xflowmp_bridge::{Coupling, CouplingScope, Method};
use xflowmp_motion::MotionSpace;
use xflowmp_nets::{ArchPreset, GuideSpace};

use crate::args::bench_parser;

/// Options of `train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// Benchmark.
    #[arg(long, value_parser = bench_parser(), default_value = "rpm")]
    pub bench: Bench,
    /// Method: fm, otcfm, si or xflowmp.
    #[arg(long, default_value = "xflowmp")]
    pub method: Method,
    /// Total optimiser steps (a resumed run continues to this count).
    #[arg(long, default_value_t = 3000)]
    pub steps: u64,
    /// Minibatch size.
    #[arg(long, default_value_t = 32)]
    pub batch: usize,
    /// Architecture preset: tiny, default, large, deep or compact (default: the benchmark's, see
    /// `Bench::default_preset`).
    #[arg(long)]
    pub preset: Option<ArchPreset>,
    /// XFlowMP's σ (ignored by the baselines). The design's default (the paper's) is 1.0; 0.1 is what the shipped
    /// weights use: at σ = 1 the Brownian-bridge term σ̇_s ε of the drift target has variance
    /// ≈ 4.8 σ² per element averaged over s and dominated the field loss (batch means 1.6–11 at
    /// 9000 steps); σ = 0.1 reached in 2000 steps the raw-sample TJ that σ = 1 had at 9000.
    #[arg(long, default_value_t = 0.1)]
    pub sigma: f64,
    /// XFlowMP's interpolant order k (ignored by the baselines). The paper's is 3
    /// (`xflowmp_bridge::XFLOWMP_DEFAULT_ORDER`); 1 is what the shipped weights use: at 20000
    /// RobotPointMass steps it had validation MMD 0.837 against k = 3's 0.912 (raw 0.994
    /// against 1.093; `docs/decisions/2026-12-13-xflowmp-order.md`), and its linear position
    /// path is exact for a fixed-step Euler step where order 3's is stiff near s = 1.
    #[arg(long, default_value_t = 1)]
    pub order: u8,
    /// Seed of initialisation and batches.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Continue from the checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// With `--resume`: continue from this checkpoint (e.g. a `--snapshot-at` copy of another
    /// run) instead of the run's own; checkpoints and loss log are then written under this
    /// run's name. So one prefix trains several lengths: the run to 20000 steps cooled down
    /// from 15000 keeps a snapshot at 15000, and `--resume --resume-from SNAPSHOT --steps 25000
    /// --lr-cooldown-from 20000 --tag …` branches the 25000-step model from it, bit for bit the
    /// run that never stopped.
    #[arg(long, requires = "resume")]
    pub resume_from: Option<PathBuf>,
    /// Also keep the checkpoint as it stands after this many steps, as
    /// `<run>.step<N>.ckpt.safetensors` beside the run's checkpoint (with its loss log), for
    /// `--resume-from`.
    #[arg(long)]
    pub snapshot_at: Option<u64>,
    /// Use the small smoke-test dataset.
    #[arg(long)]
    pub quick: bool,
    /// LASA only: train on the validation split's training set (demos 0–4 of each shape;
    /// `LasaConfig::validation`), for settings that need a model which has not seen the
    /// validation demonstrations, such as the training length (`ablate --bench lasa --weights
    /// …`). Default output `target/xflowmp-train/lasa-<method>[-<tag>]-validation.safetensors`.
    #[arg(long)]
    pub validation_model: bool,
    /// Where to write the EMA weights (default: fixtures/weights/<bench>-<method>.safetensors).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Name suffix of the checkpoint, to keep experiments apart
    /// (`target/xflowmp-train/<bench>-<method>[-<tag>].ckpt.safetensors`).
    #[arg(long)]
    pub tag: Option<String>,
    /// What the field network outputs: `data` (x̂1, mapped to the drift; see
    /// `xflowmp_bridge::prediction`) or `velocity` (the drift itself).
    #[arg(long, default_value = "velocity")]
    pub param: String,
    /// Override the method's coupling, as JSON: '{"kind":"independent"}', '{"kind":"exact_ot"}'
    /// or '{"kind":"sinkhorn","reg":0.02}' (default: the method's, design §3).
    #[arg(long)]
    pub coupling: Option<String>,
    /// Which rows the coupling may pair: `batch` (any, as torchcfm does) or `task` (only motions
    /// of the same task, so the training noise given a task stays N(0, I); see
    /// `xflowmp_bridge::CouplingScope`). Default: the method's (XFlowMP `task`, baselines
    /// `batch`).
    #[arg(long)]
    pub coupling_scope: Option<CouplingScope>,
    /// Draw minibatches in runs of this many motions of one task (1: uniformly over motions).
    /// A task-scoped coupling pairs nothing unless a batch holds several motions of a task.
    /// Default: 8 for a task-scoped coupling (4 tasks a batch of 32; 4 and 8 measured alike on
    /// validation), else 1.
    #[arg(long)]
    pub motions_per_task: Option<usize>,
    /// The space the networks learn in: `grid` (the `L·3d` motion itself, the paper's) or
    /// `spline:K[:p]`, the states `[c, G1 c, G2 c]` of a clamped uniform B-spline of `K`
    /// control points and degree `p` (default 3) on `K` points (`xflowmp_motion::SplineCodec`;
    /// `cargo xtask spline-fit` measures the fit error of each `K` on the training experts).
    #[arg(long, default_value = "grid", value_parser = parse_space)]
    pub space: MotionSpace,
    /// Adam learning rate (1e-3 halved the field loss at 500 steps against 2e-4 and denoised
    /// better at 1000 steps than 2e-4 at 2000: `examples/denoise_probe.rs`).
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    /// Cool the learning rate down linearly from this step to zero at `--steps` (the
    /// warm-up–stable–decay schedule without warm-up; `xflowmp_nets::LrSchedule`). With
    /// `--resume`, a constant-rate checkpoint is cooled down from where it stands.
    #[arg(long)]
    pub lr_cooldown_from: Option<u64>,
    /// Start the networks from this weights file (same architecture, bridge and space) instead
    /// of the seed's initialisation: a fine-tune, e.g. with `--guide-weight`.
    #[arg(long, conflicts_with = "resume")]
    pub init_from: Option<PathBuf>,
    /// Distil the sampler's cost guidance into the field: add `w · mean‖v_θ − sg(v_θ + Δv)‖²`,
    /// `Δv` the drift change guided sampling would make at the row (`xflowmp_nets::guide`),
    /// with the guidance recorded in `--init-from` (else in the shipped weights).
    #[arg(long)]
    pub guide_weight: Option<f64>,
    /// With `--guide-weight`: apply the guide term at the states of the start weights' own
    /// unguided flow (this many samples per training task, at the guided flow times) instead
    /// of at the bridge batch's rows.
    #[arg(long, requires = "guide_weight")]
    pub guide_states: Option<usize>,
    /// With `--guide-weight`: measure the guide term's pull in `drift` units (`Δv`, which grows
    /// like 1/(1 − s) late in the flow) or in `end-point` units (the push `λ δ` itself).
    #[arg(long, value_enum, default_value = "drift")]
    pub guide_space: GuideSpaceArg,
}

/// `--guide-space` (`xflowmp_nets::GuideSpace`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum GuideSpaceArg {
    /// The drift's units.
    Drift,
    /// The end point's units.
    EndPoint,
}

impl TrainArgs {
    /// The options as the library takes them (the coupling's JSON parsed).
    pub fn options(&self) -> anyhow::Result<TrainOptions> {
        let coupling = match &self.coupling {
            Some(json) => Some(
                serde_json::from_str::<Coupling>(json)
                    .with_context(|| format!("--coupling '{json}'"))?,
            ),
            None => None,
        };
        Ok(TrainOptions {
            bench: self.bench,
            method: self.method,
            steps: self.steps,
            batch: self.batch,
            preset: self.preset,
            sigma: self.sigma,
            order: self.order,
            seed: self.seed,
            resume: self.resume,
            resume_from: self.resume_from.clone(),
            snapshot_at: self.snapshot_at,
            quick: self.quick,
            validation_model: self.validation_model,
            out: self.out.clone(),
            tag: self.tag.clone(),
            param: self.param.clone(),
            coupling,
            coupling_scope: self.coupling_scope,
            motions_per_task: self.motions_per_task,
            space: self.space,
            lr: self.lr,
            lr_cooldown_from: self.lr_cooldown_from,
            init_from: self.init_from.clone(),
            guide_weight: self.guide_weight,
            guide_states: self.guide_states,
            guide_space: match self.guide_space {
                GuideSpaceArg::Drift => GuideSpace::Drift,
                GuideSpaceArg::EndPoint => GuideSpace::EndPoint,
            },
        })
    }
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    train(&args.options()?, |line| eprintln!("{line}"))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use xflowmp_motion::SplineSpace;

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        args: TrainArgs,
    }

    #[test]
    fn the_command_lines_defaults_are_the_librarys() {
        let args = Cli::parse_from(["train"]).args;
        assert_eq!(args.options().unwrap(), TrainOptions::default());
        let args = Cli::parse_from([
            "train",
            "--bench",
            "lasa",
            "--coupling",
            r#"{"kind":"exact_ot"}"#,
            "--space",
            "spline:64",
        ])
        .args;
        let options = args.options().unwrap();
        assert_eq!(options.bench, Bench::Lasa);
        assert_eq!(options.coupling, Some(Coupling::ExactOt));
        assert_eq!(
            options.space,
            MotionSpace::Spline(SplineSpace {
                control_points: 64,
                degree: 3
            })
        );
        let bad = Cli::parse_from(["train", "--coupling", "{}"]).args;
        assert!(format!("{:#}", bad.options().unwrap_err()).contains("--coupling"));
    }
}
