//! Whether the daemon's writes to disk succeed: set by the threads that
//! write (the SQLite writer, the MCAP recorder), read by the loop each tick.
//!
//! A full disk must not leave a robot driving with its telemetry unwritten:
//! the loop hands a failure to the supervisor, which ends the run (`failed:
//! storage: …`, motors stopped) and refuses new jobs while it lasts, and
//! the next write that succeeds clears it. Each cause is logged once; the
//! writes that failed with it are counted and the count logged when writes
//! succeed again (a write per batch failing for minutes wrote 3,798 ERROR
//! lines before).

use std::sync::Mutex;

/// The last failure, if writes are failing now, for writes into one
/// directory.
#[derive(Debug)]
pub struct WriteHealth {
    dir: std::path::PathBuf,
    state: Mutex<State>,
}

#[derive(Debug, Default)]
struct State {
    fault: Option<String>,
    failed: u64,
}

impl WriteHealth {
    /// For writes into `dir`.
    pub fn new(dir: &std::path::Path) -> Self {
        Self { dir: dir.to_path_buf(), state: Mutex::default() }
    }

    /// A write of `what` failed with `error` (and the errors under it:
    /// the `mcap` crate says "I/O error from writing", its source says
    /// "No space left on device").
    pub fn failed(&self, what: &str, error: &dyn std::error::Error) {
        let Ok(mut s) = self.state.lock() else { return };
        let mut cause = error.to_string();
        let mut under = error.source();
        while let Some(e) = under {
            let e_text = e.to_string();
            if !cause.contains(&e_text) {
                cause = format!("{cause}: {e_text}");
            }
            under = e.source();
        }
        s.failed += 1;
        if s.fault.as_deref() != Some(cause.as_str()) {
            tracing::error!(
                %what,
                error = %cause,
                "a write to disk failed: any run is stopped and new jobs are refused until writes succeed \
                 (logged once per cause)"
            );
            s.fault = Some(cause);
        }
    }

    /// A write succeeded. After a failure that clears the fault only once
    /// the disk has room again ([`room_on_disk`]): after a failed
    /// transaction SQLite writes the next small batch into the pages it
    /// freed, and the fault would flicker.
    pub fn succeeded(&self) {
        let Ok(mut s) = self.state.lock() else { return };
        if s.fault.is_some() && room_on_disk(&self.dir).is_err() {
            return;
        }
        if let Some(cause) = s.fault.take() {
            tracing::warn!(%cause, failed_writes = s.failed, "writes to disk succeed again");
            s.failed = 0;
        }
    }

    /// Why writes are failing now, if they are.
    pub fn fault(&self) -> Option<String> {
        self.state.lock().ok().and_then(|s| s.fault.clone())
    }

    /// Records the outcome of a write.
    pub fn note<T, E: std::error::Error>(&self, what: &str, r: Result<T, E>) -> Option<T> {
        match r {
            Ok(v) => {
                self.succeeded();
                Some(v)
            }
            Err(e) => {
                self.failed(what, &e);
                None
            }
        }
    }
}

/// Free space needed on a disk before its writer's fault clears: a run of
/// a few minutes records a few MB. (SQLite can still write into free pages
/// of its file on a full disk, and a small write succeeds where a
/// recording's chunk does not: a write alone proves little.)
pub const ROOM_NEEDED_BYTES: u64 = 4 << 20;

/// `Ok` if the disk of `dir` has [`ROOM_NEEDED_BYTES`] free.
pub fn room_on_disk(dir: &std::path::Path) -> std::io::Result<()> {
    let st = nix::sys::statvfs::statvfs(dir).map_err(std::io::Error::from)?;
    let free = st.blocks_available() as u64 * st.fragment_size() as u64;
    if free < ROOM_NEEDED_BYTES {
        return Err(std::io::Error::other(format!(
            "{} kB free on the data directory's disk, {} kB needed",
            free >> 10,
            ROOM_NEEDED_BYTES >> 10
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fault_is_set_by_a_failure_and_cleared_by_a_success() {
        let h = WriteHealth::new(&std::env::temp_dir());
        assert_eq!(h.fault(), None);
        let full = std::io::Error::other("database or disk is full");
        for _ in 0..1000 {
            h.failed("telemetry", &full);
        }
        assert_eq!(h.fault().as_deref(), Some("database or disk is full"));
        assert_eq!(h.note("telemetry", Ok::<_, std::io::Error>(3)), Some(3));
        assert_eq!(h.fault(), None);
    }
}
