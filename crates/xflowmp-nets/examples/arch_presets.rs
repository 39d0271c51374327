//! The U-Net presets at the benchmarks' horizons: parameters, multiply-adds of one forward pass
//! of one motion, and the convolutions' receptive field ([`UNetConfig::receptive_field`]) beside
//! the horizon `L` it has to cover.
//!
//! `cargo run --release -p xflowmp-nets --example arch_presets`
use xflowmp_motion::MotionLayout;
use xflowmp_nets::unet::UNet;
use xflowmp_nets::{ArchPreset, UNetConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("| preset | L | d | parameters | MACs per motion | receptive field |");
    println!("|---|---|---|---|---|---|");
    for (len, dof) in [(256, 2), (256, 7), (1000, 2)] {
        let layout = MotionLayout::new(len, dof)?;
        for p in [ArchPreset::Default, ArchPreset::Deep, ArchPreset::Large] {
            let cfg = UNetConfig::preset(p, layout, 0);
            if cfg.check_len(len).is_err() {
                println!(
                    "| {p:?} | {len} | {dof} | – (L not divisible by {}) | | |",
                    cfg.factor()
                );
                continue;
            }
            let net = UNet::new(&cfg)?;
            println!(
                "| {p:?} | {len} | {dof} | {} | {:.1} M | {} |",
                net.num_params(),
                net.macs(1, len) as f64 / 1e6,
                cfg.receptive_field()
            );
        }
    }
    Ok(())
}
