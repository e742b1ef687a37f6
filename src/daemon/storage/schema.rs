//! The database schema as a list of migrations, and the SQL types of the
//! enums stored by name.
//!
//! `PRAGMA user_version` says how many migrations a database has had; at
//! open the missing ones run, in order, each in a transaction. A database
//! created before versioning (user_version 0) passes through migration 1
//! unchanged — it creates only what is missing — and on from there.
//! Never edit a migration that has shipped: append one.

use rusqlite::types::{FromSql, FromSqlError, FromSqlResult, ToSql, ToSqlOutput, ValueRef};
use rusqlite_migration::{M, Migrations};

use crate::control::controller::ControllerKind;
use crate::control::metrics::Settled;
use crate::control::reference::ReferenceKind;
use crate::control::run::RunState;

/// The schema version this build writes: the number of migrations.
pub const VERSION: usize = MIGRATIONS.len();

/// Every migration, in order.
pub const fn migrations() -> Migrations<'static> {
    Migrations::from_slice(MIGRATIONS)
}

/// Every migration, oldest first.
const MIGRATIONS: &[M<'static>] = &[
    // 1: the schema of mwr 0.1 (unversioned).
    M::up(
        "CREATE TABLE IF NOT EXISTS paths (
            id INTEGER PRIMARY KEY, name TEXT NOT NULL, created_at REAL NOT NULL,
            points TEXT NOT NULL, preset TEXT, length_mm REAL NOT NULL, n_points INTEGER NOT NULL);
         CREATE TABLE IF NOT EXISTS runs (
            id INTEGER PRIMARY KEY, path_id INTEGER NOT NULL, controller TEXT NOT NULL,
            reference TEXT NOT NULL, config TEXT NOT NULL, state TEXT NOT NULL, reason TEXT,
            started_at REAL NOT NULL, ended_at REAL,
            iae REAL NOT NULL DEFAULT 0, ise REAL NOT NULL DEFAULT 0, max_error_mm REAL NOT NULL DEFAULT 0,
            rms_error_mm REAL NOT NULL DEFAULT 0, duration_s REAL NOT NULL DEFAULT 0,
            calibration TEXT NOT NULL);
         CREATE TABLE IF NOT EXISTS telemetry (
            run_id INTEGER NOT NULL, t_s REAL NOT NULL, x_mm REAL, y_mm REAL, heading_deg REAL,
            ref_x_mm REAL, ref_y_mm REAL, error_mm REAL,
            v1 REAL, v2 REAL, v3 REAL, v4 REAL, pwm1 INTEGER, pwm2 INTEGER, pwm3 INTEGER, pwm4 INTEGER);
         CREATE INDEX IF NOT EXISTS telemetry_run ON telemetry (run_id, t_s);
         CREATE TABLE IF NOT EXISTS calibrations (
            id INTEGER PRIMARY KEY, name TEXT NOT NULL, created_at REAL NOT NULL, json TEXT NOT NULL,
            active INTEGER NOT NULL DEFAULT 0);
         CREATE TABLE IF NOT EXISTS settings (key TEXT PRIMARY KEY, value TEXT NOT NULL);",
    ),
    // 2: telemetry columns named as `TelemetryRow`'s fields (units in the names).
    M::up(
        "ALTER TABLE telemetry RENAME COLUMN v1 TO v1_mm_s;
         ALTER TABLE telemetry RENAME COLUMN v2 TO v2_mm_s;
         ALTER TABLE telemetry RENAME COLUMN v3 TO v3_mm_s;
         ALTER TABLE telemetry RENAME COLUMN v4 TO v4_mm_s;",
    ),
    // 3: protocol 2 bridges lost samples; runs and ticks say how degraded they were.
    M::up(
        "ALTER TABLE runs ADD COLUMN samples_lost INTEGER NOT NULL DEFAULT 0;
         ALTER TABLE runs ADD COLUMN degraded INTEGER NOT NULL DEFAULT 0;
         ALTER TABLE telemetry ADD COLUMN degraded INTEGER NOT NULL DEFAULT 0;",
    ),
    // 4: runs say where they ended and how they came to rest.
    M::up(
        "ALTER TABLE runs ADD COLUMN final_error_mm REAL;
         ALTER TABLE runs ADD COLUMN settled TEXT;",
    ),
    // 5: the error integrals carry their units in their names; a run's
    // configuration has the shape of `/api/config` (gains at the top level).
    M::up(
        "ALTER TABLE runs RENAME COLUMN iae TO iae_mm_s;
         ALTER TABLE runs RENAME COLUMN ise TO ise_mm2_s;
         UPDATE runs SET config = json_remove(
             json_set(config, '$.pos_kp', json_extract(config, '$.gains.pos_kp'),
                              '$.head_kp', json_extract(config, '$.gains.head_kp')),
             '$.gains')
           WHERE json_type(config, '$.gains') = 'object';",
    ),
    // 6: a telemetry row is the published tick (`telemetry::Tick`): the
    // loop's clock beside the run's, and the tick's other fields.
    M::up(
        "ALTER TABLE telemetry RENAME COLUMN t_s TO run_t_s;
         ALTER TABLE telemetry ADD COLUMN t_s REAL NOT NULL DEFAULT 0;
         UPDATE telemetry SET t_s = run_t_s;
         ALTER TABLE telemetry ADD COLUMN rotating INTEGER NOT NULL DEFAULT 0;
         ALTER TABLE telemetry ADD COLUMN estop INTEGER NOT NULL DEFAULT 0;
         ALTER TABLE telemetry ADD COLUMN link_state TEXT NOT NULL DEFAULT 'ready';
         ALTER TABLE telemetry ADD COLUMN sample_seq INTEGER;
         DROP INDEX IF EXISTS telemetry_run;
         CREATE INDEX telemetry_run ON telemetry (run_id, t_s);",
    ),
    // 7: ids are never reused (AUTOINCREMENT): with plain INTEGER PRIMARY
    // KEY, deleting the newest path gave its id to the next one, and an
    // old run then pointed at a path it never drove. SQLite sets
    // AUTOINCREMENT only when a table is created: each table is rebuilt
    // with its columns in their current order.
    M::up(
        "ALTER TABLE paths RENAME TO paths_v6;
         CREATE TABLE paths (
            id INTEGER PRIMARY KEY AUTOINCREMENT, name TEXT NOT NULL, created_at REAL NOT NULL,
            points TEXT NOT NULL, preset TEXT, length_mm REAL NOT NULL, n_points INTEGER NOT NULL);
         INSERT INTO paths SELECT * FROM paths_v6;
         DROP TABLE paths_v6;
         ALTER TABLE runs RENAME TO runs_v6;
         CREATE TABLE runs (
            id INTEGER PRIMARY KEY AUTOINCREMENT, path_id INTEGER NOT NULL, controller TEXT NOT NULL,
            reference TEXT NOT NULL, config TEXT NOT NULL, state TEXT NOT NULL, reason TEXT,
            started_at REAL NOT NULL, ended_at REAL,
            iae_mm_s REAL NOT NULL DEFAULT 0, ise_mm2_s REAL NOT NULL DEFAULT 0,
            max_error_mm REAL NOT NULL DEFAULT 0, rms_error_mm REAL NOT NULL DEFAULT 0,
            duration_s REAL NOT NULL DEFAULT 0, calibration TEXT NOT NULL,
            samples_lost INTEGER NOT NULL DEFAULT 0, degraded INTEGER NOT NULL DEFAULT 0,
            final_error_mm REAL, settled TEXT);
         INSERT INTO runs SELECT * FROM runs_v6;
         DROP TABLE runs_v6;
         ALTER TABLE calibrations RENAME TO calibrations_v6;
         CREATE TABLE calibrations (
            id INTEGER PRIMARY KEY AUTOINCREMENT, name TEXT NOT NULL, created_at REAL NOT NULL,
            json TEXT NOT NULL, active INTEGER NOT NULL DEFAULT 0);
         INSERT INTO calibrations SELECT * FROM calibrations_v6;
         DROP TABLE calibrations_v6;",
    ),
    // 8: paths that turn the robot and smooth curves: a path keeps its
    // waypoints in `points` and how to build it (smoothing, heading) in
    // `shape`; runs score the heading, ticks carry its reference.
    M::up(
        "ALTER TABLE paths ADD COLUMN shape TEXT;
         ALTER TABLE runs ADD COLUMN heading_iae_deg_s REAL NOT NULL DEFAULT 0;
         ALTER TABLE runs ADD COLUMN heading_max_error_deg REAL NOT NULL DEFAULT 0;
         ALTER TABLE telemetry ADD COLUMN ref_heading_deg REAL;
         ALTER TABLE telemetry ADD COLUMN heading_error_deg REAL;",
    ),
    // 9: driving by hand: a tick carries the teleop command and what the
    // mice measured; a go-to's path is kept (its run replays from it) but
    // not listed with the user's paths.
    M::up(
        "ALTER TABLE telemetry ADD COLUMN cmd_vx_mm_s REAL;
         ALTER TABLE telemetry ADD COLUMN cmd_vy_mm_s REAL;
         ALTER TABLE telemetry ADD COLUMN cmd_omega_deg_s REAL;
         ALTER TABLE telemetry ADD COLUMN meas_vx_mm_s REAL;
         ALTER TABLE telemetry ADD COLUMN meas_vy_mm_s REAL;
         ALTER TABLE telemetry ADD COLUMN meas_omega_deg_s REAL;
         ALTER TABLE telemetry ADD COLUMN teleop_lease_until_s REAL;
         ALTER TABLE paths ADD COLUMN purpose TEXT;",
    ),
    // 10: the shadow twin: a tick carries the model's prediction and its
    // error; a run keeps the largest, the last and the warning.
    M::up(
        "ALTER TABLE telemetry ADD COLUMN model_x_mm REAL;
         ALTER TABLE telemetry ADD COLUMN model_y_mm REAL;
         ALTER TABLE telemetry ADD COLUMN model_heading_deg REAL;
         ALTER TABLE telemetry ADD COLUMN model_error_mm REAL;
         ALTER TABLE runs ADD COLUMN model_error_max_mm REAL;
         ALTER TABLE runs ADD COLUMN model_error_end_mm REAL;
         ALTER TABLE runs ADD COLUMN model_error_median_mm REAL;
         ALTER TABLE runs ADD COLUMN model_warning TEXT;",
    ),
];

/// `ToSql`/`FromSql` for an enum stored as its API name.
macro_rules! stored_by_name {
    ($ty:ty, $what:literal) => {
        impl ToSql for $ty {
            fn to_sql(&self) -> rusqlite::Result<ToSqlOutput<'_>> {
                Ok(ToSqlOutput::from(self.name()))
            }
        }

        impl FromSql for $ty {
            fn column_result(v: ValueRef<'_>) -> FromSqlResult<Self> {
                let s = v.as_str()?;
                <$ty>::from_name(s).ok_or_else(|| {
                    FromSqlError::Other(format!("unknown {} `{s}` in the database", $what).into())
                })
            }
        }
    };
}

stored_by_name!(RunState, "run state");
stored_by_name!(ControllerKind, "controller");
stored_by_name!(ReferenceKind, "reference");
stored_by_name!(Settled, "settled");

#[cfg(test)]
mod tests {
    #[test]
    fn migrations_are_valid() {
        super::migrations().validate().unwrap();
    }
}
