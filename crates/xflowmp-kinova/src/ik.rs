//! Damped-least-squares inverse kinematics with joint limits, seeded restarts and a null-space
//! pull toward a rest pose.
//!
//! One iteration at configuration `q`, with the pose error `e = [p* − p(q); w·log(R* R(q)ᵀ)]`,
//! the weighted Jacobian `J_w = diag(1,1,1,w,w,w) J(q)` and a rest-pose pull
//! `z = k (q_rest − q)`:
//!
//! ```text
//! λ  = ½‖e‖² + λ_min                        (error-adaptive damping, Sugihara 2011)
//! J# = J_wᵀ (J_w J_wᵀ + λ I₆)⁻¹
//! Δq = J# e + (I − J# J_w) z  =  z + J_wᵀ (J_w J_wᵀ + λ I₆)⁻¹ (e − J_w z)
//! q ← clamp(q + Δq · min(1, s_max/‖Δq‖_∞))
//! ```
//!
//! The second form needs one 6 × 6 Cholesky factorisation per iteration. Seeds: the caller's
//! initial configuration first, then configurations drawn uniformly inside the joint ranges
//! (continuous joints within `[−π, π]`) from a ChaCha8 stream seeded by [`IkConfig::seed`], so
//! results are reproducible.

use nalgebra::{Isometry3, Matrix6, Matrix6xX, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::chain::Chain;
use crate::errors::{KinError, Result};
use crate::joint::JointKind;

/// Parameters of [`Chain::inverse_kinematics`].
#[derive(Debug, Clone, PartialEq)]
pub struct IkConfig {
    /// Iterations per seed before the next seed is tried.
    pub max_iterations: usize,
    /// Seeds tried in total (the initial configuration counts as the first).
    pub max_seeds: usize,
    /// Position tolerance `‖p* − p‖ ≤ ε_p` (m).
    pub position_tolerance: f64,
    /// Rotation tolerance `‖log(R* Rᵀ)‖ ≤ ε_R` (rad).
    pub rotation_tolerance: f64,
    /// Weight `w` of the rotation rows (m/rad), balancing metres against radians.
    pub rotation_weight: f64,
    /// Floor `λ_min` of the damping.
    pub min_damping: f64,
    /// Largest joint step `s_max` per iteration, `‖Δq‖_∞` (rad or m).
    pub max_step: f64,
    /// Gain `k` of the null-space pull toward the rest pose (0 disables it).
    pub null_space_gain: f64,
    /// Rest pose `q_rest`; `None` uses the middle of each joint range.
    pub rest: Option<Vec<f64>>,
    /// Seed of the random restarts.
    pub seed: u64,
}

impl Default for IkConfig {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            max_seeds: 30,
            position_tolerance: 1e-4,
            rotation_tolerance: 1e-3,
            rotation_weight: 0.5,
            min_damping: 1e-5,
            max_step: 0.4,
            null_space_gain: 0.02,
            rest: None,
            seed: 0,
        }
    }
}

/// A converged IK solution.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// The configuration, inside the joint ranges.
    pub q: Vec<f64>,
    /// `‖p* − p(q)‖` (m).
    pub position_error: f64,
    /// `‖log(R* R(q)ᵀ)‖` (rad).
    pub rotation_error: f64,
    /// Iterations summed over all seeds tried.
    pub iterations: usize,
    /// Seeds tried, this one included.
    pub seeds_tried: usize,
}

/// Iterations without a 0.1 % decrease of the error after which a seed is abandoned.
const STALL_ITERATIONS: usize = 12;

struct Attempt {
    q: Vec<f64>,
    pos: f64,
    rot: f64,
    iterations: usize,
    converged: bool,
}

impl Chain {
    /// Solves `FK(q) = target` for the tip link (see the [module docs](crate::ik)).
    ///
    /// Returns the first converged solution, or [`KinError::Unreachable`] with the residual and
    /// configuration of the best attempt.
    pub fn inverse_kinematics(
        &self,
        target: &Isometry3<f64>,
        initial: &[f64],
        config: &IkConfig,
    ) -> Result<IkSolution> {
        self.inverse_kinematics_with(target, initial, config, |_| true)
    }

