//! Self-describing safetensors files.
//!
//! A weights file holds the tensors `field.<name>` (and `score.<name>` when the method has a
//! score head) as little-endian f32 with their row-major shapes, and the metadata keys
//! `xflowmp.format` (= [`FORMAT`]), `xflowmp.arch` (the [`UNetConfig`], JSON),
//! `xflowmp.bridge` (the serialised `Bridge`), `xflowmp.layout` (the `MotionLayout`) and
//! `xflowmp.normaliser` (the `Normaliser` or `null`), so a loader needs nothing else. PyTorch's
//! `safetensors.torch.load_file` reads it as is. Files are written to a temporary file beside
//! the target and renamed over it, so a crash never leaves a half-written file.
//!
//! Integrity: the metadata key [`CHECKSUM_KEY`] records the SHA-256 of every tensor (its
//! shape and bytes) and of the other metadata, written by every save and verified by every
//! load, so a flipped bit or two swapped tensors are a typed error ([`NetError::Checksum`]).
//! Files written before the key existed (the first shipped weights) have none and still load.
//! The recorded layout is checked too: `L ≥ 2`, `L ≤` [`MAX_LEN`], `d ≥ 1` matching the
//! tensors' channels, and a normaliser of the layout's `d`.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use sha2::{Digest, Sha256};
use xflowmp_bridge::Bridge;
use xflowmp_motion::{ChannelScale, MotionLayout, MotionSpace, Normaliser};

use crate::unet::UNet;
use crate::{NetError, Network, UNetConfig};

/// Value of the `xflowmp.format` metadata key.
pub const FORMAT: &str = "xflowmp-nets/1";

/// Metadata key of the SHA-256 digests (JSON: `{"algorithm": "sha256", "metadata": hex,
/// "tensors": {name: hex}}`); see the module docs.
pub const CHECKSUM_KEY: &str = "xflowmp.checksums";

/// Longest horizon `L` a weights file may record. The networks are convolutional, so `L` is
/// not in the tensors' shapes; the longest motions of the project (LASA) have 1000 samples,
/// and a corrupt record (`L` = 10¹²) must not size the sampler's buffers.
pub const MAX_LEN: usize = 1 << 16;

/// The recorded digests of a file.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Checksums {
    algorithm: String,
    metadata: String,
    tensors: BTreeMap<String, String>,
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// SHA-256 of a tensor: its dtype, rank, shape (little-endian u64s) and data bytes.
fn tensor_digest(dtype: Dtype, shape: &[usize], data: &[u8]) -> String {
    let mut h = Sha256::new();
    h.update(format!("{dtype:?}").as_bytes());
    h.update((shape.len() as u64).to_le_bytes());
    for &s in shape {
        h.update((s as u64).to_le_bytes());
    }
    h.update(data);
    hex(&h.finalize())
}

/// SHA-256 of every metadata entry but the checksums', in key order, each key and value
/// length-prefixed.
fn metadata_digest(meta: &HashMap<String, String>) -> String {
    let sorted: BTreeMap<&String, &String> =
        meta.iter().filter(|(k, _)| *k != CHECKSUM_KEY).collect();
    let mut h = Sha256::new();
    for (k, v) in sorted {
        h.update((k.len() as u64).to_le_bytes());
        h.update(k.as_bytes());
        h.update((v.len() as u64).to_le_bytes());
        h.update(v.as_bytes());
    }
    hex(&h.finalize())
}

/// Everything a planner needs to sample: the motion field, the optional score network, the
/// bridge they were trained for, the motion layout and the normaliser of the data.
#[derive(Debug, Clone)]
pub struct Model {
    /// Motion field `v_θ`.
    pub field: Network<f32>,
    /// Score network `s_θ` (methods with a score head).
    pub score: Option<Network<f32>>,
    /// The bridge (method preset) the networks were trained with.
    pub bridge: Bridge,
    /// Layout of the (grid) motions the model plans.
    pub layout: MotionLayout,
    /// The space the networks work in: the grid motion itself, or the states of a spline
    /// space (`Model::state_layout`); files written before this field existed read as
    /// [`MotionSpace::Grid`].
    pub space: MotionSpace,
    /// Normaliser of the training data, when known.
    pub normaliser: Option<Normaliser>,
    /// Per-channel scales of the space the networks were trained in (identity for files that
    /// do not record one).
    pub channel_scale: ChannelScale,
    /// Further records, JSON text under keys of the form `xflowmp.<name>` outside the ones
    /// above (the xtask writes `xflowmp.training`: config, seed, steps, wall time, machine; and
    /// `xflowmp.sampler`: the sampler settings chosen for these weights). Kept verbatim.
    pub info: BTreeMap<String, String>,
}

