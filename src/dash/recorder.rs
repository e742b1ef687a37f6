//! Every run as an MCAP file, written on a thread of its own.
//!
//! The control loop hands the recorder what it already has — the run's
//! start, each raw sample, each command it wrote, each tick's telemetry
//! and its status about ten times a second — through a bounded queue it
//! never waits on: if the recorder falls behind, messages are dropped (and
//! their number logged when the file closes); the loop keeps its period. The file holds the live topics
//! ([`super::channels`]) plus the replay topics ([`super::journal`]),
//! and the robot description and the calibration as attachments.
//!
//! The file is flushed (a chunk closed) every quarter second, so a crash
//! loses about what the SQLite telemetry loses; on the next start,
//! [`recover`] rewrites a file that has no footer into a complete one.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path as FsPath, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};

use firmware_proto::{HostMsg, Sample};
use foxglove::{Context, McapAttachment, McapWriteOptions, McapWriterHandle};

use super::channels::{Channels, StatusView};
use super::journal::{CalibrationAttachment, Journal, RunAttachment};
use crate::control::path::Path;
use crate::control::run::RunState;
use crate::robot::RobotDescription;
use crate::status::Status;
use crate::supervisor::RunRecording;
use crate::telemetry::Tick;

/// Messages the queue holds before the loop's are dropped: ~2 s of a run.
const QUEUE: usize = 4096;
/// A chunk is closed (and the file flushed) this often, ns.
const FLUSH_EVERY_NS: u64 = 250_000_000;

/// What the robot loop hands the recorder, stamped with the host's wall
/// clock (beside `StorageMsg`, what it hands storage).
#[derive(Debug)]
pub enum RecorderMsg {
    /// A run started.
    Start(Box<RunRecording>),
    /// A sample arrived.
    Sample(Sample),
    /// A message was written to the robot.
    Sent(HostMsg),
    /// A control tick.
    Tick(Box<Tick>),
    /// The loop's status, and the robot and path it is about.
    Status {
        /// The status.
        status: Box<Status>,
        /// The robot being driven.
        robot: RobotDescription,
        /// The run's path.
        path: Option<Arc<Path>>,
    },
    /// The run ended.
    End {
        /// Final state.
        state: RunState,
        /// Why.
        reason: Option<String>,
    },
}

/// The loop's end of the queue.
#[derive(Clone)]
pub struct RecorderHandle {
    tx: SyncSender<(u64, RecorderMsg)>,
    dropped: Arc<AtomicU64>,
    health: Arc<crate::write_health::WriteHealth>,
}

impl RecorderHandle {
    /// Why the recorder's writes are failing now, if they are.
    pub fn write_fault(&self) -> Option<String> {
        self.health.fault()
    }

