//! `mwr serve`: the daemon.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use mwr::daemon::{ServeConfig, prepare, serve};
use mwr::robot::RobotDescription;
use mwr::supervisor::SupervisorConfig;
use serde::Deserialize;

use super::sim::load_twin;
use mwr::sim::{TwinConfig, TwinPreset};

/// Arguments of `mwr serve`; any of them may also come from `--config FILE` (TOML).
#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// Serial device of the robot (e.g. /dev/ttyUSB0); without it the embedded twin is started.
    #[arg(long)]
    serial: Option<PathBuf>,
    /// Baud rate.
    #[arg(long)]
    baud: Option<u32>,
    /// Listen address.
    #[arg(long)]
    bind: Option<SocketAddr>,
    /// Bearer token for mutating requests (required for a non-loopback bind).
    #[arg(long, env = "MWR_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// Data directory (SQLite database).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Calibration file to load and make active.
    #[arg(long)]
    calibration: Option<PathBuf>,
    /// Control period, ms.
    #[arg(long)]
    period_ms: Option<f64>,
    /// No sample for this long is a fault, ms.
    #[arg(long)]
    stale_ms: Option<f64>,
    /// The robot's description (robot.toml); default: a `[robot]` table of
    /// --config, else ./robot.toml, else the paper's robot.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// The embedded twin's plant (JSON: motors, mice, battery, faults).
    #[arg(long)]
    twin_config: Option<PathBuf>,
    /// Simulate *your* robot: a twin fitted from this calibration file's
    /// steps (curves, motor lag, dead time, pair imbalance), so gains can
    /// be tried on the twin before the floor.
    #[arg(long, conflicts_with_all = ["twin_config", "twin_preset"])]
    twin_from: Option<PathBuf>,
    /// The embedded twin's base: `realistic` (default: motors that differ
    /// from their curves as real ones do) or `ideal` (exactly the paper's
    /// curves); --twin-config's fields are laid over it.
    #[arg(long, value_enum)]
    twin_preset: Option<TwinPreset>,
    /// How the embedded twin is really built, if not as --robot says (a
    /// robot.toml): to try a miswired robot.
    #[arg(long)]
    twin_robot: Option<PathBuf>,
    /// Another name this daemon may be reached by (the Host header), e.g.
    /// `robot.local`; repeatable. Its address and localhost always work.
    #[arg(long = "allow-host", value_name = "NAME")]
    allow_hosts: Vec<String>,
    /// Another web origin whose pages may use the API, e.g.
    /// `http://dashboard.lan:3000`; repeatable.
    #[arg(long = "allow-origin", value_name = "ORIGIN")]
    allow_origins: Vec<String>,
    /// The Foxglove WebSocket server (loopback only: the protocol cannot
    /// carry the token); port 0 picks a free one, shown in /api/status.
    #[arg(long, value_name = "ADDR")]
    foxglove: Option<SocketAddr>,
    /// No Foxglove server.
    #[arg(long, conflicts_with = "foxglove")]
    no_foxglove: bool,
    /// TOML file with any of the options above (command-line flags win).
    #[arg(long)]
    config: Option<PathBuf>,
}

/// The TOML file: the same names as the flags, with underscores.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileConfig {
    serial: Option<PathBuf>,
    baud: Option<u32>,
    bind: Option<SocketAddr>,
    token: Option<String>,
    data: Option<PathBuf>,
    calibration: Option<PathBuf>,
    period_ms: Option<f64>,
    stale_ms: Option<f64>,
    twin_config: Option<PathBuf>,
    twin_preset: Option<TwinPreset>,
    twin_robot: Option<PathBuf>,
    robot: Option<RobotDescription>,
    #[serde(default)]
    allow_hosts: Vec<String>,
    #[serde(default)]
    allow_origins: Vec<String>,
    foxglove: Option<SocketAddr>,
    #[serde(default)]
    no_foxglove: bool,
}

/// Where the Foxglove server listens unless told otherwise (Foxglove's own default port).
const FOXGLOVE_DEFAULT: &str = "127.0.0.1:8765";

