//! SVG pictures of planned motions in two orthographic projections of the scene (top x–y,
//! side x–z), with the arm skeleton (link frame origins) at the first (green) and last (red)
//! sample:
//! * [`motion_svg`]: one motion's end-effector path and every joint profile `q_j(t)` against its
//!   limits (dashed);
//! * [`paths_svg`]: the end-effector paths of groups of motions in their own colours (samples
//!   over their experts, or the states of an integration at one flow time), the arm's
//!   counterpart of the paper's Figures 3 and 2.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::errors::{KinError, Result};
use crate::io::write_atomic;
use crate::scene::Scene;
use crate::trajectory::JointMotion;

const WIDTH: u32 = 1200;
const VIEW_HEIGHT: u32 = 440;
const JOINT_ROW_HEIGHT: u32 = 210;
const JOINT_COLUMNS: usize = 4;

fn plot_err<E: std::fmt::Display>(e: E) -> KinError {
    KinError::Plot(e.to_string())
}

/// The SVG text of `motion` in `scene`.
pub fn motion_svg(scene: &Scene, motion: &JointMotion) -> Result<String> {
    // Checks the motion's degrees of freedom against the scene's first.
    let path = end_effector_path(scene, motion)?;
    let chain = scene.chain();
    let arms = arms_at_ends(scene, motion)?;
    let series = [PathSeries {
        paths: std::slice::from_ref(&path),
        rgb: [0, 0, 255],
        opacity: 1.0,
        width: 2,
        label: "end effector",
    }];
    let rows = motion.dof().div_ceil(JOINT_COLUMNS);
    let height = VIEW_HEIGHT + rows as u32 * JOINT_ROW_HEIGHT;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let (upper, lower) = root.split_vertically(VIEW_HEIGHT);
        let views = upper.split_evenly((1, 2));
        let view = |k: usize, axes, caption, y_desc| {
            draw_projection(&views[k], scene, &series, &arms, axes, caption, y_desc)
        };
        view(0, (0, 1), "top view (x–y)", "y (m)")?;
        view(1, (0, 2), "side view (x–z)", "z (m)")?;
        let panels = lower.split_evenly((rows, JOINT_COLUMNS));
        let (lo, hi) = scene.joint_limits();
        let names = chain.joint_names();
        for (j, panel) in panels.iter().enumerate().take(motion.dof()) {
            draw_joint(panel, motion, j, &names[j], lo[j], hi[j])?;
        }
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

/// Writes [`motion_svg`] to `path` atomically.
pub fn write_motion_svg(scene: &Scene, motion: &JointMotion, path: impl AsRef<Path>) -> Result<()> {
    write_atomic(path.as_ref(), motion_svg(scene, motion)?.as_bytes())
}

/// One group of motions [`paths_svg`] draws in one colour, named once in the legend.
#[derive(Debug, Clone, Copy)]
pub struct PathLayer<'a> {
    /// The motions (each of the scene's degrees of freedom).
    pub motions: &'a [JointMotion],
    /// Line colour.
    pub rgb: [u8; 3],
    /// Line opacity in `[0, 1]`.
    pub opacity: f64,
    /// Legend entry.
    pub label: &'a str,
}