    /// Like [`Chain::inverse_kinematics`], but a converged solution is returned only if
    /// `accept(q)` holds (e.g. "collision free"); otherwise the next seed is tried.
    /// [`KinError::IkRejected`] when solutions converged but none was accepted.
    pub fn inverse_kinematics_with(
        &self,
        target: &Isometry3<f64>,
        initial: &[f64],
        config: &IkConfig,
        mut accept: impl FnMut(&[f64]) -> bool,
    ) -> Result<IkSolution> {
        self.check_configuration(initial)?;
        validate(config)?;
        if !(target.translation.vector.iter().all(|v| v.is_finite())
            && target.rotation.coords.iter().all(|v| v.is_finite()))
        {
            return Err(KinError::NonFinite("IK target pose"));
        }
        let ranges = self.ranges();
        let rest: Vec<f64> = match &config.rest {
            Some(r) => {
                self.check_configuration(r)?;
                r.clone()
            }
            None => ranges.iter().map(|r| r.mid()).collect(),
        };
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let mut ws = Workspace::new(self);
        let mut best: Option<Attempt> = None;
        let mut iterations = 0;
        let mut converged = 0;
        for s in 0..config.max_seeds {
            let seed: Vec<f64> = if s == 0 {
                initial.to_vec()
            } else {
                self.movable_joints()
                    .zip(&ranges)
                    .map(|(j, r)| match j.kind {
                        JointKind::Continuous { .. } => {
                            rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI)
                        }
                        _ => rng.gen_range(r.lower..=r.upper),
                    })
                    .collect()
            };
            let a = self.descend(target, seed, &rest, config, &mut ws);
            iterations += a.iterations;
            if a.converged {
                converged += 1;
                if accept(&a.q) {
                    return Ok(IkSolution {
                        q: a.q,
                        position_error: a.pos,
                        rotation_error: a.rot,
                        iterations,
                        seeds_tried: s + 1,
                    });
                }
            }
            let score = |t: &Attempt| {
                (t.pos / config.position_tolerance).max(t.rot / config.rotation_tolerance)
            };
            if !a.converged && best.as_ref().is_none_or(|b| score(&a) < score(b)) {
                best = Some(a);
            }
        }
        // With no converged attempt every attempt competed for `best`, and max_seeds ≥ 1.
        let (true, Some(b)) = (converged == 0, best) else {
            return Err(KinError::IkRejected {
                converged,
                seeds: config.max_seeds,
            });
        };
        Err(KinError::Unreachable {
            position_error: b.pos,
            rotation_error: b.rot,
            seeds: config.max_seeds,
            position_tolerance: config.position_tolerance,
            rotation_tolerance: config.rotation_tolerance,
            best: b.q,
        })
    }

    /// Damped-least-squares descent from one seed.
    fn descend(
        &self,
        target: &Isometry3<f64>,
        seed: Vec<f64>,
        rest: &[f64],
        config: &IkConfig,
        ws: &mut Workspace,
    ) -> Attempt {
        let tip = self.tip();
        let w = config.rotation_weight;
        ws.q.copy_from_slice(&seed);
        self.clamp(&mut ws.q);
        let mut best_cost = f64::INFINITY;
        let mut since_improvement = 0;
        let mut it = 0;
        loop {
            self.fk_unchecked(&ws.q, &mut ws.poses);
            let pose = ws.poses[tip];
            let ep = target.translation.vector - pose.translation.vector;
            let er = (target.rotation * pose.rotation.inverse()).scaled_axis();
            let (pos, rot) = (ep.norm(), er.norm());
            if pos <= config.position_tolerance && rot <= config.rotation_tolerance {
                return Attempt {
                    q: ws.q.clone(),
                    pos,
                    rot,
                    iterations: it,
                    converged: true,
                };
            }
            let e = Vector6::new(ep.x, ep.y, ep.z, w * er.x, w * er.y, w * er.z);
            let cost = 0.5 * e.norm_squared();
            if cost < best_cost * 0.999 {
                best_cost = cost;
                since_improvement = 0;
            } else {
                since_improvement += 1;
            }
            if it >= config.max_iterations || since_improvement >= STALL_ITERATIONS {
                return Attempt {
                    q: ws.q.clone(),
                    pos,
                    rot,
                    iterations: it,
                    converged: false,
                };
            }
            it += 1;
            self.jacobian_at(&ws.poses, tip, &pose.translation.vector, &mut ws.jac);
            ws.jac.rows_mut(3, 3).scale_mut(w);
            let lambda = cost + config.min_damping;
            let a: Matrix6<f64> = &ws.jac * ws.jac.transpose() + Matrix6::identity() * lambda;
            let Some(chol) = a.cholesky() else {
                // λ > 0 makes A positive definite; a failure means non-finite input.
                return Attempt {
                    q: ws.q.clone(),
                    pos,
                    rot,
                    iterations: it,
                    converged: false,
                };
            };
            for ((z, r), q) in ws.z.iter_mut().zip(rest).zip(&ws.q) {
                *z = config.null_space_gain * (r - q);
            }
            let rhs = e - &ws.jac * &ws.z;
            let y = chol.solve(&rhs);
            let dq = &ws.z + ws.jac.transpose() * y;
            let inf = dq.amax();
            let scale = if inf > config.max_step {
                config.max_step / inf
            } else {
                1.0
            };
            for (q, d) in ws.q.iter_mut().zip(dq.iter()) {
                *q += scale * d;
            }
            self.clamp(&mut ws.q);
        }
    }
}

/// Buffers reused across iterations so the descent allocates nothing per step.
struct Workspace {
    q: Vec<f64>,
    z: nalgebra::DVector<f64>,
    poses: Vec<Isometry3<f64>>,
    jac: Matrix6xX<f64>,
}

impl Workspace {
    fn new(chain: &Chain) -> Self {
        let n = chain.dof();
        Self {
            q: vec![0.0; n],
            z: nalgebra::DVector::zeros(n),
            poses: vec![Isometry3::identity(); chain.links().len()],
            jac: Matrix6xX::zeros(n),
        }
    }
}

fn validate(c: &IkConfig) -> Result<()> {
    let positive = |what: &'static str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(KinError::InvalidParameter {
                what,
                value: v,
                reason: "must be finite and > 0",
            })
        }
    };
    positive("IK position tolerance", c.position_tolerance)?;
    positive("IK rotation tolerance", c.rotation_tolerance)?;
    positive("IK rotation weight", c.rotation_weight)?;
    positive("IK max step", c.max_step)?;
    if !(c.min_damping.is_finite() && c.min_damping > 0.0) {
        return Err(KinError::InvalidParameter {
            what: "IK min damping",
            value: c.min_damping,
            reason: "must be finite and > 0 so that J Jᵀ + λI is positive definite",
        });
    }
    if !(c.null_space_gain.is_finite() && c.null_space_gain >= 0.0) {
        return Err(KinError::InvalidParameter {
            what: "IK null-space gain",
            value: c.null_space_gain,
            reason: "must be finite and ≥ 0",
        });
    }
    if c.max_seeds == 0 {
        return Err(KinError::InvalidParameter {
            what: "IK max seeds",
            value: 0.0,
            reason: "at least one seed is needed",
        });
    }
    Ok(())
}
