//! RobotPointMass datasets: tasks sampled in an environment, experts planned per task in
//! parallel, stored as a [`Dataset`] in the cache.
//!
//! Reproducibility: task slot `k` of split `s` draws from its own generator seeded by
//! `mix(seed, s, k)` (SplitMix64), samples its task and plans its experts from that stream,
//! and if the task yields fewer than the experts asked for, samples another task from the
//! same stream. Nothing depends on thread scheduling, so the bytes are identical for the same
//! seed at any thread count.
//!
//! Split: train slots use stream `s = 0`, test slots `s = 1`; tasks are continuous random
//! draws, and the generator checks that no test task equals a train task.

use std::path::PathBuf;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use xflowmp_motion::{MotionLayout, Normaliser};
use xflowmp_world::{CollisionChecker, EnvKind};

use crate::assemble::{check_disjoint, plan_split, task_bar, SlotResult};
use crate::dataset::{cache_dir, Dataset, DatasetMeta, FORMAT_VERSION};
use crate::expert::{all_experts_or_why, ExpertConfig, PLANNER_VERSION};
use crate::DataError;

/// Settings of a RobotPointMass dataset.
///
/// Default: 200 train tasks × 20 experts (4 000 motions) and 20 test tasks × 20 experts,
/// `L = 256`, `T = 5 s`. MPD used 500 × 20; 200 × 20 keeps generation to a few minutes on
/// 2 cores and is ample for a 0.36M-parameter U-Net trained for well under an hour on the same
/// machine (a few thousand steps of batch 32 see every motion tens of times).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointMassConfig {
    /// Environment.
    pub env: EnvKind,
    /// Number of train tasks.
    pub train_tasks: usize,
    /// Number of test tasks (≥ 1; the evaluation wants ≥ 10).
    pub test_tasks: usize,
    /// Experts per task.
    pub experts_per_task: usize,
    /// Duration `T` of a motion in seconds (metadata for converting back to physical time).
    pub duration: f64,
    /// Minimum start–goal distance (design §8: more than 1.0).
    pub min_distance: f64,
    /// Extra clearance beyond the margin asked of sampled starts and goals, so the smoother has
    /// room to keep its buffer near the endpoints.
    pub endpoint_clearance: f64,
    /// Master seed.
    pub seed: u64,
    /// Expert planner settings (includes `L`).
    pub planner: ExpertConfig,
    /// Draw a progress bar on stderr.
    pub progress: bool,
}

impl Default for PointMassConfig {
    fn default() -> Self {
        Self {
            env: EnvKind::Dense,
            train_tasks: 200,
            test_tasks: 20,
            experts_per_task: 20,
            duration: 5.0,
            min_distance: 1.0,
            endpoint_clearance: 0.02,
            seed: 0,
            planner: ExpertConfig::default(),
            progress: true,
        }
    }
}

/// SplitMix64 finaliser: decorrelated seeds from `(seed, stream, slot)`.
pub fn mix_seed(seed: u64, stream: u64, slot: u64) -> u64 {
    let mut z = seed
        ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ slot.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Samples a task: start and goal uniform in the bounds, each with clearance above
/// `margin + extra`, more than `min_distance` apart. Errors after 10 000 rejected draws.
pub fn sample_task<C: CollisionChecker + ?Sized, R: Rng>(
    checker: &C,
    min_distance: f64,
    extra: f64,
    rng: &mut R,
) -> Result<(Vec<f64>, Vec<f64>), DataError> {
    let (lo, hi) = (checker.lower(), checker.upper());
    let draw = |rng: &mut R| -> Vec<f64> {
        lo.iter()
            .zip(hi)
            .map(|(l, h)| rng.gen_range(*l..=*h))
            .collect()
    };
    let free = |q: &[f64]| checker.in_bounds(q) && checker.clearance(q) > checker.margin() + extra;
    for _ in 0..10_000 {
        let s = draw(rng);
        let g = draw(rng);
        let dist: f64 = s
            .iter()
            .zip(&g)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        if dist > min_distance && free(&s) && free(&g) {
            return Ok((s, g));
        }
    }
    Err(DataError::TaskSampling(format!(
        "10 000 draws gave no free start and goal more than {min_distance} apart"
    )))
}

/// Tasks one slot tries before it reports [`DataError::NoExpert`].
const SLOT_ATTEMPTS: usize = 20;

/// Start, goal and experts of one task slot, from that slot's own stream; retries with a new
/// task when a task yields fewer than `experts_per_task` experts.
fn plan_slot<C: CollisionChecker + ?Sized>(
    checker: &C,
    cfg: &PointMassConfig,
    stream: u64,
    slot: u64,
) -> Result<SlotResult, DataError> {
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(cfg.seed, stream, slot));
    let mut last = String::from("no attempt made");
    for _ in 0..SLOT_ATTEMPTS {
        let (s, g) = sample_task(checker, cfg.min_distance, cfg.endpoint_clearance, &mut rng)?;
        let plan_seed = rng.gen::<u64>();
        let n = cfg.experts_per_task;
        match all_experts_or_why(checker, &s, &g, n, plan_seed, &cfg.planner) {
            Ok(e) => return Ok((s, g, e)),
            Err(why) => last = why,
        }
    }
    Err(DataError::NoExpert {
        attempts: SLOT_ATTEMPTS,
        reason: format!("{SLOT_ATTEMPTS} tasks of slot {slot} failed, last: {last}"),
    })
}

