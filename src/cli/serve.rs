//! `mwr serve`: the daemon.
//!
//! Its options are declared once, in [`ServeOptions`]: the flags (with
//! their defaults, shown by `--help`), the keys of a `--config` TOML file
//! (the same names, with underscores) and the defaults are the same
//! fields. A flag given on the command line (or `MWR_TOKEN`) wins over the
//! file, the file over the defaults.

use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::Context;
use clap::parser::ValueSource;
use clap::{ArgMatches, Args, FromArgMatches};
use mwr::daemon::{ServeConfig, prepare, serve};
use mwr::robot::RobotDescription;
use mwr::supervisor::{CONTROL_PERIOD_MS, STALE_AFTER_MS, SupervisorConfig};
use serde::{Deserialize, Serialize};

use super::bounds;
use super::sim::load_twin;
use mwr::sim::{TwinConfig, TwinPreset};

/// Where the HTTP API and the web UI listen unless told otherwise.
const DEFAULT_BIND: &str = "127.0.0.1:8080";
/// Where the Foxglove server listens unless told otherwise (Foxglove's own default port).
const DEFAULT_FOXGLOVE: &str = "127.0.0.1:8765";

/// Options of `mwr serve`. Every field is a flag (`--period-ms`) and a key
/// of the `--config` file (`period_ms`); the file may also give the robot
/// description inline, as a `[robot]` table.
#[derive(Debug, Clone, Args, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServeOptions {
    /// Serial device of the robot (e.g. /dev/ttyUSB0; `mwr ports` lists
    /// them); without it the embedded twin is started.
    #[arg(long)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    serial: Option<PathBuf>,
    /// Baud rate of the serial link.
    #[arg(long, default_value_t = firmware_proto::BAUD)]
    baud: u32,
    /// Where the HTTP API and the web UI listen (port 0: a free one, printed).
    #[arg(long, default_value = DEFAULT_BIND)]
    bind: SocketAddr,
    /// Bearer token every /api request must carry (reads too; required for
    /// a non-loopback --bind).
    #[arg(long, env = "MWR_TOKEN", hide_env_values = true)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    token: Option<String>,
    /// Data directory: the SQLite database and the run recordings.
    #[arg(long, default_value = "data")]
    data: PathBuf,
    /// Calibration file to load and make active.
    #[arg(long)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    calibration: Option<PathBuf>,
    /// Control period, ms (1..1000).
    #[arg(long, default_value_t = CONTROL_PERIOD_MS)]
    period_ms: f64,
    /// No sample from the robot for this long is a fault, ms (10..10000).
    #[arg(long, default_value_t = STALE_AFTER_MS)]
    stale_ms: f64,
    /// The robot's description (robot.toml); default ./robot.toml if there
    /// is one, else the paper's robot. In the --config file: a path, or the
    /// description itself as a `[robot]` table.
    #[arg(long, value_name = "FILE", value_parser = RobotSource::parse)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    robot: Option<RobotSource>,
    /// The embedded twin's plant (JSON: motors, mice, battery, faults).
    #[arg(long, value_name = "FILE", conflicts_with = "twin_from")]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    twin_config: Option<PathBuf>,
    /// Simulate *your* robot: a twin fitted from this calibration file's
    /// steps (curves, motor lag, dead time, pair imbalance), so gains can
    /// be tried on the twin before the floor.
    #[arg(long, value_name = "CALIBRATION", conflicts_with = "twin_preset")]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    twin_from: Option<PathBuf>,
    /// The embedded twin's base: `realistic` (motors that differ from their
    /// curves as real ones do) or `ideal` (exactly the paper's curves);
    /// --twin-config's fields are laid over it. [default: realistic]
    #[arg(long, value_enum)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    twin_preset: Option<TwinPreset>,
    /// How the embedded twin is really built, if not as --robot says (a
    /// robot.toml): to try a miswired robot.
    #[arg(long, value_name = "FILE")]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    twin_robot: Option<PathBuf>,
    /// Another name this daemon may be reached by (the Host header), e.g.
    /// `robot.local`; repeatable. Its address and localhost always work.
    #[arg(long = "allow-host", value_name = "NAME")]
    #[serde(default)]
    allow_hosts: Vec<String>,
    /// Another web origin whose pages may use the API, e.g.
    /// `http://dashboard.lan:3000`; repeatable.
    #[arg(long = "allow-origin", value_name = "ORIGIN")]
    #[serde(default)]
    allow_origins: Vec<String>,
    /// The Foxglove WebSocket server (loopback only: the protocol cannot
    /// carry the token); port 0 picks a free one, shown in /api/status.
    #[arg(long, value_name = "ADDR", default_value = DEFAULT_FOXGLOVE)]
    foxglove: SocketAddr,
    /// No Foxglove server.
    #[arg(long)]
    #[serde(default)]
    no_foxglove: bool,
    /// Let Foxglove clients drive the robot (a Twist topic, under the
    /// teleop deadman), set the run defaults (parameters) and call the
    /// e-stop, its clear and stop-run (services). Off by default: the
    /// Foxglove port carries no token.
    #[arg(long)]
    #[serde(default)]
    foxglove_control: bool,
    /// Be a VDA 5050 (2.0.0) vehicle on this MQTT broker, `mqtt://HOST:PORT`:
    /// orders and instant actions from a fleet's master control, state,
    /// visualization and factsheet to it. Off without it.
    #[arg(long, value_name = "URL")]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mqtt: Option<String>,
    /// The vehicle's manufacturer (the third topic level).
    #[arg(long, default_value = "mwr")]
    #[serde(default = "default_manufacturer")]
    vda_manufacturer: String,
    /// The vehicle's serial number (the fourth topic level); default: the
    /// robot's name from robot.toml, spaces and slashes made `-`.
    #[arg(long)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    vda_serial: Option<String>,
    /// The first topic level.
    #[arg(long, default_value = mwr::vda::INTERFACE)]
    #[serde(default = "default_interface")]
    vda_interface: String,
    /// The fleet's map the robot drives on (`mapId`).
    #[arg(long, default_value = "map")]
    #[serde(default = "default_map")]
    vda_map_id: String,
    /// Where the robot started (where dead reckoning's 0 is) in the
    /// fleet's map: `X_M,Y_M,THETA_DEG`, metres and degrees from map +x.
    /// The default puts the world's axes on the map's. `initPosition` moves it.
    #[arg(long, value_name = "X_M,Y_M,THETA_DEG", default_value = "0,0,90")]
    #[serde(default = "default_start")]
    vda_start: String,
    /// `state` at least this often, s (and on every event), 0.1..=30.
    #[arg(long, default_value_t = 30.0)]
    #[serde(default = "default_state_s")]
    vda_state_interval_s: f64,
    /// `visualization` this often, ms (15: every control tick), 15..=10000.
    #[arg(long, default_value_t = CONTROL_PERIOD_MS)]
    #[serde(default = "default_vis_ms")]
    vda_visualization_ms: f64,
    /// The battery voltage read as 0 % charge, mV.
    #[arg(long, default_value_t = 9600.0)]
    #[serde(default = "default_empty_mv")]
    vda_battery_empty_mv: f64,
    /// The battery voltage read as 100 % charge, mV.
    #[arg(long, default_value_t = 12600.0)]
    #[serde(default = "default_full_mv")]
    vda_battery_full_mv: f64,
    /// TOML file with any of the options above (flags given here win).
    #[arg(long, value_name = "FILE")]
    #[serde(skip)]
    config: Option<PathBuf>,
}

