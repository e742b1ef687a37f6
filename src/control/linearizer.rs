//! Velocity → PWM, one cubic per elementary actuation (`docs/method.md` §3).
//!
//! The path controllers speak 45° pair velocities in mm/s; the motors take
//! PWM. Each actuation's measured characteristic, swapped to PWM(v) and fitted
//! by a cubic, sits between them and makes the actuators look linear.

use serde::{Deserialize, Serialize};

use crate::robot::Actuation;

/// `PWM = c3·v³ + c2·v² + c1·v + c0`, v in mm/s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Cubic {
    /// `[c3, c2, c1, c0]`, highest power first as the paper prints them.
    pub coeffs: [f64; 4],
}

impl Cubic {
    /// A cubic from `[c3, c2, c1, c0]`.
    pub const fn new(coeffs: [f64; 4]) -> Self {
        Self { coeffs }
    }

    /// PWM at velocity `v`.
    pub fn eval(&self, v: f64) -> f64 {
        let [c3, c2, c1, c0] = self.coeffs;
        ((c3 * v + c2) * v + c1) * v + c0
    }

    /// d PWM / dv at `v`.
    pub fn slope(&self, v: f64) -> f64 {
        let [c3, c2, c1, _] = self.coeffs;
        (3.0 * c3 * v + 2.0 * c2) * v + c1
    }

    /// The smallest velocity in `[0, v_hi]` whose PWM reaches `pwm` (a scan,
    /// then bisection in the first crossing, so a fit with a small dip still
    /// gives the first crossing); `None` if `pwm` is outside the range.
    pub fn solve_v(&self, pwm: f64, v_hi: f64) -> Option<f64> {
        const STEPS: usize = 400;
        if pwm < self.eval(0.0) {
            return None;
        }
        let mut lo = 0.0;
        for i in 1..=STEPS {
            let hi = v_hi * i as f64 / STEPS as f64;
            if self.eval(hi) >= pwm {
                let (mut a, mut b) = (lo, hi);
                for _ in 0..50 {
                    let mid = 0.5 * (a + b);
                    if self.eval(mid) < pwm { a = mid } else { b = mid }
                }
                return Some(0.5 * (a + b));
            }
            lo = hi;
        }
        None
    }

    /// The largest fall of PWM(v) below its running maximum over `[v_lo, v_hi]`:
    /// 0 for a monotonic curve. Above about one PWM step the linearizer would
    /// command less PWM for more speed.
    pub fn max_drop(&self, v_lo: f64, v_hi: f64) -> f64 {
        let (mut peak, mut drop) = (f64::MIN, 0.0f64);
        for i in 0..=400 {
            let p = self.eval(v_lo + (v_hi - v_lo) * i as f64 / 400.0);
            peak = peak.max(p);
            drop = drop.max(peak - p);
        }
        drop
    }

    /// The smallest and largest PWM(v) over `[v_lo, v_hi]` (a fine grid
    /// plus the cubic's turning points).
    pub fn range(&self, v_lo: f64, v_hi: f64) -> (f64, f64) {
        let [c3, c2, c1, _] = self.coeffs;
        // Turning points: roots of 3c3 v² + 2c2 v + c1.
        let (a, b, c) = (3.0 * c3, 2.0 * c2, c1);
        let mut vs: Vec<f64> = (0..=400).map(|i| v_lo + (v_hi - v_lo) * i as f64 / 400.0).collect();
        let disc = b * b - 4.0 * a * c;
        if a != 0.0 && disc >= 0.0 {
            vs.push((-b + disc.sqrt()) / (2.0 * a));
            vs.push((-b - disc.sqrt()) / (2.0 * a));
        }
        vs.into_iter()
            .filter(|v| (v_lo..=v_hi).contains(v))
            .map(|v| self.eval(v))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p), hi.max(p)))
    }

    /// Whether PWM(v) is strictly increasing on `[0, v_hi]` (checked on a fine grid).
    pub fn is_monotonic(&self, v_hi: f64) -> bool {
        (0..=400).all(|i| self.slope(v_hi * i as f64 / 400.0) > 0.0)
    }
}

/// The paper's fits, eqs. 9–12, in [`Actuation::ALL`] order.
pub const PAPER_CUBICS: [Cubic; 4] = [
    Cubic::new([0.0056, -0.1603, 2.8629, 43.4929]),
    Cubic::new([0.0077, -0.2702, 4.0447, 43.4521]),
    Cubic::new([0.0061, -0.2335, 3.4245, 53.9554]),
    Cubic::new([0.0055, -0.1041, 1.7440, 54.96069]),
];

