//! SQLite storage: paths, runs, per-tick telemetry, calibrations, settings.
//!
//! One thread owns the writing connection and takes messages from a channel,
//! so the control loop never touches the disk: it sends and moves on.
//! Telemetry is written in one transaction per batch, at most every 250 ms,
//! which bounds what a `kill -9` can lose. Readers open their own
//! connections (WAL mode lets them read while the writer writes).
//!
//! At start, runs left `running` by a crash are marked `interrupted`.

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use rusqlite::{Connection, OptionalExtension, params};
use serde::Serialize;
use tokio::sync::oneshot;

use crate::control::metrics::TrackingMetrics;

mod read;

pub use read::*;

/// Telemetry is committed at least this often.
pub const FLUSH_EVERY: Duration = Duration::from_millis(250);

/// A storage failure.
#[derive(Debug, thiserror::Error)]
pub enum StorageError {
    /// SQLite said no.
    #[error("database: {0}")]
    Sql(#[from] rusqlite::Error),
    /// The writer thread is gone (the daemon is shutting down).
    #[error("the storage thread has stopped")]
    Closed,
    /// Filesystem trouble.
    #[error("data directory: {0}")]
    Io(#[from] std::io::Error),
}

/// One telemetry row.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TelemetryRow {
    /// Run it belongs to.
    #[serde(skip)]
    pub run_id: i64,
    /// Seconds since the run started.
    pub t_s: f64,
    /// Estimated pose.
    pub x_mm: f64,
    /// Estimated pose.
    pub y_mm: f64,
    /// Estimated heading, degrees, counter-clockwise.
    pub heading_deg: f64,
    /// Reference point.
    pub ref_x_mm: f64,
    /// Reference point.
    pub ref_y_mm: f64,
    /// Cross-track error, mm.
    pub error_mm: f64,
    /// Wheel velocity commands, mm/s.
    pub v_mm_s: [f64; 4],
    /// PWM sent.
    pub pwm: [i16; 4],
}

impl TelemetryRow {
    /// Header of the CSV download, one column per field.
    pub const CSV_HEADER: &'static str = "t_s,x_mm,y_mm,heading_deg,ref_x_mm,ref_y_mm,error_mm,v1_mm_s,v2_mm_s,v3_mm_s,v4_mm_s,pwm1,pwm2,pwm3,pwm4\n";

    /// Appends the row as a CSV line (µm and 0.1 ms precision, well below the sensors').
    pub fn write_csv(&self, out: &mut String) {
        use std::fmt::Write;
        let (v, p) = (self.v_mm_s, self.pwm);
        let _ = writeln!(
            out,
            "{:.4},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{},{},{},{}",
            self.t_s,
            self.x_mm,
            self.y_mm,
            self.heading_deg,
            self.ref_x_mm,
            self.ref_y_mm,
            self.error_mm,
            v[0],
            v[1],
            v[2],
            v[3],
            p[0],
            p[1],
            p[2],
            p[3]
        );
    }
}

/// A stored run.
#[derive(Debug, Clone, Serialize)]
pub struct RunRecord {
    /// Id.
    pub id: i64,
    /// Path run.
    pub path_id: i64,
    /// Controller name.
    pub controller: String,
    /// Reference kind.
    pub reference: String,
    /// `running`, `completed`, `aborted`, `failed`, `interrupted`.
    pub state: String,
    /// Why it ended, if not completed.
    pub reason: Option<String>,
    /// Start, Unix seconds.
    pub started_at_unix_s: f64,
    /// End, Unix seconds.
    pub ended_at_unix_s: Option<f64>,
    /// Metrics (zero until it ends, unless merged with live ones).
    pub metrics: TrackingMetrics,
    /// Calibration active during the run.
    pub calibration: String,
    /// The full run configuration, as JSON.
    pub config: serde_json::Value,
}

/// A stored path.
#[derive(Debug, Clone, Serialize)]
pub struct PathRecord {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// Creation, Unix seconds.
    pub created_at_unix_s: f64,
    /// Length, mm.
    pub length_mm: f64,
    /// Vertex count.
    pub n_points: usize,
    /// The preset it was generated from, if any.
    pub preset: Option<serde_json::Value>,
    /// Vertices `[x_mm, y_mm]` (only when asked for).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub points: Option<Vec<[f64; 2]>>,
}

/// A stored calibration.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationRecord {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// Creation, Unix seconds.
    pub created_at_unix_s: f64,
    /// Whether the daemon is using it.
    pub active: bool,
}

