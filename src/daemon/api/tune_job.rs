//! The daemon's one tune: where it stands, and the flag that stops it.

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use serde::Serialize;
use utoipa::ToSchema;

use crate::control::controller::ControllerKind;
use crate::tune::{TuneProgress, TuneResult};

/// Where a tune stands.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum TuneState {
    /// Searching.
    Running,
    /// Finished.
    Done,
    /// Stopped by `POST /api/tune/stop`; the result is the best so far.
    Stopped,
    /// Could not run (`error` says why).
    Failed,
}

/// A tune and how far it has come.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct TuneJob {
    /// Counts up from 1 for each tune since the daemon started.
    pub id: u64,
    /// Where it stands.
    pub state: TuneState,
    /// The controller being tuned.
    pub controller: ControllerKind,
    /// The twin it runs on.
    pub tuned_on: String,
    /// Progress.
    pub progress: TuneProgress,
    /// The result, once done or stopped.
    pub result: Option<TuneResult>,
    /// Why it failed.
    pub error: Option<String>,
    /// The stored calibration the result is kept with (`null`: none, the
    /// embedded twin was tuned on).
    pub calibration_id: Option<i64>,
    /// Whether the tuned gains became the defaults for new runs.
    pub applied: bool,
    /// Wall time so far, s.
    pub wall_s: f64,
}

/// `GET /api/tune`.
#[derive(Debug, Serialize, ToSchema)]
pub struct TuneJobState {
    /// The current or last tune; `null` when none has run since the daemon started.
    pub job: Option<TuneJob>,
}

/// The daemon's one tune.
#[derive(Default)]
pub struct Tunes {
    job: Mutex<Option<TuneJob>>,
    pub(super) stop: Arc<AtomicBool>,
}

impl Tunes {
    pub(super) fn with<R>(&self, f: impl FnOnce(&mut Option<TuneJob>) -> R) -> R {
        match self.job.lock() {
            Ok(mut g) => f(&mut g),
            Err(p) => f(&mut p.into_inner()),
        }
    }
}
