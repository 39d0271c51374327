//! An SVG picture of a planned motion: the end-effector path through the scene in two
//! orthographic projections (top x–y, side x–z), with the arm skeleton (link frame origins) at
//! the first (green) and last (red) sample, and every joint profile `q_j(t)` against its limits
//! (dashed).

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
    if motion.dof() != scene.dof() {
        return Err(KinError::Dimension {
            what: "motion degrees of freedom",
            expected: scene.dof(),
            got: motion.dof(),
        });
    }
    let chain = scene.chain();
    let path: Vec<[f64; 3]> = motion
        .positions
        .iter()
        .map(|q| chain.end_pose(q).map(|p| p.translation.vector.into()))
        .collect::<Result<_>>()?;
    let skeleton = |q: &[f64]| -> Result<Vec<[f64; 3]>> {
        Ok(chain
            .forward_kinematics(q)?
            .iter()
            .map(|p| p.translation.vector.into())
            .collect())
    };
    let arms = [
        skeleton(&motion.positions[0])?,
        skeleton(&motion.positions[motion.len() - 1])?,
    ];
    let rows = motion.dof().div_ceil(JOINT_COLUMNS);
    let height = VIEW_HEIGHT + rows as u32 * JOINT_ROW_HEIGHT;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let (upper, lower) = root.split_vertically(VIEW_HEIGHT);
        let views = upper.split_evenly((1, 2));
        let view = |k: usize, axes, caption, y_desc| {
            draw_projection(&views[k], scene, &path, &arms, axes, caption, y_desc)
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
    path: &[[f64; 3]],
    arms: &[Vec<[f64; 3]>; 2],
    (a, b): (usize, usize),
    caption: &str,
    y_desc: &str,
) -> Result<()> {
    // The view spans the shelf (not the floor slab) and the path.
    let shelf: Vec<[f64; 3]> = scene
        .cells()
        .iter()
        .flat_map(|c| [c.min, c.max])
        .chain(path.iter().copied())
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
    chart
        .draw_series(LineSeries::new(
            path.iter().map(|p| (p[a], p[b])),
            BLUE.stroke_width(2),
        ))
        .map_err(plot_err)?
        .label("end effector")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLUE.stroke_width(2)));
    if let (Some(s), Some(e)) = (path.first(), path.last()) {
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
