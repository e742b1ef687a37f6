//! The twin against the paper's robot: the ideal preset is the paper's
//! curves; the realistic default differs from them as `docs/twin.md` says.

use firmware_proto::{Flags, HostMsg};
use mwr::control::linearizer::PAPER_CUBICS;
use mwr::control::localization::LocalizerConfig;
use mwr::geometry::{Pose, Vec2};
use mwr::robot::Actuation;
use mwr::session::{Event, Session, encode_into};
use mwr::sim::{Truth, Twin, TwinConfig};

/// The twin with a bare host session: open-loop commands, no supervisor
/// (these tests are about the simulated robot itself).
struct Lockstep {
    twin: Twin,
    session: Session,
    events: Vec<Event>,
}

const PERIOD_US: u64 = 15_000;

impl Lockstep {
    fn send(&mut self, msg: &HostMsg) {
        let mut tx = Vec::new();
        encode_into(msg, &mut tx);
        self.twin.host_send(&tx);
    }

    fn run_for_us(&mut self, us: u64) {
        let end = self.twin.time_us() + us;
        let mut rx = Vec::new();
        while self.twin.time_us() < end {
            self.twin.step();
            rx.clear();
            self.twin.host_recv(&mut rx);
            let now = self.twin.time_us() as f64 * 1e-6;
            self.session.on_bytes(&rx, now, &mut self.events);
        }
    }

    /// Holds `duty` open loop, re-sent every 15 ms as the daemon would.
    fn hold_pwm(&mut self, duty: [i16; 4], us: u64, mut each: impl FnMut(&Truth, Pose)) {
        let end = self.twin.time_us() + us;
        while self.twin.time_us() < end {
            let m = self.session.set_pwm(duty);
            self.send(&m);
            self.run_for_us(PERIOD_US.min(end - self.twin.time_us()));
            each(&self.twin.truth(), self.session.pose());
        }
    }

    fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }
}

fn lockstep(cfg: TwinConfig) -> Lockstep {
    let localizer = LocalizerConfig { mouse_spacing_mm: cfg.robot.mouse_spacing_mm, ..Default::default() };
    let mut ls = Lockstep { twin: Twin::new(cfg), session: Session::new(localizer), events: Vec::new() };
    let hello = ls.session.hello();
    ls.send(&hello);
    ls.run_for_us(50_000);
    assert!(ls.take_events().iter().any(|e| matches!(e, Event::HelloReply(_))), "no handshake");
    ls.session.localizer_mut().reset(Pose::ORIGIN);
    ls
}

/// Mean 45° velocity (robot frame, along the actuation's direction) over the
/// second half of a `secs`-second open-loop step.
fn step_velocity(cfg: TwinConfig, a: Actuation, pwm: u8, secs: f64) -> f64 {
    let mut ls = lockstep(cfg);
    let dir = a.direction();
    let (mut sum, mut n) = (0.0, 0);
    let mut t = 0.0;
    ls.hold_pwm(a.duties(pwm), (secs * 1e6) as u64, |truth, _| {
        t += 0.015;
        if t > secs / 2.0 {
            sum += truth.twist.v_mm_s.dot(dir);
            n += 1;
        }
    });
    sum / n as f64
}

#[test]
fn open_loop_steps_follow_the_papers_curves_within_2_percent() {
    for a in Actuation::ALL {
        for pwm in [60u8, 100, 160, 255] {
            let want = PAPER_CUBICS[a.index()].solve_v(pwm as f64, 80.0).unwrap();
            let got = step_velocity(TwinConfig::ideal(), a, pwm, 4.0);
            let rel = (got - want).abs() / want;
            assert!(
                rel < 0.02,
                "{} at PWM {pwm}: {got:.3} mm/s, paper {want:.3} ({:.2} %)",
                a.name(),
                rel * 100.0
            );
        }
    }
}

