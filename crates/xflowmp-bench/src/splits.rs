//! The splits a sampler is chosen on: validation tasks in neither the training nor the test
//! set, or tasks of the training split, each with its experts as the MMD reference.

use std::path::Path;

use xflowmp_data::lasa::LasaConfig;
use xflowmp_data::{KinovaShelfConfig, TaskGroup};

use crate::benchmark::{rpm_config, Bench, TRAINING_INFO_KEY};
use crate::error::{ensure, Result, ResultExt};
use crate::protocol::class_references;

/// Which tasks a sampler is measured on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    /// Tasks drawn with seed 1 ([`validation_groups`]): in neither the training nor the test
    /// set.
    Validation,
    /// Tasks of the training split (seen in training; [`train_groups`]).
    Train,
}

impl Split {
    /// The split's name on the command line and in stored rows.
    pub fn key(self) -> &'static str {
        match self {
            Split::Validation => "validation",
            Split::Train => "train",
        }
    }
}

/// The validation split: tasks in neither the training nor the test set, with their experts
/// as the MMD reference. RobotPointMass: `tasks` tasks drawn with another seed (1; training and
/// test use 0). Kinova: the same, `tasks` rounded up to a whole number per shelf cell (6
/// cells, so 10 gives 12), with one training task per cell that nothing uses (the generator
/// needs one). LASA: its 30 shapes are all in training, so its validation tasks are a second
/// held-out demonstration of each shape ([`LasaConfig::validation`]: demo 5, the test demo 6
/// in neither split), `tasks` of them spread over the shapes, the reference every demo 0–5 of
/// the shape. Only a model trained without demo 5 (`train --validation-model`) may be
/// measured there; `weights` is checked for it.
pub fn validation_groups(bench: Bench, tasks: usize, weights: &Path) -> Result<Vec<TaskGroup>> {
    ensure!(tasks > 0, "ask for at least one validation task");
    let data = match bench {
        Bench::Rpm => {
            let mut cfg = rpm_config(false);
            cfg.seed = VALIDATION_SEED;
            cfg.train_tasks = 1;
            cfg.test_tasks = tasks;
            cfg.load_or_generate()
                .with_context(|| format!("validation split {}", cfg.cache_path().display()))?
        }
        Bench::Kinova => {
            let cfg = kinova_validation_config(tasks);
            cfg.load_or_generate()
                .with_context(|| format!("validation split {}", cfg.cache_path().display()))?
        }
        Bench::Lasa => {
            ensure_trained_on(weights, &LasaConfig::validation())?;
            let data = Bench::lasa_validation_dataset()?;
            let mut spread = spread_over(data.test.by_task(), tasks, "validation")?;
            class_references(&[&data.train, &data.test], &mut spread)?;
            return Ok(spread);
        }
    };
    Ok(data.test.by_task())
}

/// Fails unless the weights' training record names the LASA data set `cfg`: a model that has
/// seen a split's held-out demonstrations says nothing about generalising to them.
pub fn ensure_trained_on(weights: &Path, cfg: &LasaConfig) -> Result<()> {
    let model = xflowmp_nets::Model::load(weights)
        .with_context(|| format!("loading {}", weights.display()))?;
    let record: Option<LasaConfig> = model
        .info
        .get(TRAINING_INFO_KEY)
        .and_then(|r| serde_json::from_str::<serde_json::Value>(r).ok())
        .and_then(|r| serde_json::from_value(r.get("dataset")?.clone()).ok());
    ensure!(
        record.as_ref() == Some(cfg),
        "{} was trained on LASA data {record:?}, not on the validation split's training set \
         {cfg:?}: its validation demonstrations were seen in training. Train a validation \
         model with `cargo xtask train --bench lasa --validation-model --method …` and pass it \
         with --weights",
        weights.display()
    );
    Ok(())
}

/// `tasks` of `groups`, evenly spaced (LASA's tasks run shape by shape, so they cover the
/// shapes).
pub fn spread_over<T: Clone>(groups: Vec<T>, tasks: usize, split: &str) -> Result<Vec<T>> {
    let n = groups.len();
    ensure!(
        n >= tasks,
        "the {split} split has {n} tasks, fewer than the {tasks} asked for"
    );
    Ok((0..tasks).map(|i| groups[i * n / tasks].clone()).collect())
}

/// Seed of the validation splits (training and test use 0).
pub const VALIDATION_SEED: u64 = 1;

