//! Diagnostic: how well does a trained field denoise? For 16 RobotPointMass test experts x1 and
//! noise x0, at a few flow times s, the model's implied end point x̂1 (`x_s + (1 − s) v_θ` for a
//! velocity model, the output itself for a data model below `1 − gap`) against x1: RMS error of
//! the positions, and the roughness (RMS of second differences; the experts' is ≈ 1e-4).
//! Meaningful for the linear-path methods (FM, OT-CFM).
//!
//! `cargo run --release -p xflowmp --example denoise_probe -- fixtures/weights/rpm-fm.safetensors`
use faer::{MatMut, MatRef};
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use xflowmp_bridge::FieldParam;
use xflowmp_motion::Channel;
use xflowmp_nets::{FastNet, Model};

fn main() -> anyhow::Result<()> {
    let path = std::env::args()
        .nth(1)
        .ok_or_else(|| anyhow::anyhow!("usage: denoise_probe <weights.safetensors>"))?;
    let model = Model::load(std::path::Path::new(&path))?;
    let data = xflowmp_data::PointMassConfig::default().load_or_generate()?;
    let layout = model.layout;
    let mut net = FastNet::new(&model.field);
    let b = 16;
    let w = layout.width();
    let mut x1 = vec![0f32; b * w];
    let mut tasks = vec![];
    for i in 0..b {
        let k = i * 20; // one expert of each of 16 test tasks
        let row = data.test.motions.row_vec(k);
        x1[i * w..(i + 1) * w].copy_from_slice(&row);
        tasks.push(data.test.tasks[data.test.task_of[k]].clone());
    }
    model.channel_scale.to_model(&layout, &mut x1);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let x0: Vec<f32> = (0..b * w).map(|_| rng.sample(StandardNormal)).collect();
    for s in [0.1f64, 0.3, 0.5, 0.7, 0.9, 0.95, 0.99] {
        let xs: Vec<f32> = x0
            .iter()
            .zip(&x1)
            .map(|(a, c)| ((1.0 - s) as f32) * a + (s as f32) * c)
            .collect();
        let mut out = vec![0f32; b * w];
        net.forward(
            MatRef::from_row_major_slice(&xs, b, w),
            &vec![s as f32; b],
            &tasks,
            MatMut::from_row_major_slice_mut(&mut out, b, w),
        )?;
        let x1hat: Vec<f32> = match model.bridge.field_param {
            FieldParam::Velocity => xs
                .iter()
                .zip(&out)
                .map(|(x, v)| x + ((1.0 - s) as f32) * v)
                .collect(),
            FieldParam::Data { .. } => out.clone(),
        };
        let (mut e, mut e0, mut n) = (0f64, 0f64, 0usize);
        for i in 0..b {
            for l in 0..layout.len {
                for j in 0..layout.dof {
                    let k = i * w + layout.index(l, Channel::Position, j);
                    e += ((x1hat[k] - x1[k]) as f64).powi(2);
                    e0 += ((xs[k] / s as f32 - x1[k]) as f64).powi(2);
                    n += 1;
                }
            }
        }
        // roughness: RMS of second differences of x̂1's positions
        let mut r = 0f64;
        let mut rn = 0usize;
        for i in 0..b {
            for j in 0..layout.dof {
                for l in 1..layout.len - 1 {
                    let q = |l: usize| x1hat[i * w + layout.index(l, Channel::Position, j)] as f64;
                    r += (q(l + 1) - 2.0 * q(l) + q(l - 1)).powi(2);
                    rn += 1;
                }
            }
        }
        println!(
            "s {s:.2}: RMS(x̂1 − x1) = {:.4}  (x_s/s: {:.4})  roughness {:.5}",
            (e / n as f64).sqrt(),
            (e0 / n as f64).sqrt(),
            (r / rn as f64).sqrt()
        );
    }
    Ok(())
}
