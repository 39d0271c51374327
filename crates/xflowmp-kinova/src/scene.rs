//! The Kinova Gen3 shelf benchmark (design §8): a shelf of boxes in front of the robot, a small
//! block in every cell, planning modes = shelf cells, pre-grasp goals by IK.
//!
//! World frame = robot base frame: x forward, z up, floor at `z = 0`. The shelf stands at
//! `x ∈ [front, front + depth]`, `y ∈ [−width/2, width/2]`; its horizontal boards have their top
//! faces at `board_tops` (the lowest is a solid plinth down to the floor, the highest the roof);
//! vertical dividers split each level into `columns` cells. Mode `m = level · columns + column`.
//! The pre-grasp pose of a cell is the tool frame `standoff` in front of its block (−x) and
//! `lift` above the block centre, the tool z axis pointing into the shelf (+x), tool x along
//! +y and tool y along +z: the orientation of the Gen3 at its home configuration.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::chain::Chain;
use crate::collision::ChainCollisionChecker;
use crate::errors::{KinError, Result};
use crate::geometry::OrientedBox;
use crate::ik::IkConfig;

/// Kinova's "Home" configuration of the Gen3 (rad), the tool at about (0.456, 0.002, 0.434) m
/// pointing forward. Joint 3 is Kinova's literal 3.14, not π.
#[allow(clippy::approx_constant)]
pub const GEN3_HOME: [f64; 7] = [0.0, 0.26, 3.14, -2.27, 0.0, 0.96, 1.57];

/// Geometry of the shelf and the planning margins (all in metres).
#[derive(Debug, Clone, PartialEq)]
pub struct ShelfConfig {
    /// x of the shelf's open front face.
    pub front: f64,
    /// Depth along x (front face to the outside of the back wall).
    pub depth: f64,
    /// Width along y, centred on `y = 0`.
    pub width: f64,
    /// z of the top faces of the horizontal boards, ascending; `k + 1` boards make `k` levels.
    pub board_tops: Vec<f64>,
    /// Thickness of boards, side walls, dividers and back wall.
    pub thickness: f64,
    /// Cells per level (columns), separated by vertical dividers.
    pub columns: usize,
    /// Edge of the cubic block that sits in every cell.
    pub block_size: f64,
    /// Distance of the block centre behind the front face.
    pub block_inset: f64,
    /// Distance of the pre-grasp tool frame in front of the block centre (along −x).
    pub standoff: f64,
    /// Height of the pre-grasp tool frame above the block centre.
    pub lift: f64,
    /// Include a floor slab below `z = 0`.
    pub floor: bool,
    /// A configuration is collision free when its clearance exceeds this margin.
    pub margin: f64,
    /// Check self-collision between links at least this many movable joints apart (≥ 2);
    /// `None` disables it. See [`crate::SphereModel::from_chain`].
    pub self_collision: Option<usize>,
}

impl Default for ShelfConfig {
    fn default() -> Self {
        Self {
            front: 0.55,
            depth: 0.30,
            width: 0.90,
            board_tops: vec![0.10, 0.40, 0.70, 1.00],
            thickness: 0.02,
            columns: 2,
            block_size: 0.05,
            block_inset: 0.10,
            standoff: 0.10,
            lift: 0.04,
            floor: true,
            margin: 0.01,
            self_collision: Some(3),
        }
    }
}

/// One shelf cell: a planning mode.
#[derive(Debug, Clone, PartialEq)]
pub struct ShelfCell {
    /// Level, 0 = lowest.
    pub level: usize,
    /// Column, 0 = most negative y.
    pub column: usize,
    /// Inner lower corner of the free cell space.
    pub min: [f64; 3],
    /// Inner upper corner of the free cell space.
    pub max: [f64; 3],
    /// The block target standing on the cell's floor, centred in y.
    pub block: OrientedBox,
    /// Tool pose from which the block is grasped.
    pub pre_grasp: Isometry3<f64>,
}

/// The shelf scene: the robot, the shelf boxes and blocks, the cells and the collision checker.
#[derive(Debug, Clone)]
pub struct Scene {
    checker: ChainCollisionChecker,
    config: ShelfConfig,
    cells: Vec<ShelfCell>,
    home: Vec<f64>,
}

impl Scene {
    /// The Gen3 (embedded URDF) in front of the default shelf.
    pub fn gen3_shelf() -> Result<Self> {
        Self::new(Chain::gen3()?, ShelfConfig::default(), GEN3_HOME.to_vec())
    }

    /// Any serial robot in front of a shelf; `home` (inside the joint limits) is the start and
    /// IK rest configuration.
    pub fn new(chain: Chain, config: ShelfConfig, home: Vec<f64>) -> Result<Self> {
        chain.check_configuration(&home)?;
        if let Some((v, _)) = home
            .iter()
            .zip(chain.ranges())
            .find(|(v, r)| !r.contains(**v))
        {
            return Err(KinError::InvalidParameter {
                what: "home configuration entry",
                value: *v,
                reason: "every joint of the home configuration must lie inside its limits",
            });
        }
        let (boxes, cells) = build_shelf(&config)?;
        let checker = ChainCollisionChecker::new(chain, boxes, config.self_collision)?;
        Ok(Self {
            checker,
            config,
            cells,
            home,
        })
    }

