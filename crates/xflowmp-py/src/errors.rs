//! The Python exceptions of the package: one class per kind of error, each carrying the Rust
//! error's message, all under `xflowmp.XflowmpError`.
//!
//! The classes are made once per interpreter with Python's `type(name, bases, namespace)`, so a
//! class can also be a `ValueError`, `TypeError` or `FileNotFoundError` and be caught as one.
//! Every mapping below is an exhaustive `match` over the Rust enum: a new error variant does not
//! compile until it is given its class.

use pyo3::exceptions::{PyException, PyFileNotFoundError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};
use xflowmp::{PlanError, SettingsError};

/// The exception classes, in the order they are made (a base before its subclasses).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// The base of every exception of the package.
    Xflowmp,
    /// An argument with a value the call cannot use (an unknown benchmark, bad solver JSON).
    Argument,
    /// An array of the wrong shape.
    Shape,
    /// An array of the wrong dtype, or an argument of the wrong type.
    Dtype,
    /// A NaN or infinite number in an argument.
    NonFinite,
    /// `PlanError::InvalidTask`.
    InvalidTask,
    /// `PlanError::InvalidEndpoint`.
    InvalidEndpoint,
    /// `PlanError::Settings`: the base of the `SettingsError` variants below.
    Settings,
    /// `SettingsError::BadRecord`.
    BadRecord,
    /// `SettingsError::DimensionMismatch`.
    DimensionMismatch,
    /// `SettingsError::NoSamples`.
    NoSamples,
    /// `SettingsError::SplineProjectionOfGridModel`.
    SplineProjectionOfGridModel,
    /// `SettingsError::SdeNeedsStochasticSolver`.
    SdeNeedsStochasticSolver,
    /// `SettingsError::StochasticSolverNeedsSde`.
    StochasticSolverNeedsSde,
    /// `SettingsError::NoScoreNetwork`.
    NoScoreNetwork,
    /// `SettingsError::VelocityLimits`.
    VelocityLimits,
    /// `PlanError::InvalidSetting`.
    InvalidSetting,
    /// `xflowmp_world::WorldError` (`PlanError::World`).
    World,
    /// `xflowmp_bridge::BridgeError` (`PlanError::Bridge`).
    Bridge,
    /// `xflowmp_nets::NetError` (`PlanError::Net`): a weights file that cannot be used.
    Net,
    /// A weights file that does not exist.
    WeightsNotFound,
    /// `xflowmp_integrate::IntegrateError` (`PlanError::Integrate`).
    Integrate,
    /// `xflowmp_limits::LimitsError` (`PlanError::Limits`).
    Limits,
    /// `xflowmp_motion::MotionError` (`PlanError::Motion`).
    Motion,
    /// `xflowmp_eval::EvalError` (`PlanError::Eval`).
    Eval,
    /// `xflowmp_kinova::KinError`.
    Kinematics,
}

/// Where a class comes from: a base of this package or a Python builtin.
enum Base {
    Own(Kind),
    Value,
    Type,
    FileNotFound,
    Exception,
}

impl Kind {
    /// Every class, bases first.
    pub const ALL: [Kind; 26] = [
        Kind::Xflowmp,
        Kind::Argument,
        Kind::Shape,
        Kind::Dtype,
        Kind::NonFinite,
        Kind::InvalidTask,
        Kind::InvalidEndpoint,
        Kind::Settings,
        Kind::BadRecord,
        Kind::DimensionMismatch,
        Kind::NoSamples,
        Kind::SplineProjectionOfGridModel,
        Kind::SdeNeedsStochasticSolver,
        Kind::StochasticSolverNeedsSde,
        Kind::NoScoreNetwork,
        Kind::VelocityLimits,
        Kind::InvalidSetting,
        Kind::World,
        Kind::Bridge,
        Kind::Net,
        Kind::WeightsNotFound,
        Kind::Integrate,
        Kind::Limits,
        Kind::Motion,
        Kind::Eval,
        Kind::Kinematics,
    ];

