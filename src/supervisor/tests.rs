//! Every reaction of the supervisor, with a fake clock and a fake MCU that
//! speaks real frames. Each test fails if its reaction is removed.

use std::sync::Arc;

use firmware_proto::{
    FaultCode, Flags, HelloReply, HostMsg, MAX_FRAME_LEN, McuMsg, PROTOCOL_VERSION, Sample, encode_frame,
};

use super::*;
use crate::control::path::Path;
use crate::control::reference::ReferenceKind;
use crate::control::run::{RunConfig, RunState};
use crate::doctor::DoctorConfig;
use crate::geometry::Vec2;
use crate::status::{CalJob, JobState};

const PERIOD: f64 = 0.015;

fn frame(msg: &McuMsg) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode_frame(msg, &mut buf).unwrap();
    buf[..n].to_vec()
}

fn reply(version: u16, watchdog_ms: u16) -> Vec<u8> {
    frame(&McuMsg::HelloReply(HelloReply {
        protocol_version: version,
        firmware_version: [0, 1, 0],
        um_per_count: 10,
        sample_period_us: SAMPLE_PERIOD_US,
        watchdog_ms,
    }))
}

/// A supervisor, a clock, and an MCU that reports samples.
struct Rig {
    sup: Supervisor,
    now: f64,
    seq: u32,
    applied: u32,
    flags: Flags,
    /// Counts each mouse moves per sample.
    counts: [[i16; 2]; 2],
    /// The MCU's cumulative counters.
    total: [[u16; 2]; 2],
}

impl Rig {
    fn new() -> Self {
        let sup = Supervisor::new(SupervisorConfig::default(), ("paper".into(), Linearizer::paper()));
        Self {
            sup,
            now: 0.0,
            seq: 0,
            applied: 0,
            flags: Flags::empty(),
            counts: [[0; 2]; 2],
            total: [[0; 2]; 2],
        }
    }

    /// Port opened and handshake answered: the link is ready.
    fn ready() -> Self {
        let mut r = Self::new();
        let a = r.event(Event::PortOpened);
        assert!(matches!(a.send[..], [HostMsg::Hello { .. }]), "{:?}", a.send);
        let a = r.bytes(&reply(PROTOCOL_VERSION, WATCHDOG_MS));
        assert!(a.send.is_empty(), "no Configure when the settings already match: {:?}", a.send);
        assert_eq!(r.sup.phase(), LinkPhase::Ready);
        r
    }

    /// The published status (the loop's parts left at their defaults).
    fn status(&self) -> crate::status::Status {
        self.sup.status(&crate::status::PortStatus::default(), crate::status::LoopTiming::default())
    }

    fn event(&mut self, e: Event<'_>) -> Actions {
        self.sup.on_event(self.now, e)
    }

    fn bytes(&mut self, b: &[u8]) -> Actions {
        self.sup.on_event(self.now, Event::Bytes(b))
    }

    fn command(&mut self, c: Command) -> (Result<(), Refused>, Actions) {
        let mut a = self.sup.on_event(self.now, Event::Command(c));
        (a.answer.take().expect("commands are answered"), a)
    }

    fn sample(&mut self) -> Actions {
        self.seq += 1;
        for m in 0..2 {
            for a in 0..2 {
                self.total[m][a] = self.total[m][a].wrapping_add(self.counts[m][a] as u16);
            }
        }
        let s = Sample {
            seq: self.seq,
            t_us: self.seq * 5_000,
            mice: self.total,
            applied_cmd_seq: self.applied,
            flags: self.flags,
            battery_mv: 12_200,
        };
        self.bytes(&frame(&McuMsg::Sample(s)))
    }

    /// One control period: three samples (5 ms apart), then the tick.
    /// Returns everything sent and stored during the period.
    fn period(&mut self) -> Actions {
        let mut all = Actions::default();
        for _ in 0..3 {
            self.now += PERIOD / 3.0;
            let a = self.sample();
            all.send.extend(a.send);
            all.store.extend(a.store);
        }
        let a = self.sup.tick(self.now);
        if let Some(HostMsg::SetPwm { seq, .. }) =
            a.send.iter().rev().find(|m| matches!(m, HostMsg::SetPwm { .. }))
        {
            self.applied = *seq;
        }
        all.send.extend(a.send);
        all.store.extend(a.store);
        all.telemetry = a.telemetry;
        all
    }

