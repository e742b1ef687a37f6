//! `mwr serve`: the daemon — the supervisor's I/O around it.
//!
//! - [`robot_loop`]: the 15 ms loop on its own thread: serial port, timerfd,
//!   supervisor, publishing.
//! - [`link`]: the serial port, reconnecting with backoff.
//! - [`ticker`]: the precise `timerfd` tick.
//! - [`loop_stats`]: loop period statistics.
//! - [`storage`]: SQLite on its own thread, versioned schema.
//! - [`api`]: HTTP + WebSocket (axum), OpenAPI generated from the handlers.
//! - [`fleet`]: the VDA 5050 vehicle on a fleet's MQTT broker (`--mqtt`).
//!
//! Without a serial port, the twin is started behind a pseudo-terminal in
//! this process and reached through the same serial code.

pub mod api;
pub mod fleet;
pub mod http;
pub mod loop_stats;
pub mod port;
pub mod robot_loop;
pub mod storage;
pub mod ticker;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use tokio::net::TcpListener;
use tokio::sync::RwLock;

use crate::calibrate::file::CalibrationFile;
use crate::control::linearizer::Linearizer;
use crate::control::run::RunConfig;
use crate::sim::{PtyTwin, TwinConfig};
use crate::supervisor::{Command, SupervisorConfig};
use robot_loop::LoopConfig;
use storage::{Db, StorageMsg};

/// Everything `mwr serve` is configured with.
#[derive(Debug, Clone)]
pub struct ServeConfig {
    /// Listen address.
    pub bind: SocketAddr,
    /// Bearer token for mutating requests.
    pub token: Option<String>,
    /// Data directory (SQLite).
    pub data_dir: PathBuf,
    /// Serial device; `None` starts the embedded twin.
    pub serial: Option<PathBuf>,
    /// Baud rate.
    pub baud: u32,
    /// Calibration file to load and activate at start.
    pub calibration: Option<PathBuf>,
    /// The embedded twin's configuration.
    pub twin: TwinConfig,
    /// The supervisor: staleness limit, geometry, localization.
    pub supervisor: SupervisorConfig,
    /// Other hosts and origins the API accepts.
    pub allowed: api::guard::Allowed,
    /// Where `PUT /api/robot` writes the description (`None`: it came from a
    /// config file's `[robot]` table and is changed only in memory).
    pub robot_file: Option<PathBuf>,
    /// The Foxglove WebSocket server's address (`None`: off).
    pub foxglove: Option<SocketAddr>,
    /// Foxglove clients may drive (teleop), set the run defaults and call
    /// the e-stop, its clear and stop-run (`--foxglove-control`).
    pub foxglove_control: bool,
    /// The VDA 5050 link to a fleet's broker (`None`: off).
    pub fleet: Option<fleet::FleetConfig>,
}

/// Where the run recordings are kept, under the data directory.
pub fn recordings_dir(data_dir: &std::path::Path) -> PathBuf {
    data_dir.join("recordings")
}