/// What the writer thread is asked to do.
pub enum StorageMsg {
    /// A telemetry row (batched).
    Telemetry(TelemetryRow),
    /// Create a run row; replies with its id.
    CreateRun {
        /// Path.
        path_id: i64,
        /// Controller.
        controller: String,
        /// Reference.
        reference: String,
        /// Calibration name.
        calibration: String,
        /// Config JSON.
        config: String,
        /// Answer.
        reply: oneshot::Sender<Result<i64, StorageError>>,
    },
    /// The loop refused a run created a moment ago.
    DeleteRun(i64),
    /// A run ended.
    FinishRun {
        /// Which.
        id: i64,
        /// Final state name.
        state: String,
        /// Reason.
        reason: Option<String>,
        /// Final metrics.
        metrics: TrackingMetrics,
    },
    /// Store a path; replies with its id.
    SavePath {
        /// Name.
        name: String,
        /// Vertices.
        points: Vec<[f64; 2]>,
        /// Preset JSON, if generated.
        preset: Option<String>,
        /// Length.
        length_mm: f64,
        /// Answer.
        reply: oneshot::Sender<Result<i64, StorageError>>,
    },
    /// Delete a path; replies whether it existed.
    DeletePath(i64, oneshot::Sender<Result<bool, StorageError>>),
    /// Store a calibration (and make it active if asked); replies with its id.
    SaveCalibration {
        /// Name.
        name: String,
        /// The file, JSON.
        json: String,
        /// Make it the active one.
        activate: bool,
        /// Answer.
        reply: oneshot::Sender<Result<i64, StorageError>>,
    },
    /// Make a stored calibration the active one; replies whether it exists.
    ActivateCalibration(i64, oneshot::Sender<Result<bool, StorageError>>),
    /// Store a setting.
    SetSetting(String, String),
    /// Commit everything queued so far, then reply.
    Flush(oneshot::Sender<()>),
}

/// Handle to the database: the writer's channel and the file for readers.
#[derive(Clone)]
pub struct Db {
    tx: mpsc::Sender<StorageMsg>,
    file: PathBuf,
}

/// Seconds since the Unix epoch.
pub fn unix_now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

