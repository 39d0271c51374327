//! The Kinova Gen3 shelf data: every stored expert passes the checks of design §8 in physical
//! units, the duration respects the Gen3 velocity limits (and is the shortest that does, on
//! the 0.1 s grid), generation is byte-reproducible, the checker's gradient is exact.

use std::sync::OnceLock;

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use xflowmp_data::kinova_shelf::{required_duration, shelf_expert_config, DURATION_STEP};
use xflowmp_data::prelude::*;
use xflowmp_motion::{Channel, MotionLayout, Normaliser};
use xflowmp_world::checker::first_collision;
use xflowmp_world::prelude::*;

/// Gen3 velocity limits of design §8 (rad/s), written out so the test does not trust the URDF.
const V_MAX: [f64; 7] = [1.3963, 1.3963, 1.3963, 1.3963, 1.2218, 1.2218, 1.2218];

fn checker() -> &'static ShelfChecker {
    static C: OnceLock<ShelfChecker> = OnceLock::new();
    C.get_or_init(|| ShelfChecker::gen3().unwrap())
}

/// Every mode, one train and one test task each, two experts per task; a 0.1 s minimum
/// duration so that the velocity limits decide `T`.
fn tiny() -> KinovaShelfConfig {
    KinovaShelfConfig {
        train_tasks_per_mode: 1,
        test_tasks_per_mode: 1,
        experts_per_task: 2,
        duration: 0.1,
        seed: 11,
        progress: false,
        ..KinovaShelfConfig::default()
    }
}

fn tiny_dataset() -> &'static Dataset {
    static D: OnceLock<Dataset> = OnceLock::new();
    D.get_or_init(|| tiny().generate().unwrap())
}

/// Positions of row `i` (normalised, f32) and the whole physical motion `[q, q̇, q̈]`.
fn row(split: &Split, norm: &Normaliser, i: usize) -> (Vec<f32>, Vec<f32>) {
    let m = split.motions.row_vec(i);
    let mut phys = m.clone();
    norm.denormalise_motion(&split.motions.layout(), &mut phys)
        .unwrap();
    (m, phys)
}

fn positions(lay: &MotionLayout, m: &[f32], l: usize) -> Vec<f32> {
    (0..lay.dof)
        .map(|j| m[lay.index(l, Channel::Position, j)])
        .collect()
}

#[test]
fn checker_matches_the_scene() {
    let c = checker();
    let scene = c.scene();
    assert_eq!(c.dof(), 7);
    assert_eq!(c.margin(), scene.config().margin);
    let tau = std::f64::consts::TAU;
    // Continuous joints 1, 3, 5, 7 are planned within ±2π; design §8's ranges for the others.
    let expect = [tau, 2.24, tau, 2.57, tau, 2.09, tau];
    for (j, e) in expect.iter().enumerate() {
        assert!((c.upper()[j] - e).abs() < 1e-9, "joint {j}");
        assert!((c.lower()[j] + e).abs() < 1e-9, "joint {j}");
    }
    let v = c.velocity_limits().unwrap();
    for (a, b) in v.iter().zip(V_MAX) {
        assert!((a - b).abs() < 1e-9);
    }
    assert!(c.is_free(scene.home()));
    // Malformed configurations are never free.
    assert_eq!(c.clearance(&[0.0; 3]), f64::NEG_INFINITY);
    assert!(!c.is_free(&[0.0; 3]));
    assert!(!c.is_free(&[f64::NAN; 7]));
    let mut g = [1.0; 7];
    assert_eq!(c.clearance_grad(&[0.0; 3], &mut g), f64::NEG_INFINITY);
    assert_eq!(g, [0.0; 7]);
}