    /// A tick with no samples since the last one.
    fn silent_tick(&mut self) -> Actions {
        self.now += PERIOD;
        self.sup.tick(self.now)
    }

    /// Starts a step run toward (0, 100) and drives it until the wheels turn.
    fn running(&mut self) {
        let path = Arc::new(Path::new(vec![Vec2::ZERO, Vec2::new(0.0, 100.0)]).unwrap());
        let cfg = RunConfig { reference: ReferenceKind::Step, ..RunConfig::default() };
        let (r, _) =
            self.command(Command::StartRun(Box::new(RunStart { id: 7, path_id: 1, path, cfg, plan: None })));
        assert_eq!(r, Ok(()));
        let a = self.period();
        assert!(
            a.send.iter().any(|m| matches!(m, HostMsg::SetPwm { duty, .. } if duty.iter().any(|d| *d != 0))),
            "the run drives: {:?}",
            a.send
        );
        assert!(self.sup.pwm().iter().any(|p| *p != 0));
    }
}

/// The run ended with this state and a reason containing `why`.
fn ended(a: &Actions, state: RunState, why: &str) {
    let r = a.store.iter().find_map(|r| match r {
        Record::RunEnded(e) => Some((e.state, e.reason.clone())),
        _ => None,
    });
    let (s, reason) = r.unwrap_or_else(|| panic!("no run ended: {:?}", a.store));
    assert_eq!(s, state, "{reason:?}");
    let reason = reason.unwrap_or_default();
    assert!(reason.contains(why), "reason `{reason}` should say `{why}`");
}

fn stops(a: &Actions) {
    assert!(a.stops(), "Stop must be sent: {:?}", a.send);
}

#[test]
fn handshake_configures_the_mcu_and_repeats_hello_until_answered() {
    let mut r = Rig::new();
    r.event(Event::PortOpened);
    assert_eq!(r.sup.phase(), LinkPhase::Handshaking);
    let hellos: Vec<f64> = (0..40)
        .filter_map(|_| {
            let a = r.silent_tick();
            a.send.iter().any(|m| matches!(m, HostMsg::Hello { .. })).then_some(r.now)
        })
        .collect();
    assert_eq!(hellos.len(), 2, "repeated every 250 ms while unanswered: {hellos:?}");
    assert!((hellos[0] - 0.25).abs() < PERIOD, "{hellos:?}");
    let a = r.bytes(&reply(PROTOCOL_VERSION, 500));
    assert_eq!(r.sup.phase(), LinkPhase::Ready);
    assert_eq!(
        a.send,
        vec![HostMsg::Configure { watchdog_ms: WATCHDOG_MS, sample_period_us: SAMPLE_PERIOD_US }]
    );
}

#[test]
fn another_protocol_version_is_refused_and_nothing_is_driven() {
    let mut r = Rig::new();
    r.event(Event::PortOpened);
    r.bytes(&reply(PROTOCOL_VERSION + 1, WATCHDOG_MS));
    assert_eq!(r.sup.phase(), LinkPhase::Mismatch);
    assert_eq!(r.status().link.robot_protocol, Some(PROTOCOL_VERSION + 1));
    let (res, _) = r.command(Command::StartCalibration(Default::default()));
    assert_eq!(res, Err(Refused::NotReady("mismatch")));
}

#[test]
fn a_lost_port_ends_the_run_and_the_published_pwm_is_zero() {
    let mut r = Rig::ready();
    r.running();
    let a = r.event(Event::PortClosed("write failed: EIO".into()));
    ended(&a, RunState::Aborted, "serial link lost: write failed: EIO");
    assert!(a.send.is_empty(), "nothing can be sent on a closed port: {:?}", a.send);
    assert_eq!(r.sup.phase(), LinkPhase::Disconnected);
    assert_eq!(r.sup.pwm(), [0; 4]);
    let t = r.silent_tick().telemetry.unwrap();
    assert_eq!(t.pwm(), [0; 4], "the UI must not keep showing the undelivered PWM");
    assert_eq!(t.run_id, None);
}

