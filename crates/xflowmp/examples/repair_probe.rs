//! Diagnostic: why does the SQP repair reject a plan's samples? Reads a `cargo xtask sample`
//! plan JSON (RobotPointMass, physical units) and runs the repair smoother on each sample.
use xflowmp_data::expert::{smooth_sqp, ExpertConfig};
use xflowmp_data::Env2D;

fn main() -> anyhow::Result<()> {
    let path = std::env::args()
        .nth(1)
        .ok_or_else(|| anyhow::anyhow!("usage: repair_probe <plan.json> [weight]"))?;
    let weight: f64 = std::env::args().nth(2).map_or(Ok(1e-2), |w| w.parse())?;
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path)?)?;
    let (len, dof) = (
        doc["len"].as_u64().unwrap_or(0) as usize,
        doc["dof"].as_u64().unwrap_or(0) as usize,
    );
    let env = Env2D::default();
    let mut cfg = ExpertConfig {
        smoothing_weight: weight,
        ..ExpertConfig::default()
    };
    if let Some(r) = std::env::args().nth(3) {
        cfg.sqp_rounds = r.parse()?;
    }
    let motions = doc["motions"].as_array().cloned().unwrap_or_default();
    for (i, m) in motions.iter().enumerate().take(8) {
        let flat: Vec<f64> = m
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        // positions are the first d of each 3d block
        let mut q = Vec::with_capacity(len * dof);
        for l in 0..len {
            for j in 0..dof {
                q.push(flat[l * 3 * dof + j]);
            }
        }
        match smooth_sqp(&env, &q, &cfg) {
            Ok((_, rounds)) => println!("sample {i}: repaired in {rounds} rounds"),
            Err(e) => println!("sample {i}: {e}"),
        }
    }
    Ok(())
}
