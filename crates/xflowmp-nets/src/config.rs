//! The architecture configuration of the temporal U-Net and its presets.

use serde::{Deserialize, Serialize};
use xflowmp_motion::MotionLayout;

use crate::NetError;

/// Activation used after every group norm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// `silu(z) = z σ(z)` with the logistic `σ`.
    Silu,
    /// `mish(z) = z tanh(softplus(z))`, `softplus(z) = ln(1 + eᶻ)`.
    Mish,
}

/// Named size presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ArchPreset {
    /// A few thousand parameters, for tests.
    Tiny,
    /// ≈ 0.36 M parameters (FlowMP's size): base width 32, levels (1, 2, 4).
    Default,
    /// ≈ 1.6 M parameters: base width 48, levels (1, 2, 4), two blocks a level.
    Large,
    /// ≈ 0.66 M parameters at about the default's multiply-adds: base width 32, six levels
    /// (1, 2, 2, 2, 2, 2). Five halvings make the receptive field 819 samples: all of
    /// RobotPointMass's and Kinova's L = 256 and most of LASA's 1000, where the default's three
    /// levels see 91.
    Deep,
    /// ≈ 0.20 M parameters, a quarter of the deep preset's multiply-adds: base width 16, the
    /// deep preset's six levels (1, 2, 2, 2, 2, 2) and receptive field (819 samples). Sized for
    /// spline-space models, whose K ≤ 128 positions carry smooth coefficients.
    Compact,
}

impl std::str::FromStr for ArchPreset {
    type Err = NetError;
    fn from_str(s: &str) -> Result<Self, NetError> {
        match s {
            "tiny" => Ok(Self::Tiny),
            "default" => Ok(Self::Default),
            "large" => Ok(Self::Large),
            "deep" => Ok(Self::Deep),
            "compact" => Ok(Self::Compact),
            other => Err(NetError::Config(format!(
                "unknown preset `{other}` (tiny, default, large, deep, compact)"
            ))),
        }
    }
}

/// Architecture of a FiLM-conditioned temporal U-Net over channels-last motions `(B, L, C)`.
///
/// Level `i` has width `base_width · mults[i]` and `blocks_per_level` residual blocks on the way
/// down and on the way up; between levels the horizon is halved (strided convolution, kernel 3)
/// and doubled (nearest-neighbour repeat, back to the skip's length), so `L ≥ 2^(levels−1)`
/// (see [`UNetConfig::check_len`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UNetConfig {
    /// Input channels `3d` (q, q̇, q̈).
    pub in_channels: usize,
    /// Output channels (`3d` for the motion field and the score network).
    pub out_channels: usize,
    /// Task input size: `2d` (start and goal).
    pub task_dim: usize,
    /// Number of classes of the optional class-embedding table (0: no table).
    pub num_classes: usize,
    /// Base channel width.
    pub base_width: usize,
    /// Width multipliers of the levels.
    pub mults: Vec<usize>,
    /// Residual blocks per level, on each side of the U.
    pub blocks_per_level: usize,
    /// Width of the time/task embedding (the FiLM conditioning vector).
    pub emb_dim: usize,
    /// Groups of every group norm (must divide every level width).
    pub groups: usize,
    /// Kernel size of the residual-block convolutions (odd).
    pub kernel: usize,
    /// Activation after every norm.
    pub activation: Activation,
}

impl UNetConfig {
    /// The preset `p` for motions of `layout` (`3d` channels in and out, task `2d`) with
    /// `num_classes` classes (0 for none).
    pub fn preset(p: ArchPreset, layout: MotionLayout, num_classes: usize) -> Self {
        let c = layout.channels();
        let (base_width, mults, blocks_per_level, emb_dim, groups) = match p {
            ArchPreset::Tiny => (8, vec![1, 2], 1, 16, 2),
            ArchPreset::Default => (32, vec![1, 2, 4], 1, 64, 8),
            ArchPreset::Large => (48, vec![1, 2, 4], 2, 128, 8),
            ArchPreset::Deep => (32, vec![1, 2, 2, 2, 2, 2], 1, 64, 8),
            ArchPreset::Compact => (16, vec![1, 2, 2, 2, 2, 2], 1, 64, 8),
        };
        Self {
            in_channels: c,
            out_channels: c,
            task_dim: 2 * layout.dof,
            num_classes,
            base_width,
            mults,
            blocks_per_level,
            emb_dim,
            groups,
            kernel: 5,
            activation: Activation::Mish,
        }
    }

    /// Widths `base_width · mults[i]` of the levels.
    pub fn widths(&self) -> Vec<usize> {
        self.mults.iter().map(|m| m * self.base_width).collect()
    }

    /// Total down-sampling factor `2^(levels−1)`.
    pub fn factor(&self) -> usize {
        1usize << self.mults.len().saturating_sub(1)
    }

    /// Receptive field of the convolutions in samples: the width `1 + 2r` of the input window
    /// that one output sample sees along the deepest path (the group norms aside: they see the
    /// whole horizon, but only through their statistics). At sample spacing `j` a kernel-`K`
    /// convolution adds `j (K − 1)/2` to the half-width `r`; the stride-2 down-sampling
    /// (kernel 3) adds `j` and doubles `j`; the nearest-neighbour up-sampling halves `j`.
    /// Default preset: 91; deep: 819. A route decision (above or below an obstacle) can only be
    /// made coherently along the motion when this is comparable to `L`.
    pub fn receptive_field(&self) -> usize {
        let half = (self.kernel - 1) / 2;
        let per_level = 2 * self.blocks_per_level * half;
        let n = self.mults.len();
        let (mut r, mut j) = (0, 1);
        for i in 0..n {
            r += per_level * j;
            if i + 1 < n {
                r += j;
                j *= 2;
            }
        }
        for _ in 1..n {
            j /= 2;
            r += per_level * j;
        }
        r += half; // the final convolution
        1 + 2 * r
    }

