//! The Kinova Gen3 shelf benchmark data (design §8): experts in joint space (7-D), from
//! configurations near the home posture to the pre-grasp configuration of a shelf cell.
//!
//! * The experts are planned in the world's [`ShelfChecker`] (`xflowmp-world`: the shelf
//!   [`Scene`](xflowmp_kinova::Scene) of `xflowmp-kinova` behind its [`CollisionChecker`]).
//! * [`KinovaShelfConfig`] generates a [`Dataset`]: per planning mode `m` (a shelf cell) some
//!   train and test tasks. Task slot `k` of split `s` has mode `modes[k mod |modes|]` and draws
//!   everything from its own stream `mix_seed(seed, s, k)` (SplitMix64): the start
//!   `q_s = clamp(home + U(−p, p)⁷)` (redrawn until free with the endpoint clearance), the IK
//!   seed of the goal `q_g = goal_configuration(m, ·)` and the expert planner's seed. Nothing
//!   depends on thread scheduling, so the same seed gives the same bytes at any thread count.
//! * Timing: a stored motion is a function of normalised time `u = t/T`; its physical joint
//!   velocity is `q̇_j = (dq_j/du)/T`. The Gen3 limits `|q̇_j| ≤ v_j` therefore hold for every
//!   expert exactly when `T ≥ T* = max_{experts, l, j} |dq_j/du|_l / v_j` (finite differences
//!   of the stored positions, the same rule as the stored velocity channel). The dataset's `T`
//!   is the configured duration, lengthened to `T*` (rounded up to 0.1 s) when that is larger,
//!   and an error when `T*` exceeds the configured maximum. Stored normalised motions do not
//!   depend on `T` (design §2: `q̃' = T q̇/r = dq̃/du`); only the normaliser's duration does.

use std::path::PathBuf;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use xflowmp_kinova::Scene;
use xflowmp_motion::{Channel, MotionLayout, Normaliser};
use xflowmp_world::checker::first_collision;
use xflowmp_world::rrt::RrtConfig;
use xflowmp_world::{CollisionChecker, ShelfChecker};

use crate::assemble::{check_disjoint, plan_split, task_bar, SlotResult};
use crate::dataset::{cache_dir, Dataset, DatasetMeta, FORMAT_VERSION};
use crate::expert::{all_experts_or_why, ExpertConfig, PLANNER_VERSION};
use crate::pointmass::mix_seed;
use crate::DataError;

/// Benchmark name written into the dataset metadata.
pub const BENCHMARK: &str = "KinovaGen3Shelf";

/// Durations `T` are rounded up to a multiple of this many seconds when lengthened.
pub const DURATION_STEP: f64 = 0.1;

/// Expert-planner settings for the arm in joint space. Configuration distances (RRT step and
/// resolution, route separation) are in radians, clearances (buffer, influence) in metres.
///
/// The Gen3's links reach at most about 1.1 m from a joint axis, so a joint-space step of
/// `0.02` rad moves no collision sphere more than about 2 cm: with the smoother's 1 cm buffer
/// above the 1 cm margin this resolution does not miss a box corner in practice (the final
/// check of design §8 is done on every expert anyway). Routes whose Hausdorff distance is below
/// `0.35` rad (≈ 20°) go the same way around the boards.
pub fn shelf_expert_config() -> ExpertConfig {
    ExpertConfig {
        len: 256,
        rrt: RrtConfig {
            step: 0.3,
            resolution: 0.02,
            max_iterations: 5_000,
        },
        shortcut_rounds: 60,
        route_separation: 0.35,
        attempt_factor: 2,
        smoothing_weight: 1e-4,
        clearance_buffer: 0.01,
        influence: 0.04,
        sqp_rounds: 8,
        via_stretch: 1.8,
    }
}

