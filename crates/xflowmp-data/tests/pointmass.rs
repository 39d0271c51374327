//! Expert planner and RobotPointMass datasets: collision freedom, exact endpoints, derivative
//! consistency, route diversity, reproducibility and typed errors.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use xflowmp_data::pointmass::sample_task;
use xflowmp_data::prelude::*;
use xflowmp_motion::{Channel, MotionLayout};
use xflowmp_world::checker::trajectory_is_free;
use xflowmp_world::prelude::*;
use xflowmp_world::timing::{motion_from_positions, route_distance};

fn small_config() -> ExpertConfig {
    ExpertConfig::default()
}

/// 20 random tasks of EnvDense2D, 5 experts each.
#[test]
fn twenty_random_tasks_give_valid_diverse_experts() {
    let env = EnvKind::Dense.build();
    let cfg = small_config();
    let lay = MotionLayout::new(cfg.len, 2).unwrap();
    let du = lay.du();
    let results: Vec<_> = (0..20u64)
        .into_par_iter()
        .map(|k| {
            let mut rng = ChaCha8Rng::seed_from_u64(1000 + k);
            let (s, g) = sample_task(&env, 1.0, 0.02, &mut rng).unwrap();
            let e = plan_experts(&env, &s, &g, 5, k, &cfg).unwrap();
            (s, g, e)
        })
        .collect();
    for (k, (s, g, experts)) in results.iter().enumerate() {
        assert!(
            s.iter().zip(g).map(|(a, b)| (a - b) * (a - b)).sum::<f64>() > 1.0,
            "task {k}: start and goal must be more than 1.0 apart"
        );
        assert_eq!(experts.len(), 5, "task {k}");
        for e in experts {
            assert_eq!(e.positions.len(), cfg.len * 2);
            // design §8 check, independently of the planner's own verdict.
            assert!(
                trajectory_is_free(&env, &e.positions).unwrap(),
                "task {k} collides"
            );
            // Exact endpoints (bit for bit).
            assert_eq!(&e.positions[..2], &s[..]);
            assert_eq!(&e.positions[2 * cfg.len - 2..], &g[..]);
            // Stored as f32 motions, the velocity and acceleration channels agree with central
            // finite differences of the stored position channel.
            let m = motion_from_positions(&lay, &e.positions).unwrap();
            for j in 0..2 {
                let q = lay.extract(&m, Channel::Position, j);
                let v = lay.extract(&m, Channel::Velocity, j);
                let a = lay.extract(&m, Channel::Acceleration, j);
                for l in 1..cfg.len - 1 {
                    let fd_v = (q[l + 1] as f64 - q[l - 1] as f64) / (2.0 * du);
                    let fd_a = (q[l + 1] as f64 - 2.0 * q[l] as f64 + q[l - 1] as f64) / (du * du);
                    assert!((v[l] as f64 - fd_v).abs() < 1e-3 * (1.0 + fd_v.abs()), "v");
                    assert!(
                        (a[l] as f64 - fd_a).abs() < 0.5 + 1e-3 * fd_a.abs(),
                        "a {} {fd_a}",
                        a[l]
                    );
                }
            }
        }
        // Not all the same route: two experts at least a route separation apart.
        let far = experts.iter().enumerate().any(|(i, a)| {
            experts[i + 1..].iter().any(|b| {
                let pa: Vec<Vec<f64>> = a.positions.chunks(2).map(|c| c.to_vec()).collect();
                let pb: Vec<Vec<f64>> = b.positions.chunks(2).map(|c| c.to_vec()).collect();
                route_distance(&pa, &pb, 128) > cfg.route_separation
            })
        });
        assert!(far, "task {k}: all experts took the same route");
    }
}