/// First PWM that moves the paper's robot, per actuation (45 for W1W4, 55 for W2W3).
pub const PAPER_DEAD_ZONES: [u8; 4] = [45, 45, 55, 55];

pub use crate::robot::PAPER_V_MAX_MM_S;

/// Below this magnitude a command is "zero": the motor is switched off.
pub const V_ZERO_MM_S: f64 = 1e-6;

/// One actuation's inverse characteristic.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ActuationCurve {
    /// PWM(v).
    pub cubic: Cubic,
    /// First PWM that moves the robot.
    pub dead_zone_pwm: u8,
}

/// Grid of the monotone envelope, points over [0, v_max].
const ENVELOPE_POINTS: usize = 512;

/// The four linearization elements and the velocity limit.
///
/// What it commands is the *running maximum* of each cubic over
/// [0, |v|] — never less PWM for more speed — even where a fit sags a
/// little (a calibration is refused if it sags more than
/// [`MAX_DROP_PWM`](crate::calibrate::file::MAX_DROP_PWM)).
#[derive(Debug, Clone, PartialEq)]
pub struct Linearizer {
    curves: [ActuationCurve; 4],
    v_max_mm_s: f64,
    /// Where each cubic reaches its dead zone; solved once, read every tick.
    v_min_mm_s: [f64; 4],
    /// Per curve, the cubic's maximum over [0, v_k] on the envelope grid.
    peak_before: Box<[[f64; ENVELOPE_POINTS]; 4]>,
    /// The battery voltage the curves were measured at, mV, if known.
    battery_ref_mv: Option<f64>,
}

impl Default for Linearizer {
    /// The paper's eqs. 9–12, dead zones and 37 mm/s limit.
    fn default() -> Self {
        Self::paper()
    }
}

impl Linearizer {
    /// A linearizer from four curves ([`Actuation::ALL`] order) and a limit.
    pub fn new(curves: [ActuationCurve; 4], v_max_mm_s: f64) -> Self {
        let v_min_mm_s = std::array::from_fn(|i| {
            let c = &curves[i];
            c.cubic.solve_v(c.dead_zone_pwm as f64, v_max_mm_s).unwrap_or(0.0)
        });
        let peak_before = Box::new(std::array::from_fn(|i| {
            let mut peak = f64::MIN;
            std::array::from_fn(|k| {
                peak = peak.max(curves[i].cubic.eval(Self::grid_v(v_max_mm_s, k)));
                peak
            })
        }));
        Self { curves, v_max_mm_s, v_min_mm_s, peak_before, battery_ref_mv: None }
    }

    fn grid_v(v_max: f64, k: usize) -> f64 {
        v_max * k as f64 / (ENVELOPE_POINTS - 1) as f64
    }

    /// The paper's coefficients.
    pub fn paper() -> Self {
        let curves = std::array::from_fn(|i| ActuationCurve {
            cubic: PAPER_CUBICS[i],
            dead_zone_pwm: PAPER_DEAD_ZONES[i],
        });
        Self::new(curves, PAPER_V_MAX_MM_S)
    }

    /// The same curves with the limit lowered to `v_max_mm_s` if that is lower.
    pub fn capped(&self, v_max_mm_s: f64) -> Self {
        if v_max_mm_s >= self.v_max_mm_s {
            return self.clone();
        }
        Self { battery_ref_mv: self.battery_ref_mv, ..Self::new(self.curves, v_max_mm_s) }
    }

    /// Commands are clamped to `±v_max_mm_s`.
    pub fn v_max_mm_s(&self) -> f64 {
        self.v_max_mm_s
    }

    /// The curve of one actuation.
    pub fn curve(&self, a: Actuation) -> &ActuationCurve {
        &self.curves[a.index()]
    }

    /// Signed PWM for wheel `index` (0-based) commanded at 45° velocity `v_mm_s`
    /// (negative = backward). `|v|` is clamped to `v_max`; zero (or NaN) is off.
    pub fn pwm(&self, index: usize, v_mm_s: f64) -> i16 {
        if v_mm_s.is_nan() || v_mm_s.abs() < V_ZERO_MM_S {
            return 0;
        }
        let a = Actuation::of_wheel(index, v_mm_s);
        let v = v_mm_s.abs().min(self.v_max_mm_s);
        let k = ((v / self.v_max_mm_s) * (ENVELOPE_POINTS - 1) as f64) as usize;
        let envelope =
            self.curves[a.index()].cubic.eval(v).max(self.peak_before[a.index()][k.min(ENVELOPE_POINTS - 1)]);
        let pwm = envelope.round().clamp(0.0, 255.0) as i16;
        if v_mm_s < 0.0 { -pwm } else { pwm }
    }