impl PointMassConfig {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), DataError> {
        self.planner.validate()?;
        if self.train_tasks == 0 || self.test_tasks == 0 || self.experts_per_task == 0 {
            return Err(DataError::InvalidConfig(format!(
                "need ≥ 1 train task, test task and expert per task (got {}, {}, {})",
                self.train_tasks, self.test_tasks, self.experts_per_task
            )));
        }
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        let ok = self.duration.is_finite()
            && self.duration > 0.0
            && non_negative(self.min_distance)
            && non_negative(self.endpoint_clearance);
        if !ok {
            return Err(DataError::InvalidConfig(format!(
                "duration {} must be > 0, min distance {} and endpoint clearance {} ≥ 0",
                self.duration, self.min_distance, self.endpoint_clearance
            )));
        }
        Ok(())
    }

    /// File name of this configuration's dataset in the cache: environment, sizes, `L`, seed
    /// and planner version, plus a short hash of the full configuration.
    pub fn file_name(&self) -> String {
        let mut c = self.clone();
        c.progress = false;
        let short = crate::hash::short_config_hash(&c);
        format!(
            "rpm-{}-L{}-{}x{}-test{}-seed{}-{}-{short}.safetensors",
            self.env.name(),
            self.planner.len,
            self.train_tasks,
            self.experts_per_task,
            self.test_tasks,
            self.seed,
            PLANNER_VERSION
        )
    }

    /// Path of this configuration's dataset in [`cache_dir`].
    pub fn cache_path(&self) -> PathBuf {
        cache_dir().join(self.file_name())
    }

    /// Generates the dataset (parallel over tasks with rayon; deterministic, see the
    /// [module docs](self)).
    pub fn generate(&self) -> Result<Dataset, DataError> {
        self.validate()?;
        let env = self.env.build();
        let layout = MotionLayout::new(self.planner.len, 2)?;
        // The workspace is [-1, 1]²: centre 0, radius 1, so normalised = physical positions.
        let normaliser = Normaliser::from_bounds(env.lower(), env.upper(), self.duration)?;
        let bar = task_bar(
            self.progress,
            self.train_tasks + self.test_tasks,
            format!("experts for {}", env.kind.name()),
        );
        let run = |stream: u64, count: usize| {
            let plan = |k: usize| plan_slot(&env, self, stream, k as u64);
            plan_split(count, layout, &normaliser, &bar, plan, |_, _, _| Ok(()))
        };
        let train = run(0, self.train_tasks)?;
        let test = run(1, self.test_tasks)?;
        bar.finish_and_clear();
        check_disjoint(&train, &test)?;
        let mut config = self.clone();
        config.progress = false;
        let meta = DatasetMeta {
            format_version: FORMAT_VERSION,
            benchmark: "RobotPointMass".into(),
            environment: env.kind.name().into(),
            layout,
            normaliser,
            seed: self.seed,
            generator_version: PLANNER_VERSION.into(),
            generator_config: serde_json::to_value(&config)
                .map_err(|e| DataError::InvalidConfig(e.to_string()))?,
            train_counts: (train.tasks.len(), train.motions.batch()),
            test_counts: (test.tasks.len(), test.motions.batch()),
            split: "independent task streams: train tasks from stream 0, test tasks from stream \
                    1 of the seed; no test task equals a train task"
                .into(),
        };
        Ok(Dataset { meta, train, test })
    }

    /// Loads this configuration's dataset from the cache, generating and saving it first if
    /// it is missing (a file that does not parse is regenerated).
    pub fn load_or_generate(&self) -> Result<Dataset, DataError> {
        Dataset::load_or_generate(&self.cache_path(), || self.generate())
    }
}
