//! Diagnostic: how far do RobotPointMass samples go into obstacles, at each stage? For the first
//! tasks of the training or the test split, the shipped weights plan 25 samples with their
//! recorded settings; per sample, the deepest penetration `min_l φ(q_l) − δ` (design §8's signed
//! distance less the margin; negative = in collision) of the raw motion, of the raw motion
//! low-passed by a moving average (its white noise removed), of the projected motion, and of the
//! experts. Separates "the network's routes cut through obstacles" from "the projection pushes
//! them in".
//!
//! `cargo run --release -p xflowmp --example clearance_probe -- fixtures/weights/rpm-xflowmp.safetensors train 10`
use xflowmp::{CheckerEnvironment, Planner};
use xflowmp_motion::{Channel, MotionBatch, MotionLayout};
use xflowmp_world::Env2D;

fn depth(env: &Env2D, layout: &MotionLayout, m: &[f32]) -> f64 {
    let x = layout.extract_f64(m, Channel::Position, 0);
    let y = layout.extract_f64(m, Channel::Position, 1);
    x.iter()
        .zip(&y)
        .map(|(&a, &b)| env.signed_distance(&[a, b]) - env.margin)
        .fold(f64::INFINITY, f64::min)
}

fn low_pass(layout: &MotionLayout, m: &[f32], half: usize) -> Vec<f32> {
    let mut out = m.to_vec();
    for j in 0..layout.dof {
        let q = layout.extract(m, Channel::Position, j);
        let n = q.len();
        let f: Vec<f32> = (0..n)
            .map(|l| {
                let lo = l.saturating_sub(half);
                let hi = (l + half).min(n - 1);
                q[lo..=hi].iter().sum::<f32>() / (hi - lo + 1) as f32
            })
            .collect();
        layout.insert(&mut out, Channel::Position, j, &f);
    }
    out
}

/// RMS second difference of the positions over samples `range` (white noise of std ε gives
/// ≈ 2.45 ε; the experts' is ≈ 1e-4).
fn roughness(layout: &MotionLayout, m: &[f32], range: std::ops::Range<usize>) -> f64 {
    let mut sum = 0.0;
    let mut n = 0;
    for j in 0..layout.dof {
        let q = layout.extract_f64(m, Channel::Position, j);
        for l in range.clone() {
            if l >= 1 && l + 1 < q.len() {
                sum += (q[l + 1] - 2.0 * q[l] + q[l - 1]).powi(2);
                n += 1;
            }
        }
    }
    (sum / n.max(1) as f64).sqrt()
}

fn summary(name: &str, d: &mut [f64]) {
    d.sort_by(f64::total_cmp);
    let free = d.iter().filter(|&&v| v > 0.0).count();
    let q = |p: f64| d[((d.len() - 1) as f64 * p).round() as usize];
    println!(
        "{name:10} free {free:4}/{:4}  depth quantiles 10% {:+.4}  50% {:+.4}  90% {:+.4}",
        d.len(),
        q(0.1),
        q(0.5),
        q(0.9)
    );
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    anyhow::ensure!(
        args.len() >= 2,
        "usage: clearance_probe <weights.safetensors> [train|test] [tasks] [solver JSON]"
    );
    let split = args.get(2).map_or("train", String::as_str);
    let tasks: usize = args.get(3).map_or(Ok(10), |s| s.parse())?;
    let data = xflowmp_data::PointMassConfig::default().load_or_generate()?;
    let groups = match split {
        "train" => data.train.by_task(),
        "test" => data.test.by_task(),
        other => anyhow::bail!("unknown split '{other}' (train or test)"),
    };
    let mut planner = Planner::load_recorded(std::path::Path::new(&args[1]))?;
    if let Some(json) = args.get(4) {
        planner.settings.solver = serde_json::from_str(json)?;
    }
    let normaliser = planner
        .normaliser()
        .cloned()
        .ok_or_else(|| anyhow::anyhow!("no normaliser"))?;
    let env = Env2D::default();
    planner = planner.with_environment(Box::new(CheckerEnvironment::new(
        env.clone(),
        normaliser,
        "EnvDense2D",
    )))?;
    let layout = planner.layout();
    let (mut raw, mut smooth, mut proj, mut expert) = (vec![], vec![], vec![], vec![]);
    let len = layout.len;
    let (edge, mid) = (0..len / 16, len / 2 - len / 32..len / 2 + len / 32);
    let (mut rough_edge, mut rough_mid) = (0.0, 0.0);
    let rows = |b: &MotionBatch| (0..b.batch()).map(|i| b.row_vec(i)).collect::<Vec<_>>();
    for (k, g) in groups.iter().take(tasks).enumerate() {
        let plan = planner.plan(&g.task, 25, g.index as u64)?;
        if k == 0 {
            // The first task's experts (grey), raw (blue) and projected (orange) motions.
            use xflowmp_data::plot::{save_motions_svg, Layer};
            let layer = |motions, rgb| Layer {
                motions,
                rgb,
                opacity: 0.6,
            };
            let path = std::path::Path::new("target/clearance_probe.svg");
            save_motions_svg(
                path,
                &env,
                planner
                    .normaliser()
                    .ok_or_else(|| anyhow::anyhow!("no normaliser"))?,
                &[
                    layer(&g.experts, [90, 90, 90]),
                    layer(&plan.raw, [40, 90, 200]),
                    layer(&plan.projected, [240, 140, 40]),
                ],
                std::slice::from_ref(&g.task),
                &format!(
                    "{split} task {}: experts (grey), raw (blue), projected (orange)",
                    g.index
                ),
            )?;
            eprintln!("picture → {}", path.display());
        }
        for m in rows(&plan.raw) {
            raw.push(depth(&env, &layout, &m));
            rough_edge += roughness(&layout, &m, edge.clone()) / (25 * tasks) as f64;
            rough_mid += roughness(&layout, &m, mid.clone()) / (25 * tasks) as f64;
            smooth.push(depth(&env, &layout, &low_pass(&layout, &m, 4)));
        }
        for m in rows(&plan.projected) {
            proj.push(depth(&env, &layout, &m));
        }
        for m in rows(&g.experts) {
            expert.push(depth(&env, &layout, &m));
        }
    }
    println!(
        "{split} split, {tasks} tasks, {}, {:?}",
        args[1], planner.settings.solver
    );
    println!(
        "raw roughness (RMS second difference): first {} samples {rough_edge:.4}, middle {} {rough_mid:.4}",
        edge.len(),
        mid.len()
    );
    summary("raw", &mut raw);
    summary("raw MA9", &mut smooth);
    summary("projected", &mut proj);
    summary("experts", &mut expert);
    Ok(())
}
