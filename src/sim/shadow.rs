//! The shadow twin: the twin fitted from the active calibration
//! ([`super::fit`]), its plant alone — no firmware, no mice, no link — stepped
//! with the duties the robot gets, for the supervisor's model error
//! ([`crate::control::model`]). A tick's worth of plant steps costs a few
//! microseconds.

use super::config::TwinConfig;
use super::fit::fit_plant;
use super::plant::Plant;
use crate::calibrate::file::CalibrationFile;
use crate::control::model::RobotModel;
use crate::geometry::Pose;
use crate::robot::RobotDescription;

/// The plant of a twin, driven open loop.
#[derive(Debug, Clone)]
pub struct ShadowTwin {
    plant: Plant,
    /// The twin it is the plant of, as JSON (for a recording).
    json: Option<String>,
    /// Its motors are fitted one by one (single-wheel steps).
    per_wheel: bool,
}

impl ShadowTwin {
    /// The plant of `twin` (its faults and the link play no part), without
    /// its random slip: a prediction is the mean motion, and a model whose
    /// noise generator had run longer (the daemon's, between runs) would
    /// not be the one a replay starts afresh.
    pub fn new(twin: &TwinConfig) -> Self {
        let mut twin = twin.clone();
        twin.actuators.slip_sigma = 0.0;
        Self {
            plant: Plant::new(&twin),
            json: serde_json::to_string(&twin).ok(),
            per_wheel: twin.actuators.wheel_v_mm_s.is_some(),
        }
    }

    /// A shadow twin from a recording's `model.json` (a twin config).
    pub fn from_json(json: &str) -> Result<Self, serde_json::Error> {
        let twin: TwinConfig = serde_json::from_str(json)?;
        Ok(Self::new(&twin))
    }

    /// The shadow of the twin fitted from `file` for `robot`, boxed for the
    /// supervisor; `None` when the file holds no steps to fit (the paper's
    /// curves, an uploaded file without traces): then no model error.
    pub fn fitted(file: &CalibrationFile, robot: &RobotDescription) -> Option<Box<dyn RobotModel>> {
        match fit_plant(file, robot) {
            Ok(fit) => Some(Box::new(Self::new(&fit.twin))),
            Err(e) => {
                tracing::info!("no shadow twin for calibration {:?}: {e}", file.name);
                None
            }
        }
    }
}

impl RobotModel for ShadowTwin {
    fn set_pose(&mut self, pose: Pose) {
        self.plant.set_pose(pose);
    }

    /// The whole number of physics steps nearest `dt_s`: the same count
    /// for the same period however long the model has run, so that a
    /// replay, which starts its model afresh, steps it as the daemon did
    /// (a carried remainder drifts with rounding over hours of ticks).
    fn step(&mut self, channel_duty: [i16; 4], dt_s: f64) -> Pose {
        let n = (dt_s.max(0.0) / self.plant.dt_s()).round() as usize;
        for _ in 0..n {
            self.plant.step(channel_duty);
        }
        self.plant.pose()
    }

    fn to_json(&self) -> Option<String> {
        self.json.clone()
    }

    fn knows_each_wheel(&self) -> bool {
        self.per_wheel
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Vec2;

    #[test]
    fn it_drives_like_the_twin_and_is_placed_where_it_is_told() {
        let twin = TwinConfig::ideal();
        let mut s = ShadowTwin::new(&twin);
        s.set_pose(Pose { pos: Vec2::new(100.0, 0.0), heading_rad: 0.0 });
        let mut p = Pose::ORIGIN;
        // All four wheels forward for 2 s, in 15 ms ticks.
        for _ in 0..134 {
            p = s.step([150; 4], 0.015);
        }
        // Forward, a little to the side (the two pairs run at their own speeds).
        assert!(p.pos.y > 20.0 && (p.pos.x - 100.0).abs() < 0.1 * p.pos.y, "{p:?}");
        let mut plant = Plant::new(&twin);
        for _ in 0..(134.0 * 0.015 / plant.dt_s()).round() as usize {
            plant.step([150; 4]);
        }
        let moved = plant.pose().pos - p.pos + Vec2::new(100.0, 0.0);
        assert!(moved.norm() < 0.5, "the same plant: {:?} vs {p:?}", plant.pose());
    }
}
