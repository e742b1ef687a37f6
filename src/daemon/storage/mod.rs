//! SQLite storage: paths, runs, per-tick telemetry, calibrations, settings.
//!
//! One thread owns the writing connection and takes messages from a channel,
//! so the control loop never touches the disk: it sends and moves on.
//! Telemetry is written in one transaction per batch, at most every 250 ms,
//! which bounds what a `kill -9` can lose. Readers share a small pool of
//! read-only connections ([`readers`]; WAL mode lets them read while the
//! writer writes): one writer and at most [`readers::READERS`] readers.
//!
//! The schema is versioned ([`schema`]); at start, runs left `running` by
//! a crash are marked `interrupted`.

use std::path::Path;
use std::sync::{Arc, mpsc};
use std::time::Duration;

use rusqlite::{Connection, params};
use tokio::sync::oneshot;

use crate::control::metrics::TrackingMetrics;
use crate::control::run::RunState;
use crate::write_health::WriteHealth;

pub mod lock;
mod read;
pub mod readers;
pub mod records;
pub mod schema;
mod writer;

pub use read::*;
pub use records::{CalibrationRecord, PathRecord, RunRecord, StorageError};
use writer::writer;
pub use writer::{FLUSH_EVERY, StorageMsg, unix_now};

/// Handle to the database: the writer's channel and the file for readers.
#[derive(Clone)]
pub struct Db {
    tx: mpsc::Sender<StorageMsg>,
    readers: readers::Readers,
    health: Arc<WriteHealth>,
}

/// Opens `file`, brings its schema up to date and returns the connection.
pub fn open_migrated(file: &Path) -> Result<Connection, StorageError> {
    let mut conn = Connection::open(file)?;
    conn.busy_timeout(Duration::from_secs(5))?;
    conn.execute_batch("PRAGMA journal_mode = WAL; PRAGMA synchronous = NORMAL;")?;
    schema::migrations().to_latest(&mut conn).map_err(|e| {
        StorageError::Schema(format!(
            "{}: {e} (a database written by a newer mwr? this build knows schema versions up to {})",
            file.display(),
            schema::VERSION
        ))
    })?;
    Ok(conn)
}

impl Db {
    /// Opens (creating or migrating) `dir/mwr.db`, marks crashed runs
    /// interrupted, starts the writer. Returns the handle and how many runs
    /// were found interrupted.
    pub fn open(dir: &Path) -> Result<(Db, usize), StorageError> {
        std::fs::create_dir_all(dir)?;
        let file = dir.join("mwr.db");
        let conn = open_migrated(&file)?;
        let interrupted = conn.execute(
            "UPDATE runs SET state = ?2, ended_at = ?1,
               reason = 'the daemon stopped while the run was active (crash, kill or power loss)'
             WHERE state = ?3",
            params![unix_now(), RunState::Interrupted, RunState::Running],
        )?;
        rescore_interrupted(&conn)?;
        let (tx, rx) = mpsc::channel();
        let health = Arc::new(WriteHealth::new(dir));
        let h = health.clone();
        std::thread::Builder::new().name("storage".into()).spawn(move || writer(conn, rx, &h))?;
        Ok((Db { tx, readers: readers::Readers::new(&file), health }, interrupted))
    }

    /// Why the writer's writes are failing now, if they are.
    pub fn write_fault(&self) -> Option<String> {
        self.health.fault()
    }

    /// Queues a message for the writer (never blocks).
    pub fn send(&self, msg: StorageMsg) {
        let _ = self.tx.send(msg);
    }

    /// Sends a request and awaits its reply.
    pub async fn ask<T>(
        &self,
        make: impl FnOnce(oneshot::Sender<Result<T, StorageError>>) -> StorageMsg,
    ) -> Result<T, StorageError> {
        let (reply, rx) = oneshot::channel();
        self.tx.send(make(reply)).map_err(|_| StorageError::Closed)?;
        rx.await.map_err(|_| StorageError::Closed)?
    }

    /// Waits until everything queued so far is committed.
    pub async fn flush(&self) {
        let (reply, rx) = oneshot::channel();
        if self.tx.send(StorageMsg::Flush(reply)).is_ok() {
            let _ = rx.await;
        }
    }

    /// Runs a read query on one of the pooled reader connections, off the
    /// async runtime.
    pub async fn read<T: Send + 'static>(
        &self,
        f: impl FnOnce(&Connection) -> rusqlite::Result<T> + Send + 'static,
    ) -> Result<T, StorageError> {
        self.readers.read(f).await
    }

    /// Reader connections open now (at most [`readers::READERS`]).
    pub fn reader_connections(&self) -> u32 {
        self.readers.open_connections()
    }
}

/// Metrics of interrupted runs, from the telemetry that made it to disk.
fn rescore_interrupted(conn: &Connection) -> rusqlite::Result<()> {
    let ids: Vec<i64> = conn
        .prepare("SELECT id FROM runs WHERE state = ?1 AND duration_s = 0")?
        .query_map(params![RunState::Interrupted], |r| r.get("id"))?
        .collect::<rusqlite::Result<_>>()?;
    for id in ids {
        let mut m = TrackingMetrics::default();
        let rows = telemetry(conn, id)?;
        for w in rows.windows(2) {
            let dt = w[1].run_t_s.unwrap_or(w[1].t_s) - w[0].run_t_s.unwrap_or(w[0].t_s);
            m.add(w[1].error_mm.unwrap_or_default(), dt);
        }
        conn.execute(
            "UPDATE runs SET iae_mm_s = ?2, ise_mm2_s = ?3, max_error_mm = ?4, rms_error_mm = ?5, duration_s = ?6
             WHERE id = ?1",
            params![id, m.iae_mm_s, m.ise_mm2_s, m.max_error_mm, m.rms_error_mm, m.duration_s],
        )?;
    }
    Ok(())
}
