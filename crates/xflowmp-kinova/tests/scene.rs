//! The shelf scene: goals, collisions, clearance gradients.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use xflowmp_kinova::prelude::*;

fn scene() -> Scene {
    Scene::gen3_shelf().expect("default scene builds")
}

#[test]
fn goals_of_every_mode_are_collision_free_and_reach_the_pre_grasp() {
    let s = scene();
    assert_eq!(s.num_modes(), 6);
    let c = s.chain();
    for mode in 0..s.num_modes() {
        for seed in 0..3 {
            let q = s
                .goal_configuration(mode, seed)
                .unwrap_or_else(|e| panic!("mode {mode} seed {seed}: {e}"));
            assert!(
                s.is_collision_free(&q),
                "mode {mode} seed {seed}: clearance {}",
                s.clearance(&q)
            );
            assert!(s.is_valid(&q));
            let target = s.pre_grasp_pose(mode).unwrap();
            let p = c.end_pose(&q).unwrap();
            assert!((p.translation.vector - target.translation.vector).norm() < 1e-3);
            assert!((target.rotation * p.rotation.inverse()).angle() < 1e-2);
            // Reproducible per seed.
            assert_eq!(s.goal_configuration(mode, seed).unwrap(), q);
        }
    }
}

#[test]
fn cells_blocks_and_pre_grasps_are_where_documented() {
    let s = scene();
    for (m, cell) in s.cells().iter().enumerate() {
        assert_eq!(m, cell.level * 2 + cell.column);
        let b = cell.block.pose.translation.vector;
        // The block stands on the cell floor, inside the cell.
        assert!((b.z - 0.025 - cell.min[2]).abs() < 1e-12);
        assert!(b.y > cell.min[1] && b.y < cell.max[1]);
        // The pre-grasp is 0.10 m in front of the block, 0.04 m above its centre, tool z → +x.
        let t = cell.pre_grasp;
        assert!((t.translation.vector - (b + Vector3::new(-0.10, 0.0, 0.04))).norm() < 1e-12);
        assert!((t.rotation * Vector3::z() - Vector3::x()).norm() < 1e-12);
        // The pre-grasp point itself is free space.
        assert!(s
            .obstacles()
            .iter()
            .all(|o| o.signed_distance(&Point3::from(t.translation.vector)) > 0.0));
    }
    assert!(matches!(
        s.cell(6),
        Err(KinError::UnknownMode { mode: 6, count: 6 })
    ));
    assert!(s.goal_configuration(99, 0).is_err());
}

#[test]
fn home_is_free_and_reaching_through_the_shelf_is_not() {
    let s = scene();
    assert!(s.is_collision_free(s.home()));
    assert!(s.is_collision_free(&[0.0; 7]));
    // The arm laid flat on the floor.
    assert!(!s.is_collision_free(&[0.0, 2.2, 0.0, 0.0, 0.0, 0.0, 0.0]));
    // Tool pushed 0.25 m into the middle board of the left column: IK without the collision
    // test reaches it, and the result collides.
    let inside = Isometry3::from_parts(
        nalgebra::Translation3::new(0.70, -0.225, 0.39),
        s.pre_grasp_pose(0).unwrap().rotation,
    );
    let q = s
        .chain()
        .inverse_kinematics(&inside, s.home(), &IkConfig::default())
        .unwrap()
        .q;
    assert!(s.clearance(&q) < 0.0);
    // Invalid configurations are never free.
    assert_eq!(s.clearance(&[0.0; 3]), f64::NEG_INFINITY);
    assert!(!s.is_collision_free(&[f64::NAN; 7]));
    // Outside the joint limits: collision free maybe, valid never.
    assert!(!s.is_valid(&[0.0, 2.3, 0.0, 0.0, 0.0, 0.0, 0.0]));
}

#[test]
fn self_collision_of_a_folded_arm_is_detected() {
    let s = scene();
    // Elbow and wrist folded fully back: the bracelet comes down onto the upper arm.
    let folded = [0.0, 0.0, 0.0, 2.57, 0.0, 2.09, 0.0];
    let contacts = s.checker().contacts(&folded, 0.0).unwrap();
    assert!(contacts
        .iter()
        .any(|c| matches!(c.kind, ContactKind::SelfCollision { .. })));
    assert!(!s.is_collision_free(&folded));
    // Without self-collision checks the same configuration only sees the (distant) shelf.
    let free_cfg = ShelfConfig {
        self_collision: None,
        ..ShelfConfig::default()
    };
    let open = Scene::new(Chain::gen3().unwrap(), free_cfg, GEN3_HOME.to_vec()).unwrap();
    assert!(open.is_collision_free(&folded));
}

