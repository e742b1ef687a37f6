//! `mwr replay`: a recorded run driven again through the supervisor.
//!
//! A [`Supervisor`] is placed where the recorded run began
//! ([`Supervisor::replaying`]) and fed the recorded samples — framed
//! again, at their recorded host times — and the recorded control ticks,
//! in their order: each tick's `sample_seq` says which samples came
//! before it. The supervisor localizes, drives the run (its reference,
//! controller and linearizer), and judges every sample and tick with the
//! daemon's own policy, so the replay stops the run where the daemon did
//! and for the same reason — a divergence, a motion mismatch, a stall, a
//! lost mouse or link — or says it did not. Each tick's pose and PWM are
//! compared with the recorded ones.
//!
//! With another robot description (`--robot`), the run is driven with its
//! mouse spacing and mountings (and its wheel geometry) instead: the
//! difference to the recorded poses is what the correction changes.

use std::collections::BTreeMap;

use firmware_proto::{McuMsg, Sample};
use serde::Serialize;

use super::journal::{CalibrationAttachment, RunAttachment, RunEnd, topic};
use crate::control::run::RunState;
use crate::robot::RobotDescription;
use crate::session::encode_into;
use crate::supervisor::{Actions, Event, Record, ReplayStart, Supervisor, SupervisorConfig};
use crate::telemetry::Tick;
use crate::wire::SampleJson;

/// Why a recording cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// Not an MCAP file, or damaged before its first message.
    #[error("not a readable MCAP file: {0}")]
    Mcap(#[from] mcap::McapError),
    /// The file could not be read (or is a device, a pipe, a directory).
    #[error("{0}")]
    File(String),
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
    /// An attachment the run cannot be driven again without is missing
    /// or not what mwr writes.
    #[error(
        "the recording has no readable {0} attachment (recorded by an older mwr?): the run cannot be driven again"
    )]
    Incomplete(&'static str),
}

/// A run recording, read.
#[derive(Debug, Clone)]
pub struct Recording {
    /// Where localization started.
    pub start: ReplayStart,
    /// When the run started (the start message's log time), ns.
    pub start_ns: u64,
    /// The raw samples with their log time, ns.
    pub samples: Vec<(u64, Sample)>,
    /// Every control tick recorded, with its log time, ns: the run's own
    /// (they carry its id) and the one at which it stopped.
    pub ticks: Vec<(u64, Tick)>,
    /// The daemon's status as recorded, with its log time, ns.
    pub statuses: Vec<(u64, crate::status::Status)>,
    /// How it ended, if the file says.
    pub end: Option<RunEnd>,
    /// The robot description attached.
    pub robot: Option<RobotDescription>,
    /// The path attached.
    pub path: Option<std::sync::Arc<crate::control::path::Path>>,
    /// The run's settings attached.
    pub run: Option<RunAttachment>,
    /// The calibration attached.
    pub calibration: Option<CalibrationAttachment>,
    /// The shadow twin's model attached (a twin config, JSON), if the run had one.
    pub model: Option<String>,
    /// Messages per topic.
    pub counts: BTreeMap<String, usize>,
    /// The file ends in the middle of a record (cut short by a crash).
    pub truncated: bool,
    /// Bytes of the file that hold whole records (all of it unless cut).
    pub readable_bytes: usize,
}

/// The bytes of the recording at `path`, read only if it is a regular file
/// that starts with the MCAP magic: `/dev/zero` or a 100 MB file of zeros
/// is refused after 8 bytes, not after the whole of it (or the address
/// space) is read; what is read is bounded by the file's declared size.
pub fn read_file(path: &std::path::Path) -> Result<Vec<u8>, ReplayError> {
    use std::io::Read;
    let shown = path.display();
    let io = |e: std::io::Error| ReplayError::File(format!("reading {shown}: {e}"));
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(ReplayError::File(format!(
            "{shown} is not a regular file (a device, a pipe or a directory): give a recording's .mcap file"
        )));
    }
    let mut f = std::fs::File::open(path).map_err(io)?;
    let mut head = [0u8; 8];
    let n = (&mut f).take(8).read(&mut head).map_err(io)?;
    if n < head.len() || head != *super::mcap_check::MAGIC {
        return Err(
            super::mcap_check::Damaged { offset: 0, what: "no MCAP magic: not an MCAP file".into() }.into()
        );
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    bytes.extend_from_slice(&head);
    f.take(meta.len().saturating_sub(8)).read_to_end(&mut bytes).map_err(io)?;
    Ok(bytes)
}

/// Reads a recording from its bytes, through [`super::mcap_check`]: a
/// damaged file is an error, never a panic or an allocation beyond its size.
pub fn read(bytes: &[u8]) -> Result<Recording, ReplayError> {
    super::mcap_check::read_guarded(bytes, read_checked)?
}