/// Silent on-time ticks until the link is called stale; panics if it never is.
fn until_stale(r: &mut Rig) -> (usize, Actions) {
    for k in 0..40 {
        let a = r.silent_tick();
        if a.stops() {
            return (k + 1, a);
        }
    }
    panic!("the stale link was never detected");
}

#[test]
fn a_stale_link_stops_the_motors_and_samples_that_continue_the_sequence_resume_it() {
    let mut r = Rig::ready();
    r.running();
    let (ticks, a) = until_stale(&mut r);
    // The limit, then STALE_TICKS on-time ticks that see it exceeded.
    let first_over = (STALE_AFTER_MS / 1e3 / PERIOD).floor() as usize + 1;
    assert_eq!(ticks, first_over + link::STALE_TICKS as usize - 1, "detected after {ticks} silent ticks");
    ended(&a, RunState::Aborted, "link stale: no sample from the robot for");
    assert_eq!(r.sup.phase(), LinkPhase::Stale);
    // The next sample continues the sequence: the robot kept running and
    // its bytes were late. Ready again, without a handshake.
    let a = r.sample();
    assert!(a.send.is_empty(), "no new handshake for late bytes: {:?}", a.send);
    assert_eq!(r.sup.phase(), LinkPhase::Ready);
    assert_eq!(r.status().link.late_deliveries, 1);
    assert_eq!(r.status().link.handshakes, 1);
}

#[test]
fn a_stale_link_that_returns_with_samples_lost_or_in_a_new_session_is_handshaken_again() {
    // Samples missing: the line was cut. A new sequence: the MCU restarted
    // (another board, or a reboot whose RESET flag was lost with the silence).
    let lost: fn(u32) -> u32 = |s| s + 40;
    let restarted: fn(u32) -> u32 = |_| 0;
    for (what, seq) in [("lost", lost), ("restarted", restarted)] {
        let mut r = Rig::ready();
        r.period();
        until_stale(&mut r);
        r.seq = seq(r.seq);
        let a = r.sample();
        assert!(a.send.iter().any(|m| matches!(m, HostMsg::Hello { .. })), "{what}: {:?}", a.send);
        assert_eq!(r.sup.phase(), LinkPhase::Handshaking, "{what}");
        r.bytes(&reply(PROTOCOL_VERSION, WATCHDOG_MS));
        assert_eq!(r.sup.phase(), LinkPhase::Ready, "{what}");
        assert_eq!(r.status().link.handshakes, 2, "{what}");
        assert_eq!(r.status().link.late_deliveries, 0, "{what}");
    }
}

/// What a busy host did to a cut line (seen on a loaded 2-core VM): the
/// link went stale, late bytes from before the cut made it ready again,
/// and the outage itself was never called stale. The sample after the
/// gap says it: a new handshake all the same.
#[test]
fn a_gap_that_ends_while_the_link_is_ready_is_handshaken_again() {
    let mut r = Rig::ready();
    r.period();
    let a = r.sample();
    assert!(a.send.is_empty(), "a sample in sequence changes nothing: {:?}", a.send);
    r.seq += 400;
    let a = r.sample();
    assert!(a.send.iter().any(|m| matches!(m, HostMsg::Hello { .. })), "{:?}", a.send);
    assert_eq!(r.sup.phase(), LinkPhase::Handshaking);
    r.bytes(&reply(PROTOCOL_VERSION, WATCHDOG_MS));
    assert_eq!(r.status().link.handshakes, 2);
    // A gap a job may bridge is not an outage.
    r.seq += 10;
    let a = r.sample();
    assert!(a.send.is_empty() && r.sup.phase() == LinkPhase::Ready, "{:?}", a.send);
}

#[test]
fn late_ticks_do_not_count_toward_staleness() {
    let mut r = Rig::ready();
    r.period();
    // The host was paused for 200 ms: one very late tick sees old samples.
    r.now += 0.2;
    assert!(!r.sup.tick(r.now).stops(), "a late tick alone must not call the link stale");
    r.period();
    assert_eq!(r.sup.phase(), LinkPhase::Ready);
}

