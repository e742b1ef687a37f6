//! Queries, run on reader connections through [`Db::read`](super::Db::read).

use rusqlite::types::{FromSqlError, Value};
use rusqlite::{Connection, OptionalExtension, params};

use super::records::{CalibrationRecord, PathRecord, RunRecord};
use crate::control::metrics::TrackingMetrics;
use crate::control::run::RunState;
use crate::telemetry::{ColumnValue, Tick};

/// All runs, newest first (metrics as stored).
pub fn list_runs(conn: &Connection, limit: i64) -> rusqlite::Result<Vec<RunRecord>> {
    let mut st = conn.prepare(&format!("{RUN_SELECT} ORDER BY id DESC LIMIT ?1"))?;
    st.query_map(params![limit], run_row)?.collect()
}

/// One run.
pub fn get_run(conn: &Connection, id: i64) -> rusqlite::Result<Option<RunRecord>> {
    conn.query_row(&format!("{RUN_SELECT} WHERE id = ?1"), params![id], run_row).optional()
}

/// The id the next run gets: past every id a run ever had (deleted ones
/// too: ids are never reused).
pub fn next_run_id(conn: &Connection) -> rusqlite::Result<i64> {
    let max: Option<i64> = conn.query_row("SELECT max(id) AS id FROM runs", [], |r| r.get("id"))?;
    let seq: Option<i64> = conn
        .query_row("SELECT seq FROM sqlite_sequence WHERE name = 'runs'", [], |r| r.get("seq"))
        .optional()?;
    Ok(max.unwrap_or(0).max(seq.unwrap_or(0)) + 1)
}

/// How many runs are stored in each state.
pub fn runs_by_state(conn: &Connection) -> rusqlite::Result<Vec<(RunState, i64)>> {
    let mut st = conn.prepare("SELECT state, COUNT(*) AS n FROM runs GROUP BY state")?;
    st.query_map([], |r| Ok((r.get("state")?, r.get("n")?)))?.collect()
}

const RUN_SELECT: &str = "SELECT id, path_id, controller, reference, state, reason, started_at, ended_at,
    iae_mm_s, ise_mm2_s, max_error_mm, rms_error_mm, duration_s, calibration, config, samples_lost, degraded,
    final_error_mm, settled, heading_iae_deg_s, heading_max_error_deg, model_error_max_mm, model_error_end_mm,
    model_error_median_mm, model_warning FROM runs";

/// A JSON column, parsed: a value that does not parse is an error naming
/// the column, never silently replaced by a default.
fn json_column<T: serde::de::DeserializeOwned>(r: &rusqlite::Row<'_>, name: &str) -> rusqlite::Result<T> {
    let text: String = r.get(name)?;
    serde_json::from_str(&text).map_err(|e| {
        let i = r.as_ref().column_index(name).unwrap_or_default();
        rusqlite::Error::FromSqlConversionFailure(i, rusqlite::types::Type::Text, Box::new(e))
    })
}

fn run_row(r: &rusqlite::Row<'_>) -> rusqlite::Result<RunRecord> {
    let config = json_column(r, "config")?;
    Ok(RunRecord {
        id: r.get("id")?,
        path_id: r.get("path_id")?,
        controller: r.get("controller")?,
        reference: r.get("reference")?,
        state: r.get("state")?,
        reason: r.get("reason")?,
        started_at_unix_s: r.get("started_at")?,
        ended_at_unix_s: r.get("ended_at")?,
        metrics: TrackingMetrics {
            iae_mm_s: r.get("iae_mm_s")?,
            ise_mm2_s: r.get("ise_mm2_s")?,
            max_error_mm: r.get("max_error_mm")?,
            rms_error_mm: r.get("rms_error_mm")?,
            duration_s: r.get("duration_s")?,
            final_error_mm: r.get("final_error_mm")?,
            settled: r.get("settled")?,
            heading_iae_deg_s: r.get("heading_iae_deg_s")?,
            heading_max_error_deg: r.get("heading_max_error_deg")?,
            model_error_max_mm: r.get("model_error_max_mm")?,
            model_error_end_mm: r.get("model_error_end_mm")?,
            model_error_median_mm: r.get("model_error_median_mm")?,
        }
        .into(),
        calibration: r.get("calibration")?,
        config,
        samples_lost: r.get::<_, i64>("samples_lost")? as u64,
        degraded: r.get("degraded")?,
        model_warning: r.get("model_warning")?,
    })
}

