//! An exclusive lock on a run folder, so that two processes never write one folder at once (two `--resume` runs
//! would each append every missing row; two fresh runs would interleave their headers and rows).
//!
//! Contract: [`RunLock::acquire`] takes an advisory `flock(LOCK_EX | LOCK_NB)` on `<dir>/run.lock` (created if
//! missing) and writes the holder's pid, host and command into it; a second process gets
//! [`HarnessError::Config`] at once, one line naming the folder and the holder's pid. The kernel releases the lock
//! when the holder exits, however it dies (a `kill -9` included), so a killed run never leaves the folder locked;
//! the file itself stays (removing it would let two processes lock two different files of the same name). On
//! platforms without `flock` the lock is a no-op.

use crate::error::{HarnessError, Result};
use std::path::{Path, PathBuf};

/// The lock file's name inside a run folder.
pub const LOCK_FILE: &str = "run.lock";

/// A held lock; released when dropped (or when the process ends).
#[derive(Debug)]
pub struct RunLock {
    _file: std::fs::File,
    path: PathBuf,
}

fn err(path: &Path, e: impl std::fmt::Display) -> HarnessError {
    HarnessError::Config(format!("{}: {e}", path.display()))
}

impl RunLock {
    /// Locks `dir` (which must exist) for `what` (e.g. `pixtrack eval`), or says who holds it.
    pub fn acquire(dir: &Path, what: &str) -> Result<RunLock> {
        use std::io::{Read, Seek, Write};
        let path = dir.join(LOCK_FILE);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| err(&path, e))?;
        if !try_lock(&file).map_err(|e| err(&path, format!("cannot lock: {e}")))? {
            // the holder writes its pid right after taking the lock: give it a moment
            let mut holder = String::new();
            for _ in 0..20 {
                holder.clear();
                let _ = file.rewind();
                let _ = file.read_to_string(&mut holder);
                if !holder.trim().is_empty() {
                    break;
                }
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
            let holder = holder.trim();
            return Err(HarnessError::Config(format!(
                "{}: in use by another process ({}); wait for it to end, or stop it, before using this folder",
                dir.display(),
                if holder.is_empty() {
                    "its pid is not recorded yet"
                } else {
                    holder
                }
            )));
        }
        let host = hostname();
        file.set_len(0).map_err(|e| err(&path, e))?;
        file.rewind().map_err(|e| err(&path, e))?;
        writeln!(file, "pid {} on {host}, {what}", std::process::id()).map_err(|e| err(&path, e))?;
        Ok(RunLock { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(unix)]
fn try_lock(file: &std::fs::File) -> std::io::Result<bool> {
    use std::os::unix::io::AsRawFd;
    // SAFETY: flock on a file descriptor this File owns; no memory is passed.
    let r = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    if r == 0 {
        return Ok(true);
    }
    let e = std::io::Error::last_os_error();
    if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
        Ok(false)
    } else {
        Err(e)
    }
}

#[cfg(not(unix))]
fn try_lock(_: &std::fs::File) -> std::io::Result<bool> {
    Ok(true)
}

fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "this host".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_is_refused_naming_the_holder_and_freed_when_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let held = RunLock::acquire(dir.path(), "pixtrack eval").unwrap();
        // flock locks belong to the open file description: a second open in this process conflicts like another
        // process would
        let e = RunLock::acquire(dir.path(), "pixtrack eval").unwrap_err().to_string();
        assert!(
            e.contains(&format!("pid {}", std::process::id())) && e.contains("in use"),
            "{e}"
        );
        drop(held);
        RunLock::acquire(dir.path(), "pixtrack eval").unwrap();
    }
}
