//! SHA-256 digests: of files (the LASA wheel's integrity, the weights an ablation row was
//! measured on) and of configurations (the dataset cache's file names).

use std::path::Path;

use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::DataError;

/// SHA-256 of `bytes`, as 64 lowercase hex digits.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// SHA-256 of the file at `path`, as 64 lowercase hex digits.
pub fn sha256_file(path: &Path) -> Result<String, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    Ok(sha256_hex(&bytes))
}

/// The first 4 bytes (8 hex digits) of the SHA-256 of `config`'s JSON: short enough for a file
/// name, and any change of a setting changes it.
pub(crate) fn short_config_hash<T: Serialize>(config: &T) -> String {
    let json = serde_json::to_string(config).unwrap_or_default();
    hex(&Sha256::digest(json.as_bytes())[..4])
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn digests_are_the_published_test_vectors() {
        // FIPS 180-2, appendix B.1 ("abc") and the empty message.
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert_eq!(
            sha256_hex(b""),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
        );
    }

    #[test]
    fn a_file_hashes_as_its_bytes_and_a_missing_one_is_an_error() {
        let dir = std::env::temp_dir().join(format!("xflowmp-hash-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("abc.txt");
        std::fs::write(&path, b"abc").unwrap();
        assert_eq!(sha256_file(&path).unwrap(), sha256_hex(b"abc"));
        assert!(sha256_file(&dir.join("missing")).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_short_config_hash_is_the_json_digest_prefix() {
        let config = serde_json::json!({"len": 256, "seed": 0});
        let full = sha256_hex(serde_json::to_string(&config).unwrap().as_bytes());
        assert_eq!(short_config_hash(&config), full[..8]);
    }
}