fn read_checked(bytes: &[u8], checked: super::mcap_check::Checked) -> Result<Recording, ReplayError> {
    let mut start = None;
    let mut start_ns = 0;
    let mut samples = Vec::new();
    let mut ticks = Vec::new();
    let mut end = None;
    let mut statuses = Vec::new();
    let mut counts = BTreeMap::<String, usize>::new();
    // A file cut short (a crash before the daemon recovered it) is read up
    // to where it ends.
    let mut truncated = checked.cut;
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
            topic::START => {
                start = Some(serde_json::from_slice::<ReplayStart>(&m.data).map_err(bad)?);
                start_ns = m.log_time;
            }
            topic::SAMPLE => {
                let s: SampleJson = serde_json::from_slice(&m.data).map_err(bad)?;
                samples.push((m.log_time, Sample::from(s)));
            }
            super::channels::topic::TICK => {
                let t: Tick = serde_json::from_slice(&m.data).map_err(bad)?;
                ticks.push((m.log_time, t));
            }
            super::channels::topic::STATUS => {
                statuses.push((m.log_time, serde_json::from_slice(&m.data).map_err(bad)?));
            }
            topic::END => end = Some(serde_json::from_slice(&m.data).map_err(bad)?),
            _ => {}
        }
    }
    let (mut robot, mut path, mut run, mut calibration, mut model) = (None, None, None, None, None);
    // Recordings made before paths could turn the robot have no
    // heading.json: their paths held the heading. One that does not parse
    // leaves the path unknown (replay then says which attachment is missing).
    let mut heading = Some(crate::control::steering::HeadingProfile::Hold);
    for rec in mcap::read::LinearReader::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())?
        .map_while(Result::ok)
    {
        if let mcap::records::Record::Attachment { header, data, .. } = rec {
            match header.name.as_str() {
                "robot.json" => robot = serde_json::from_slice(&data).ok(),
                "path.json" => {
                    let points: Option<Vec<crate::geometry::Vec2>> = serde_json::from_slice(&data).ok();
                    path = points.and_then(|p| crate::control::path::Path::new(p).ok());
                }
                "heading.json" => heading = serde_json::from_slice(&data).ok(),
                "run.json" => run = serde_json::from_slice(&data).ok(),
                "calibration.json" => calibration = serde_json::from_slice(&data).ok(),
                "model.json" => model = String::from_utf8(data.into_owned()).ok(),
                _ => {}
            }
        }
    }
    let start = start.ok_or(ReplayError::NoStart)?;
    let path = path.zip(heading).map(|(p, h)| std::sync::Arc::new(p.with_heading(h)));
    Ok(Recording {
        start,
        start_ns,
        samples,
        ticks,
        statuses,
        end,
        robot,
        path,
        run,
        calibration,
        model,
        counts,
        truncated,
        readable_bytes: checked.readable,
    })
}

impl Recording {
    /// The ticks at which the run drove (they carry its id).
    pub fn run_ticks(&self) -> impl Iterator<Item = &(u64, Tick)> {
        self.ticks.iter().filter(|(_, t)| t.run_id == Some(self.start.run_id))
    }

    /// Host time (the supervisor's clock, s) of a log time: the ticks
    /// carry both.
    fn host_clock(&self) -> impl Fn(u64) -> f64 + use<> {
        let offset = self
            .ticks
            .iter()
            .map(|(ns, t)| *ns as i128 - (t.t_s * 1e9).round() as i128)
            .min()
            .unwrap_or(self.start_ns as i128);
        move |ns| (ns as i128 - offset) as f64 * 1e-9
    }
}

/// One replayed tick of the recorded run.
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

/// How the replayed run ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayedEnd {
    /// Final state.
    pub state: RunState,
    /// Why, as the supervisor says it.
    pub reason: Option<String>,
    /// The last sample fed before it ended.
    pub sample_seq: Option<u32>,
    /// Seconds after the run started (host time).
    pub after_s: f64,
}

/// What a replay found.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayReport {
    /// Samples fed.
    pub samples: usize,
    /// Ticks of the recorded run compared.
    pub ticks: usize,
    /// Largest position difference recorded vs replayed, mm.
    pub max_position_diff_mm: f64,
    /// Largest heading difference, degrees.
    pub max_heading_diff_deg: f64,
    /// Largest difference of a wheel's PWM, recorded vs replayed, over the
    /// ticks at which both drove the run.
    pub max_pwm_diff: i32,
    /// The model error recomputed by the shadow twin of the recording's
    /// `model.json`: the replayed run's median over its windows, mm (`None`
    /// without a model, or if the replay did not end).
    pub model_error_median_mm: Option<f64>,
    /// Largest difference of a tick's model error, recorded vs replayed,
    /// mm, over the ticks both have one.
    pub max_model_error_diff_mm: Option<f64>,
    /// How the replayed run ended; `None`: it was still driving where the
    /// recording ends, so something outside the run ended it there (a
    /// stop, an e-stop, a lost port, a storage fault, a shutdown), which
    /// the recording does not hold as an input.
    pub replayed_end: Option<ReplayedEnd>,
    /// How the recorded run ended.
    pub recorded_end: Option<RunEnd>,
    /// Every tick of the recorded run.
    #[serde(skip)]
    pub poses: Vec<ReplayedTick>,
}

