//! `mwr replay`: a recorded run through the code again.
//!
//! The recorded raw samples are framed again and fed to the same
//! [`Session`] the daemon runs (differencing, wrap and loss handling,
//! localization), starting from the localizer's recorded state; each
//! recorded tick's pose is compared with the replayed one after the same
//! sample. Each sample is also judged by the supervisor's own
//! [`sample_fault`] and the localizer's mice-disagree flag, and each tick's
//! sample age by its [`LinkWatch`] (on the recorded host times), so a fault
//! the daemon stopped for is found again, and one it did not (another
//! robot description, say) would show.
//!
//! With another robot description (`--robot`), localization runs with its
//! mouse spacing and mountings instead: the difference to the recorded
//! poses is what the correction changes.

use std::collections::BTreeMap;

use firmware_proto::{McuMsg, Sample};
use serde::Serialize;

use super::journal::{RunEnd, topic};
use crate::control::localization::Localizer;
use crate::robot::RobotDescription;
use crate::session::{Session, encode_into};
use crate::supervisor::link::LinkWatch;
use crate::supervisor::{ReplayStart, StopReason, sample_fault};
use crate::telemetry::Tick;
use crate::wire::SampleJson;

/// Why a recording cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// Not an MCAP file, or damaged before its first message.
    #[error("not a readable MCAP file: {0}")]
    Mcap(#[from] mcap::McapError),
    /// Declares lengths its bytes do not hold, or made the MCAP reader fail.
    #[error("damaged: {0}")]
    Damaged(#[from] super::mcap_check::Damaged),
    /// A message on a replay topic is not what mwr writes.
    #[error("message {index} on {topic} is not valid: {error}")]
    Message {
        /// Topic.
        topic: String,
        /// Its index on the topic.
        index: usize,
        /// What is wrong.
        error: serde_json::Error,
    },
    /// No `/mwr/replay/start`: not an mwr run recording.
    #[error("no {} message: this is not a recording of an mwr run", topic::START)]
    NoStart,
}

/// A run recording, read.
#[derive(Debug, Clone)]
pub struct Recording {
    /// Where localization started.
    pub start: ReplayStart,
    /// The raw samples with their log time, ns.
    pub samples: Vec<(u64, Sample)>,
    /// The run's ticks (those that carry its id) with their log time, ns.
    pub ticks: Vec<(u64, Tick)>,
    /// Every control tick's log time while recording, ns: also the ticks
    /// at which the run had already stopped driving.
    pub tick_times: Vec<u64>,
    /// The daemon's status as recorded, with its log time, ns.
    pub statuses: Vec<(u64, crate::status::Status)>,
    /// How it ended, if the file says.
    pub end: Option<RunEnd>,
    /// The robot description attached.
    pub robot: Option<RobotDescription>,
    /// The path attached.
    pub path: Option<std::sync::Arc<crate::control::path::Path>>,
    /// Messages per topic.
    pub counts: BTreeMap<String, usize>,
    /// The file ends in the middle of a record (cut short by a crash).
    pub truncated: bool,
}

/// Reads a recording from its bytes, through [`super::mcap_check`]: a
/// damaged file is an error, never a panic or an allocation beyond its size.
pub fn read(bytes: &[u8]) -> Result<Recording, ReplayError> {
    super::mcap_check::read_guarded(bytes, |b, checked| read_checked(b, checked.cut))?
}

fn read_checked(bytes: &[u8], cut: bool) -> Result<Recording, ReplayError> {
    let mut start = None;
    let mut samples = Vec::new();
    let mut ticks = Vec::new();
    let mut end = None;
    let mut tick_times = Vec::new();
    let mut statuses = Vec::new();
    let mut counts = BTreeMap::<String, usize>::new();
    // A file cut short (a crash before the daemon recovered it) is read up
    // to where it ends.
    let mut truncated = cut;
    for m in mcap::MessageStream::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())? {
        let Ok(m) = m else {
            truncated = true;
            break;
        };
        let topic = m.channel.topic.clone();
        let n = counts.entry(topic.clone()).or_default();
        let index = *n;
        *n += 1;
        let bad = |error| ReplayError::Message { topic: topic.clone(), index, error };
        match topic.as_str() {
            topic::START => start = Some(serde_json::from_slice::<ReplayStart>(&m.data).map_err(bad)?),
            topic::SAMPLE => {
                let s: SampleJson = serde_json::from_slice(&m.data).map_err(bad)?;
                samples.push((m.log_time, Sample::from(s)));
            }
            super::channels::topic::TICK => {
                let t: Tick = serde_json::from_slice(&m.data).map_err(bad)?;
                tick_times.push(m.log_time);
                ticks.push((m.log_time, t));
            }
            super::channels::topic::STATUS => {
                statuses.push((m.log_time, serde_json::from_slice(&m.data).map_err(bad)?));
            }
            topic::END => end = Some(serde_json::from_slice(&m.data).map_err(bad)?),
            _ => {}
        }
    }
    let (mut robot, mut path) = (None, None);
    for rec in mcap::read::LinearReader::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())?
        .map_while(Result::ok)
    {
        if let mcap::records::Record::Attachment { header, data, .. } = rec {
            match header.name.as_str() {
                "robot.json" => robot = serde_json::from_slice(&data).ok(),
                "path.json" => {
                    let points: Option<Vec<crate::geometry::Vec2>> = serde_json::from_slice(&data).ok();
                    path =
                        points.and_then(|p| crate::control::path::Path::new(p).ok()).map(std::sync::Arc::new);
                }
                _ => {}
            }
        }
    }
    let start = start.ok_or(ReplayError::NoStart)?;
    ticks.retain(|(_, t)| t.run_id == Some(start.run_id));
    Ok(Recording { start, samples, ticks, tick_times, statuses, end, robot, path, counts, truncated })
}

