//! SVG plots of a RobotPointMass environment with motions drawn over it (plotters, SVG
//! backend only: no font or system library is needed).

use std::path::Path;

use plotters::prelude::*;
use xflowmp_motion::{Channel, MotionBatch, Normaliser, Task};
use xflowmp_world::{Env2D, Obstacle};

use crate::dataset::write_atomic;
use crate::DataError;

/// A set of motions drawn in one colour (e.g. the experts, or generated samples).
#[derive(Debug, Clone, Copy)]
pub struct Layer<'a> {
    /// Motions in normalised units.
    pub motions: &'a MotionBatch,
    /// Line colour, RGB.
    pub rgb: [u8; 3],
    /// Line opacity in `[0, 1]`.
    pub opacity: f64,
}

fn perr(e: impl std::fmt::Display) -> DataError {
    DataError::Plot(e.to_string())
}

/// Draws the environment (workspace, obstacles), every layer's position paths (denormalised
/// with `normaliser` into workspace coordinates) and the tasks' starts (green) and goals (red);
/// returns the SVG text.
pub fn plot_motions_svg(
    env: &Env2D,
    normaliser: &Normaliser,
    layers: &[Layer<'_>],
    tasks: &[Task],
    title: &str,
) -> Result<String, DataError> {
    if normaliser.dof() != 2 {
        return Err(DataError::InvalidConfig(format!(
            "a 2-D plot needs a 2-D normaliser, got {} coordinates",
            normaliser.dof()
        )));
    }
    for l in layers {
        if l.motions.layout().dof != 2 {
            return Err(DataError::InvalidConfig(format!(
                "a 2-D plot needs 2-D motions, got {} coordinates",
                l.motions.layout().dof
            )));
        }
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (640, 660)).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let (x0, x1) = (env.lower[0], env.upper[0]);
        let (y0, y1) = (env.lower[1], env.upper[1]);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(28)
            .y_label_area_size(36)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(perr)?;
        chart.configure_mesh().disable_mesh().draw().map_err(perr)?;
        let grey = RGBColor(150, 150, 150).filled();
        for o in &env.obstacles {
            match o {
                Obstacle::Sphere { center, radius } => {
                    let pts: Vec<(f64, f64)> = (0..64)
                        .map(|k| {
                            let a = std::f64::consts::TAU * k as f64 / 64.0;
                            (center[0] + radius * a.cos(), center[1] + radius * a.sin())
                        })
                        .collect();
                    chart
                        .draw_series(std::iter::once(Polygon::new(pts, grey)))
                        .map_err(perr)?;
                }
                Obstacle::Box { center, half } => {
                    let r = Rectangle::new(
                        [
                            (center[0] - half[0], center[1] - half[1]),
                            (center[0] + half[0], center[1] + half[1]),
                        ],
                        grey,
                    );
                    chart.draw_series(std::iter::once(r)).map_err(perr)?;
                }
            }
        }
        for layer in layers {
            let lay = layer.motions.layout();
            let color = RGBColor(layer.rgb[0], layer.rgb[1], layer.rgb[2])
                .mix(layer.opacity.clamp(0.0, 1.0))
                .stroke_width(1);
            for i in 0..layer.motions.batch() {
                let row = layer.motions.row_vec(i);
                let pts = (0..lay.len)
                    .map(|l| {
                        let q = [
                            row[lay.index(l, Channel::Position, 0)],
                            row[lay.index(l, Channel::Position, 1)],
                        ];
                        normaliser.denormalise_position(&q).map(|p| (p[0], p[1]))
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                chart
                    .draw_series(LineSeries::new(pts, color))
                    .map_err(perr)?;
            }
        }
        for t in tasks {
            let s = normaliser.denormalise_position(&t.start)?;
            let g = normaliser.denormalise_position(&t.goal)?;
            chart
                .draw_series([
                    Circle::new((s[0], s[1]), 5, GREEN.filled()),
                    Circle::new((g[0], g[1]), 5, RED.filled()),
                ])
                .map_err(perr)?;
        }
        root.present().map_err(perr)?;
    }
    Ok(svg)
}

/// [`plot_motions_svg`] written atomically to `path`.
pub fn save_motions_svg(
    path: &Path,
    env: &Env2D,
    normaliser: &Normaliser,
    layers: &[Layer<'_>],
    tasks: &[Task],
    title: &str,
) -> Result<(), DataError> {
    let svg = plot_motions_svg(env, normaliser, layers, tasks, title)?;
    write_atomic(path, svg.as_bytes())
}
