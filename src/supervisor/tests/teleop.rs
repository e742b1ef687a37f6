//! Driving by hand: the lease, the one-job rule both ways, and every stop
//! a run has.

use super::*;
use crate::control::teleop::TeleopCommand;

fn forward(vy_mm_s: f64) -> Command {
    Command::Teleop(TeleopCommand { vy_mm_s, ..TeleopCommand::default() })
}

/// Whether this period's last PWM drives a wheel.
fn drives(a: &Actions) -> bool {
    a.send.iter().rev().find_map(|m| match m {
        HostMsg::SetPwm { duty, .. } => Some(duty.iter().any(|d| *d != 0)),
        _ => None,
    }) == Some(true)
}

/// The mice report the robot moving forward at about 100 mm/s (10 µm
/// counts, 5 ms samples): both mice see the same motion along y.
fn moving(r: &mut Rig) {
    r.counts = [[0, 50], [0, 50]];
}

#[test]
fn a_command_drives_until_its_lease_ends_and_then_the_motors_stop() {
    let mut r = Rig::ready();
    moving(&mut r);
    assert_eq!(r.command(forward(100.0)).0, Ok(()));
    let a = r.period();
    assert!(drives(&a), "the first tick drives: {:?}", a.send);
    let s = r.status();
    assert!(s.teleop.active);
    assert!(s.teleop.commanded.is_some_and(|c| c.vy_mm_s > 0.0 && c.vx_mm_s == 0.0));
    let lease_until = s.teleop.lease_until_s.expect("a lease");
    assert!((lease_until - 0.25).abs() < 1e-9, "the default lease is 250 ms: {lease_until}");
    assert!(a.telemetry.as_ref().is_some_and(|t| t.teleop_lease_until_s == Some(lease_until)));
    // No fresh command: the motors run until the lease ends, not a tick more.
    let mut stopped_at = None;
    for _ in 0..40 {
        let a = r.period();
        if !drives(&a) {
            stopped_at = Some(r.now);
            break;
        }
    }
    let at = stopped_at.expect("the deadman stops the motors");
    assert!(
        at > lease_until && at <= lease_until + PERIOD + 1e-9,
        "stopped at {at}, lease until {lease_until}"
    );
    assert_eq!(r.sup.pwm(), [0; 4]);
    let s = r.status();
    assert!(!s.teleop.active);
    assert!(s.teleop.ended.as_deref().is_some_and(|e| e.contains("deadman")), "{:?}", s.teleop.ended);
    assert!(!r.sup.busy(), "the session is over");
}

#[test]
fn fresh_commands_renew_the_lease_and_a_short_lease_is_kept() {
    let mut r = Rig::ready();
    moving(&mut r);
    for _ in 0..40 {
        r.command(forward(100.0)).0.unwrap();
        assert!(drives(&r.period()), "renewed every tick, it keeps driving");
    }
    let short =
        Command::Teleop(TeleopCommand { vy_mm_s: 100.0, lease_ms: Some(50.0), ..TeleopCommand::default() });
    r.command(short).0.unwrap();
    let until = r.sup.teleop_status().lease_until_s.unwrap();
    assert!((until - (r.now + 0.05)).abs() < 1e-9);
    let ticks = (0..10).take_while(|_| drives(&r.period())).count();
    assert!(ticks <= 4, "a 50 ms lease drives at most 4 ticks of 15 ms, drove {ticks}");
}

#[test]
fn a_zero_command_or_a_stop_ends_the_session_at_once() {
    let mut r = Rig::ready();
    moving(&mut r);
    r.command(forward(100.0)).0.unwrap();
    assert!(drives(&r.period()));
    let (res, a) = r.command(forward(0.0));
    assert_eq!(res, Ok(()));
    assert!(a.stops(), "released: stopped with the answer, not slewed down: {:?}", a.send);
    assert!(!r.sup.busy(), "and the session is over");
    assert!(r.status().teleop.ended.as_deref().is_some_and(|e| e.contains("stopped by request")));
    assert!(!drives(&r.period()));
    r.command(forward(100.0)).0.unwrap();
    assert!(drives(&r.period()));
    let (res, a) = r.command(Command::StopTeleop);
    assert_eq!(res, Ok(()));
    assert!(a.stops(), "the stop is sent with the answer: {:?}", a.send);
    assert!(!r.sup.busy());
    assert_eq!(r.command(Command::StopTeleop).0, Ok(()), "no session is no error");
}

#[test]
fn teleop_and_jobs_refuse_each_other() {
    let mut r = Rig::ready();
    moving(&mut r);
    r.command(forward(100.0)).0.unwrap();
    r.period();
    assert_eq!(r.command(Command::MayStartRun).0, Err(Refused::Busy("teleop session")));
    assert_eq!(
        r.command(Command::StartCalibration(Default::default())).0,
        Err(Refused::Busy("teleop session"))
    );
    r.command(Command::StopTeleop).0.unwrap();
    r.running();
    assert_eq!(r.command(forward(100.0)).0, Err(Refused::Busy("run")));
    assert!(r.sup.busy(), "the run goes on");
}

#[test]
fn out_of_bounds_commands_are_refused_and_start_nothing() {
    let mut r = Rig::ready();
    for c in [
        TeleopCommand { vy_mm_s: 5000.0, ..TeleopCommand::default() },
        TeleopCommand { omega_deg_s: f64::NAN, ..TeleopCommand::default() },
        TeleopCommand { vx_mm_s: 10.0, lease_ms: Some(10.0), ..TeleopCommand::default() },
    ] {
        let (res, _) = r.command(Command::Teleop(c));
        assert!(matches!(res, Err(Refused::Invalid(_))), "{c:?}: {res:?}");
        assert!(!r.sup.busy());
    }
}

#[test]
fn the_estop_ends_the_session_and_refuses_the_next() {
    let mut r = Rig::ready();
    moving(&mut r);
    r.command(forward(100.0)).0.unwrap();
    assert!(drives(&r.period()));
    let (res, a) = r.command(Command::EStop);
    assert_eq!(res, Ok(()));
    assert!(a.stops());
    assert!(
        r.status().teleop.ended.as_deref().is_some_and(|e| e.contains("e-stop")),
        "{:?}",
        r.status().teleop
    );
    assert_eq!(r.command(forward(100.0)).0, Err(Refused::EStop));
    assert!(!drives(&r.period()));
}

#[test]
fn a_silent_mouse_and_a_robot_that_does_not_move_stop_the_session() {
    // The mice see nothing while the wheels are driven hard: the motion check.
    let mut r = Rig::ready();
    let mut ended = None;
    for _ in 0..400 {
        r.command(forward(200.0)).0.unwrap();
        r.period();
        if !r.sup.busy() {
            ended = r.status().teleop.ended;
            break;
        }
    }
    let why = ended.expect("a robot that does not move is stopped");
    assert!(why.contains("does not move as commanded"), "{why}");
    assert_eq!(r.sup.pwm(), [0; 4]);
    // A stale link stops it like a run.
    let mut r = Rig::ready();
    moving(&mut r);
    r.command(forward(100.0)).0.unwrap();
    r.period();
    let (_, a) = until_stale(&mut r);
    assert!(a.stops());
    assert!(!r.sup.busy());
    assert!(r.status().teleop.ended.is_some());
}