    /// The robot.
    pub fn chain(&self) -> &Chain {
        self.checker.chain()
    }

    /// The collision checker (contacts and gradients for repair and linearised constraints).
    pub fn checker(&self) -> &ChainCollisionChecker {
        &self.checker
    }

    /// The shelf geometry.
    pub fn config(&self) -> &ShelfConfig {
        &self.config
    }

    /// Degrees of freedom.
    pub fn dof(&self) -> usize {
        self.chain().dof()
    }

    /// Lower and upper joint limits (continuous joints: `±2π`).
    pub fn joint_limits(&self) -> (Vec<f64>, Vec<f64>) {
        (self.chain().lower_limits(), self.chain().upper_limits())
    }

    /// Joint velocity limits (rad/s).
    pub fn velocity_limits(&self) -> Result<Vec<f64>> {
        self.chain().velocity_limits()
    }

    /// Boxes of the scene: floor (if any), shelf boards, walls, dividers and blocks.
    pub fn obstacles(&self) -> &[OrientedBox] {
        self.checker.obstacles()
    }

    /// The cells, indexed by planning mode.
    pub fn cells(&self) -> &[ShelfCell] {
        &self.cells
    }

    /// Number of planning modes (cells).
    pub fn num_modes(&self) -> usize {
        self.cells.len()
    }

    /// The start / rest configuration.
    pub fn home(&self) -> &[f64] {
        &self.home
    }

    /// The cell of planning mode `mode`.
    pub fn cell(&self, mode: usize) -> Result<&ShelfCell> {
        self.cells.get(mode).ok_or(KinError::UnknownMode {
            mode,
            count: self.cells.len(),
        })
    }

    /// Pre-grasp tool pose of planning mode `mode`.
    pub fn pre_grasp_pose(&self, mode: usize) -> Result<Isometry3<f64>> {
        Ok(self.cell(mode)?.pre_grasp)
    }

    /// Clearance (m) of configuration `q`: the smallest sphere–box or sphere–sphere distance.
    /// A configuration of the wrong length or with NaN entries has clearance `−∞`, so that a
    /// planner never accepts it.
    pub fn clearance(&self, q: &[f64]) -> f64 {
        self.checker.clearance(q).unwrap_or(f64::NEG_INFINITY)
    }

    /// `clearance(q) > margin`. Says nothing about joint limits (see [`Scene::is_valid`]).
    pub fn is_collision_free(&self, q: &[f64]) -> bool {
        self.checker
            .clearance_exceeds(q, self.config.margin)
            .unwrap_or(false)
    }

    /// Inside the joint limits and collision free.
    pub fn is_valid(&self, q: &[f64]) -> bool {
        self.chain().within_limits(q) && self.is_collision_free(q)
    }

    /// Clearance and its gradient `∂d/∂q` at the closest pair (for repairing samples).
    pub fn clearance_with_gradient(&self, q: &[f64]) -> Result<(f64, Vec<f64>)> {
        let (d, g) = self.checker.clearance_with_gradient(q)?;
        Ok((d, g.unwrap_or_else(|| vec![0.0; self.dof()])))
    }

    /// A collision-free configuration reaching the pre-grasp pose of `mode`, by IK.
    ///
    /// The seed draws the IK start as home plus a uniform perturbation of ±0.3 rad per joint and
    /// seeds the random restarts, so different seeds can give different arm postures for the
    /// same pose; the null-space pull keeps solutions near home. Reproducible per seed.
    pub fn goal_configuration(&self, mode: usize, seed: u64) -> Result<Vec<f64>> {
        let target = self.pre_grasp_pose(mode)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
        let mut initial: Vec<f64> = self
            .home
            .iter()
            .map(|h| h + rng.gen_range(-0.3..=0.3))
            .collect();
        self.chain().clamp(&mut initial);
        let config = IkConfig {
            rest: Some(self.home.clone()),
            seed,
            max_seeds: 60,
            ..IkConfig::default()
        };
        match self
            .chain()
            .inverse_kinematics_with(&target, &initial, &config, |q| self.is_collision_free(q))
        {
            Ok(sol) => Ok(sol.q),
            Err(KinError::IkRejected { converged, seeds }) => Err(KinError::NoCollisionFreeGoal {
                mode,
                seeds,
                detail: format!("{converged} IK solutions reached the pose, all in collision"),
            }),
            Err(KinError::Unreachable {
                position_error,
                rotation_error,
                ..
            }) => Err(KinError::NoCollisionFreeGoal {
                mode,
                seeds: config.max_seeds,
                detail: format!(
                    "pose unreachable, best residual {position_error:.3e} m, {rotation_error:.3e} rad"
                ),
            }),
            Err(e) => Err(e),
        }
    }
}