    /// Hands `rec` over without waiting; counts it if the queue is full.
    pub fn send(&self, at_ns: u64, rec: RecorderMsg) {
        if let Err(TrySendError::Full(_)) = self.tx.try_send((at_ns, rec)) {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// Where run `id`'s recording is kept.
pub fn path_for(dir: &FsPath, id: i64) -> PathBuf {
    dir.join(format!("run-{id}.mcap"))
}

/// Starts the recorder thread, writing into `dir`. The thread ends, with
/// the file in progress finished, once every handle is dropped.
pub fn spawn(dir: PathBuf) -> std::io::Result<(RecorderHandle, std::thread::JoinHandle<()>)> {
    std::fs::create_dir_all(&dir)?;
    let (tx, rx) = sync_channel(QUEUE);
    let dropped = Arc::new(AtomicU64::new(0));
    let health = Arc::new(crate::write_health::WriteHealth::new(&dir));
    let (counted, h) = (dropped.clone(), health.clone());
    let thread =
        std::thread::Builder::new().name("recorder".into()).spawn(move || run(dir, rx, &counted, &h))?;
    Ok((RecorderHandle { tx, dropped, health }, thread))
}

/// Where damaged recordings are moved, under the recordings directory.
pub const DAMAGED_DIR: &str = "damaged";

/// While the recorder's writes fail, it tries a small write this often to
/// find out when there is room again.
const PROBE_EVERY: std::time::Duration = std::time::Duration::from_millis(250);

/// Whether the disk has room for a recording again: room on its disk
/// ([`crate::write_health::room_on_disk`]), and a 64 KiB file (a chunk)
/// written, synced and removed in `dir`.
fn probe(dir: &FsPath) -> std::io::Result<()> {
    use std::io::Write;
    crate::write_health::room_on_disk(dir)?;
    let p = dir.join(".write-probe");
    let r = File::create(&p).and_then(|mut f| {
        f.write_all(&[0u8; 64 * 1024])?;
        f.sync_all()
    });
    let _ = std::fs::remove_file(&p);
    r
}

/// Recovers every recording in `dir` that a crash left without a footer,
/// and moves each one that is damaged (or that recovery could not read)
/// into `dir/damaged/`, with one warning naming it and why: a bad file
/// must never keep the daemon from starting. A recovered file takes the
/// cut one's place (so its run's recording still downloads) and the cut
/// original is kept in `damaged/` as it was: recovery keeps only whole
/// records, and the bytes after them are evidence nothing else holds.
pub fn recover_all(dir: &FsPath) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.extension().is_none_or(|x| x != "mcap") || !p.is_file() {
            continue;
        }
        match recover(&p) {
            Ok(Some(n)) => tracing::warn!(
                file = %p.display(), messages = n, original = %damaged_path(dir, &p).display(),
                "recording cut short by a crash: recovered, the cut original set aside"
            ),
            Ok(None) => {}
            Err(RecoverError::Io(e)) => {
                tracing::warn!(file = %p.display(), error = %e, "recording could not be read")
            }
            Err(e) => set_aside(dir, &p, &e),
        }
    }
}

/// Where `p`, a file in `dir`, goes when it is set aside.
fn damaged_path(dir: &FsPath, p: &FsPath) -> PathBuf {
    dir.join(DAMAGED_DIR).join(p.file_name().unwrap_or_default())
}

/// Moves `p` into `dir/damaged/`.
fn move_aside(dir: &FsPath, p: &FsPath) -> std::io::Result<()> {
    std::fs::create_dir_all(dir.join(DAMAGED_DIR))?;
    std::fs::rename(p, damaged_path(dir, p))
}

fn set_aside(dir: &FsPath, p: &FsPath, why: &RecoverError) {
    let to = damaged_path(dir, p);
    match move_aside(dir, p) {
        Ok(()) => {
            tracing::warn!(file = %p.display(), to = %to.display(), error = %why, "damaged recording set aside")
        }
        Err(e) => tracing::warn!(
            file = %p.display(), error = %why, move_error = %e, "damaged recording: could not set it aside"
        ),
    }
}

struct Open {
    id: i64,
    channels: Channels,
    journal: Journal,
    mcap: McapWriterHandle<BufWriter<File>>,
    flushed_ns: u64,
    /// The loop's drop count when the run started.
    dropped_at_start: u64,
    /// The context the channels and the writer are on.
    _ctx: Arc<Context>,
}

fn run(
    dir: PathBuf,
    rx: Receiver<(u64, RecorderMsg)>,
    dropped: &AtomicU64,
    health: &crate::write_health::WriteHealth,
) {
    let mut open: Option<Open> = None;
    let close = |o: Open, ns: u64, state: RunState, reason: Option<String>| {
        let lost = dropped.load(Ordering::Relaxed) - o.dropped_at_start;
        if lost > 0 {
            tracing::warn!(
                run = o.id,
                messages = lost,
                "the recorder fell behind: messages left out of the recording"
            );
        }
        finish(o, ns, state, reason);
    };
    loop {
        let (ns, rec) = match rx.recv_timeout(PROBE_EVERY) {
            Ok(m) => m,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                if health.fault().is_some() && open.is_none() {
                    health.note("a probe write", probe(&dir));
                }
                continue;
            }
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
        };
        match rec {
            RecorderMsg::Start(r) => {
                if let Some(o) = open.take() {
                    close(o, ns, RunState::Interrupted, Some("a new run started".into()));
                }
                open =
                    health.note("the run's recording", start(&dir, &r, ns, dropped.load(Ordering::Relaxed)));
            }
            RecorderMsg::End { state, reason } => {
                if let Some(o) = open.take() {
                    close(o, ns, state, reason);
                }
            }
            other => {
                let Some(o) = open.as_mut() else { continue };
                match other {
                    RecorderMsg::Sample(s) => o.journal.sample(&s, ns),
                    RecorderMsg::Sent(m) => o.journal.sent(&m, ns),
                    RecorderMsg::Tick(t) => o.channels.tick(&t, ns),
                    RecorderMsg::Status { status, robot, path } => o
                        .channels
                        .status(&StatusView { status: &status, robot: &robot, path: path.as_ref() }, ns),
                    RecorderMsg::Start(_) | RecorderMsg::End { .. } => unreachable!("handled above"),
                }
                if ns.saturating_sub(o.flushed_ns) >= FLUSH_EVERY_NS {
                    health.note("the run's recording", o.mcap.flush());
                    o.flushed_ns = ns;
                }
            }
        }
    }
    if let Some(o) = open.take() {
        close(o, 0, RunState::Interrupted, Some("the daemon stopped".into()));
    }
}

