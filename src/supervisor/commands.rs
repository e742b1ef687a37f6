//! The commands users give — each arm its own method, so that what a
//! command may do, and when it is refused, reads in one place.

use super::{Actions, Command, Job, Record, Refused, StopReason, Supervisor};
use crate::calibrate::procedure::{CalibrationConfig, Calibrator};
use crate::control::linearizer::Linearizer;
use crate::doctor::{BringUp, DoctorConfig, DoctorJob};
use crate::robot::RobotDescription;
use crate::status::{CalJob, Tuning};

impl Supervisor {
    pub(super) fn command(&mut self, now_s: f64, c: Command, out: &mut Actions) -> Result<(), Refused> {
        match c {
            Command::StartRun(r) => self.start_run(&r, out),
            Command::MayStartRun => self.can_start(),
            Command::Teleop(t) => self.teleop(now_s, t, out),
            Command::StopTeleop => {
                if matches!(self.job, Some(Job::Teleop(_))) {
                    self.stop_motors(out);
                    self.end_job(Some(StopReason::Requested), out);
                }
                Ok(())
            }
            Command::StopRun(id) => self.stop_run(id, out),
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
            Command::Tune(id, t) => self.tune(id, t),
            Command::SetLinearizer(name, lin) => {
                self.set_linearizer(name, *lin);
                Ok(())
            }
            Command::SetModel(model) => {
                self.set_model(model);
                Ok(())
            }
            Command::SetRobot(robot) => self.set_robot(*robot),
            Command::StartDoctor(cfg) => self.start_doctor(cfg),
            Command::DoctorHandTurn(done) => self.doctor_hand_turn(done),
            Command::DoctorHandPush(length_mm) => self.doctor_hand_push(length_mm),
            Command::StopDoctor => self.stop_job_if(|j| matches!(j, Job::Doctor { .. }), out),
            Command::StartCalibration(cfg) => self.start_calibration(cfg),
            Command::StopCalibration => self.stop_job_if(|j| matches!(j, Job::Calibration { .. }), out),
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

    fn start_run(&mut self, r: &super::RunStart, out: &mut Actions) -> Result<(), Refused> {
        r.cfg.validate(self.linearizer.1.v_max_mm_s())?;
        self.can_start()?;
        tracing::info!(run = r.id, path = r.path_id, controller = r.cfg.controller.name(), "run started");
        if self.cfg.record_samples {
            out.store.push(Record::RunStarted(Box::new(self.recording_of(r))));
        }
        self.begin_run(r);
        Ok(())
    }

    fn stop_run(&mut self, id: i64, out: &mut Actions) -> Result<(), Refused> {
        match &self.job {
            Some(Job::Run { id: active, .. }) if *active == id => {
                self.halt(StopReason::Requested, out);
                Ok(())
            }
            _ => Err(Refused::NotRunning(id)),
        }
    }

    /// A stop of the bring-up or the calibration: only that job ends, and
    /// asking when it is not running is no error.
    fn stop_job_if(&mut self, which: fn(&Job) -> bool, out: &mut Actions) -> Result<(), Refused> {
        if self.job.as_ref().is_some_and(which) {
            self.halt(StopReason::Requested, out);
        }
        Ok(())
    }

    fn tune(&mut self, id: i64, t: Tuning) -> Result<(), Refused> {
        let v_max = self.linearizer.1.v_max_mm_s();
        let geometry = self.cfg.robot.geometry();
        match &mut self.job {
            Some(Job::Run { id: active, run, .. }) if *active == id => {
                t.validate(v_max)?;
                run.set_gains(t.gains());
                run.set_speed(t.speed_mm_s);
                run.set_controller(t.controller, geometry);
                Ok(())
            }
            _ => Err(Refused::NotRunning(id)),
        }
    }

    fn set_linearizer(&mut self, name: String, lin: Linearizer) {
        tracing::info!(calibration = %name, "linearizer changed");
        self.linearizer = (name, lin.capped(self.cfg.robot.v_max_mm_s));
    }

    fn set_robot(&mut self, robot: RobotDescription) -> Result<(), Refused> {
        self.idle()?;
        tracing::info!(robot = %robot.name, "robot description changed");
        self.linearizer.1 = self.linearizer.1.capped(robot.v_max_mm_s);
        self.cfg.robot = robot;
        let loc = self.localizer_config();
        self.session.localizer_mut().reconfigure(loc);
        Ok(())
    }

    fn start_doctor(&mut self, cfg: DoctorConfig) -> Result<(), Refused> {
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

    fn doctor_hand_turn(&mut self, done: bool) -> Result<(), Refused> {
        match &mut self.job {
            Some(Job::Doctor { bringup, .. }) => {
                let counts = done.then(|| self.session.mouse_counts());
                bringup.hand_turn_done(counts).map_err(|e| Refused::NotNow(e.into()))
            }
            _ => Err(Refused::NotNow("no bring-up is running".into())),
        }
    }

    fn doctor_hand_push(&mut self, length_mm: Option<f64>) -> Result<(), Refused> {
        if let Some(l) = length_mm {
            crate::doctor::procedure::PUSH_LENGTH.check(l)?;
        }
        match &mut self.job {
            Some(Job::Doctor { bringup, .. }) => {
                let pushed = length_mm.map(|l| (self.session.mouse_counts(), l));
                bringup.hand_push_done(pushed).map_err(Refused::NotNow)
            }
            _ => Err(Refused::NotNow("no bring-up is running".into())),
        }
    }

    fn start_calibration(&mut self, cfg: CalibrationConfig) -> Result<(), Refused> {
        cfg.validate()?;
        self.can_start()?;
        let cal = Calibrator::new(cfg, self.linearizer.1.clone());
        self.cal_job = Some(CalJob::running(cal.progress()));
        let first_seq = self.session.next_seq();
        self.job = Some(Job::Calibration { cal: Box::new(cal), first_seq });
        Ok(())
    }
}
