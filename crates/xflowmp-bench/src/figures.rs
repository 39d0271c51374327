//! The paper's figures of a method on a benchmark: its samples over the environment with the
//! experts (Figure 3), the arm's joint profiles, and XFlowMP's states over flow time (Figure 2).

use std::path::Path;

use xflowmp::Planner;
use xflowmp_bridge::Method;
use xflowmp_data::TaskGroup;
use xflowmp_motion::{MotionBatch, Normaliser, Task};

use crate::benchmark::Bench;
use crate::error::{bail, create_dir_all, OptionExt, Result};
use crate::plots::{draw_plan, PlanView};

/// Where a benchmark's figures are drawn: a 2-D benchmark's environment, or the arm's shelf
/// scene (end-effector paths in two views).
pub enum FigureCanvas {
    /// A 2-D benchmark's environment (LASA's: its bounds).
    Plane(xflowmp_world::Env2D),
    /// The Gen3 shelf scene.
    Arm(Box<xflowmp_kinova::Scene>),
}

/// A group of motions (normalised units) in one colour, with its legend entry (the arm's
/// pictures have a legend; the 2-D ones name the colours in the title).
pub struct FigureLayer<'a> {
    /// The motions, normalised.
    pub motions: &'a MotionBatch,
    /// Their colour.
    pub rgb: [u8; 3],
    /// Their opacity in `[0, 1]`.
    pub opacity: f64,
    /// The legend entry.
    pub label: &'a str,
}

