//! The three RobotPointMass environments of design §8 (from MPD / torch_robotics): a point robot
//! in the workspace `[-1, 1]²` among circles (radius 0.125) and boxes (0.2 × 0.2), margin 0.01.

use std::cmp::Ordering;

use serde::{Deserialize, Serialize};

use crate::geometry::{circle_distance, rectangle_distance};
use crate::{CollisionChecker, Obstacle, WorldError};

/// Circle radius of every RobotPointMass circle.
pub const CIRCLE_RADIUS: f64 = 0.125;
/// Full side of every RobotPointMass box.
pub const BOX_SIDE: f64 = 0.2;
/// Collision margin of design §8.
pub const MARGIN: f64 = 0.01;

const DENSE_CIRCLES: [[f64; 2]; 16] = [
    [-0.43378, 0.33346],
    [0.33135, 0.62881],
    [-0.56570, -0.48499],
    [0.42124, -0.66562],
    [0.05637, -0.51497],
    [-0.36962, -0.12316],
    [-0.87402, -0.40349],
    [-0.63592, 0.66831],
    [0.80878, 0.52879],
    [-0.02379, 0.45901],
    [0.11545, -0.12676],
    [0.14557, 0.16420],
    [0.62841, -0.43461],
    [0.17966, -0.89263],
    [0.67760, 0.88174],
    [-0.36088, 0.83135],
];

const DENSE_BOXES: [[f64; 2]; 14] = [
    [0.60778, 0.19512],
    [0.55753, 0.55088],
    [-0.33523, -0.68875],
    [-0.65726, 0.31828],
    [-0.66459, -0.01646],
    [0.81660, -0.19856],
    [-0.82222, -0.64486],
    [-0.28560, -0.36841],
    [-0.89465, 0.89624],
    [-0.23994, 0.60211],
    [-0.00619, 0.84562],
    [0.30510, -0.36620],
    [-0.10704, 0.13190],
    [0.71564, -0.69233],
];

const NARROW_CIRCLES: [[f64; 2]; 8] = [
    [0.33135, 0.62881],
    [-0.36962, -0.12316],
    [-0.87402, -0.40349],
    [0.80878, 0.52879],
    [0.67760, 0.88174],
    [-0.36088, 0.83135],
    [0.71564, -0.69233],
    [0.35, 0.0],
];

const NARROW_BOXES: [[f64; 2]; 9] = [
    [0.60778, 0.19512],
    [-0.33523, -0.68875],
    [-0.65726, 0.41828],
    [-0.66459, 0.01646],
    [0.81660, -0.19856],
    [-0.82222, -0.64486],
    [-0.89465, 0.89624],
    [-0.23994, 0.60211],
    [0.30510, -0.36620],
];

/// Which RobotPointMass environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum EnvKind {
    /// EnvDense2D: 16 circles and 14 boxes (the default).
    #[default]
    Dense,
    /// EnvSimple2D: the 15 circles of EnvDense2D without (0.11545, −0.12676); no boxes.
    Simple,
    /// EnvNarrowPassageDense2D: 8 circles, 9 boxes and two walls at (0, ±0.55) of 0.2 × 0.975.
    NarrowPassageDense,
}

impl EnvKind {
    /// All environments.
    pub const ALL: [EnvKind; 3] = [EnvKind::Dense, EnvKind::Simple, EnvKind::NarrowPassageDense];