    /// The class name, its bases and its docstring.
    fn spec(self) -> (&'static str, &'static [Base], &'static str) {
        use Base::*;
        match self {
            Kind::Xflowmp => (
                "XflowmpError",
                &[Exception],
                "The base class of every exception raised by xflowmp.",
            ),
            Kind::Argument => (
                "ArgumentError",
                &[Own(Kind::Xflowmp), Value],
                "An argument whose value the call cannot use; the message names the argument.",
            ),
            Kind::Shape => (
                "ShapeError",
                &[Own(Kind::Argument)],
                "An array argument of the wrong shape; the message names the argument and both shapes.",
            ),
            Kind::Dtype => (
                "DtypeError",
                &[Own(Kind::Xflowmp), Type],
                "An array of the wrong dtype (or an argument of the wrong type); the message names the argument.",
            ),
            Kind::NonFinite => (
                "NonFiniteError",
                &[Own(Kind::Argument)],
                "An argument holding NaN or an infinity; the message names the argument and the first index.",
            ),
            Kind::InvalidTask => (
                "InvalidTaskError",
                &[Own(Kind::Xflowmp), Value],
                "The task does not fit the model (dimension, class id): PlanError::InvalidTask.",
            ),
            Kind::InvalidEndpoint => (
                "InvalidEndpointError",
                &[Own(Kind::Xflowmp), Value],
                "The start or goal is outside the bounds or in collision: PlanError::InvalidEndpoint.",
            ),
            Kind::Settings => (
                "SettingsError",
                &[Own(Kind::Xflowmp), Value],
                "Settings that cannot work together, or a bad record in the weights: PlanError::Settings (xflowmp::SettingsError).",
            ),
            Kind::BadRecord => (
                "BadRecordError",
                &[Own(Kind::Settings)],
                "A JSON record of the weights file (sampler settings, limits) does not parse: SettingsError::BadRecord.",
            ),
            Kind::DimensionMismatch => (
                "DimensionMismatchError",
                &[Own(Kind::Settings)],
                "The environment's dimension is not the model's: SettingsError::DimensionMismatch.",
            ),
            Kind::NoSamples => (
                "NoSamplesError",
                &[Own(Kind::Settings)],
                "A plan of zero samples: SettingsError::NoSamples.",
            ),
            Kind::SplineProjectionOfGridModel => (
                "SplineProjectionOfGridModelError",
                &[Own(Kind::Settings)],
                "projection_space = spline on a grid model: SettingsError::SplineProjectionOfGridModel.",
            ),
            Kind::SdeNeedsStochasticSolver => (
                "SdeNeedsStochasticSolverError",
                &[Own(Kind::Settings)],
                "The SDE form with a deterministic solver: SettingsError::SdeNeedsStochasticSolver.",
            ),
            Kind::StochasticSolverNeedsSde => (
                "StochasticSolverNeedsSdeError",
                &[Own(Kind::Settings)],
                "A stochastic solver with a deterministic form: SettingsError::StochasticSolverNeedsSde.",
            ),
            Kind::NoScoreNetwork => (
                "NoScoreNetworkError",
                &[Own(Kind::Settings)],
                "A drift with a score term on a model without a score network: SettingsError::NoScoreNetwork.",
            ),
            Kind::VelocityLimits => (
                "VelocityLimitsError",
                &[Own(Kind::Settings)],
                "Velocity limits of the wrong length or not all positive: SettingsError::VelocityLimits.",
            ),
            Kind::InvalidSetting => (
                "InvalidSettingError",
                &[Own(Kind::Xflowmp), Value],
                "A sampler setting outside its range, named: PlanError::InvalidSetting.",
            ),
            Kind::World => (
                "WorldError",
                &[Own(Kind::Xflowmp)],
                "An error of the planning-time world (shapes, checks, repair): xflowmp_world::WorldError.",
            ),
            Kind::Bridge => (
                "BridgeError",
                &[Own(Kind::Xflowmp)],
                "An error of the bridge mathematics: xflowmp_bridge::BridgeError.",
            ),
            Kind::Net => (
                "NetError",
                &[Own(Kind::Xflowmp)],
                "A weights file or network that cannot be used: xflowmp_nets::NetError.",
            ),
            Kind::WeightsNotFound => (
                "WeightsNotFoundError",
                &[Own(Kind::Net), FileNotFound],
                "No weights file at the path given.",
            ),
            Kind::Integrate => (
                "IntegrateError",
                &[Own(Kind::Xflowmp)],
                "The integrator failed (a non-finite field, bad steps): xflowmp_integrate::IntegrateError.",
            ),
            Kind::Limits => (
                "LimitsError",
                &[Own(Kind::Xflowmp)],
                "The dynamic-limit projection could not be set up: xflowmp_limits::LimitsError.",
            ),
            Kind::Motion => (
                "MotionError",
                &[Own(Kind::Xflowmp)],
                "A shape or value error of the motion vocabulary: xflowmp_motion::MotionError.",
            ),
            Kind::Eval => (
                "EvalError",
                &[Own(Kind::Xflowmp)],
                "A metric that cannot be computed (an empty set, non-finite motions): xflowmp_eval::EvalError.",
            ),
            Kind::Kinematics => (
                "KinematicsError",
                &[Own(Kind::Xflowmp)],
                "A kinematics, IK or ROS-export error of the Kinova Gen3: xflowmp_kinova::KinError.",
            ),
        }
    }

