//! Jobs — a run or a calibration — from start to end, and the commands
//! that steer them.

use super::{
    Actions, Command, DoctorJob, Job, LinkPhase, Record, Refused, ReplayStart, RunRecording, RunStart,
    StopReason, Supervisor,
};
use crate::calibrate::procedure::{CalCommand, Calibrator};
use crate::control::run::{Outcome, Run, RunTick};
use crate::doctor::BringUp;
use crate::doctor::procedure::Step;
use crate::robot::Actuation;
use crate::status::{CalJob, RunPhase, RunStatus, Tuning};
use crate::telemetry::Tick;

impl Supervisor {
    pub(super) fn command(&mut self, _now_s: f64, c: Command, out: &mut Actions) -> Result<(), Refused> {
        match c {
            Command::StartRun(r) => {
                r.cfg.validate(self.linearizer.1.v_max_mm_s())?;
                self.can_start()?;
                tracing::info!(
                    run = r.id,
                    path = r.path_id,
                    controller = r.cfg.controller.name(),
                    "run started"
                );
                if self.cfg.record_samples {
                    out.store.push(Record::RunStarted(Box::new(self.recording_of(&r))));
                }
                self.begin_run(&r);
                Ok(())
            }
            Command::StopRun(id) => match &self.job {
                Some(Job::Run { id: active, .. }) if *active == id => {
                    self.halt(StopReason::Requested, out);
                    Ok(())
                }
                _ => Err(Refused::NotRunning(id)),
            },
            Command::EStop => {
                self.estop = true;
                self.halt(StopReason::EStop, out);
                tracing::warn!("E-STOP latched");
                Ok(())
            }
            Command::EStopClear => {
                if self.estop {
                    tracing::info!("e-stop cleared");
                }
                self.estop = false;
                Ok(())
            }
            Command::Tune(id, t) => match &mut self.job {
                Some(Job::Run { id: active, run, .. }) if *active == id => {
                    t.validate(self.linearizer.1.v_max_mm_s())?;
                    run.set_gains(t.gains());
                    run.set_speed(t.speed_mm_s);
                    run.set_controller(t.controller, self.cfg.robot.geometry());
                    Ok(())
                }
                _ => Err(Refused::NotRunning(id)),
            },
            Command::SetLinearizer(name, lin) => {
                tracing::info!(calibration = %name, "linearizer changed");
                self.linearizer = (name, lin.capped(self.cfg.robot.v_max_mm_s));
                Ok(())
            }
            Command::SetRobot(robot) => {
                self.idle()?;
                tracing::info!(robot = %robot.name, "robot description changed");
                self.linearizer.1 = self.linearizer.1.capped(robot.v_max_mm_s);
                self.cfg.robot = *robot;
                let loc = self.localizer_config();
                self.session.localizer_mut().reconfigure(loc);
                Ok(())
            }
            Command::StartDoctor(cfg) => {
                cfg.validate()?;
                self.can_start_bringup()?;
                tracing::info!(pwm = cfg.pwm, "bring-up started");
                let bringup = BringUp::new(cfg);
                self.doctor_job = Some(DoctorJob::Running { stage: bringup.stage() });
                let first_seq = self.session.next_seq();
                let start_pose = self.session.pose();
                self.job = Some(Job::Doctor { bringup: Box::new(bringup), first_seq, start_pose });
                Ok(())
            }
            Command::DoctorHandTurn(done) => match &mut self.job {
                Some(Job::Doctor { bringup, .. }) => {
                    let counts = done.then(|| self.session.mouse_counts());
                    bringup.hand_turn_done(counts).map_err(|e| Refused::NotNow(e.into()))
                }
                _ => Err(Refused::NotNow("no bring-up is running".into())),
            },
            Command::StopDoctor => {
                if matches!(self.job, Some(Job::Doctor { .. })) {
                    self.halt(StopReason::Requested, out);
                }
                Ok(())
            }
            Command::StartCalibration(cfg) => {
                cfg.validate()?;
                self.can_start()?;
                let cal = Calibrator::new(cfg, self.linearizer.1.clone());
                self.cal_job = Some(CalJob::running(cal.progress()));
                let first_seq = self.session.next_seq();
                self.job = Some(Job::Calibration { cal: Box::new(cal), first_seq });
                Ok(())
            }
            Command::StopCalibration => {
                if matches!(self.job, Some(Job::Calibration { .. })) {
                    self.halt(StopReason::Requested, out);
                }
                Ok(())
            }
            Command::CalibrationResult(r) => {
                self.cal_job = Some(match r {
                    Ok(s) => CalJob::done(s.id, s.name, s.active),
                    Err(reason) => CalJob::failed(reason),
                });
                Ok(())
            }
            Command::ResetPose(pose) => {
                self.idle()?;
                self.session.localizer_mut().reset(pose);
                Ok(())
            }
            Command::Shutdown => {
                self.shutting_down = true;
                self.halt(StopReason::Shutdown, out);
                Ok(())
            }
        }
    }

