//! Sphere collision model of a chain against boxes, with optional self-collision, and the
//! gradient of the clearance with respect to the joints.
//!
//! A sphere `(c(q), r)` on link `ℓ` and a box `B` have clearance `d = sd_B(c) − r`; two spheres
//! have `d = ‖c_a − c_b‖ − r_a − r_b`. The clearance of a configuration is the minimum over
//! all checked pairs. Gradients follow from the point Jacobian `J_v(c)` of the sphere centre:
//! `∂d/∂q = ∇sd_B(c)ᵀ J_v(c)` and `∂d/∂q = n̂ᵀ (J_v(c_a) − J_v(c_b))`, `n̂ = (c_a − c_b)/‖c_a − c_b‖`.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::chain::Chain;
use crate::errors::{KinError, Result};
use crate::geometry::OrientedBox;
use crate::link::LinkSphere;

/// A collision sphere and the link it is attached to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodySphere {
    /// Link index in the chain.
    pub link: usize,
    /// The sphere in the link frame.
    pub sphere: LinkSphere,
}

/// The spheres of every link of a chain, and which of them are checked against what.
#[derive(Debug, Clone, PartialEq)]
pub struct SphereModel {
    spheres: Vec<BodySphere>,
    /// Spheres on links that move (checked against obstacles; the fixed base is not).
    moving: Vec<usize>,
    /// Sphere pairs on links separated by enough movable joints (self-collision).
    self_pairs: Vec<(usize, usize)>,
}

impl SphereModel {
    /// The model of the link spheres of `chain` (from its URDF collision geometry). Links that
    /// do not move are checked only for self-collision. With `self_collision = Some(k)`, sphere
    /// pairs on links with at least `k ≥ 2` movable joints between them are checked against
    /// each other: adjacent links overlap at their shared joint by construction, and links two
    /// joints apart (e.g. forearm and second wrist link) are kept apart by the actuator design
    /// and joint limits, where coarse spheres would report false contacts, so the Gen3 uses
    /// `k = 3`.
    pub fn from_chain(chain: &Chain, self_collision: Option<usize>) -> Result<Self> {
        let spheres: Vec<BodySphere> = chain
            .links()
            .iter()
            .enumerate()
            .flat_map(|(link, l)| {
                l.spheres
                    .iter()
                    .map(move |&sphere| BodySphere { link, sphere })
            })
            .collect();
        if spheres.is_empty() {
            return Err(KinError::Collision(format!(
                "robot `{}` has no collision spheres, cylinders or capsules in its URDF",
                chain.name()
            )));
        }
        let moving = (0..spheres.len())
            .filter(|&i| chain.link_moves(spheres[i].link))
            .collect();
        let mut self_pairs = Vec::new();
        if let Some(gap) = self_collision {
            if gap < 2 {
                return Err(KinError::InvalidParameter {
                    what: "self-collision joint gap",
                    value: gap as f64,
                    reason: "must be ≥ 2: links one joint apart always touch at that joint",
                });
            }
            for a in 0..spheres.len() {
                for b in a + 1..spheres.len() {
                    if chain.movable_joints_between(spheres[a].link, spheres[b].link) >= gap {
                        self_pairs.push((a, b));
                    }
                }
            }
        }
        Ok(Self {
            spheres,
            moving,
            self_pairs,
        })
    }

    /// All spheres.
    pub fn spheres(&self) -> &[BodySphere] {
        &self.spheres
    }

    /// Number of sphere pairs checked for self-collision.
    pub fn self_pair_count(&self) -> usize {
        self.self_pairs.len()
    }

    /// World centres `T_ℓ · c` of every sphere from link poses.
    pub fn world_centers(&self, poses: &[Isometry3<f64>], out: &mut Vec<Point3<f64>>) {
        out.clear();
        out.extend(self.spheres.iter().map(|s| poses[s.link] * s.sphere.center));
    }
}

/// What a [`Contact`] is between.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContactKind {
    /// Sphere `sphere` (index into [`SphereModel::spheres`]) against obstacle `obstacle`.
    Obstacle {
        /// Sphere index.
        sphere: usize,
        /// Obstacle index.
        obstacle: usize,
    },
    /// Two spheres of the robot.
    SelfCollision {
        /// First sphere index.
        a: usize,
        /// Second sphere index.
        b: usize,
    },
}