/// One replayed tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReplayedTick {
    /// Log time, ns.
    pub at_ns: u64,
    /// Run time, s.
    pub t_s: f64,
    /// Recorded pose `[x_mm, y_mm, heading_deg]`.
    pub recorded: [f64; 3],
    /// Replayed pose `[x_mm, y_mm, heading_deg]`.
    pub replayed: [f64; 3],
}

/// A fault found in the samples.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FoundFault {
    /// The sample's sequence number.
    pub sample_seq: u32,
    /// Seconds after the first recorded sample.
    pub after_s: f64,
    /// The supervisor's words for it.
    pub reason: String,
}

/// What a replay found.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayReport {
    /// Samples fed.
    pub samples: usize,
    /// Ticks compared.
    pub ticks: usize,
    /// Largest position difference recorded vs replayed, mm.
    pub max_position_diff_mm: f64,
    /// Largest heading difference, degrees.
    pub max_heading_diff_deg: f64,
    /// The first fault the supervisor's judgement finds in the samples.
    pub fault: Option<FoundFault>,
    /// How the recorded run ended.
    pub recorded_end: Option<RunEnd>,
    /// Every tick.
    #[serde(skip)]
    pub poses: Vec<ReplayedTick>,
}

/// Replays `rec`, with its own localizer configuration or with `robot`'s
/// geometry (mouse spacing and mountings; the MCU's resolution is kept).
pub fn replay(rec: &Recording, robot: Option<&RobotDescription>) -> ReplayReport {
    let cfg = robot.map_or(rec.start.localizer, |r| rec.start.localizer.with_robot(r));
    let mut session = Session::new(cfg);
    let (mut frame, mut events) = (Vec::new(), Vec::new());
    let mut feed = |session: &mut Session, s: &Sample| {
        frame.clear();
        encode_into(&McuMsg::Sample(*s), &mut frame);
        events.clear();
        session.on_bytes(&frame, 0.0, &mut events);
    };
    if let Some(prev) = rec.start.prev_sample {
        feed(&mut session, &Sample::from(prev));
    }
    *session.localizer_mut() = Localizer::restored(cfg, &rec.start.state);

    let t0 = rec.samples.first().map_or(0, |s| s.0);
    let mut fault: Option<FoundFault> = None;
    let mut next = 0;
    let mut poses = Vec::with_capacity(rec.ticks.len());
    let (mut max_pos, mut max_head) = (0.0f64, 0.0f64);
    // Feeds the next sample and judges it as the supervisor does.
    let mut advance = |session: &mut Session, next: &mut usize, fault: &mut Option<FoundFault>| {
        let (ns, s) = &rec.samples[*next];
        feed(session, s);
        *next += 1;
        if fault.is_none() {
            let judged =
                sample_fault(s, session.last_gap(), rec.start.max_gap_samples, rec.start.first_seq, true)
                    .map(|r| r.to_string())
                    .or_else(|| {
                        session.localizer().mouse_fault().then(|| StopReason::MiceDisagree.to_string())
                    });
            *fault = judged.map(|reason| FoundFault {
                sample_seq: s.seq,
                after_s: ns.saturating_sub(t0) as f64 * 1e-9,
                reason,
            });
        }
    };
    for &(at_ns, ref tick) in &rec.ticks {
        // Feed samples up to the one this tick's pose was computed after.
        if let Some(seq) = tick.sample_seq {
            while next < rec.samples.len() && session.last_sample().is_none_or(|s| s.seq != seq) {
                advance(&mut session, &mut next, &mut fault);
            }
        }
        let p = session.pose();
        let replayed = [p.pos.x, p.pos.y, p.heading_deg()];
        let recorded = [tick.x_mm, tick.y_mm, tick.heading_deg];
        max_pos = max_pos.max((replayed[0] - recorded[0]).hypot(replayed[1] - recorded[1]));
        max_head = max_head.max((replayed[2] - recorded[2]).abs());
        poses.push(ReplayedTick { at_ns, t_s: tick.run_t_s.unwrap_or_default(), recorded, replayed });
    }
    // Samples after the last tick: the one that ended the run may be among them.
    while next < rec.samples.len() {
        advance(&mut session, &mut next, &mut fault);
    }
    // The link's staleness, judged as the supervisor judges it: at every
    // control tick (the live pose's log times), on the host's clock, on
    // on-time ticks only. The earlier of the two faults is the one.
    let stale = stale_fault(rec, t0);
    if let Some(st) = stale
        && fault.as_ref().is_none_or(|f| st.after_s < f.after_s)
    {
        fault = Some(st);
    }
    ReplayReport {
        samples: next,
        ticks: poses.len(),
        max_position_diff_mm: max_pos,
        max_heading_diff_deg: max_head,
        fault,
        recorded_end: rec.end.clone(),
        poses,
    }
}

/// The first tick at which the supervisor's link watch would have called
/// the link stale, from the recorded tick and sample times.
fn stale_fault(rec: &Recording, t0: u64) -> Option<FoundFault> {
    let mut link = LinkWatch::default();
    let mut i = 0;
    let mut last: Option<&(u64, Sample)> = None;
    for &at_ns in &rec.tick_times {
        while i < rec.samples.len() && rec.samples[i].0 <= at_ns {
            last = Some(&rec.samples[i]);
            i += 1;
        }
        let on_time = link.tick(at_ns as f64 * 1e-9, rec.start.period_s);
        let age_s = last.map_or(f64::INFINITY, |(ns, _)| at_ns.saturating_sub(*ns) as f64 * 1e-9);
        if link.judge_stale(age_s, rec.start.stale_after_s, on_time) {
            return Some(FoundFault {
                sample_seq: last.map_or(0, |(_, s)| s.seq),
                after_s: at_ns.saturating_sub(t0) as f64 * 1e-9,
                reason: StopReason::LinkStale(Some(age_s * 1e3)).to_string(),
            });
        }
    }
    None
}
