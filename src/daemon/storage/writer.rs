//! The writer thread: the one connection that writes, fed by a channel, so
//! the control loop never waits on the disk.

use std::path::Path;
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use rusqlite::{Connection, OptionalExtension, params};
use tokio::sync::oneshot;

use super::records::StorageError;
use crate::control::run::{RunConfig, RunState};
use crate::supervisor::RunEnded;
use crate::telemetry::{ColumnValue, Tick};
use crate::write_health::WriteHealth;

/// Telemetry is committed at least this often.
pub const FLUSH_EVERY: Duration = Duration::from_millis(250);

/// Seconds since the Unix epoch.
pub fn unix_now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

/// What the writer thread is asked to do.
pub enum StorageMsg {
    /// A tick of a run (its `run_id` says which; batched).
    Telemetry(Tick),
    /// Create a run row; replies with its id.
    CreateRun {
        /// The id the loop gave it.
        id: i64,
        /// Path.
        path_id: i64,
        /// How it is driven.
        config: RunConfig,
        /// Calibration name.
        calibration: String,
        /// Answer.
        reply: oneshot::Sender<Result<i64, StorageError>>,
    },
    /// A run ended.
    FinishRun(RunEnded),
    /// Store a path; replies with its id.
    SavePath {
        /// Name.
        name: String,
        /// Vertices.
        points: Vec<[f64; 2]>,
        /// Preset JSON, if generated.
        preset: Option<String>,
        /// How it is built from its points ([`crate::control::route::Shape`] JSON).
        shape: String,
        /// Length.
        length_mm: f64,
        /// Why it was made, when not by the user (`goto`): kept, since its
        /// run replays from it, but not listed with the user's paths.
        purpose: Option<&'static str>,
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
    /// Replace a stored calibration's file (a tune kept with it); replies
    /// whether it exists.
    UpdateCalibration {
        /// Its id.
        id: i64,
        /// The file, JSON.
        json: String,
        /// Answer.
        reply: oneshot::Sender<Result<bool, StorageError>>,
    },
    /// Store a setting.
    SetSetting(String, String, oneshot::Sender<Result<(), StorageError>>),
    /// Commit everything queued so far, then reply.
    Flush(oneshot::Sender<()>),
}

/// `INSERT INTO telemetry (<every column of a tick>) VALUES (?1, ?2, …)`.
fn telemetry_insert() -> String {
    let cols = Tick::COLUMNS.join(", ");
    let marks: Vec<String> = (1..=Tick::COLUMNS.len()).map(|i| format!("?{i}")).collect();
    format!("INSERT INTO telemetry ({cols}) VALUES ({})", marks.join(", "))
}

fn sql_value(v: ColumnValue) -> rusqlite::types::Value {
    use rusqlite::types::Value;
    match v {
        ColumnValue::Null => Value::Null,
        ColumnValue::Real(x) => Value::Real(x),
        ColumnValue::Int(i) => Value::Integer(i),
        ColumnValue::Text(t) => Value::Text(t),
    }
}

pub(super) fn writer(mut conn: Connection, rx: mpsc::Receiver<StorageMsg>, health: &WriteHealth) {
    let mut batch: Vec<Tick> = Vec::with_capacity(256);
    let mut last_flush = Instant::now();
    let insert = telemetry_insert();
    // Runs whose end could not be stored (a full disk): retried until it is.
    let mut unfinished: Vec<(StorageMsg, f64)> = Vec::new();
    loop {
        let msg = match rx.recv_timeout(FLUSH_EVERY) {
            Ok(m) => Some(m),
            Err(mpsc::RecvTimeoutError::Timeout) => None,
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                flush_telemetry(&mut conn, &insert, &mut batch, health);
                return;
            }
        };
        match msg {
            Some(StorageMsg::Telemetry(tick)) => batch.push(tick),
            Some(other) => {
                // Everything else is ordered after the telemetry before it.
                flush_telemetry(&mut conn, &insert, &mut batch, health);
                last_flush = Instant::now();
                handle(&conn, other, health, &mut unfinished);
            }
            None => {}
        }
        if last_flush.elapsed() >= FLUSH_EVERY {
            flush_telemetry(&mut conn, &insert, &mut batch, health);
            last_flush = Instant::now();
            unfinished.retain(|(msg, at)| finish_run(&conn, msg, *at).is_err());
            if health.fault().is_some() && batch.is_empty() {
                // Nothing else may write while the fault keeps jobs from
                // starting: a small write finds out when space is back.
                let dir = conn.path().map(|p| Path::new(p).parent().unwrap_or(Path::new(".")).to_path_buf());
                let probe =
                    crate::write_health::room_on_disk(&dir.unwrap_or_else(|| ".".into())).and_then(|()| {
                        conn.execute(
                            "INSERT INTO settings (key, value) VALUES ('write_probe', ?1)
                         ON CONFLICT(key) DO UPDATE SET value = ?1",
                            params![unix_now().to_string()],
                        )
                        .map_err(std::io::Error::other)
                    });
                health.note("a probe write", probe);
            }
        }
    }
}