    /// PWM for all four wheels.
    pub fn pwm4(&self, v_mm_s: [f64; 4]) -> [i16; 4] {
        std::array::from_fn(|i| self.pwm(i, v_mm_s[i]))
    }

    /// The same curves, measured at `mv` millivolts.
    pub fn with_battery_ref(mut self, mv: f64) -> Self {
        self.battery_ref_mv = Some(mv);
        self
    }

    /// The battery voltage the curves were measured at, mV.
    pub fn battery_ref_mv(&self) -> Option<f64> {
        self.battery_ref_mv
    }

    /// [`Self::pwm4`] at battery voltage `battery_mv`: a brushed motor's
    /// speed at a given duty is proportional to its supply voltage, so the
    /// speed the curves give at V_cal takes the duty of `v · V_cal / V` at
    /// V (`docs/method.md` §3). Without a reference or a reading — or a
    /// reading off by more than a factor of two, which is a bad ADC and not a
    /// battery — the commands are not scaled.
    pub fn pwm4_at(&self, v_mm_s: [f64; 4], battery_mv: Option<f64>) -> [i16; 4] {
        match (self.battery_ref_mv, battery_mv) {
            (Some(cal), Some(now)) if now.is_finite() && now > 0.5 * cal && now < 2.0 * cal => {
                let k = cal / now;
                self.pwm4(v_mm_s.map(|v| v * k))
            }
            _ => self.pwm4(v_mm_s),
        }
    }

    /// The smallest |v| this actuation turns at: where its cubic reaches the dead zone.
    pub fn v_min_mm_s(&self, a: Actuation) -> f64 {
        self.v_min_mm_s[a.index()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_values() {
        let l = Linearizer::paper();
        // eq. 9 at 20 mm/s: 0.0056·8000 − 0.1603·400 + 2.8629·20 + 43.4929 = 81.43
        assert_eq!(l.pwm(0, 20.0), 81);
        // Wheel 2 backward uses W2W3_B (eq. 12).
        let e12 = PAPER_CUBICS[3].eval(10.0).round() as i16;
        assert_eq!(l.pwm(1, -10.0), -e12);
        assert_eq!(l.pwm(2, 0.0), 0, "zero velocity is motor off, not the offset");
        assert_eq!(l.pwm(3, f64::NAN), 0);
        // Clamped: 39.6 mm/s (the paper's own example) gives the 37 mm/s PWM.
        assert_eq!(l.pwm(0, 39.6), l.pwm(0, 37.0));
    }

    #[test]
    fn paper_cubics_are_monotonic_and_reach_about_37() {
        for (i, c) in PAPER_CUBICS.iter().enumerate() {
            assert!(c.is_monotonic(45.0), "curve {i}");
        }
        let v255 = PAPER_CUBICS[3].solve_v(255.0, 60.0).unwrap();
        assert!((36.5..38.5).contains(&v255), "W2W3_B tops out at {v255}");
    }

    #[test]
    fn a_sagging_fit_is_commanded_by_its_monotone_envelope() {
        // Rises to 60 at 10 mm/s, dips to ~58 by 15, then rises again.
        let sag = Cubic::new([0.004, -0.14, 1.6, 50.0]);
        assert!(!sag.is_monotonic(30.0));
        let curve = ActuationCurve { cubic: sag, dead_zone_pwm: 50 };
        let l = Linearizer::new([curve; 4], 30.0);
        let mut last = 0;
        for i in 1..=300 {
            let p = l.pwm(0, i as f64 * 0.1);
            assert!(p >= last, "{} mm/s: {p} after {last}", i as f64 * 0.1);
            last = p;
        }
    }

    #[test]
    fn solve_inverts_eval() {
        let c = PAPER_CUBICS[1];
        let v = c.solve_v(c.eval(12.3), 50.0).unwrap();
        assert!((v - 12.3).abs() < 1e-9);
        assert_eq!(c.solve_v(10.0, 50.0), None, "below the offset");
    }
}