fn default_manufacturer() -> String {
    "mwr".into()
}
fn default_interface() -> String {
    mwr::vda::INTERFACE.into()
}
fn default_map() -> String {
    "map".into()
}
fn default_start() -> String {
    "0,0,90".into()
}
fn default_state_s() -> f64 {
    30.0
}
fn default_vis_ms() -> f64 {
    CONTROL_PERIOD_MS
}
fn default_empty_mv() -> f64 {
    9600.0
}
fn default_full_mv() -> f64 {
    12600.0
}

/// The robot description: a file, or (in a `--config` file) inline.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum RobotSource {
    /// A robot.toml.
    File(PathBuf),
    /// The `[robot]` table of the config file.
    Inline(Box<RobotDescription>),
}

impl RobotSource {
    fn parse(s: &str) -> Result<Self, std::convert::Infallible> {
        Ok(RobotSource::File(PathBuf::from(s)))
    }
}

/// A string is a file; a table is the description, whose own errors (an
/// unknown key, a bad value) are reported as they are.
impl<'de> Deserialize<'de> for RobotSource {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        match serde_json::Value::deserialize(d)? {
            serde_json::Value::String(p) => Ok(RobotSource::File(PathBuf::from(p))),
            v @ serde_json::Value::Object(_) => {
                serde_json::from_value(v).map(|r| RobotSource::Inline(Box::new(r))).map_err(D::Error::custom)
            }
            other => Err(D::Error::custom(format!("`robot` is a file name or a [robot] table, not {other}"))),
        }
    }
}