/// The Kinova shelf settings of the validation split: the benchmark's, with
/// [`VALIDATION_SEED`], one training task per cell and `⌈tasks / cells⌉` test tasks per cell.
/// The split's own duration `T` may differ from the training set's; the normalised motions
/// (over `u ∈ [0, 1]`) that MMD compares do not depend on it.
pub fn kinova_validation_config(tasks: usize) -> KinovaShelfConfig {
    let mut cfg = KinovaShelfConfig::default();
    cfg.seed = VALIDATION_SEED;
    cfg.train_tasks_per_mode = 1;
    cfg.test_tasks_per_mode = tasks.div_ceil(cfg.modes.len());
    cfg
}

/// `tasks` tasks of the training split, with their training experts as the MMD reference.
/// RobotPointMass and Kinova: the first ones (independent draws; Kinova's cycle through the
/// shelf cells). LASA: evenly spaced over the split, whose tasks run shape by shape, so that
/// they cover the shapes; as `verify` does on the test tasks, the reference is every
/// demonstration of the task's shape, here the training ones only (six), so that nothing of
/// the test split enters.
pub fn train_groups(bench: Bench, tasks: usize) -> Result<Vec<TaskGroup>> {
    ensure!(tasks > 0, "ask for at least one training task");
    let data = bench.dataset(false)?;
    let groups = data.train.by_task();
    Ok(match bench {
        Bench::Lasa => {
            let mut spread = spread_over(groups, tasks, "training")?;
            class_references(&[&data.train], &mut spread)?;
            spread
        }
        Bench::Rpm | Bench::Kinova => {
            let n = groups.len();
            ensure!(
                n >= tasks,
                "the training split has {n} tasks, fewer than the {tasks} asked for"
            );
            groups.into_iter().take(tasks).collect()
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::benchmark::shipped_weights;
    use xflowmp_bridge::Method;

    #[test]
    fn kinovas_validation_split_is_another_seed_with_whole_cells() {
        let test = KinovaShelfConfig::default();
        for (asked, per_cell) in [(1, 1), (6, 1), (7, 2), (10, 2), (12, 2)] {
            let cfg = kinova_validation_config(asked);
            assert_eq!(cfg.test_tasks_per_mode, per_cell, "{asked} tasks");
            assert_eq!(cfg.test_tasks(), per_cell * test.modes.len());
            assert_eq!(cfg.train_tasks_per_mode, 1);
            assert_ne!(
                cfg.seed, test.seed,
                "the validation tasks must be other draws"
            );
            assert_ne!(cfg.cache_path(), test.cache_path());
            // Everything else is the benchmark's.
            assert_eq!(cfg.planner, test.planner);
            assert_eq!(cfg.modes, test.modes);
        }
    }

    #[test]
    fn lasas_validation_split_takes_only_a_model_that_has_not_seen_it() {
        // The shipped LASA weights were trained on demos 0–5: refused, with what to do.
        let shipped = shipped_weights(Bench::Lasa, Method::XFlowMp);
        let err = validation_groups(Bench::Lasa, 10, &shipped)
            .unwrap_err()
            .to_string();
        assert!(err.contains("--validation-model"), "{err}");
        // The same network recorded as trained on the validation split's training set passes
        // the check; a missing record does not.
        let mut model = xflowmp_nets::Model::load(&shipped).unwrap();
        let dir = std::env::temp_dir().join(format!("xflowmp-ablate-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("lasa-validation.safetensors");
        let record = serde_json::json!({ "dataset": LasaConfig::validation() });
        model
            .info
            .insert(TRAINING_INFO_KEY.into(), record.to_string());
        model.save(&path).unwrap();
        ensure_trained_on(&path, &LasaConfig::validation()).unwrap();
        assert!(ensure_trained_on(&path, &LasaConfig::default()).is_err());
        model.info.remove(TRAINING_INFO_KEY);
        model.save(&path).unwrap();
        assert!(ensure_trained_on(&path, &LasaConfig::validation()).is_err());
        std::fs::remove_dir_all(&dir).ok();

        let none = validation_groups(Bench::Kinova, 0, &shipped)
            .unwrap_err()
            .to_string();
        assert!(none.contains("at least one"), "{none}");
    }

    #[test]
    fn tasks_are_spread_evenly_over_the_split() {
        let shapes: Vec<usize> = (0..30).collect();
        assert_eq!(
            spread_over(shapes.clone(), 4, "validation").unwrap(),
            [0, 7, 15, 22]
        );
        assert_eq!(
            spread_over(shapes.clone(), 30, "validation").unwrap(),
            shapes
        );
        let err = spread_over(shapes, 31, "validation")
            .unwrap_err()
            .to_string();
        assert!(err.contains("fewer than the 31"), "{err}");
    }
}
