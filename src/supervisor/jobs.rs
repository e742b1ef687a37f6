//! Jobs — a run, the bring-up, a calibration — from start to end: what
//! may start, each tick of each kind, and how each ends.

use super::motion;
use super::{
    Actions, Job, Record, Refused, ReplayStart, RunEnded, RunRecording, RunStart, StopReason, Supervisor,
    slew,
};
use crate::calibrate::procedure::CalCommand;
use crate::control::run::{Outcome, Run, RunTick};
use crate::doctor::DoctorJob;
use crate::doctor::procedure::Step;
use crate::robot::Actuation;
use crate::status::{CalJob, RunPhase, RunStatus};
use crate::telemetry::LinkPhase;

impl Supervisor {
    /// What a recording of run `r`, starting now, needs to replay it.
    pub(super) fn recording_of(&self, r: &RunStart) -> RunRecording {
        let lin = &self.linearizer.1;
        RunRecording {
            id: r.id,
            path_id: r.path_id,
            path: r.path.clone(),
            cfg: r.cfg,
            robot: self.cfg.robot.clone(),
            replay: ReplayStart {
                run_id: r.id,
                localizer: *self.session.localizer().config(),
                state: self.session.localizer().state(),
                prev_sample: self.session.last_sample().map(Into::into),
                first_seq: self.session.next_seq(),
                max_gap_samples: self.cfg.max_gap_samples,
                robot_time_us: self.session.robot_time_us(),
                abort_error_mm: self.cfg.abort_error_mm,
                max_pwm_step: self.cfg.max_pwm_step,
                degraded_loss: self.cfg.degraded_loss,
                motion_margin_pwm: self.cfg.motion_margin_pwm,
                period_s: self.cfg.period_s,
                stale_after_s: self.cfg.stale_after_s,
            },
            calibration: self.linearizer.0.clone(),
            curves: Actuation::ALL.map(|a| *lin.curve(a)),
            v_max_mm_s: lin.v_max_mm_s(),
            battery_ref_mv: lin.battery_ref_mv(),
            model: self.shadow.as_ref().and_then(|s| s.model_json()),
        }
    }

    /// Makes run `r` the active job, from the session as it stands (a
    /// started run and a replayed one alike).
    pub(super) fn begin_run(&mut self, r: &RunStart) {
        self.job = Some(Job::Run {
            id: r.id,
            path_id: r.path_id,
            run: Box::new(Run::planned(r.path.clone(), r.cfg, &self.cfg.robot, r.plan.as_deref())),
            first_seq: self.session.next_seq(),
            lost_at_start: self.session.stats().samples_lost,
            degraded: false,
            motion: Box::default(),
            last_pose: self.session.pose(),
            closest_mm: f64::INFINITY,
            stall: Default::default(),
        });
    }

    pub(super) fn idle(&self) -> Result<(), Refused> {
        match &self.job {
            Some(Job::Run { .. }) => Err(Refused::Busy("run")),
            Some(Job::Calibration { .. }) => Err(Refused::Busy("calibration")),
            Some(Job::Doctor { .. }) => Err(Refused::Busy("bring-up")),
            Some(Job::Teleop(_)) => Err(Refused::Busy("teleop session")),
            None => Ok(()),
        }
    }

    /// The bring-up starts whatever the mice do: judging them is its job.
    pub(super) fn can_start_bringup(&self) -> Result<(), Refused> {
        if self.shutting_down {
            return Err(Refused::ShuttingDown);
        }
        self.idle()?;
        if self.estop {
            return Err(Refused::EStop);
        }
        if self.link.phase != LinkPhase::Ready {
            return Err(Refused::NotReady(self.link.phase.name()));
        }
        Ok(())
    }

    pub(super) fn can_start(&self) -> Result<(), Refused> {
        self.can_start_bringup()?;
        if let Some(m) = self.mouse_timeout.iter().position(|t| *t) {
            return Err(Refused::Fault(format!(
                "{}: wait until it reports again",
                StopReason::MouseTimeout(m)
            )));
        }
        if self.session.localizer().mouse_fault() {
            return Err(Refused::Fault(format!("{}; check the mice", StopReason::MiceDisagree)));
        }
        if let Some(why) = &self.storage_fault {
            return Err(Refused::Fault(format!(
                "{}: free some space in the data directory, or check its disk",
                StopReason::Storage(why.clone())
            )));
        }
        Ok(())
    }