impl ServeOptions {
    /// The options as given: `matches` are the command line's (for which
    /// flags were given), laid over the `--config` file, laid over the
    /// defaults.
    pub fn layered(matches: &ArgMatches) -> anyhow::Result<Self> {
        let flags = ServeOptions::from_arg_matches(matches)?;
        let Some(path) = flags.config.clone() else { return Ok(flags) };
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let file: toml::Table =
            toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        let mut merged = match serde_json::to_value(&flags)? {
            serde_json::Value::Object(m) => m,
            _ => unreachable!("a struct serializes to an object"),
        };
        let given = |id: &str| {
            matches!(matches.value_source(id), Some(ValueSource::CommandLine | ValueSource::EnvVariable))
        };
        for (key, value) in file {
            if !given(&key) {
                merged.insert(key, serde_json::to_value(value)?);
            }
        }
        let mut options: ServeOptions = serde_json::from_value(serde_json::Value::Object(merged))
            .with_context(|| format!("{}", path.display()))?;
        options.config = Some(path);
        Ok(options)
    }

    /// The keys a `--config` file may hold (the README lists them).
    #[cfg(test)]
    fn keys() -> Vec<String> {
        let cmd = ServeOptions::augment_args(clap::Command::new("serve"));
        cmd.get_arguments().map(|a| a.get_id().to_string()).filter(|id| id != "config").collect()
    }
}

/// The VDA 5050 link, if `--mqtt` asks for one.
fn fleet_config(
    a: &ServeOptions,
    robot: &RobotDescription,
) -> anyhow::Result<Option<mwr::daemon::fleet::FleetConfig>> {
    use mwr::daemon::fleet::{Broker, FleetConfig};
    use mwr::vda::Identity;
    use mwr::vda::frame::{MapFrame, MapPose};
    let Some(url) = &a.mqtt else { return Ok(None) };
    let broker = Broker::parse(url).map_err(anyhow::Error::msg)?;
    let serial = a.vda_serial.clone().unwrap_or_else(|| Identity::serial_from_name(&robot.name));
    let identity = Identity::new(&a.vda_interface, &a.vda_manufacturer, &serial).map_err(|e| {
        anyhow::anyhow!("--vda-{}: {e}", if e.field == "serial" { "serial" } else { e.field })
    })?;
    let parts: Vec<f64> = a
        .vda_start
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .ok()
        .filter(|v: &Vec<f64>| v.len() == 3 && v.iter().all(|x| x.is_finite()))
        .ok_or_else(|| {
            anyhow::anyhow!("--vda-start {:?}: give X_M,Y_M,THETA_DEG, three numbers", a.vda_start)
        })?;
    if a.vda_map_id.is_empty() {
        anyhow::bail!("--vda-map-id: the map's id cannot be empty");
    }
    bounds::flag(bounds::VDA_STATE_S, a.vda_state_interval_s)?;
    bounds::flag(bounds::VDA_VISUALIZATION_MS, a.vda_visualization_ms)?;
    if !(a.vda_battery_empty_mv.is_finite()
        && a.vda_battery_full_mv.is_finite()
        && a.vda_battery_empty_mv < a.vda_battery_full_mv)
    {
        anyhow::bail!("--vda-battery-empty-mv must be below --vda-battery-full-mv");
    }
    Ok(Some(FleetConfig {
        broker,
        identity,
        frame: MapFrame {
            map_id: a.vda_map_id.clone(),
            origin: MapPose { x_m: parts[0], y_m: parts[1], theta_rad: parts[2].to_radians() },
        },
        state_interval_s: a.vda_state_interval_s,
        visualization_interval_s: a.vda_visualization_ms / 1e3,
        battery: mwr::vda::report::BatteryRange {
            empty_mv: a.vda_battery_empty_mv,
            full_mv: a.vda_battery_full_mv,
        },
    }))
}