/// Settings of a Kinova Gen3 shelf dataset.
///
/// Default: all 6 planning modes (3 levels × 2 columns), 50 train and 4 test tasks per mode, 8
/// experts per task: 300 train tasks / 2400 motions and a held-out test split of 24 tasks / 192
/// motions; `L = 256`, `T ≥ 5 s`. The paper trained on 10 demonstrations per mode (30 tasks ×
/// 2 experts, `train_tasks_per_mode = 5, experts_per_task = 2`), which left the field
/// underfit: with those no raw sample was collision free. An expert costs about 40 ms, so the
/// default set takes about a minute on 2 cores, with a progress bar, and is cached.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KinovaShelfConfig {
    /// Planning modes (shelf cells, `0 … num_modes − 1`) the tasks are spread over.
    pub modes: Vec<usize>,
    /// Train tasks per mode.
    pub train_tasks_per_mode: usize,
    /// Test tasks per mode.
    pub test_tasks_per_mode: usize,
    /// Experts per task.
    pub experts_per_task: usize,
    /// Smallest duration `T` (s); lengthened when an expert needs more to respect the
    /// velocity limits.
    pub duration: f64,
    /// Largest admissible duration (s): an expert that needs more is an error.
    pub max_duration: f64,
    /// Half-width `p` (rad) of the uniform perturbation of `home()` the starts are drawn from.
    pub start_perturbation: f64,
    /// Extra clearance (m) beyond the margin asked of starts and goals, so that the smoother
    /// keeps its buffer next to the fixed endpoints.
    pub endpoint_clearance: f64,
    /// Master seed.
    pub seed: u64,
    /// Expert planner settings (includes `L`).
    pub planner: ExpertConfig,
    /// Draw a progress bar on stderr.
    pub progress: bool,
}

impl Default for KinovaShelfConfig {
    fn default() -> Self {
        Self {
            modes: (0..6).collect(),
            train_tasks_per_mode: 50,
            test_tasks_per_mode: 4,
            experts_per_task: 8,
            duration: 5.0,
            max_duration: 20.0,
            start_perturbation: 0.2,
            endpoint_clearance: 0.01,
            seed: 0,
            planner: shelf_expert_config(),
            progress: true,
        }
    }
}

/// Start, goal and experts of one task slot.
/// Attempts (new start and goal) per task slot before the slot is an error.
const SLOT_ATTEMPTS: usize = 10;

/// The smallest `T` for which the physical velocities `(dq_j/du)/T` of a normalised motion stay
/// within `v_max`: `max_{l,j} |q̃'_{l,j}| r_j / v_j` (stored velocity channel `q̃' = dq̃/du`).
pub fn required_duration(
    layout: &MotionLayout,
    motion: &[f32],
    normaliser: &Normaliser,
    v_max: &[f64],
) -> Result<f64, DataError> {
    layout.check_width("motion", motion.len())?;
    if v_max.len() != layout.dof || normaliser.dof() != layout.dof {
        return Err(DataError::DimensionMismatch {
            what: "velocity limits",
            expected: layout.dof,
            got: v_max.len(),
        });
    }
    if v_max.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
        return Err(DataError::InvalidConfig(format!(
            "velocity limits {v_max:?} must be finite and > 0"
        )));
    }
    let mut t: f64 = 0.0;
    for l in 0..layout.len {
        for (j, v) in v_max.iter().enumerate() {
            let dq = motion[layout.index(l, Channel::Velocity, j)] as f64 * normaliser.radius[j];
            t = t.max(dq.abs() / v);
        }
    }
    Ok(t)
}

impl KinovaShelfConfig {
    /// Checks the settings against the scene (modes must exist).
    pub fn validate(&self, scene: &Scene) -> Result<(), DataError> {
        self.planner.validate()?;
        if self.modes.is_empty()
            || self.train_tasks_per_mode == 0
            || self.test_tasks_per_mode == 0
            || self.experts_per_task == 0
        {
            return Err(DataError::InvalidConfig(format!(
                "need ≥ 1 mode, train and test task per mode and expert per task (got {} modes, \
                 {}, {}, {})",
                self.modes.len(),
                self.train_tasks_per_mode,
                self.test_tasks_per_mode,
                self.experts_per_task
            )));
        }
        if let Some(m) = self.modes.iter().find(|&&m| m >= scene.num_modes()) {
            return Err(DataError::InvalidConfig(format!(
                "planning mode {m} does not exist: the shelf has {} cells",
                scene.num_modes()
            )));
        }
        let mut sorted = self.modes.clone();
        sorted.sort_unstable();
        sorted.dedup();
        if sorted.len() != self.modes.len() {
            return Err(DataError::InvalidConfig(format!(
                "planning modes {:?} repeat a mode",
                self.modes
            )));
        }
        let finite_pos = |v: f64| v.is_finite() && v > 0.0;
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        if !(finite_pos(self.duration)
            && finite_pos(self.max_duration)
            && self.max_duration >= self.duration
            && non_negative(self.start_perturbation)
            && non_negative(self.endpoint_clearance))
        {
            return Err(DataError::InvalidConfig(format!(
                "need 0 < duration {} ≤ max duration {}, start perturbation {} ≥ 0 and endpoint \
                 clearance {} ≥ 0, all finite",
                self.duration, self.max_duration, self.start_perturbation, self.endpoint_clearance
            )));
        }
        Ok(())
    }

