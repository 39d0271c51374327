//! # xflowmp-py
//!
//! The `xflowmp` Python package: the Rust planner of a weights file with its recorded settings
//! and benchmark environment (`Planner.from_weights`, `Planner.plan`, the GIL released while it
//! plans), the benchmarks' environments (`Environment`: collision check, signed distance,
//! clearance cost and gradient), the metrics (`mmd`, `jerkiness`, `energy`), the Kinova Gen3's
//! kinematics (`Gen3`: FK, Jacobian, IK) and the ROS `JointTrajectory` export
//! (`ros_joint_trajectory`), all on numpy arrays.
//!
//! Every argument is checked before Rust sees it (dtype, shape, finiteness) and every error is
//! a Python exception of its own class, carrying the Rust error's message
//! ([`errors`]). Built by maturin: `pip install ./crates/xflowmp-py`; the stubs are
//! `xflowmp.pyi` beside this crate's manifest.

mod arrays;
mod env;
mod errors;
mod kinova;
mod metrics;
mod normaliser;
mod planner;

use pyo3::prelude::*;

/// XFlowMP from Python: plan task-conditioned robot motions with the Rust planner.
#[pymodule]
#[pyo3(name = "xflowmp")]
fn xflowmp_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<planner::PyPlanner>()?;
    m.add_class::<planner::PyPlan>()?;
    m.add_class::<env::PyEnvironment>()?;
    m.add_class::<normaliser::PyNormaliser>()?;
    m.add_class::<kinova::PyGen3>()?;
    m.add_function(wrap_pyfunction!(metrics::mmd, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::jerkiness, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::energy, m)?)?;
    m.add_function(wrap_pyfunction!(kinova::ros_joint_trajectory, m)?)?;
    errors::register(m)?;
    Ok(())
}