/// One checked pair with its clearance `d` (m, negative when penetrating) and `∂d/∂q`.
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    /// The pair.
    pub kind: ContactKind,
    /// Clearance `d`.
    pub distance: f64,
    /// Gradient `∂d/∂q` (length `n`), for linearised constraints `d + ∇dᵀ Δq ≥ margin`.
    pub gradient: Vec<f64>,
}

/// A chain, its sphere model and a set of box obstacles: clearance queries for any serial robot.
#[derive(Debug, Clone)]
pub struct ChainCollisionChecker {
    chain: Chain,
    model: SphereModel,
    obstacles: Vec<OrientedBox>,
}

/// Link poses and sphere centres of one configuration.
struct Frames {
    poses: Vec<Isometry3<f64>>,
    centers: Vec<Point3<f64>>,
}

impl ChainCollisionChecker {
    /// A checker of `chain` (its URDF spheres) against `obstacles`; `self_collision` as in
    /// [`SphereModel::from_chain`].
    pub fn new(
        chain: Chain,
        obstacles: Vec<OrientedBox>,
        self_collision: Option<usize>,
    ) -> Result<Self> {
        let model = SphereModel::from_chain(&chain, self_collision)?;
        Ok(Self {
            chain,
            model,
            obstacles,
        })
    }

    /// The robot.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// The sphere model.
    pub fn model(&self) -> &SphereModel {
        &self.model
    }

    /// The obstacles.
    pub fn obstacles(&self) -> &[OrientedBox] {
        &self.obstacles
    }

    fn frames(&self, q: &[f64]) -> Result<Frames> {
        let poses = self.chain.forward_kinematics(q)?;
        let mut centers = Vec::with_capacity(self.model.spheres.len());
        self.model.world_centers(&poses, &mut centers);
        Ok(Frames { poses, centers })
    }

    /// World spheres `(centre, radius)` at `q`.
    pub fn world_spheres(&self, q: &[f64]) -> Result<Vec<(Point3<f64>, f64)>> {
        let f = self.frames(q)?;
        Ok(f.centers
            .iter()
            .zip(&self.model.spheres)
            .map(|(c, s)| (*c, s.sphere.radius))
            .collect())
    }

    /// Clearance `min_pairs d` at `q` (`+∞` when nothing is checked).
    pub fn clearance(&self, q: &[f64]) -> Result<f64> {
        let f = self.frames(q)?;
        let mut best = f64::INFINITY;
        for &i in &self.model.moving {
            let (c, r) = (&f.centers[i], self.model.spheres[i].sphere.radius);
            for b in &self.obstacles {
                best = best.min(b.sphere_distance(c, r));
            }
        }
        for &(a, b) in &self.model.self_pairs {
            best = best.min(self.self_distance(&f, a, b));
        }
        Ok(best)
    }

    /// `clearance(q) > threshold`, stopping at the first pair at or below the threshold (the
    /// fast test a sampling planner wants). Invalid `q` is an error.
    pub fn clearance_exceeds(&self, q: &[f64], threshold: f64) -> Result<bool> {
        if threshold.is_nan() {
            return Err(KinError::NonFinite("clearance threshold"));
        }
        let f = self.frames(q)?;
        for &i in &self.model.moving {
            let (c, r) = (&f.centers[i], self.model.spheres[i].sphere.radius);
            if self
                .obstacles
                .iter()
                .any(|b| b.sphere_distance(c, r) <= threshold)
            {
                return Ok(false);
            }
        }
        Ok(!self
            .model
            .self_pairs
            .iter()
            .any(|&(a, b)| self.self_distance(&f, a, b) <= threshold))
    }

    fn self_distance(&self, f: &Frames, a: usize, b: usize) -> f64 {
        let s = &self.model.spheres;
        (f.centers[a] - f.centers[b]).norm() - s[a].sphere.radius - s[b].sphere.radius
    }

