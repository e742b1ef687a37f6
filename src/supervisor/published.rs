//! What the supervisor publishes: the status, the run's state, this tick.

use std::sync::Arc;

use super::{Job, Supervisor};
use crate::control::path::Path;
use crate::control::run::RunTick;
use crate::doctor::DoctorJob;
use crate::status::{
    CalibrationStatus, DoctorStatus, JobState, LinkStatus, LoopTiming, MiceStatus, MouseStatus, PortStatus,
    RunPhase, RunStatus, Status, Tuning,
};
use crate::telemetry::{LinkPhase, Tick};

impl Supervisor {
    /// The published state ([`Status`]), with the two parts only the
    /// loop's I/O knows: the port's counters and the loop's timing.
    pub fn status(&self, port: &PortStatus, control_loop: LoopTiming) -> Status {
        let stats = self.session.stats();
        let sample = self.session.last_sample();
        let loc = self.session.localizer();
        let counts = self.session.mouse_counts();
        let mouse = |m: usize| MouseStatus {
            counts_x: counts[m][0],
            counts_y: counts[m][1],
            timeout: self.mouse_timeout[m],
        };
        Status {
            link: LinkStatus {
                state: self.link.phase,
                port: port.port.clone(),
                handshakes: self.link.handshakes,
                reconnects: self.link.handshakes.saturating_sub(1).max(port.reopens),
                late_deliveries: self.link.late_deliveries,
                frames_ok: stats.decoder.frames_ok,
                frames_bad: stats.decoder.frames_bad(),
                bytes_in: port.bytes_in,
                bytes_out: port.bytes_out,
                samples: stats.samples,
                samples_lost: stats.samples_lost,
                writes_dropped: port.writes_dropped,
                loss_fraction: self.session.loss_fraction(),
                degraded: self.degraded(),
                last_error: port.last_error.clone(),
                battery_mv: sample.map(|s| s.battery_mv),
                firmware: self.session.hello_reply().map(|h| {
                    let [a, b, c] = h.firmware_version;
                    format!("{a}.{b}.{c}")
                }),
                robot_protocol: self.link.robot_version,
            },
            control_loop,
            pose: self.session.pose().into(),
            mice: MiceStatus {
                residual_mm: loc.residual_mm(),
                disagree: loc.mouse_fault(),
                um_per_count: loc.config().um_per_count,
                mouse1: mouse(0),
                mouse2: mouse(1),
            },
            run: self.run_status(),
            teleop: self.teleop_status(),
            calibration: CalibrationStatus {
                name: self.linearizer.0.clone(),
                v_max_mm_s: self.linearizer.1.v_max_mm_s(),
                job: self.cal_job.clone(),
            },
            doctor: self.doctor_status(),
            estop: self.estop,
            faults: self.faults(),
        }
    }

    /// The bring-up in brief.
    fn doctor_status(&self) -> DoctorStatus {
        let at = |state| DoctorStatus { state, stage: None, faults: None, reason: None };
        match &self.doctor_job {
            None => at(JobState::Idle),
            Some(DoctorJob::Running { stage }) => {
                DoctorStatus { stage: Some(stage.label()), ..at(JobState::Running) }
            }
            Some(DoctorJob::Done { diagnosis }) => {
                let faults =
                    diagnosis.findings.iter().filter(|f| f.severity == crate::doctor::Severity::Fault);
                DoctorStatus { faults: Some(faults.count() as u32), ..at(JobState::Done) }
            }
            Some(DoctorJob::Failed { reason }) => {
                DoctorStatus { reason: Some(reason.clone()), ..at(JobState::Failed) }
            }
        }
    }

    /// The running run's path.
    pub fn run_path(&self) -> Option<&Arc<Path>> {
        match &self.job {
            Some(Job::Run { run, .. }) => Some(run.path()),
            _ => None,
        }
    }

    /// The PWM commanded now, wheel 1 first (0 after any stop).
    pub fn pwm(&self) -> [i16; 4] {
        self.pwm
    }

    /// Whether localization is degraded: too many samples lost lately.
    pub fn degraded(&self) -> bool {
        self.session.loss_fraction() > self.cfg.degraded_loss
    }

    /// Every fault that keeps a job from starting, in words.
    pub fn faults(&self) -> Vec<String> {
        let mut f = Vec::new();
        if self.link.phase != LinkPhase::Ready {
            f.push(format!("the robot link is {}", self.link.phase.name()));
        }
        if self.estop {
            f.push("the e-stop is latched".into());
        }
        for m in 0..2 {
            if self.mouse_timeout[m] {
                f.push(format!("mouse {} is not reporting", m + 1));
            }
        }
        if self.session.localizer().mouse_fault() {
            f.push("the two mice disagree (one lifted or slipping)".into());
        }
        if let Some(why) = &self.storage_fault {
            f.push(format!("storage: {why}"));
        }
        f
    }

    /// The running run with its figures so far, else how the last one
    /// ended, else idle.
    pub(super) fn run_status(&self) -> RunStatus {
        match &self.job {
            Some(Job::Run { id, path_id, run, .. }) => {
                let mut metrics = *run.metrics();
                if let Some(s) = &self.shadow {
                    s.fill(&mut metrics);
                }
                RunStatus {
                    state: RunPhase::Running,
                    id: Some(*id),
                    path_id: Some(*path_id),
                    reason: None,
                    t_s: Some(metrics.duration_s),
                    metrics: Some(metrics.into()),
                    tuning: Some(Tuning::of(run.config())),
                    model_warning: self.shadow.as_ref().and_then(|s| s.warning.clone()),
                }
            }
            _ => self.last_run.clone().unwrap_or(RunStatus {
                state: RunPhase::Idle,
                id: None,
                path_id: None,
                reason: None,
                t_s: None,
                metrics: None,
                tuning: None,
                model_warning: None,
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
        let teleop = match &self.job {
            Some(Job::Teleop(j)) => Some(j.tick_view()),
            _ => None,
        };
        let wheels = teleop.map(|t| t.3).or(k.map(|k: RunTick| k.wheel_v_mm_s));
        let [v1_mm_s, v2_mm_s, v3_mm_s, v4_mm_s] = wheels.unwrap_or([0.0; 4]);
        let [pwm1, pwm2, pwm3, pwm4] = self.pwm;
        let model = self.shadow.as_ref().and_then(|s| s.now).filter(|_| run_id.is_some());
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
            cmd_vx_mm_s: teleop.map(|t| t.0.vx_mm_s),
            cmd_vy_mm_s: teleop.map(|t| t.0.vy_mm_s),
            cmd_omega_deg_s: teleop.map(|t| t.0.omega_deg_s),
            meas_vx_mm_s: teleop.map(|t| t.1.vx_mm_s),
            meas_vy_mm_s: teleop.map(|t| t.1.vy_mm_s),
            meas_omega_deg_s: teleop.map(|t| t.1.omega_deg_s),
            teleop_lease_until_s: teleop.map(|t| t.2),
            model_x_mm: model.map(|m| m.predicted.pos.x),
            model_y_mm: model.map(|m| m.predicted.pos.y),
            model_heading_deg: model.map(|m| m.predicted.heading_deg()),
            model_error_mm: model.map(|m| m.error_mm),
        }
    }
}