fn resolve(a: ServeArgs) -> anyhow::Result<ServeConfig> {
    let f: FileConfig = match &a.config {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            toml::from_str(&text).with_context(|| format!("parsing {}", p.display()))?
        }
        None => FileConfig::default(),
    };
    let period_ms = a.period_ms.or(f.period_ms).unwrap_or(15.0);
    anyhow::ensure!(
        period_ms.is_finite() && (1.0..=1000.0).contains(&period_ms),
        "--period-ms must be in 1..1000"
    );
    let stale_ms = a.stale_ms.or(f.stale_ms).unwrap_or(50.0);
    anyhow::ensure!(
        stale_ms.is_finite() && (10.0..=10_000.0).contains(&stale_ms),
        "--stale-ms must be in 10..10000"
    );
    let baud = a.baud.or(f.baud).unwrap_or(115_200);
    anyhow::ensure!(baud >= 1200, "--baud must be at least 1200");
    let (robot, source, robot_file) = super::robot::resolve(a.robot.as_ref(), f.robot)?;
    tracing::info!(robot = %robot.name, from = %source, "robot description");
    let mut twin =
        load_twin(a.twin_config.as_ref().or(f.twin_config.as_ref()), a.twin_preset.or(f.twin_preset))?;
    twin.robot = match a.twin_robot.as_ref().or(f.twin_robot.as_ref()) {
        Some(p) => super::robot::read(p)?,
        None => robot.clone(),
    };
    if let Some(p) = &a.twin_from {
        let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        let file = mwr::calibrate::file::CalibrationFile::from_json(&text)
            .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
        let fit = mwr::calibrate::plant_fit::fit_plant(&file, &twin.robot)
            .with_context(|| format!("fitting a twin from {}", p.display()))?;
        tracing::info!(from = %p.display(), "{}", super::calibrate::plant_summary(&fit));
        twin = TwinConfig { seed: twin.seed, ..fit.twin };
    }
    Ok(ServeConfig {
        bind: a.bind.or(f.bind).unwrap_or_else(|| "127.0.0.1:8080".parse().expect("literal")),
        token: a.token.or(f.token).filter(|t| !t.is_empty()),
        data_dir: a.data.or(f.data).unwrap_or_else(|| PathBuf::from("data")),
        serial: a.serial.or(f.serial),
        baud,
        period: Duration::from_secs_f64(period_ms / 1e3),
        calibration: a.calibration.or(f.calibration),
        supervisor: SupervisorConfig {
            period_s: period_ms / 1e3,
            stale_after_s: stale_ms / 1e3,
            robot,
            ..SupervisorConfig::default()
        },
        twin,
        robot_file,
        foxglove: match (a.no_foxglove || (f.no_foxglove && a.foxglove.is_none()), a.foxglove.or(f.foxglove))
        {
            (true, _) => None,
            (false, Some(addr)) => Some(addr),
            (false, None) => Some(FOXGLOVE_DEFAULT.parse().expect("literal")),
        },
        allowed: mwr::daemon::api::guard::Allowed {
            hosts: a.allow_hosts.into_iter().chain(f.allow_hosts).collect(),
            origins: a.allow_origins.into_iter().chain(f.allow_origins).collect(),
        },
    })
}

/// Lifts the open-file limit to its hard maximum: every connection is a
/// descriptor, and the default soft limit (often 1024) is a ceiling a busy
/// dashboard or a hostile client reaches.
fn raise_file_limit() {
    use nix::sys::resource::{Resource, getrlimit, setrlimit};
    if let Ok((soft, hard)) = getrlimit(Resource::RLIMIT_NOFILE)
        && soft < hard
    {
        let _ = setrlimit(Resource::RLIMIT_NOFILE, hard, hard);
    }
}

/// Runs the daemon until SIGINT or SIGTERM.
pub fn run(args: ServeArgs) -> anyhow::Result<()> {
    let cfg = resolve(args)?;
    raise_file_limit();
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async move {
        // Everything that can refuse to start does so before "listening".
        let bind = cfg.bind;
        let prepared = prepare(cfg).await?;
        let listener =
            tokio::net::TcpListener::bind(bind).await.with_context(|| format!("binding {bind}"))?;
        println!("mwr listening on http://{}/", listener.local_addr()?);
        serve(prepared, listener, shutdown_signal()).await?;
        anyhow::Ok(())
    })
}

async fn shutdown_signal() {
    use tokio::signal::unix::{SignalKind, signal};
    let mut term = signal(SignalKind::terminate()).expect("SIGTERM handler");
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term.recv() => {}
    }
}
