//! Fetches (first use) and summarises the real LASA data:
//! `cargo run -p xflowmp-data --release --example lasa_summary`.

use xflowmp_data::lasa::{lasa_dataset, load_shapes, LasaConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let shapes = load_shapes()?;
    for (id, s) in shapes.iter().enumerate() {
        let d = &s.demos[0];
        println!(
            "{id:2} {:18} demos {} samples {} dt {:.5} start {:?} end {:?}",
            s.name,
            s.demos.len(),
            d.pos.len(),
            d.dt,
            d.pos[0],
            d.pos[d.pos.len() - 1]
        );
    }
    let ds = lasa_dataset(&shapes, &LasaConfig::default())?;
    println!(
        "normaliser {:?}\ntrain {:?} test {:?}",
        ds.meta.normaliser, ds.meta.train_counts, ds.meta.test_counts
    );
    Ok(())
}