    /// Every checked pair with clearance `d < within`, with `∂d/∂q`.
    pub fn contacts(&self, q: &[f64], within: f64) -> Result<Vec<Contact>> {
        if within.is_nan() {
            return Err(KinError::NonFinite("contact threshold"));
        }
        let f = self.frames(q)?;
        let n = self.chain.dof();
        let mut out = Vec::new();
        for &i in &self.model.moving {
            let bs = &self.model.spheres[i];
            let c = &f.centers[i];
            for (o, b) in self.obstacles.iter().enumerate() {
                let (sd, g) = b.signed_distance_with_gradient(c);
                let d = sd - bs.sphere.radius;
                if d < within {
                    let mut gradient = vec![0.0; n];
                    self.chain.accumulate_point_gradient(
                        &f.poses,
                        bs.link,
                        c,
                        &g,
                        1.0,
                        &mut gradient,
                    );
                    out.push(Contact {
                        kind: ContactKind::Obstacle {
                            sphere: i,
                            obstacle: o,
                        },
                        distance: d,
                        gradient,
                    });
                }
            }
        }
        for &(a, b) in &self.model.self_pairs {
            let d = self.self_distance(&f, a, b);
            if d < within {
                out.push(Contact {
                    kind: ContactKind::SelfCollision { a, b },
                    distance: d,
                    gradient: self.self_gradient(&f, a, b),
                });
            }
        }
        Ok(out)
    }

    fn self_gradient(&self, f: &Frames, a: usize, b: usize) -> Vec<f64> {
        let mut g = vec![0.0; self.chain.dof()];
        let diff = f.centers[a] - f.centers[b];
        let len = diff.norm();
        // Coincident centres: the distance is not differentiable; report a zero gradient.
        if len > 0.0 {
            let nrm: Vector3<f64> = diff / len;
            let s = &self.model.spheres;
            self.chain.accumulate_point_gradient(
                &f.poses,
                s[a].link,
                &f.centers[a],
                &nrm,
                1.0,
                &mut g,
            );
            self.chain.accumulate_point_gradient(
                &f.poses,
                s[b].link,
                &f.centers[b],
                &nrm,
                -1.0,
                &mut g,
            );
        }
        g
    }

    /// The clearance and its gradient `∂d/∂q` at the minimising pair (a subgradient where two
    /// pairs tie). `None` for the gradient when nothing is checked.
    ///
    /// The same as the least of [`ChainCollisionChecker::contacts`]`(q, ∞)` (the first of equals),
    /// but only the minimising pair's gradient is computed: one Jacobian pass instead of one
    /// per checked pair.
    pub fn clearance_with_gradient(&self, q: &[f64]) -> Result<(f64, Option<Vec<f64>>)> {
        enum Nearest {
            Obstacle(usize, Vector3<f64>),
            Pair(usize, usize),
        }
        let f = self.frames(q)?;
        let mut best: Option<(f64, Nearest)> = None;
        let mut offer = |d: f64, what: Nearest| {
            let better = match &best {
                None => true,
                Some((b, _)) => d.total_cmp(b) == std::cmp::Ordering::Less,
            };
            if d < f64::INFINITY && better {
                best = Some((d, what));
            }
        };
        for &i in &self.model.moving {
            let radius = self.model.spheres[i].sphere.radius;
            for b in &self.obstacles {
                let (sd, g) = b.signed_distance_with_gradient(&f.centers[i]);
                offer(sd - radius, Nearest::Obstacle(i, g));
            }
        }
        for &(a, b) in &self.model.self_pairs {
            offer(self.self_distance(&f, a, b), Nearest::Pair(a, b));
        }
        Ok(match best {
            None => (f64::INFINITY, None),
            Some((d, Nearest::Obstacle(i, g))) => {
                let mut gradient = vec![0.0; self.chain.dof()];
                let bs = &self.model.spheres[i];
                self.chain.accumulate_point_gradient(
                    &f.poses,
                    bs.link,
                    &f.centers[i],
                    &g,
                    1.0,
                    &mut gradient,
                );
                (d, Some(gradient))
            }
            Some((d, Nearest::Pair(a, b))) => (d, Some(self.self_gradient(&f, a, b))),
        })
    }
}
