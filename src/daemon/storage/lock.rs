//! One daemon per data directory: an exclusive `flock` on `DIR/mwr.lock`,
//! holding the owner's pid for the message a second daemon prints.
//!
//! Two daemons on one database would each believe they own the runs: the
//! second would mark the first's live run `interrupted` at start.

use std::fs::File;
use std::io::{Read, Seek, Write};
use std::path::Path;

use nix::fcntl::{Flock, FlockArg};

/// Held for the daemon's lifetime; the lock goes with the process.
#[derive(Debug)]
pub struct DataLock(#[allow(dead_code)] Flock<File>);

impl DataLock {
    /// Takes the lock on `dir` (creating it), or says who holds it.
    pub fn acquire(dir: &Path) -> Result<Self, String> {
        std::fs::create_dir_all(dir).map_err(|e| format!("data directory {}: {e}", dir.display()))?;
        let path = dir.join("mwr.lock");
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        match Flock::lock(file, FlockArg::LockExclusiveNonblock) {
            Ok(mut lock) => {
                let _ = lock.set_len(0);
                let _ = lock.rewind();
                let _ = write!(lock, "{}", std::process::id());
                let _ = lock.flush();
                Ok(DataLock(lock))
            }
            Err((mut file, _)) => {
                let mut pid = String::new();
                let _ = file.read_to_string(&mut pid);
                let who = match pid.trim() {
                    "" => "another mwr".to_string(),
                    p => format!("another mwr (pid {p})"),
                };
                Err(format!(
                    "{who} is already using the data directory {}; stop it, or start this one with another --data",
                    dir.display()
                ))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_second_lock_names_the_first_holder() {
        let dir = std::env::temp_dir().join(format!("mwr-lock-{}", std::process::id()));
        let first = super::DataLock::acquire(&dir).unwrap();
        let err = super::DataLock::acquire(&dir).unwrap_err();
        assert!(err.contains(&format!("pid {}", std::process::id())), "{err}");
        drop(first);
        assert!(super::DataLock::acquire(&dir).is_ok(), "released with its holder");
        let _ = std::fs::remove_dir_all(dir);
    }
}