fn resolve(a: ServeOptions) -> anyhow::Result<ServeConfig> {
    bounds::flag(bounds::PERIOD_MS, a.period_ms)?;
    bounds::flag(bounds::STALE_MS, a.stale_ms)?;
    bounds::flag(bounds::BAUD, a.baud as f64)?;
    let (flag, inline) = match a.robot.clone() {
        Some(RobotSource::File(p)) => (Some(p), None),
        Some(RobotSource::Inline(d)) => (None, Some(*d)),
        None => (None, None),
    };
    let (robot, source, robot_file) = super::robot::resolve(flag.as_ref(), inline)?;
    tracing::info!(robot = %robot.name, from = %source, "robot description");
    let fleet = fleet_config(&a, &robot)?;
    let mut twin = load_twin(a.twin_config.as_ref(), a.twin_preset)?;
    twin.robot = match a.twin_robot.as_ref() {
        Some(p) => super::robot::read(p)?,
        None => robot.clone(),
    };
    if let Some(p) = &a.twin_from {
        let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        let file = mwr::calibrate::file::CalibrationFile::from_json(&text)
            .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
        let fit = mwr::sim::fit::fit_plant(&file, &twin.robot)
            .with_context(|| format!("fitting a twin from {}", p.display()))?;
        tracing::info!(from = %p.display(), "{}", super::calibrate::plant_summary(&fit));
        twin = TwinConfig { seed: twin.seed, ..fit.twin };
    }
    Ok(ServeConfig {
        fleet,
        bind: a.bind,
        token: a.token.filter(|t| !t.is_empty()),
        data_dir: a.data,
        serial: a.serial,
        baud: a.baud,
        calibration: a.calibration,
        supervisor: SupervisorConfig {
            period_s: a.period_ms / 1e3,
            stale_after_s: a.stale_ms / 1e3,
            robot,
            ..SupervisorConfig::default()
        },
        twin,
        robot_file,
        foxglove: (!a.no_foxglove).then_some(a.foxglove),
        foxglove_control: a.foxglove_control,
        allowed: mwr::daemon::api::guard::Allowed { hosts: a.allow_hosts, origins: a.allow_origins },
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
pub fn run(args: ServeOptions) -> anyhow::Result<()> {
    let cfg = resolve(args)?;
    raise_file_limit();
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async move {
        // Everything that can refuse to start does so before "listening":
        // the data directory, the calibration, the Foxglove port, this port.
        let bind = cfg.bind;
        let prepared = prepare(cfg).await?;
        let listener = tokio::net::TcpListener::bind(bind).await.map_err(|e| {
            anyhow::anyhow!(
                "binding {bind}: {e}; is another mwr running? Pass --bind with another port \
                 (--bind 127.0.0.1:0 takes a free one)"
            )
        })?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    fn layered(args: &[&str]) -> anyhow::Result<ServeOptions> {
        let m = super::super::Cli::command().try_get_matches_from(args)?;
        let (_, sub) = m.subcommand().expect("serve");
        ServeOptions::layered(sub)
    }

    /// A config file under the system's temporary directory, removed on drop.
    struct TempToml(PathBuf);

    impl TempToml {
        fn new(text: &str) -> Self {
            let n = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
            let p = std::env::temp_dir().join(format!("mwr-serve-{}-{n}.toml", std::process::id()));
            std::fs::write(&p, text).unwrap();
            TempToml(p)
        }

        fn arg(&self) -> &str {
            self.0.to_str().unwrap()
        }
    }

    impl Drop for TempToml {
        fn drop(&mut self) {
            let _ = std::fs::remove_file(&self.0);
        }
    }

    #[test]
    fn flags_win_over_the_file_and_the_file_over_the_defaults() {
        let f = TempToml::new(
            "baud = 57600\nperiod_ms = 10.0\ntwin_from = \"cal.json\"\n[robot]\nname = \"mine\"\n",
        );
        let o = layered(&["mwr", "serve", "--config", f.arg(), "--baud", "9600"]).unwrap();
        assert_eq!(o.baud, 9600, "the flag wins");
        assert_eq!(o.period_ms, 10.0, "the file wins over the default");
        assert_eq!(o.stale_ms, STALE_AFTER_MS, "the default where neither says");
        assert_eq!(o.twin_from, Some(PathBuf::from("cal.json")));
        assert!(matches!(&o.robot, Some(RobotSource::Inline(d)) if d.name == "mine"), "{:?}", o.robot);
        let o = layered(&["mwr", "serve", "--config", f.arg(), "--robot", "r.toml"]).unwrap();
        assert!(matches!(&o.robot, Some(RobotSource::File(p)) if p == &PathBuf::from("r.toml")));
    }

    #[test]
    fn an_unknown_key_is_refused_by_name() {
        let f = TempToml::new("baudrate = 57600\n");
        let e = layered(&["mwr", "serve", "--config", f.arg()]).unwrap_err();
        assert!(format!("{e:#}").contains("unknown field `baudrate`"), "{e:#}");
    }

    #[test]
    fn help_shows_the_defaults() {
        let help = super::super::Cli::command().find_subcommand_mut("serve").unwrap().render_long_help();
        let help = help.to_string();
        for d in ["[default: 115200]", "[default: 127.0.0.1:8080]", "[default: data]", "[default: 15]"] {
            assert!(help.contains(d), "{d} missing from:\n{help}");
        }
    }

    /// The README's list of `--config` keys is every key, and only those.
    #[test]
    fn the_readme_lists_every_config_key() {
        let readme = include_str!("../../README.md");
        let line = readme.lines().find(|l| l.starts_with("Config keys:")).expect("a `Config keys:` line");
        let mut listed: Vec<String> = line.split('`').skip(1).step_by(2).map(str::to_string).collect();
        let mut keys = ServeOptions::keys();
        listed.sort();
        keys.sort();
        assert_eq!(listed, keys);
    }
}
