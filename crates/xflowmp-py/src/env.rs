//! The benchmarks' worlds: `xflowmp.Environment`, the collision checker of a benchmark
//! (`xflowmp_bench`'s, which the planner is judged in) with its signed distance, trajectory
//! check and clearance cost in physical units.

use numpy::{IntoPyArray, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use xflowmp_bench::{gen3_checker, Bench, BoundsOnly};
use xflowmp_motion::Normaliser;
use xflowmp_world::checker::first_collision;
use xflowmp_world::cost::clearance_cost;
use xflowmp_world::{CollisionChecker, Env2D, EnvKind, ShelfChecker};

use crate::arrays::{floats, shape_error, Floats};
use crate::errors::{argument, bench_error, world_error};

/// The benchmark's collision checker in physical units, as [`Bench::environment`] judges it.
pub fn world(bench: Bench, normaliser: &Normaliser) -> PyResult<World> {
    Ok(match bench {
        Bench::Rpm => World::Points(Env2D::default()),
        Bench::Lasa => World::Bounds(BoundsOnly::of(normaliser)),
        Bench::Kinova => World::Shelf(Box::new(gen3_checker().map_err(bench_error)?.clone())),
    })
}

/// One of the worlds of the benchmarks, physical units.
#[derive(Debug, Clone)]
pub enum World {
    /// A RobotPointMass environment.
    Points(Env2D),
    /// A box without obstacles.
    Bounds(BoundsOnly),
    /// The Kinova Gen3 in front of the shelf, in joint space.
    Shelf(Box<ShelfChecker>),
}

impl World {
    fn checker(&self) -> &dyn CollisionChecker {
        match self {
            World::Points(c) => c,
            World::Bounds(c) => c,
            World::Shelf(c) => c.as_ref(),
        }
    }

    fn name(&self) -> String {
        match self {
            World::Points(e) => e.kind.name().to_string(),
            World::Bounds(_) => "bounds only".into(),
            World::Shelf(_) => "Kinova Gen3 shelf".into(),
        }
    }
}

/// A collision checker of one of the benchmarks' worlds, in physical units (the data set's
/// positions for the 2-D worlds, radians for the arm).
///
/// A configuration is free when it lies inside the bounds and its signed distance to the
/// nearest obstacle exceeds the margin. Configurations are arrays `(d,)` or batches `(m, d)`;
/// trajectories are positions `(L, d)` or motions `(L, 3d)` (the positions are read), or
/// batches of either.
#[pyclass(name = "Environment", module = "xflowmp", frozen)]
pub struct PyEnvironment {
    pub(crate) world: World,
}

/// Per-configuration results of a batch, or one result.
enum Batch {
    One(Vec<f64>),
    Many(Vec<Vec<f64>>),
}

impl PyEnvironment {
    fn dof(&self) -> usize {
        self.world.checker().dof()
    }

    /// Configurations `(d,)` or `(m, d)`.
    fn configurations(&self, obj: &Bound<'_, PyAny>, arg: &str) -> PyResult<Batch> {
        let d = self.dof();
        let f = floats(obj, arg)?;
        match f.shape[..] {
            [n] if n == d => Ok(Batch::One(f.values)),
            [_, n] if n == d => Ok(Batch::Many(
                f.values.chunks_exact(d).map(<[f64]>::to_vec).collect(),
            )),
            _ => Err(shape_error(arg, &format!("({d},) or (m, {d})"), &f.shape)),
        }
    }

    /// Trajectories: positions `(L, d)` or motions `(L, 3d)`, or batches `(n, L, ·)`; each as
    /// its positions `L × d`, flat.
    fn trajectories(&self, obj: &Bound<'_, PyAny>, arg: &str) -> PyResult<(Vec<Vec<f64>>, bool)> {
        let d = self.dof();
        let Floats { values, shape } = floats(obj, arg)?;
        let (n, len, width, single) = match shape[..] {
            [l, w] => (1, l, w, true),
            [n, l, w] => (n, l, w, false),
            _ => (0, 0, 0, true),
        };
        if len == 0 || n == 0 || !(width == d || width == 3 * d) {
            return Err(shape_error(
                arg,
                &format!(
                    "(L, {d}) positions, (L, {}) motions, or a batch (n, L, ·) of either",
                    3 * d
                ),
                &shape,
            ));
        }
        let rows = values
            .chunks_exact(len * width)
            .map(|m| {
                m.chunks_exact(width)
                    .flat_map(|sample| sample[..d].iter().copied())
                    .collect()
            })
            .collect();
        Ok((rows, single))
    }
}

#[pymethods]
impl PyEnvironment {
    /// A RobotPointMass environment by its MPD name: `EnvDense2D` (the benchmark's),
    /// `EnvSimple2D` or `EnvNarrowPassageDense2D`.
    #[staticmethod]
    #[pyo3(signature = (name = "EnvDense2D"))]
    fn point_mass(name: &str) -> PyResult<Self> {
        let kind = EnvKind::from_name(name).map_err(|e| argument("name", e))?;
        Ok(Self {
            world: World::Points(kind.build()),
        })
    }

    /// The Kinova Gen3 7-DoF in front of the benchmark's shelf, in joint space (radians).
    #[staticmethod]
    fn kinova() -> PyResult<Self> {
        Ok(Self {
            world: World::Shelf(Box::new(gen3_checker().map_err(bench_error)?.clone())),
        })
    }

    /// A box `[lower, upper]` without obstacles (LASA's world is the data's box).
    #[staticmethod]
    fn bounds(lower: &Bound<'_, PyAny>, upper: &Bound<'_, PyAny>) -> PyResult<Self> {
        let lo = crate::arrays::vector(lower, "lower", None)?;
        let hi = crate::arrays::vector(upper, "upper", Some(lo.len()))?;
        if lo.is_empty() {
            return Err(shape_error("lower", "(d,) with d ≥ 1", &[0]));
        }
        if let Some(j) = (0..lo.len()).find(|&j| lo[j] >= hi[j]) {
            return Err(argument(
                "upper",
                format!("upper[{j}] = {} is not above lower[{j}] = {}", hi[j], lo[j]),
            ));
        }
        Ok(Self {
            world: World::Bounds(BoundsOnly::new(lo, hi).map_err(|e| argument("upper", e))?),
        })
    }

    /// A short name (`EnvDense2D`, `Kinova Gen3 shelf`, `bounds only`).
    #[getter]
    fn name(&self) -> String {
        self.world.name()
    }

    /// Dimension `d` of a configuration.
    #[getter(dof)]
    fn py_dof(&self) -> usize {
        self.dof()
    }

    /// Lower bounds of the configuration box, `(d,)`.
    #[getter]
    fn lower<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        self.world.checker().lower().to_vec().into_pyarray(py)
    }

    /// Upper bounds of the configuration box, `(d,)`.
    #[getter]
    fn upper<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        self.world.checker().upper().to_vec().into_pyarray(py)
    }

    /// The collision margin `δ`: free means signed distance `> δ`.
    #[getter]
    fn margin(&self) -> f64 {
        self.world.checker().margin()
    }

    /// The signed distance `φ(q)` to the nearest obstacle (negative inside; `inf` without
    /// obstacles): a float for `q` of shape `(d,)`, an array `(m,)` for `(m, d)`.
    fn signed_distance<'py>(&self, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let py = q.py();
        let c = self.world.checker();
        Ok(match self.configurations(q, "q")? {
            Batch::One(q) => c.clearance(&q).into_pyobject(py)?.into_any(),
            Batch::Many(qs) => qs
                .iter()
                .map(|q| c.clearance(q))
                .collect::<Vec<_>>()
                .into_pyarray(py)
                .into_any(),
        })
    }

    /// The signed distance and its gradient `∇φ(q)`: `(float, (d,))` for `q` of shape `(d,)`,
    /// `((m,), (m, d))` for `(m, d)`.
    fn signed_distance_gradient<'py>(
        &self,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let py = q.py();
        let c = self.world.checker();
        let d = self.dof();
        match self.configurations(q, "q")? {
            Batch::One(q) => {
                let mut g = vec![0.0; d];
                let phi = c.clearance_grad(&q, &mut g);
                PyTuple::new(
                    py,
                    [
                        phi.into_pyobject(py)?.into_any(),
                        g.into_pyarray(py).into_any(),
                    ],
                )
            }
            Batch::Many(qs) => {
                let mut phi = Vec::with_capacity(qs.len());
                let mut grads = vec![0.0; qs.len() * d];
                for (q, g) in qs.iter().zip(grads.chunks_exact_mut(d)) {
                    phi.push(c.clearance_grad(q, g));
                }
                let grads = grads.into_pyarray(py).reshape([qs.len(), d])?;
                PyTuple::new(py, [phi.into_pyarray(py).into_any(), grads.into_any()])
            }
        }
    }

    /// Whether `q` is free (inside the bounds and clear of the obstacles by more than the
    /// margin): a bool for `(d,)`, a bool array `(m,)` for `(m, d)`.
    fn is_free<'py>(&self, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let py = q.py();
        let c = self.world.checker();
        Ok(match self.configurations(q, "q")? {
            Batch::One(q) => pyo3::types::PyBool::new(py, c.is_free(&q))
                .to_owned()
                .into_any(),
            Batch::Many(qs) => qs
                .iter()
                .map(|q| c.is_free(q))
                .collect::<Vec<_>>()
                .into_pyarray(py)
                .into_any(),
        })
    }

    /// The trajectory check of the benchmarks (every waypoint and 5 points inside every
    /// segment must be free): the index of the first segment (or last waypoint) in collision,
    /// `None` when the trajectory is free. A batch gives a list.
    fn first_collision<'py>(&self, trajectory: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let py = trajectory.py();
        let (rows, single) = self.trajectories(trajectory, "trajectory")?;
        let hits = rows
            .iter()
            .map(|q| first_collision(self.world.checker(), q).map_err(world_error))
            .collect::<PyResult<Vec<Option<usize>>>>()?;
        if single {
            Ok(hits[0].into_pyobject(py)?.into_any())
        } else {
            Ok(hits.into_pyobject(py)?.into_any())
        }
    }

    /// Whether a trajectory passes the collision check ([`first_collision`] finds nothing): a
    /// bool, or a bool array for a batch.
    fn is_collision_free<'py>(
        &self,
        trajectory: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let py = trajectory.py();
        let (rows, single) = self.trajectories(trajectory, "trajectory")?;
        let free = rows
            .iter()
            .map(|q| {
                Ok(first_collision(self.world.checker(), q)
                    .map_err(world_error)?
                    .is_none())
            })
            .collect::<PyResult<Vec<bool>>>()?;
        if single {
            Ok(pyo3::types::PyBool::new(py, free[0]).to_owned().into_any())
        } else {
            Ok(free.into_pyarray(py).into_any())
        }
    }

    /// The clearance cost `C = Σ_l ½ (δ + c − φ(q_l))₊²` of a trajectory's waypoints, `c` the
    /// `clearance` asked beyond the margin: a float, or an array `(n,)` for a batch.
    #[pyo3(signature = (trajectory, clearance = 0.0))]
    fn cost<'py>(
        &self,
        trajectory: &Bound<'py, PyAny>,
        clearance: f64,
    ) -> PyResult<Bound<'py, PyAny>> {
        let py = trajectory.py();
        let (rows, single) = self.trajectories(trajectory, "trajectory")?;
        check_clearance(clearance)?;
        let costs = rows
            .iter()
            .map(|q| clearance_cost(self.world.checker(), q, clearance, None).map_err(world_error))
            .collect::<PyResult<Vec<f64>>>()?;
        if single {
            Ok(costs[0].into_pyobject(py)?.into_any())
        } else {
            Ok(costs.into_pyarray(py).into_any())
        }
    }

    /// The clearance cost and its gradient with respect to the waypoints' positions:
    /// `(float, (L, d))`, or `((n,), (n, L, d))` for a batch.
    #[pyo3(signature = (trajectory, clearance = 0.0))]
    fn cost_gradient<'py>(
        &self,
        trajectory: &Bound<'py, PyAny>,
        clearance: f64,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let py = trajectory.py();
        let (rows, single) = self.trajectories(trajectory, "trajectory")?;
        check_clearance(clearance)?;
        let d = self.dof();
        let len = rows[0].len() / d;
        let mut costs = Vec::with_capacity(rows.len());
        let mut grads = vec![0.0; rows.len() * len * d];
        for (q, g) in rows.iter().zip(grads.chunks_exact_mut(len * d)) {
            costs.push(
                clearance_cost(self.world.checker(), q, clearance, Some(g)).map_err(world_error)?,
            );
        }
        if single {
            let g = grads.into_pyarray(py).reshape([len, d])?;
            PyTuple::new(py, [costs[0].into_pyobject(py)?.into_any(), g.into_any()])
        } else {
            let g = grads.into_pyarray(py).reshape([rows.len(), len, d])?;
            PyTuple::new(py, [costs.into_pyarray(py).into_any(), g.into_any()])
        }
    }

    fn __repr__(&self) -> String {
        format!("Environment({}, d = {})", self.world.name(), self.dof())
    }
}

/// The clearance of the cost: finite and `≥ 0`.
fn check_clearance(c: f64) -> PyResult<()> {
    if c.is_finite() && c >= 0.0 {
        Ok(())
    } else {
        Err(argument(
            "clearance",
            format!("{c}: it must be finite and ≥ 0"),
        ))
    }
}
