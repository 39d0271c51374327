//! # xflowmp-nets
//!
//! The neural networks of XFlowMP (design §4–5): a FiLM-conditioned temporal U-Net over
//! channels-last motions `(B, L, 3d)`, used both as motion field `v_θ(x_s, s | 𝒯)` and as score
//! network `s_θ(x_s, s | 𝒯)`; its training on bridge batches with the loss
//! `𝓛 = mean ‖v_θ − u‖² + mean ‖σ_s s_θ + ε‖²` (design §3), Adam, gradient clipping, an EMA of the
//! weights and resumable checkpoints; self-describing safetensors files; and [`FastNet`], the
//! tape-free forward pass the sampler calls.
//!
//! * training path: dfdx 0.13's autograd tape with hand-written custom ops ([`tape`]);
//! * sampling path: the same kernels ([`kernels`]) without a tape, weights packed once,
//!   buffers reused, threads across the batch ([`fast`]).

#![warn(missing_docs)]

pub mod config;
mod error;
pub mod fast;
pub mod guide;
pub mod io;
pub mod kernels;
mod network;
pub mod optim;
mod real;
pub mod source;
pub mod tape;
pub mod train;
pub mod unet;

pub use config::{Activation, ArchPreset, UNetConfig};
pub use error::NetError;

pub use fast::FastNet;
pub use guide::{DriftGuide, GuideSpace, GuideStates};
pub use io::{Model, CHECKSUM_KEY, MAX_LEN};
pub use network::Network;
pub use optim::{AdamConfig, LrSchedule};
pub use real::Real;
pub use source::{task_ids, BatchSource, MemorySource, PairedSource};
pub use train::{StepStats, TrainConfig, Trainer};

/// The types most users need.
pub mod prelude {
    pub use crate::{
        Activation, ArchPreset, BatchSource, DriftGuide, FastNet, GuideSpace, GuideStates,
        LrSchedule, MemorySource, Model, NetError, Network, PairedSource, StepStats, TrainConfig,
        Trainer, UNetConfig,
    };
}
#[cfg(test)]
mod gradcheck;
