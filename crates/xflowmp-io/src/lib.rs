//! Atomic file output, written once for every crate of the workspace that writes files
//! (data sets, weights and checkpoints, plots, ROS exports, reports).
//!
//! [`write_atomic`] writes a sibling temporary file `.{name}.{pid}-{serial}.tmp`, flushes it to
//! disk and renames it over the target. A rename within one directory is atomic on POSIX file
//! systems, so a reader sees either the old file or the new one, never half of one; and a
//! failure removes the temporary file, so it leaves neither it nor a half-replaced output.
//! A process killed between creating and renaming its temporary file leaves it behind;
//! [`remove_orphaned_temps`] removes those of other processes.
//!
//! No dependencies: the callers wrap [`std::io::Error`] into their own typed errors.

use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// One temporary name per write, not per process: two threads writing the same file at once
/// (parallel tests filling one cache) must not rename each other's temporary file away.
static SERIAL: AtomicUsize = AtomicUsize::new(0);

/// Writes `bytes` to `path` atomically: the temporary sibling [`temp_path`], `fsync`ed, then
/// renamed over `path`. The parent directory must exist. On failure the temporary file is
/// removed and `path` is untouched.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = temp_path(path, SERIAL.fetch_add(1, Ordering::Relaxed))?;
    let written = (|| {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        drop(file);
        std::fs::rename(&tmp, path)
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// The temporary sibling of `path` for this process's write number `serial`:
/// `.{name}.{pid}-{serial}.tmp` in the same directory (the same file system, so the rename is
/// atomic). An error if `path` has no file name (`/`, `..`).
pub fn temp_path(path: &Path, serial: usize) -> std::io::Result<PathBuf> {
    let name = path.file_name().ok_or_else(|| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("{} has no file name to write", path.display()),
        )
    })?;
    let mut tmp = OsString::from(".");
    tmp.push(name);
    tmp.push(format!(".{}-{serial}.tmp", std::process::id()));
    Ok(path.with_file_name(tmp))
}

/// Removes the temporary siblings of `path` (`.{name}.{pid}-{serial}.tmp`) that another
/// process left, one killed before its rename. This process's own are kept: they may belong
/// to a write in progress on another thread. Best effort: failures are ignored, and the
/// number of files removed is returned.
pub fn remove_orphaned_temps(path: &Path) -> usize {
    let (Some(dir), Some(name)) = (path.parent(), path.file_name().and_then(|n| n.to_str())) else {
        return 0;
    };
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let prefix = format!(".{name}.");
    let own = std::process::id();
    let mut removed = 0;
    for entry in entries.flatten() {
        let file = entry.file_name();
        let Some(pid) = file
            .to_str()
            .and_then(|f| f.strip_prefix(&prefix))
            .and_then(|r| r.strip_suffix(".tmp"))
            .and_then(|r| r.split_once('-'))
            .filter(|(_, serial)| is_digits(serial))
            .and_then(|(pid, _)| pid.parse::<u32>().ok().filter(|_| is_digits(pid)))
        else {
            continue;
        };
        if pid != own && std::fs::remove_file(entry.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

fn is_digits(s: &str) -> bool {
    !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("xflowmp-io-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn names(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_write_replaces_the_file_and_leaves_no_temporary() {
        let d = dir("replace");
        let p = d.join("out.json");
        write_atomic(&p, b"old").unwrap();
        write_atomic(&p, b"new contents").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new contents");
        assert_eq!(names(&d), ["out.json"]);
    }

    #[test]
    fn a_failed_rename_keeps_the_old_output_and_removes_the_temporary() {
        let d = dir("fail");
        // A non-empty directory in the target's place: the rename over it fails.
        let p = d.join("out.json");
        std::fs::create_dir_all(p.join("inside")).unwrap();
        assert!(write_atomic(&p, b"x").is_err());
        assert!(p.join("inside").is_dir());
        assert_eq!(names(&d), ["out.json"]);
    }

    #[test]
    fn a_missing_directory_or_file_name_is_an_error_not_a_panic() {
        let d = dir("missing");
        assert!(write_atomic(&d.join("no/such/dir/out.json"), b"x").is_err());
        let e = write_atomic(Path::new("/"), b"x").unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput);
        assert!(e.to_string().contains("no file name"), "{e}");
    }

    #[test]
    fn temporaries_of_other_processes_are_removed_and_this_ones_kept() {
        let d = dir("orphans");
        let p = d.join("model.safetensors");
        let own = temp_path(&p, 7).unwrap();
        let keep = [
            own.file_name().unwrap().to_string_lossy().into_owned(),
            "model.safetensors".into(),
            ".model.safetensors.notes.tmp".into(),
            ".model.safetensors.12-x.tmp".into(),
            ".other.safetensors.4194305-0.tmp".into(),
        ];
        let orphans = [
            ".model.safetensors.4194305-0.tmp",
            ".model.safetensors.4194306-12.tmp",
        ];
        for n in keep.iter().map(String::as_str).chain(orphans) {
            std::fs::write(d.join(n), b"half a file").unwrap();
        }
        assert_eq!(remove_orphaned_temps(&p), 2);
        let mut expected: Vec<String> = keep.to_vec();
        expected.sort();
        assert_eq!(names(&d), expected);
    }

    #[test]
    fn concurrent_writes_of_one_file_each_land_whole() {
        let d = dir("threads");
        let p = d.join("cache.bin");
        std::thread::scope(|s| {
            for t in 0..8u8 {
                let p = &p;
                s.spawn(move || write_atomic(p, &[t; 4096]).unwrap());
            }
        });
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(bytes.len(), 4096);
        assert!(bytes.iter().all(|&b| b == bytes[0]));
        assert_eq!(names(&d), ["cache.bin"]);
    }
}
