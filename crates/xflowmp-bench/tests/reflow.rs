//! Reflow pairs from the shipped RobotPointMass XFlowMP weights: one batch of pairs per task,
//! each a plan's own start and integrated end, and bad requests refused.

use xflowmp_bench::reflow::teacher_pairs;
use xflowmp_bench::{recorded_planner, shipped_weights, Bench, RPM_DEFAULT_TASK};
use xflowmp_bridge::Method;
use xflowmp_motion::Task;

#[test]
fn teacher_pairs_are_each_tasks_flow_pairs_in_order() {
    let weights = shipped_weights(Bench::Rpm, Method::XFlowMp);
    let mut planner = recorded_planner(&weights).unwrap();
    let n = planner.normaliser().cloned().unwrap();
    let (start, goal) = RPM_DEFAULT_TASK;
    let tasks = [
        Task::new(
            n.normalise_position(&start).unwrap(),
            n.normalise_position(&goal).unwrap(),
        )
        .unwrap(),
        Task::new(
            n.normalise_position(&goal).unwrap(),
            n.normalise_position(&start).unwrap(),
        )
        .unwrap(),
    ];
    let (z0, z1, of) = teacher_pairs(&mut planner, &tasks, 3, 40).unwrap();
    assert_eq!((z0.batch(), z1.batch(), of.len()), (6, 6, 6));
    assert_eq!(z0.layout(), planner.state_layout());
    for (k, task) in tasks.iter().enumerate() {
        let (a, b) = planner.flow_pairs(task, 3, 40 + k as u64).unwrap();
        for i in 0..3 {
            assert_eq!(of[3 * k + i], *task);
            assert_eq!(z0.row_vec(3 * k + i), a.row_vec(i));
            assert_eq!(z1.row_vec(3 * k + i), b.row_vec(i));
        }
    }
    assert!(teacher_pairs(&mut planner, &tasks, 0, 0).is_err());
    assert!(teacher_pairs(&mut planner, &[], 3, 0).is_err());
}