/// A run's telemetry, in time order.
pub fn telemetry(conn: &Connection, run_id: i64) -> rusqlite::Result<Vec<Tick>> {
    let sql =
        format!("SELECT {} FROM telemetry WHERE run_id = ?1 ORDER BY t_s, rowid", Tick::COLUMNS.join(", "));
    let mut st = conn.prepare(&sql)?;
    st.query_map(params![run_id], |r| {
        let mut values = Vec::with_capacity(Tick::COLUMNS.len());
        for (i, name) in Tick::COLUMNS.iter().enumerate() {
            values.push(match r.get::<_, Value>(*name)? {
                Value::Integer(n) => ColumnValue::Int(n),
                Value::Real(x) => ColumnValue::Real(x),
                Value::Null => ColumnValue::Null,
                Value::Text(t) => ColumnValue::Text(t),
                Value::Blob(_) => return Err(bad_column(i)),
            });
        }
        Tick::from_values(values).ok_or_else(|| bad_column(0))
    })?
    .collect()
}

fn bad_column(i: usize) -> rusqlite::Error {
    let what = Tick::COLUMNS.get(i).copied().unwrap_or("?");
    rusqlite::Error::FromSqlConversionFailure(
        i,
        rusqlite::types::Type::Null,
        Box::new(FromSqlError::Other(format!("telemetry column {what} has an unexpected type").into())),
    )
}

/// The user's paths (without their points): not the ones a go-to made.
pub fn list_paths(conn: &Connection) -> rusqlite::Result<Vec<PathRecord>> {
    let mut st = conn.prepare(
        "SELECT id, name, created_at, length_mm, n_points, preset, shape FROM paths WHERE purpose IS NULL ORDER BY id",
    )?;
    st.query_map([], |r| path_row(r, None))?.collect()
}

/// Where the last run of a user's path (not a go-to) began: its id and
/// its first tick's estimated pose (x, y mm, heading degrees).
pub fn last_run_start(conn: &Connection) -> rusqlite::Result<Option<(i64, [f64; 3])>> {
    conn.query_row(
        "SELECT r.id AS id, t.x_mm AS x_mm, t.y_mm AS y_mm, t.heading_deg AS heading_deg
         FROM runs r LEFT JOIN paths p ON p.id = r.path_id
         JOIN telemetry t ON t.rowid = (SELECT rowid FROM telemetry WHERE run_id = r.id ORDER BY t_s, rowid LIMIT 1)
         WHERE p.purpose IS NULL ORDER BY r.id DESC LIMIT 1",
        [],
        |r| Ok((r.get("id")?, [r.get("x_mm")?, r.get("y_mm")?, r.get("heading_deg")?])),
    )
    .optional()
}

/// Whether path `id` is stored.
pub fn path_exists(conn: &Connection, id: i64) -> rusqlite::Result<bool> {
    conn.query_row("SELECT count(*) AS n FROM paths WHERE id = ?1", params![id], |r| r.get::<_, i64>("n"))
        .map(|n| n > 0)
}

/// One path with its points.
pub fn get_path(conn: &Connection, id: i64) -> rusqlite::Result<Option<PathRecord>> {
    conn.query_row(
        "SELECT id, name, created_at, length_mm, n_points, preset, shape, points FROM paths WHERE id = ?1",
        params![id],
        |r| path_row(r, Some(json_column(r, "points")?)),
    )
    .optional()
}

fn path_row(r: &rusqlite::Row<'_>, points: Option<Vec<[f64; 2]>>) -> rusqlite::Result<PathRecord> {
    let preset = match r.get::<_, Option<String>>("preset")? {
        Some(_) => Some(json_column(r, "preset")?),
        None => None,
    };
    // Paths stored before shapes existed are polylines that hold their heading.
    let shape: crate::control::route::Shape = match r.get::<_, Option<String>>("shape")? {
        Some(_) => json_column(r, "shape")?,
        None => Default::default(),
    };
    let steers = !matches!(shape.heading, crate::control::route::HeadingSpec::Hold);
    Ok(PathRecord {
        auto_reference: crate::control::reference::AutoReference::for_shape(steers, shape.smooth),
        id: r.get("id")?,
        name: r.get("name")?,
        created_at_unix_s: r.get("created_at")?,
        length_mm: r.get("length_mm")?,
        n_points: r.get::<_, i64>("n_points")? as usize,
        preset,
        smooth: shape.smooth,
        heading: shape.heading,
        points,
        curve: None,
        heading_marks: None,
    })
}