/// The SVG text of the end-effector paths of every motion of `layers` through `scene`, in the
/// top (x–y) and side (x–z) views, layers drawn in order (the last on top), with the arm at the
/// first and last sample of the top layer's first motion, under `title`.
///
/// An empty set of motions, or a motion whose degrees of freedom are not the scene's, is a
/// [`KinError::Dimension`].
pub fn paths_svg(scene: &Scene, layers: &[PathLayer<'_>], title: &str) -> Result<String> {
    let top = layers
        .iter()
        .rev()
        .find_map(|l| l.motions.first())
        .ok_or(KinError::Dimension {
            what: "motions to draw",
            expected: 1,
            got: 0,
        })?;
    let paths: Vec<Vec<Vec<[f64; 3]>>> = layers
        .iter()
        .map(|l| {
            l.motions
                .iter()
                .map(|m| end_effector_path(scene, m))
                .collect()
        })
        .collect::<Result<_>>()?;
    let series: Vec<PathSeries<'_>> = layers
        .iter()
        .zip(&paths)
        .map(|(l, p)| PathSeries {
            paths: p,
            rgb: l.rgb,
            opacity: l.opacity,
            width: 1,
            label: l.label,
        })
        .collect();
    let arms = arms_at_ends(scene, top)?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, VIEW_HEIGHT + 40)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let root = root.titled(title, ("sans-serif", 20)).map_err(plot_err)?;
        let views = root.split_evenly((1, 2));
        for (k, (axes, caption, y_desc)) in [
            ((0, 1), "top view (x–y)", "y (m)"),
            ((0, 2), "side view (x–z)", "z (m)"),
        ]
        .into_iter()
        .enumerate()
        {
            draw_projection(&views[k], scene, &series, &arms, axes, caption, y_desc)?;
        }
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

/// Writes [`paths_svg`] to `path` atomically.
pub fn write_paths_svg(
    scene: &Scene,
    layers: &[PathLayer<'_>],
    title: &str,
    path: impl AsRef<Path>,
) -> Result<()> {
    write_atomic(path.as_ref(), paths_svg(scene, layers, title)?.as_bytes())
}

/// Paths drawn in one style by [`draw_projection`], labelled once.
struct PathSeries<'a> {
    paths: &'a [Vec<[f64; 3]>],
    rgb: [u8; 3],
    opacity: f64,
    width: u32,
    label: &'a str,
}

/// The end effector's position at every sample of `motion`.
fn end_effector_path(scene: &Scene, motion: &JointMotion) -> Result<Vec<[f64; 3]>> {
    if motion.dof() != scene.dof() {
        return Err(KinError::Dimension {
            what: "motion degrees of freedom",
            expected: scene.dof(),
            got: motion.dof(),
        });
    }
    let chain = scene.chain();
    motion
        .positions
        .iter()
        .map(|q| chain.end_pose(q).map(|p| p.translation.vector.into()))
        .collect()
}

/// The arm skeletons (link frame origins) at the first and last sample of `motion`.
fn arms_at_ends(scene: &Scene, motion: &JointMotion) -> Result<[Vec<[f64; 3]>; 2]> {
    let skeleton = |q: &[f64]| -> Result<Vec<[f64; 3]>> {
        Ok(scene
            .chain()
            .forward_kinematics(q)?
            .iter()
            .map(|p| p.translation.vector.into())
            .collect())
    };
    Ok([
        skeleton(&motion.positions[0])?,
        skeleton(&motion.positions[motion.len() - 1])?,
    ])
}

/// Range `[min − pad, max + pad]` of some values.
fn span(values: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    (lo - pad, hi + pad)
}

fn draw_projection(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    scene: &Scene,
    series: &[PathSeries<'_>],
    arms: &[Vec<[f64; 3]>; 2],
    (a, b): (usize, usize),
    caption: &str,
    y_desc: &str,
) -> Result<()> {
    // The view spans the shelf (not the floor slab) and the paths.
    let shelf: Vec<[f64; 3]> = scene
        .cells()
        .iter()
        .flat_map(|c| [c.min, c.max])
        .chain(
            series
                .iter()
                .flat_map(|s| s.paths.iter().flatten().copied()),
        )
        .chain(arms.iter().flatten().copied())
        .collect();
    let (x0, x1) = span(shelf.iter().map(|p| p[a]), 0.12);
    let (y0, y1) = span(shelf.iter().map(|p| p[b]), 0.12);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(32)
        .y_label_area_size(44)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (m)")
        .y_desc(y_desc)
        .draw()
        .map_err(plot_err)?;
    let blocks: Vec<_> = scene.cells().iter().map(|c| c.block).collect();
    let grey = RGBColor(150, 150, 150);
    let orange = RGBColor(230, 120, 20);
    for (k, o) in scene.obstacles().iter().enumerate() {
        // The floor slab would only frame the picture.
        if scene.config().floor && k == 0 {
            continue;
        }
        let colour = if blocks.contains(o) { orange } else { grey };
        let c = o.corners();
        chart
            .draw_series(crate::geometry::OrientedBox::edges().iter().map(|&(i, j)| {
                PathElement::new(
                    vec![(c[i][a], c[i][b]), (c[j][a], c[j][b])],
                    colour.stroke_width(1),
                )
            }))
            .map_err(plot_err)?;
    }
    let green = RGBColor(40, 160, 60);
    for (arm, colour, label) in [
        (&arms[0], green, "arm at start"),
        (&arms[1], RED, "arm at end"),
    ] {
        chart
            .draw_series(LineSeries::new(
                arm.iter().map(|p| (p[a], p[b])),
                colour.stroke_width(1),
            ))
            .map_err(plot_err)?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(1))
            });
    }
    for s in series {
        let [r, g, bl] = s.rgb;
        let style = RGBColor(r, g, bl).mix(s.opacity).stroke_width(s.width);
        for (k, path) in s.paths.iter().enumerate() {
            let drawn = chart
                .draw_series(LineSeries::new(path.iter().map(|p| (p[a], p[b])), style))
                .map_err(plot_err)?;
            if k == 0 {
                drawn
                    .label(s.label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], style));
            }
        }
    }
    // The top path's ends: of a plan's samples or experts, the task's start and goal.
    let top_path = series.iter().rev().find_map(|s| s.paths.first());
    if let Some((s, e)) = top_path.and_then(|p| Some((p.first()?, p.last()?))) {
        chart
            .draw_series([
                Circle::new((s[a], s[b]), 4, green.filled()),
                Circle::new((e[a], e[b]), 4, RED.filled()),
            ])
            .map_err(plot_err)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(plot_err)?;
    Ok(())
}

fn draw_joint(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    motion: &JointMotion,
    j: usize,
    name: &str,
    lower: f64,
    upper: f64,
) -> Result<()> {
    let t_end = motion.times[motion.len() - 1];
    let t_start = motion.times[0];
    let (q0, q1) = span(
        motion.positions.iter().map(|q| q[j]).chain([lower, upper]),
        0.1,
    );
    let mut chart = ChartBuilder::on(area)
        .caption(name, ("sans-serif", 14))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(40)
        .build_cartesian_2d(t_start..t_end.max(t_start + 1e-9), q0..q1)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("t (s)")
        .y_desc("q (rad)")
        .draw()
        .map_err(plot_err)?;
    for limit in [lower, upper] {
        chart
            .draw_series(DashedLineSeries::new(
                [(t_start, limit), (t_end, limit)],
                6,
                4,
                RED.stroke_width(1),
            ))
            .map_err(plot_err)?;
    }
    chart
        .draw_series(LineSeries::new(
            motion
                .times
                .iter()
                .zip(&motion.positions)
                .map(|(&t, q)| (t, q[j])),
            BLUE.stroke_width(2),
        ))
        .map_err(plot_err)?;
    Ok(())
}