const SCHEMA: &str = "
PRAGMA journal_mode = WAL;
PRAGMA synchronous = NORMAL;
CREATE TABLE IF NOT EXISTS paths (
    id INTEGER PRIMARY KEY, name TEXT NOT NULL, created_at REAL NOT NULL,
    points TEXT NOT NULL, preset TEXT, length_mm REAL NOT NULL, n_points INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY, path_id INTEGER NOT NULL, controller TEXT NOT NULL, reference TEXT NOT NULL,
    config TEXT NOT NULL, state TEXT NOT NULL, reason TEXT, started_at REAL NOT NULL, ended_at REAL,
    iae REAL NOT NULL DEFAULT 0, ise REAL NOT NULL DEFAULT 0, max_error_mm REAL NOT NULL DEFAULT 0,
    rms_error_mm REAL NOT NULL DEFAULT 0, duration_s REAL NOT NULL DEFAULT 0, calibration TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS telemetry (
    run_id INTEGER NOT NULL, t_s REAL NOT NULL, x_mm REAL, y_mm REAL, heading_deg REAL,
    ref_x_mm REAL, ref_y_mm REAL, error_mm REAL,
    v1 REAL, v2 REAL, v3 REAL, v4 REAL, pwm1 INTEGER, pwm2 INTEGER, pwm3 INTEGER, pwm4 INTEGER);
CREATE INDEX IF NOT EXISTS telemetry_run ON telemetry (run_id, t_s);
CREATE TABLE IF NOT EXISTS calibrations (
    id INTEGER PRIMARY KEY, name TEXT NOT NULL, created_at REAL NOT NULL, json TEXT NOT NULL,
    active INTEGER NOT NULL DEFAULT 0);
CREATE TABLE IF NOT EXISTS settings (key TEXT PRIMARY KEY, value TEXT NOT NULL);
";

impl Db {
    /// Opens (creating) `dir/mwr.db`, marks crashed runs interrupted, starts the writer.
    /// Returns the handle and how many runs were found interrupted.
    pub fn open(dir: &Path) -> Result<(Db, usize), StorageError> {
        std::fs::create_dir_all(dir)?;
        let file = dir.join("mwr.db");
        let conn = Connection::open(&file)?;
        conn.busy_timeout(Duration::from_secs(5))?;
        conn.execute_batch(SCHEMA)?;
        let interrupted = conn.execute(
            "UPDATE runs SET state = 'interrupted', ended_at = ?1,
               reason = 'the daemon stopped while the run was active (crash, kill or power loss)'
             WHERE state = 'running'",
            params![unix_now()],
        )?;
        rescore_interrupted(&conn)?;
        let (tx, rx) = mpsc::channel();
        std::thread::Builder::new().name("storage".into()).spawn(move || writer(conn, rx))?;
        Ok((Db { tx, file }, interrupted))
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

    /// Runs a read query on a fresh connection, off the async runtime.
    pub async fn read<T: Send + 'static>(
        &self,
        f: impl FnOnce(&Connection) -> rusqlite::Result<T> + Send + 'static,
    ) -> Result<T, StorageError> {
        let file = self.file.clone();
        tokio::task::spawn_blocking(move || {
            let conn = Connection::open_with_flags(&file, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)?;
            conn.busy_timeout(Duration::from_secs(5))?;
            Ok(f(&conn)?)
        })
        .await
        .map_err(|_| StorageError::Closed)?
    }
}

/// Metrics of interrupted runs, from the telemetry that made it to disk.
fn rescore_interrupted(conn: &Connection) -> rusqlite::Result<()> {
    let ids: Vec<i64> = conn
        .prepare("SELECT id FROM runs WHERE state = 'interrupted' AND duration_s = 0")?
        .query_map([], |r| r.get(0))?
        .collect::<rusqlite::Result<_>>()?;
    for id in ids {
        let mut m = TrackingMetrics::default();
        let rows = telemetry(conn, id)?;
        for w in rows.windows(2) {
            m.add(w[1].error_mm, w[1].t_s - w[0].t_s);
        }
        conn.execute(
            "UPDATE runs SET iae = ?2, ise = ?3, max_error_mm = ?4, rms_error_mm = ?5, duration_s = ?6 WHERE id = ?1",
            params![id, m.iae, m.ise, m.max_error_mm, m.rms_error_mm, m.duration_s],
        )?;
    }
    Ok(())
}

fn writer(mut conn: Connection, rx: mpsc::Receiver<StorageMsg>) {
    let mut batch: Vec<TelemetryRow> = Vec::with_capacity(256);
    let mut last_flush = Instant::now();
    loop {
        let msg = match rx.recv_timeout(FLUSH_EVERY) {
            Ok(m) => Some(m),
            Err(mpsc::RecvTimeoutError::Timeout) => None,
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                flush_telemetry(&mut conn, &mut batch);
                return;
            }
        };
        match msg {
            Some(StorageMsg::Telemetry(row)) => batch.push(row),
            Some(other) => {
                // Everything else is ordered after the telemetry before it.
                flush_telemetry(&mut conn, &mut batch);
                last_flush = Instant::now();
                handle(&conn, other);
            }
            None => {}
        }
        if last_flush.elapsed() >= FLUSH_EVERY {
            flush_telemetry(&mut conn, &mut batch);
            last_flush = Instant::now();
        }
    }
}

