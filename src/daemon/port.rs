//! The serial port: opening, reconnecting with backoff, non-blocking writes.
//!
//! The same code talks to a USB serial adapter and to the embedded twin's
//! pseudo-terminal. Writes never wait: a command that the port cannot take
//! right now is dropped and counted — the next tick sends a fresher one, and
//! the MCU's watchdog covers a silence.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::status::PortStatus;
use tokio::io::AsyncReadExt;
use tokio_serial::{SerialPort, SerialPortBuilderExt, SerialStream};

const BACKOFF_MIN: Duration = Duration::from_millis(100);
const BACKOFF_MAX: Duration = Duration::from_secs(2);

/// The serial port and its counters.
pub struct Port {
    path: PathBuf,
    baud: u32,
    port: Option<SerialStream>,
    backoff: Duration,
    next_attempt: Instant,
    /// Reopens after the first successful open.
    pub reopens: u64,
    /// Bytes read.
    pub bytes_in: u64,
    /// Bytes written.
    pub bytes_out: u64,
    /// Writes dropped because the port was busy.
    pub writes_dropped: u64,
    /// The last open error, for the status page.
    pub last_error: Option<String>,
    opened_once: bool,
}

impl Port {
    /// A link to `path`, not yet open.
    pub fn new(path: &Path, baud: u32) -> Self {
        Self {
            path: path.to_path_buf(),
            baud,
            port: None,
            backoff: BACKOFF_MIN,
            next_attempt: Instant::now(),
            reopens: 0,
            bytes_in: 0,
            bytes_out: 0,
            writes_dropped: 0,
            last_error: None,
            opened_once: false,
        }
    }

    /// The device path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether a port is open.
    pub fn is_open(&self) -> bool {
        self.port.is_some()
    }

    /// Opens the port if it is closed and the backoff has elapsed; returns
    /// `true` when it was just opened.
    pub fn try_open(&mut self, now: Instant) -> bool {
        if self.port.is_some() || now < self.next_attempt {
            return false;
        }
        match tokio_serial::new(self.path.to_string_lossy(), self.baud).open_native_async() {
            Ok(port) => {
                // Whatever queued up while nobody listened is stale.
                let _ = port.clear(tokio_serial::ClearBuffer::Input);
                self.port = Some(port);
                self.backoff = BACKOFF_MIN;
                self.last_error = None;
                if self.opened_once {
                    self.reopens += 1;
                }
                self.opened_once = true;
                true
            }
            Err(e) => {
                self.last_error = Some(explain_open_error(&self.path, &e));
                self.next_attempt = now + self.backoff;
                self.backoff = (self.backoff * 2).min(BACKOFF_MAX);
                false
            }
        }
    }

    /// Closes the port after an error; the next open waits for the backoff.
    pub fn close(&mut self, why: String, now: Instant) {
        // The supervisor logs the loss (once, with its cause).
        self.port = None;
        self.last_error = Some(why);
        self.next_attempt = now + self.backoff;
        self.backoff = (self.backoff * 2).min(BACKOFF_MAX);
    }

    /// Reads what is available (waits while the port is closed: use in `select!`).
    pub async fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self.port.as_mut() {
            Some(p) => {
                let n = p.read(buf).await?;
                self.bytes_in += n as u64;
                Ok(n)
            }
            None => std::future::pending().await,
        }
    }

    /// Writes `bytes` if the port takes them right now; otherwise drops them.
    /// Returns an error only when the port itself failed.
    ///
    /// A non-blocking write straight to the port (`try_write`), not tokio's
    /// writer: the loop never waits for writability, and tokio's writer
    /// would report a fresh port as not yet writable and drop the first
    /// frame (the handshake) for nothing.
    pub fn write_now(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        let Some(p) = self.port.as_mut() else { return Ok(()) };
        let mut rest = bytes;
        while !rest.is_empty() {
            match p.try_write(rest) {
                Ok(0) => {
                    return Err(std::io::Error::new(std::io::ErrorKind::WriteZero, "the port took nothing"));
                }
                Ok(n) => {
                    self.bytes_out += n as u64;
                    rest = &rest[n..];
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    self.writes_dropped += 1;
                    return Ok(());
                }
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// The counters, for the status.
    pub fn counters(&self) -> PortStatus {
        PortStatus {
            port: self.path.display().to_string(),
            bytes_in: self.bytes_in,
            bytes_out: self.bytes_out,
            reopens: self.reopens,
            writes_dropped: self.writes_dropped,
            last_error: self.last_error.clone(),
        }
    }
}

/// Why a port would not open, in the words a user needs: what to do about
/// the usual causes (no such device, not in the `dialout` group, another
/// program holding it).
pub fn explain_open_error(path: &Path, e: &tokio_serial::Error) -> String {
    use std::io::ErrorKind as Io;
    use tokio_serial::ErrorKind as K;
    let p = path.display();
    match e.kind {
        K::Io(Io::NotFound) => {
            format!("{p}: no such device: is the board plugged in? `mwr ports` lists the serial ports")
        }
        K::Io(Io::PermissionDenied) => format!(
            "{p}: permission denied: add yourself to the group that owns it (usually `dialout`: \
             sudo usermod -aG dialout $USER, then log out and in again)"
        ),
        K::NoDevice => format!(
            "{p}: the port is busy: another program has it open (another mwr, a serial monitor, \
             ModemManager); close it and retry ({})",
            e.description
        ),
        _ => format!("{p}: {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_errors_say_what_to_do() {
        let e = tokio_serial::new("/dev/mwr-no-such-port", 115_200).open_native_async().err().unwrap();
        let words = explain_open_error(Path::new("/dev/mwr-no-such-port"), &e);
        assert!(words.contains("no such device") && words.contains("mwr ports"), "{words}");
        let denied = tokio_serial::Error::new(
            tokio_serial::ErrorKind::Io(std::io::ErrorKind::PermissionDenied),
            "Permission denied",
        );
        assert!(explain_open_error(Path::new("/dev/ttyACM0"), &denied).contains("dialout"));
        let busy = tokio_serial::Error::new(tokio_serial::ErrorKind::NoDevice, "Device or resource busy");
        assert!(explain_open_error(Path::new("/dev/ttyACM0"), &busy).contains("busy"));
    }
}
