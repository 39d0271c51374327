//! Reading a serial chain from URDF (through `urdf-rs` 0.10), and the embedded Kinova Gen3.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::chain::Chain;
use crate::errors::{KinError, Result};
use crate::joint::{Joint, JointKind, Range, CONTINUOUS_RANGE};
use crate::link::{Link, LinkSphere};

/// The Kinova Gen3 7-DoF URDF of `fixtures/kinova_gen3/gen3_7dof.urdf`, embedded so that users
/// get the robot without a file path.
pub const GEN3_URDF: &str = include_str!("../../../fixtures/kinova_gen3/gen3_7dof.urdf");

impl Chain {
    /// The Kinova Gen3 7-DoF from the embedded [`GEN3_URDF`], base to `end_effector_link`.
    pub fn gen3() -> Result<Self> {
        Self::from_urdf_str(GEN3_URDF)
    }

    /// Reads a URDF file; the chain runs from the root link to the unique leaf.
    pub fn from_urdf_file(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| KinError::UrdfIo {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_urdf_str(&text)
    }

    /// Parses URDF text; the chain runs from the root link to the unique leaf.
    pub fn from_urdf_str(text: &str) -> Result<Self> {
        let robot =
            urdf_rs::read_from_string(text).map_err(|e| KinError::UrdfParse(e.to_string()))?;
        Self::from_urdf_robot(&robot, None)
    }

    /// The serial chain from the root of `robot` to `tip` (default: the unique leaf link; a
    /// branching tree needs an explicit tip). Links off the path are ignored.
    pub fn from_urdf_robot(robot: &urdf_rs::Robot, tip: Option<&str>) -> Result<Self> {
        let mut link_names = HashSet::new();
        for l in &robot.links {
            if !link_names.insert(l.name.as_str()) {
                return Err(KinError::Structure(format!(
                    "link `{}` is defined twice",
                    l.name
                )));
            }
        }
        // child link → joint that moves it
        let mut parent_joint: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
        let mut has_child: HashSet<&str> = HashSet::new();
        for j in &robot.joints {
            for end in [&j.parent.link, &j.child.link] {
                if !link_names.contains(end.as_str()) {
                    return Err(KinError::Structure(format!(
                        "joint `{}` refers to link `{end}`, which is not defined",
                        j.name
                    )));
                }
            }
            if parent_joint.insert(j.child.link.as_str(), j).is_some() {
                return Err(KinError::Structure(format!(
                    "link `{}` is the child of two joints",
                    j.child.link
                )));
            }
            has_child.insert(j.parent.link.as_str());
        }
        let roots: Vec<&str> = robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|n| !parent_joint.contains_key(n))
            .collect();
        if roots.len() != 1 {
            return Err(KinError::Structure(format!(
                "expected exactly one root link, found {}: {:?}",
                roots.len(),
                roots
            )));
        }
        let tip = match tip {
            Some(t) => {
                if !link_names.contains(t) {
                    return Err(KinError::UnknownName {
                        kind: "link",
                        name: t.into(),
                    });
                }
                t
            }
            None => {
                let leaves: Vec<&str> = robot
                    .links
                    .iter()
                    .map(|l| l.name.as_str())
                    .filter(|n| !has_child.contains(n))
                    .collect();
                if leaves.len() != 1 {
                    return Err(KinError::Structure(format!(
                        "the URDF tree has {} leaf links {:?}; name the tip link",
                        leaves.len(),
                        leaves
                    )));
                }
                leaves[0]
            }
        };
        // Walk from the tip up to the root.
        let mut path_joints = Vec::new();
        let mut path_links = vec![tip];
        let mut seen = HashSet::from([tip]);
        let mut cur = tip;
        while let Some(j) = parent_joint.get(cur) {
            cur = j.parent.link.as_str();
            if !seen.insert(cur) {
                return Err(KinError::Structure(format!(
                    "the joints form a cycle through `{cur}`"
                )));
            }
            path_joints.push(*j);
            path_links.push(cur);
        }
        path_joints.reverse();
        path_links.reverse();

        let by_name: HashMap<&str, &urdf_rs::Link> =
            robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
        let links = path_links
            .iter()
            .map(|n| convert_link(by_name[n]))
            .collect::<Result<Vec<_>>>()?;
        let joints = path_joints
            .iter()
            .map(|j| convert_joint(j))
            .collect::<Result<Vec<_>>>()?;
        Chain::new(robot.name.clone(), links, joints)
    }
}

