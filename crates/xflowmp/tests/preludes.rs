//! Every prelude of the workspace glob-imports beside every other: the module `all` imports
//! them all, and naming each of their items below is an error if two preludes export
//! different items under one name (Rust reports an ambiguous glob import only where the name
//! is used).

mod all {
    pub use xflowmp::prelude::*;
    pub use xflowmp_bridge::prelude::*;
    pub use xflowmp_data::prelude::*;
    pub use xflowmp_eval::prelude::*;
    pub use xflowmp_integrate::prelude::*;
    pub use xflowmp_kinova::prelude::*;
    pub use xflowmp_limits::prelude::*;
    pub use xflowmp_motion::prelude::*;
    pub use xflowmp_nets::prelude::*;
    pub use xflowmp_world::prelude::*;
}

#[allow(unused_imports)]
use all::{
    cache_dir, check_endpoint, consistency_error, energy, first_collision, integrate, jerkiness,
    judge_sample, load_lasa, mmd, plan_experts, plot_motions_svg, repair_by_detour, repair_sqp,
    save_motions_svg, smooth_sqp, trajectory_is_free, Activation, AdaptiveSdeSettings, ArchPreset,
    BatchProjection, BatchSource, Bridge, BridgeError, BridgeSample, BrownianPath, Chain,
    ChainCollisionChecker, Channel, ChannelScale, CheckerEnvironment, CollisionChecker, Contact,
    ContactKind, Coupling, CouplingScope, DataError, Dataset, DatasetMeta, DiffOperator, Diffusion,
    DriftForm, Endpoints, Env2D, EnvKind, Environment, EvalError, Expert, ExpertConfig, FastNet,
    FieldError, FixedMethod, Guidance, HalfSpace, IkConfig, IkSolution, IntegrateError, Isometry3,
    JointMotion, JointTrajectory, KinError, KinovaShelfConfig, LasaConfig, LasaShape, Layer,
    LimitKind, Limits, LimitsError, LrSchedule, MeanPath, MemorySource, Method, Model, MotionBatch,
    MotionError, MotionLayout, MotionSpace, NetError, Network, NoiseSchedule, Normaliser, Obstacle,
    OrientedBox, PairedSource, Plan, PlanError, Planner, Point3, PointMassConfig, ProjectionReport,
    ProjectionSpace, Projector, Real, RepairConfig, RrtConfig, RunOptions, SampleChecker,
    SampleVerdict, SamplerSettings, ScalarDiffusion, Scene, ShelfChecker, ShelfConfig,
    SmoothingProblem, SmoothingSolution, Smoothness, Snapshot, Solution, SolveStats, SolveStatus,
    SolverConfig, SphereModel, SplineBasis, SplineCodec, SplineSpace, Split, StateTracking, Stats,
    StepHook, StepStats, Task, TaskGroup, TaskVerdict, TimeGrid, TrainConfig, Trainer,
    TrainingBatch, Tsit45Settings, UNetConfig, UnitQuaternion, Vector3, VectorField, Violations,
    WorldError, GEN3_HOME, GEN3_URDF,
};

#[test]
fn the_world_trait_and_the_arm_checker_are_told_apart() {
    // The trait of xflowmp-world and the struct of xflowmp-kinova, both from the globs.
    fn takes_a_world(_: &dyn CollisionChecker) {}
    takes_a_world(&Env2D::default());
    let scene = Scene::gen3_shelf().expect("the shelf scene builds");
    let arm: &ChainCollisionChecker = scene.checker();
    let home = arm.clearance(&GEN3_HOME).expect("seven joint values");
    assert!(home > 0.0, "the home pose is free: clearance {home}");
}