fn start(dir: &FsPath, r: &RunRecording, ns: u64, dropped: u64) -> Result<Open, foxglove::FoxgloveError> {
    let ctx = Context::new();
    let path = path_for(dir, r.id);
    let _ = std::fs::remove_file(&path);
    // Chunks without compression (no C libraries in the build), closed by
    // the periodic flush rather than by size.
    let opts = McapWriteOptions::new().compression(None).chunk_size(None);
    let mcap = ctx.mcap_writer_with_options(opts).create_new_buffered_file(&path)?;
    let attach = |name: &str, data: Vec<u8>| {
        mcap.attach(&McapAttachment {
            log_time: ns,
            create_time: ns,
            name: name.into(),
            media_type: "application/json".into(),
            data: data.into(),
        })
    };
    attach("robot.json", json(&r.robot))?;
    attach("path.json", json(&r.path.points()))?;
    attach("heading.json", json(r.path.heading()))?;
    let calibration = CalibrationAttachment {
        name: r.calibration.clone(),
        v_max_mm_s: r.v_max_mm_s,
        actuations: r.curves,
        battery_ref_mv: r.battery_ref_mv,
    };
    attach("calibration.json", json(&calibration))?;
    attach("run.json", json(&RunAttachment { path_id: r.path_id, config: r.cfg }))?;
    if let Some(model) = &r.model {
        attach("model.json", model.clone().into_bytes())?;
    }
    let mut meta = BTreeMap::new();
    meta.insert("run_id".to_string(), r.id.to_string());
    meta.insert("path_id".to_string(), r.path_id.to_string());
    meta.insert("controller".to_string(), r.cfg.controller.name().to_string());
    meta.insert("reference".to_string(), format!("{:?}", r.cfg.reference).to_lowercase());
    meta.insert("speed_mm_s".to_string(), r.cfg.speed_mm_s.to_string());
    meta.insert("pos_kp".to_string(), r.cfg.pos_kp.to_string());
    meta.insert("head_kp".to_string(), r.cfg.head_kp.to_string());
    meta.insert("robot".to_string(), r.robot.name.clone());
    meta.insert("calibration".to_string(), r.calibration.clone());
    meta.insert("mwr_version".to_string(), env!("CARGO_PKG_VERSION").to_string());
    mcap.write_metadata("mwr.run", meta)?;
    let mut channels = Channels::new(&ctx)?;
    let mut journal = Journal::new(&ctx)?;
    journal.start(&r.replay, ns);
    channels.log_path(&r.path, ns);
    tracing::debug!(run = r.id, file = %path.display(), "recording");
    Ok(Open { id: r.id, channels, journal, mcap, flushed_ns: ns, dropped_at_start: dropped, _ctx: ctx })
}

fn finish(o: Open, ns: u64, state: RunState, reason: Option<String>) {
    if ns > 0 {
        o.journal.end(state, reason.as_deref(), ns);
    }
    if let Err(e) = o.mcap.close() {
        tracing::warn!(run = o.id, error = %e, "recording not finished");
    }
}

/// An attachment's JSON.
fn json<T: serde::Serialize + ?Sized>(v: &T) -> Vec<u8> {
    serde_json::to_vec_pretty(v).unwrap_or_default()
}

