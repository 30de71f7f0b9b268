//! Atomic file writes: a temporary file in the target directory is written,
//! flushed and fsynced, then renamed over the destination.

use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Counter making temporary names unique within this process.
static COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes `bytes` to `path` atomically.
///
/// The data go first to a temporary file in the same directory as `path`
/// (named `.<file name>.<pid>.<counter>.tmp`), which is flushed and fsynced
/// and then renamed over `path`; on Unix the directory is fsynced afterwards
/// as well (best effort). Readers therefore see either the old file or the
/// complete new one, never a partial write.
///
/// On any error the temporary file is removed and `path` is left untouched.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let file_name = path.file_name().ok_or_else(|| {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("write_atomic: `{}` has no file name", path.display()),
        )
    })?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };

    // Find an unused temporary name (create_new guards against collisions
    // with leftovers of a crashed run that had the same pid).
    let (tmp_path, file) = loop {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut name = std::ffi::OsString::from(".");
        name.push(file_name);
        name.push(format!(".{}.{}.tmp", std::process::id(), n));
        let candidate = dir.join(name);
        match OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&candidate)
        {
            Ok(f) => break (candidate, f),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    };

    match write_and_rename(file, &tmp_path, path, bytes) {
        Ok(()) => {
            sync_dir(&dir);
            Ok(())
        }
        Err(e) => {
            let _ = fs::remove_file(&tmp_path);
            Err(e)
        }
    }
}

fn write_and_rename(mut file: File, tmp: &Path, dest: &Path, bytes: &[u8]) -> io::Result<()> {
    file.write_all(bytes)?;
    file.flush()?;
    file.sync_all()?;
    drop(file);
    fs::rename(tmp, dest)
}

/// Fsyncs the directory so the rename itself is durable (Unix only; errors
/// are ignored because some file systems do not support it).
fn sync_dir(dir: &Path) {
    #[cfg(unix)]
    {
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
    }
    #[cfg(not(unix))]
    {
        let _ = dir;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh, empty directory under the system temp dir.
    fn scratch_dir(tag: &str) -> PathBuf {
        static N: AtomicU64 = AtomicU64::new(0);
        let d = std::env::temp_dir().join(format!(
            "flipmhd_atomic_{}_{}_{}",
            tag,
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    fn entries(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn writes_content_and_leaves_no_temp_files() {
        let dir = scratch_dir("content");
        let p = dir.join("out.bin");
        write_atomic(&p, b"hello").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"hello");
        // Overwrite an existing file.
        write_atomic(&p, b"second version").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"second version");
        // Empty content is fine too.
        let q = dir.join("empty");
        write_atomic(&q, b"").unwrap();
        assert_eq!(fs::read(&q).unwrap(), b"");
        assert_eq!(
            entries(&dir),
            vec!["empty".to_string(), "out.bin".to_string()]
        );
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn missing_directory_fails_and_leaves_nothing() {
        let dir = scratch_dir("missing");
        let p = dir.join("no_such_subdir").join("out.bin");
        assert!(write_atomic(&p, b"data").is_err());
        assert!(!p.exists());
        assert!(entries(&dir).is_empty());
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn failed_rename_removes_temp_and_keeps_destination() {
        // Renaming a file over a non-empty directory fails: the destination
        // (a directory) must survive and no temporary file may remain.
        let dir = scratch_dir("rename");
        let p = dir.join("target");
        fs::create_dir(&p).unwrap();
        fs::write(p.join("keep"), b"x").unwrap();
        assert!(write_atomic(&p, b"data").is_err());
        assert!(p.is_dir());
        assert_eq!(fs::read(p.join("keep")).unwrap(), b"x");
        assert_eq!(entries(&dir), vec!["target".to_string()]);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn path_without_file_name_is_rejected() {
        assert!(write_atomic(Path::new("/"), b"x").is_err());
    }

    #[test]
    fn concurrent_writers_do_not_collide() {
        let dir = scratch_dir("concurrent");
        let p = dir.join("shared.txt");
        std::thread::scope(|s| {
            for i in 0..8 {
                let p = &p;
                s.spawn(move || {
                    for _ in 0..20 {
                        write_atomic(p, format!("writer {i}").as_bytes()).unwrap();
                    }
                });
            }
        });
        let s = fs::read_to_string(&p).unwrap();
        assert!(s.starts_with("writer "));
        assert_eq!(entries(&dir), vec!["shared.txt".to_string()]);
        fs::remove_dir_all(&dir).unwrap();
    }
}
