//! # xflowmp-kinova
//!
//! The Kinova Gen3 7-DoF benchmark of xflowmp (design §8), in the style of openrr's `k`:
//!
//! * [`urdf`]: a serial [`Chain`] read from any URDF with `urdf-rs` (the Gen3 is embedded as
//!   [`GEN3_URDF`]); continuous joints are planned within `±2π`;
//! * [`chain`]: forward kinematics of every link frame, `T_{k+1} = T_k · origin_k · M_k(q)`, and
//!   the geometric Jacobian `[v; ω] = J(q) q̇`;
//! * [`ik`]: damped-least-squares inverse kinematics with joint limits, seeded restarts and a
//!   null-space pull toward a rest pose;
//! * [`collision`] and [`geometry`]: spheres along the links, signed distances to boxes,
//!   self-collision and the clearance gradient `∂c/∂q = nᵀ J_v`;
//! * [`scene`]: the shelf [`Scene`] (planning modes = shelf cells, pre-grasp goals by IK);
//! * [`trajectory`] and [`ros`]: physical joint motions and their export as a ROS
//!   `trajectory_msgs/JointTrajectory` JSON;
//! * [`plot`]: an SVG of the end-effector path through the scene and the joint profiles.
//!
//! Units are SI (m, rad, s) everywhere in this crate; motions enter in the shared
//! [`xflowmp_motion`] layout.

#![warn(missing_docs)]

pub mod chain;
pub mod collision;
pub mod errors;
pub mod geometry;
pub mod ik;
mod io;
pub mod joint;
pub mod link;
pub mod plot;
pub mod ros;
pub mod scene;
pub mod trajectory;
pub mod urdf;

pub use chain::Chain;
pub use collision::{BodySphere, ChainCollisionChecker, Contact, ContactKind, SphereModel};
pub use errors::{KinError, Result};
pub use geometry::OrientedBox;
pub use ik::{IkConfig, IkSolution};
pub use joint::{Joint, JointKind, Range, CONTINUOUS_RANGE};
pub use link::{Link, LinkSphere};
pub use ros::{JointTrajectory, JointTrajectoryPoint, RosDuration};
pub use scene::{Scene, ShelfCell, ShelfConfig, GEN3_HOME};
pub use trajectory::JointMotion;
pub use urdf::GEN3_URDF;

/// Re-export of the linear-algebra crate the public API speaks (`nalgebra` 0.35).
pub use nalgebra;
/// Re-export of the URDF reader, for [`Chain::from_urdf_robot`].
pub use urdf_rs;

/// Everything a typical user needs.
pub mod prelude {
    pub use crate::{
        Chain, ChainCollisionChecker, Contact, ContactKind, IkConfig, IkSolution, JointMotion,
        JointTrajectory, KinError, OrientedBox, Scene, ShelfConfig, SphereModel, GEN3_HOME,
        GEN3_URDF,
    };
    pub use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
}