/// All calibrations.
pub fn list_calibrations(conn: &Connection) -> rusqlite::Result<Vec<CalibrationRecord>> {
    let mut st = conn.prepare("SELECT id, name, created_at, active FROM calibrations ORDER BY id")?;
    st.query_map([], |r| {
        Ok(CalibrationRecord {
            id: r.get("id")?,
            name: r.get("name")?,
            created_at_unix_s: r.get("created_at")?,
            active: r.get::<_, i64>("active")? != 0,
        })
    })?
    .collect()
}

/// A calibration's JSON (`None` id: the active one).
pub fn calibration_json(conn: &Connection, id: Option<i64>) -> rusqlite::Result<Option<(i64, String)>> {
    match id {
        Some(id) => conn
            .query_row("SELECT id, json FROM calibrations WHERE id = ?1", params![id], |r| {
                Ok((r.get("id")?, r.get("json")?))
            })
            .optional(),
        None => conn
            .query_row("SELECT id, json FROM calibrations WHERE active = 1", [], |r| {
                Ok((r.get("id")?, r.get("json")?))
            })
            .optional(),
    }
}

/// A setting.
pub fn setting(conn: &Connection, key: &str) -> rusqlite::Result<Option<String>> {
    conn.query_row("SELECT value FROM settings WHERE key = ?1", params![key], |r| r.get("value")).optional()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A database written by mwr 0.1 (unversioned schema), committed as a
    /// fixture: migrated, its runs, paths, telemetry and calibration read back.
    #[test]
    fn a_database_of_the_unversioned_schema_is_migrated_and_read() {
        let src = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/schema-v0.db");
        let dir = std::env::temp_dir().join(format!("mwr-migrate-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("mwr.db");
        std::fs::copy(src, &file).unwrap();
        let before: i64 =
            Connection::open(&file).unwrap().query_row("PRAGMA user_version", [], |r| r.get(0)).unwrap();
        assert_eq!(before, 0, "the fixture predates versioning");

        let conn = super::super::open_migrated(&file).unwrap();
        let after: i64 = conn.query_row("PRAGMA user_version", [], |r| r.get(0)).unwrap();
        assert_eq!(after as usize, super::super::schema::VERSION);
        let runs = list_runs(&conn, 10).unwrap();
        assert_eq!(runs.len(), 2);
        let first = runs.iter().find(|r| r.id == 1).unwrap();
        assert_eq!(first.state, RunState::Completed);
        assert_eq!(first.controller, crate::control::controller::ControllerKind::LagPlus);
        assert!(first.metrics.duration_s > 3.0, "{:?}", first.metrics);
        assert!(first.metrics.iae_mm_s > 0.0, "the renamed integral kept its value");
        assert_eq!(first.metrics.iae, first.metrics.iae_mm_s, "and its old name says the same");
        assert!(first.config.pos_kp > 0.0, "the nested gains moved to the top: {:?}", first.config);
        let rows = telemetry(&conn, 1).unwrap();
        assert!(rows.len() > 200, "{} rows", rows.len());
        assert!(rows.iter().all(|r| r.v1_mm_s.is_finite()), "renamed velocity columns kept their data");
        assert!(rows.iter().any(|r| r.pwm1 != 0));
        assert_eq!(list_paths(&conn).unwrap().len(), 2);
        let (_, json) = calibration_json(&conn, None).unwrap().expect("an active calibration");
        assert!(json.contains("hand-written fixture"));
        // Ids are never reused after the migration: the newest path
        // deleted, the next one gets a fresh id.
        let newest: i64 = conn.query_row("SELECT max(id) FROM paths", [], |r| r.get(0)).unwrap();
        conn.execute("DELETE FROM paths WHERE id = ?1", [newest]).unwrap();
        conn.execute(
            "INSERT INTO paths (name, created_at, points, preset, length_mm, n_points) VALUES ('p', 0, '[]', NULL, 0, 0)",
            [],
        )
        .unwrap();
        assert_eq!(conn.last_insert_rowid(), newest + 1, "the deleted path's id was reused");
        // A damaged JSON column is an error that names it, not an empty path.
        let id = conn.last_insert_rowid();
        conn.execute("UPDATE paths SET points = '[[0, 0], [1' WHERE id = ?1", [id]).unwrap();
        let err = get_path(&conn, id).expect_err("damaged points must not read as a path");
        assert!(matches!(err, rusqlite::Error::FromSqlConversionFailure(7, ..)), "{err}");
        conn.execute("UPDATE paths SET points = '[]', preset = '{\"kind\":' WHERE id = ?1", [id]).unwrap();
        assert!(list_paths(&conn).is_err(), "a damaged preset must not read as none");
        // Opening again is a no-op.
        drop(conn);
        super::super::open_migrated(&file).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
    }
}