#[test]
fn an_mcu_reset_stops_the_run_and_restarts_the_handshake() {
    let mut r = Rig::ready();
    r.running();
    r.flags = Flags::RESET;
    let a = r.sample();
    stops(&a);
    ended(&a, RunState::Aborted, "the robot's MCU reset");
    assert!(a.send.iter().any(|m| matches!(m, HostMsg::Hello { .. })));
    assert_eq!(r.sup.phase(), LinkPhase::Handshaking);
}

#[test]
fn a_watchdog_trip_stops_the_run() {
    let mut r = Rig::ready();
    r.running();
    let a = r.bytes(&frame(&McuMsg::Fault { code: FaultCode::WatchdogTripped, detail: 3 }));
    stops(&a);
    ended(&a, RunState::Aborted, "watchdog stopped the motors");
}

#[test]
fn the_watchdog_flag_counts_only_after_the_jobs_first_command() {
    let mut r = Rig::ready();
    // A trip left over from before the run: the first sample of the run still carries it.
    r.flags = Flags::WATCHDOG_TRIPPED;
    r.applied = 0;
    let path = Arc::new(Path::new(vec![Vec2::ZERO, Vec2::new(0.0, 100.0)]).unwrap());
    let (res, _) = r.command(Command::StartRun(Box::new(RunStart {
        id: 1,
        path_id: 1,
        path,
        cfg: RunConfig::default(),
        plan: None,
    })));
    assert_eq!(res, Ok(()));
    assert!(!r.sample().stops(), "a flag from before the run is not this run's trip");
    let a = r.period();
    assert!(!a.store.iter().any(|x| matches!(x, Record::RunEnded(_))));
    // Now a command of this run was applied and the flag is still up: a trip.
    let a = r.period();
    stops(&a);
    ended(&a, RunState::Aborted, "watchdog");
}

#[test]
fn a_mouse_timeout_stops_the_run_and_blocks_new_jobs_until_it_clears() {
    let mut r = Rig::ready();
    r.running();
    r.flags = Flags::MOUSE2_TIMEOUT;
    let a = r.sample();
    stops(&a);
    ended(&a, RunState::Aborted, "mouse 2 stopped reporting");
    assert_eq!(r.status().mice.timeouts(), [false, true]);
    let (res, _) = r.command(Command::StartCalibration(Default::default()));
    assert!(matches!(res, Err(Refused::Fault(ref f)) if f.contains("mouse 2")), "{res:?}");
    r.flags = Flags::empty();
    r.sample();
    let (res, _) = r.command(Command::StartCalibration(Default::default()));
    assert_eq!(res, Ok(()), "recovery is automatic");
}

#[test]
fn mice_that_disagree_stop_the_run() {
    let mut r = Rig::ready();
    r.running();
    // Mouse 2 lifted: mouse 1 sees the robot move forward, mouse 2 nothing.
    r.counts = [[0, 10], [0, 0]];
    let mut hit = None;
    for _ in 0..40 {
        let a = r.period();
        if a.stops() {
            hit = Some(a);
            break;
        }
    }
    let a = hit.expect("the disagreement was never detected");
    ended(&a, RunState::Aborted, "the two mice disagree");
    let (res, _) = r.command(Command::StartCalibration(Default::default()));
    assert!(matches!(res, Err(Refused::Fault(_))), "{res:?}");
}

#[test]
fn the_estop_stops_latches_and_repeats_stop_until_cleared() {
    let mut r = Rig::ready();
    r.running();
    let (res, a) = r.command(Command::EStop);
    assert_eq!(res, Ok(()));
    stops(&a);
    ended(&a, RunState::Aborted, "e-stop");
    assert!(r.period().stops(), "Stop again on every tick while latched");
    assert!(r.status().estop);
    let path = Arc::new(Path::new(vec![Vec2::ZERO, Vec2::new(0.0, 1.0)]).unwrap());
    let start = || {
        Command::StartRun(Box::new(RunStart {
            id: 2,
            path_id: 1,
            path: path.clone(),
            cfg: RunConfig::default(),
            plan: None,
        }))
    };
    assert_eq!(r.command(start()).0, Err(Refused::EStop));
    assert_eq!(r.command(Command::EStopClear).0, Ok(()));
    assert!(!r.period().stops());
    assert_eq!(r.command(start()).0, Ok(()));
}