/// Why a recording could not be recovered.
#[derive(Debug, thiserror::Error)]
pub enum RecoverError {
    /// Reading or writing the file.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// Writing the new file, or the crate refused what it read.
    #[error("{0}")]
    Mcap(#[from] mcap::McapError),
    /// The file is damaged.
    #[error("{0}")]
    Damaged(#[from] super::mcap_check::Damaged),
}

/// Rewrites a recording cut short by a crash (no footer) into a complete
/// file holding every message, attachment and metadata record that was
/// written before it, in its place; the cut original is moved into
/// `damaged/` beside it. Returns the number of messages kept, or `None`
/// if the file was complete.
pub fn recover(path: &FsPath) -> Result<Option<usize>, RecoverError> {
    let bytes = std::fs::read(path)?;
    let checked = super::mcap_check::check(&bytes)?;
    if !checked.cut {
        // Whole, and every length in it fits (a walk over its records that
        // allocates nothing: cheap enough for every file at every start).
        return Ok(None);
    }
    super::mcap_check::read_guarded(&bytes, |b, _| rewrite(path, b))?.map(Some)
}

/// Writes what `bytes` (a readable prefix) holds into a new, complete file
/// in place of `path`.
fn rewrite(path: &FsPath, bytes: &[u8]) -> Result<usize, RecoverError> {
    let tmp = path.with_extension("mcap.recovering");
    let mut w = mcap::Writer::with_options(
        BufWriter::new(File::create(&tmp)?),
        mcap::WriteOptions::new().compression(None),
    )?;
    // Attachments and metadata are top-level records before the first chunk.
    for rec in mcap::read::LinearReader::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())?
        .map_while(Result::ok)
    {
        match rec {
            mcap::records::Record::Attachment { header, data, .. } => w.attach(&mcap::Attachment {
                log_time: header.log_time,
                create_time: header.create_time,
                name: header.name,
                media_type: header.media_type,
                data,
            })?,
            mcap::records::Record::Metadata(m) => w.write_metadata(&m)?,
            _ => {}
        }
    }
    let mut kept = 0;
    for m in mcap::MessageStream::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())?
        .map_while(Result::ok)
    {
        w.write(&m)?;
        kept += 1;
    }
    w.finish()?;
    drop(w);
    let dir = path.parent().unwrap_or(FsPath::new("."));
    if let Err(e) = move_aside(dir, path) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e.into());
    }
    std::fs::rename(&tmp, path)?;
    Ok(kept)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Pose, Vec2};

    fn tick(i: u32) -> Tick {
        let pose = Pose { pos: Vec2::new(i as f64, 0.0), heading_rad: 0.0 };
        Tick { run_id: Some(1), error_mm: Some(0.5), ..Tick::idle(i as f64 * 0.015, pose) }
    }

    #[test]
    fn a_file_cut_short_is_recovered_up_to_its_last_flush() {
        let dir = std::env::temp_dir().join(format!("mwr-recover-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cut.mcap");
        let ctx = Context::new();
        let opts = McapWriteOptions::new().compression(None).chunk_size(None);
        let mcap = ctx.mcap_writer_with_options(opts).create_new_buffered_file(&path).unwrap();
        let mut ch = Channels::new(&ctx).unwrap();
        for i in 0..100 {
            ch.tick(&tick(i), 1_000_000_000 + i as u64 * 15_000_000);
            if i == 59 {
                mcap.flush().unwrap();
            }
        }
        // A crash now: what is on disk ends with the first chunk; the
        // second is still in memory.
        let on_disk = std::fs::read(&path).unwrap();
        drop(mcap);
        std::fs::write(&path, &on_disk).unwrap();
        let kept = recover(&path).unwrap().expect("it was cut short");
        assert!(kept >= 60 * 3, "the first flushed chunk survives: {kept} messages");
        let bytes = std::fs::read(&path).unwrap();
        let poses = mcap::MessageStream::new(&bytes)
            .unwrap()
            .filter(|m| m.as_ref().unwrap().channel.topic == "/mwr/pose")
            .count();
        assert_eq!(poses, 60);
        assert_eq!(
            std::fs::read(dir.join(DAMAGED_DIR).join("cut.mcap")).unwrap(),
            on_disk,
            "the original is kept"
        );
        assert_eq!(recover(&path).unwrap(), None, "a complete file is left alone");
        std::fs::remove_dir_all(&dir).ok();
    }
}