#[test]
fn exact_gradient_matches_finite_differences() {
    let c = checker();
    let scene = c.scene();
    let mut points = vec![scene.home().to_vec()];
    for mode in 0..scene.num_modes() {
        points.push(scene.goal_configuration(mode, 5).unwrap());
    }
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..6 {
        points.push(
            scene
                .home()
                .iter()
                .map(|h| h + rng.gen_range(-0.4..0.4))
                .collect(),
        );
    }
    for q in &points {
        let mut exact = [0.0; 7];
        let phi = c.clearance_grad(q, &mut exact);
        assert!((phi - c.clearance(q)).abs() < 1e-12);
        // Central differences, h = 1e-6 (the trait's default rule, written out).
        let h = 1e-6;
        let mut x = q.clone();
        for j in 0..7 {
            x[j] = q[j] + h;
            let fp = c.clearance(&x);
            x[j] = q[j] - h;
            let fm = c.clearance(&x);
            x[j] = q[j];
            let fd = (fp - fm) / (2.0 * h);
            assert!(
                (fd - exact[j]).abs() < 1e-5 * (1.0 + fd.abs()),
                "q {q:?} joint {j}: exact {} vs fd {fd}",
                exact[j]
            );
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn is_free_is_clearance_above_margin(
        dq in proptest::collection::vec(-1.5f64..1.5, 7)
    ) {
        let c = checker();
        let q: Vec<f64> = c.scene().home().iter().zip(&dq).map(|(h, d)| h + d).collect();
        prop_assert_eq!(c.is_free(&q), c.in_bounds(&q) && c.clearance(&q) > c.margin());
    }
}

#[test]
fn required_duration_of_a_linear_motion() {
    // q̃_j(u) = a_j u: q̃' = a_j everywhere, physical dq/du = a_j r_j, so T* = max |a_j| r_j / v_j.
    let lay = MotionLayout::new(5, 2).unwrap();
    let norm = Normaliser::from_bounds(&[-2.0, 0.0], &[2.0, 1.0], 1.0).unwrap();
    let a = [0.5f32, -3.0];
    let q: Vec<f64> = (0..5)
        .flat_map(|l| a.map(|s| (s * l as f32 / 4.0) as f64))
        .collect();
    let mut m = vec![0.0f32; lay.width()];
    for l in 0..5 {
        for j in 0..2 {
            m[lay.index(l, Channel::Position, j)] = q[l * 2 + j] as f32;
        }
    }
    xflowmp_motion::diff::fill_derivatives(&lay, &mut m).unwrap();
    // r = (2, 0.5); v = (1, 0.25): joint 0 needs 0.5·2/1 = 1, joint 1 needs 3·0.5/0.25 = 6.
    let t = required_duration(&lay, &m, &norm, &[1.0, 0.25]).unwrap();
    assert!((t - 6.0).abs() < 1e-5, "{t}");
    assert!(matches!(
        required_duration(&lay, &m, &norm, &[1.0]),
        Err(DataError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        required_duration(&lay, &m, &norm, &[1.0, 0.0]),
        Err(DataError::InvalidConfig(_))
    ));
    assert!(required_duration(&lay, &m[1..], &norm, &[1.0, 1.0]).is_err());
}

#[test]
fn every_expert_is_free_within_limits_and_hits_its_task() {
    let cfg = tiny();
    let ds = tiny_dataset();
    let c = checker();
    let scene = c.scene();
    let norm = ds.normaliser();
    let lay = ds.meta.layout;
    assert_eq!(ds.meta.benchmark, "KinovaGen3Shelf");
    assert_eq!((lay.len, lay.dof), (256, 7));
    assert_eq!(ds.meta.train_counts, (6, 12));
    assert_eq!(ds.meta.test_counts, (6, 12));
    // Normaliser from the joint limits.
    for j in 0..7 {
        assert!((norm.center[j] - 0.5 * (c.lower()[j] + c.upper()[j])).abs() < 1e-12);
        assert!((norm.radius[j] - 0.5 * (c.upper()[j] - c.lower()[j])).abs() < 1e-12);
    }
    let t = norm.duration;
    let mut worst: f64 = 0.0;
    for split in [&ds.train, &ds.test] {
        for (k, task) in split.tasks.iter().enumerate() {
            // Start: free, near home; goal: free, at the pre-grasp pose of the task's mode.
            let s = norm.denormalise_position(&task.start).unwrap();
            let g = norm.denormalise_position(&task.goal).unwrap();
            assert!(c.is_free(&s) && c.is_free(&g), "task {k}");
            for (x, h) in s.iter().zip(scene.home()) {
                assert!((x - h).abs() <= cfg.start_perturbation + 1e-6);
            }
            let mode = cfg.mode_of_task(k).unwrap();
            let pose = scene.chain().end_pose(&g).unwrap();
            let target = scene.pre_grasp_pose(mode).unwrap();
            let err = (pose.translation.vector - target.translation.vector).norm();
            assert!(
                err < 2e-4,
                "task {k} mode {mode}: goal {err} m from the pre-grasp pose"
            );
            assert_eq!(task.class_id, None);
        }
        for i in 0..split.motions.batch() {
            let (m, phys) = row(split, norm, i);
            let task = &split.tasks[split.task_of[i]];
            // Exactly the task's endpoints (the same f32 numbers).
            assert_eq!(positions(&lay, &m, 0), task.start);
            assert_eq!(positions(&lay, &m, lay.len - 1), task.goal);
            // design §8's check (5 interpolated points per segment, clearance > margin, inside
            // the joint limits) on the physical joint positions.
            let q: Vec<f64> = (0..lay.len)
                .flat_map(|l| norm.denormalise_position(&positions(&lay, &m, l)).unwrap())
                .collect();
            assert_eq!(first_collision(c, &q).unwrap(), None, "expert {i}");
            assert!(q.chunks_exact(7).all(|p| scene.chain().within_limits(p)));
            // Physical velocities within the Gen3 limits.
            for l in 0..lay.len {
                for j in 0..7 {
                    let v = phys[lay.index(l, Channel::Velocity, j)] as f64;
                    worst = worst.max(v.abs() / V_MAX[j]);
                    assert!(
                        v.abs() <= V_MAX[j] * (1.0 + 1e-6),
                        "expert {i} l {l} j {j}: {v}"
                    );
                    // The stored velocity is dq/du scaled by 1/T: compare with the
                    // position differences directly.
                    if l > 0 && l + 1 < lay.len {
                        let fd = (q[(l + 1) * 7 + j] - q[(l - 1) * 7 + j]) * (lay.len - 1) as f64
                            / (2.0 * t);
                        assert!((fd - v).abs() < 1e-4 * (1.0 + v.abs()));
                    }
                }
            }
        }
    }
    // T was lengthened from 0.1 s to the shortest multiple of 0.1 s that respects the limits
    // with the generator's 10⁻³ slack: at T − 0.1 some expert would exceed limit / (1 + 10⁻³).
    assert!(t > cfg.duration);
    assert!(worst <= 1.0 + 1e-6, "worst {worst}");
    assert!(
        worst * t / (t - DURATION_STEP) > 1.0 / (1.0 + 1e-3),
        "worst {worst} T {t}: a shorter T would do"
    );
}

#[test]
fn same_seed_gives_identical_bytes_at_any_thread_count() {
    let cfg = KinovaShelfConfig {
        modes: vec![1, 4],
        ..tiny()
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
    let other = KinovaShelfConfig {
        seed: 12,
        ..cfg.clone()
    };
    assert_ne!(other.generate().unwrap().to_bytes().unwrap(), a);
}

#[test]
fn too_short_a_maximum_duration_is_an_error() {
    let cfg = KinovaShelfConfig {
        modes: vec![4],
        experts_per_task: 1,
        duration: 0.1,
        max_duration: 0.2,
        ..tiny()
    };
    match cfg.generate() {
        Err(DataError::InvalidConfig(msg)) => assert!(msg.contains("velocity"), "{msg}"),
        other => panic!("expected a velocity-limit error, got {other:?}"),
    }
}

#[test]
fn invalid_settings_are_typed_errors() {
    let scene = checker().scene();
    let base = tiny();
    assert!(base.validate(scene).is_ok());
    let bad = [
        KinovaShelfConfig {
            modes: vec![6],
            ..base.clone()
        },
        KinovaShelfConfig {
            modes: vec![1, 1],
            ..base.clone()
        },
        KinovaShelfConfig {
            modes: vec![],
            ..base.clone()
        },
        KinovaShelfConfig {
            test_tasks_per_mode: 0,
            ..base.clone()
        },
        KinovaShelfConfig {
            duration: 3.0,
            max_duration: 2.0,
            ..base.clone()
        },
        KinovaShelfConfig {
            start_perturbation: f64::NAN,
            ..base.clone()
        },
    ];
    for cfg in bad {
        assert!(matches!(
            cfg.validate(scene),
            Err(DataError::InvalidConfig(_))
        ));
        assert!(matches!(cfg.generate(), Err(DataError::InvalidConfig(_))));
    }
}

#[test]
fn default_has_a_held_out_test_split_and_four_hundred_demonstrations_per_mode() {
    let cfg = KinovaShelfConfig::default();
    assert!(cfg.validate(checker().scene()).is_ok());
    assert_eq!(cfg.modes.len(), checker().scene().num_modes());
    assert!(cfg.train_tasks() >= 300 && cfg.experts_per_task >= 8);
    assert!(cfg.test_tasks() >= 24);
    assert_eq!(cfg.train_tasks_per_mode * cfg.experts_per_task, 400);
    assert_eq!(cfg.planner, shelf_expert_config());
    assert_eq!(cfg.planner.len, 256);
    let name = cfg.file_name();
    assert!(
        name.starts_with("kinova-shelf-L256-300x8-test24-seed0-"),
        "{name}"
    );
    assert_ne!(
        name,
        KinovaShelfConfig {
            seed: 1,
            ..cfg.clone()
        }
        .file_name()
    );
    // The progress bar does not change the file.
    assert_eq!(
        name,
        KinovaShelfConfig {
            progress: false,
            ..cfg
        }
        .file_name()
    );
}

#[test]
fn load_or_generate_caches_the_dataset() {
    let dir = std::env::temp_dir().join(format!("xflowmp-kinova-cache-{}", std::process::id()));
    // Only this test reads the cache directory, so setting the variable here is safe.
    std::env::set_var("XFLOWMP_CACHE", &dir);
    let cfg = KinovaShelfConfig {
        modes: vec![2],
        experts_per_task: 1,
        ..tiny()
    };
    assert!(cfg.cache_path().starts_with(&dir));
    let a = cfg.load_or_generate().unwrap();
    assert!(cfg.cache_path().exists());
    let b = cfg.load_or_generate().unwrap();
    assert_eq!(a.to_bytes().unwrap(), b.to_bytes().unwrap());
    assert_eq!(
        std::fs::read(cfg.cache_path()).unwrap(),
        a.to_bytes().unwrap()
    );
    std::fs::remove_dir_all(&dir).ok();
}