    /// The MPD name (`EnvDense2D`, `EnvSimple2D`, `EnvNarrowPassageDense2D`).
    pub fn name(&self) -> &'static str {
        match self {
            EnvKind::Dense => "EnvDense2D",
            EnvKind::Simple => "EnvSimple2D",
            EnvKind::NarrowPassageDense => "EnvNarrowPassageDense2D",
        }
    }

    /// Parses an MPD name (case-insensitive, with or without the `Env` prefix and `2D` suffix).
    pub fn from_name(name: &str) -> Result<Self, WorldError> {
        let n = name.to_ascii_lowercase();
        let n = n.trim_start_matches("env").trim_end_matches("2d");
        match n {
            "dense" => Ok(EnvKind::Dense),
            "simple" => Ok(EnvKind::Simple),
            "narrowpassagedense" | "narrow" => Ok(EnvKind::NarrowPassageDense),
            _ => Err(WorldError::InvalidConfig(format!(
                "unknown environment {name:?}; expected EnvDense2D, EnvSimple2D or EnvNarrowPassageDense2D"
            ))),
        }
    }

    /// Builds the environment.
    pub fn build(&self) -> Env2D {
        let circles = |cs: &[[f64; 2]]| -> Vec<Obstacle> {
            cs.iter()
                .map(|c| Obstacle::sphere(c, CIRCLE_RADIUS))
                .collect()
        };
        let boxes = |bs: &[[f64; 2]]| -> Vec<Obstacle> {
            bs.iter()
                .map(|c| Obstacle::cuboid(c, &[BOX_SIDE, BOX_SIDE]))
                .collect()
        };
        let obstacles = match self {
            EnvKind::Dense => {
                let mut o = circles(&DENSE_CIRCLES);
                o.extend(boxes(&DENSE_BOXES));
                o
            }
            EnvKind::Simple => {
                let cs: Vec<[f64; 2]> = DENSE_CIRCLES
                    .iter()
                    .copied()
                    .filter(|c| *c != [0.11545, -0.12676])
                    .collect();
                circles(&cs)
            }
            EnvKind::NarrowPassageDense => {
                let mut o = circles(&NARROW_CIRCLES);
                o.extend(boxes(&NARROW_BOXES));
                o.push(Obstacle::cuboid(&[0.0, 0.55], &[0.2, 0.975]));
                o.push(Obstacle::cuboid(&[0.0, -0.55], &[0.2, 0.975]));
                o
            }
        };
        Env2D {
            kind: *self,
            obstacles,
            lower: [-1.0, -1.0],
            upper: [1.0, 1.0],
            margin: MARGIN,
        }
    }
}

/// A RobotPointMass environment: workspace box, obstacles, margin.
///
/// Clearance is the exact signed distance `φ(p) = minₖ φₖ(p)` over the obstacles, with the
/// gradient of the minimising obstacle.
#[derive(Debug, Clone, PartialEq)]
pub struct Env2D {
    /// Which environment this is.
    pub kind: EnvKind,
    /// Its obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Workspace lower corner.
    pub lower: [f64; 2],
    /// Workspace upper corner.
    pub upper: [f64; 2],
    /// Collision margin `δ`.
    pub margin: f64,
}

impl Default for Env2D {
    fn default() -> Self {
        EnvKind::default().build()
    }
}

impl Env2D {
    /// Number of circles and number of boxes.
    pub fn counts(&self) -> (usize, usize) {
        let circles = self
            .obstacles
            .iter()
            .filter(|o| matches!(o, Obstacle::Sphere { .. }))
            .count();
        (circles, self.obstacles.len() - circles)
    }

    /// The exact signed distance `φ(p) = minₖ φₖ(p)` (+∞ without obstacles).
    pub fn signed_distance(&self, p: &[f64]) -> f64 {
        self.obstacles
            .iter()
            .map(|o| o.signed_distance(p))
            .fold(f64::INFINITY, f64::min)
    }