#[test]
fn clearance_gradients_match_finite_differences() {
    let s = scene();
    let c = s.checker();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut checked = 0;
    for _ in 0..40 {
        // Random configurations near the home / goal region, where contacts are interesting.
        let q: Vec<f64> = s
            .home()
            .iter()
            .map(|h| h + rng.gen_range(-0.8..0.8))
            .collect();
        for contact in c.contacts(&q, 0.15).unwrap() {
            // The box SDF is smooth outside the box; skip sphere centres inside a box.
            if let ContactKind::Obstacle { sphere, .. } = contact.kind {
                let r = c.model().spheres()[sphere].sphere.radius;
                if contact.distance < -r + 1e-3 {
                    continue;
                }
            }
            let eps = 1e-6;
            for k in 0..7 {
                let mut qp = q.clone();
                let mut qm = q.clone();
                qp[k] += eps;
                qm[k] -= eps;
                let find = |qq: &[f64]| {
                    c.contacts(qq, f64::INFINITY)
                        .unwrap()
                        .into_iter()
                        .find(|x| x.kind == contact.kind)
                        .unwrap()
                        .distance
                };
                let fd = (find(&qp) - find(&qm)) / (2.0 * eps);
                assert!(
                    (fd - contact.gradient[k]).abs() < 1e-5,
                    "{:?} joint {k}: fd {fd} vs {}",
                    contact.kind,
                    contact.gradient[k]
                );
            }
            checked += 1;
        }
    }
    assert!(checked > 50, "only {checked} contacts checked");
    // The clearance gradient is the gradient of the closest pair.
    let (d, g) = s.clearance_with_gradient(s.home()).unwrap();
    assert_eq!(d, s.clearance(s.home()));
    assert_eq!(g.len(), 7);
}

#[test]
fn the_clearance_gradient_is_the_nearest_contacts_bit_for_bit() {
    // `clearance_with_gradient` differentiates only the nearest pair; it must give what the
    // full contact list's first minimum gives, obstacle and self pairs alike.
    let s = scene();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut kinds = std::collections::BTreeSet::new();
    for _ in 0..300 {
        let q: Vec<f64> = s
            .home()
            .iter()
            .map(|h| h + rng.gen_range(-2.5..2.5))
            .collect();
        let all = s.checker().contacts(&q, f64::INFINITY).unwrap();
        let nearest = all
            .iter()
            .min_by(|a, b| a.distance.total_cmp(&b.distance))
            .unwrap();
        kinds.insert(matches!(nearest.kind, ContactKind::Obstacle { .. }));
        let (d, g) = s.checker().clearance_with_gradient(&q).unwrap();
        assert_eq!(d.to_bits(), nearest.distance.to_bits());
        assert_eq!(g.as_deref(), Some(&nearest.gradient[..]));
    }
    assert_eq!(kinds.len(), 2, "both kinds of nearest pair were seen");
}

#[test]
fn early_exit_test_agrees_with_the_clearance() {
    let s = scene();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (mut free, mut hit) = (0, 0);
    for _ in 0..300 {
        let q: Vec<f64> = s
            .home()
            .iter()
            .map(|h| h + rng.gen_range(-1.2..1.2))
            .collect();
        let d = s.clearance(&q);
        for t in [-0.02, 0.0, 0.01, 0.05] {
            assert_eq!(
                s.checker().clearance_exceeds(&q, t).unwrap(),
                d > t,
                "q = {q:?}, t = {t}"
            );
        }
        if s.is_collision_free(&q) {
            free += 1;
        } else {
            hit += 1;
        }
    }
    // The sample covers both outcomes, so the comparison above means something.
    assert!(free > 20 && hit > 20, "free {free}, colliding {hit}");
}

#[test]
fn gradient_step_repairs_a_collision() {
    // One step along the clearance gradient increases the clearance: the repair the planner
    // uses on colliding samples.
    let s = scene();
    let q = [0.0, 1.9, 0.0, 0.6, 0.0, 0.0, 0.0];
    let (d0, g) = s.clearance_with_gradient(&q).unwrap();
    assert!(
        d0 < 0.0,
        "start configuration should collide, clearance {d0}"
    );
    let step = 0.01 / g.iter().map(|v| v * v).sum::<f64>().sqrt();
    let q1: Vec<f64> = q.iter().zip(&g).map(|(a, b)| a + step * b).collect();
    assert!(s.clearance(&q1) > d0);
}

#[test]
fn bad_shelves_are_errors() {
    let c = Chain::gen3().unwrap();
    let bad = |cfg: ShelfConfig| Scene::new(c.clone(), cfg, GEN3_HOME.to_vec()).is_err();
    assert!(bad(ShelfConfig {
        columns: 0,
        ..ShelfConfig::default()
    }));
    assert!(bad(ShelfConfig {
        board_tops: vec![0.1],
        ..ShelfConfig::default()
    }));
    assert!(bad(ShelfConfig {
        board_tops: vec![0.1, 0.12],
        ..ShelfConfig::default()
    }));
    assert!(bad(ShelfConfig {
        depth: f64::NAN,
        ..ShelfConfig::default()
    }));
    assert!(bad(ShelfConfig {
        self_collision: Some(1),
        ..ShelfConfig::default()
    }));
    assert!(Scene::new(c.clone(), ShelfConfig::default(), vec![0.0; 6]).is_err());
    let outside = vec![0.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert!(Scene::new(c.clone(), ShelfConfig::default(), outside).is_err());
}

#[test]
fn scene_can_be_shared_across_threads() {
    // Expert generation checks collisions from rayon workers.
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<Scene>();
    assert_send_sync::<Chain>();
}
