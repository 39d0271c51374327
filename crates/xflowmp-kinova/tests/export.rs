//! A planned motion of the scene exported as a ROS JointTrajectory and drawn as SVG.

use xflowmp_kinova::plot::{motion_svg, paths_svg, write_motion_svg, write_paths_svg, PathLayer};
use xflowmp_kinova::prelude::*;
use xflowmp_motion::{Channel, MotionLayout, Normaliser};

/// Straight joint-space motion from home to the goal of mode 2, as a normalised flat motion.
fn motion(scene: &Scene) -> (JointMotion, Normaliser, MotionLayout, Vec<f32>) {
    let goal = scene.goal_configuration(2, 0).unwrap();
    let home = scene.home().to_vec();
    let len = 32;
    let positions: Vec<Vec<f64>> = (0..len)
        .map(|l| {
            let s = l as f64 / (len - 1) as f64;
            let w = 3.0 * s * s - 2.0 * s * s * s; // smoothstep: zero velocity at both ends
            home.iter()
                .zip(&goal)
                .map(|(a, b)| a + w * (b - a))
                .collect()
        })
        .collect();
    let jm = JointMotion::from_positions(positions, 4.0).unwrap();
    let (lo, hi) = scene.joint_limits();
    let n = Normaliser::from_bounds(&lo, &hi, 4.0).unwrap();
    let layout = MotionLayout::new(len, 7).unwrap();
    let mut flat = vec![0.0f32; layout.width()];
    for l in 0..len {
        for j in 0..7 {
            flat[layout.index(l, Channel::Position, j)] = jm.positions[l][j] as f32;
            flat[layout.index(l, Channel::Velocity, j)] = jm.velocities[l][j] as f32;
            flat[layout.index(l, Channel::Acceleration, j)] = jm.accelerations[l][j] as f32;
        }
    }
    n.normalise_motion(&layout, &mut flat).unwrap();
    (jm, n, layout, flat)
}

#[test]
fn normalised_motion_exports_as_joint_trajectory() {
    let s = Scene::gen3_shelf().unwrap();
    let (jm, n, layout, flat) = motion(&s);
    let back = JointMotion::from_normalised(&n, &layout, &flat).unwrap();
    for l in 0..jm.len() {
        for j in 0..7 {
            assert!((back.positions[l][j] - jm.positions[l][j]).abs() < 1e-5);
            assert!((back.velocities[l][j] - jm.velocities[l][j]).abs() < 1e-4);
        }
    }
    let t = JointTrajectory::from_motion(&s.chain().joint_names(), &back, "base_link").unwrap();
    assert_eq!(t.joint_names[6], "joint_7");
    assert_eq!(t.points.len(), 32);
    let last = &t.points[31].time_from_start;
    assert_eq!((last.sec, last.nanosec), (4, 0));
    // Smoothstep: the motion starts and ends at rest.
    assert!(t.points[0].velocities.iter().all(|v| v.abs() < 0.05));
    let v: serde_json::Value = serde_json::from_str(&t.to_json().unwrap()).unwrap();
    assert_eq!(v["points"][31]["positions"].as_array().unwrap().len(), 7);
}

#[test]
fn svg_shows_path_views_and_joint_limits() {
    let s = Scene::gen3_shelf().unwrap();
    let (jm, ..) = motion(&s);
    let svg = motion_svg(&s, &jm).unwrap();
    assert!(svg.starts_with("<svg"));
    assert!(svg.contains("top view"));
    assert!(svg.contains("side view"));
    for k in 1..=7 {
        assert!(
            svg.contains(&format!("joint_{k}")),
            "joint_{k} panel missing"
        );
    }
    assert!(svg.contains("polyline"));
    let dir = std::env::temp_dir().join(format!("xflowmp-kinova-svg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("motion.svg");
    write_motion_svg(&s, &jm, &path).unwrap();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), svg);
    std::fs::remove_dir_all(&dir).unwrap();
    // A motion of the wrong dimension is an error, not a panic.
    let short = JointMotion::from_positions(vec![vec![0.0; 3], vec![0.1; 3]], 1.0).unwrap();
    assert!(matches!(
        motion_svg(&s, &short),
        Err(KinError::Dimension { .. })
    ));
}

#[test]
fn paths_svg_draws_every_motion_of_every_layer_with_one_legend_entry_each() {
    let s = Scene::gen3_shelf().unwrap();
    let (jm, ..) = motion(&s);
    // A second motion, the first with joint 1 offset: a different end-effector path.
    let mut shifted = jm.positions.clone();
    for q in &mut shifted {
        q[0] += 0.2;
    }
    let other = JointMotion::from_positions(shifted, 4.0).unwrap();
    let experts = [jm.clone()];
    let samples = [jm.clone(), other.clone(), other];
    let layers = [
        PathLayer {
            motions: &experts,
            rgb: [120, 120, 120],
            opacity: 0.5,
            label: "experts",
        },
        PathLayer {
            motions: &samples,
            rgb: [31, 119, 180],
            opacity: 0.8,
            label: "samples",
        },
    ];
    let svg = paths_svg(&s, &layers, "test task 0").unwrap();
    assert!(svg.starts_with("<svg"));
    for text in ["test task 0", "top view", "side view", "experts", "samples"] {
        assert!(svg.contains(text), "{text} missing");
    }
    // Each label once per view, however many motions its layer has.
    assert_eq!(svg.matches("\nsamples\n").count(), 2);
    // In each of the two views: a polyline per motion in its layer's colour and opacity, and
    // one for its legend entry.
    let lines = |colour: &str| {
        svg.matches(&format!("<polyline fill=\"none\" {colour}"))
            .count()
    };
    assert_eq!(lines("opacity=\"0.8\" stroke=\"#1F77B4\""), 2 * (3 + 1));
    assert_eq!(lines("opacity=\"0.5\" stroke=\"#787878\""), 2 * (1 + 1));
    assert!(!svg.contains("joint_1"), "no joint panels");
    let dir = std::env::temp_dir().join(format!("xflowmp-kinova-paths-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("paths.svg");
    write_paths_svg(&s, &layers, "test task 0", &path).unwrap();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), svg);
    std::fs::remove_dir_all(&dir).unwrap();
    // Nothing to draw, or a motion of another arm, is an error, not a panic.
    let none = [PathLayer {
        motions: &[],
        rgb: [0, 0, 0],
        opacity: 1.0,
        label: "none",
    }];
    assert!(matches!(
        paths_svg(&s, &none, "empty"),
        Err(KinError::Dimension {
            what: "motions to draw",
            ..
        })
    ));
    let short = [JointMotion::from_positions(vec![vec![0.0; 3], vec![0.1; 3]], 1.0).unwrap()];
    let wrong = [PathLayer {
        motions: &short,
        rgb: [0, 0, 0],
        opacity: 1.0,
        label: "three joints",
    }];
    assert!(matches!(
        paths_svg(&s, &wrong, "wrong arm"),
        Err(KinError::Dimension { .. })
    ));
}
