//! A serial kinematic chain: forward kinematics of every link frame and geometric Jacobians.
//!
//! Links are numbered from the root, `links[0]`, to the tip; joint `k` connects `links[k]` to
//! `links[k+1]`. Movable joints are numbered `0 … n−1` in the same order and form the
//! configuration `q ∈ ℝⁿ`.

use nalgebra::{Isometry3, Matrix6xX, Point3, Vector3};

use crate::errors::{KinError, Result};
use crate::joint::{Joint, JointKind, Range};
use crate::link::Link;

/// A serial chain of links and joints (see the [module docs](self) for the numbering).
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    name: String,
    links: Vec<Link>,
    joints: Vec<Joint>,
    /// Joint index of each degree of freedom.
    dof_joint: Vec<usize>,
    /// Degree of freedom of each joint (`None` for fixed joints).
    joint_dof: Vec<Option<usize>>,
}

impl Chain {
    /// A chain from its links (root first) and the `links.len() − 1` joints between them.
    pub fn new(name: impl Into<String>, links: Vec<Link>, joints: Vec<Joint>) -> Result<Self> {
        if links.is_empty() {
            return Err(KinError::Structure(
                "a chain needs at least one link".into(),
            ));
        }
        if joints.len() + 1 != links.len() {
            return Err(KinError::Structure(format!(
                "{} links need {} joints, got {}",
                links.len(),
                links.len() - 1,
                joints.len()
            )));
        }
        let mut dof_joint = Vec::new();
        let mut joint_dof = Vec::with_capacity(joints.len());
        for (k, j) in joints.iter().enumerate() {
            if j.is_movable() {
                match j.range {
                    Some(r) if r.lower.is_finite() && r.upper.is_finite() && r.lower < r.upper => {}
                    Some(r) => {
                        return Err(KinError::JointField {
                            joint: j.name.clone(),
                            problem: format!(
                                "position range [{}, {}] needs finite lower < upper",
                                r.lower, r.upper
                            ),
                        })
                    }
                    None => {
                        return Err(KinError::JointField {
                            joint: j.name.clone(),
                            problem: "movable joint without a position range".into(),
                        })
                    }
                }
                joint_dof.push(Some(dof_joint.len()));
                dof_joint.push(k);
            } else {
                joint_dof.push(None);
            }
        }
        Ok(Self {
            name: name.into(),
            links,
            joints,
            dof_joint,
            joint_dof,
        })
    }

    /// Robot name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of degrees of freedom `n` (movable joints).
    pub fn dof(&self) -> usize {
        self.dof_joint.len()
    }

    /// All links, root first.
    pub fn links(&self) -> &[Link] {
        &self.links
    }

    /// All joints; joint `k` connects link `k` to link `k+1`.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Index of the tip (last) link.
    pub fn tip(&self) -> usize {
        self.links.len() - 1
    }

    /// Index of the link called `name`.
    pub fn link_index(&self, name: &str) -> Result<usize> {
        self.links
            .iter()
            .position(|l| l.name == name)
            .ok_or_else(|| KinError::UnknownName {
                kind: "link",
                name: name.into(),
            })
    }

    /// The movable joints in configuration order.
    pub fn movable_joints(&self) -> impl Iterator<Item = &Joint> {
        self.dof_joint.iter().map(move |&k| &self.joints[k])
    }

    /// Names of the movable joints in configuration order (the ROS `joint_names`).
    pub fn joint_names(&self) -> Vec<String> {
        self.movable_joints().map(|j| j.name.clone()).collect()
    }

    /// Degree of freedom driven by joint `k`, `None` for fixed joints or `k` out of range.
    pub fn dof_of_joint(&self, k: usize) -> Option<usize> {
        self.joint_dof.get(k).copied().flatten()
    }

    /// Planning ranges of the movable joints (continuous joints: `±2π`).
    pub fn ranges(&self) -> Vec<Range> {
        // `Chain::new` guarantees every movable joint has a range.
        self.movable_joints().filter_map(|j| j.range).collect()
    }

    /// Lower position limits, configuration order.
    pub fn lower_limits(&self) -> Vec<f64> {
        self.ranges().iter().map(|r| r.lower).collect()
    }

    /// Upper position limits, configuration order.
    pub fn upper_limits(&self) -> Vec<f64> {
        self.ranges().iter().map(|r| r.upper).collect()
    }

    /// Velocity limits `v_max` of the movable joints; an error names the first joint without
    /// one.
    pub fn velocity_limits(&self) -> Result<Vec<f64>> {
        self.movable_joints()
            .map(|j| {
                j.velocity_limit.ok_or_else(|| KinError::JointField {
                    joint: j.name.clone(),
                    problem: "no positive <limit velocity=…> in the URDF".into(),
                })
            })
            .collect()
    }

    /// `Ok` when `q` has `n` finite entries.
    pub fn check_configuration(&self, q: &[f64]) -> Result<()> {
        if q.len() != self.dof() {
            return Err(KinError::Dimension {
                what: "joint configuration",
                expected: self.dof(),
                got: q.len(),
            });
        }
        if q.iter().any(|v| !v.is_finite()) {
            return Err(KinError::NonFinite("joint configuration"));
        }
        Ok(())
    }

    /// `true` when `q` is a valid configuration inside every joint range.
    pub fn within_limits(&self, q: &[f64]) -> bool {
        self.check_configuration(q).is_ok()
            && self
                .movable_joints()
                .zip(q)
                .all(|(j, &v)| j.range.is_some_and(|r| r.contains(v)))
    }

