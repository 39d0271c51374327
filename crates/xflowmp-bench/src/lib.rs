//! # xflowmp-bench
//!
//! The experiments of xflowmp as a library, so the protocol runs on any planner and the rule
//! that chooses a sampler is tested without a command line. `cargo xtask` is a thin command
//! line over it.
//!
//! * [`benchmark`]: the three benchmarks ([`Bench`]: RobotPointMass, LASA, Kinova Gen3), their
//!   data sets, environments and limits (the arm's URDF limits merged with the recorded
//!   demonstration limits), and the planner a weights file plans with ([`load_planner`],
//!   [`recorded_planner`]: the recorded sampler, limits and the recorded benchmark's
//!   environment, what `cargo xtask sample` plans with);
//! * [`sampler`]: overrides of recorded sampler settings and the settings every method of a
//!   benchmark is evaluated with;
//! * [`splits`]: the validation and training-task splits samplers are chosen on;
//! * [`protocol`]: the evaluation protocol ([`evaluate_planner`], [`protocol::Tally`]) and the
//!   rows of `results.json`;
//! * [`ablation`]: the sampler ablation's rows and grid, stored rows, and the selection rule
//!   with its constants;
//! * [`report`], [`figures`], [`plots`], [`tables`], [`losses`]: the report writers (the
//!   results markdown with the paper's numbers and claims, the paper's figures, plan and loss
//!   pictures, seed and before → after tables, loss-log summaries);
//! * [`training`]: training one method on one benchmark with the project's records;
//!   [`spline_fit`]: how closely splines of `K` control points reproduce its experts;
//! * [`vs_expert`], [`perf`], [`fuzz`]: the learned planner against the expert planner, the
//!   PyTorch comparison's pieces, and the loaders' fuzzing.
//!
//! Statistics (`paired_t`, `critical_t`, `welch_t`, `pearson`) are `xflowmp-eval`'s; task
//! ids are `xflowmp_motion::Task::id`.

#![warn(missing_docs)]

pub mod ablation;
pub mod benchmark;
mod error;
pub mod figures;
pub mod fuzz;
pub mod losses;
pub mod perf;
pub mod plots;
pub mod protocol;
pub mod reflow;
pub mod report;
pub mod sampler;
pub mod spline_fit;
pub mod splits;
pub mod tables;
pub mod training;
pub mod vs_expert;

pub use benchmark::{
    check_recorded_bench, file_label, gen3_checker, load_planner, recorded_planner, rpm_config,
    shipped_weights, workspace_root, Bench, BoundsOnly, RPM_DEFAULT_TASK, TRAINING_INFO_KEY,
};
pub use error::{chain, read_text, write_atomic, BenchError, OptionExt, Result, ResultExt};
pub use protocol::{evaluate_planner, Evaluation, MethodResult, StageMetrics, Unguided};
pub use sampler::{protocol_settings, SamplerOverrides};