    /// Number of train tasks, `|modes| · train_tasks_per_mode`.
    pub fn train_tasks(&self) -> usize {
        self.modes.len() * self.train_tasks_per_mode
    }

    /// Number of test tasks, `|modes| · test_tasks_per_mode`.
    pub fn test_tasks(&self) -> usize {
        self.modes.len() * self.test_tasks_per_mode
    }

    /// Planning mode of task `k` of either split: `modes[k mod |modes|]`.
    pub fn mode_of_task(&self, k: usize) -> Option<usize> {
        (!self.modes.is_empty()).then(|| self.modes[k % self.modes.len()])
    }

    /// File name of this configuration's dataset in the cache: sizes, `L`, seed and planner
    /// version, plus a short hash of the full configuration.
    pub fn file_name(&self) -> String {
        let mut c = self.clone();
        c.progress = false;
        let short = crate::hash::short_config_hash(&c);
        format!(
            "kinova-shelf-L{}-{}x{}-test{}-seed{}-{}-{short}.safetensors",
            self.planner.len,
            self.train_tasks(),
            self.experts_per_task,
            self.test_tasks(),
            self.seed,
            PLANNER_VERSION
        )
    }

    /// Path of this configuration's dataset in [`cache_dir`].
    pub fn cache_path(&self) -> PathBuf {
        cache_dir().join(self.file_name())
    }

    /// A start near home: `clamp(home + U(−p, p)⁷)` with clearance above
    /// `margin + endpoint_clearance`; an error after 1 000 draws.
    fn sample_start<R: Rng>(
        &self,
        checker: &ShelfChecker,
        rng: &mut R,
    ) -> Result<Vec<f64>, DataError> {
        let scene = checker.scene();
        let want = checker.margin() + self.endpoint_clearance;
        let p = self.start_perturbation;
        for _ in 0..1_000 {
            let mut q: Vec<f64> = scene
                .home()
                .iter()
                .map(|h| {
                    if p > 0.0 {
                        h + rng.gen_range(-p..=p)
                    } else {
                        *h
                    }
                })
                .collect();
            scene.chain().clamp(&mut q);
            if checker.in_bounds(&q) && checker.clearance(&q) > want {
                return Ok(q);
            }
        }
        Err(DataError::TaskSampling(format!(
            "1 000 perturbations of ±{p} rad around home gave no start with clearance > {want} m"
        )))
    }

