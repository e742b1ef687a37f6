//! Localization from two ball mice (`docs/method.md` §2).
//!
//! Mouse 1 sits at the robot's centre, mouse 2 a distance D ahead of it;
//! both report displacement in the robot frame. For a rigid body moving with
//! a constant twist over a sample, the two readings are exactly
//!
//! ```text
//! mouse 1: (dx, dy)             mouse 2: (dx − D·dφ, dy)
//! ```
//!
//! so four numbers over-determine three degrees of freedom: the heading
//! change is `dφ = (dx1 − dx2)/D`, the translation is mouse 1's `dx` and the
//! mean of the two `dy`, and `dy2 − dy1` should be zero. That **residual**
//! exposes a mouse lifted off the floor or a slipping ball — for free.

use serde::{Deserialize, Serialize};

use crate::geometry::{Pose, Vec2};
use crate::robot::RobotDescription;
use crate::robot::description::MouseMount;

/// How body displacements are integrated into the world pose.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Integration {
    /// SE(2) exponential: exact for a constant twist over each sample.
    #[default]
    Exact,
    /// Rotate the translation by the mid-sample heading (second order).
    Midpoint,
    /// The paper's eqs. 3–7 with the sin/cos typo fixed: each mouse's global
    /// position is advanced using the previous heading, and the heading is the
    /// direction from mouse 1 to mouse 2 (eq. 7). First order in dφ.
    Paper,
}

/// Localization parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct LocalizerConfig {
    /// Mouse 1 → mouse 2 distance along the forward axis, mm. Default 100.
    pub mouse_spacing_mm: f64,
    /// Mouse resolution, µm per count (the MCU reports it at handshake). Default 10.
    pub um_per_count: f64,
    /// Integration method. Default `exact`.
    pub integration: Integration,
    /// Samples in the residual window. Default 50 (0.25 s at 5 ms).
    pub fault_window: usize,
    /// A mouse fault is raised when the residual summed over the window
    /// exceeds this, mm, and cleared below half of it. Default 1.0: a lifted
    /// mouse on a robot moving at 10 mm/s along its axis trips in 0.1 s, while
    /// quantisation and a 0.5 % scale mismatch stay an order of magnitude below.
    pub fault_threshold_mm: f64,
    /// How each mouse's sensor sits on the robot (from the robot
    /// description). Default: axes aligned with the robot's.
    pub mounts: [MouseMount; 2],
}

impl LocalizerConfig {
    /// This tuning with `robot`'s mouse spacing and mountings.
    pub fn with_robot(self, robot: &RobotDescription) -> Self {
        Self { mouse_spacing_mm: robot.mouse_spacing_mm, mounts: robot.mice.both(), ..self }
    }
}

impl Default for LocalizerConfig {
    fn default() -> Self {
        Self {
            mouse_spacing_mm: 100.0,
            um_per_count: 10.0,
            integration: Integration::Exact,
            fault_window: 50,
            fault_threshold_mm: 1.0,
            mounts: [MouseMount::default(); 2],
        }
    }
}

/// Dead-reckoned pose from mouse counts.
#[derive(Debug, Clone)]
pub struct Localizer {
    cfg: LocalizerConfig,
    pose: Pose,
    mouse2_world: Vec2,
    window: Vec<f64>,
    window_pos: usize,
    residual_sum_mm: f64,
    fault: bool,
    /// Each mouse's sensor axes in the robot frame times its counts scale:
    /// `MouseMount::to_robot` worked out once (it takes two sin/cos).
    axes: [(Vec2, Vec2); 2],
}

impl Localizer {
    /// A localizer at the origin.
    pub fn new(cfg: LocalizerConfig) -> Self {
        let mut l = Self {
            window: vec![0.0; cfg.fault_window.max(1)],
            cfg,
            pose: Pose::ORIGIN,
            mouse2_world: Vec2::ZERO,
            window_pos: 0,
            residual_sum_mm: 0.0,
            fault: false,
            axes: cfg.mounts.map(|m| {
                let (ex, ey) = m.axes();
                (ex.scale(m.counts_scale), ey.scale(m.counts_scale))
            }),
        };
        l.reset(Pose::ORIGIN);
        l
    }

    /// The configuration.
    pub fn config(&self) -> &LocalizerConfig {
        &self.cfg
    }

    /// Sets the resolution reported by the MCU.
    pub fn set_um_per_count(&mut self, um: f64) {
        if um.is_finite() && um > 0.0 {
            self.cfg.um_per_count = um;
        }
    }

