//! How well a trained field denoises its own training experts, beside the best any field could.
//!
//! For every expert `x1` of the given tasks and each flow time `s`, a state
//! `x_s = μ_s(x0, x1) + σ_s ε` is drawn with fresh noise (`x0, ε ~ N(0, I)`, independent
//! coupling: the pairing a sampler sees). The model's end point `x̂1` is the one its drift
//! points at through the mean path's map (`x̂1 = B⁻¹(v − A x_s)`, the network output itself
//! for the data parameterisation), as guided sampling reads it. The floor is the Bayes-optimal
//! end point `E[x1 | x_s]` over the task's experts ([`xflowmp_bridge::Bridge::posterior_mean`]).
//! Both are compared with `x1` on the grid positions: a spline model's states are decoded.
//! The error is the RMS over samples, coordinates and motions, in normalised units.

use faer::{MatMut, MatRef};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use xflowmp_bridge::DATA_PARAM_GAP;
use xflowmp_motion::{Channel, MotionLayout, MotionSpace, SplineCodec, Task};
use xflowmp_nets::{FastNet, Model};

use crate::PlanError;

/// The denoising error at one flow time.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DenoisingError {
    /// Flow time `s`.
    pub s: f64,
    /// RMS of the model's end point minus the expert, positions, normalised units.
    pub model: f64,
    /// RMS of the Bayes-optimal end point minus the expert.
    pub bayes: f64,
    /// Motions measured.
    pub motions: usize,
}

/// Motions per network pass.
const CHUNK: usize = 64;

/// The denoising errors of `model` on `experts` (per task: the task and its expert motions,
/// grid rows in normalised units) at each of `flow_times` (in `[0, 1)`), noise from `seed`.
pub fn denoising_errors(
    model: &Model,
    experts: &[(Task, Vec<Vec<f32>>)],
    flow_times: &[f64],
    seed: u64,
) -> Result<Vec<DenoisingError>, PlanError> {
    let grid = model.layout;
    let state = model.state_layout()?;
    let codec = match model.space {
        MotionSpace::Grid => None,
        MotionSpace::Spline(space) => Some(SplineCodec::new(space, grid)?),
    };
    // Every expert as a model-space state, grouped by task.
    let mut states: Vec<Vec<Vec<f32>>> = Vec::with_capacity(experts.len());
    for (task, rows) in experts {
        let group = rows
            .iter()
            .map(|m| {
                grid.check_width("expert motion", m.len())?;
                let mut z = match &codec {
                    None => m.clone(),
                    Some(c) => c.encode(m, &task.start, &task.goal)?,
                };
                model.channel_scale.to_model(&state, &mut z);
                Ok(z)
            })
            .collect::<Result<Vec<_>, PlanError>>()?;
        states.push(group);
    }
    let to_positions = |z: &[f32]| -> Result<Vec<f32>, PlanError> {
        let mut z = z.to_vec();
        model.channel_scale.from_model(&state, &mut z);
        let m = match &codec {
            None => z,
            Some(c) => {
                let mut g = vec![0.0; grid.width()];
                c.decode(&z, &mut g)?;
                g
            }
        };
        Ok(positions(&grid, &m))
    };
    // The experts' decoded positions, the same at every flow time.
    let truths: Vec<Vec<Vec<f32>>> = states
        .iter()
        .map(|group| group.iter().map(|z| to_positions(z)).collect())
        .collect::<Result<_, _>>()?;
    let mut net = FastNet::new(&model.field);
    let w = state.width();
    let mut out = Vec::with_capacity(flow_times.len());
    for &s in flow_times {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut err_model, mut err_bayes, mut count, mut motions) = (0.0, 0.0, 0usize, 0usize);
        for (((task, _), group), truth) in experts.iter().zip(&states).zip(&truths) {
            let candidates: Vec<&[f32]> = group.iter().map(Vec::as_slice).collect();
            for (chunk, chunk_truth) in group.chunks(CHUNK).zip(truth.chunks(CHUNK)) {
                let b = chunk.len();
                let mut x_s = vec![0f32; b * w];
                for (x1, row) in chunk.iter().zip(x_s.chunks_exact_mut(w)) {
                    let x0: Vec<f32> = (0..w).map(|_| rng.sample(StandardNormal)).collect();
                    let eps: Vec<f32> = (0..w).map(|_| rng.sample(StandardNormal)).collect();
                    row.copy_from_slice(&model.bridge.sample_at(&state, s, &x0, x1, &eps)?.x_s);
                }
                let mut v = vec![0f32; b * w];
                net.forward(
                    MatRef::from_row_major_slice(&x_s, b, w),
                    &vec![s as f32; b],
                    &vec![task.clone(); b],
                    MatMut::from_row_major_slice_mut(&mut v, b, w),
                )?;
                let x1_hat = match model.bridge.field_param.map(&model.bridge.path, s) {
                    Some(_) => v,
                    None => {
                        let map = model.bridge.path.prediction_map(s, DATA_PARAM_GAP);
                        let mut e = vec![0f32; b * w];
                        map.endpoint(&state, &x_s, &v, &mut e)?;
                        e
                    }
                };
                let mut bayes = vec![0f32; w];
                for (i, truth) in chunk_truth.iter().enumerate() {
                    let row = &x_s[i * w..(i + 1) * w];
                    model
                        .bridge
                        .posterior_mean(&state, s, row, &candidates, &mut bayes)?;
                    let guess = to_positions(&x1_hat[i * w..(i + 1) * w])?;
                    let best = to_positions(&bayes)?;
                    for ((t, g), o) in truth.iter().zip(&guess).zip(&best) {
                        err_model += ((g - t) as f64).powi(2);
                        err_bayes += ((o - t) as f64).powi(2);
                    }
                    count += truth.len();
                    motions += 1;
                }
            }
        }
        let rms = |e: f64| (e / count.max(1) as f64).sqrt();
        out.push(DenoisingError {
            s,
            model: rms(err_model),
            bayes: rms(err_bayes),
            motions,
        });
    }
    Ok(out)
}

/// The position channel of a grid motion, `L·d` numbers.
fn positions(layout: &MotionLayout, m: &[f32]) -> Vec<f32> {
    (0..layout.len)
        .flat_map(|l| (0..layout.dof).map(move |j| m[layout.index(l, Channel::Position, j)]))
        .collect()
}
