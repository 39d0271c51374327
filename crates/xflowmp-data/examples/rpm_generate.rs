//! Generates (or loads from the cache) the default RobotPointMass dataset, prints its
//! metadata and timing, and draws the experts of the first test tasks:
//! `cargo run -p xflowmp-data --release --example rpm_generate -- [train tasks] [experts] [env]`.

use std::time::Instant;

use xflowmp_data::prelude::*;
use xflowmp_world::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let mut cfg = PointMassConfig::default();
    if let Some(n) = args.get(1).and_then(|s| s.parse().ok()) {
        cfg.train_tasks = n;
    }
    if let Some(n) = args.get(2).and_then(|s| s.parse().ok()) {
        cfg.experts_per_task = n;
    }
    if let Some(e) = args.get(3) {
        cfg.env = EnvKind::from_name(e)?;
    }
    let path = cfg.cache_path();
    let t = Instant::now();
    let ds = cfg.load_or_generate()?;
    let secs = t.elapsed().as_secs_f64();
    let n = ds.meta.train_counts.1 + ds.meta.test_counts.1;
    println!(
        "{}: {} train tasks / {} motions, {} test tasks / {} motions, in {secs:.1} s \
         ({:.1} experts/s, {} threads)\n{}",
        ds.meta.environment,
        ds.meta.train_counts.0,
        ds.meta.train_counts.1,
        ds.meta.test_counts.0,
        ds.meta.test_counts.1,
        n as f64 / secs,
        rayon::current_num_threads(),
        path.display()
    );
    let env = cfg.env.build();
    for g in ds.test.by_task().iter().take(3) {
        let out = path.with_extension(format!("test{}.svg", g.index));
        let layer = Layer {
            motions: &g.experts,
            rgb: [30, 90, 200],
            opacity: 0.8,
        };
        let title = format!("{} test task {}", ds.meta.environment, g.index);
        save_motions_svg(
            &out,
            &env,
            ds.normaliser(),
            &[layer],
            std::slice::from_ref(&g.task),
            &title,
        )?;
        println!("{}", out.display());
    }
    Ok(())
}