    /// The class name (`ShapeError`, …).
    pub fn name(self) -> &'static str {
        self.spec().0
    }
}

static CLASSES: PyOnceLock<Vec<Py<PyType>>> = PyOnceLock::new();

/// Makes every class (once per interpreter).
fn classes(py: Python<'_>) -> PyResult<&Vec<Py<PyType>>> {
    CLASSES.get_or_try_init(py, || {
        let mut made: Vec<Py<PyType>> = Vec::with_capacity(Kind::ALL.len());
        for kind in Kind::ALL {
            let (name, bases, doc) = kind.spec();
            let mut types: Vec<Bound<'_, PyType>> = Vec::with_capacity(bases.len());
            for base in bases {
                types.push(match base {
                    Base::Own(k) => {
                        let i = Kind::ALL.iter().position(|x| x == k).unwrap_or(0);
                        made[i].bind(py).clone()
                    }
                    Base::Value => py.get_type::<PyValueError>(),
                    Base::Type => py.get_type::<PyTypeError>(),
                    Base::FileNotFound => py.get_type::<PyFileNotFoundError>(),
                    Base::Exception => py.get_type::<PyException>(),
                });
            }
            let namespace = PyDict::new(py);
            namespace.set_item("__doc__", doc)?;
            namespace.set_item("__module__", "xflowmp")?;
            let class =
                py.get_type::<PyType>()
                    .call1((name, PyTuple::new(py, types)?, namespace))?;
            made.push(class.cast_into::<PyType>()?.unbind());
        }
        Ok(made)
    })
}

/// Adds every class to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    for (kind, class) in Kind::ALL.iter().zip(classes(py)?) {
        m.add(kind.name(), class.bind(py))?;
    }
    Ok(())
}

/// An exception of class `kind` with `message`.
pub fn error(kind: Kind, message: impl Into<String>) -> PyErr {
    let message = message.into();
    Python::attach(|py| match classes(py) {
        Ok(all) => {
            let i = Kind::ALL.iter().position(|k| *k == kind).unwrap_or(0);
            PyErr::from_type(all[i].bind(py).clone(), (message,))
        }
        Err(e) => e,
    })
}

/// The class of a planner error.
pub fn plan_kind(e: &PlanError) -> Kind {
    match e {
        PlanError::InvalidTask(_) => Kind::InvalidTask,
        PlanError::InvalidEndpoint { .. } => Kind::InvalidEndpoint,
        PlanError::Settings(s) => settings_kind(s),
        PlanError::InvalidSetting { .. } => Kind::InvalidSetting,
        PlanError::World(_) => Kind::World,
        PlanError::Bridge(_) => Kind::Bridge,
        PlanError::Net(n) => net_kind(n),
        PlanError::Integrate(_) => Kind::Integrate,
        PlanError::Limits(_) => Kind::Limits,
        PlanError::Motion(_) => Kind::Motion,
        PlanError::Eval(_) => Kind::Eval,
    }
}

