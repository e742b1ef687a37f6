//! Queries, run on reader connections through [`Db::read`](super::Db::read).

use rusqlite::{Connection, OptionalExtension, params};

use super::{CalibrationRecord, PathRecord, RunRecord, TelemetryRow};
use crate::control::metrics::TrackingMetrics;

/// All runs, newest first (metrics as stored).
pub fn list_runs(conn: &Connection, limit: i64) -> rusqlite::Result<Vec<RunRecord>> {
    let mut st = conn.prepare(&format!("{RUN_SELECT} ORDER BY id DESC LIMIT ?1"))?;
    st.query_map(params![limit], run_row)?.collect()
}

/// One run.
pub fn get_run(conn: &Connection, id: i64) -> rusqlite::Result<Option<RunRecord>> {
    conn.query_row(&format!("{RUN_SELECT} WHERE id = ?1"), params![id], run_row).optional()
}

const RUN_SELECT: &str = "SELECT id, path_id, controller, reference, state, reason, started_at, ended_at,
    iae, ise, max_error_mm, rms_error_mm, duration_s, calibration, config FROM runs";

fn run_row(r: &rusqlite::Row<'_>) -> rusqlite::Result<RunRecord> {
    let config: String = r.get(14)?;
    Ok(RunRecord {
        id: r.get(0)?,
        path_id: r.get(1)?,
        controller: r.get(2)?,
        reference: r.get(3)?,
        state: r.get(4)?,
        reason: r.get(5)?,
        started_at_unix_s: r.get(6)?,
        ended_at_unix_s: r.get(7)?,
        metrics: TrackingMetrics {
            iae: r.get(8)?,
            ise: r.get(9)?,
            max_error_mm: r.get(10)?,
            rms_error_mm: r.get(11)?,
            duration_s: r.get(12)?,
        },
        calibration: r.get(13)?,
        config: serde_json::from_str(&config).unwrap_or(serde_json::Value::Null),
    })
}

/// A run's telemetry, in time order.
pub fn telemetry(conn: &Connection, run_id: i64) -> rusqlite::Result<Vec<TelemetryRow>> {
    let mut st = conn.prepare(
        "SELECT t_s, x_mm, y_mm, heading_deg, ref_x_mm, ref_y_mm, error_mm, v1, v2, v3, v4, pwm1, pwm2, pwm3, pwm4
         FROM telemetry WHERE run_id = ?1 ORDER BY t_s",
    )?;
    st.query_map(params![run_id], |r| {
        Ok(TelemetryRow {
            run_id,
            t_s: r.get(0)?,
            x_mm: r.get(1)?,
            y_mm: r.get(2)?,
            heading_deg: r.get(3)?,
            ref_x_mm: r.get(4)?,
            ref_y_mm: r.get(5)?,
            error_mm: r.get(6)?,
            v_mm_s: [r.get(7)?, r.get(8)?, r.get(9)?, r.get(10)?],
            pwm: [r.get(11)?, r.get(12)?, r.get(13)?, r.get(14)?],
        })
    })?
    .collect()
}

/// All paths (without their points).
pub fn list_paths(conn: &Connection) -> rusqlite::Result<Vec<PathRecord>> {
    let mut st =
        conn.prepare("SELECT id, name, created_at, length_mm, n_points, preset FROM paths ORDER BY id")?;
    st.query_map([], |r| path_row(r, None))?.collect()
}

/// One path with its points.
pub fn get_path(conn: &Connection, id: i64) -> rusqlite::Result<Option<PathRecord>> {
    conn.query_row(
        "SELECT id, name, created_at, length_mm, n_points, preset, points FROM paths WHERE id = ?1",
        params![id],
        |r| {
            let pts: String = r.get(6)?;
            path_row(r, Some(serde_json::from_str(&pts).unwrap_or_default()))
        },
    )
    .optional()
}

fn path_row(r: &rusqlite::Row<'_>, points: Option<Vec<[f64; 2]>>) -> rusqlite::Result<PathRecord> {
    let preset: Option<String> = r.get(5)?;
    Ok(PathRecord {
        id: r.get(0)?,
        name: r.get(1)?,
        created_at_unix_s: r.get(2)?,
        length_mm: r.get(3)?,
        n_points: r.get::<_, i64>(4)? as usize,
        preset: preset.and_then(|p| serde_json::from_str(&p).ok()),
        points,
    })
}

/// All calibrations.
pub fn list_calibrations(conn: &Connection) -> rusqlite::Result<Vec<CalibrationRecord>> {
    let mut st = conn.prepare("SELECT id, name, created_at, active FROM calibrations ORDER BY id")?;
    st.query_map([], |r| {
        Ok(CalibrationRecord {
            id: r.get(0)?,
            name: r.get(1)?,
            created_at_unix_s: r.get(2)?,
            active: r.get::<_, i64>(3)? != 0,
        })
    })?
    .collect()
}

/// A calibration's JSON.
pub fn calibration_json(conn: &Connection, id: Option<i64>) -> rusqlite::Result<Option<(i64, String)>> {
    match id {
        Some(id) => conn
            .query_row("SELECT id, json FROM calibrations WHERE id = ?1", params![id], |r| {
                Ok((r.get(0)?, r.get(1)?))
            })
            .optional(),
        None => conn
            .query_row("SELECT id, json FROM calibrations WHERE active = 1", [], |r| {
                Ok((r.get(0)?, r.get(1)?))
            })
            .optional(),
    }
}

/// A setting.
pub fn setting(conn: &Connection, key: &str) -> rusqlite::Result<Option<String>> {
    conn.query_row("SELECT value FROM settings WHERE key = ?1", params![key], |r| r.get(0)).optional()
}