/// URDF `<origin xyz rpy>` → isometry; rpy is fixed-axis X-Y-Z, `R = R_z(y) R_y(p) R_x(r)`.
fn pose_to_isometry(p: &urdf_rs::Pose) -> Option<Isometry3<f64>> {
    let (xyz, rpy) = (p.xyz.0, p.rpy.0);
    if xyz.iter().chain(&rpy).any(|v| !v.is_finite()) {
        return None;
    }
    Some(Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    ))
}

fn convert_joint(j: &urdf_rs::Joint) -> Result<Joint> {
    let field = |problem: String| KinError::JointField {
        joint: j.name.clone(),
        problem,
    };
    let origin = pose_to_isometry(&j.origin).ok_or_else(|| field("non-finite <origin>".into()))?;
    if j.mimic.is_some() {
        return Err(field(
            "mimic joints are not supported in a serial chain".into(),
        ));
    }
    let axis = || -> Result<Unit<Vector3<f64>>> {
        let a = Vector3::from(j.axis.xyz.0);
        if !a.iter().all(|v| v.is_finite()) {
            return Err(field("non-finite <axis xyz>".into()));
        }
        Unit::try_new(a, 1e-9).ok_or_else(|| field("<axis xyz> has zero length".into()))
    };
    let bounded = || -> Result<Range> {
        let (lo, hi) = (j.limit.lower, j.limit.upper);
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(field(format!(
                "a {:?} joint needs <limit lower=… upper=…> with lower < upper (got lower = {lo}, upper = {hi})",
                j.joint_type
            )));
        }
        Ok(Range {
            lower: lo,
            upper: hi,
        })
    };
    let (kind, range) = match j.joint_type {
        urdf_rs::JointType::Fixed => (JointKind::Fixed, None),
        urdf_rs::JointType::Revolute => (JointKind::Revolute { axis: axis()? }, Some(bounded()?)),
        urdf_rs::JointType::Prismatic => (JointKind::Prismatic { axis: axis()? }, Some(bounded()?)),
        // urdf-rs reports lower = upper = 0 for continuous joints: unbounded by type, so we
        // plan within ±2π.
        urdf_rs::JointType::Continuous => (
            JointKind::Continuous { axis: axis()? },
            Some(Range {
                lower: -CONTINUOUS_RANGE,
                upper: CONTINUOUS_RANGE,
            }),
        ),
        ref other => {
            return Err(field(format!(
                "joint type {other:?} is not supported in a serial chain"
            )))
        }
    };
    let positive = |v: f64| (v.is_finite() && v > 0.0).then_some(v);
    Ok(Joint {
        name: j.name.clone(),
        kind,
        origin,
        range,
        velocity_limit: if kind == JointKind::Fixed {
            None
        } else {
            positive(j.limit.velocity)
        },
        effort_limit: if kind == JointKind::Fixed {
            None
        } else {
            positive(j.limit.effort)
        },
    })
}

/// Collision geometry → covering spheres. Spheres map one to one; a cylinder or capsule of
/// radius `r` and length `l` along its local z becomes spheres spaced `s ≤ r` along the axis
/// with radius `√(r² + (s/2)²)`, which encloses every point of the solid. Boxes and meshes are
/// not converted (describe such links with spheres in the URDF).
fn convert_link(l: &urdf_rs::Link) -> Result<Link> {
    let mut spheres = Vec::new();
    for c in &l.collision {
        let bad = |what: &str| KinError::Structure(format!("link `{}`: {what}", l.name));
        let pose =
            pose_to_isometry(&c.origin).ok_or_else(|| bad("non-finite collision <origin>"))?;
        match c.geometry {
            urdf_rs::Geometry::Sphere { radius } => {
                if !(radius.is_finite() && radius > 0.0) {
                    return Err(bad("collision sphere radius must be positive"));
                }
                spheres.push(LinkSphere {
                    center: pose * Point3::origin(),
                    radius,
                });
            }
            urdf_rs::Geometry::Cylinder { radius, length }
            | urdf_rs::Geometry::Capsule { radius, length } => {
                if !(radius.is_finite() && radius > 0.0 && length.is_finite() && length >= 0.0) {
                    return Err(bad(
                        "collision cylinder/capsule needs radius > 0 and length ≥ 0",
                    ));
                }
                let count = (length / radius).ceil().max(1.0) as usize + 1;
                let step = length / (count - 1) as f64;
                let r = (radius * radius + 0.25 * step * step).sqrt();
                for i in 0..count {
                    let z = -0.5 * length + step * i as f64;
                    spheres.push(LinkSphere {
                        center: pose * Point3::new(0.0, 0.0, z),
                        radius: r,
                    });
                }
            }
            urdf_rs::Geometry::Box { .. } | urdf_rs::Geometry::Mesh { .. } => {}
        }
    }
    Ok(Link {
        name: l.name.clone(),
        spheres,
    })
}
