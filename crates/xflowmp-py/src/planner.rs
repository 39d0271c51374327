//! `xflowmp.Planner` and `xflowmp.Plan`: the planner `cargo xtask sample` builds, from Python.

use std::path::PathBuf;
use std::sync::Mutex;

use numpy::{IntoPyArray, PyArray1, PyArray3, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use xflowmp::{DriftForm, Guidance, Planner};
use xflowmp_bench::Bench;
use xflowmp_eval::SampleVerdict;
use xflowmp_integrate::SolverConfig;
use xflowmp_motion::{MotionBatch, Normaliser, Task};
use xflowmp_nets::Model;

use crate::arrays::{count, vector};
use crate::env::{world, PyEnvironment};
use crate::errors::{argument, bench_error, error, motion_error, net_error, plan_error, Kind};
use crate::normaliser::PyNormaliser;

/// The most samples one plan may ask for (a bound on the memory a typo can claim).
const MAX_SAMPLES: u64 = 1 << 20;

/// A Python value as JSON text: a string is taken as JSON itself, anything else goes through
/// Python's `json.dumps`.
fn json_text(obj: &Bound<'_, PyAny>, arg: &str) -> PyResult<String> {
    if let Ok(s) = obj.extract::<String>() {
        return Ok(s);
    }
    let json = obj.py().import("json")?;
    json.call_method1("dumps", (obj,))
        .and_then(|s| s.extract::<String>())
        .map_err(|e| {
            argument(
                arg,
                format!("not representable as JSON: {}", e.value(obj.py())),
            )
        })
}

/// The planner of a weights file, with the sampler settings, limits and benchmark environment
/// the file records: what `cargo xtask sample` plans with.
#[pyclass(name = "Planner", module = "xflowmp", frozen)]
pub struct PyPlanner {
    planner: Mutex<Planner>,
    bench: Bench,
    normaliser: Normaliser,
    seed: u64,
    weights: PathBuf,
    num_classes: usize,
}

impl PyPlanner {
    fn with_planner<T>(&self, f: impl FnOnce(&mut Planner) -> T) -> T {
        let mut guard = self
            .planner
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        f(&mut guard)
    }
}

#[pymethods]
impl PyPlanner {
    /// Loads a weights file with the settings recorded in it (solver, guidance, projection,
    /// repair, limits) and the environment of the benchmark it records, exactly as
    /// `cargo xtask sample` does; keyword arguments replace one recorded setting each.
    ///
    /// - `solver`: a dict or JSON text, e.g. `{"solver": "rk4", "steps": 50}`; the drift form
    ///   becomes the SDE for a stochastic solver, else the probability flow (as `--solver`).
    /// - `guidance`: `"off"` (or `False`) for the unguided sampler, or a dict / JSON text with
    ///   `start`, `strength`, `clearance`, `smoothing`, `iterations` (optionally `stride`).
    /// - `tracking`: β of the state-tracking projection (0 projects the positions alone).
    /// - `seed`: the noise seed `plan` uses when it is given none (default 0).
    /// - `bench`: `"rpm"`, `"lasa"` or `"kinova"`, for a file that records no benchmark (it
    ///   must agree with one that does).
    #[staticmethod]
    #[pyo3(signature = (path, *, solver = None, guidance = None, tracking = None, seed = None, bench = None))]
    #[pyo3(
        text_signature = "(path, *, solver=None, guidance=None, tracking=None, seed=0, bench=None)"
    )]
    fn from_weights(
        py: Python<'_>,
        path: PathBuf,
        solver: Option<&Bound<'_, PyAny>>,
        guidance: Option<&Bound<'_, PyAny>>,
        tracking: Option<f64>,
        seed: Option<&Bound<'_, PyAny>>,
        bench: Option<&str>,
    ) -> PyResult<Self> {
        let seed = seed.map_or(Ok(0), |s| count(s, "seed", u64::MAX))?;
        if !path.is_file() {
            return Err(error(
                Kind::WeightsNotFound,
                format!("path: no weights file at {}", path.display()),
            ));
        }
        let solver = solver.map(|s| json_text(s, "solver")).transpose()?;
        let guidance = match guidance {
            None => None,
            Some(g) if g.extract::<bool>().is_ok_and(|b| !b) => Some(None),
            Some(g) if g.extract::<String>().is_ok_and(|s| s.trim() == "off") => Some(None),
            Some(g) => Some(Some(json_text(g, "guidance")?)),
        };
        let weights = path.clone();
        let model = py.detach(move || Model::load(&path)).map_err(net_error)?;
        let given = bench
            .map(|b| b.parse::<Bench>().map_err(|e| argument("bench", e)))
            .transpose()?;
        let recorded_bench = Bench::recorded_in(&model).map_err(|e| {
            error(
                Kind::Net,
                format!("the weights' training record: {}", xflowmp_bench::chain(&e)),
            )
        })?;
        let bench = match (given, recorded_bench) {
            (Some(given), Some(trained)) if given != trained => {
                return Err(argument(
                    "bench",
                    format!(
                        "the weights were trained on '{}', not '{}'",
                        trained.key(),
                        given.key()
                    ),
                ))
            }
            (Some(b), _) | (None, Some(b)) => b,
            (None, None) => {
                return Err(argument(
                    "bench",
                    "the weights record no benchmark; give bench='rpm', 'lasa' or 'kinova'",
                ))
            }
        };
        let recorded = xflowmp::recorded_limits(&model).map_err(plan_error)?;
        let num_classes = model.field.unet().config().num_classes;
        let mut planner = Planner::from_model_recorded(model).map_err(plan_error)?;
        if let Some(text) = solver {
            let config: SolverConfig = serde_json::from_str(&text)
                .map_err(|e| argument("solver", format!("{text}: {e}")))?;
            planner.settings.form = if config.is_stochastic() {
                DriftForm::Sde
            } else {
                DriftForm::ProbabilityFlow
            };
            planner.settings.solver = config;
        }
        if let Some(g) = guidance {
            planner.settings.guidance = match g {
                None => None,
                Some(text) => {
                    let g: Guidance = serde_json::from_str(&text).map_err(|e| {
                        argument(
                            "guidance",
                            format!(
                                "{text}: {e}; expected 'off' or start, strength, clearance, \
                                 smoothing, iterations (and optionally stride)"
                            ),
                        )
                    })?;
                    Some(g)
                }
            };
        }
        if let Some(beta) = tracking {
            planner.settings.derivative_tracking = beta;
        }
        planner.settings.validate().map_err(plan_error)?;
        let normaliser = planner
            .normaliser()
            .cloned()
            .ok_or_else(|| error(Kind::Net, "the weights file records no normaliser"))?;
        let planner = bench
            .equip(planner, recorded.as_ref())
            .map_err(bench_error)?;
        Ok(Self {
            planner: Mutex::new(planner),
            bench,
            normaliser,
            seed,
            weights,
            num_classes,
        })
    }

    /// Plans `n` motions (default 25) from `start` to `goal` (physical units, `(d,)` each) with noise drawn
    /// from `seed` (default: the planner's, `from_weights(..., seed=)`); `shape` is LASA's
    /// shape id. The GIL is released while it plans.
    #[pyo3(signature = (start, goal, n = None, seed = None, shape = None))]
    #[pyo3(text_signature = "(self, start, goal, n=25, seed=None, shape=None)")]
    fn plan(
        &self,
        py: Python<'_>,
        start: &Bound<'_, PyAny>,
        goal: &Bound<'_, PyAny>,
        n: Option<&Bound<'_, PyAny>>,
        seed: Option<&Bound<'_, PyAny>>,
        shape: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyPlan> {
        let n = n.map_or(Ok(25), |n| count(n, "n", MAX_SAMPLES))? as usize;
        let seed = seed.map(|s| count(s, "seed", u64::MAX)).transpose()?;
        let shape = shape
            .map(|s| count(s, "shape", u32::MAX.into()).map(|s| s as usize))
            .transpose()?;
        let d = self.normaliser.dof();
        let start = vector(start, "start", Some(d))?;
        let goal = vector(goal, "goal", Some(d))?;
        if n == 0 {
            return Err(argument("n", "0 samples; plan at least one"));
        }
        match (self.num_classes, shape) {
            (0, Some(s)) => {
                return Err(argument(
                    "shape",
                    format!("{s} given, but the model is not class-conditioned"),
                ))
            }
            (k, None) if k > 0 => {
                return Err(argument(
                    "shape",
                    format!("the model needs a shape id in 0..{k}"),
                ))
            }
            (k, Some(s)) if s >= k => {
                return Err(argument("shape", format!("{s} is outside 0..{k}")))
            }
            _ => {}
        }
        let seed = seed.unwrap_or(self.seed);
        let task = Task::with_class(
            self.normaliser
                .normalise_position(&start)
                .map_err(motion_error)?,
            self.normaliser
                .normalise_position(&goal)
                .map_err(motion_error)?,
            shape,
        )
        .map_err(motion_error)?;
        let plan = py
            .detach(|| self.with_planner(|p| p.plan(&task, n, seed)))
            .map_err(plan_error)?;
        let physical = |b: &MotionBatch| -> PyResult<Bound<'_, PyArray3<f32>>> {
            let rows = xflowmp::Plan::to_physical(b, &self.normaliser).map_err(plan_error)?;
            let layout = b.layout();
            let flat: Vec<f32> = rows.into_iter().flatten().collect();
            flat.into_pyarray(py)
                .reshape([b.batch(), layout.len, layout.width() / layout.len])
        };
        let timing = PyDict::new(py);
        timing.set_item("integrate_s", plan.timing.integrate_s)?;
        timing.set_item("project_s", plan.timing.project_s)?;
        timing.set_item("repair_s", plan.timing.repair_s)?;
        timing.set_item("total_s", plan.timing.total_s)?;
        Ok(PyPlan {
            motions: physical(&plan.motions)?.unbind(),
            projected: physical(&plan.projected)?.unbind(),
            raw: physical(&plan.raw)?.unbind(),
            verdicts: verdicts(py, &plan.verdicts)?.unbind(),
            projected_verdicts: verdicts(py, &plan.projected_verdicts)?.unbind(),
            raw_verdicts: verdicts(py, &plan.raw_verdicts)?.unbind(),
            feasible: plan
                .verdicts
                .iter()
                .map(SampleVerdict::success)
                .collect::<Vec<_>>()
                .into_pyarray(py)
                .unbind(),
            repaired: plan.repaired.clone().into_pyarray(py).unbind(),
            repair_errors: plan
                .repair_errors
                .iter()
                .map(|e| e.as_ref().map(ToString::to_string))
                .collect(),
            projection_errors: plan
                .projection
                .iter()
                .map(|p| {
                    p.as_ref()
                        .and_then(|r| r.as_ref().err())
                        .map(ToString::to_string)
                })
                .collect(),
            timing: timing.unbind(),
            field_evaluations: plan.solver.field_evals,
            score_evaluations: plan.score_evals,
            seed,
            duration_s: self.normaliser.duration,
        })
    }

    /// The benchmark whose environment judges the plans: `"rpm"`, `"lasa"` or `"kinova"`.
    #[getter]
    fn bench(&self) -> &'static str {
        self.bench.key()
    }

    /// The weights file.
    #[getter]
    fn weights(&self) -> PathBuf {
        self.weights.clone()
    }

    /// The seed `plan` uses when given none.
    #[getter]
    fn seed(&self) -> u64 {
        self.seed
    }

    /// Degrees of freedom `d`.
    #[getter]
    fn dof(&self) -> usize {
        self.normaliser.dof()
    }

    /// Horizon `L` of the motions.
    #[getter]
    fn horizon(&self) -> usize {
        self.with_planner(|p| p.layout().len)
    }

    /// Number of task classes (LASA shapes; 0 when the model is not class-conditioned).
    #[getter]
    fn num_classes(&self) -> usize {
        self.num_classes
    }

    /// The sampler settings in force, as a dict (the JSON of `SamplerSettings`).
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let text = self.with_planner(|p| serde_json::to_string(&p.settings));
        let text = text.map_err(|e| error(Kind::Settings, e.to_string()))?;
        py.import("json")?.call_method1("loads", (text,))
    }

    /// The data normaliser of the weights (physical ↔ normalised units).
    #[getter]
    fn normaliser(&self) -> PyNormaliser {
        PyNormaliser {
            inner: self.normaliser.clone(),
        }
    }

    /// The benchmark's collision checker in physical units (the plans' judge).
    #[getter]
    fn environment(&self) -> PyResult<PyEnvironment> {
        Ok(PyEnvironment {
            world: world(self.bench, &self.normaliser)?,
        })
    }

    fn __repr__(&self) -> String {
        format!(
            "Planner({}, bench = {}, d = {}, L = {})",
            self.weights.display(),
            self.bench.key(),
            self.dof(),
            self.horizon()
        )
    }
}