    /// One tick of the active job on the robot's clock (its sample
    /// timestamps), not the host's — but for a teleop session's lease,
    /// which runs on the host's clock `now_s` its commands arrive on.
    pub(super) fn drive(&mut self, now_s: f64, out: &mut Actions) {
        let t = self.session.robot_time_s();
        let duty = match &self.job {
            None => return,
            Some(Job::Teleop(_)) => self.drive_teleop(now_s, out),
            Some(Job::Run { .. }) => self.drive_run(t, out),
            Some(Job::Doctor { .. }) => self.drive_doctor(t, out),
            Some(Job::Calibration { .. }) => self.drive_calibration(t, out),
        };
        // `None`: the job ended this tick (its motors already stopped).
        let Some(duty) = duty else { return };
        let lim = self.cfg.robot.pwm_limit as i16;
        let duty = duty.map(|d| d.clamp(-lim, lim));
        out.send.push(self.session.set_pwm(self.cfg.robot.to_channels(duty)));
        self.pwm = duty;
    }

    /// A run's tick: the controller's command, judged by the checks that
    /// stop a run moving wrongly, slewed.
    fn drive_run(&mut self, t: f64, out: &mut Actions) -> Option<[i16; 4]> {
        let pose = self.session.pose();
        let geometry = self.cfg.robot.geometry();
        let lim = self.cfg.robot.pwm_limit as i16;
        let battery_mv = self.session.last_sample().map(|s| s.battery_mv as f64);
        let Some(Job::Run { run, motion, last_pose, closest_mm, stall, .. }) = &mut self.job else {
            return None;
        };
        let tick = run.tick(t, pose, &self.linearizer.1, battery_mv);
        if run.outcome().is_some() {
            self.stop_motors(out);
            self.end_job(None, out);
            return None;
        }
        let want = tick.pwm.map(|d| d.clamp(-lim, lim));
        let duty = slew(self.pwm, want, self.cfg.max_pwm_step);
        // The mice against the command: a wiring or mounting fault shows
        // as motion in another direction (judged on the commands that
        // should move a wheel).
        let moved = last_pose.to_robot(pose.pos - last_pose.pos);
        let turned = pose.heading_rad - last_pose.heading_rad;
        *last_pose = pose;
        let judged = motion::commands_that_move(
            &self.linearizer.1,
            tick.wheel_v_mm_s,
            duty,
            self.cfg.motion_margin_pwm,
        );
        let mismatch = motion.tick(&geometry, tick.wheel_v_mm_s, judged, self.cfg.period_s, moved, turned);
        // Diverging is measured from the closest approach so far: a
        // run may start away from its path and close in on it.
        *closest_mm = closest_mm.min(tick.error_mm);
        // Before the reference reaches the end; what happens after is
        // the run's own ending.
        let stalled = stall.tick(t, pose).filter(|_| !tick.target.at_end);
        let stop = if tick.error_mm > *closest_mm + self.cfg.abort_error_mm {
            Some(StopReason::Diverging(tick.error_mm))
        } else if let Some(m) = mismatch {
            Some(StopReason::MotionMismatch(m.0))
        } else {
            stalled.map(StopReason::Stalled)
        };
        if let Some(reason) = stop {
            self.halt(reason, out);
            return None;
        }
        self.last_tick = Some(RunTick { pwm: duty, ..tick });
        Some(duty)
    }

