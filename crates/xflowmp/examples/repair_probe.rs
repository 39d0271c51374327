//! Diagnostic: what does the repair do to a plan's samples? Reads a `cargo xtask sample` plan
//! JSON (RobotPointMass, physical units) and, for each sample as it left the projection
//! (`projected_motions`, else `motions`), runs the experts' SQP from the sample, the
//! deviation-smoothing repair SQP and the detour repair, and prints the rounds and the
//! jerkiness TJ of design §9 of each result (the point mass's positions are already normalised).
//!
//! `cargo run --release -p xflowmp --example repair_probe -- plan.json [weight] [rounds]`
use xflowmp_motion::{Channel, MotionLayout};
use xflowmp_world::repair::repair_by_detour;
use xflowmp_world::sqp::{repair_sqp, smooth_sqp};
use xflowmp_world::{Env2D, RepairConfig};

/// TJ of flat positions `L × d` (normalised units), by the project's metric
/// ([`xflowmp_eval::jerkiness`] reads only the position channel).
fn jerkiness(q: &[f64], d: usize) -> anyhow::Result<f64> {
    let layout = MotionLayout::new(q.len() / d, d)?;
    let mut motion = vec![0.0f32; layout.width()];
    for (k, &v) in q.iter().enumerate() {
        motion[layout.index(k / d, Channel::Position, k % d)] = v as f32;
    }
    Ok(xflowmp_eval::jerkiness(&layout, &motion)?)
}

fn main() -> anyhow::Result<()> {
    let path = std::env::args()
        .nth(1)
        .ok_or_else(|| anyhow::anyhow!("usage: repair_probe <plan.json> [weight] [rounds]"))?;
    let weight: f64 = std::env::args().nth(2).map_or(Ok(1e-2), |w| w.parse())?;
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path)?)?;
    let (len, dof) = (
        doc["len"].as_u64().unwrap_or(0) as usize,
        doc["dof"].as_u64().unwrap_or(0) as usize,
    );
    let env = Env2D::default();
    let mut cfg = RepairConfig {
        smoothing_weight: weight,
        ..RepairConfig::default()
    };
    if let Some(r) = std::env::args().nth(3) {
        cfg.sqp_rounds = r.parse()?;
    }
    let key = if doc["projected_motions"].is_array() {
        "projected_motions"
    } else {
        "motions"
    };
    let motions = doc[key].as_array().cloned().unwrap_or_default();
    println!(
        "{key}: sample, TJ in, SQP (rounds, TJ), repair SQP (rounds, TJ), detour (rounds, TJ)"
    );
    for (i, m) in motions.iter().enumerate() {
        let flat: Vec<f64> = m
            .as_array()
            .ok_or_else(|| anyhow::anyhow!("motion {i} is not an array"))?
            .iter()
            .map(|v| v.as_f64().unwrap_or(f64::NAN))
            .collect();
        // Positions are the first d of each 3d block.
        let q: Vec<f64> = (0..len)
            .flat_map(|l| flat[l * 3 * dof..l * 3 * dof + dof].to_vec())
            .collect();
        let describe = |r: Result<(Vec<f64>, usize), _>| match r {
            Ok((p, rounds)) => format!(
                "{rounds:2} {:10.3e}",
                jerkiness(&p, dof).unwrap_or(f64::NAN)
            ),
            Err(_) => "    failed".to_string(),
        };
        println!(
            "{i:3} {:10.3e} | {} | {} | {}",
            jerkiness(&q, dof)?,
            describe(smooth_sqp(&env, &q, &cfg)),
            describe(repair_sqp(&env, &q, &cfg)),
            describe(repair_by_detour(&env, &q, &cfg, 0))
        );
    }
    Ok(())
}