    /// Largest channel count, width or embedding size [`UNetConfig::validate`] accepts.
    pub const MAX_SIZE: usize = 1 << 14;

    /// Checks internal consistency, and that every size is below a bound far above the
    /// presets' (see [`UNetConfig::MAX_SIZE`]).
    pub fn validate(&self) -> Result<(), NetError> {
        let bad = |m: String| Err(NetError::Config(m));
        if self.in_channels == 0 || self.out_channels == 0 {
            return bad("zero input or output channels".into());
        }
        if self.task_dim == 0 {
            return bad("task_dim = 0".into());
        }
        if self.mults.is_empty() || self.mults.contains(&0) {
            return bad(format!(
                "level multipliers {:?} must be non-empty and positive",
                self.mults
            ));
        }
        if self.mults.len() > 12 {
            return bad("more than 12 levels".into());
        }
        // Bounds far above every preset, so that a corrupt record (a weights file's
        // `xflowmp.arch` with 2³² blocks a level) is refused before any size is multiplied
        // or any layer allocated.
        for (name, v, max) in [
            ("in_channels", self.in_channels, Self::MAX_SIZE),
            ("out_channels", self.out_channels, Self::MAX_SIZE),
            ("task_dim", self.task_dim, Self::MAX_SIZE),
            ("num_classes", self.num_classes, 1 << 20),
            ("base_width", self.base_width, Self::MAX_SIZE),
            ("blocks_per_level", self.blocks_per_level, 64),
            ("emb_dim", self.emb_dim, Self::MAX_SIZE),
            ("groups", self.groups, Self::MAX_SIZE),
            ("kernel", self.kernel, 65),
        ] {
            if v > max {
                return bad(format!("{name} = {v} is larger than {max}"));
            }
        }
        if let Some(m) = self.mults.iter().find(|&&m| m > 1024) {
            return bad(format!("level multiplier {m} is larger than 1024"));
        }
        if self.widths().iter().any(|&w| w > Self::MAX_SIZE) {
            return bad(format!(
                "a level width base_width · mult exceeds {}",
                Self::MAX_SIZE
            ));
        }
        if self.base_width == 0 || self.blocks_per_level == 0 || self.emb_dim < 2 {
            return bad("base_width, blocks_per_level must be ≥ 1 and emb_dim ≥ 2".into());
        }
        if !self.emb_dim.is_multiple_of(2) {
            return bad(format!(
                "emb_dim = {} must be even (sin/cos pairs)",
                self.emb_dim
            ));
        }
        if self.kernel.is_multiple_of(2) {
            return bad(format!("kernel = {} must be odd", self.kernel));
        }
        if self.groups == 0 {
            return bad("groups = 0".into());
        }
        for w in self.widths() {
            if w % self.groups != 0 {
                return bad(format!(
                    "groups = {} does not divide width {w}",
                    self.groups
                ));
            }
        }
        Ok(())
    }

    /// Checks that a horizon `L` fits the U-Net: `L ≥ 2^(levels−1)`. Any such length works: a
    /// halving maps `l` to `⌈l/2⌉` and the up-sampling returns to the skip's length, so with
    /// `L` divisible by the factor every level has exactly `L/2^i` samples, and otherwise (LASA's
    /// L = 1000 under six levels: 1000, 500, 250, 125, 63, 32) the odd levels' last sample is
    /// repeated once only on the way up.
    pub fn check_len(&self, len: usize) -> Result<(), NetError> {
        let f = self.factor();
        if len < f {
            return Err(NetError::Horizon { len, factor: f });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found by fuzzing: a weights record of 2³² blocks a level asked for 2 GiB in one
    /// allocation; absurd sizes are now refused by `validate`.
    #[test]
    fn absurd_sizes_are_refused() {
        let layout = MotionLayout::new(256, 2).expect("layout");
        let ok = UNetConfig::preset(ArchPreset::Deep, layout, 30);
        assert!(ok.validate().is_ok());
        let mut a = ok.clone();
        a.blocks_per_level = 1 << 32;
        assert!(a.validate().is_err());
        let mut a = ok.clone();
        a.base_width = usize::MAX / 2;
        assert!(a.validate().is_err());
        let mut a = ok.clone();
        a.mults = vec![1, usize::MAX];
        assert!(a.validate().is_err());
        let mut a = ok;
        a.kernel = 1_000_001;
        assert!(a.validate().is_err());
    }

    #[test]
    fn receptive_fields_by_hand() {
        let layout = MotionLayout::new(256, 2).expect("layout");
        let rf = |p| UNetConfig::preset(p, layout, 0).receptive_field();
        // Default, half-widths along the path: level 0 convs 2 + 2, down 1, level 1 convs
        // 4 + 4, down 2, bottom convs 8 + 8, up at spacing 2: 4 + 4, at 1: 2 + 2, final 2 → 45.
        assert_eq!(rf(ArchPreset::Default), 91);
        // Deep: down 4+1, 8+2, 16+4, 32+8, 64+16, bottom 128 → 283; up 64, 32, 16, 8, 4; final 2.
        assert_eq!(rf(ArchPreset::Deep), 819);
        assert_eq!(rf(ArchPreset::Compact), 819);
        // Large: two blocks a level double every convolution's share: 2·(45 − 2 − 3) + 3 + 2.
        assert_eq!(rf(ArchPreset::Large), 1 + 2 * 85);
        assert!(rf(ArchPreset::Deep) > layout.len);
    }
}