/// Why the daemon could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// Refusing an unauthenticated non-loopback bind.
    #[error(
        "refusing to listen on {0} without a token: pass --token or set MWR_TOKEN (or bind to 127.0.0.1)"
    )]
    NeedToken(SocketAddr),
    /// Storage.
    #[error(transparent)]
    Storage(#[from] storage::StorageError),
    /// The Foxglove server.
    #[error(transparent)]
    Foxglove(#[from] crate::dash::live::LiveError),
    /// Another daemon uses the data directory.
    #[error("{0}")]
    Locked(String),
    /// Another vehicle is online under this VDA 5050 identity.
    #[error("{0}")]
    FleetIdentity(String),
    /// The calibration file.
    #[error("calibration {0}: {1}")]
    Calibration(PathBuf, String),
    /// I/O (pty, threads, sockets).
    #[error("{0}: {1}")]
    Io(&'static str, std::io::Error),
}

impl ServeConfig {
    /// Refuses configurations that are unsafe to start: a non-loopback bind
    /// without a token.
    pub fn check(&self) -> Result<(), ServeError> {
        if !self.bind.ip().is_loopback() && self.token.is_none() {
            return Err(ServeError::NeedToken(self.bind));
        }
        if let Some(fx) = self.foxglove {
            crate::dash::live::check(fx)?;
        }
        Ok(())
    }
}

/// A daemon that has checked everything that can fail before it listens:
/// the configuration, the data directory's lock, the database, the
/// calibration.
pub struct Prepared {
    cfg: ServeConfig,
    _lock: storage::lock::DataLock,
    db: Db,
    linearizer: (String, Linearizer),
    defaults: RunConfig,
    foxglove: Option<crate::dash::live::LiveServer>,
    /// What Foxglove clients may ask of the robot, bound once the API exists.
    control: Arc<crate::dash::control::ControlDoor>,
}

/// Checks the configuration, takes the data directory and loads what the
/// daemon starts with; every refusal names its cause.
pub async fn prepare(cfg: ServeConfig) -> Result<Prepared, ServeError> {
    cfg.check()?;
    let lock = storage::lock::DataLock::acquire(&cfg.data_dir).map_err(ServeError::Locked)?;
    if let Some(f) = &cfg.fleet {
        match fleet::link::identity_taken(&f.broker, &f.identity).await {
            Ok(Some(taken)) => return Err(ServeError::FleetIdentity(taken)),
            Ok(None) => {}
            Err(e) => {
                tracing::warn!(broker = %f.broker, error = %e, "VDA 5050: the broker cannot be reached yet; the link keeps trying")
            }
        }
    }
    let (db, interrupted) = Db::open(&cfg.data_dir)?;
    if interrupted > 0 {
        tracing::warn!(runs = interrupted, "found runs cut short by a crash; marked interrupted");
    }
    crate::dash::recorder::recover_all(&recordings_dir(&cfg.data_dir));
    let linearizer = initial_linearizer(&cfg, &db).await?;
    let defaults = match db.read(|c| storage::setting(c, "defaults")).await? {
        Some(json) => serde_json::from_str(&json).unwrap_or_else(|e| {
            tracing::warn!("the stored run defaults are unreadable ({e}); using the built-in defaults");
            RunConfig::default()
        }),
        None => RunConfig::default(),
    };
    // Bound here, not in `serve`: a taken port refuses the start before
    // `mwr listening …` is printed.
    let control = crate::dash::control::ControlDoor::new(cfg.foxglove_control);
    let foxglove = match cfg.foxglove {
        Some(addr) => {
            let policy =
                crate::dash::front::DoorPolicy { allowed: cfg.allowed.clone(), token: cfg.token.clone() };
            Some(crate::dash::live::LiveServer::start(addr, "mwr", policy, Some(control.clone())).await?)
        }
        None => None,
    };
    Ok(Prepared { cfg, _lock: lock, db, linearizer, defaults, foxglove, control })
}

/// The serial port to drive: `--serial`, or the embedded twin's pty (with
/// the twin and its driver).
#[allow(clippy::type_complexity)]
fn robot_port(
    cfg: &ServeConfig,
) -> Result<
    (
        std::path::PathBuf,
        Option<Arc<PtyTwin>>,
        Option<(crate::sim::TwinDriver, Arc<std::sync::atomic::AtomicBool>)>,
    ),
    ServeError,
> {
    Ok(match &cfg.serial {
        Some(p) => (p.clone(), None, None),
        None => {
            let (twin, driver) =
                PtyTwin::open(cfg.twin.clone()).map_err(|e| ServeError::Io("starting the twin", e))?;
            tracing::info!(pty = %twin.path().display(), "no --serial: embedded twin started");
            let stop = twin.stop_flag();
            (twin.path().to_path_buf(), Some(Arc::new(twin)), Some((driver, stop)))
        }
    })
}

/// The shadow twin of the stored active calibration, fitted off the loop
/// and handed to it (none for the paper's curves or a file without traces).
async fn shadow_of_the_active_calibration(
    db: &crate::daemon::storage::Db,
    robot_loop: &robot_loop::LoopHandle,
) {
    let robot = robot_loop.status().robot.clone();
    let Ok(Some((_, json))) = db.read(|c| storage::calibration_json(c, None)).await else { return };
    let Ok(file) = crate::calibrate::file::CalibrationFile::from_json(&json) else { return };
    let model = tokio::task::spawn_blocking(move || crate::sim::shadow::ShadowTwin::fitted(&file, &robot))
        .await
        .ok()
        .flatten();
    if model.is_some() {
        let _ = robot_loop.command(Command::SetModel(model)).await;
    }
}

/// Runs the daemon on `listener` until `shutdown` resolves; then stops the
/// robot (waiting for its confirmation), drains HTTP (bounded), flushes
/// storage and returns.
pub async fn serve(
    prepared: Prepared,
    listener: TcpListener,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    let Prepared { cfg, _lock, db, linearizer, defaults, foxglove, control } = prepared;
    let cfg = ServeConfig { bind: listener.local_addr().map_err(|e| ServeError::Io("listener", e))?, ..cfg };

    let (serial, twin, driver) = robot_port(&cfg)?;
    let loop_cfg = LoopConfig {
        serial_path: serial,
        baud: cfg.baud,
        supervisor: SupervisorConfig { record_samples: true, ..cfg.supervisor.clone() },
        linearizer,
        first_run_id: db.read(storage::next_run_id).await.map_err(ServeError::Storage)?,
    };
    let (recorder, recorder_thread) = crate::dash::recorder::spawn(recordings_dir(&cfg.data_dir))
        .map_err(|e| ServeError::Io("recorder thread", e))?;
    let (robot_loop, thread) = robot_loop::spawn(loop_cfg, db.clone(), driver, Some(recorder))
        .map_err(|e| ServeError::Io("robot loop thread", e))?;
    shadow_of_the_active_calibration(&db, &robot_loop).await;
    let (foxglove_stop, foxglove_stopped) = tokio::sync::oneshot::channel::<()>();
    let mut foxglove_url = None;
    let foxglove_clients = foxglove.as_ref().map_or_else(Default::default, |s| s.clients.clone());
    let foxglove = match foxglove {
        Some(server) => {
            let url = format!("ws://{}:{}", server.ip(), server.port());
            tracing::info!(
                "Foxglove: open {url} in the Foxglove app or Lichtblick (1.21 or later; earlier ones connect under \
                 the protocol's old name), layout dashboards/mwr.foxglove-layout.json"
            );
            foxglove_url = Some((url, server.app_url()));
            let (telemetry, status) = (robot_loop.telemetry.subscribe(), robot_loop.watch());
            Some(tokio::spawn(async move {
                let stopped = async { drop(foxglove_stopped.await) };
                if let Err(e) = crate::dash::live::publish(server, telemetry, status, stopped).await {
                    tracing::warn!(error = %e, "the Foxglove publisher stopped");
                }
            }))
        }
        None => None,
    };
    let state = Arc::new(api::AppState {
        robot_loop: robot_loop.clone(),
        db: db.clone(),
        twin,
        token: cfg.token.clone(),
        defaults: RwLock::new(defaults),
        guard: api::guard::Guard::new(cfg.bind, cfg.allowed.clone()),
        robot_file: cfg.robot_file.clone(),
        recordings: recordings_dir(&cfg.data_dir),
        foxglove_url,
        ws_clients: Default::default(),
        foxglove_clients,
        tunes: Default::default(),
        heavy: Default::default(),
        built_paths: Default::default(),
        fleet: Arc::new(fleet::Door::off()),
    });
    let fleet = cfg.fleet.clone().map(|f| start_fleet(f, state.clone()));
    control.bind(api::remote_control(state.clone()));
    if cfg.foxglove_control && cfg.foxglove.is_some() {
        tracing::warn!(
            "--foxglove-control: any client that reaches the Foxglove port can drive the robot, change the run \
             defaults and clear the e-stop (the port is loopback only and carries no token)"
        );
    }
    let app = api::router(state.clone());
    tracing::info!(addr = %cfg.bind, "listening: web UI at http://{}/", cfg.bind);
    // First the robot stops (and confirms it), then HTTP drains, bounded.
    let stop_robot = async move {
        shutdown.await;
        tracing::info!("shutting down: stopping the robot");
        let _ = robot_loop.command(Command::Shutdown).await;
    };
    let result = http::serve(listener, app, stop_robot, http::HttpLimits::default())
        .await
        .map_err(|e| ServeError::Io("http server", e));
    // The loop has confirmed the stop (or timed out); make sure it is gone,
    // then finish the recording and flush.
    let _ = foxglove_stop.send(());
    if let Some(f) = foxglove {
        let _ = f.await;
    }
    if let Some((stop, driver, link)) = fleet {
        // The driver says OFFLINE and disconnects; the link sends it.
        let _ = stop.send(true);
        let _ = tokio::time::timeout(std::time::Duration::from_secs(2), driver).await;
        let _ = tokio::time::timeout(std::time::Duration::from_secs(2), link).await;
    }
    let _ = tokio::task::spawn_blocking(move || {
        let _ = thread.join();
        let _ = recorder_thread.join();
    })
    .await;
    db.flush().await;
    drop(state);
    tracing::info!("stopped");
    result
}

/// Starts the VDA 5050 link and driver; returns their stop and handles.
fn start_fleet(
    f: fleet::FleetConfig,
    state: Arc<api::AppState>,
) -> (tokio::sync::watch::Sender<bool>, tokio::task::JoinHandle<()>, tokio::task::JoinHandle<()>) {
    let door = state.fleet.clone();
    door.update(|s| {
        s.state = "connecting";
        s.broker = Some(f.broker.to_string());
        s.topic = Some(f.identity.shown());
    });
    tracing::info!(broker = %f.broker, topic = %f.identity.shown(), "VDA 5050: connecting");
    let (stop, stopped) = tokio::sync::watch::channel(false);
    let (client, events) = fleet::link::client(&f.broker, &f.identity);
    let (to_driver, inbound) = tokio::sync::mpsc::channel(64);
    let (never_tx, never) = tokio::sync::watch::channel(false);
    let link = tokio::spawn({
        let (client, identity, door) = (client.clone(), f.identity.clone(), door.clone());
        async move {
            // Stopped by the driver's disconnect (or the timeout above), not the flag.
            fleet::link::run(client, events, identity, door, to_driver, never).await;
            drop(never_tx);
        }
    });
    let driver = tokio::spawn(fleet::driver::run(state, f, client, door, inbound, stopped));
    (stop, driver, link)
}

async fn initial_linearizer(cfg: &ServeConfig, db: &Db) -> Result<(String, Linearizer), ServeError> {
    if let Some(p) = &cfg.calibration {
        let text =
            std::fs::read_to_string(p).map_err(|e| ServeError::Calibration(p.clone(), e.to_string()))?;
        let file = CalibrationFile::from_json(&text)
            .map_err(|e| ServeError::Calibration(p.clone(), e.to_string()))?;
        let lin = file.linearizer().map_err(|e| ServeError::Calibration(p.clone(), e.to_string()))?;
        let name = if file.name.is_empty() { p.display().to_string() } else { file.name.clone() };
        let json = serde_json::to_string(&file).unwrap_or_default();
        let _ = db
            .ask(|reply| StorageMsg::SaveCalibration { name: name.clone(), json, activate: true, reply })
            .await?;
        return Ok((name, lin));
    }
    if let Some((_, json)) = db.read(|c| storage::calibration_json(c, None)).await? {
        if let Ok(file) = CalibrationFile::from_json(&json)
            && let Ok(lin) = file.linearizer()
        {
            return Ok((file.name, lin));
        }
        tracing::warn!("the stored active calibration is unusable; using the paper's coefficients");
    }
    Ok(("paper eqs. 9-12".into(), Linearizer::paper()))
}
