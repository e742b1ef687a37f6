//! What storage keeps and hands back: a stored run, path and calibration,
//! and how storage fails.

use serde::Serialize;
use utoipa::ToSchema;

use crate::control::controller::ControllerKind;
use crate::control::reference::ReferenceKind;
use crate::control::run::{RunConfig, RunState};

/// A storage failure.
#[derive(Debug, thiserror::Error)]
pub enum StorageError {
    /// SQLite said no.
    #[error("database: {0}")]
    Sql(#[from] rusqlite::Error),
    /// The schema could not be brought up to date.
    #[error("database schema: {0}")]
    Schema(String),
    /// No reader connection could be had (the pool timed out opening one).
    #[error("database connection: {0}")]
    Pool(String),
    /// The writer thread is gone (the daemon is shutting down).
    #[error("the storage thread has stopped")]
    Closed,
    /// Filesystem trouble.
    #[error("data directory: {0}")]
    Io(#[from] std::io::Error),
}

/// A stored run.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct RunRecord {
    /// Id.
    pub id: i64,
    /// Path run.
    pub path_id: i64,
    /// Controller.
    pub controller: ControllerKind,
    /// Reference.
    pub reference: ReferenceKind,
    /// Where it stands.
    pub state: RunState,
    /// Why it ended, if not completed.
    pub reason: Option<String>,
    /// Start, Unix seconds.
    pub started_at_unix_s: f64,
    /// End, Unix seconds.
    pub ended_at_unix_s: Option<f64>,
    /// Metrics (live while it runs, final after).
    pub metrics: crate::control::metrics::MetricsJson,
    /// Calibration active during the run.
    pub calibration: String,
    /// The full run configuration.
    pub config: RunConfig,
    /// Samples lost on the link during the run (their motion is bridged).
    pub samples_lost: u64,
    /// Localization was degraded at some point of the run.
    pub degraded: bool,
    /// The shadow twin's warning (the model error passed its limit).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_warning: Option<String>,
}

/// A stored path.
#[derive(Debug, Clone, Serialize, ToSchema)]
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
    pub preset: Option<crate::control::path::Preset>,
    /// A curve through the points (centripetal Catmull-Rom), not straight segments.
    pub smooth: bool,
    /// Where the robot faces along it.
    pub heading: crate::control::route::HeadingSpec,
    /// Vertices `[x_mm, y_mm]` (only when asked for one path): the
    /// waypoints of a smooth path, the polyline otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub points: Option<Vec<[f64; 2]>>,
    /// What the robot follows (only when asked for one path): the sampled
    /// curve of a smooth path, the polyline otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub curve: Option<Vec<[f64; 2]>>,
    /// What a run with `reference: auto` (the default) drives it with, and why.
    pub auto_reference: crate::control::reference::AutoReference,
    /// The heading reference `[x_mm, y_mm, heading_deg]` every 25 mm (only
    /// when asked for one path; empty for `hold`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub heading_marks: Option<Vec<[f64; 3]>>,
}

/// A stored calibration.
#[derive(Debug, Clone, Serialize, ToSchema)]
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
