//! The shadow twin beside every run (sans-IO): the model of the robot
//! ([`crate::control::model`]) stepped each tick with the duties of the
//! period that just ended, placed at the measured pose when a run starts
//! and every [`HORIZON_S`], and its error against the measured pose.

use crate::control::model::{HORIZON_S, RobotModel, WARN_MM, WARN_WINDOWS};
use crate::geometry::{Pose, wrap_deg_180};

/// What the model says this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelView {
    /// The predicted pose.
    pub predicted: Pose,
    /// Distance of the prediction from the measured position, mm.
    pub error_mm: f64,
    /// Predicted heading minus measured, degrees.
    pub heading_error_deg: f64,
}

/// The model and what it said over the current run.
#[derive(Debug)]
pub struct Shadow {
    model: Box<dyn RobotModel>,
    run: Option<i64>,
    anchored_s: f64,
    /// This tick's view; `None` without a run.
    pub now: Option<ModelView>,
    /// The run's largest model error so far, mm.
    pub max_mm: f64,
    /// The run's latest model error, mm.
    pub last_mm: f64,
    /// The model error at the end of each of the run's windows, mm.
    windows_mm: Vec<f64>,
    /// The warning once the model error passed [`WARN_MM`], naming it.
    pub warning: Option<String>,
}

impl Shadow {
    /// Around `model`.
    pub fn new(model: Box<dyn RobotModel>) -> Self {
        Self {
            model,
            run: None,
            anchored_s: 0.0,
            now: None,
            max_mm: 0.0,
            last_mm: 0.0,
            windows_mm: Vec::new(),
            warning: None,
        }
    }

    /// Writes the run's model errors so far into `m`.
    pub fn fill(&self, m: &mut crate::control::metrics::TrackingMetrics) {
        m.model_error_max_mm = Some(self.max_mm);
        m.model_error_end_mm = Some(self.last_mm);
        m.model_error_median_mm = Some(self.median_mm());
    }

    /// The model as JSON, for a recording.
    pub fn model_json(&self) -> Option<String> {
        self.model.to_json()
    }

    /// The median of the run's window-end model errors so far, mm (0
    /// before the first window ends): robust to the odd window around a
    /// wheel starting from rest, which a model from steps sees less well.
    pub fn median_mm(&self) -> f64 {
        median(&self.windows_mm)
    }

    /// One tick at `now_s`: `applied` were the channel duties over the
    /// `period_s` that just ended, `measured` is the estimate now, `run` the
    /// run being driven (if any), `run_t_s` its time.
    pub fn tick(
        &mut self,
        now_s: f64,
        run: Option<(i64, f64)>,
        applied: [i16; 4],
        period_s: f64,
        measured: Pose,
    ) {
        let predicted = self.model.step(applied, period_s);
        let id = run.map(|r| r.0);
        if id != self.run || id.is_none() {
            // A new run (or none): the model starts from where the robot is.
            self.run = id;
            self.model.set_pose(measured);
            self.anchored_s = now_s;
            (self.max_mm, self.last_mm, self.warning) = (0.0, 0.0, None);
            self.windows_mm.clear();
            self.now = id.map(|_| ModelView { predicted: measured, error_mm: 0.0, heading_error_deg: 0.0 });
            return;
        }
        let error_mm = (predicted.pos - measured.pos).norm();
        let heading_error_deg = wrap_deg_180((predicted.heading_rad - measured.heading_rad).to_degrees());
        self.now = Some(ModelView { predicted, error_mm, heading_error_deg });
        self.max_mm = self.max_mm.max(error_mm);
        self.last_mm = error_mm;
        if now_s - self.anchored_s >= HORIZON_S - 1e-9 {
            self.windows_mm.push(error_mm);
            let m = median(&self.windows_mm);
            let judged = self.model.knows_each_wheel();
            if judged && self.windows_mm.len() >= WARN_WINDOWS && m > WARN_MM && self.warning.is_none() {
                let at = run.map_or(0.0, |r| r.1);
                self.warning = Some(format!(
                    "the robot no longer moves as its model predicts: over the run's {} windows of {HORIZON_S:.0} s \
                     so far the fitted twin's prediction ended a median {m:.1} mm from the measured pose ({at:.1} s \
                     into the run; limit {WARN_MM} mm): a weaker motor, a low battery, another floor? calibrate \
                     again",
                    self.windows_mm.len()
                ));
            }
            self.model.set_pose(measured);
            self.anchored_s = now_s;
        }
    }
}

fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Vec2;

    /// Moves forward at a fixed speed whatever it is told.
    #[derive(Debug)]
    struct Forward {
        pose: Pose,
        v_mm_s: f64,
    }

    impl RobotModel for Forward {
        fn set_pose(&mut self, pose: Pose) {
            self.pose = pose;
        }
        fn step(&mut self, _: [i16; 4], dt_s: f64) -> Pose {
            self.pose.pos.y += self.v_mm_s * dt_s;
            self.pose
        }
        fn knows_each_wheel(&self) -> bool {
            true
        }
    }

    #[test]
    fn the_error_grows_over_a_window_then_starts_again_and_a_run_resets_it() {
        let mut s = Shadow::new(Box::new(Forward { pose: Pose::ORIGIN, v_mm_s: 2.0 }));
        let still = Pose::ORIGIN;
        s.tick(0.0, Some((1, 0.0)), [0; 4], 0.015, still);
        assert_eq!(s.now.unwrap().error_mm, 0.0, "placed where the robot is");
        let (mut t, mut k) = (0.0, 0);
        let mut before_first_end = 0.0;
        // The robot stands, the model drives on at 2 mm/s: 2 mm per second
        // of each window, then placed again.
        while s.windows_mm.len() < WARN_WINDOWS {
            k += 1;
            t = k as f64 * 0.015;
            s.tick(t, Some((1, t)), [0; 4], 0.015, still);
            if s.windows_mm.is_empty() {
                before_first_end = s.now.unwrap().error_mm;
            }
            assert!(k < 10_000);
        }
        let window = 2.0 * HORIZON_S;
        assert!((before_first_end - window).abs() < 0.1, "{before_first_end} of {window}");
        assert!(s.windows_mm.iter().all(|e| (e - window).abs() < 0.1), "{:?}", s.windows_mm);
        assert!((s.median_mm() - window).abs() < 0.1 && s.max_mm < window + 0.1);
        // 2 mm/s × 5 s = 10 mm a window, past the limit: a warning naming it.
        assert!(window > WARN_MM);
        let w = s.warning.clone().expect("warned once the windows are in");
        assert!(w.contains("no longer moves as its model predicts") && w.contains("median 10.0 mm"), "{w}");
        // No run: nothing to say, and the next run starts afresh.
        s.tick(t + 0.015, None, [0; 4], 0.015, Pose { pos: Vec2::new(5.0, 5.0), heading_rad: 0.0 });
        assert!(s.now.is_none() && s.max_mm == 0.0 && s.warning.is_none() && s.median_mm() == 0.0);
    }

    #[test]
    fn a_model_that_matches_is_never_warned_about() {
        let mut s = Shadow::new(Box::new(Forward { pose: Pose::ORIGIN, v_mm_s: 10.0 }));
        for k in 0..5000 {
            let t = k as f64 * 0.015;
            let measured = Pose { pos: Vec2::new(0.0, 10.0 * t), heading_rad: 0.0 };
            s.tick(t, Some((7, t)), [0; 4], 0.015, measured);
        }
        assert!(s.max_mm < 0.2 && s.warning.is_none(), "{} {:?}", s.max_mm, s.warning);
    }
}
