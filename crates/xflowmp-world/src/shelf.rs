//! The Kinova Gen3 shelf as a [`CollisionChecker`] in joint space (7-D).
//!
//! [`ShelfChecker`] puts the shelf [`Scene`] of `xflowmp-kinova` behind the world's
//! [`CollisionChecker`]: bounds = joint limits (continuous joints `±2π`), margin `δ` = the
//! scene's, clearance `φ(q)` = the smallest sphere–box / sphere–sphere distance (metres) and
//! its exact gradient `∂φ/∂q = nᵀ J_v` at the closest pair.

use xflowmp_kinova::{KinError, Scene};

use crate::{CollisionChecker, WorldError};

/// Converts an error of the kinematics layer (scene construction, IK) into the world's.
fn kin_error(context: &str, e: KinError) -> WorldError {
    WorldError::InvalidConfig(format!("Kinova shelf scene: {context}: {e}"))
}

/// The Gen3 shelf scene as a [`CollisionChecker`] in joint space (radians; clearance in metres).
#[derive(Debug, Clone)]
pub struct ShelfChecker {
    scene: Scene,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl ShelfChecker {
    /// The Gen3 in front of the default shelf ([`Scene::gen3_shelf`]).
    pub fn gen3() -> Result<Self, WorldError> {
        let scene = Scene::gen3_shelf().map_err(|e| kin_error("building the Gen3 shelf", e))?;
        Ok(Self::new(scene))
    }

    /// Any shelf scene; the bounds are its joint limits (continuous joints `±2π`).
    pub fn new(scene: Scene) -> Self {
        let (lower, upper) = scene.joint_limits();
        Self {
            scene,
            lower,
            upper,
        }
    }

    /// The scene (robot, shelf, cells, IK goals).
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Joint velocity limits `v_j` (rad/s) of the robot.
    pub fn velocity_limits(&self) -> Result<Vec<f64>, WorldError> {
        self.scene
            .velocity_limits()
            .map_err(|e| kin_error("velocity limits", e))
    }
}

impl CollisionChecker for ShelfChecker {
    fn dof(&self) -> usize {
        self.scene.dof()
    }

    fn lower(&self) -> &[f64] {
        &self.lower
    }

    fn upper(&self) -> &[f64] {
        &self.upper
    }

    fn margin(&self) -> f64 {
        self.scene.config().margin
    }

    /// `φ(q)`: minimum over the checked sphere pairs (m); `−∞` for a malformed `q`.
    fn clearance(&self, q: &[f64]) -> f64 {
        self.scene.clearance(q)
    }

    /// `φ(q)` and the exact `∂φ/∂q = nᵀ J_v` of the closest pair (a subgradient at ties).
    /// A malformed `q` gives `−∞` and a zero gradient, which no planner accepts.
    fn clearance_grad(&self, q: &[f64], grad: &mut [f64]) -> f64 {
        match self.scene.clearance_with_gradient(q) {
            Ok((d, g)) if g.len() == grad.len() => {
                grad.copy_from_slice(&g);
                d
            }
            _ => {
                grad.iter_mut().for_each(|g| *g = 0.0);
                f64::NEG_INFINITY
            }
        }
    }

    /// The scene's early-exit test; `false` for a malformed `q` (whose clearance is `−∞`).
    fn clearance_exceeds(&self, q: &[f64], t: f64) -> bool {
        self.scene
            .checker()
            .clearance_exceeds(q, t)
            .unwrap_or(false)
    }

    /// Inside the joint limits and `φ(q) > δ`, with the scene's early-exit test (the same
    /// predicate as `clearance(q) > margin()`, but it stops at the first pair too close).
    fn is_free(&self, q: &[f64]) -> bool {
        self.in_bounds(q) && self.scene.is_collision_free(q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn the_early_exit_test_is_the_clearance_predicate() {
        let checker = ShelfChecker::gen3().expect("the Gen3 scene builds");
        let home = checker.scene().home().to_vec();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (mut above, mut below) = (0, 0);
        for _ in 0..200 {
            let q: Vec<f64> = home.iter().map(|h| h + rng.gen_range(-1.5..1.5)).collect();
            let phi = checker.clearance(&q);
            for t in [-0.01, 0.0, 0.03, 0.1] {
                let exceeds = checker.clearance_exceeds(&q, t);
                assert_eq!(exceeds, phi > t, "q = {q:?}, t = {t}, φ = {phi}");
                if exceeds {
                    above += 1;
                } else {
                    below += 1;
                }
            }
        }
        assert!(above > 50 && below > 50, "above {above}, below {below}");
        // A malformed configuration has clearance −∞.
        assert!(!checker.clearance_exceeds(&[0.0; 3], -1e9));
    }
}
