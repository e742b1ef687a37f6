//! Two ball mice: quantised, jittered, noisy, and speaking PS/2.
//!
//! A ball mouse's encoder wheels turn with the floor under the mouse, so a
//! mouse reports its *own point's* displacement in its own (robot-aligned)
//! frame, in whole counts. The sub-count remainder stays in the wheel and is
//! reported later, so counts integrate to the true travel. Noise is read
//! jitter on the encoder position: it does not accumulate.

use firmware_proto::mcu::ps2::Ps2Packet;

use super::config::MiceConfig;
use super::rng::Rng;
use crate::geometry::Vec2;
use crate::robot::description::MouseMount;

/// What can be wrong with one mouse right now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MouseCondition {
    /// Fraction of the motion the ball follows (1 normal, 0 lifted).
    pub follow: f64,
    /// No packets at all (cable cut).
    pub unplugged: bool,
}

impl Default for MouseCondition {
    fn default() -> Self {
        Self { follow: 1.0, unplugged: false }
    }
}

/// One simulated mouse.
#[derive(Debug, Clone)]
pub struct MouseSim {
    counts_per_mm: f64,
    position_counts: [f64; 2],
    last_read: [i64; 2],
    next_report_us: u64,
    period_us: u32,
    jitter_us: u32,
    noise_counts: f64,
    rng: Rng,
    /// Unplugged since the last report: a replugged PS/2 mouse is reset by
    /// its host and reports only motion from then on.
    replugged: bool,
    /// How its sensor really sits on the robot.
    /// The sensor's axes in the robot frame, over the counts scale
    /// (worked out once: `MouseMount::to_sensor` takes two sin/cos).
    sensor_axes: (Vec2, Vec2),
    /// Current fault condition.
    pub condition: MouseCondition,
}

impl MouseSim {
    /// Mouse `index` (0 or 1) as configured, mounted as `mount`.
    pub fn new(cfg: &MiceConfig, index: usize, seed: u64, mount: MouseMount) -> Self {
        let scale = 1.0 + cfg.scale_error.get(index).copied().unwrap_or(0.0);
        let mut rng = Rng::derive(seed, 10 + index as u64);
        let first = rng.range(0.0, cfg.report_period_us as f64) as u64;
        Self {
            counts_per_mm: 1000.0 / cfg.um_per_count.max(1) as f64 * scale,
            position_counts: [0.0; 2],
            last_read: [0; 2],
            next_report_us: first,
            period_us: cfg.report_period_us.max(100),
            jitter_us: cfg.report_jitter_us.min(cfg.report_period_us.max(100) - 50),
            noise_counts: cfg.noise_counts,
            rng,
            replugged: false,
            sensor_axes: {
                let (ex, ey) = mount.axes();
                let k = 1.0 / mount.counts_scale;
                (ex.scale(k), ey.scale(k))
            },
            condition: MouseCondition::default(),
        }
    }

    /// The floor moved under the mouse by `d_mm` (robot frame); the sensor
    /// counts it along its own axes.
    #[inline]
    pub fn roll(&mut self, d_mm: Vec2) {
        let k = self.counts_per_mm * self.condition.follow;
        let (ex, ey) = self.sensor_axes;
        let (sx, sy) = (d_mm.dot(ex), d_mm.dot(ey));
        self.position_counts[0] += sx * k;
        self.position_counts[1] += sy * k;
    }

    /// What the encoders read now, in counts since power-up (read noise
    /// included): for a PS/2 mouse emulated elsewhere, which reports the
    /// difference between two reads.
    pub fn encoder_counts(&mut self) -> [i64; 2] {
        let mut read = [0i64; 2];
        for (axis, r) in read.iter_mut().enumerate() {
            let noise = if self.noise_counts > 0.0 { self.noise_counts * self.rng.normal() } else { 0.0 };
            *r = floor_i64(self.position_counts[axis] + noise);
        }
        read
    }

    /// When the next report is due, µs.
    pub fn next_report_us(&self) -> u64 {
        self.next_report_us
    }

    /// If a report is due at `now_us`, its PS/2 packet.
    #[inline]
    pub fn poll(&mut self, now_us: u64) -> Option<Ps2Packet> {
        if now_us < self.next_report_us {
            return None;
        }
        self.report()
    }

    #[inline(never)]
    fn report(&mut self) -> Option<Ps2Packet> {
        let j = self.jitter_us as f64;
        self.next_report_us += (self.period_us as f64 + self.rng.range(-j, j)) as u64;
        if self.condition.unplugged {
            self.replugged = true;
            return None;
        }
        if std::mem::take(&mut self.replugged) {
            self.last_read = self.position_counts.map(floor_i64);
        }
        let read = self.encoder_counts();
        let delta = [read[0] - self.last_read[0], read[1] - self.last_read[1]];
        self.last_read = read;
        let ovf = |d: i64| !(-256..=255).contains(&d);
        Some(Ps2Packet {
            dx: delta[0].clamp(-256, 255) as i16,
            dy: delta[1].clamp(-256, 255) as i16,
            x_overflow: ovf(delta[0]),
            y_overflow: ovf(delta[1]),
            buttons: 0,
        })
    }
}

/// ⌊x⌋ as an integer. `f64::floor` is a library call on the x86-64
/// baseline (no SSE4.1 `roundsd`), which made it a twentieth of the idle
/// twin's time; counts stay far inside ±2⁵³.
#[inline]
fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x { t - 1 } else { t }
}