/// The verdicts of a plan stage as a dict of arrays `(n,)`: `collision_free`,
/// `within_limits`, `goal_error`, `start_error` (normalised units) and `success`.
fn verdicts<'py>(py: Python<'py>, v: &[SampleVerdict]) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    let bools = |f: fn(&SampleVerdict) -> bool| -> Bound<'py, PyArray1<bool>> {
        v.iter().map(f).collect::<Vec<_>>().into_pyarray(py)
    };
    out.set_item("collision_free", bools(|s| s.collision_free))?;
    out.set_item("within_limits", bools(|s| s.within_limits))?;
    out.set_item("success", bools(SampleVerdict::success))?;
    out.set_item(
        "goal_error",
        v.iter()
            .map(|s| s.goal_error)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    out.set_item(
        "start_error",
        v.iter()
            .map(|s| s.start_error)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    Ok(out)
}

/// The samples of one task and what became of them, physical units (positions as the data
/// set's, velocities and accelerations per second). Motions are float32 arrays `[n, L, 3d]`,
/// channels last: `[..., :d]` positions, `[..., d:2d]` velocities, `[..., 2d:]` accelerations.
#[pyclass(name = "Plan", module = "xflowmp", frozen)]
pub struct PyPlan {
    /// Final motions: projected, and repaired where a sample still collided.
    #[pyo3(get)]
    motions: Py<PyArray3<f32>>,
    /// The motions after the dynamic-limit projection, before any repair.
    #[pyo3(get)]
    projected: Py<PyArray3<f32>>,
    /// The motions as the integration produced them, endpoints set to the task.
    #[pyo3(get)]
    raw: Py<PyArray3<f32>>,
    /// Verdicts on `motions`: a dict of arrays `(n,)` (`collision_free`, `within_limits`,
    /// `success`, `goal_error`, `start_error`; errors in normalised units).
    #[pyo3(get)]
    verdicts: Py<PyDict>,
    /// Verdicts on `projected`.
    #[pyo3(get)]
    projected_verdicts: Py<PyDict>,
    /// Verdicts on `raw`.
    #[pyo3(get)]
    raw_verdicts: Py<PyDict>,
    /// `verdicts["success"]`: collision free, within limits and at the goal, `(n,)`.
    #[pyo3(get)]
    feasible: Py<PyArray1<bool>>,
    /// Whether the repair replaced each sample, `(n,)`.
    #[pyo3(get)]
    repaired: Py<PyArray1<bool>>,
    /// Per sample, why its repair failed (`None`: not needed, not tried, or it succeeded).
    #[pyo3(get)]
    repair_errors: Vec<Option<String>>,
    /// Per sample, why its projection failed (`None`: projected, or projection off).
    #[pyo3(get)]
    projection_errors: Vec<Option<String>>,
    /// Stage times in seconds: `integrate_s`, `project_s`, `repair_s`, `total_s`.
    #[pyo3(get)]
    timing: Py<PyDict>,
    /// Field-network passes of the integration.
    #[pyo3(get)]
    field_evaluations: usize,
    /// Score-network passes.
    #[pyo3(get)]
    score_evaluations: usize,
    /// The noise seed.
    #[pyo3(get)]
    seed: u64,
    /// Duration `T` of every motion in seconds (the time axis is `linspace(0, T, L)`).
    #[pyo3(get)]
    duration_s: f64,
}

#[pymethods]
impl PyPlan {
    /// Number of feasible final motions.
    #[getter]
    fn successes(&self, py: Python<'_>) -> PyResult<usize> {
        let f = self.feasible.bind(py).try_readonly()?;
        Ok(f.as_slice()?.iter().filter(|s| **s).count())
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let shape = self.motions.bind(py).shape().to_vec();
        Ok(format!(
            "Plan({} of {} feasible, motions {:?})",
            self.successes(py)?,
            shape[0],
            shape
        ))
    }
}
