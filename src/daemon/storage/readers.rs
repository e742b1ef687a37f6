//! The readers' connection budget: a small r2d2 pool of read-only
//! connections, entered through an async semaphore.
//!
//! Opening a connection per request let a burst of clients hold one SQLite
//! connection each (three descriptors apiece in WAL mode: the database, its
//! WAL and the shared memory) — 91 of them under a hundred clients. The
//! pool keeps at most [`READERS`] connections and lets idle ones close, so
//! the daemon's descriptors on `mwr.db` are bounded whatever the load. The
//! semaphore makes excess requests wait on the async runtime instead of in
//! blocking threads parked inside the pool.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use rusqlite::{Connection, OpenFlags};
use tokio::sync::Semaphore;

use super::records::StorageError;

/// Read connections at most. Reads are short (a row, a run's telemetry);
/// more would only contend for the disk.
pub const READERS: u32 = 3;

/// An idle reader connection closes after this long.
const IDLE: Duration = Duration::from_secs(30);

/// How SQLite connections for reading are made and checked (r2d2's
/// extension point; the pool itself is r2d2's).
#[derive(Debug)]
struct ReadOnly {
    file: std::path::PathBuf,
}

impl r2d2::ManageConnection for ReadOnly {
    type Connection = Connection;
    type Error = rusqlite::Error;

    fn connect(&self) -> Result<Connection, rusqlite::Error> {
        let conn = Connection::open_with_flags(
            &self.file,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )?;
        conn.busy_timeout(Duration::from_secs(5))?;
        Ok(conn)
    }

    fn is_valid(&self, conn: &mut Connection) -> Result<(), rusqlite::Error> {
        conn.execute_batch("")
    }

    fn has_broken(&self, _: &mut Connection) -> bool {
        false
    }
}

/// The read side of the database.
#[derive(Clone)]
pub struct Readers {
    pool: r2d2::Pool<ReadOnly>,
    gate: Arc<Semaphore>,
}

impl Readers {
    /// A pool on `file` that opens connections when first needed.
    pub fn new(file: &Path) -> Self {
        let pool = r2d2::Pool::builder()
            .max_size(READERS)
            .min_idle(Some(0))
            .idle_timeout(Some(IDLE))
            .connection_timeout(Duration::from_secs(10))
            .test_on_check_out(false)
            .build_unchecked(ReadOnly { file: file.to_path_buf() });
        Self { pool, gate: Arc::new(Semaphore::new(READERS as usize)) }
    }

    /// Runs `f` on a pooled connection, off the async runtime.
    pub async fn read<T: Send + 'static>(
        &self,
        f: impl FnOnce(&Connection) -> rusqlite::Result<T> + Send + 'static,
    ) -> Result<T, StorageError> {
        let _permit = self.gate.acquire().await.map_err(|_| StorageError::Closed)?;
        let pool = self.pool.clone();
        tokio::task::spawn_blocking(move || {
            let conn = pool.get().map_err(|e| StorageError::Pool(e.to_string()))?;
            Ok(f(&conn)?)
        })
        .await
        .map_err(|_| StorageError::Closed)?
    }

    /// Connections open now (idle or in use).
    pub fn open_connections(&self) -> u32 {
        self.pool.state().connections
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Twenty reads at once never hold more than the budget, and each sees
    /// the writer's committed rows.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn many_reads_share_the_budget() {
        let dir = std::env::temp_dir().join(format!("mwr-readers-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("t.db");
        let w = Connection::open(&file).unwrap();
        w.execute_batch("PRAGMA journal_mode = WAL; CREATE TABLE t (x); INSERT INTO t VALUES (7);").unwrap();
        let readers = Readers::new(&file);
        let most = Arc::new(std::sync::atomic::AtomicU32::new(0));
        let tasks: Vec<_> = (0..20)
            .map(|_| {
                let (r, most) = (readers.clone(), most.clone());
                tokio::spawn(async move {
                    let r2 = r.clone();
                    let x: i64 = r
                        .read(move |c| {
                            most.fetch_max(r2.open_connections(), std::sync::atomic::Ordering::Relaxed);
                            std::thread::sleep(Duration::from_millis(5));
                            c.query_row("SELECT x FROM t", [], |row| row.get(0))
                        })
                        .await
                        .unwrap();
                    x
                })
            })
            .collect();
        for t in tasks {
            assert_eq!(t.await.unwrap(), 7);
        }
        let most = most.load(std::sync::atomic::Ordering::Relaxed);
        assert!((1..=READERS).contains(&most), "{most} connections open at once");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