    /// Takes a new configuration (another robot description), keeping the pose.
    pub fn reconfigure(&mut self, cfg: LocalizerConfig) {
        let pose = self.pose;
        let um = self.cfg.um_per_count;
        *self = Localizer::new(LocalizerConfig { um_per_count: um, ..cfg });
        self.reset(pose);
    }

    /// Restarts dead reckoning at `pose`, clearing the residual window.
    pub fn reset(&mut self, pose: Pose) {
        self.pose = pose;
        self.mouse2_world = pose.pos + pose.to_world(Vec2::new(0.0, self.cfg.mouse_spacing_mm));
        self.window.iter_mut().for_each(|r| *r = 0.0);
        self.residual_sum_mm = 0.0;
        self.fault = false;
    }

    /// Current pose estimate.
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// Along-axis disagreement of the mice summed over the window, mm.
    pub fn residual_mm(&self) -> f64 {
        self.residual_sum_mm
    }

    /// Whether the mice disagree: one is lifted, slipping or broken.
    pub fn mouse_fault(&self) -> bool {
        self.fault
    }

    /// Integrates one sample of counts `[[dx1, dy1], [dx2, dy2]]`, each in
    /// its sensor's own axes.
    pub fn update(&mut self, counts: [[i16; 2]; 2]) {
        let k = self.cfg.um_per_count * 1e-3;
        let robot = |i: usize| {
            let (ex, ey) = self.axes[i];
            ex.scale(counts[i][0] as f64 * k) + ey.scale(counts[i][1] as f64 * k)
        };
        let (d1, d2) = (robot(0), robot(1));
        self.track_residual(d2.y - d1.y);

        let spacing = self.cfg.mouse_spacing_mm;
        let dphi = (d1.x - d2.x) / spacing;
        let t = Vec2::new(d1.x, 0.5 * (d1.y + d2.y));
        match self.cfg.integration {
            Integration::Exact => {
                let (a, b) = if dphi.abs() < 1e-6 {
                    (1.0 - dphi * dphi / 6.0, dphi / 2.0)
                } else {
                    (dphi.sin() / dphi, (1.0 - dphi.cos()) / dphi)
                };
                let local = Vec2::new(a * t.x - b * t.y, b * t.x + a * t.y);
                self.pose.pos += self.pose.to_world(local);
                self.pose.heading_rad += dphi;
            }
            Integration::Midpoint => {
                self.pose.pos += t.rotated(self.pose.heading_rad + 0.5 * dphi);
                self.pose.heading_rad += dphi;
            }
            Integration::Paper => {
                // eq. 3: each mouse advances by its own displacement, rotated by ψ^{k−1}.
                let h = self.pose.heading_rad;
                self.pose.pos += d1.rotated(h);
                self.mouse2_world += d2.rotated(h);
                // eq. 7: ψ = atan2(Δx, Δy) clockwise, i.e. heading = atan2(−Δx, Δy).
                let diff = self.mouse2_world - self.pose.pos;
                let psi = diff.x.atan2(diff.y);
                // Unwrap so the heading stays continuous like the other methods.
                let wrapped = -psi;
                let turns = ((self.pose.heading_rad - wrapped) / std::f64::consts::TAU).round();
                self.pose.heading_rad = wrapped + turns * std::f64::consts::TAU;
            }
        }
    }

    fn track_residual(&mut self, r_mm: f64) {
        let old = std::mem::replace(&mut self.window[self.window_pos], r_mm);
        self.window_pos = (self.window_pos + 1) % self.window.len();
        self.residual_sum_mm += r_mm - old;
        if self.window_pos == 0 {
            // Re-sum once per window so rounding cannot accumulate.
            self.residual_sum_mm = self.window.iter().sum();
        }
        let th = self.cfg.fault_threshold_mm;
        if self.residual_sum_mm.abs() > th {
            self.fault = true;
        } else if self.residual_sum_mm.abs() < 0.5 * th {
            self.fault = false;
        }
    }
}

/// Everything a [`Localizer`] integrates from, besides its configuration:
/// taken when a run starts so a recording can be replayed from exactly
/// the state the run started in (`mwr replay`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct LocalizerState {
    /// The pose.
    pub pose: Pose,
    /// Mouse 2's world position (the paper's integration tracks it).
    pub mouse2_world: Vec2,
    /// The residual window, mm.
    pub window: Vec<f64>,
    /// Next slot in the window.
    pub window_pos: usize,
    /// The window's sum, mm.
    pub residual_sum_mm: f64,
    /// The mice-disagree flag.
    pub fault: bool,
}

impl Localizer {
    /// Its state now.
    pub fn state(&self) -> LocalizerState {
        LocalizerState {
            pose: self.pose,
            mouse2_world: self.mouse2_world,
            window: self.window.clone(),
            window_pos: self.window_pos,
            residual_sum_mm: self.residual_sum_mm,
            fault: self.fault,
        }
    }