#[test]
fn a_stop_request_ends_only_the_named_run() {
    let mut r = Rig::ready();
    r.running();
    assert_eq!(r.command(Command::StopRun(99)).0, Err(Refused::NotRunning(99)));
    let (res, a) = r.command(Command::StopRun(7));
    assert_eq!(res, Ok(()));
    stops(&a);
    ended(&a, RunState::Aborted, "stopped by request");
    assert!(!r.sup.busy());
}

#[test]
fn asking_whether_a_run_may_start_changes_nothing() {
    let mut r = Rig::ready();
    let (res, a) = r.command(Command::MayStartRun);
    assert_eq!((res, a.send.len(), a.store.len(), r.sup.busy()), (Ok(()), 0, 0, false));
    r.running();
    let (res, a) = r.command(Command::MayStartRun);
    assert_eq!((res, a.send.len(), a.store.len()), (Err(Refused::Busy("run")), 0, 0));
    assert!(r.sup.busy(), "the run goes on");
    assert_eq!(r.command(Command::EStop).0, Ok(()));
    assert_eq!(r.command(Command::MayStartRun).0, Err(Refused::EStop));
}

#[test]
fn a_second_job_is_refused_while_one_runs() {
    let mut r = Rig::ready();
    r.running();
    assert_eq!(r.command(Command::StartCalibration(Default::default())).0, Err(Refused::Busy("run")));
    assert_eq!(r.command(Command::ResetPose(crate::geometry::Pose::ORIGIN)).0, Err(Refused::Busy("run")));
}

#[test]
fn a_finished_run_stops_the_motors_and_is_recorded_completed() {
    let mut r = Rig::ready();
    // A target where the robot already is: it settles and completes.
    let path = Arc::new(Path::new(vec![Vec2::ZERO]).unwrap());
    let cfg = RunConfig { reference: ReferenceKind::Step, ..RunConfig::default() };
    let (res, _) =
        r.command(Command::StartRun(Box::new(RunStart { id: 3, path_id: 1, path, cfg, plan: None })));
    assert_eq!(res, Ok(()));
    let mut end = None;
    for _ in 0..100 {
        let a = r.period();
        if a.store.iter().any(|x| matches!(x, Record::RunEnded(_))) {
            end = Some(a);
            break;
        }
    }
    let a = end.expect("the run never completed");
    stops(&a);
    ended(&a, RunState::Completed, "");
}

#[test]
fn a_calibration_stopped_early_is_handed_over_with_its_reason() {
    let mut r = Rig::ready();
    assert_eq!(r.command(Command::StartCalibration(Default::default())).0, Ok(()));
    let job = |r: &Rig| r.status().calibration.job.expect("a calibration job");
    assert_eq!(job(&r).state, JobState::Running);
    r.period();
    let (_, a) = r.command(Command::StopCalibration);
    stops(&a);
    let why = a.store.iter().find_map(|x| match x {
        Record::CalibrationEnded { stopped_because, .. } => Some(stopped_because.clone()),
        _ => None,
    });
    assert_eq!(why, Some(Some("stopped by request".to_string())));
    assert_eq!(job(&r), CalJob::fitting());
    assert_eq!(
        r.command(Command::CalibrationResult(Ok(CalibrationSaved {
            id: 4,
            name: "cal".into(),
            active: false
        })))
        .0,
        Ok(())
    );
    assert_eq!(job(&r), CalJob::done(4, "cal".into(), false));
}

#[test]
fn shutdown_stops_everything_refuses_new_jobs_and_waits_for_idle_motors() {
    let mut r = Rig::ready();
    r.running();
    let (_, a) = r.command(Command::Shutdown);
    stops(&a);
    ended(&a, RunState::Aborted, "shutting down");
    assert!(r.period().stops());
    assert_eq!(r.command(Command::StartCalibration(Default::default())).0, Err(Refused::ShuttingDown));
    assert!(!r.sup.idle_confirmed());
    r.flags = Flags::MOTORS_IDLE;
    r.sample();
    assert!(r.sup.idle_confirmed());
}

#[test]
fn stop_is_sent_once_per_batch() {
    let mut r = Rig::ready();
    r.running();
    // A reset and a mouse timeout in the same sample: one Stop.
    r.flags = Flags::RESET.with(Flags::MOUSE1_TIMEOUT);
    let a = r.sample();
    assert_eq!(a.send.iter().filter(|m| **m == HostMsg::Stop).count(), 1, "{:?}", a.send);
}