    /// The task and experts of one slot, from that slot's own stream; a new start and goal
    /// when a task yields fewer than the experts asked for (or a goal is too close to the
    /// shelf).
    fn plan_slot(
        &self,
        checker: &ShelfChecker,
        stream: u64,
        slot: usize,
    ) -> Result<SlotResult, DataError> {
        let mode = self.modes[slot % self.modes.len()];
        let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(self.seed, stream, slot as u64));
        let want = checker.margin() + self.endpoint_clearance;
        let mut last = String::from("no attempt made");
        for _ in 0..SLOT_ATTEMPTS {
            let start = self.sample_start(checker, &mut rng)?;
            let goal_seed = rng.gen::<u64>();
            let plan_seed = rng.gen::<u64>();
            let goal = match checker.scene().goal_configuration(mode, goal_seed) {
                Ok(g) => g,
                Err(e) => {
                    last = format!("goal of mode {mode}: {e}");
                    continue;
                }
            };
            let phi = checker.clearance(&goal);
            if !(checker.in_bounds(&goal) && phi > want) {
                last = format!("goal of mode {mode} has clearance {phi:.4} m ≤ {want} m");
                continue;
            }
            let n = self.experts_per_task;
            match all_experts_or_why(checker, &start, &goal, n, plan_seed, &self.planner) {
                Ok(e) => return Ok((start, goal, e)),
                Err(why) => last = why,
            }
        }
        Err(DataError::NoExpert {
            attempts: SLOT_ATTEMPTS,
            reason: format!(
                "{SLOT_ATTEMPTS} tasks of slot {slot} (mode {mode}) failed, last: {last}"
            ),
        })
    }

    /// Generates the dataset on the Gen3 shelf ([`ShelfChecker::gen3`]).
    pub fn generate(&self) -> Result<Dataset, DataError> {
        self.generate_with(&ShelfChecker::gen3()?)
    }

    /// Generates the dataset in `checker`'s scene (parallel over tasks with rayon;
    /// deterministic, see the [module docs](self)). Every stored expert passes, after
    /// rounding to `f32` and denormalising, the collision check of design §8 and the joint
    /// limits, and respects the velocity limits for the dataset's `T`.
    pub fn generate_with(&self, checker: &ShelfChecker) -> Result<Dataset, DataError> {
        let scene = checker.scene();
        self.validate(scene)?;
        let d = checker.dof();
        let v_max = checker.velocity_limits()?;
        let layout = MotionLayout::new(self.planner.len, d)?;
        // Normalised positions are q̃ = (q − c)/r over the joint limits; the duration is fixed
        // below, once the experts are known.
        let mut normaliser = Normaliser::from_bounds(checker.lower(), checker.upper(), 1.0)?;
        let bar = task_bar(
            self.progress,
            self.train_tasks() + self.test_tasks(),
            "experts for the Gen3 shelf".into(),
        );
        let mut needed: f64 = 0.0;
        let mut run = |stream: u64, count: usize| {
            let plan = |k: usize| self.plan_slot(checker, stream, k);
            let visit = |k: usize, q: &[f64], m: &[f32]| {
                self.check_stored(checker, &normaliser, q, k)?;
                needed = needed.max(required_duration(&layout, m, &normaliser, &v_max)?);
                Ok(())
            };
            plan_split(count, layout, &normaliser, &bar, plan, visit)
        };
        let train = run(0, self.train_tasks())?;
        let test = run(1, self.test_tasks())?;
        bar.finish_and_clear();
        check_disjoint(&train, &test)?;
        normaliser.duration = self.duration_for(needed)?;
        let mut config = self.clone();
        config.progress = false;
        let meta = DatasetMeta {
            format_version: FORMAT_VERSION,
            benchmark: BENCHMARK.into(),
            environment: format!(
                "{} in front of a shelf of {} cells",
                scene.chain().name(),
                scene.num_modes()
            ),
            layout,
            normaliser,
            seed: self.seed,
            generator_version: PLANNER_VERSION.into(),
            generator_config: serde_json::to_value(&config)
                .map_err(|e| DataError::InvalidConfig(e.to_string()))?,
            train_counts: (train.tasks.len(), train.motions.batch()),
            test_counts: (test.tasks.len(), test.motions.batch()),
            split: "independent task streams: train tasks from stream 0, test tasks from stream \
                    1 of the seed; task k of either split has planning mode modes[k mod |modes|]; \
                    no test task equals a train task"
                .into(),
        };
        Ok(Dataset { meta, train, test })
    }

    /// `T = max(duration, ⌈T*·(1 + 10⁻³)/0.1⌉·0.1)`: the slack keeps the limits after `f32`
    /// rounding; an error when that exceeds `max_duration`.
    fn duration_for(&self, needed: f64) -> Result<f64, DataError> {
        let lengthened = (needed * (1.0 + 1e-3) / DURATION_STEP).ceil() * DURATION_STEP;
        let t = self.duration.max(lengthened);
        if t > self.max_duration {
            return Err(DataError::InvalidConfig(format!(
                "the experts need T ≥ {needed:.3} s to respect the Gen3 velocity limits, more \
                 than the maximum duration {} s; raise max_duration",
                self.max_duration
            )));
        }
        Ok(t)
    }

    /// The check of design §8 and the joint limits on what is actually stored: normalised `f32`
    /// positions `q` (as `f64`), denormalised.
    fn check_stored(
        &self,
        checker: &ShelfChecker,
        normaliser: &Normaliser,
        q: &[f64],
        task: usize,
    ) -> Result<(), DataError> {
        let physical: Vec<f64> = q
            .chunks_exact(checker.dof())
            .flat_map(|p| {
                p.iter()
                    .enumerate()
                    .map(|(j, v)| normaliser.center[j] + normaliser.radius[j] * v)
            })
            .collect();
        match first_collision(checker, &physical)? {
            None => Ok(()),
            Some(l) => Err(DataError::NoExpert {
                attempts: 1,
                reason: format!(
                    "an expert of task {task} collides at segment {l} once rounded to f32; \
                     raise the planner's clearance buffer"
                ),
            }),
        }
    }

    /// Loads this configuration's dataset from the cache, generating and saving it first if
    /// it is missing (a file that does not parse is regenerated).
    pub fn load_or_generate(&self) -> Result<Dataset, DataError> {
        Dataset::load_or_generate(&self.cache_path(), || self.generate())
    }
}
