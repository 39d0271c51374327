//! Builds one training minibatch for each method from a toy dataset of straight-line motions
//! and prints what a trainer receives. Run: `cargo run -p xflowmp-bridge --example training_batch`.

use rand::SeedableRng;
use xflowmp_bridge::prelude::*;
use xflowmp_motion::{diff, Channel, MotionBatch, MotionLayout};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let layout = MotionLayout::new(16, 2)?;
    // Eight straight lines from (−1, y) to (1, −y), with consistent q̇ and q̈.
    let rows: Vec<Vec<f32>> = (0..8)
        .map(|i| {
            let y = i as f32 / 4.0 - 1.0;
            let mut m = vec![0.0; layout.width()];
            for l in 0..layout.len {
                let u = l as f32 / (layout.len - 1) as f32;
                m[layout.index(l, Channel::Position, 0)] = -1.0 + 2.0 * u;
                m[layout.index(l, Channel::Position, 1)] = y - 2.0 * y * u;
            }
            diff::fill_derivatives(&layout, &mut m).map(|_| m)
        })
        .collect::<Result<_, _>>()?;
    let data = MotionBatch::from_rows(layout, &rows)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    for m in Method::ALL {
        let batch = Bridge::preset(m).training_batch(&data, &mut rng)?;
        println!(
            "{m:8} pairs → data rows {:?}, s[0] = {:.3}, σ_s[0] = {:.3}, λ[0] = {:.3}",
            batch.data_index, batch.s[0], batch.sigma[0], batch.lambda[0]
        );
    }
    Ok(())
}
