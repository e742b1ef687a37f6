//! The loop's jobs: starting, driving and ending runs and calibrations, and
//! the requests that steer them.

use firmware_proto::HostMsg;
use tokio::sync::oneshot;

use super::super::{CalJob, Command, Refused};
use super::{ControlLoop, Job};
use crate::calibrate::procedure::{CalCommand, Calibrator};
use crate::control::run::{Outcome, Run};
use crate::daemon::link::LinkState;
use crate::daemon::storage::StorageMsg;

impl ControlLoop {
    pub(super) fn abort_job(&mut self, reason: &str) {
        match self.job.take() {
            Some(Job::Run { id, mut run, .. }) => {
                run.abort(reason);
                self.finish_run(id, &run);
            }
            Some(Job::Calibration(cal)) => self.finish_calibration(*cal, Some(reason)),
            None => {}
        }
    }

    pub(super) fn finish_run(&mut self, id: i64, run: &Run) {
        let (state, reason) = match run.outcome() {
            Some(Outcome::Completed) => ("completed", None),
            Some(Outcome::Aborted(r)) => ("aborted", Some(r.clone())),
            Some(Outcome::Failed(r)) => ("failed", Some(r.clone())),
            None => ("aborted", Some("ended without an outcome".into())),
        };
        tracing::info!(
            run = id,
            state,
            reason = reason.as_deref().unwrap_or(""),
            iae = run.metrics().iae,
            "run ended"
        );
        self.db.send(StorageMsg::FinishRun { id, state: state.into(), reason, metrics: *run.metrics() });
        self.send(&HostMsg::Stop);
        self.last_pwm = [0; 4];
    }

    pub(super) fn finish_calibration(&mut self, cal: Calibrator, stopped_because: Option<&str>) {
        self.send(&HostMsg::Stop);
        self.last_pwm = [0; 4];
        let records = cal.records().to_vec();
        let complete = stopped_because.is_none();
        if let Some(why) = stopped_because {
            tracing::warn!(
                reason = why,
                steps = records.len(),
                "calibration stopped; fitting what was measured"
            );
        }
        self.cal_job = Some(CalJob::Fitting);
        let db = self.db.clone();
        let tx = self.cmd_tx.clone();
        tokio::task::spawn_blocking(move || {
            let name = format!("calibration {}", crate::daemon::storage::unix_now() as u64);
            let result = match crate::calibrate::build_file(&name, records, complete) {
                Ok(file) => match serde_json::to_string(&file) {
                    Ok(json) => {
                        let (reply, rx) = oneshot::channel();
                        db.send(StorageMsg::SaveCalibration {
                            name: name.clone(),
                            json,
                            activate: false,
                            reply,
                        });
                        match rx.blocking_recv() {
                            Ok(Ok(id)) => Ok((id, name)),
                            Ok(Err(e)) => Err(e.to_string()),
                            Err(_) => Err("storage stopped".into()),
                        }
                    }
                    Err(e) => Err(e.to_string()),
                },
                Err(e) => Err(format!("not enough data to fit: {e}")),
            };
            let _ = tx.blocking_send(Command::CalibrationResult(result));
        });
    }

    pub(super) fn command(&mut self, c: Command) {
        match c {
            Command::Status(reply) => {
                let _ = reply.send(Box::new(self.snapshot()));
            }
            Command::StartRun { id, path_id, path, cfg, reply } => {
                let r = self.can_start();
                if r.is_ok() {
                    let run = Run::new(path, cfg, self.cfg.geometry);
                    tracing::info!(
                        run = id,
                        path = path_id,
                        controller = cfg.controller.name(),
                        "run started"
                    );
                    self.job = Some(Job::Run { id, path_id, run: Box::new(run) });
                }
                let _ = reply.send(r);
            }
            Command::StopRun(id, reply) => {
                let active = matches!(&self.job, Some(Job::Run { id: a, .. }) if *a == id);
                if active {
                    self.abort_job("stopped by request");
                }
                let _ = reply.send(active);
            }
            Command::EStop => {
                self.estop = true;
                self.send(&HostMsg::Stop);
                self.last_pwm = [0; 4];
                self.abort_job("e-stop");
                tracing::warn!("E-STOP latched");
            }
            Command::EStopClear => {
                self.estop = false;
                tracing::info!("e-stop cleared");
            }
            Command::Tune(t) => {
                if let Some(Job::Run { run, .. }) = &mut self.job {
                    run.set_gains(t.gains);
                    run.set_speed(t.speed_mm_s);
                    run.set_controller(t.controller, self.cfg.geometry);
                }
            }
            Command::SetLinearizer(name, lin) => {
                tracing::info!(calibration = %name, "linearizer changed");
                self.linearizer = (name, lin);
            }
            Command::StartCalibration(cfg, reply) => {
                let r = self.can_start();
                if r.is_ok() {
                    self.job =
                        Some(Job::Calibration(Box::new(Calibrator::new(cfg, self.linearizer.1.clone()))));
                    self.cal_job = None;
                }
                let _ = reply.send(r);
            }
            Command::StopCalibration => {
                if let Some(Job::Calibration(cal)) = self.job.take() {
                    self.finish_calibration(*cal, Some("stopped by request"));
                }
            }
            Command::CalibrationResult(r) => {
                self.cal_job = Some(match r {
                    Ok((calibration_id, name)) => CalJob::Done { calibration_id, name },
                    Err(reason) => CalJob::Failed { reason },
                });
            }
            Command::ResetPose(pose, reply) => {
                let r = match &self.job {
                    Some(Job::Run { .. }) => Err(Refused::Busy("run")),
                    Some(Job::Calibration(_)) => Err(Refused::Busy("calibration")),
                    None => {
                        self.session.localizer_mut().reset(pose);
                        Ok(())
                    }
                };
                let _ = reply.send(r);
            }
            Command::Shutdown(_) => {}
        }
    }

    pub(super) fn can_start(&self) -> Result<(), Refused> {
        match &self.job {
            Some(Job::Run { .. }) => return Err(Refused::Busy("run")),
            Some(Job::Calibration(_)) => return Err(Refused::Busy("calibration")),
            None => {}
        }
        if self.estop {
            return Err(Refused::EStop);
        }
        if self.state != LinkState::Ready {
            return Err(Refused::NotReady(self.state.name()));
        }
        Ok(())
    }

    pub(super) fn drive(&mut self) {
        self.last_tick_out = None;
        if self.estop {
            self.send(&HostMsg::Stop);
            return;
        }
        if self.state != LinkState::Ready {
            return;
        }
        let pose = self.session.pose();
        // Jobs run on the robot's clock (its sample timestamps), not ours.
        let t = self.session.robot_time_s();
        let pwm = match &mut self.job {
            None => return,
            Some(Job::Run { run, .. }) => {
                let tick = run.tick(t, pose, &self.linearizer.1);
                self.last_tick_out = Some(tick);
                if run.outcome().is_some() {
                    if let Some(Job::Run { id, run, .. }) = self.job.take() {
                        self.finish_run(id, &run);
                    }
                    return;
                }
                tick.pwm
            }
            Some(Job::Calibration(cal)) => match cal.tick(t, pose) {
                CalCommand::Pwm(d) => {
                    self.cal_job = Some(CalJob::Running { progress: cal.progress() });
                    d
                }
                CalCommand::Done => {
                    if let Some(Job::Calibration(cal)) = self.job.take() {
                        self.finish_calibration(*cal, None);
                    }
                    return;
                }
            },
        };
        let msg = self.session.set_pwm(pwm);
        self.send(&msg);
        self.last_pwm = pwm;
    }
}