/// Metadata keys the model format itself owns; every other `xflowmp.*` key is [`Model::info`].
const OWN_KEYS: [&str; 8] = [
    "xflowmp.format",
    CHECKSUM_KEY,
    "xflowmp.arch",
    "xflowmp.bridge",
    "xflowmp.layout",
    "xflowmp.space",
    "xflowmp.normaliser",
    "xflowmp.channel_scale",
];

impl Model {
    /// The layout of the states the networks see: [`Model::layout`] for the grid, `(K, d)`
    /// for a spline space ([`MotionSpace::state_layout`]).
    pub fn state_layout(&self) -> Result<MotionLayout, NetError> {
        self.space
            .state_layout(&self.layout)
            .map_err(|e| NetError::Metadata {
                field: "xflowmp.space".into(),
                problem: e.to_string(),
            })
    }

    /// Tape-free evaluators of the motion field and (when present) the score network, weights
    /// packed once: what the sampler calls at every solver step.
    pub fn fast(&self) -> (crate::FastNet, Option<crate::FastNet>) {
        (
            crate::FastNet::new(&self.field),
            self.score.as_ref().map(crate::FastNet::new),
        )
    }

    /// Writes the model to `path` atomically (see the module docs for the format).
    pub fn save(&self, path: &Path) -> Result<(), NetError> {
        let mut t = Vec::new();
        push_net(&mut t, "field.", self.field.unet(), self.field.params());
        if let Some(s) = &self.score {
            push_net(&mut t, "score.", s.unet(), s.params());
        }
        write_file(path, &t, self.metadata()?)
    }

    /// Reads a model written by [`Model::save`] (or a training checkpoint).
    pub fn load(path: &Path) -> Result<Self, NetError> {
        let bytes = std::fs::read(path).map_err(|e| NetError::io(path, e))?;
        let file = Parsed::new(path, &bytes)?;
        file.model()
    }

    /// Reads a model from the bytes of a weights file (as [`Model::load`] does a file's).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, NetError> {
        Parsed::new(Path::new("<bytes>"), bytes)?.model()
    }

    pub(crate) fn metadata(&self) -> Result<HashMap<String, String>, NetError> {
        let json = |field: &str, r: Result<String, serde_json::Error>| {
            r.map_err(|e| NetError::Metadata {
                field: field.into(),
                problem: e.to_string(),
            })
        };
        let mut m = HashMap::new();
        for (k, v) in &self.info {
            if !k.starts_with("xflowmp.") || OWN_KEYS.contains(&k.as_str()) {
                return Err(NetError::Metadata {
                    field: k.clone(),
                    problem: "an info key must be `xflowmp.<name>` outside the format's own keys"
                        .into(),
                });
            }
            m.insert(k.clone(), v.clone());
        }
        m.insert("xflowmp.format".into(), FORMAT.into());
        m.insert(
            "xflowmp.arch".into(),
            json("xflowmp.arch", serde_json::to_string(self.field.config()))?,
        );
        m.insert(
            "xflowmp.bridge".into(),
            json("xflowmp.bridge", serde_json::to_string(&self.bridge))?,
        );
        m.insert(
            "xflowmp.layout".into(),
            json("xflowmp.layout", serde_json::to_string(&self.layout))?,
        );
        m.insert(
            "xflowmp.space".into(),
            json("xflowmp.space", serde_json::to_string(&self.space))?,
        );
        m.insert(
            "xflowmp.normaliser".into(),
            json(
                "xflowmp.normaliser",
                serde_json::to_string(&self.normaliser),
            )?,
        );
        m.insert(
            "xflowmp.channel_scale".into(),
            json(
                "xflowmp.channel_scale",
                serde_json::to_string(&self.channel_scale),
            )?,
        );
        Ok(m)
    }
}