#[test]
fn same_seed_gives_identical_bytes_at_any_thread_count() {
    let cfg = PointMassConfig {
        train_tasks: 3,
        test_tasks: 2,
        experts_per_task: 3,
        seed: 7,
        progress: false,
        ..PointMassConfig::default()
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let a = one.install(|| cfg.generate()).unwrap().to_bytes().unwrap();
    let b = two.install(|| cfg.generate()).unwrap().to_bytes().unwrap();
    assert_eq!(a, b);
    let other = PointMassConfig {
        seed: 8,
        ..cfg.clone()
    };
    let c = other.generate().unwrap().to_bytes().unwrap();
    assert_ne!(a, c);
}

#[test]
fn dataset_round_trip_and_views() {
    let cfg = PointMassConfig {
        env: EnvKind::Simple,
        train_tasks: 3,
        test_tasks: 2,
        experts_per_task: 2,
        seed: 3,
        progress: false,
        ..PointMassConfig::default()
    };
    let ds = cfg.generate().unwrap();
    assert_eq!(ds.meta.train_counts, (3, 6));
    assert_eq!(ds.meta.test_counts, (2, 4));
    assert_eq!(ds.meta.environment, "EnvSimple2D");
    let dir = std::env::temp_dir().join(format!("xflowmp-data-rt-{}", std::process::id()));
    let path = dir.join("d.safetensors");
    ds.save(&path).unwrap();
    let back = Dataset::load(&path).unwrap();
    assert_eq!(back.meta, ds.meta);
    assert_eq!(back.to_bytes().unwrap(), ds.to_bytes().unwrap());
    let (batch, tasks, norm) = back.train_batch();
    assert_eq!(batch.batch(), 6);
    assert_eq!(tasks.len(), 6);
    assert_eq!(norm, ds.meta.normaliser);
    let lay = batch.layout();
    for (i, t) in tasks.iter().enumerate() {
        let row = batch.row_vec(i);
        let q0 = [
            row[lay.index(0, Channel::Position, 0)],
            row[lay.index(0, Channel::Position, 1)],
        ];
        let l = lay.len - 1;
        let q1 = [
            row[lay.index(l, Channel::Position, 0)],
            row[lay.index(l, Channel::Position, 1)],
        ];
        assert_eq!(q0.to_vec(), t.start);
        assert_eq!(q1.to_vec(), t.goal);
    }
    let groups = back.test.by_task();
    assert_eq!(groups.len(), 2);
    for g in &groups {
        assert_eq!(g.experts.batch(), 2);
        assert_eq!(g.task, back.test.tasks[g.index]);
    }
    // Truncated and foreign files are typed errors.
    let bytes = ds.to_bytes().unwrap();
    assert!(matches!(
        Dataset::from_bytes(&bytes[..bytes.len() / 2]),
        Err(DataError::Malformed { .. })
    ));
    assert!(matches!(
        Dataset::from_bytes(b"hello"),
        Err(DataError::Malformed { .. })
    ));
    // The cache: a good file is read without generating; a malformed one is regenerated and
    // replaced; a generator's error comes back as it is.
    let cached = Dataset::load_or_generate(&path, || panic!("the cached file was not used"));
    assert_eq!(cached.unwrap().to_bytes().unwrap(), bytes);
    std::fs::write(&path, b"hello").unwrap();
    let mut calls = 0;
    let fresh = Dataset::load_or_generate(&path, || {
        calls += 1;
        Ok(ds.clone())
    })
    .unwrap();
    assert_eq!((calls, fresh.to_bytes().unwrap()), (1, bytes.clone()));
    assert_eq!(std::fs::read(&path).unwrap(), bytes);
    let missing = dir.join("missing.safetensors");
    let err = Dataset::load_or_generate(&missing, || Err(DataError::InvalidConfig("no".into())));
    assert!(matches!(err, Err(DataError::InvalidConfig(_))));
    assert!(!missing.exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn invalid_endpoints_are_typed_errors() {
    let env = EnvKind::Dense.build();
    let cfg = small_config();
    let free = [-0.9, -0.9];
    // Start inside the circle at (0.33135, 0.62881).
    let r = plan_experts(&env, &[0.33135, 0.62881], &free, 2, 0, &cfg);
    assert!(
        matches!(
            r,
            Err(DataError::World(WorldError::InCollision {
                what: "start",
                ..
            }))
        ),
        "{r:?}"
    );
    // Goal inside the margin of a box face (clearance 0.005 < 0.01).
    let r = plan_experts(&env, &free, &[0.71278, 0.19512], 2, 0, &cfg);
    assert!(
        matches!(
            r,
            Err(DataError::World(WorldError::InCollision {
                what: "goal",
                ..
            }))
        ),
        "{r:?}"
    );
    let r = plan_experts(&env, &[1.2, 0.0], &free, 2, 0, &cfg);
    assert!(
        matches!(
            r,
            Err(DataError::World(WorldError::OutOfBounds {
                what: "start",
                ..
            }))
        ),
        "{r:?}"
    );
    let r = plan_experts(&env, &free, &[0.0, -1.0001], 2, 0, &cfg);
    assert!(
        matches!(
            r,
            Err(DataError::World(WorldError::OutOfBounds {
                what: "goal",
                ..
            }))
        ),
        "{r:?}"
    );
    let r = plan_experts(&env, &free, &[0.0, 0.0, 0.0], 2, 0, &cfg);
    assert!(
        matches!(
            r,
            Err(DataError::World(WorldError::DimensionMismatch { .. }))
        ),
        "{r:?}"
    );
    let r = plan_experts(&env, &[f64::NAN, 0.0], &free, 2, 0, &cfg);
    assert!(
        matches!(r, Err(DataError::World(WorldError::NonFinite(_)))),
        "{r:?}"
    );
    let bad = PointMassConfig {
        test_tasks: 0,
        ..PointMassConfig::default()
    };
    assert!(matches!(bad.generate(), Err(DataError::InvalidConfig(_))));
}

#[test]
fn svg_plot_draws_environment_and_motions() {
    let env = EnvKind::NarrowPassageDense.build();
    let cfg = small_config();
    let lay = MotionLayout::new(cfg.len, 2).unwrap();
    let (s, g) = ([-0.8, 0.0], [0.8, 0.1]);
    let experts = plan_experts(&env, &s, &g, 2, 1, &cfg).unwrap();
    let rows: Vec<Vec<f32>> = experts
        .iter()
        .map(|e| motion_from_positions(&lay, &e.positions).unwrap())
        .collect();
    let batch = xflowmp_motion::MotionBatch::from_rows(lay, &rows).unwrap();
    let norm = xflowmp_motion::Normaliser::from_bounds(&[-1.0, -1.0], &[1.0, 1.0], 5.0).unwrap();
    let task = xflowmp_motion::Task::new(vec![-0.8, 0.0], vec![0.8, 0.1]).unwrap();
    let layer = Layer {
        motions: &batch,
        rgb: [0, 0, 255],
        opacity: 0.7,
    };
    let svg = plot_motions_svg(&env, &norm, &[layer], &[task], "narrow").unwrap();
    assert!(svg.starts_with("<svg"));
    // 8 circles drawn as polygons, 11 boxes as rectangles, 2 motion polylines.
    assert_eq!(svg.matches("<polygon").count(), 8, "{}", &svg[..400]);
    assert!(svg.matches("<rect").count() >= 11);
    assert!(svg.matches("<polyline").count() >= 2);
    assert!(svg.contains("narrow"));
}

/// The planner is generic: a 3-D checker that only provides `clearance` (finite-difference
/// gradient by default), like the Kinova scene will, gets collision-free experts with exact
/// endpoints.
#[test]
fn planner_works_in_three_dimensions_with_a_clearance_only_checker() {
    struct Balls {
        lower: Vec<f64>,
        upper: Vec<f64>,
        balls: Vec<Obstacle>,
    }
    impl CollisionChecker for Balls {
        fn dof(&self) -> usize {
            3
        }
        fn lower(&self) -> &[f64] {
            &self.lower
        }
        fn upper(&self) -> &[f64] {
            &self.upper
        }
        fn margin(&self) -> f64 {
            0.01
        }
        fn clearance(&self, q: &[f64]) -> f64 {
            self.balls
                .iter()
                .map(|b| b.signed_distance(q))
                .fold(f64::INFINITY, f64::min)
        }
    }
    let world = Balls {
        lower: vec![-1.0; 3],
        upper: vec![1.0; 3],
        balls: vec![
            Obstacle::sphere(&[0.0, 0.0, 0.0], 0.4),
            Obstacle::cuboid(&[0.0, 0.6, 0.0], &[0.3, 0.3, 1.2]),
        ],
    };
    let (s, g) = ([-0.8, 0.0, 0.0], [0.8, 0.1, 0.1]);
    let cfg = ExpertConfig::default();
    let experts = plan_experts(&world, &s, &g, 3, 5, &cfg).unwrap();
    assert_eq!(experts.len(), 3);
    for e in &experts {
        assert_eq!(&e.positions[..3], &s);
        assert_eq!(&e.positions[3 * cfg.len - 3..], &g);
        assert!(trajectory_is_free(&world, &e.positions).unwrap());
    }
}

#[test]
fn shortcutting_keeps_ends_and_never_lengthens() {
    use xflowmp_world::rrt::{path_length, rrt_connect, shortcut, shortcut_greedy, RrtConfig};
    let env = EnvKind::Dense.build();
    let cfg = RrtConfig::default();
    for seed in 0..10u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (s, g) = sample_task(&env, 1.0, 0.02, &mut rng).unwrap();
        let raw = rrt_connect(&env, &s, &g, &cfg, &mut rng).unwrap();
        let a = shortcut_greedy(&env, &raw, cfg.resolution);
        let b = shortcut(&env, &a, 100, cfg.resolution, &mut rng);
        for p in [&raw, &a, &b] {
            assert_eq!(p[0], s.to_vec());
            assert_eq!(p[p.len() - 1], g.to_vec());
            for w in p.windows(2) {
                assert!(xflowmp_world::checker::segment_is_free(
                    &env,
                    &w[0],
                    &w[1],
                    cfg.resolution
                ));
            }
        }
        assert!(path_length(&a) <= path_length(&raw) + 1e-12);
        assert!(path_length(&b) <= path_length(&a) + 1e-12);
    }
}

#[test]
fn the_default_cache_file_names_are_pinned() {
    // The names hash the generator's configuration: a change to its serde form (fields, their
    // names or defaults) would silently regenerate every cached data set.
    assert_eq!(
        PointMassConfig::default().file_name(),
        "rpm-EnvDense2D-L256-200x20-test20-seed0-rrtc-sqp-1-3b0f9132.safetensors"
    );
    assert_eq!(
        KinovaShelfConfig::default().file_name(),
        "kinova-shelf-L256-300x8-test24-seed0-rrtc-sqp-1-3e9a8b4e.safetensors"
    );
}