/// Boxes and cells of the shelf.
fn build_shelf(c: &ShelfConfig) -> Result<(Vec<OrientedBox>, Vec<ShelfCell>)> {
    let bad = |what: &'static str, value: f64, reason: &'static str| KinError::InvalidParameter {
        what,
        value,
        reason,
    };
    for (what, v) in [
        ("shelf depth", c.depth),
        ("shelf width", c.width),
        ("shelf thickness", c.thickness),
        ("block size", c.block_size),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(bad(what, v, "must be finite and > 0"));
        }
    }
    for (what, v) in [
        ("shelf front", c.front),
        ("block inset", c.block_inset),
        ("standoff", c.standoff),
        ("lift", c.lift),
        ("margin", c.margin),
    ] {
        if !v.is_finite() {
            return Err(bad(what, v, "must be finite"));
        }
    }
    if c.columns == 0 {
        return Err(bad("shelf columns", 0.0, "need at least one column"));
    }
    if c.board_tops.len() < 2 {
        return Err(bad(
            "shelf boards",
            c.board_tops.len() as f64,
            "need at least two boards (one level)",
        ));
    }
    if c.board_tops.iter().any(|z| !z.is_finite())
        || c.board_tops
            .windows(2)
            .any(|w| w[1] - w[0] <= c.thickness + c.block_size)
    {
        return Err(bad(
            "shelf board spacing",
            c.board_tops
                .windows(2)
                .map(|w| w[1] - w[0])
                .fold(f64::INFINITY, f64::min),
            "boards must ascend with gaps larger than thickness + block size",
        ));
    }
    if c.block_inset - 0.5 * c.block_size <= 0.0
        || c.block_inset + 0.5 * c.block_size >= c.depth - c.thickness
    {
        return Err(bad(
            "block inset",
            c.block_inset,
            "the block must stand inside the shelf depth",
        ));
    }
    let (x0, x1) = (c.front, c.front + c.depth);
    let (y0, y1) = (-0.5 * c.width, 0.5 * c.width);
    let t = c.thickness;
    let top = *c.board_tops.last().unwrap_or(&0.0);
    let mut boxes = Vec::new();
    if c.floor {
        boxes.push(OrientedBox::aabb([-1.0, -1.5, -0.05], [2.0, 1.5, 0.0])?);
    }
    // The plinth: the lowest board extends down to the floor.
    boxes.push(OrientedBox::aabb([x0, y0, 0.0], [x1, y1, c.board_tops[0]])?);
    for &z in &c.board_tops[1..] {
        boxes.push(OrientedBox::aabb([x0, y0, z - t], [x1, y1, z])?);
    }
    boxes.push(OrientedBox::aabb([x0, y0, 0.0], [x1, y0 + t, top])?);
    boxes.push(OrientedBox::aabb([x0, y1 - t, 0.0], [x1, y1, top])?);
    boxes.push(OrientedBox::aabb([x1 - t, y0, 0.0], [x1, y1, top])?);
    let inner = (y1 - y0 - 2.0 * t - (c.columns - 1) as f64 * t) / c.columns as f64;
    if inner <= c.block_size {
        return Err(bad(
            "shelf width",
            c.width,
            "columns are narrower than the block",
        ));
    }
    let col_y0 = |k: usize| y0 + t + k as f64 * (inner + t);
    for k in 1..c.columns {
        let y = col_y0(k) - t;
        boxes.push(OrientedBox::aabb([x0, y, 0.0], [x1, y + t, top])?);
    }
    // Tool z → +x, tool x → +y, tool y → +z (the home orientation).
    let r = Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, //
        1.0, 0.0, 0.0, //
        0.0, 1.0, 0.0,
    ));
    let rot = UnitQuaternion::from_rotation_matrix(&r);
    let mut cells = Vec::new();
    for (level, w) in c.board_tops.windows(2).enumerate() {
        for column in 0..c.columns {
            let (cy0, cy1) = (col_y0(column), col_y0(column) + inner);
            let floor_z = w[0];
            let h = 0.5 * c.block_size;
            let centre = Vector3::new(x0 + c.block_inset, 0.5 * (cy0 + cy1), floor_z + h);
            let block = OrientedBox::new(
                Isometry3::translation(centre.x, centre.y, centre.z),
                Vector3::new(h, h, h),
            )?;
            let tool = centre + Vector3::new(-c.standoff, 0.0, c.lift);
            cells.push(ShelfCell {
                level,
                column,
                min: [x0, cy0, floor_z],
                max: [x1 - t, cy1, w[1] - t],
                block,
                pre_grasp: Isometry3::from_parts(Translation3::from(tool), rot),
            });
            boxes.push(block);
        }
    }
    Ok((boxes, cells))
}