    /// Clamps each entry of `q` into its joint range (entries beyond `n` are left alone).
    pub fn clamp(&self, q: &mut [f64]) {
        for (j, v) in self.movable_joints().zip(q.iter_mut()) {
            if let Some(r) = j.range {
                *v = r.clamp(*v);
            }
        }
    }

    /// World poses `T_0 … T_m` of every link frame: `T_0 = I`, `T_{k+1} = T_k · origin_k · M_k(q)`.
    pub fn forward_kinematics(&self, q: &[f64]) -> Result<Vec<Isometry3<f64>>> {
        let mut out = vec![Isometry3::identity(); self.links.len()];
        self.forward_kinematics_into(q, &mut out)?;
        Ok(out)
    }

    /// [`Chain::forward_kinematics`] into a caller buffer (resized to the number of links), so
    /// that loops allocate nothing.
    pub fn forward_kinematics_into(&self, q: &[f64], out: &mut Vec<Isometry3<f64>>) -> Result<()> {
        self.check_configuration(q)?;
        out.resize(self.links.len(), Isometry3::identity());
        self.fk_unchecked(q, out);
        Ok(())
    }

    /// FK without argument checks (callers have checked `q.len() == n` and `out.len()`).
    #[inline]
    pub(crate) fn fk_unchecked(&self, q: &[f64], out: &mut [Isometry3<f64>]) {
        out[0] = Isometry3::identity();
        for (k, j) in self.joints.iter().enumerate() {
            let local = match self.joint_dof[k] {
                Some(d) => j.local_transform(q[d]),
                None => j.origin,
            };
            out[k + 1] = out[k] * local;
        }
    }

    /// Pose of the tip link.
    pub fn end_pose(&self, q: &[f64]) -> Result<Isometry3<f64>> {
        Ok(self.forward_kinematics(q)?[self.tip()])
    }

    /// Geometric Jacobian of the tip frame origin, `6 × n`, linear rows first:
    /// column `k` of a revolute joint with world axis `a_k` through `p_k` is
    /// `[a_k × (p − p_k); a_k]`, of a prismatic joint `[a_k; 0]`; so `[v; ω] = J q̇`.
    pub fn jacobian(&self, q: &[f64]) -> Result<Matrix6xX<f64>> {
        let poses = self.forward_kinematics(q)?;
        let tip = self.tip();
        let p = poses[tip].translation.vector;
        let mut jac = Matrix6xX::zeros(self.dof());
        self.jacobian_at(&poses, tip, &p, &mut jac);
        Ok(jac)
    }

    /// Geometric Jacobian of a point `p` (world coordinates) rigidly attached to link `link`,
    /// from precomputed link poses; columns of joints after `link` are zero. `out` must be
    /// `6 × n`.
    pub fn jacobian_at(
        &self,
        poses: &[Isometry3<f64>],
        link: usize,
        p: &Vector3<f64>,
        out: &mut Matrix6xX<f64>,
    ) {
        out.fill(0.0);
        for (k, j) in self.joints.iter().enumerate().take(link) {
            let Some(d) = self.joint_dof[k] else { continue };
            let frame = &poses[k + 1];
            match j.kind {
                JointKind::Revolute { axis } | JointKind::Continuous { axis } => {
                    let a = frame.rotation * axis.into_inner();
                    let v = a.cross(&(p - frame.translation.vector));
                    out.fixed_view_mut::<3, 1>(0, d).copy_from(&v);
                    out.fixed_view_mut::<3, 1>(3, d).copy_from(&a);
                }
                JointKind::Prismatic { axis } => {
                    let a = frame.rotation * axis.into_inner();
                    out.fixed_view_mut::<3, 1>(0, d).copy_from(&a);
                }
                JointKind::Fixed => {}
            }
        }
    }

    /// Adds `s · nᵀ J_v(p)` to `grad` (length `n`): the derivative with respect to `q` of
    /// `s · n·p` for a point `p` attached to link `link` and a fixed direction `n`. This is
    /// how distance gradients are pulled back to joint space without forming `J`.
    pub fn accumulate_point_gradient(
        &self,
        poses: &[Isometry3<f64>],
        link: usize,
        p: &Point3<f64>,
        n: &Vector3<f64>,
        s: f64,
        grad: &mut [f64],
    ) {
        for (k, j) in self.joints.iter().enumerate().take(link) {
            let Some(d) = self.joint_dof[k] else { continue };
            let frame = &poses[k + 1];
            let col = match j.kind {
                JointKind::Revolute { axis } | JointKind::Continuous { axis } => {
                    let a = frame.rotation * axis.into_inner();
                    a.cross(&(p.coords - frame.translation.vector))
                }
                JointKind::Prismatic { axis } => frame.rotation * axis.into_inner(),
                JointKind::Fixed => continue,
            };
            grad[d] += s * n.dot(&col);
        }
    }

    /// `true` when link `link` moves with some joint (it has a movable joint before it).
    pub fn link_moves(&self, link: usize) -> bool {
        self.joint_dof.iter().take(link).any(Option::is_some)
    }

    /// Number of movable joints strictly between links `a` and `b` on the chain.
    pub fn movable_joints_between(&self, a: usize, b: usize) -> usize {
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        self.joint_dof[lo..hi]
            .iter()
            .filter(|d| d.is_some())
            .count()
    }
}