#[test]
fn run_commands_change_by_at_most_the_slew_limit_per_tick() {
    assert_eq!(slew([255, -255, 0, 10], [-255, 255, 30, 10], 64), [191, -191, 30, 10]);
    let mut r = Rig::ready();
    // A target 100 mm behind: the controller asks for full speed backward at once.
    let path = Arc::new(Path::new(vec![Vec2::ZERO, Vec2::new(0.0, -100.0)]).unwrap());
    let cfg = RunConfig { reference: ReferenceKind::Step, ..RunConfig::default() };
    r.command(Command::StartRun(Box::new(RunStart { id: 1, path_id: 1, path, cfg, plan: None }))).0.unwrap();
    let mut last = [0i16; 4];
    for _ in 0..10 {
        for m in r.period().send {
            if let HostMsg::SetPwm { duty, .. } = m {
                for (d, l) in duty.iter().zip(last) {
                    assert!((d - l).abs() <= DEFAULT_MAX_PWM_STEP as i16, "{last:?} → {duty:?}");
                }
                last = duty;
            }
        }
    }
    assert!(last.iter().any(|d| d.abs() > DEFAULT_MAX_PWM_STEP as i16), "it still gets there: {last:?}");
}

#[test]
fn the_bring_up_drives_one_wheel_at_a_time_and_stops_with_the_estop() {
    let mut r = Rig::ready();
    r.period();
    let (ok, _) = r.command(Command::StartDoctor(DoctorConfig { pwm: 250, ..DoctorConfig::default() }));
    assert!(matches!(ok, Err(Refused::Invalid(w)) if w.contains("`pwm`")));
    let (ok, _) = r.command(Command::StartDoctor(DoctorConfig::default()));
    assert_eq!(ok, Ok(()));
    assert_eq!(r.command(Command::ResetPose(Pose::ORIGIN)).0, Err(Refused::Busy("bring-up")));
    // The mice may disagree during the test (judging them is its job).
    r.counts = [[0, 50], [0, -50]];
    let mut driven = None;
    for _ in 0..60 {
        let a = r.period();
        assert!(!a.stops() || r.sup.doctor_job().is_some_and(|j| !matches!(j, DoctorJob::Running { .. })));
        if let Some(HostMsg::SetPwm { duty, .. }) =
            a.send.iter().find(|m| matches!(m, HostMsg::SetPwm { .. }))
            && *duty != [0; 4]
        {
            driven = Some(*duty);
            break;
        }
    }
    assert_eq!(driven, Some([150, 0, 0, 0]), "wheel 1 alone, forward");
    assert!(matches!(r.sup.doctor_job(), Some(DoctorJob::Running { .. })));
    let (_, a) = r.command(Command::EStop);
    assert!(a.stops());
    assert!(matches!(r.sup.doctor_job(), Some(DoctorJob::Failed { reason }) if reason.contains("e-stop")));
    assert!(!r.sup.busy());
}

#[test]
fn a_recorded_run_hands_over_its_start_every_sample_and_the_sample_behind_each_tick() {
    let mut r = Rig::ready();
    r.sup = Supervisor::new(
        SupervisorConfig { record_samples: true, ..SupervisorConfig::default() },
        ("paper".into(), Linearizer::paper()),
    );
    r.event(Event::PortOpened);
    r.bytes(&reply(PROTOCOL_VERSION, WATCHDOG_MS));
    r.counts = [[0, 3], [0, 3]];
    r.period();
    let path = Arc::new(Path::new(vec![Vec2::ZERO, Vec2::new(0.0, 100.0)]).unwrap());
    let (res, a) = r.command(Command::StartRun(Box::new(RunStart {
        id: 9,
        path_id: 1,
        path,
        cfg: RunConfig::default(),
        plan: None,
    })));
    assert_eq!(res, Ok(()));
    let Some(Record::RunStarted(start)) = a.store.first() else { panic!("no RunStarted: {:?}", a.store) };
    assert_eq!(
        (start.id, start.replay.prev_sample.map(|s| s.seq)),
        (9, Some(r.seq)),
        "the sample the next is differenced against"
    );
    assert_eq!(start.replay.state.pose, r.sup.pose());
    let a = r.period();
    let samples: Vec<u32> = a
        .store
        .iter()
        .filter_map(|x| match x {
            Record::Sample { run_id: 9, sample } => Some(sample.seq),
            _ => None,
        })
        .collect();
    assert_eq!(samples, vec![r.seq - 2, r.seq - 1, r.seq]);
    let seq = a.store.iter().find_map(|x| match x {
        Record::Telemetry(t) => Some(t.sample_seq),
        _ => None,
    });
    assert_eq!(seq, Some(Some(r.seq)), "the tick's pose includes the last sample");
    // Without `record_samples` (the lockstep harness) no samples are handed over.
    let mut plain = Rig::ready();
    plain.running();
    assert!(!plain.period().store.iter().any(|x| matches!(x, Record::Sample { .. })));
}