fn flush_telemetry(conn: &mut Connection, insert: &str, batch: &mut Vec<Tick>, health: &WriteHealth) {
    if batch.is_empty() {
        return;
    }
    let result = (|| -> rusqlite::Result<()> {
        let tx = conn.transaction()?;
        {
            let mut st = tx.prepare_cached(insert)?;
            for tick in batch.iter() {
                st.execute(rusqlite::params_from_iter(tick.values().into_iter().map(sql_value)))?;
            }
        }
        tx.commit()
    })();
    health.note("telemetry", result);
    batch.clear();
}

/// Stores how a run ended (`msg` is a [`StorageMsg::FinishRun`]; `now` when
/// it ended, so that a retry keeps the time).
fn finish_run(conn: &Connection, msg: &StorageMsg, now: f64) -> rusqlite::Result<usize> {
    let StorageMsg::FinishRun(RunEnded {
        id,
        state,
        reason,
        metrics: m,
        samples_lost,
        degraded,
        model_warning,
    }) = msg
    else {
        return Ok(0);
    };
    let (samples_lost, degraded) = (*samples_lost, *degraded);
    conn.execute(
        "UPDATE runs SET state = ?2, reason = ?3, ended_at = ?4, iae_mm_s = ?5, ise_mm2_s = ?6,
               max_error_mm = ?7, rms_error_mm = ?8, duration_s = ?9, samples_lost = ?10, degraded = ?11,
               final_error_mm = ?12, settled = ?13, heading_iae_deg_s = ?14, heading_max_error_deg = ?15,
               model_error_max_mm = ?16, model_error_end_mm = ?17, model_warning = ?18, model_error_median_mm = ?19
             WHERE id = ?1",
        params![
            id,
            state,
            reason,
            now,
            m.iae_mm_s,
            m.ise_mm2_s,
            m.max_error_mm,
            m.rms_error_mm,
            m.duration_s,
            samples_lost as i64,
            degraded,
            m.final_error_mm,
            m.settled,
            m.heading_iae_deg_s,
            m.heading_max_error_deg,
            m.model_error_max_mm,
            m.model_error_end_mm,
            model_warning,
            m.model_error_median_mm
        ],
    )
}

fn handle(conn: &Connection, msg: StorageMsg, health: &WriteHealth, unfinished: &mut Vec<(StorageMsg, f64)>) {
    let now = unix_now();
    match msg {
        StorageMsg::Telemetry(_) => {}
        StorageMsg::CreateRun { id, path_id, config, calibration, reply } => {
            let r = serde_json::to_string(&config)
                .map_err(|e| StorageError::Schema(e.to_string()))
                .and_then(|json| {
                    conn.execute(
                        "INSERT INTO runs (id, path_id, controller, reference, config, state, started_at, calibration)
                         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
                        params![id, path_id, config.controller, config.reference, json, RunState::Running, now, calibration],
                    )
                    .map(|_| id)
                    .map_err(StorageError::from)
                });
            let _ = reply.send(r);
        }
        StorageMsg::FinishRun(_) => match finish_run(conn, &msg, now) {
            Ok(_) => health.succeeded(),
            Err(e) => {
                health.failed("a run's end", &e);
                unfinished.push((msg, now));
            }
        },
        StorageMsg::SavePath { name, points, preset, shape, length_mm, purpose, reply } => {
            let pts = serde_json::to_string(&points).unwrap_or_else(|_| "[]".into());
            let r = conn
                .execute(
                    "INSERT INTO paths (name, created_at, points, preset, length_mm, n_points, shape, purpose)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
                    params![name, now, pts, preset, length_mm, points.len() as i64, shape, purpose],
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
                    .query_row("SELECT id FROM calibrations WHERE id = ?1", params![id], |r| r.get("id"))
                    .optional()?;
                if exists.is_none() {
                    return Ok(false);
                }
                conn.execute("UPDATE calibrations SET active = (id = ?1)", params![id])?;
                Ok(true)
            })();
            let _ = reply.send(r.map_err(StorageError::from));
        }
        StorageMsg::UpdateCalibration { id, json, reply } => {
            let r = conn.execute("UPDATE calibrations SET json = ?2 WHERE id = ?1", params![id, json]);
            let _ = reply.send(r.map(|n| n > 0).map_err(StorageError::from));
        }
        StorageMsg::SetSetting(k, v, reply) => {
            let r = conn.execute(
                "INSERT INTO settings (key, value) VALUES (?1, ?2) ON CONFLICT(key) DO UPDATE SET value = ?2",
                params![k, v],
            );
            let r = r.map(|_| ()).map_err(StorageError::from);
            match &r {
                Ok(()) => health.succeeded(),
                Err(e) => health.failed("a setting", e),
            }
            let _ = reply.send(r);
        }
        StorageMsg::Flush(reply) => {
            let _ = reply.send(());
        }
    }
}