    /// The bring-up's tick: its next motion, or at its end the diagnosis.
    fn drive_doctor(&mut self, t: f64, out: &mut Actions) -> Option<[i16; 4]> {
        let counts = self.session.mouse_counts();
        let Some(Job::Doctor { bringup, start_pose, .. }) = &mut self.job else { return None };
        match bringup.tick(t, counts, self.mouse_timeout) {
            Step::Drive(d) => {
                self.doctor_job = Some(DoctorJob::Running { stage: bringup.stage() });
                Some(d)
            }
            Step::Done => {
                let evidence = bringup.evidence().clone();
                let start = *start_pose;
                self.stop_motors(out);
                self.session.localizer_mut().reset(start);
                let um = self.session.localizer().config().um_per_count;
                let diagnosis = crate::doctor::diagnose(&evidence, &self.cfg.robot, um);
                for f in &diagnosis.findings {
                    tracing::info!(severity = ?f.severity, "bring-up: {}", f.text);
                }
                self.doctor_job = Some(DoctorJob::Done { diagnosis: Box::new(diagnosis) });
                self.job = None;
                None
            }
        }
    }

    /// The calibration's tick: the procedure's next command.
    fn drive_calibration(&mut self, t: f64, out: &mut Actions) -> Option<[i16; 4]> {
        let pose = self.session.pose();
        let battery_mv = self.session.last_sample().map(|s| s.battery_mv as f64);
        let Some(Job::Calibration { cal, .. }) = &mut self.job else { return None };
        if let Some(mv) = battery_mv {
            cal.note_battery(mv);
        }
        match cal.tick(t, pose) {
            CalCommand::Pwm(d) => {
                self.cal_job = Some(CalJob::running(cal.progress()));
                Some(d)
            }
            CalCommand::Done => {
                self.stop_motors(out);
                self.end_job(None, out);
                None
            }
        }
    }

    /// Ends the job (if any): a run is recorded with its outcome — or
    /// aborted with `reason` — and a calibration handed over for fitting.
    pub(super) fn end_job(&mut self, reason: Option<StopReason>, out: &mut Actions) {
        self.last_tick = None;
        match self.job.take() {
            Some(Job::Run { id, path_id, mut run, lost_at_start, degraded, .. }) => {
                match &reason {
                    Some(r) if r.fails_the_run() => run.fail(r.to_string()),
                    Some(r) => run.abort(r.to_string()),
                    None => {}
                }
                let outcome =
                    run.outcome().cloned().unwrap_or(Outcome::Aborted("ended without an outcome".into()));
                let (state, why) = outcome.state();
                tracing::info!(
                    run = id,
                    state = state.name(),
                    reason = why.unwrap_or(""),
                    iae_mm_s = run.metrics().iae_mm_s,
                    "run ended"
                );
                let mut metrics = *run.metrics();
                let model_warning = self.shadow.as_ref().and_then(|s| {
                    s.fill(&mut metrics);
                    s.warning.clone()
                });
                self.last_run = Some(RunStatus {
                    state: RunPhase::from(state),
                    id: Some(id),
                    path_id: Some(path_id),
                    reason: why.map(str::to_string),
                    t_s: Some(metrics.duration_s),
                    metrics: Some(metrics.into()),
                    tuning: None,
                    model_warning: model_warning.clone(),
                });
                out.store.push(Record::RunEnded(RunEnded {
                    id,
                    state,
                    reason: why.map(str::to_string),
                    metrics,
                    samples_lost: self.session.stats().samples_lost - lost_at_start,
                    degraded,
                    model_warning,
                }));
            }
            Some(Job::Doctor { start_pose, .. }) => {
                self.session.localizer_mut().reset(start_pose);
                let reason = reason.map_or_else(|| "ended".to_string(), |r| r.to_string());
                tracing::warn!(%reason, "bring-up stopped");
                self.doctor_job = Some(DoctorJob::Failed { reason });
            }
            Some(Job::Teleop(job)) => {
                let why = reason.map_or_else(|| job.ending().to_string(), |r| r.to_string());
                tracing::info!(seconds = job.seconds(), "teleop session ended: {why}");
                self.last_teleop = Some(why);
            }
            Some(Job::Calibration { cal, .. }) => {
                let records = cal.records().to_vec();
                if let Some(r) = &reason {
                    tracing::warn!(reason = %r, steps = records.len(), "calibration stopped; fitting what was measured");
                }
                self.cal_job = Some(CalJob::fitting());
                out.store.push(Record::CalibrationEnded {
                    records,
                    stopped_because: reason.map(|r| r.to_string()),
                    activate: cal.config().activate,
                });
            }
            None => {}
        }
    }
}