#[test]
fn nothing_moves_below_the_dead_zone() {
    for (a, pwm) in
        [(Actuation::W1W4F, 44), (Actuation::W1W4B, 44), (Actuation::W2W3F, 54), (Actuation::W2W3B, 54)]
    {
        let mut ls = lockstep(TwinConfig::ideal());
        ls.hold_pwm(a.duties(pwm), 2_000_000, |_, _| {});
        let t = ls.twin.truth();
        assert_eq!(t.pose.pos, Vec2::ZERO, "{} at {pwm} moved", a.name());
        assert_eq!(t.wheel_mm_s, [0.0; 4]);
        // And one step above, it does move.
        let mut ls = lockstep(TwinConfig::ideal());
        ls.hold_pwm(a.duties(pwm + 1), 2_000_000, |_, _| {});
        assert!(ls.twin.truth().pose.pos.norm() > 0.02, "{} at {} did not move", a.name(), pwm + 1);
    }
}

/// A "pure" diagonal drive turns the robot at the rate its within-pair
/// imbalance predicts, while its 45° velocity follows the paper's curve.
#[test]
fn a_diagonal_drive_slowly_turns_the_robot_by_its_imbalance() {
    for seed in 1..6 {
        // Slip off: its random walk is of the same order as the drift over 8 s.
        let mut cfg = TwinConfig { seed, ..TwinConfig::ideal() };
        cfg.actuators.slip_sigma = 0.0;
        let lever = cfg.robot.geometry().lever_mm();
        let mut ls = lockstep(cfg);
        let secs = 8.0;
        ls.hold_pwm(Actuation::W1W4F.duties(120), (secs * 1e6) as u64, |_, _| {});
        let g = ls.twin.plant().wheel_gain();
        let s = std::f64::consts::SQRT_2 * PAPER_CUBICS[0].solve_v(120.0, 80.0).unwrap();
        // ω = (w1 − w4)/(4L); the motors take ~0.15 s (dead time + lag) to get going.
        let want = ((g[0] - g[3]) * s / (4.0 * lever) * (secs - 0.15)).to_degrees();
        let got = ls.twin.truth().pose.heading_deg();
        assert!(want.abs() > 0.0 && want.abs() < 10.0);
        assert!(
            (got - want).abs() < 0.15 * want.abs() + 0.05,
            "seed {seed}: turned {got:.3}°, imbalance predicts {want:.3}°"
        );
    }
}

#[test]
fn watchdog_stops_the_wheels_after_the_last_command() {
    let cfg = TwinConfig::default();
    let (dead_ms, tau_ms) = (cfg.actuators.dead_time_ms, cfg.actuators.motor_tau_ms);
    let mut ls = lockstep(cfg);
    ls.hold_pwm([200, 200, 200, 200], 1_000_000, |_, _| {});
    let before = ls.twin.truth().wheel_mm_s;
    assert!(before.iter().all(|w| *w > 30.0), "{before:?}");
    // Silence: after the 100 ms watchdog, the dead time and four time constants
    // of the motor lag, the wheels are at rest (e^-4 < 2 %).
    let quiet_us = ((100.0 + dead_ms + 4.0 * tau_ms) * 1000.0) as u64;
    ls.run_for_us(90_000);
    assert_ne!(ls.twin.truth().duty, [0; 4], "must not trip before 100 ms");
    ls.run_for_us(quiet_us - 90_000);
    let after = ls.twin.truth().wheel_mm_s;
    for (b, a) in before.iter().zip(after) {
        assert!(a.abs() < 0.02 * b, "wheel still at {a} mm/s (from {b})");
    }
    let events = ls.take_events();
    assert!(
        events.iter().any(|e| matches!(e, Event::Sample(s) if s.flags.contains(Flags::WATCHDOG_TRIPPED)))
    );
}

#[test]
fn same_seed_is_bit_identical_and_another_seed_is_not() {
    let trace = |seed: u64| {
        let mut ls = lockstep(TwinConfig { seed, ..TwinConfig::default() });
        let mut out = Vec::new();
        for (i, a) in Actuation::ALL.iter().enumerate() {
            ls.hold_pwm(a.duties(90 + 30 * i as u8), 700_000, |t, est| {
                out.push((t.pose.pos.x.to_bits(), t.pose.pos.y.to_bits(), t.pose.heading_rad.to_bits()));
                out.push((est.pos.x.to_bits(), est.pos.y.to_bits(), est.heading_rad.to_bits()));
            });
        }
        out
    };
    let a = trace(7);
    assert_eq!(a, trace(7));
    assert_ne!(a, trace(8));
}