    /// What a recording of run `r`, starting now, needs to replay it.
    fn recording_of(&self, r: &RunStart) -> RunRecording {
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
                period_s: self.cfg.period_s,
                stale_after_s: self.cfg.stale_after_s,
            },
            calibration: self.linearizer.0.clone(),
            curves: Actuation::ALL.map(|a| *lin.curve(a)),
            v_max_mm_s: lin.v_max_mm_s(),
            battery_ref_mv: lin.battery_ref_mv(),
        }
    }

    /// Makes run `r` the active job, from the session as it stands (a
    /// started run and a replayed one alike).
    pub(super) fn begin_run(&mut self, r: &RunStart) {
        self.job = Some(Job::Run {
            id: r.id,
            path_id: r.path_id,
            run: Box::new(Run::new(r.path.clone(), r.cfg, &self.cfg.robot)),
            first_seq: self.session.next_seq(),
            lost_at_start: self.session.stats().samples_lost,
            degraded: false,
            motion: Box::default(),
            last_pose: self.session.pose(),
            closest_mm: f64::INFINITY,
            stall: Default::default(),
        });
    }

    fn idle(&self) -> Result<(), Refused> {
        match &self.job {
            Some(Job::Run { .. }) => Err(Refused::Busy("run")),
            Some(Job::Calibration { .. }) => Err(Refused::Busy("calibration")),
            Some(Job::Doctor { .. }) => Err(Refused::Busy("bring-up")),
            None => Ok(()),
        }
    }

    /// The bring-up starts whatever the mice do: judging them is its job.
    fn can_start_bringup(&self) -> Result<(), Refused> {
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

    fn can_start(&self) -> Result<(), Refused> {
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
    /// timestamps), not the host's.
    pub(super) fn drive(&mut self, out: &mut Actions) {
        let pose = self.session.pose();
        let t = self.session.robot_time_s();
        let lim = self.cfg.robot.pwm_limit as i16;
        let geometry = self.cfg.robot.geometry();
        let duty = match &mut self.job {
            None => return,
            Some(Job::Run { run, motion, last_pose, closest_mm, stall, .. }) => {
                let battery_mv = self.session.last_sample().map(|s| s.battery_mv as f64);
                let tick = run.tick(t, pose, &self.linearizer.1, battery_mv);
                if run.outcome().is_some() {
                    self.stop_motors(out);
                    self.end_job(None, out);
                    return;
                }
                // The mice against the command: a wiring or mounting fault
                // shows as motion in another direction.
                let moved = last_pose.to_robot(pose.pos - last_pose.pos);
                let turned = pose.heading_rad - last_pose.heading_rad;
                *last_pose = pose;
                let mismatch = motion.tick(&geometry, tick.wheel_v_mm_s, self.cfg.period_s, moved, turned);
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
                    return;
                }
                let want = tick.pwm.map(|d| d.clamp(-lim, lim));
                let duty = super::slew(self.pwm, want, self.cfg.max_pwm_step);
                let tick = RunTick { pwm: duty, ..tick };
                self.last_tick = Some(tick);
                duty
            }
            Some(Job::Doctor { bringup, start_pose, .. }) => {
                match bringup.tick(t, self.session.mouse_counts(), self.mouse_timeout) {
                    Step::Drive(d) => {
                        self.doctor_job = Some(DoctorJob::Running { stage: bringup.stage() });
                        d.map(|d| d.clamp(-lim, lim))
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
                        return;
                    }
                }
            }
            Some(Job::Calibration { cal, .. }) => {
                if let Some(s) = self.session.last_sample() {
                    cal.note_battery(s.battery_mv as f64);
                }
                match cal.tick(t, pose) {
                    CalCommand::Pwm(d) => {
                        self.cal_job = Some(CalJob::running(cal.progress()));
                        d.map(|d| d.clamp(-lim, lim))
                    }
                    CalCommand::Done => {
                        self.stop_motors(out);
                        self.end_job(None, out);
                        return;
                    }
                }
            }
        };
        out.send.push(self.session.set_pwm(self.cfg.robot.to_channels(duty)));
        self.pwm = duty;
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
                self.last_run = Some(RunStatus {
                    state: RunPhase::from(state),
                    id: Some(id),
                    path_id: Some(path_id),
                    reason: why.map(str::to_string),
                    t_s: Some(run.metrics().duration_s),
                    metrics: Some((*run.metrics()).into()),
                    tuning: None,
                });
                out.store.push(Record::RunEnded {
                    id,
                    state,
                    reason: why.map(str::to_string),
                    metrics: *run.metrics(),
                    samples_lost: self.session.stats().samples_lost - lost_at_start,
                    degraded,
                });
            }
            Some(Job::Doctor { start_pose, .. }) => {
                self.session.localizer_mut().reset(start_pose);
                let reason = reason.map_or_else(|| "ended".to_string(), |r| r.to_string());
                tracing::warn!(%reason, "bring-up stopped");
                self.doctor_job = Some(DoctorJob::Failed { reason });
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

    /// The running run with its figures so far, else how the last one
    /// ended, else idle.
    pub(super) fn run_status(&self) -> RunStatus {
        match &self.job {
            Some(Job::Run { id, path_id, run, .. }) => RunStatus {
                state: RunPhase::Running,
                id: Some(*id),
                path_id: Some(*path_id),
                reason: None,
                t_s: Some(run.metrics().duration_s),
                metrics: Some((*run.metrics()).into()),
                tuning: Some(Tuning::of(run.config())),
            },
            _ => self.last_run.clone().unwrap_or(RunStatus {
                state: RunPhase::Idle,
                id: None,
                path_id: None,
                reason: None,
                t_s: None,
                metrics: None,
                tuning: None,
            }),
        }
    }

    /// This tick as published: the pose and the commands, and while a run
    /// drives its reference, error and time.
    pub(super) fn tick_now(&self, now_s: f64) -> Tick {
        let (run_id, k) = match (&self.job, self.last_tick) {
            (Some(Job::Run { id, .. }), Some(k)) => (Some(*id), Some(k)),
            _ => (None, None),
        };
        let pose = self.session.pose();
        let [v1_mm_s, v2_mm_s, v3_mm_s, v4_mm_s] = k.map_or([0.0; 4], |k: RunTick| k.wheel_v_mm_s);
        let [pwm1, pwm2, pwm3, pwm4] = self.pwm;
        Tick {
            t_s: now_s,
            run_id,
            run_t_s: k.map(|k| k.t_s),
            x_mm: pose.pos.x,
            y_mm: pose.pos.y,
            heading_deg: pose.heading_deg(),
            ref_x_mm: k.map(|k| k.target.pos.x),
            ref_y_mm: k.map(|k| k.target.pos.y),
            error_mm: k.map(|k| k.error_mm),
            ref_heading_deg: k.map(|k| crate::geometry::wrap_deg_180(k.target.heading_rad.to_degrees())),
            heading_error_deg: k.map(|k| k.heading_error_deg),
            v1_mm_s,
            v2_mm_s,
            v3_mm_s,
            v4_mm_s,
            pwm1,
            pwm2,
            pwm3,
            pwm4,
            rotating: k.is_some_and(|k| k.rotating),
            degraded: self.degraded(),
            estop: self.estop,
            link_state: self.link.phase,
            sample_seq: self.session.last_sample().map(|s| s.seq),
        }
    }
}