impl ReplayReport {
    /// Whether the replay ended as the recording says (state and words),
    /// if both say.
    pub fn same_end(&self) -> Option<bool> {
        let (r, e) = (self.replayed_end.as_ref()?, self.recorded_end.as_ref()?);
        Some(r.state == e.state && r.reason == e.reason)
    }
}

/// Drives `rec` again through the supervisor, with its own robot
/// description or with `robot` (its mouse spacing, mountings and wheel
/// geometry; the MCU's resolution is kept).
pub fn replay(rec: &Recording, robot: Option<&RobotDescription>) -> Result<ReplayReport, ReplayError> {
    let recorded_robot = rec.robot.clone().ok_or(ReplayError::Incomplete("robot.json"))?;
    let run = rec.run.as_ref().ok_or(ReplayError::Incomplete("run.json"))?;
    let path = rec.path.clone().ok_or(ReplayError::Incomplete("path.json"))?;
    let lin = rec.calibration.as_ref().ok_or(ReplayError::Incomplete("calibration.json"))?.linearizer();
    let cfg = SupervisorConfig::replaying(&rec.start, robot.cloned().unwrap_or(recorded_robot));
    let host = rec.host_clock();
    let t_start = host(rec.start_ns);
    let id = rec.start.run_id;
    let mut sup = Supervisor::replaying(cfg, lin, &rec.start, (run.path_id, path, run.config), t_start);
    if let Some(json) = &rec.model {
        let model = crate::sim::shadow::ShadowTwin::from_json(json)
            .map_err(|e| ReplayError::File(format!("model.json is not a twin: {e}")))?;
        sup.set_model(Some(Box::new(model)));
    }
    let mut model_median = None;

    let mut frame = Vec::new();
    let mut ended: Option<ReplayedEnd> = None;
    let mut note = |sup: &Supervisor, a: &Actions, now_s: f64| {
        for r in &a.store {
            if let Record::RunEnded(end) = r
                && ended.is_none()
            {
                model_median = end.metrics.model_error_median_mm;
                ended = Some(ReplayedEnd {
                    state: end.state,
                    reason: end.reason.clone(),
                    sample_seq: sup.session().last_sample().map(|s| s.seq),
                    after_s: now_s - t_start,
                });
            }
        }
    };
    let mut next = 0;
    // Feeds the recorded samples up to and including sequence number `upto`.
    let mut feed = |sup: &mut Supervisor,
                    next: &mut usize,
                    upto: Option<u32>,
                    note: &mut dyn FnMut(&Supervisor, &Actions, f64)| {
        while let Some((ns, s)) = rec.samples.get(*next) {
            if upto.is_some_and(|seq| seq.wrapping_sub(s.seq) >= u32::MAX / 2) {
                break;
            }
            frame.clear();
            encode_into(&McuMsg::Sample(*s), &mut frame);
            let now_s = host(*ns);
            let a = sup.on_event(now_s, Event::Bytes(&frame));
            note(sup, &a, now_s);
            *next += 1;
        }
    };

    let mut poses = Vec::with_capacity(rec.ticks.len());
    let (mut max_pos, mut max_head, mut max_pwm) = (0.0f64, 0.0f64, 0i32);
    let mut max_model: Option<f64> = None;
    for (at_ns, tick) in &rec.ticks {
        if let Some(seq) = tick.sample_seq {
            feed(&mut sup, &mut next, Some(seq), &mut note);
        }
        let a = sup.tick(tick.t_s);
        note(&sup, &a, tick.t_s);
        let Some(live) = a.telemetry else { continue };
        if tick.run_id != Some(id) {
            continue;
        }
        let replayed = [live.x_mm, live.y_mm, live.heading_deg];
        let recorded = [tick.x_mm, tick.y_mm, tick.heading_deg];
        max_pos = max_pos.max((replayed[0] - recorded[0]).hypot(replayed[1] - recorded[1]));
        max_head = max_head.max((replayed[2] - recorded[2]).abs());
        if let (Some(a), Some(b)) = (live.model_error_mm, tick.model_error_mm) {
            max_model = Some(max_model.unwrap_or(0.0).max((a - b).abs()));
        }
        if live.run_id == Some(id) {
            let pwm = |t: &Tick| [t.pwm1, t.pwm2, t.pwm3, t.pwm4];
            let d = pwm(&live).iter().zip(pwm(tick)).map(|(a, b)| (*a as i32 - b as i32).abs()).max();
            max_pwm = max_pwm.max(d.unwrap_or(0));
        }
        poses.push(ReplayedTick { at_ns: *at_ns, t_s: tick.run_t_s.unwrap_or_default(), recorded, replayed });
    }
    // Samples after the last tick: the one that ended the run may be among them.
    feed(&mut sup, &mut next, None, &mut note);
    Ok(ReplayReport {
        samples: next,
        ticks: poses.len(),
        max_position_diff_mm: max_pos,
        max_heading_diff_deg: max_head,
        max_pwm_diff: max_pwm,
        model_error_median_mm: model_median,
        max_model_error_diff_mm: max_model,
        replayed_end: ended,
        recorded_end: rec.end.clone(),
        poses,
    })
}
