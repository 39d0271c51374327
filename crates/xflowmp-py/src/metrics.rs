//! The metrics of the paper (MMD, TJ, EC) on numpy arrays.

use numpy::IntoPyArray;
use pyo3::prelude::*;
use xflowmp_motion::MotionLayout;

use crate::arrays::{motions, Motions};
use crate::errors::{error, eval_error, motion_error, Kind};
use crate::normaliser::PyNormaliser;

/// Motions of argument `arg` in normalised units: as given, or normalised by `normaliser` when
/// they are physical.
fn normalised(
    obj: &Bound<'_, PyAny>,
    arg: &str,
    normaliser: Option<&PyNormaliser>,
    dof: Option<usize>,
) -> PyResult<(MotionLayout, Motions)> {
    let dof = dof.or(normaliser.map(|n| n.inner.dof()));
    let mut m = motions(obj, arg, dof)?;
    let layout = MotionLayout::new(m.len, m.dof).map_err(motion_error)?;
    if let Some(n) = normaliser {
        for row in &mut m.rows {
            n.inner
                .normalise_motion(&layout, row)
                .map_err(motion_error)?;
        }
    }
    Ok((layout, m))
}

/// Maximum mean discrepancy (the paper's Eq. 14, biased estimator, Gaussian kernels of
/// bandwidths 0.01 … 100) between `generated` and `experts` motions of one task, over their
/// flattened positions. Motions are `[n, L, 3d]` in normalised units, or physical ones with
/// their `normaliser`.
#[pyfunction]
#[pyo3(signature = (generated, experts, normaliser = None))]
pub fn mmd(
    generated: &Bound<'_, PyAny>,
    experts: &Bound<'_, PyAny>,
    normaliser: Option<PyRef<'_, PyNormaliser>>,
) -> PyResult<f64> {
    let n = normaliser.as_deref();
    let (layout, g) = normalised(generated, "generated", n, None)?;
    let (other, e) = normalised(experts, "experts", n, Some(layout.dof))?;
    if other != layout {
        return Err(error(
            Kind::Shape,
            format!(
                "experts: horizon L = {} differs from the generated motions' L = {}",
                other.len, layout.len
            ),
        ));
    }
    xflowmp_eval::mmd(&layout, &g.rows, &e.rows).map_err(eval_error)
}

/// One number per motion by `f`: a float for a single motion `[L, 3d]`, an array `(n,)` for
/// `[n, L, 3d]`.
fn per_motion<'py>(
    py: Python<'py>,
    obj: &Bound<'py, PyAny>,
    normaliser: Option<&PyNormaliser>,
    f: fn(&MotionLayout, &[f32]) -> Result<f64, xflowmp_eval::EvalError>,
) -> PyResult<Bound<'py, PyAny>> {
    let (layout, m) = normalised(obj, "motions", normaliser, None)?;
    let values = m
        .rows
        .iter()
        .map(|row| f(&layout, row).map_err(eval_error))
        .collect::<PyResult<Vec<f64>>>()?;
    if m.single {
        Ok(values[0].into_pyobject(py)?.into_any())
    } else {
        Ok(values.into_pyarray(py).into_any())
    }
}

/// Trajectory jerkiness `TJ = ∫₀¹ ‖q̈(u)‖² du` (Eq. 15, normalised time) of each motion, from
/// the second differences of its positions: a float for `[L, 3d]`, an array `(n,)` for
/// `[n, L, 3d]`. Normalised units, or physical motions with their `normaliser`.
#[pyfunction]
#[pyo3(signature = (motions, normaliser = None))]
pub fn jerkiness<'py>(
    py: Python<'py>,
    motions: &Bound<'py, PyAny>,
    normaliser: Option<PyRef<'_, PyNormaliser>>,
) -> PyResult<Bound<'py, PyAny>> {
    per_motion(py, motions, normaliser.as_deref(), xflowmp_eval::jerkiness)
}

/// Energy `EC = ∫₀¹ ‖q̇(u)‖² du` (Eq. 16, normalised time) of each motion, from the first
/// differences of its positions; shapes and units as [`jerkiness`].
#[pyfunction]
#[pyo3(signature = (motions, normaliser = None))]
pub fn energy<'py>(
    py: Python<'py>,
    motions: &Bound<'py, PyAny>,
    normaliser: Option<PyRef<'_, PyNormaliser>>,
) -> PyResult<Bound<'py, PyAny>> {
    per_motion(py, motions, normaliser.as_deref(), xflowmp_eval::energy)
}
