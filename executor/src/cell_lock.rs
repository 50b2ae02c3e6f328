//! One executor per cell, decided atomically: an advisory lock (`flock(2)`, through
//! `std::fs::File::try_lock`) on a file in the iceoryx2 root directory
//! (`<root>/<prefix>cell_<namespace>.executor.lock`), taken before the daemon touches the
//! driver or opens a service and held for its whole life. Two executors started at the same
//! instant cannot both pass, unlike a check of the services' subscriber count followed by
//! subscribing (check-then-act). The kernel releases the lock when the process dies however
//! it dies, so a killed executor never blocks its successor. The file holds the holder's pid
//! (for the loser's message); a clean exit removes it. Removing a lock file invites the known
//! race — a second process opened the old file before it was removed and locks the removed
//! inode while a third makes and locks a new one — so a lock counts only if the path still
//! names the locked inode afterwards; otherwise it is taken again.
//!
//! It owns the lock file; it does not know about drivers (a real driver that talks to
//! hardware another cell could reach should hold its own device lock).

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::PathBuf;

/// The held lock; dropping it releases the cell.
#[derive(Debug)]
pub struct CellLock {
    _file: File,
    /// The lock file.
    pub path: PathBuf,
}

/// Why the cell could not be locked.
#[derive(Debug)]
pub enum LockError {
    /// Another process holds it.
    Held {
        /// The lock file.
        path: PathBuf,
        /// The holder's pid as it wrote it (None: not readable yet).
        pid: Option<u32>,
    },
    /// The file could not be made or locked.
    Io {
        /// The lock file.
        path: PathBuf,
        /// Why.
        error: std::io::Error,
    },
}

/// The lock file of `namespace` under the iceoryx2 settings `cfg`.
pub fn lock_path(cfg: &iceoryx2::config::Config, namespace: &str) -> PathBuf {
    let root = PathBuf::from(cfg.global.root_path().to_string());
    // One file name component whatever the namespace holds.
    let ns: String = namespace.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect();
    root.join(format!("{}cell_{ns}.executor.lock", cfg.global.prefix))
}

/// Takes the cell's lock without waiting, and writes this process's pid into it.
pub fn lock_cell(cfg: &iceoryx2::config::Config, namespace: &str) -> Result<CellLock, LockError> {
    use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
    let path = lock_path(cfg, namespace);
    let io = |error| LockError::Io { path: path.clone(), error };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    for _ in 0..8 {
        // Owner-only, as the cell's shared memory is.
        let mut file =
            OpenOptions::new().read(true).write(true).create(true).truncate(false).mode(0o600).open(&path).map_err(io)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut text = String::new();
                let pid = file.read_to_string(&mut text).ok().and_then(|_| text.trim().parse().ok());
                return Err(LockError::Held { path, pid });
            }
            Err(TryLockError::Error(e)) => return Err(io(e)),
        }
        // Still the file at the path (not one a holder removed as it exited)?
        let locked = file.metadata().map_err(io)?;
        match std::fs::metadata(&path) {
            Ok(m) if m.ino() == locked.ino() && m.dev() == locked.dev() => {}
            _ => continue,
        }
        file.set_len(0).map_err(io)?;
        file.rewind().map_err(io)?;
        writeln!(file, "{}", std::process::id()).map_err(io)?;
        return Ok(CellLock { _file: file, path });
    }
    Err(io(std::io::Error::other("the lock file kept being replaced while it was taken")))
}

impl Drop for CellLock {
    /// Removes the file while still holding the lock (see the module docs for why a
    /// successor checks the inode).
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(root: &std::path::Path) -> iceoryx2::config::Config {
        let text = format!("[global]\nroot-path = \"{}/\"\nprefix = \"t_\"\n", root.display());
        shared::ipc::parse_config(&text, "test").unwrap()
    }

    #[test]
    fn the_second_lock_is_refused_naming_the_holder_and_the_first_release_frees_it() {
        let dir = std::env::temp_dir().join(format!("cell-lock-test-{}", std::process::id()));
        let c = cfg(&dir);
        let first = lock_cell(&c, "a/b c").unwrap();
        assert!(first.path.file_name().unwrap().to_str().unwrap().ends_with("cell_a_b_c.executor.lock"));
        // flock locks belong to the open file description: a second open in this process is
        // refused exactly as another process would be.
        match lock_cell(&c, "a/b c") {
            Err(LockError::Held { pid, .. }) => assert_eq!(pid, Some(std::process::id())),
            other => panic!("second lock: {other:?}"),
        }
        // Another namespace is another cell.
        let other = lock_cell(&c, "other").unwrap();
        drop(first);
        let again = lock_cell(&c, "a/b c").unwrap();
        let path = again.path.clone();
        drop((again, other));
        assert!(!path.exists(), "a released lock removes its file");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