    /// [`Env2D::signed_distance`] of each planar point of `points` (`n × 2`, row-major) into
    /// `phi` (the first `n` entries), with the same operations in the same order: the minimum
    /// runs over the obstacles in their order, each `φₖ` as [`Obstacle::signed_distance`]
    /// computes it, but every obstacle meets all points before the next one does, a loop the
    /// compiler vectorises.
    pub fn signed_distances(&self, points: &[f64], phi: &mut [f64]) {
        let n = (points.len() / 2).min(phi.len());
        let (mut xs, mut ys) = (vec![0.0; n], vec![0.0; n]);
        for ((x, y), p) in xs.iter_mut().zip(&mut ys).zip(points.chunks_exact(2)) {
            (*x, *y) = (p[0], p[1]);
        }
        let phi = &mut phi[..n];
        phi.fill(f64::INFINITY);
        for o in &self.obstacles {
            match o {
                Obstacle::Sphere { center, radius } if center.len() == 2 => {
                    let c = [center[0], center[1]];
                    for ((f, &a0), &a1) in phi.iter_mut().zip(&xs).zip(&ys) {
                        *f = f.min(circle_distance([a0, a1], c, *radius));
                    }
                }
                Obstacle::Box { center, half } if center.len() == 2 && half.len() == 2 => {
                    let (c, h) = ([center[0], center[1]], [half[0], half[1]]);
                    for ((f, &a0), &a1) in phi.iter_mut().zip(&xs).zip(&ys) {
                        *f = f.min(rectangle_distance([a0, a1], c, h));
                    }
                }
                _ => {
                    for (f, p) in phi.iter_mut().zip(points.chunks_exact(2)) {
                        *f = f.min(o.signed_distance(p));
                    }
                }
            }
        }
    }
}

/// Points per block of [`CollisionChecker::clearance_exceeds_each`] (a stack buffer of `φ`).
const BLOCK: usize = 256;

