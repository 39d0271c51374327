//! The lowest mean score loss a perfect score network can reach when the task fixes the data
//! (`Bridge::score_loss_floor`, averaged over `s ~ U[S_CLAMP, 1 − S_CLAMP]` as training draws
//! it), for XFlowMP's σ and order k. Compare with the `score_loss` column of a loss log.
//!
//! `cargo run --release -p xflowmp-bridge --example score_floor [σ k]`

use xflowmp_bridge::{Bridge, S_CLAMP};

fn mean_floor(b: &Bridge) -> f64 {
    let n = 100_000;
    let width = 1.0 - 2.0 * S_CLAMP;
    (0..n)
        .map(|i| {
            let s = S_CLAMP + width * (i as f64 + 0.5) / n as f64;
            b.score_loss_floor(s).unwrap_or(f64::NAN)
        })
        .sum::<f64>()
        / n as f64
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let grid: Vec<(f64, u8)> = match args.as_slice() {
        [] => [0.1, 0.3, 1.0]
            .iter()
            .flat_map(|&s| (1..=3).map(move |k| (s, k)))
            .collect(),
        [sigma, k] => vec![(sigma.parse()?, k.parse()?)],
        _ => return Err("usage: score_floor [σ k]".into()),
    };
    println!("| σ | k | mean score-loss floor (x1 known) | explained share of ε |");
    println!("|---|---|---|---|");
    for (sigma, k) in grid {
        let floor = mean_floor(&Bridge::xflowmp(sigma, k)?);
        println!("| {sigma} | {k} | {floor:.4} | {:.4} |", 1.0 - floor);
    }
    Ok(())
}