impl FigureCanvas {
    /// Draws `layers` over the canvas with the task's start and goal, titled `title`, to the
    /// SVG file `path`.
    pub fn draw(
        &self,
        normaliser: &Normaliser,
        layers: &[FigureLayer<'_>],
        task: &Task,
        title: &str,
        path: &Path,
    ) -> Result<()> {
        match self {
            Self::Plane(env) => {
                let layers: Vec<_> = layers
                    .iter()
                    .map(|l| xflowmp_data::Layer {
                        motions: l.motions,
                        rgb: l.rgb,
                        opacity: l.opacity,
                    })
                    .collect();
                xflowmp_data::save_motions_svg(
                    path,
                    env,
                    normaliser,
                    &layers,
                    std::slice::from_ref(task),
                    title,
                )?;
            }
            Self::Arm(scene) => {
                let motions: Vec<Vec<xflowmp_kinova::JointMotion>> = layers
                    .iter()
                    .map(|l| {
                        (0..l.motions.batch())
                            .map(|i| {
                                xflowmp_kinova::JointMotion::from_normalised(
                                    normaliser,
                                    &l.motions.layout(),
                                    &l.motions.row_vec(i),
                                )
                            })
                            .collect()
                    })
                    .collect::<Result<_, _>>()?;
                let layers: Vec<_> = layers
                    .iter()
                    .zip(&motions)
                    .map(|(l, m)| xflowmp_kinova::plot::PathLayer {
                        motions: m,
                        rgb: l.rgb,
                        opacity: l.opacity,
                        label: l.label,
                    })
                    .collect();
                xflowmp_kinova::plot::write_paths_svg(scene, &layers, title, path)?;
            }
        }
        Ok(())
    }
}

/// The paper's Figures 3 and 2 for one method on one benchmark: the samples of the first three
/// test tasks over the environment with their experts, and (XFlowMP) the evolution from noise
/// over flow time. On the arm also, for the first task, the first feasible sample (else the
/// first) with its joint profiles against the limits (`kinova-<method>-task0-arm.svg`). The
/// SVG files go to `dir` (`verify`: `docs/img/`).
pub fn draw_figures(
    planner: &mut Planner,
    bench: Bench,
    method: Method,
    groups: &[TaskGroup],
    dir: &Path,
) -> Result<()> {
    let normaliser = planner
        .normaliser()
        .cloned()
        .or_missing("weights without a normaliser")?;
    let canvas = match bench.canvas(&normaliser) {
        Some(env) => FigureCanvas::Plane(env),
        None if bench == Bench::Kinova => {
            FigureCanvas::Arm(Box::new(xflowmp_kinova::Scene::gen3_shelf()?))
        }
        None => bail!("a 2-D benchmark with a non-2-D normaliser"),
    };
    create_dir_all(dir)?;
    for (k, g) in groups.iter().take(3).enumerate() {
        let plan = planner.plan(&g.task, 25, 1000 + k as u64)?;
        canvas.draw(
            &normaliser,
            &[
                FigureLayer {
                    motions: &g.experts,
                    rgb: [120, 120, 120],
                    opacity: 0.5,
                    label: "experts",
                },
                FigureLayer {
                    motions: &plan.motions,
                    rgb: [31, 119, 180],
                    opacity: 0.8,
                    label: "samples",
                },
            ],
            &g.task,
            &format!(
                "{} — test task {k}: experts (grey), samples (blue), {} of 25 feasible",
                method.key(),
                plan.successes()
            ),
            &dir.join(format!("{}-{}-task{k}.svg", bench.key(), method.key())),
        )?;
        if k == 0 && bench == Bench::Kinova {
            let feasible: Vec<bool> = plan.verdicts.iter().map(|v| v.success()).collect();
            let view = PlanView {
                bench,
                title: String::new(),
                normaliser: &normaliser,
                task: &plan.task,
                raw: &plan.raw,
                projected: &plan.projected,
                motions: &plan.motions,
                feasible: &feasible,
            };
            draw_plan(
                &view,
                &dir.join(format!("kinova-{}-task0-arm.svg", method.key())),
            )?;
        }
    }
    if method == Method::XFlowMp {
        let at = [0.25, 0.5, 0.75, 0.9];
        let first = groups.first().or_missing("no tasks to draw")?;
        let plan = planner.plan_recording(&first.task, 10, 2000, &at)?;
        let layout = planner.layout();
        for snap in &plan.snapshots {
            let rows: Vec<Vec<f32>> = snap
                .state
                .chunks(layout.width())
                .map(<[f32]>::to_vec)
                .collect();
            let batch = MotionBatch::from_rows(layout, &rows)?;
            // Under the task's experts, so that the picture shows where the states are going;
            // purple, apart from the arm's red end pose and goal.
            canvas.draw(
                &normaliser,
                &[
                    FigureLayer {
                        motions: &batch,
                        rgb: [148, 103, 189],
                        opacity: 0.6,
                        label: "states",
                    },
                    FigureLayer {
                        motions: &first.experts,
                        rgb: [60, 60, 60],
                        opacity: 0.9,
                        label: "experts",
                    },
                ],
                &first.task,
                &format!(
                    "XFlowMP evolution at s = {:.2}: {} states (purple), experts (dark grey)",
                    snap.s,
                    batch.batch()
                ),
                &dir.join(format!(
                    "{}-xflowmp-evolution-s{:.2}.svg",
                    bench.key(),
                    snap.s
                )),
            )?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::benchmark::{load_planner, shipped_weights};

    #[test]
    fn the_arm_gets_the_papers_figures_from_the_shipped_weights() {
        let weights = shipped_weights(Bench::Kinova, Method::XFlowMp);
        let mut planner = load_planner(Bench::Kinova, &weights, None).unwrap();
        let data = Bench::Kinova.dataset(false).unwrap();
        let groups = &data.test.by_task()[..1];
        let dir = std::env::temp_dir().join(format!("xflowmp-figures-{}", std::process::id()));
        draw_figures(&mut planner, Bench::Kinova, Method::XFlowMp, groups, &dir).unwrap();
        let read = |name: &str| {
            std::fs::read_to_string(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
        };
        // Figure 3: every sample's end-effector path over the experts', in two views.
        let samples = read("kinova-xflowmp-task0.svg");
        assert!(samples.contains("xflowmp — test task 0: experts (grey), samples (blue)"));
        assert!(samples.contains("of 25 feasible"));
        let paths = |colour: &str| samples.matches(colour).count();
        // 25 samples and one legend entry, in each of the two views.
        assert_eq!(paths("stroke=\"#1F77B4\""), 2 * (25 + 1));
        // The one sample with its joint profiles.
        assert!(read("kinova-xflowmp-task0-arm.svg").contains("joint_7"));
        // Figure 2: the states at four flow times.
        for s in ["0.25", "0.50", "0.75", "0.90"] {
            let svg = read(&format!("kinova-xflowmp-evolution-s{s}.svg"));
            assert!(
                svg.contains(&format!("XFlowMP evolution at s = {s}: 10 states")),
                "{s}"
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