    /// A localizer with `cfg` continuing from `state`. If the window's
    /// length does not match `cfg`'s (another configuration), it starts at
    /// the state's pose with a clear window instead.
    pub fn restored(cfg: LocalizerConfig, state: &LocalizerState) -> Self {
        let mut l = Localizer::new(cfg);
        l.reset(state.pose);
        if state.window.len() == l.window.len() && state.window_pos < l.window.len() {
            l.mouse2_world = state.mouse2_world;
            l.window.clone_from(&state.window);
            l.window_pos = state.window_pos;
            l.residual_sum_mm = state.residual_sum_mm;
            l.fault = state.fault;
        }
        l
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_restored_localizer_continues_exactly() {
        let mut a = Localizer::new(LocalizerConfig { integration: Integration::Paper, ..Default::default() });
        for i in 0..77 {
            a.update(counts(0.01 * i as f64, 0.1, 0.001, 100.0));
        }
        let mut b = Localizer::restored(*a.config(), &a.state());
        for i in 0..300 {
            let c = counts(0.02, 0.05 * (i % 7) as f64, -0.0007, 100.0);
            a.update(c);
            b.update(c);
        }
        assert_eq!(a.pose(), b.pose());
        assert_eq!(a.residual_mm(), b.residual_mm());
    }

    /// Counts two mice would report for a constant twist over one sample.
    fn counts(dx: f64, dy: f64, dphi: f64, spacing: f64) -> [[i16; 2]; 2] {
        let c = |mm: f64| (mm / 0.01).round() as i16;
        [[c(dx), c(dy)], [c(dx - spacing * dphi), c(dy)]]
    }

    #[test]
    fn straight_and_sideways_motion() {
        let mut l = Localizer::new(LocalizerConfig::default());
        for _ in 0..100 {
            l.update(counts(0.0, 0.1, 0.0, 100.0));
        }
        assert!((l.pose().pos - Vec2::new(0.0, 10.0)).norm() < 1e-9);
        for _ in 0..100 {
            l.update(counts(-0.1, 0.0, 0.0, 100.0));
        }
        assert!((l.pose().pos - Vec2::new(-10.0, 10.0)).norm() < 1e-9);
        assert_eq!(l.pose().heading_rad, 0.0);
        assert!(!l.mouse_fault());
    }

    #[test]
    fn arc_is_integrated_exactly() {
        // Forward at 0.05 mm and 0.0005 rad per sample: an arc of radius 100 mm.
        let (dy, dphi) = (0.05, 0.0005);
        for method in [Integration::Exact, Integration::Midpoint, Integration::Paper] {
            let cfg = LocalizerConfig { integration: method, um_per_count: 0.01, ..Default::default() };
            let mut l = Localizer::new(cfg);
            let c = |mm: f64| (mm / 1e-5).round() as i16;
            let n = (std::f64::consts::PI / dphi).round() as usize; // half a circle
            for _ in 0..n {
                l.update([[0, c(dy)], [c(-100.0 * dphi), c(dy)]]);
            }
            // Turning counter-clockwise from facing +y about (−100, 0), by Φ ≈ π.
            let phi = n as f64 * dphi;
            let p = l.pose();
            let err = (p.pos - Vec2::new(-100.0 + 100.0 * phi.cos(), 100.0 * phi.sin())).norm();
            let tol = match method {
                Integration::Exact => 1e-6,
                Integration::Midpoint => 1e-4,
                Integration::Paper => 0.2,
            };
            assert!(err < tol, "{method:?}: ended at {:?}", p.pos);
            // The paper's variant is first order: it lags by about half a step per step.
            let htol = if method == Integration::Paper { 3e-3 } else { 1e-6 };
            assert!((p.heading_rad - phi).abs() < htol, "{method:?}: heading {}", p.heading_rad);
        }
    }

    #[test]
    fn a_lifted_mouse_raises_a_fault_and_recovery_clears_it() {
        let mut l = Localizer::new(LocalizerConfig::default());
        // Moving forward at 10 mm/s (0.05 mm per 5 ms) with mouse 2 lifted.
        let mut tripped_after = None;
        for k in 0..100 {
            l.update([[0, 5], [0, 0]]);
            if l.mouse_fault() {
                tripped_after = Some(k + 1);
                break;
            }
        }
        let k = tripped_after.expect("fault never raised");
        assert!(k <= 25, "took {k} samples");
        for _ in 0..60 {
            l.update([[0, 5], [0, 5]]);
        }
        assert!(!l.mouse_fault());
    }
}