/// `(name, shape, values)` of one tensor to write.
pub(crate) type NamedTensor<'a> = (String, Vec<usize>, &'a [f32]);

pub(crate) fn push_net<'a>(
    out: &mut Vec<NamedTensor<'a>>,
    prefix: &str,
    unet: &UNet,
    params: &'a [Vec<f32>],
) {
    for (s, p) in unet.specs().iter().zip(params) {
        out.push((format!("{prefix}{}", s.name), s.shape.clone(), p.as_slice()));
    }
}

/// Writes tensors and metadata to `path` through a temporary file and a rename.
pub(crate) fn write_file(
    path: &Path,
    tensors: &[NamedTensor<'_>],
    mut meta: HashMap<String, String>,
) -> Result<(), NetError> {
    let bytes: Vec<Vec<u8>> = tensors
        .iter()
        .map(|(_, _, v)| v.iter().flat_map(|x| x.to_le_bytes()).collect())
        .collect();
    meta.remove(CHECKSUM_KEY);
    let sums = Checksums {
        algorithm: "sha256".into(),
        metadata: metadata_digest(&meta),
        tensors: tensors
            .iter()
            .zip(&bytes)
            .map(|((name, shape, _), b)| (name.clone(), tensor_digest(Dtype::F32, shape, b)))
            .collect(),
    };
    meta.insert(
        CHECKSUM_KEY.into(),
        serde_json::to_string(&sums).map_err(|e| NetError::Metadata {
            field: CHECKSUM_KEY.into(),
            problem: e.to_string(),
        })?,
    );
    let views = tensors
        .iter()
        .zip(&bytes)
        .map(|((name, shape, _), b)| {
            TensorView::new(Dtype::F32, shape.clone(), b)
                .map(|v| (name.clone(), v))
                .map_err(|e| NetError::Tensor {
                    name: name.clone(),
                    problem: e.to_string(),
                })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let format_error = |problem: String| NetError::Format {
        path: path.display().to_string(),
        problem,
    };
    let buf =
        safetensors::serialize(views, &Some(meta)).map_err(|e| format_error(e.to_string()))?;
    write_atomic(path, &with_sorted_header(&buf).map_err(format_error)?)
}

/// The safetensors file `buf` with its JSON header's keys in sorted order, so that one model
/// saved twice gives the same bytes. (The crate writes the metadata in `HashMap` order, which
/// changes from process to process; its API takes no ordered map.) The header is re-padded
/// with spaces to a multiple of 8 bytes, as the crate pads it; the data are untouched, and the
/// tensors' offsets point into them, so only the header's text changes.
fn with_sorted_header(buf: &[u8]) -> Result<Vec<u8>, String> {
    let len_bytes: [u8; 8] = buf
        .get(..8)
        .and_then(|b| b.try_into().ok())
        .ok_or("shorter than its header length")?;
    let n = usize::try_from(u64::from_le_bytes(len_bytes)).map_err(|e| e.to_string())?;
    let header = buf.get(8..8 + n).ok_or("header runs past the end")?;
    // serde_json's `Value` keeps object keys in a BTreeMap (no `preserve_order` feature here).
    let value: serde_json::Value = serde_json::from_slice(header).map_err(|e| e.to_string())?;
    let mut sorted = serde_json::to_vec(&value).map_err(|e| e.to_string())?;
    sorted.resize(sorted.len().div_ceil(8) * 8, b' ');
    let mut out = Vec::with_capacity(8 + sorted.len() + buf.len() - 8 - n);
    out.extend_from_slice(&(sorted.len() as u64).to_le_bytes());
    out.extend_from_slice(&sorted);
    out.extend_from_slice(&buf[8 + n..]);
    Ok(out)
}

/// Writes `bytes` to `path` atomically ([`xflowmp_io::write_atomic`]: a temporary sibling
/// file, fsync, rename).
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), NetError> {
    xflowmp_io::write_atomic(path, bytes).map_err(|e| NetError::io(path, e))
}

/// Removes the temporary files beside `path` that a killed process left
/// ([`xflowmp_io::remove_orphaned_temps`]). Best effort.
pub(crate) fn remove_orphaned_tmp(path: &Path) {
    xflowmp_io::remove_orphaned_temps(path);
}

/// A parsed safetensors file.
pub(crate) struct Parsed<'a> {
    st: SafeTensors<'a>,
    meta: HashMap<String, String>,
    /// Recorded tensor digests (files written before checksums existed have none).
    sums: Option<BTreeMap<String, String>>,
}

impl<'a> Parsed<'a> {
    pub fn new(path: &Path, bytes: &'a [u8]) -> Result<Self, NetError> {
        let fmt = |e: safetensors::SafeTensorError| NetError::Format {
            path: path.display().to_string(),
            problem: format!("{e:?}"),
        };
        let (_, header) = SafeTensors::read_metadata(bytes).map_err(fmt)?;
        let st = SafeTensors::deserialize(bytes).map_err(fmt)?;
        let meta = header.metadata().clone().unwrap_or_default();
        let mut p = Self {
            st,
            meta,
            sums: None,
        };
        let f = p.meta_str("xflowmp.format")?;
        if f != FORMAT {
            return Err(NetError::Metadata {
                field: "xflowmp.format".into(),
                problem: format!("is `{f}`, this reader understands `{FORMAT}`"),
            });
        }
        if p.meta.contains_key(CHECKSUM_KEY) {
            let sums: Checksums = p.meta_json(CHECKSUM_KEY)?;
            if sums.algorithm != "sha256" {
                return Err(NetError::Metadata {
                    field: CHECKSUM_KEY.into(),
                    problem: format!("algorithm `{}`, this reader knows `sha256`", sums.algorithm),
                });
            }
            let got = metadata_digest(&p.meta);
            if got != sums.metadata {
                return Err(NetError::Checksum {
                    what: "the metadata".into(),
                    recorded: sums.metadata,
                    computed: got,
                });
            }
            p.sums = Some(sums.tensors);
        }
        Ok(p)
    }

    pub fn meta_str(&self, field: &str) -> Result<&str, NetError> {
        self.meta
            .get(field)
            .map(|s| s.as_str())
            .ok_or_else(|| NetError::Metadata {
                field: field.into(),
                problem: "missing".into(),
            })
    }

    pub fn meta_json<T: serde::de::DeserializeOwned>(&self, field: &str) -> Result<T, NetError> {
        serde_json::from_str(self.meta_str(field)?).map_err(|e| NetError::Metadata {
            field: field.into(),
            problem: format!("malformed: {e}"),
        })
    }

    /// The f32 tensor `name`, checked against `shape`.
    pub fn tensor(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>, NetError> {
        let bad = |problem: String| NetError::Tensor {
            name: name.into(),
            problem,
        };
        let v = self
            .st
            .tensor(name)
            .map_err(|_| bad("missing from the file".into()))?;
        if v.dtype() != Dtype::F32 {
            return Err(bad(format!("dtype {:?}, expected F32", v.dtype())));
        }
        if v.shape() != shape {
            return Err(bad(format!("shape {:?}, expected {:?}", v.shape(), shape)));
        }
        if let Some(sums) = &self.sums {
            let recorded = sums
                .get(name)
                .ok_or_else(|| bad(format!("no checksum recorded under `{CHECKSUM_KEY}`")))?;
            let computed = tensor_digest(v.dtype(), v.shape(), v.data());
            if *recorded != computed {
                return Err(NetError::Checksum {
                    what: format!("tensor `{name}`"),
                    recorded: recorded.clone(),
                    computed,
                });
            }
        }
        let out: Vec<f32> = v
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if let Some(i) = out.iter().position(|x| !x.is_finite()) {
            return Err(bad(format!("non-finite value at flat index {i}")));
        }
        Ok(out)
    }

    /// The parameters of `unet` under `prefix`.
    pub fn net_params(&self, prefix: &str, unet: &UNet) -> Result<Vec<Vec<f32>>, NetError> {
        unet.specs()
            .iter()
            .map(|s| self.tensor(&format!("{prefix}{}", s.name), &s.shape))
            .collect()
    }

    pub fn model(&self) -> Result<Model, NetError> {
        let arch: UNetConfig = self.meta_json("xflowmp.arch")?;
        arch.validate().map_err(|e| NetError::Metadata {
            field: "xflowmp.arch".into(),
            problem: e.to_string(),
        })?;
        let bridge: Bridge = self.meta_json("xflowmp.bridge")?;
        let layout: MotionLayout = self.meta_json("xflowmp.layout")?;
        let bad_layout = |problem: String| NetError::Metadata {
            field: "xflowmp.layout".into(),
            problem,
        };
        MotionLayout::new(layout.len, layout.dof).map_err(|e| bad_layout(e.to_string()))?;
        if layout.len > MAX_LEN {
            return Err(bad_layout(format!(
                "horizon L = {} is longer than {MAX_LEN}, the longest this reader accepts",
                layout.len
            )));
        }
        let space: MotionSpace = if self.meta_str("xflowmp.space").is_ok() {
            self.meta_json("xflowmp.space")?
        } else {
            MotionSpace::Grid
        };
        // The networks see states of the space; a spline space must fit the horizon, and the
        // tensors' channels and the architecture's depth are checked against its states.
        let state = space
            .state_layout(&layout)
            .map_err(|e| NetError::Metadata {
                field: "xflowmp.space".into(),
                problem: e.to_string(),
            })?;
        let normaliser: Option<Normaliser> = self.meta_json("xflowmp.normaliser")?;
        let channel_scale: ChannelScale = if self.meta_str("xflowmp.channel_scale").is_ok() {
            self.meta_json("xflowmp.channel_scale")?
        } else {
            ChannelScale::IDENTITY
        };
        if let Some(&s) = channel_scale
            .scale
            .iter()
            .find(|s| !(s.is_finite() && **s > 0.0))
        {
            return Err(NetError::Metadata {
                field: "xflowmp.channel_scale".into(),
                problem: format!("scale {s} is not positive and finite"),
            });
        }
        if arch.in_channels != layout.channels() || arch.out_channels != layout.channels() {
            return Err(NetError::Metadata {
                field: "xflowmp.arch".into(),
                problem: format!(
                    "channels in/out {}/{} do not match the layout's 3d = {}",
                    arch.in_channels,
                    arch.out_channels,
                    layout.channels()
                ),
            });
        }
        if arch.task_dim != 2 * layout.dof {
            return Err(NetError::Metadata {
                field: "xflowmp.arch".into(),
                problem: format!("task_dim {} ≠ 2d = {}", arch.task_dim, 2 * layout.dof),
            });
        }
        if let Some(n) = &normaliser {
            if n.dof() != layout.dof {
                return Err(NetError::Metadata {
                    field: "xflowmp.normaliser".into(),
                    problem: format!("{} coordinates, the layout has d = {}", n.dof(), layout.dof),
                });
            }
        }
        arch.check_len(state.len).map_err(|e| NetError::Metadata {
            field: if space.is_grid() {
                "xflowmp.layout".into()
            } else {
                "xflowmp.space".into()
            },
            problem: e.to_string(),
        })?;
        let unet = UNet::new(&arch)?;
        let field = Network::from_params(unet.clone(), self.net_params("field.", &unet)?)?;
        let score = if bridge.has_score() {
            Some(Network::from_params(
                unet.clone(),
                self.net_params("score.", &unet)?,
            )?)
        } else {
            None
        };
        // Training checkpoints keep their optimiser state under `xflowmp.train`: not model info.
        let info = self
            .meta
            .iter()
            .filter(|(k, _)| {
                k.starts_with("xflowmp.")
                    && !OWN_KEYS.contains(&k.as_str())
                    && *k != "xflowmp.train"
            })
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        Ok(Model {
            field,
            score,
            bridge,
            layout,
            space,
            normaliser,
            channel_scale,
            info,
        })
    }
}
