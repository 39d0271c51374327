//! Plans the experts of a few RobotPointMass tasks, prints timings and writes one SVG per
//! task: `cargo run -p xflowmp-data --release --example rpm_preview -- [tasks] [experts] [out dir]`.

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use xflowmp_data::pointmass::sample_task;
use xflowmp_data::prelude::*;
use xflowmp_motion::{MotionBatch, MotionLayout, Normaliser, Task};
use xflowmp_world::prelude::*;
use xflowmp_world::timing::motion_from_positions;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let tasks: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(6);
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(10);
    let out = std::path::PathBuf::from(
        args.get(3)
            .cloned()
            .unwrap_or_else(|| cache_dir().join("preview").display().to_string()),
    );
    let kind = std::env::var("ENV")
        .map(|e| EnvKind::from_name(&e))
        .unwrap_or(Ok(EnvKind::Dense))?;
    let env = kind.build();
    let cfg = ExpertConfig::default();
    let norm = Normaliser::from_bounds(&[-1.0, -1.0], &[1.0, 1.0], 5.0)?;
    let lay = MotionLayout::new(cfg.len, 2)?;
    let t0 = Instant::now();
    let results: Vec<_> = (0..tasks as u64)
        .into_par_iter()
        .map(|k| {
            let mut rng = ChaCha8Rng::seed_from_u64(k);
            let (s, g) = sample_task(&env, 1.0, 0.02, &mut rng).expect("task");
            let t = Instant::now();
            let e = plan_experts(&env, &s, &g, n, k, &cfg);
            (s, g, e, t.elapsed())
        })
        .collect();
    let wall = t0.elapsed();
    let mut total = 0;
    for (k, (s, g, e, dt)) in results.into_iter().enumerate() {
        let e = match e {
            Ok(e) => e,
            Err(err) => {
                println!("task {k}: {err}");
                continue;
            }
        };
        total += e.len();
        let routes: std::collections::BTreeSet<usize> = e.iter().map(|x| x.route).collect();
        let rounds: Vec<usize> = e.iter().map(|x| x.sqp_rounds).collect();
        println!(
            "task {k}: {} experts, {} routes, SQP rounds {rounds:?}, {:.0} ms",
            e.len(),
            routes.len(),
            dt.as_secs_f64() * 1e3
        );
        let rows: Vec<Vec<f32>> = e
            .iter()
            .map(|x| motion_from_positions(&lay, &x.positions))
            .collect::<Result<_, _>>()?;
        let batch = MotionBatch::from_rows(lay, &rows)?;
        let task = Task::new(
            s.iter().map(|&v| v as f32).collect(),
            g.iter().map(|&v| v as f32).collect(),
        )?;
        let layer = Layer {
            motions: &batch,
            rgb: [30, 90, 200],
            opacity: 0.8,
        };
        save_motions_svg(
            &out.join(format!("task{k}.svg")),
            &env,
            &norm,
            &[layer],
            &[task],
            &format!("{} task {k}", kind.name()),
        )?;
    }
    println!(
        "{total} experts in {:.2} s on {} threads: {:.1} experts/s; SVGs in {}",
        wall.as_secs_f64(),
        rayon::current_num_threads(),
        total as f64 / wall.as_secs_f64(),
        out.display()
    );
    Ok(())
}
