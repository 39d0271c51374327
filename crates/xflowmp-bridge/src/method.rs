//! The four planners of design §3 as named presets of coupling, mean path and noise schedule.

use std::fmt;
use std::str::FromStr;

use crate::{BridgeError, Coupling, CouplingScope, MeanPath, NoiseSchedule, FM_SIGMA_MIN};

/// XFlowMP's default bridge diffusion σ (design §3; tuned later on validation data).
pub const XFLOWMP_DEFAULT_SIGMA: f64 = 1.0;
/// XFlowMP's default interpolant order k (the paper's Eq. 13 uses all three noise parts).
pub const XFLOWMP_DEFAULT_ORDER: u8 = 3;

/// A planner method: one of the three baselines or XFlowMP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Flow matching (Lipman et al. 2022): independent coupling, σ_min path, no noise.
    Fm,
    /// OT-CFM (Tong et al. 2023): exact minibatch OT, linear path, σ = 0.
    OtCfm,
    /// Stochastic interpolant (Albergo et al. 2023), trigonometric, σ = 0.
    Si,
    /// XFlowMP: Sinkhorn coupling with reg 2σ² within each task, order-k motion interpolant,
    /// Brownian-bridge noise, and a score head.
    XFlowMp,
}

impl Method {
    /// All four methods, baselines first.
    pub const ALL: [Method; 4] = [Method::Fm, Method::OtCfm, Method::Si, Method::XFlowMp];

    /// The short key used on the command line and in result files.
    pub fn key(&self) -> &'static str {
        match self {
            Method::Fm => "fm",
            Method::OtCfm => "otcfm",
            Method::Si => "si",
            Method::XFlowMp => "xflowmp",
        }
    }

    /// The short name the docs use: FM, OT-CFM, SI, XFlowMP.
    pub fn short_name(&self) -> &'static str {
        match self {
            Method::Fm => "FM",
            Method::OtCfm => "OT-CFM",
            Method::Si => "SI",
            Method::XFlowMp => "XFlowMP",
        }
    }

    /// The paper's name for the method (its table's row label).
    pub fn paper_name(&self) -> &'static str {
        match self {
            Method::Fm => "Lipman et al. (FM)",
            Method::OtCfm => "Tong et al. (OT-CFM)",
            Method::Si => "Albergo et al. (SI)",
            Method::XFlowMp => "XFlowMP",
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.key())
    }
}

impl FromStr for Method {
    type Err = BridgeError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Method::ALL
            .into_iter()
            .find(|m| m.key().eq_ignore_ascii_case(s))
            .ok_or_else(|| BridgeError::UnknownMethod(s.to_string()))
    }
}

/// The parts of a bridge for a method, with the defaults of design §3.
pub(crate) fn preset_parts(method: Method) -> (Coupling, MeanPath, NoiseSchedule, bool) {
    match method {
        Method::Fm => (
            Coupling::Independent,
            MeanPath::FlowMatching {
                sigma_min: FM_SIGMA_MIN,
            },
            NoiseSchedule::None,
            false,
        ),
        Method::OtCfm => (
            Coupling::ExactOt,
            MeanPath::Linear,
            NoiseSchedule::None,
            false,
        ),
        Method::Si => (
            Coupling::Independent,
            MeanPath::Trigonometric,
            NoiseSchedule::None,
            false,
        ),
        Method::XFlowMp => xflowmp_parts(XFLOWMP_DEFAULT_SIGMA, XFLOWMP_DEFAULT_ORDER),
    }
}

/// Which rows a method's coupling may pair: XFlowMP's entropic OT pairs within a task, so the
/// noise each task trains with stays `N(0, I)` as at sampling time (validation split, 2000 steps,
/// raw MMD 1.358 batch-wide against 1.272 within tasks:
/// docs/decisions/2026-12-13-coupling-within-tasks.md). The baselines keep
/// the published batch-wide form.
pub(crate) fn preset_scope(method: Method) -> CouplingScope {
    match method {
        Method::XFlowMp => CouplingScope::Task,
        Method::Fm | Method::OtCfm | Method::Si => CouplingScope::Batch,
    }
}

pub(crate) fn xflowmp_parts(sigma: f64, order: u8) -> (Coupling, MeanPath, NoiseSchedule, bool) {
    (
        Coupling::Sinkhorn {
            reg: 2.0 * sigma * sigma,
        },
        MeanPath::Motion { order },
        NoiseSchedule::BrownianBridge { sigma },
        true,
    )
}
