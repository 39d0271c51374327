//! Atomic file output ([`xflowmp_io::write_atomic`]) with this crate's error.

use std::path::Path;

use crate::errors::{KinError, Result};

/// Writes `bytes` to `path` atomically (temporary sibling file + rename).
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    xflowmp_io::write_atomic(path, bytes).map_err(|source| KinError::Write {
        path: path.to_path_buf(),
        source,
    })
}
