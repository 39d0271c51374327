//! `xflowmp.Normaliser`: physical ↔ normalised units of a data set (design §2).

use numpy::{IntoPyArray, PyArray1, PyArrayDyn, PyArrayMethods};
use pyo3::prelude::*;
use xflowmp_motion::{MotionLayout, Normaliser};

use crate::arrays::{motions, vector};
use crate::errors::{argument, motion_error};

/// A data set's normaliser: positions `q̃ = (q − c)/r` in `[-1, 1]`, time `u = t/T`, so
/// velocities scale by `T/r` and accelerations by `T²/r`. The metrics are defined in
/// normalised units.
#[pyclass(name = "Normaliser", module = "xflowmp", frozen)]
pub struct PyNormaliser {
    pub(crate) inner: Normaliser,
}

impl PyNormaliser {
    /// Motions `[n, L, 3d]` or `[L, 3d]` rewritten in place by `forward` (normalise) or back.
    fn transform<'py>(
        &self,
        obj: &Bound<'py, PyAny>,
        arg: &str,
        forward: bool,
    ) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let py = obj.py();
        let m = motions(obj, arg, Some(self.inner.dof()))?;
        let layout = MotionLayout::new(m.len, m.dof).map_err(motion_error)?;
        let n = m.rows.len();
        let mut flat = Vec::with_capacity(n * layout.width());
        for mut row in m.rows {
            if forward {
                self.inner.normalise_motion(&layout, &mut row)
            } else {
                self.inner.denormalise_motion(&layout, &mut row)
            }
            .map_err(motion_error)?;
            flat.extend(row);
        }
        let shape: Vec<usize> = if m.single {
            vec![m.len, 3 * m.dof]
        } else {
            vec![n, m.len, 3 * m.dof]
        };
        flat.into_pyarray(py).reshape(shape)
    }
}

#[pymethods]
impl PyNormaliser {
    /// A normaliser of centre `c` and radius `r > 0` per coordinate and duration `T > 0` (s).
    #[new]
    fn new(center: &Bound<'_, PyAny>, radius: &Bound<'_, PyAny>, duration: f64) -> PyResult<Self> {
        let c = vector(center, "center", None)?;
        let r = vector(radius, "radius", Some(c.len()))?;
        if !(duration.is_finite() && duration > 0.0) {
            return Err(argument(
                "duration",
                format!("{duration}: it must be finite and > 0"),
            ));
        }
        Ok(Self {
            inner: Normaliser::new(c, r, duration).map_err(motion_error)?,
        })
    }

    /// Centre `c` per coordinate, physical units.
    #[getter]
    fn center<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.center.clone().into_pyarray(py)
    }

    /// Radius `r` per coordinate, physical units.
    #[getter]
    fn radius<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.radius.clone().into_pyarray(py)
    }

    /// Duration `T` of a motion, seconds.
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.duration
    }

    /// Degrees of freedom `d`.
    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }

    /// Physical motions `[n, L, 3d]` (or `[L, 3d]`) in normalised units (float32).
    fn normalise<'py>(&self, motions: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        self.transform(motions, "motions", true)
    }

    /// Normalised motions `[n, L, 3d]` (or `[L, 3d]`) in physical units (float32).
    fn denormalise<'py>(
        &self,
        motions: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        self.transform(motions, "motions", false)
    }

    fn __repr__(&self) -> String {
        format!(
            "Normaliser(center = {:?}, radius = {:?}, duration = {})",
            self.inner.center, self.inner.radius, self.inner.duration
        )
    }
}
