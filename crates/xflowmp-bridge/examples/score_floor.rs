//! The lowest mean score and field losses perfect networks can reach when the task fixes the
//! data (`Bridge::score_loss_floor`, `Bridge::field_loss_floor`, averaged over
//! `s ~ U[S_CLAMP, 1 − S_CLAMP]` as training draws it), for XFlowMP's σ and order k. Compare
//! with the `score_loss` and `field_loss` columns of a loss log: the baselines' field floor is
//! 0, so on LASA (one demonstration per task) the field floor is what XFlowMP's bridge noise
//! alone adds to its field loss.
//!
//! `cargo run --release -p xflowmp-bridge --example score_floor [σ k]`

use xflowmp_bridge::{Bridge, S_CLAMP};

/// The mean of `floor(s)` over the training draw of `s` (midpoint rule).
fn mean_over_s(floor: impl Fn(f64) -> Option<f64>) -> f64 {
    let n = 100_000;
    let width = 1.0 - 2.0 * S_CLAMP;
    (0..n)
        .map(|i| floor(S_CLAMP + width * (i as f64 + 0.5) / n as f64).unwrap_or(f64::NAN))
        .sum::<f64>()
        / n as f64
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let grid: Vec<(f64, u8)> = match args.as_slice() {
        [] => [0.03, 0.1, 0.3, 1.0]
            .iter()
            .flat_map(|&s| (1..=3).map(move |k| (s, k)))
            .collect(),
        [sigma, k] => vec![(sigma.parse()?, k.parse()?)],
        _ => return Err("usage: score_floor [σ k]".into()),
    };
    println!(
        "| σ | k | mean score-loss floor (x1 known) | explained share of ε | mean field-loss floor (x1 known) |"
    );
    println!("|---|---|---|---|---|");
    for (sigma, k) in grid {
        let b = Bridge::xflowmp(sigma, k)?;
        let score = mean_over_s(|s| b.score_loss_floor(s));
        let field = mean_over_s(|s| b.field_loss_floor(s));
        println!(
            "| {sigma} | {k} | {score:.4} | {:.4} | {field:.4} |",
            1.0 - score
        );
    }
    Ok(())
}
