//! Links of a serial chain: a name and the collision spheres attached to the link frame.

use nalgebra::Point3;

/// A collision sphere fixed in a link frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkSphere {
    /// Centre in the link frame (m).
    pub center: Point3<f64>,
    /// Radius (m), `> 0`.
    pub radius: f64,
}

/// A rigid body of the chain. Its frame is the child frame of the joint before it.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// Name as in the URDF.
    pub name: String,
    /// Spheres covering the link (from URDF `<collision>` spheres, cylinders and capsules).
    pub spheres: Vec<LinkSphere>,
}