/// Every kind of ending short of the end says where the robot stopped —
/// how far from the end, how far along — in its stored reason.
#[test]
fn every_ending_short_of_the_end_names_where_it_stopped() {
    let every = [
        StopReason::LinkLost("write failed: EIO".into()),
        StopReason::LinkStale(Some(120.0)),
        StopReason::McuReset,
        StopReason::WatchdogTripped,
        StopReason::MouseTimeout(1),
        StopReason::MiceDisagree,
        StopReason::EStop,
        StopReason::Requested,
        StopReason::Shutdown,
        StopReason::MotionMismatch("it moved 180° away from the commanded direction".into()),
        StopReason::Diverging(55.0),
        StopReason::Stalled(10.0),
        StopReason::LocalizationGap(25, 125.0),
        StopReason::Storage("database or disk is full".into()),
    ];
    // A new kind of ending must be added above: this match says so.
    for reason in &every {
        match reason {
            StopReason::LinkLost(_)
            | StopReason::LinkStale(_)
            | StopReason::McuReset
            | StopReason::WatchdogTripped
            | StopReason::MouseTimeout(_)
            | StopReason::MiceDisagree
            | StopReason::EStop
            | StopReason::Requested
            | StopReason::Shutdown
            | StopReason::MotionMismatch(_)
            | StopReason::Diverging(_)
            | StopReason::Stalled(_)
            | StopReason::LocalizationGap(..)
            | StopReason::Storage(_) => {}
        }
    }
    let where_ = |a: &Actions| {
        let reason = a.store.iter().find_map(|r| match r {
            Record::RunEnded(e) => Some(e.reason.clone().unwrap_or_default()),
            _ => None,
        });
        reason.expect("the run ended")
    };
    for reason in every {
        let mut r = Rig::ready();
        r.running();
        let mut a = Actions::default();
        let kind = reason.to_string();
        r.sup.halt(reason, &mut a);
        let said = where_(&a);
        assert!(said.starts_with(&kind), "{said}");
        assert!(
            said.contains(" mm from the end, ") && said.ends_with(" of 100.0 mm along the path"),
            "{said}"
        );
    }
    // The run's own endings short of the end: a stall far from it, and a timeout.
    for (cfg, kind) in [
        (
            RunConfig { reference: ReferenceKind::Step, ..RunConfig::default() },
            "stalled outside the arrival radius",
        ),
        (
            RunConfig { reference: ReferenceKind::Step, timeout_s: Some(1.0), ..RunConfig::default() },
            "timeout after",
        ),
    ] {
        let mut r = Rig::ready();
        let path = Arc::new(Path::new(vec![Vec2::ZERO, Vec2::new(0.0, 100.0)]).unwrap());
        let (ok, _) =
            r.command(Command::StartRun(Box::new(RunStart { id: 8, path_id: 1, path, cfg, plan: None })));
        assert_eq!(ok, Ok(()));
        // The robot never moves (its mice count nothing).
        let ended =
            (0..400).map(|_| r.period()).find(|a| a.store.iter().any(|x| matches!(x, Record::RunEnded(_))));
        let said = where_(&ended.expect("the run ends"));
        assert!(said.starts_with(kind), "{said}");
        assert!(said.ends_with("100.0 mm from the end, 0.0 of 100.0 mm along the path"), "{said}");
    }
}

mod teleop;
