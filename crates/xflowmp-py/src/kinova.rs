//! `xflowmp.Gen3`: the Kinova Gen3 7-DoF's kinematics (FK, Jacobian, IK), and the ROS
//! `JointTrajectory` export of a joint motion as a dict.

use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::prelude::*;
use xflowmp_kinova::nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};
use xflowmp_kinova::{Chain, IkConfig, JointMotion, JointTrajectory, GEN3_HOME};
use xflowmp_motion::MotionLayout;

use crate::arrays::{count, floats, motions, shape_error, vector};
use crate::errors::{argument, error, kin_error, motion_error, Kind};

/// A pose as a row-major homogeneous matrix `4 × 4`.
fn homogeneous(pose: &Isometry3<f64>) -> Vec<f64> {
    let m = pose.to_homogeneous();
    (0..4)
        .flat_map(|r| (0..4).map(move |c| (r, c)))
        .map(|(r, c)| m[(r, c)])
        .collect()
}

/// A homogeneous matrix `4 × 4` (rotation and translation; last row `0 0 0 1`) as a pose.
fn pose(obj: &Bound<'_, PyAny>, arg: &str) -> PyResult<Isometry3<f64>> {
    let f = floats(obj, arg)?;
    if f.shape != [4, 4] {
        return Err(shape_error(arg, "(4, 4)", &f.shape));
    }
    let m = |r: usize, c: usize| f.values[r * 4 + c];
    let last = [m(3, 0), m(3, 1), m(3, 2), m(3, 3)];
    if last
        .iter()
        .zip([0.0, 0.0, 0.0, 1.0])
        .any(|(a, b)| (a - b).abs() > 1e-9)
    {
        return Err(argument(
            arg,
            format!("the last row must be [0, 0, 0, 1], got {last:?}"),
        ));
    }
    let r = Matrix3::from_fn(m);
    let off = (r.transpose() * r - Matrix3::identity()).abs().max();
    if off > 1e-6 || r.determinant() < 0.0 {
        return Err(argument(
            arg,
            format!("the upper-left 3 × 3 block is not a rotation (‖RᵀR − I‖_max = {off:.2e})"),
        ));
    }
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Ok(Isometry3::from_parts(
        Translation3::new(m(0, 3), m(1, 3), m(2, 3)),
        rotation,
    ))
}

/// The Kinova Gen3 7-DoF arm of the benchmark (its URDF, base to `end_effector_link`). Joint
/// angles in radians, lengths in metres, poses as homogeneous matrices `4 × 4` in the base
/// frame.
#[pyclass(name = "Gen3", module = "xflowmp", frozen)]
pub struct PyGen3 {
    chain: Chain,
}

impl PyGen3 {
    fn configuration(&self, obj: &Bound<'_, PyAny>, arg: &str) -> PyResult<Vec<f64>> {
        vector(obj, arg, Some(self.chain.dof()))
    }
}

#[pymethods]
impl PyGen3 {
    /// The Gen3 from the URDF embedded in the package.
    #[new]
    fn new() -> PyResult<Self> {
        Ok(Self {
            chain: Chain::gen3().map_err(kin_error)?,
        })
    }

    /// Degrees of freedom (7).
    #[getter]
    fn dof(&self) -> usize {
        self.chain.dof()
    }

