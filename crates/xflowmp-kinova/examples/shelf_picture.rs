//! Draws a smooth joint-space motion from home to the goal of one shelf cell and exports it.
//!
//! `cargo run -p xflowmp-kinova --release --example shelf_picture -- [mode] [out-dir]`
//! writes `gen3_shelf_mode<m>.svg` and `gen3_shelf_mode<m>.json` (ROS JointTrajectory). The
//! straight joint-space line is only a demonstration and may cut through the shelf; the
//! planners of `xflowmp-data` produce collision-free motions.

use xflowmp_kinova::plot::write_motion_svg;
use xflowmp_kinova::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mode: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(2);
    let out = std::path::PathBuf::from(args.next().unwrap_or_else(|| ".".into()));
    let scene = Scene::gen3_shelf()?;
    let goal = scene.goal_configuration(mode, 0)?;
    let home = scene.home().to_vec();
    let len = 64;
    let positions: Vec<Vec<f64>> = (0..len)
        .map(|l| {
            let s = l as f64 / (len - 1) as f64;
            let w = 3.0 * s * s - 2.0 * s * s * s;
            home.iter()
                .zip(&goal)
                .map(|(a, b)| a + w * (b - a))
                .collect()
        })
        .collect();
    let free = positions
        .iter()
        .filter(|q| scene.is_collision_free(q))
        .count();
    let motion = JointMotion::from_positions(positions, 4.0)?;
    let svg = out.join(format!("gen3_shelf_mode{mode}.svg"));
    let json = out.join(format!("gen3_shelf_mode{mode}.json"));
    write_motion_svg(&scene, &motion, &svg)?;
    JointTrajectory::from_motion(&scene.chain().joint_names(), &motion, "base_link")?
        .write_json(&json)?;
    println!(
        "mode {mode}: goal {goal:.3?}, {free}/{len} samples collision free; wrote {} and {}",
        svg.display(),
        json.display()
    );
    Ok(())
}
