//! The daemon's control loop without its HTTP side, for subcommands that
//! drive a robot in real time (`mwr calibrate --serial|--pty`, `mwr
//! doctor`): the same supervisor, serial code and storage as `mwr serve`.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use mwr::control::linearizer::Linearizer;
use mwr::daemon::port::explain_open_error;
use mwr::daemon::robot_loop::{self, LoopConfig, LoopHandle};
use mwr::daemon::storage::Db;
use mwr::robot::RobotDescription;
use mwr::sim::{PtyTwin, TwinConfig};
use mwr::supervisor::{Command, SupervisorConfig};
use mwr::telemetry::LinkPhase;
use tokio_serial::SerialPortBuilderExt;

/// A running loop on a robot (a serial port, or the twin behind a pty).
pub struct Live {
    /// The loop.
    pub handle: LoopHandle,
    /// The port it drives.
    pub port: PathBuf,
    /// The twin, when there is no serial port.
    pub twin: Option<Arc<PtyTwin>>,
    /// Storage (a scratch directory, removed on drop).
    pub db: Db,
    thread: Option<std::thread::JoinHandle<()>>,
    data: PathBuf,
}

impl Live {
    /// Opens `serial` (checking first that it opens, in words a user can act
    /// on) or, without it, starts the twin `twin` behind a pty; then starts
    /// the loop with `robot` and `linearizer`; no sample for `stale_ms` is
    /// a link fault.
    pub fn start(
        serial: Option<&Path>,
        baud: u32,
        stale_ms: f64,
        twin: TwinConfig,
        robot: RobotDescription,
        linearizer: (String, Linearizer),
        tag: &str,
    ) -> anyhow::Result<Live> {
        if let Some(p) = serial {
            // The loop retries a port that will not open; say why once, now.
            tokio_serial::new(p.to_string_lossy(), baud)
                .open_native_async()
                .map_err(|e| anyhow::anyhow!("{}", explain_open_error(p, &e)))?;
        }
        let data = std::env::temp_dir().join(format!("mwr-{tag}-{}", std::process::id()));
        let (db, _) = Db::open(&data)?;
        let (port, twin, driver) = match serial {
            Some(p) => (p.to_path_buf(), None, None),
            None => {
                let (t, d) = PtyTwin::open(twin).context("opening a pty for the twin")?;
                let stop = t.stop_flag();
                (t.path().to_path_buf(), Some(Arc::new(t)), Some((d, stop)))
            }
        };
        let cfg = LoopConfig {
            serial_path: port.clone(),
            baud,
            supervisor: SupervisorConfig {
                robot,
                stale_after_s: stale_ms / 1e3,
                ..SupervisorConfig::default()
            },
            linearizer,
            first_run_id: 1,
        };
        let (handle, thread) = robot_loop::spawn(cfg, db.clone(), driver, None)?;
        Ok(Live { handle, port, twin, db, thread: Some(thread), data })
    }

    /// Waits for the handshake; on failure says what the link saw: nothing
    /// at all, bytes that are not frames (the baud rate), or another
    /// protocol version.
    pub async fn wait_ready(&self, within: Duration) -> anyhow::Result<()> {
        let mut status = self.handle.watch();
        let ready = tokio::time::timeout(
            within,
            status.wait_for(|s| s.status.link.state == LinkPhase::Ready || !s.alive),
        )
        .await
        .is_ok_and(|s| s.is_ok_and(|s| s.alive));
        if ready {
            return Ok(());
        }
        let s = self.handle.status();
        let p = self.port.display();
        let secs = within.as_secs_f64();
        let link = &s.status.link;
        anyhow::bail!(match (link.state, link.robot_protocol) {
            (LinkPhase::Mismatch, Some(v)) => format!(
                "{p}: protocol mismatch: the robot's firmware speaks version {v}, this mwr version {}: \
                 flash the firmware built from this release (firmware-proto/rp2040)",
                firmware_proto::PROTOCOL_VERSION
            ),
            _ if link.last_error.is_some() && link.bytes_in == 0 =>
                link.last_error.clone().unwrap_or_default(),
            _ if link.bytes_in == 0 => format!(
                "{p}: nothing received in {secs:.0} s: is the board powered and flashed with the mwr \
                 firmware? On a USB-serial adapter, are TX and RX crossed and the grounds joined?"
            ),
            _ if link.frames_ok == 0 => format!(
                "{p}: {} bytes arrived but none decodes as an mwr frame: the wrong baud rate (the \
                 firmware speaks {}; --baud) or another program on the board",
                link.bytes_in,
                firmware_proto::BAUD
            ),
            _ => format!("{p}: no handshake in {secs:.0} s ({} frames decoded)", link.frames_ok),
        })
    }

    /// Stops the loop (motors off) and waits for its thread.
    pub async fn shutdown(mut self) {
        let _ = self.handle.command(Command::Shutdown).await;
        if let Some(t) = self.thread.take() {
            let _ = tokio::task::spawn_blocking(move || t.join()).await;
        }
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.data);
    }
}