fn flush_telemetry(conn: &mut Connection, batch: &mut Vec<TelemetryRow>) {
    if batch.is_empty() {
        return;
    }
    let result = (|| -> rusqlite::Result<()> {
        let tx = conn.transaction()?;
        {
            let mut st = tx.prepare_cached(
                "INSERT INTO telemetry VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16)",
            )?;
            for r in batch.iter() {
                st.execute(params![
                    r.run_id,
                    r.t_s,
                    r.x_mm,
                    r.y_mm,
                    r.heading_deg,
                    r.ref_x_mm,
                    r.ref_y_mm,
                    r.error_mm,
                    r.v_mm_s[0],
                    r.v_mm_s[1],
                    r.v_mm_s[2],
                    r.v_mm_s[3],
                    r.pwm[0],
                    r.pwm[1],
                    r.pwm[2],
                    r.pwm[3]
                ])?;
            }
        }
        tx.commit()
    })();
    if let Err(e) = result {
        tracing::error!(error = %e, rows = batch.len(), "telemetry batch not written");
    }
    batch.clear();
}

fn handle(conn: &Connection, msg: StorageMsg) {
    let now = unix_now();
    match msg {
        StorageMsg::Telemetry(_) => {}
        StorageMsg::CreateRun { path_id, controller, reference, calibration, config, reply } => {
            let r = conn
                .execute(
                    "INSERT INTO runs (path_id, controller, reference, config, state, started_at, calibration)
                     VALUES (?1, ?2, ?3, ?4, 'running', ?5, ?6)",
                    params![path_id, controller, reference, config, now, calibration],
                )
                .map(|_| conn.last_insert_rowid())
                .map_err(StorageError::from);
            let _ = reply.send(r);
        }
        StorageMsg::DeleteRun(id) => log(conn.execute("DELETE FROM runs WHERE id = ?1", params![id])),
        StorageMsg::FinishRun { id, state, reason, metrics: m } => log(conn.execute(
            "UPDATE runs SET state = ?2, reason = ?3, ended_at = ?4, iae = ?5, ise = ?6,
               max_error_mm = ?7, rms_error_mm = ?8, duration_s = ?9 WHERE id = ?1",
            params![id, state, reason, now, m.iae, m.ise, m.max_error_mm, m.rms_error_mm, m.duration_s],
        )),
        StorageMsg::SavePath { name, points, preset, length_mm, reply } => {
            let pts = serde_json::to_string(&points).unwrap_or_else(|_| "[]".into());
            let r = conn
                .execute(
                    "INSERT INTO paths (name, created_at, points, preset, length_mm, n_points)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                    params![name, now, pts, preset, length_mm, points.len() as i64],
                )
                .map(|_| conn.last_insert_rowid())
                .map_err(StorageError::from);
            let _ = reply.send(r);
        }
        StorageMsg::DeletePath(id, reply) => {
            let r = conn.execute("DELETE FROM paths WHERE id = ?1", params![id]).map(|n| n > 0);
            let _ = reply.send(r.map_err(StorageError::from));
        }
        StorageMsg::SaveCalibration { name, json, activate, reply } => {
            let r = (|| -> rusqlite::Result<i64> {
                if activate {
                    conn.execute("UPDATE calibrations SET active = 0", [])?;
                }
                conn.execute(
                    "INSERT INTO calibrations (name, created_at, json, active) VALUES (?1, ?2, ?3, ?4)",
                    params![name, now, json, activate as i64],
                )?;
                Ok(conn.last_insert_rowid())
            })();
            let _ = reply.send(r.map_err(StorageError::from));
        }
        StorageMsg::ActivateCalibration(id, reply) => {
            let r = (|| -> rusqlite::Result<bool> {
                let exists: Option<i64> = conn
                    .query_row("SELECT id FROM calibrations WHERE id = ?1", params![id], |r| r.get(0))
                    .optional()?;
                if exists.is_none() {
                    return Ok(false);
                }
                conn.execute("UPDATE calibrations SET active = (id = ?1)", params![id])?;
                Ok(true)
            })();
            let _ = reply.send(r.map_err(StorageError::from));
        }
        StorageMsg::SetSetting(k, v) => log(conn.execute(
            "INSERT INTO settings (key, value) VALUES (?1, ?2) ON CONFLICT(key) DO UPDATE SET value = ?2",
            params![k, v],
        )),
        StorageMsg::Flush(reply) => {
            let _ = reply.send(());
        }
    }
}

fn log<T>(r: rusqlite::Result<T>) {
    if let Err(e) = r {
        tracing::error!(error = %e, "storage write failed");
    }
}