/// The class of a settings error: one per variant, each a `SettingsError`.
pub fn settings_kind(e: &SettingsError) -> Kind {
    match e {
        SettingsError::BadRecord { .. } => Kind::BadRecord,
        SettingsError::DimensionMismatch { .. } => Kind::DimensionMismatch,
        SettingsError::NoSamples => Kind::NoSamples,
        SettingsError::SplineProjectionOfGridModel => Kind::SplineProjectionOfGridModel,
        SettingsError::SdeNeedsStochasticSolver => Kind::SdeNeedsStochasticSolver,
        SettingsError::StochasticSolverNeedsSde => Kind::StochasticSolverNeedsSde,
        SettingsError::NoScoreNetwork { .. } => Kind::NoScoreNetwork,
        SettingsError::VelocityLimits { .. } => Kind::VelocityLimits,
    }
}

/// The class of a network error: a missing file is [`Kind::WeightsNotFound`].
pub fn net_kind(e: &xflowmp_nets::NetError) -> Kind {
    use xflowmp_nets::NetError as N;
    match e {
        N::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            Kind::WeightsNotFound
        }
        N::Config(_)
        | N::Shape { .. }
        | N::Horizon { .. }
        | N::ClassId { .. }
        | N::Task(_)
        | N::NonFinite(_)
        | N::Device(_)
        | N::Tensor { .. }
        | N::Metadata { .. }
        | N::Checksum { .. }
        | N::Format { .. }
        | N::NoCheckpoint { .. }
        | N::Io { .. }
        | N::Bridge(_)
        | N::Source(_)
        | N::Guide(_) => Kind::Net,
    }
}

/// A planner error as its exception, with the Rust message.
pub fn plan_error(e: PlanError) -> PyErr {
    error(plan_kind(&e), e.to_string())
}

/// A network error as its exception.
pub fn net_error(e: xflowmp_nets::NetError) -> PyErr {
    error(net_kind(&e), e.to_string())
}

/// A world error as [`Kind::World`].
pub fn world_error(e: xflowmp_world::WorldError) -> PyErr {
    error(Kind::World, e.to_string())
}

/// A motion error as [`Kind::Motion`].
pub fn motion_error(e: xflowmp_motion::MotionError) -> PyErr {
    error(Kind::Motion, e.to_string())
}

/// An evaluation error as [`Kind::Eval`].
pub fn eval_error(e: xflowmp_eval::EvalError) -> PyErr {
    error(Kind::Eval, e.to_string())
}

/// A kinematics error as [`Kind::Kinematics`].
pub fn kin_error(e: xflowmp_kinova::KinError) -> PyErr {
    error(Kind::Kinematics, e.to_string())
}

/// A bad argument value, `"{arg}: {message}"`.
pub fn argument(arg: &str, message: impl std::fmt::Display) -> PyErr {
    error(Kind::Argument, format!("{arg}: {message}"))
}

/// The class of an experiment-library error: the layer's class for a wrapped layer error (under
/// any context), [`Kind::Argument`] for a benchmark key or a benchmark the weights were not
/// trained on, and the base class for the rest (files, JSON, absent records). `BenchError` is
/// `#[non_exhaustive]`, so a variant added to it lands in the base class.
pub fn bench_kind(e: &xflowmp_bench::BenchError) -> Kind {
    use xflowmp_bench::BenchError as B;
    match e {
        B::Context { source, .. } => bench_kind(source),
        B::Plan(p) => plan_kind(p),
        B::Nets(n) => net_kind(n),
        B::World(_) => Kind::World,
        B::Limits(_) => Kind::Limits,
        B::Motion(_) => Kind::Motion,
        B::Eval(_) => Kind::Eval,
        B::Kinova(_) => Kind::Kinematics,
        B::Bridge(_) => Kind::Bridge,
        B::Integrate(_) => Kind::Integrate,
        B::OtherBenchmark { .. } | B::UnknownBenchmark(_) => Kind::Argument,
        _ => Kind::Xflowmp,
    }
}

/// An experiment-library error as its exception, with the whole chain of messages.
pub fn bench_error(e: xflowmp_bench::BenchError) -> PyErr {
    error(bench_kind(&e), xflowmp_bench::chain(&e))
}