#[test]
fn mouse_counts_integrate_to_the_true_travel_when_noise_is_off() {
    let mut cfg = TwinConfig::default();
    cfg.mice.noise_counts = 0.0;
    cfg.mice.scale_error = [0.0, 0.0];
    let mut ls = lockstep(cfg);
    // The counters are cumulative and wrap at 2^16: sum the differences.
    let mut counts = [[0i64; 2]; 2];
    let mut last = [[0u16; 2]; 2];
    let collect = |ls: &mut Lockstep, counts: &mut [[i64; 2]; 2], last: &mut [[u16; 2]; 2]| {
        for e in ls.take_events() {
            if let Event::Sample(s) = e {
                for m in 0..2 {
                    for a in 0..2 {
                        counts[m][a] += s.mice[m][a].wrapping_sub(last[m][a]) as i16 as i64;
                        last[m][a] = s.mice[m][a];
                    }
                }
            }
        }
    };
    for (duty, us) in [([150, -60, 150, -60], 2_000_000), ([-90, 200, 100, -255], 3_000_000)] {
        ls.hold_pwm(duty, us, |_, _| {});
        collect(&mut ls, &mut counts, &mut last);
    }
    // Let the last reports out, then compare.
    ls.send(&HostMsg::Stop);
    ls.run_for_us(500_000);
    collect(&mut ls, &mut counts, &mut last);
    let travel = ls.twin.mouse_travel_mm();
    for m in 0..2 {
        let got = Vec2::new(counts[m][0] as f64 * 0.01, counts[m][1] as f64 * 0.01);
        let err = got - travel[m];
        assert!(
            err.x.abs() <= 0.01 && err.y.abs() <= 0.01,
            "mouse {m}: counted {got:?}, travelled {:?}",
            travel[m]
        );
        assert!(travel[m].norm() > 20.0, "the test must actually move the robot");
    }
}

#[test]
fn an_mcu_reset_is_seen_by_the_host_and_a_new_hello_recovers() {
    use mwr::sim::{FaultEvent, FaultKind};
    let mut cfg = TwinConfig::default();
    cfg.faults.events.push(FaultEvent { at_s: 0.5, duration_s: 0.0, kind: FaultKind::McuReset });
    let mut ls = lockstep(cfg);
    ls.hold_pwm([100; 4], 400_000, |_, _| {});
    ls.take_events();
    ls.run_for_us(300_000);
    let events = ls.take_events();
    let reset = events.iter().any(|e| matches!(e, Event::Sample(s) if s.flags.contains(Flags::RESET)));
    assert!(reset, "no sample with the RESET flag among {} events", events.len());
    assert_eq!(ls.twin.resets(), 1);
    assert_eq!(ls.twin.truth().duty, [0; 4], "a rebooted MCU has its motors off");
    let hello = ls.session.hello();
    ls.send(&hello);
    ls.run_for_us(20_000);
    ls.run_for_us(20_000);
    let events = ls.take_events();
    assert!(events.iter().any(|e| matches!(e, Event::HelloReply(_))));
    let last = events.iter().rev().find_map(|e| match e {
        Event::Sample(s) => Some(s.flags),
        _ => None,
    });
    assert!(last.is_some_and(|f| !f.contains(Flags::RESET)), "Hello clears the RESET flag: {last:?}");
}

#[test]
fn line_noise_is_rejected_and_samples_keep_flowing() {
    let mut cfg = TwinConfig::default();
    cfg.faults.corrupt_byte_rate = 0.002;
    cfg.faults.drop_byte_rate = 0.001;
    let mut ls = lockstep(cfg);
    ls.run_for_us(10_000_000);
    let stats = ls.session.stats();
    assert!(stats.decoder.frames_bad() > 10, "{stats:?}");
    assert!(stats.samples > 1800, "{stats:?}");
    assert!(stats.samples_lost > 10 && stats.samples_lost < 200, "{stats:?}");
}

/// Mean over the actuations and PWMs of the open-loop speed error against
/// the paper's curve, relative; and the largest from PWM 130 up.
fn realistic_deviation(seed: u64) -> (f64, f64) {
    let mut errs = Vec::new();
    for a in Actuation::ALL {
        for pwm in [70u8, 130, 200] {
            let want = PAPER_CUBICS[a.index()].solve_v(pwm as f64, 80.0).unwrap();
            let got = step_velocity(TwinConfig { seed, ..TwinConfig::default() }, a, pwm, 3.0);
            errs.push((pwm, (got - want).abs() / want));
        }
    }
    let mean = errs.iter().map(|e| e.1).sum::<f64>() / errs.len() as f64;
    (mean, errs.iter().filter(|e| e.0 >= 130).map(|e| e.1).fold(0.0, f64::max))
}

