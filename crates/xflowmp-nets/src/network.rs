//! A network = a U-Net layer graph + its weights; the dfdx-tape forward pass.

use std::cell::RefCell;
use std::rc::Rc;

use dfdx::prelude::{Cpu, TensorFromVec};
use faer::{Mat, MatRef};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use xflowmp_motion::Task;

use crate::tape::{Scratch, TapeBackend};
use crate::unet::UNet;
use crate::{NetError, Real, UNetConfig};

/// A temporal U-Net with weights in element type `E` (f32 for use, f64 for gradient checks).
#[derive(Debug, Clone)]
pub struct Network<E: Real = f32> {
    unet: UNet,
    params: Vec<Vec<E>>,
}

impl<E: Real> Network<E>
where
    Cpu: TensorFromVec<E>,
{
    /// A freshly initialised network (seeded, reproducible).
    pub fn new(cfg: &UNetConfig, seed: u64) -> Result<Self, NetError> {
        let unet = UNet::new(cfg)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let params = unet.init_params(&mut rng);
        Ok(Self { unet, params })
    }

    /// A network from a graph and matching weights.
    pub fn from_params(unet: UNet, params: Vec<Vec<E>>) -> Result<Self, NetError> {
        if params.len() != unet.specs().len() {
            return Err(NetError::shape(
                "parameter tensors",
                unet.specs().len(),
                params.len(),
            ));
        }
        for (s, p) in unet.specs().iter().zip(&params) {
            if p.len() != s.numel() {
                return Err(NetError::Tensor {
                    name: s.name.clone(),
                    problem: format!(
                        "has {} values, expected {} ({:?})",
                        p.len(),
                        s.numel(),
                        s.shape
                    ),
                });
            }
        }
        Ok(Self { unet, params })
    }

    /// The layer graph.
    pub fn unet(&self) -> &UNet {
        &self.unet
    }

    /// The configuration.
    pub fn config(&self) -> &UNetConfig {
        self.unet.config()
    }

    /// The weights, one flat row-major vector per [`crate::unet::ParamSpec`].
    pub fn params(&self) -> &[Vec<E>] {
        &self.params
    }

    /// Mutable weights (the optimiser writes them).
    pub fn params_mut(&mut self) -> &mut [Vec<E>] {
        &mut self.params
    }

    /// Number of parameters.
    pub fn num_params(&self) -> usize {
        self.unet.num_params()
    }

    /// Checks a batch `x (B × L·C_in)` against the network and returns `L`.
    pub(crate) fn check_input(
        &self,
        rows: usize,
        cols: usize,
        tasks: usize,
    ) -> Result<usize, NetError> {
        let cin = self.config().in_channels;
        if !cols.is_multiple_of(cin) {
            return Err(NetError::Shape {
                what: format!("motion width (a multiple of C_in = {cin})"),
                expected: cin * (cols / cin).max(1),
                got: cols,
            });
        }
        if tasks != rows {
            return Err(NetError::shape("tasks (one per motion)", rows, tasks));
        }
        let len = cols / cin;
        self.config().check_len(len)?;
        Ok(len)
    }

    /// Forward pass through the dfdx tape (the training path): `x (B × L·C_in)`, flow times
    /// `s` and tasks ↦ `B × L·C_out`.
    pub fn forward_tape(
        &self,
        x: MatRef<'_, E>,
        s: &[f32],
        tasks: &[Task],
    ) -> Result<Mat<E>, NetError> {
        let (b, w) = (x.nrows(), x.ncols());
        let len = self.check_input(b, w, tasks.len())?;
        if s.len() != b {
            return Err(NetError::shape("flow times s", b, s.len()));
        }
        let (temb, tin, ids) = self.unet.conditioning::<E>(s, tasks)?;
        let dev = Cpu::default();
        let mut be = TapeBackend::new(
            &dev,
            &self.params,
            Rc::new(RefCell::new(Scratch::default())),
        );
        let data: Vec<E> = (0..b)
            .flat_map(|i| (0..w).map(move |k| x[(i, k)]))
            .collect();
        let xin = crate::unet::Backend::input(&mut be, data, b, len, self.config().in_channels)?;
        let out = self.unet.forward(&mut be, xin, temb, tin, ids.as_deref())?;
        let wo = out.l * out.c;
        Ok(Mat::from_fn(b, wo, |i, k| out.v[i * wo + k]))
    }
}