    /// Names of the movable joints, in configuration order.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.chain.joint_names()
    }

    /// Lower joint limits (continuous joints: −2π).
    #[getter]
    fn lower_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.chain.lower_limits().into_pyarray(py)
    }

    /// Upper joint limits (continuous joints: 2π).
    #[getter]
    fn upper_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.chain.upper_limits().into_pyarray(py)
    }

    /// Joint velocity limits (rad/s).
    #[getter]
    fn velocity_limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(self
            .chain
            .velocity_limits()
            .map_err(kin_error)?
            .into_pyarray(py))
    }

    /// The benchmark's home configuration (the start of its tasks).
    #[getter]
    fn home<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        GEN3_HOME.to_vec().into_pyarray(py)
    }

    /// Forward kinematics: the pose of the end effector at `q` `(7,)`, a `4 × 4` matrix.
    fn fk<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = self.configuration(q, "q")?;
        let pose = self.chain.end_pose(&q).map_err(kin_error)?;
        homogeneous(&pose).into_pyarray(py).reshape([4, 4])
    }

    /// The pose of every link frame at `q`, root first: `(links, 4, 4)`.
    fn link_poses<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let q = self.configuration(q, "q")?;
        let poses = self.chain.forward_kinematics(&q).map_err(kin_error)?;
        let n = poses.len();
        let flat: Vec<f64> = poses.iter().flat_map(homogeneous).collect();
        flat.into_pyarray(py).reshape([n, 4, 4])
    }

    /// The geometric Jacobian of the end effector at `q`, `(6, 7)`: linear rows first, so
    /// `[v; ω] = J q̇`.
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = self.configuration(q, "q")?;
        let j = self.chain.jacobian(&q).map_err(kin_error)?;
        let n = j.ncols();
        let flat: Vec<f64> = (0..6)
            .flat_map(|r| (0..n).map(move |c| (r, c)))
            .map(|(r, c)| j[(r, c)])
            .collect();
        flat.into_pyarray(py).reshape([6, n])
    }

    /// Inverse kinematics of the end effector: damped least squares within the joint limits
    /// from `initial` (default: the home configuration), then random restarts drawn from
    /// `seed` (default 0), `max_seeds` (default 30) tries in all. Returns
    /// a dict `q` `(7,)`, `position_error` (m), `rotation_error` (rad), `iterations`,
    /// `seeds_tried`; raises `KinematicsError` when no seed reaches the pose.
    #[allow(clippy::too_many_arguments)] // the keyword arguments of the Python method
    #[pyo3(signature = (target, initial = None, *, seed = None, max_seeds = None, position_tolerance = 1e-4, rotation_tolerance = 1e-3))]
    #[pyo3(
        text_signature = "(self, target, initial=None, *, seed=0, max_seeds=30, position_tolerance=1e-4, rotation_tolerance=1e-3)"
    )]
    fn ik<'py>(
        &self,
        py: Python<'py>,
        target: &Bound<'py, PyAny>,
        initial: Option<&Bound<'py, PyAny>>,
        seed: Option<&Bound<'py, PyAny>>,
        max_seeds: Option<&Bound<'py, PyAny>>,
        position_tolerance: f64,
        rotation_tolerance: f64,
    ) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let seed = seed.map_or(Ok(0), |s| count(s, "seed", u64::MAX))?;
        let max_seeds = max_seeds.map_or(Ok(30), |s| count(s, "max_seeds", 1 << 16))? as usize;
        let target = pose(target, "target")?;
        let initial = match initial {
            Some(q) => self.configuration(q, "initial")?,
            None => GEN3_HOME.to_vec(),
        };
        let config = IkConfig {
            seed,
            max_seeds,
            position_tolerance,
            rotation_tolerance,
            ..IkConfig::default()
        };
        let chain = &self.chain;
        let solution = py
            .detach(|| chain.inverse_kinematics(&target, &initial, &config))
            .map_err(kin_error)?;
        let out = pyo3::types::PyDict::new(py);
        out.set_item("q", solution.q.into_pyarray(py))?;
        out.set_item("position_error", solution.position_error)?;
        out.set_item("rotation_error", solution.rotation_error)?;
        out.set_item("iterations", solution.iterations)?;
        out.set_item("seeds_tried", solution.seeds_tried)?;
        Ok(out)
    }

    fn __repr__(&self) -> String {
        format!("Gen3({}, d = {})", self.chain.name(), self.chain.dof())
    }
}

/// The ROS 2 `trajectory_msgs/JointTrajectory` of one joint motion `(L, 3d)` in physical
/// units (rad, rad/s, rad/s²; a plan's motion) lasting `duration` seconds, as a dict
/// (`header`, `joint_names`, `points` with `positions`, `velocities`, `accelerations`,
/// `effort`, `time_from_start {sec, nanosec}`): what `cargo xtask sample --bench kinova`
/// writes as JSON. `joint_names` default to the Gen3's for `d = 7`.
#[pyfunction]
#[pyo3(signature = (motion, duration, joint_names = None, frame_id = "base_link"))]
pub fn ros_joint_trajectory<'py>(
    py: Python<'py>,
    motion: &Bound<'py, PyAny>,
    duration: f64,
    joint_names: Option<Vec<String>>,
    frame_id: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let m = motions(motion, "motion", None)?;
    if !m.single {
        return Err(error(
            Kind::Shape,
            format!(
                "motion: expected one motion (L, 3·d), got a batch of {}; pass motions[i]",
                m.rows.len()
            ),
        ));
    }
    if !(duration.is_finite() && duration > 0.0) {
        return Err(argument(
            "duration",
            format!("{duration}: it must be finite and > 0"),
        ));
    }
    let names = match joint_names {
        Some(n) if n.len() == m.dof => n,
        Some(n) => {
            return Err(argument(
                "joint_names",
                format!("{} names for a motion of d = {}", n.len(), m.dof),
            ))
        }
        None => {
            let chain = Chain::gen3().map_err(kin_error)?;
            if chain.dof() != m.dof {
                return Err(argument(
                    "joint_names",
                    format!(
                        "needed for d = {} (the Gen3 default has {})",
                        m.dof,
                        chain.dof()
                    ),
                ));
            }
            chain.joint_names()
        }
    };
    let layout = MotionLayout::new(m.len, m.dof).map_err(motion_error)?;
    let joint_motion =
        JointMotion::from_physical(&layout, &m.rows[0], duration).map_err(kin_error)?;
    let ros = JointTrajectory::from_motion(&names, &joint_motion, frame_id).map_err(kin_error)?;
    let text = ros.to_json().map_err(kin_error)?;
    py.import("json")?.call_method1("loads", (text,))
}
