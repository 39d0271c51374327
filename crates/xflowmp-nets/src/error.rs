//! Typed errors of the networks crate: every failure names what is wrong.

use thiserror::Error;

/// Everything that can go wrong when building, running, training, saving or loading a network.
#[derive(Debug, Error)]
pub enum NetError {
    /// The architecture configuration is inconsistent.
    #[error("invalid architecture: {0}")]
    Config(String),
    /// An input has the wrong size.
    #[error("shape mismatch in {what}: expected {expected}, got {got}")]
    Shape {
        /// What was checked.
        what: String,
        /// Expected size.
        expected: usize,
        /// Actual size.
        got: usize,
    },
    /// The horizon is shorter than the U-Net's total down-sampling factor.
    #[error(
        "horizon L = {len} is shorter than {factor} (2^(levels−1) of the U-Net): use fewer levels"
    )]
    Horizon {
        /// Requested horizon.
        len: usize,
        /// The factor `2^(levels−1)`.
        factor: usize,
    },
    /// A class id is out of range of the embedding table.
    #[error("class id {id} out of range: the network knows {classes} classes")]
    ClassId {
        /// The class id given.
        id: usize,
        /// Number of classes in the table.
        classes: usize,
    },
    /// A task needs a class id and has none, or has one the network cannot use.
    #[error("task conditioning: {0}")]
    Task(String),
    /// A non-finite number appeared where it must not.
    #[error("non-finite value in {0}")]
    NonFinite(String),
    /// The dfdx device failed (allocation).
    #[error("dfdx device error: {0}")]
    Device(String),
    /// A weights file has a missing, malformed or mismatched tensor.
    #[error("tensor `{name}`: {problem}")]
    Tensor {
        /// Tensor name in the file.
        name: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A weights file has a missing or malformed metadata field.
    #[error("metadata field `{field}`: {problem}")]
    Metadata {
        /// Metadata key.
        field: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A weights file's recorded SHA-256 does not match its contents (a flipped bit, swapped
    /// tensors, edited metadata).
    #[error("checksum mismatch in {what}: recorded {recorded}, computed {computed} (the file is corrupt)")]
    Checksum {
        /// Which part of the file.
        what: String,
        /// The digest recorded at write.
        recorded: String,
        /// The digest of what was read.
        computed: String,
    },
    /// The file is not a readable safetensors file at all.
    #[error("not a safetensors file ({path}): {problem}")]
    Format {
        /// File path.
        path: String,
        /// Parser message.
        problem: String,
    },
    /// `resume` found no checkpoint file.
    #[error("no checkpoint at {path}: the run has not written one yet (killed before its first checkpoint?) — start it again without --resume")]
    NoCheckpoint {
        /// Where the checkpoint was looked for.
        path: String,
    },
    /// I/O failed.
    #[error("i/o on {path}: {source}")]
    Io {
        /// File path.
        path: String,
        /// Underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The bridge failed to produce a training batch.
    #[error("bridge: {0}")]
    Bridge(String),
    /// The batch source failed or is unusable.
    #[error("batch source: {0}")]
    Source(String),
    /// A drift guide of training ([`crate::DriftGuide`]) could not give its shift.
    #[error("drift guide: {0}")]
    Guide(String),
}

impl NetError {
    pub(crate) fn shape(what: impl Into<String>, expected: usize, got: usize) -> Self {
        NetError::Shape {
            what: what.into(),
            expected,
            got,
        }
    }

    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        NetError::Io {
            path: path.display().to_string(),
            source,
        }
    }
}

impl From<dfdx::tensor::CpuError> for NetError {
    fn from(e: dfdx::tensor::CpuError) -> Self {
        NetError::Device(e.to_string())
    }
}