#[test]
fn the_realistic_twin_departs_from_the_fitted_curves_by_a_few_percent() {
    for seed in [1, 2, 3] {
        let (mean, max) = realistic_deviation(seed);
        eprintln!("seed {seed}: mean {:.1} %, max from PWM 130 {:.1} %", mean * 100.0, max * 100.0);
        // The largest errors are at PWM 70, a few PWM above the dead zones,
        // where a motor's ±3 PWM dead-zone offset is a large share of its
        // speed (up to 30 %); higher up it is the curve deviation, the
        // spread and the battery's sag.
        assert!((0.01..0.08).contains(&mean) && max < 0.15, "seed {seed}: mean {mean:.3}, max {max:.3}");
    }
}

#[test]
fn static_friction_needs_more_pwm_to_start_than_to_keep_running() {
    let mut cfg = TwinConfig::default();
    cfg.actuators.dead_zone_spread_pwm = 0;
    let (dz, breakaway) = (cfg.actuators.dead_zone_pwm[0] as i16, cfg.actuators.breakaway_pwm as i16);
    // From rest, a few PWM above the running dead zone does nothing ...
    let mut ls = lockstep(cfg.clone());
    ls.hold_pwm(Actuation::W1W4F.duties((dz + breakaway - 2) as u8), 1_500_000, |_, _| {});
    assert_eq!(ls.twin.truth().wheel_mm_s, [0.0; 4], "started below the breakaway PWM");
    // ... the breakaway PWM starts it, and it then keeps running just above the dead zone.
    ls.hold_pwm(Actuation::W1W4F.duties((dz + breakaway + 1) as u8), 1_000_000, |_, _| {});
    ls.hold_pwm(Actuation::W1W4F.duties((dz + 1) as u8), 1_500_000, |_, _| {});
    let w = ls.twin.truth().wheel_mm_s;
    assert!(w[0] > 0.3 && w[3] > 0.3, "a rolling wheel stopped above its dead zone: {w:?}");
}

#[test]
fn the_battery_sags_under_load_and_the_samples_say_so() {
    let mut ls = lockstep(TwinConfig::default());
    ls.hold_pwm([0; 4], 300_000, |_, _| {});
    let idle = ls.twin.plant().battery_mv();
    let mut reported = 0u16;
    ls.hold_pwm([255, 255, 255, 255], 1_000_000, |_, _| {});
    for e in ls.take_events() {
        if let Event::Sample(s) = e {
            reported = s.battery_mv;
        }
    }
    let loaded = ls.twin.plant().battery_mv();
    // 4 motors × 2 A × 150 mΩ = 1.2 V.
    assert!((idle - loaded - 1200.0).abs() < 50.0, "idle {idle:.0} mV, loaded {loaded:.0} mV");
    assert!((reported as f64 - loaded).abs() < 20.0, "the MCU reported {reported} mV, truth {loaded:.0}");
    let ideal_twin = {
        let mut ls = lockstep(TwinConfig::ideal());
        ls.hold_pwm([255, 255, 255, 255], 500_000, |_, _| {});
        ls.twin.plant().battery_mv()
    };
    assert_eq!(ideal_twin, TwinConfig::ideal().battery.nominal_mv, "the ideal battery never sags");
}

#[test]
fn slip_grows_with_acceleration() {
    // Slip noise off on both, so only the acceleration term differs.
    let travel = |k: f64| {
        let mut cfg = TwinConfig::ideal();
        cfg.actuators.slip_sigma = 0.0;
        cfg.actuators.accel_slip_s2_per_mm = k;
        let mut ls = lockstep(cfg);
        ls.hold_pwm(Actuation::W1W4F.duties(255), 150_000, |_, _| {});
        ls.twin.truth().pose.pos.norm()
    };
    let (none, some) = (travel(0.0), travel(1e-4));
    let lost = 1.0 - some / none;
    assert!((0.01..0.06).contains(&lost), "the first 150 ms of a full-duty step lost {:.1} %", lost * 100.0);
}
