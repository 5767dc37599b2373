//! Atomic, input-protecting file writes.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, ErrorKind, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{Error, Result};

/// Writes a file atomically: `f` writes into a temporary file in the
/// directory of `path`, which is flushed, synced and renamed over `path` only
/// if `f` succeeds. On any error the temporary file is removed and an
/// existing `path` is left untouched.
///
/// Fails with [`Error::WouldOverwriteInput`] when `path` is one of `protect`:
/// same canonical path, or (on Unix) the same device and inode, which catches
/// symlinks and hard links to an input. The directory of `path` must exist
/// (it is not created). If `path` is itself a symlink to an unprotected file,
/// the symlink is replaced by the new file.
pub fn write_atomic<F>(path: &Path, protect: &[PathBuf], f: F) -> Result<()>
where
    F: FnOnce(&mut dyn Write) -> std::io::Result<()>,
{
    let name = path.file_name().ok_or_else(|| {
        Error::io(
            path,
            std::io::Error::new(ErrorKind::InvalidInput, "output path has no file name"),
        )
    })?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    match std::fs::metadata(&dir) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => {
            return Err(Error::io(
                path,
                std::io::Error::new(
                    ErrorKind::NotFound,
                    format!("{} is not a directory", dir.display()),
                ),
            ))
        }
        Err(e) => {
            return Err(Error::io(
                path,
                std::io::Error::new(
                    e.kind(),
                    format!(
                        "output directory {} does not exist or cannot be read ({e})",
                        dir.display()
                    ),
                ),
            ))
        }
    }
    if is_protected(path, &dir, name, protect) {
        return Err(Error::WouldOverwriteInput {
            path: path.to_path_buf(),
        });
    }
    if std::fs::metadata(path).is_ok_and(|m| m.is_dir()) {
        return Err(Error::io(
            path,
            std::io::Error::new(ErrorKind::InvalidInput, "output path is a directory"),
        ));
    }

    let (tmp_path, file) = create_temp(&dir, name).map_err(|e| Error::io(path, e))?;
    let result = (|| -> std::io::Result<()> {
        // Keep the permissions of a file being replaced.
        if let Ok(m) = std::fs::metadata(path) {
            let _ = file.set_permissions(m.permissions());
        }
        let mut w = BufWriter::with_capacity(1 << 20, file);
        f(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        drop(file);
        std::fs::rename(&tmp_path, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp_path);
        return Err(Error::io(path, e));
    }
    Ok(())
}

/// Creates a new, uniquely named hidden file next to the target.
fn create_temp(dir: &Path, name: &std::ffi::OsStr) -> std::io::Result<(PathBuf, File)> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let pid = std::process::id();
    loop {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".{pid}.{n}.tmp"));
        let tmp = dir.join(tmp_name);
        match OpenOptions::new().write(true).create_new(true).open(&tmp) {
            Ok(f) => return Ok((tmp, f)),
            Err(e) if e.kind() == ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
}

/// True when the target names one of the protected files.
fn is_protected(path: &Path, dir: &Path, name: &std::ffi::OsStr, protect: &[PathBuf]) -> bool {
    if protect.is_empty() {
        return false;
    }
    // Canonical form of the target, which may not exist yet.
    let target = std::fs::canonicalize(path)
        .ok()
        .or_else(|| std::fs::canonicalize(dir).ok().map(|d| d.join(name)));
    let target_meta = std::fs::metadata(path).ok();
    protect.iter().any(|p| {
        if let (Some(t), Ok(c)) = (&target, std::fs::canonicalize(p)) {
            if *t == c {
                return true;
            }
        }
        if p == path {
            return true;
        }
        match (&target_meta, std::fs::metadata(p)) {
            (Some(a), Ok(b)) => same_file(a, &b),
            _ => false,
        }
    })
}

#[cfg(unix)]
fn same_file(a: &std::fs::Metadata, b: &std::fs::Metadata) -> bool {
    use std::os::unix::fs::MetadataExt;
    a.dev() == b.dev() && a.ino() == b.ino()
}

#[cfg(not(unix))]
fn same_file(_a: &std::fs::Metadata, _b: &std::fs::Metadata) -> bool {
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_str(path: &Path, protect: &[PathBuf], s: &'static str) -> Result<()> {
        write_atomic(path, protect, |w| w.write_all(s.as_bytes()))
    }

    #[test]
    fn writes_and_replaces() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.txt");
        write_str(&p, &[], "one").unwrap();
        write_str(&p, &[], "two").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "two");
        assert_eq!(
            std::fs::read_dir(d.path()).unwrap().count(),
            1,
            "no temp file left"
        );
    }

    #[test]
    fn failure_leaves_target_and_no_temp() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.txt");
        write_str(&p, &[], "keep").unwrap();
        let e = write_atomic(&p, &[], |w| {
            w.write_all(b"partial")?;
            Err(std::io::Error::other("boom"))
        })
        .unwrap_err();
        assert!(matches!(e, Error::Io { .. }), "{e}");
        assert!(e.to_string().contains("a.txt"));
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "keep");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
        // A failed first write leaves nothing at all.
        let q = d.path().join("b.txt");
        assert!(write_atomic(&q, &[], |_| Err(std::io::Error::other("x"))).is_err());
        assert!(!q.exists());
    }

    #[test]
    fn refuses_protected_paths_links_and_relative_spellings() {
        let d = tempfile::tempdir().unwrap();
        let input = d.path().join("in.ply");
        std::fs::write(&input, "original").unwrap();
        let protect = vec![input.clone()];
        let dotted = d.path().join(".").join("in.ply");
        for target in [input.clone(), dotted] {
            let e = write_str(&target, &protect, "new").unwrap_err();
            assert!(matches!(e, Error::WouldOverwriteInput { .. }), "{e}");
            assert!(e.to_string().contains("in.ply"));
        }
        #[cfg(unix)]
        {
            let link = d.path().join("link.ply");
            std::os::unix::fs::symlink(&input, &link).unwrap();
            assert!(matches!(
                write_str(&link, &protect, "new"),
                Err(Error::WouldOverwriteInput { .. })
            ));
            let hard = d.path().join("hard.ply");
            std::fs::hard_link(&input, &hard).unwrap();
            assert!(matches!(
                write_str(&hard, &protect, "new"),
                Err(Error::WouldOverwriteInput { .. })
            ));
        }
        assert_eq!(std::fs::read_to_string(&input).unwrap(), "original");
        // Another file in the same directory is fine.
        write_str(&d.path().join("out.ply"), &protect, "new").unwrap();
    }

    #[test]
    fn missing_directory_is_a_clear_error() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("no/such/dir/out.ply");
        let e = write_str(&p, &[], "x").unwrap_err();
        assert!(matches!(e, Error::Io { .. }));
        let msg = e.to_string();
        assert!(
            msg.contains("out.ply") && msg.contains("does not exist"),
            "{msg}"
        );
        assert!(!d.path().join("no").exists());
    }
}
