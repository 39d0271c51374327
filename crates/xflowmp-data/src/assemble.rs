//! Turning planned task slots into dataset splits: the part of generation that every
//! benchmark's generator shares (RobotPointMass, the Gen3 shelf).
//!
//! Slot `k` of stream `s` is planned from its own seed, in parallel; the splits are then
//! assembled in slot order, so a dataset does not depend on the thread count.

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use xflowmp_motion::{MotionBatch, MotionLayout, Normaliser, Task};

use crate::dataset::Split;
use crate::expert::Expert;
use crate::DataError;
use xflowmp_world::timing::motion_from_positions;

/// One planned task slot: start and goal (checker coordinates) and the task's experts.
pub(crate) type SlotResult = (Vec<f64>, Vec<f64>, Vec<Expert>);

/// A progress bar over `total` tasks labelled `msg` (hidden unless `show`).
pub(crate) fn task_bar(show: bool, total: usize, msg: String) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(total as u64);
    if let Ok(style) = ProgressStyle::with_template(
        "{msg} [{elapsed_precise}] {wide_bar} {pos}/{len} tasks (eta {eta})",
    ) {
        bar.set_style(style);
    }
    bar.set_message(msg);
    bar
}

/// Plans slots `0..count` with `plan` (in parallel) and assembles them in slot order: tasks
/// and expert positions normalised with `normaliser`, derivative channels by
/// [`motion_from_positions`]. `visit(k, q, m)` sees every motion of task `k` (its normalised
/// positions `q` and the stored motion `m`) before it is stored, and may refuse it.
pub(crate) fn plan_split<P, V>(
    count: usize,
    layout: MotionLayout,
    normaliser: &Normaliser,
    bar: &ProgressBar,
    plan: P,
    mut visit: V,
) -> Result<Split, DataError>
where
    P: Fn(usize) -> Result<SlotResult, DataError> + Sync,
    V: FnMut(usize, &[f64], &[f32]) -> Result<(), DataError>,
{
    let slots: Vec<SlotResult> = (0..count)
        .into_par_iter()
        .map(|k| {
            let r = plan(k);
            bar.inc(1);
            r
        })
        .collect::<Result<Vec<_>, _>>()?;
    let n = slots.iter().map(|(_, _, e)| e.len()).sum();
    let mut motions = MotionBatch::zeros(layout, n);
    let mut task_of = Vec::with_capacity(n);
    let mut route = Vec::with_capacity(n);
    let mut tasks = Vec::with_capacity(count);
    let mut row = 0;
    for (k, (s, g, experts)) in slots.into_iter().enumerate() {
        tasks.push(Task::new(
            normaliser.normalise_position(&s)?,
            normaliser.normalise_position(&g)?,
        )?);
        for e in experts {
            let q = normaliser.normalise_positions(&e.positions)?;
            let m = motion_from_positions(&layout, &q)?;
            visit(k, &q, &m)?;
            motions.set_row(row, &m)?;
            task_of.push(k);
            route.push(e.route);
            row += 1;
        }
    }
    Split::new(motions, task_of, route, tasks)
}

/// `Err` when a test task equals a train task (the streams should make that impossible).
pub(crate) fn check_disjoint(train: &Split, test: &Split) -> Result<(), DataError> {
    let shared = test.tasks.iter().any(|t| {
        train
            .tasks
            .iter()
            .any(|u| u.start == t.start && u.goal == t.goal)
    });
    if shared {
        return Err(DataError::TaskSampling(
            "a test task equals a train task; choose another seed".into(),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Slot `k`: the straight line from `(k, 0)` to `(k, 1)` in a normaliser of centre 0 and
    /// radius 2 (so normalised = physical / 2), two experts with routes 0 and 1.
    fn slot(k: usize, len: usize) -> SlotResult {
        let line = |k: usize| -> Vec<f64> {
            (0..len)
                .flat_map(|l| [k as f64, l as f64 / (len - 1) as f64])
                .collect()
        };
        let e = |route| Expert {
            positions: line(k),
            route,
            sqp_rounds: 0,
        };
        (vec![k as f64, 0.0], vec![k as f64, 1.0], vec![e(0), e(1)])
    }

    #[test]
    fn splits_keep_slot_order_and_normalise() {
        let layout = MotionLayout::new(5, 2).unwrap();
        let n = Normaliser::from_bounds(&[-2.0, -2.0], &[2.0, 2.0], 1.0).unwrap();
        let mut seen = Vec::new();
        let split = plan_split(
            3,
            layout,
            &n,
            &ProgressBar::hidden(),
            |k| Ok(slot(k, 5)),
            |k, q, _| {
                seen.push((k, q[0]));
                Ok(())
            },
        )
        .unwrap();
        assert_eq!(split.task_of, vec![0, 0, 1, 1, 2, 2]);
        assert_eq!(split.route, vec![0, 1, 0, 1, 0, 1]);
        assert_eq!(split.tasks[2].start, vec![1.0, 0.0]); // (2, 0) / 2
        assert_eq!(split.tasks[2].goal, vec![1.0, 0.5]);
        assert_eq!(
            seen,
            vec![(0, 0.0), (0, 0.0), (1, 0.5), (1, 0.5), (2, 1.0), (2, 1.0)]
        );
        // the velocity channel is the finite difference of the positions: dy/du = 0.5
        let m = split.motions.row_vec(4);
        let v = layout.extract(&m, xflowmp_motion::Channel::Velocity, 1);
        assert!(v.iter().all(|&x| (x - 0.5).abs() < 1e-6), "{v:?}");
    }

    #[test]
    fn a_refused_motion_or_slot_is_an_error() {
        let layout = MotionLayout::new(5, 2).unwrap();
        let n = Normaliser::from_bounds(&[-2.0, -2.0], &[2.0, 2.0], 1.0).unwrap();
        let bar = ProgressBar::hidden();
        let refuse = |k: usize, _: &[f64], _: &[f32]| {
            if k == 1 {
                Err(DataError::TaskSampling("refused".into()))
            } else {
                Ok(())
            }
        };
        assert!(plan_split(3, layout, &n, &bar, |k| Ok(slot(k, 5)), refuse).is_err());
        let fail = |k: usize| {
            if k == 2 {
                Err(DataError::TaskSampling("no task".into()))
            } else {
                Ok(slot(k, 5))
            }
        };
        assert!(plan_split(3, layout, &n, &bar, fail, |_, _, _| Ok(())).is_err());
    }

    #[test]
    fn a_shared_task_is_refused() {
        let layout = MotionLayout::new(5, 2).unwrap();
        let n = Normaliser::from_bounds(&[-2.0, -2.0], &[2.0, 2.0], 1.0).unwrap();
        let bar = ProgressBar::hidden();
        let split = |first: usize| {
            plan_split(
                2,
                layout,
                &n,
                &bar,
                |k| Ok(slot(first + k, 5)),
                |_, _, _| Ok(()),
            )
            .unwrap()
        };
        assert!(check_disjoint(&split(0), &split(2)).is_ok());
        assert!(matches!(
            check_disjoint(&split(0), &split(1)),
            Err(DataError::TaskSampling(_))
        ));
    }
}