impl CollisionChecker for Env2D {
    fn dof(&self) -> usize {
        2
    }
    fn lower(&self) -> &[f64] {
        &self.lower
    }
    fn upper(&self) -> &[f64] {
        &self.upper
    }
    fn margin(&self) -> f64 {
        self.margin
    }
    fn clearance(&self, q: &[f64]) -> f64 {
        self.signed_distance(q)
    }
    /// Exact: the gradient of the nearest obstacle's signed distance (the first of equally near
    /// ones).
    fn clearance_grad(&self, q: &[f64], grad: &mut [f64]) -> f64 {
        let mut best = f64::INFINITY;
        let mut g = [0.0; 2];
        let mut nearest = [0.0; 2];
        for o in &self.obstacles {
            let phi = o.signed_distance_grad(q, &mut g);
            if phi < best {
                best = phi;
                nearest = g;
            }
        }
        for (out, n) in grad.iter_mut().zip(nearest) {
            *out = n;
        }
        best
    }
    /// `φ(q) > t` with an exit at the first obstacle no further than `t`: the same predicate as
    /// `clearance(q) > t` (whose minimum skips NaN, as `!(φₖ ≤ t)` does).
    fn clearance_exceeds(&self, q: &[f64], t: f64) -> bool {
        self.obstacles.iter().all(|o| {
            !matches!(
                o.signed_distance(q).partial_cmp(&t),
                Some(Ordering::Less | Ordering::Equal)
            )
        })
    }
    // Its `is_free` is the trait's own.
    fn is_free_each(&self, qs: &[f64], out: &mut [bool]) {
        crate::checker::free_from_batched_clearance(self, qs, out)
    }
    /// Obstacle by obstacle over blocks of points ([`Env2D::signed_distances`]), so the inner
    /// loop runs over independent points; `φ` of every point as [`Env2D::signed_distance`] gives
    /// it, bit for bit.
    fn clearance_exceeds_each(&self, qs: &[f64], t: f64, out: &mut [bool]) {
        let mut phi = [0.0; BLOCK];
        for (block, out) in qs.chunks(2 * BLOCK).zip(out.chunks_mut(BLOCK)) {
            let n = (block.len() / 2).min(out.len());
            self.signed_distances(&block[..2 * n], &mut phi[..n]);
            for (o, p) in out.iter_mut().zip(&phi[..n]) {
                *o = *p > t;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::checker::{first_collision, trajectory_is_free};
    use approx::assert_relative_eq;

    #[test]
    fn obstacle_numbers() {
        assert_eq!(EnvKind::Dense.build().counts(), (16, 14));
        assert_eq!(EnvKind::Simple.build().counts(), (15, 0));
        assert_eq!(EnvKind::NarrowPassageDense.build().counts(), (8, 11));
        for k in EnvKind::ALL {
            assert_eq!(EnvKind::from_name(k.name()).unwrap(), k);
        }
        assert!(EnvKind::from_name("EnvMaze").is_err());
    }

    #[test]
    fn signed_distances_at_hand_picked_points() {
        let env = EnvKind::Dense.build();
        // Centre of circle (0.33135, 0.62881): minus the radius.
        assert_relative_eq!(
            env.signed_distance(&[0.33135, 0.62881]),
            -0.125,
            epsilon = 1e-12
        );
        // Centre of box (0.60778, 0.19512): minus the half side.
        assert_relative_eq!(
            env.signed_distance(&[0.60778, 0.19512]),
            -0.1,
            epsilon = 1e-12
        );
        // Just right of that box's face, nearer to it than anything else.
        assert_relative_eq!(
            env.signed_distance(&[0.72778, 0.19512]),
            0.02,
            epsilon = 1e-9
        );
        // The corner (−1, −1): nearest is box (−0.82222, −0.64486), corner (−0.92222, −0.74486).
        let e = (0.07778f64.powi(2) + 0.25514f64.powi(2)).sqrt();
        assert_relative_eq!(env.signed_distance(&[-1.0, -1.0]), e, epsilon = 1e-9);
        // Narrow passage: the gap at the origin between the walls' ends at y = ±0.0625 and
        // the circle at (0.35, 0) (0.225 away): the walls are nearest.
        let np = EnvKind::NarrowPassageDense.build();
        assert_relative_eq!(np.signed_distance(&[0.0, 0.0]), 0.0625, epsilon = 1e-12);
        assert!(np.is_free(&[0.0, 0.0]));
        assert!(!np.is_free(&[0.0, 0.3]));
        assert!(!env.is_free(&[1.01, 0.0]));
    }

    #[test]
    fn segment_clipping_a_box_corner_is_caught() {
        // Box centred at (0.30510, −0.36620), corner at (0.40510, −0.26620). Both waypoints are
        // free, but the straight line between them passes 0.005 inside the corner.
        let env = EnvKind::Dense.build();
        let corner = [0.40510, -0.26620];
        let a = [corner[0] - 0.05 - 0.005, corner[1] + 0.05 - 0.005];
        let b = [corner[0] + 0.05 - 0.005, corner[1] - 0.05 - 0.005];
        assert!(
            env.is_free(&a) && env.is_free(&b),
            "{} {}",
            env.clearance(&a),
            env.clearance(&b)
        );
        let traj = [a[0], a[1], b[0], b[1]];
        assert_eq!(first_collision(&env, &traj).unwrap(), Some(0));
        // Shifted outward by 0.03 it passes.
        let c = [a[0] + 0.03, a[1] + 0.03, b[0] + 0.03, b[1] + 0.03];
        assert!(trajectory_is_free(&env, &c).unwrap());
    }

    #[test]
    fn exact_gradient_matches_default_finite_differences() {
        struct Fd(Env2D);
        impl CollisionChecker for Fd {
            fn dof(&self) -> usize {
                2
            }
            fn lower(&self) -> &[f64] {
                &self.0.lower
            }
            fn upper(&self) -> &[f64] {
                &self.0.upper
            }
            fn margin(&self) -> f64 {
                self.0.margin
            }
            fn clearance(&self, q: &[f64]) -> f64 {
                self.0.clearance(q)
            }
        }
        let env = EnvKind::Dense.build();
        let fd = Fd(env.clone());
        for p in [[0.0, 0.0], [0.5, -0.2], [-0.9, 0.1], [0.3, 0.9]] {
            let (mut g1, mut g2) = ([0.0; 2], [0.0; 2]);
            let a = env.clearance_grad(&p, &mut g1);
            let b = fd.clearance_grad(&p, &mut g2);
            assert_relative_eq!(a, b, epsilon = 1e-12);
            assert_relative_eq!(g1[0], g2[0], epsilon = 1e-6);
            assert_relative_eq!(g1[1], g2[1], epsilon = 1e-6);
        }
    }

    /// design §8's check point by point, as the definition reads: the first waypoint or
    /// interior point that is not free names its segment.
    fn first_collision_pointwise(env: &Env2D, positions: &[f64]) -> Option<usize> {
        let n = positions.len() / 2;
        for l in 0..n {
            let a = &positions[2 * l..2 * l + 2];
            if !env.is_free(a) {
                return Some(l);
            }
            if l + 1 < n {
                let b = &positions[2 * l + 2..2 * l + 4];
                for i in 1..=crate::checker::INTERPOLATED_POINTS {
                    let t = i as f64 / (crate::checker::INTERPOLATED_POINTS + 1) as f64;
                    let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
                    if !env.is_free(&p) {
                        return Some(l);
                    }
                }
            }
        }
        None
    }

    proptest::proptest! {
        /// The blocked, batched check finds the segment the point-by-point definition finds,
        /// on random walks that cross obstacles and the workspace's edge, or stay free.
        #[test]
        fn the_batched_check_finds_the_pointwise_first_collision(
            start in proptest::array::uniform2(-1.0f64..1.0),
            steps in proptest::collection::vec(proptest::array::uniform2(-0.02f64..0.02), 1..120),
        ) {
            let env = Env2D::default();
            let mut positions = start.to_vec();
            for s in &steps {
                let l = positions.len();
                positions.extend([positions[l - 2] + s[0], positions[l - 1] + s[1]]);
            }
            proptest::prop_assert_eq!(
                first_collision(&env, &positions).unwrap(),
                first_collision_pointwise(&env, &positions)
            );
        }

        /// The batch answers are the point-by-point ones, bit for bit: φ of every point of a
        /// batch longer than a block (with points on obstacle centres and outside the
        /// workspace), and the predicate `φ > t` of `clearance_exceeds`, in every environment.
        #[test]
        fn batch_clearances_are_the_pointwise_ones(
            points in proptest::collection::vec(proptest::array::uniform2(-1.3f64..1.3), 1..600),
            t in -0.1f64..0.2,
            kind in 0usize..3,
        ) {
            let env = [EnvKind::Dense, EnvKind::Simple, EnvKind::NarrowPassageDense][kind].build();
            let mut flat: Vec<f64> = points.iter().flatten().copied().collect();
            // An obstacle's centre, exactly.
            if let Some(Obstacle::Sphere { center, .. } | Obstacle::Box { center, .. }) = env.obstacles.first() {
                flat[0] = center[0];
                flat[1] = center[1];
            }
            let n = flat.len() / 2;
            let mut phi = vec![f64::NAN; n];
            env.signed_distances(&flat, &mut phi);
            let mut clear = vec![false; n];
            env.clearance_exceeds_each(&flat, t, &mut clear);
            for (i, q) in flat.chunks_exact(2).enumerate() {
                proptest::prop_assert_eq!(phi[i].to_bits(), env.signed_distance(q).to_bits());
                proptest::prop_assert_eq!(clear[i], env.clearance(q) > t);
                proptest::prop_assert_eq!(env.clearance_exceeds(q, t), env.clearance(q) > t);
            }
            let mut free = vec![false; n];
            env.is_free_each(&flat, &mut free);
            for (q, free) in flat.chunks_exact(2).zip(free) {
                proptest::prop_assert_eq!(free, env.in_bounds(q) && env.clearance(q) > env.margin());
            }
        }
    }
}
