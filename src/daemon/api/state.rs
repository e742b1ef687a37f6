//! What every handler shares: the robot loop, storage, the defaults, the
//! guards and the jobs the API runs.

use std::sync::Arc;

use tokio::sync::RwLock;

use super::built_paths::BuiltPaths;
use super::error::{ApiError, ApiResult};
use super::guard::Guard;
use super::heavy::Heavy;
use super::tune_job::Tunes;
use crate::daemon::robot_loop::LoopHandle;
use crate::daemon::storage::Db;
use crate::sim::PtyTwin;

/// Shared by every handler.
pub struct AppState {
    /// The robot loop (`daemon::robot_loop`): the one thread that drives
    /// the supervisor.
    pub robot_loop: LoopHandle,
    /// Storage.
    pub db: Db,
    /// The embedded twin, when no serial port was given.
    pub twin: Option<Arc<PtyTwin>>,
    /// Bearer token required for mutating requests, if set.
    pub token: Option<String>,
    /// Defaults for new runs (`/api/config`).
    pub defaults: RwLock<crate::control::run::RunConfig>,
    /// Host, Origin and Content-Type checks.
    pub guard: Guard,
    /// Where a changed robot description is written, if anywhere.
    pub robot_file: Option<std::path::PathBuf>,
    /// Where the run recordings are.
    pub recordings: std::path::PathBuf,
    /// The Foxglove server's address for clients, and a link opening
    /// Foxglove on it, if it runs.
    pub foxglove_url: Option<(String, String)>,
    /// `/api/ws` clients connected now.
    pub ws_clients: Arc<std::sync::atomic::AtomicUsize>,
    /// Foxglove clients connected now.
    pub foxglove_clients: Arc<std::sync::atomic::AtomicUsize>,
    /// The gain search (`/api/tune`).
    pub tunes: Tunes,
    /// CPU-heavy request work, off the async workers.
    pub heavy: Heavy,
    /// Stored paths' answers, built once.
    pub built_paths: BuiltPaths,
    /// The VDA 5050 link (`--mqtt`): its status, and the fleet order being driven.
    pub fleet: Arc<crate::daemon::fleet::Door>,
}

/// Shared state as handlers receive it.
pub type Shared = Arc<AppState>;

impl AppState {
    /// Ok unless a fleet order is being driven: then the 409 that refuses
    /// a REST job, naming the order.
    pub fn fleet_free(&self) -> ApiResult<()> {
        match self.fleet.busy() {
            Some(why) => Err(ApiError::conflict(why)),
            None => Ok(()),
        }
    }

    /// Ok while writes to disk succeed; otherwise the 409 that refuses a
    /// write, naming the fault `/api/status` names.
    pub fn storage_writes(&self) -> ApiResult<()> {
        match self.db.write_fault() {
            Some(why) => Err(ApiError::conflict(format!(
                "storage: {why}: nothing can be stored until writes succeed again (free some space in the data directory)"
            ))),
            None => Ok(()),
        }
    }
}
