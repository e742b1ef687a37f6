//! Bring-up against twins wired differently from their description: the
//! doctor names each fault and proposes the description that fixes it; with
//! that description the 8 is tracked; with the wrong one the supervisor
//! stops the run before the robot drives off.

use crate::support;

use std::sync::Arc;
use std::time::Duration;

use mwr::calibrate::procedure::CalibrationConfig;
use mwr::control::linearizer::Linearizer;
use mwr::control::path::Preset;
use mwr::control::route::{HeadingSpec, with_heading};
use mwr::control::run::{RunConfig, RunState};
use mwr::doctor::DoctorJob;
use mwr::doctor::{Diagnosis, DoctorConfig, Severity};
use mwr::experiment::{Trial, TrialResult, paper_run_config, run_trial, run_trial_with};
use mwr::harness::{Harness, calibrate_twin};
use mwr::robot::RobotDescription;
use mwr::robot::description::MotorWiring;
use mwr::sim::TwinConfig;
use mwr::supervisor::SupervisorConfig;
use support::{Daemon, temp_dir};

/// A twin built as `truth`.
fn twin(truth: &RobotDescription, seed: u64) -> TwinConfig {
    TwinConfig { seed, robot: truth.clone(), ..TwinConfig::default() }
}

/// The bring-up on a twin built as `truth`, described as the paper's robot.
fn doctor(truth: &RobotDescription) -> Diagnosis {
    let cfg = SupervisorConfig { robot: RobotDescription::default(), ..SupervisorConfig::default() };
    let mut h = Harness::new(twin(truth, 7), cfg, Linearizer::paper()).expect("handshake");
    match h.doctor(DoctorConfig::default(), Some(4.0)).expect("the bring-up ends") {
        DoctorJob::Done { diagnosis } => *diagnosis,
        other => panic!("bring-up did not finish: {other:?}"),
    }
}

/// The 8 on a twin built as `truth`, driven with `described`, after the
/// step that follows a bring-up: calibrating (with the wiring fixed). The
/// realistic twin's dead zones are wider than the paper's curves say, and
/// an uncalibrated P controller can sit inside them.
fn eight(truth: &RobotDescription, described: &RobotDescription) -> TrialResult {
    let preset = Preset::Eight { size_mm: 400.0 };
    let trial = Trial {
        twin: twin(truth, 11),
        described: Some(described.clone()),
        path: Arc::new(preset.build().unwrap()),
        run: paper_run_config(&preset),
        keep_trace: true,
    };
    let cal = calibrate_twin(twin(truth, 11), CalibrationConfig::default(), Linearizer::paper(), |_| {})
        .expect("calibration");
    run_trial(&trial, &cal.linearizer().expect("a usable calibration")).expect("the run ends")
}

fn same_mounts(a: &RobotDescription, b: &RobotDescription) -> bool {
    (0..2).all(|i| {
        let (x, y) = (a.mouse(i).axes(), b.mouse(i).axes());
        (x.0 - y.0).norm() < 1e-9 && (x.1 - y.1).norm() < 1e-9
    })
}

/// The whole story for one wiring fault.
fn fault(name: &str, truth: RobotDescription, words: &str) {
    let d = doctor(&truth);
    let faults: Vec<&str> =
        d.findings.iter().filter(|f| f.severity == Severity::Fault).map(|f| f.text.as_str()).collect();
    eprintln!(
        "{name}: residual {:?}, D {:?}\n  {}",
        d.fit_residual,
        d.measured_spacing_mm,
        faults.join("\n  ")
    );
    eprintln!("{}", d.diff);
    assert!(faults.iter().any(|t| t.contains(words)), "{name}: {words:?} not among {faults:#?}");
    assert_eq!(d.proposed.motors, truth.motors, "{name}: motors");
    assert!(same_mounts(&d.proposed, &truth), "{name}: mice {:?}", d.proposed.mice);
    assert!(
        (d.proposed.mouse_spacing_mm - truth.mouse_spacing_mm).abs() < 1.0,
        "{name}: spacing {}",
        d.proposed.mouse_spacing_mm
    );

    let fixed = eight(&truth, &d.proposed);
    let worst = fixed.trace.iter().map(|p| p.true_error_mm).fold(0.0, f64::max);
    eprintln!("{name}: with the proposal {:?}, true error max {worst:.2} mm", fixed.end.state);
    assert_eq!(fixed.end.state, RunState::Completed, "{name}: {:?}", fixed.reason());
    assert!(worst < 10.0, "{name}: the truth strayed {worst:.1} mm from the 8");

    let wrong = eight(&truth, &RobotDescription::default());
    let worst = wrong.trace.iter().map(|p| p.true_error_mm).fold(0.0, f64::max);
    eprintln!(
        "{name}: described wrongly {:?} {:?}, true error max {worst:.1} mm",
        wrong.end.state,
        wrong.reason()
    );
    // Either the supervisor stops it, or the error is one localization
    // cannot see and the run stays on the path anyway: never driven off.
    // (The divergence rule acts at 50 mm of *estimated* error; with a
    // mirrored mouse the truth is farther than the estimate by then.)
    assert!(worst < 100.0, "{name}: driven {worst:.0} mm off the path");
    if wrong.end.state != RunState::Completed {
        let why = wrong.reason().unwrap_or_default();
        assert!(
            ["disagree", "diverging", "does not move as commanded", "stalled"]
                .iter()
                .any(|w| why.contains(w)),
            "{name}: stopped for another reason: {why}"
        );
    }
}

#[test]
fn an_inverted_motor() {
    let mut t = RobotDescription::default();
    t.motors.wheel3.inverted = true;
    fault("inverted motor", t, "wheel 3 (rear-right) turns the wrong way");
}

#[test]
fn two_swapped_channels() {
    let mut t = RobotDescription::default();
    t.motors.wheel1 = MotorWiring { channel: 3, inverted: false };
    t.motors.wheel4 = MotorWiring { channel: 0, inverted: false };
    fault("swapped channels", t, "wheels 1 (front-right) and 4 (rear-left) are swapped");
}

#[test]
fn mouse_2_rotated_90() {
    let mut t = RobotDescription::default();
    t.mice.mouse2.rotation_deg = 90.0;
    fault("mouse 2 rotated", t, "mouse 2 is turned");
}

#[test]
fn mouse_1_mirrored() {
    let mut t = RobotDescription::default();
    t.mice.mouse1.mirror_x = true;
    fault("mouse 1 mirrored", t, "mouse 1 is mirrored");
}

#[test]
fn another_mouse_spacing() {
    let t = RobotDescription { mouse_spacing_mm: 80.0, ..Default::default() };
    fault("D = 80 mm", t, "mm apart, not 100 mm as described");
}

/// Twins whose mice count ±5 % off: the measured push fits each mouse's
/// `counts_scale` within 1 % of the truth, the diff proposes it, and the
/// hand turn (which uses the fitted scales) still measures D. A scale
/// error common to both mice is one the motion test alone cannot see.
#[test]
fn the_measured_push_fits_each_mouse_scale_within_one_percent() {
    for errors in [[0.05, -0.05], [-0.05, 0.05], [0.05, 0.05], [-0.05, -0.05]] {
        let truth = RobotDescription::default();
        let mut plant = twin(&truth, 7);
        plant.mice.scale_error = errors;
        let cfg = SupervisorConfig { robot: truth.clone(), ..SupervisorConfig::default() };
        let mut h = Harness::new(plant, cfg, Linearizer::paper()).expect("handshake");
        let d = match h.doctor(DoctorConfig::default(), Some(4.0)).expect("the bring-up ends") {
            DoctorJob::Done { diagnosis } => *diagnosis,
            other => panic!("bring-up did not finish: {other:?}"),
        };
        let fitted = d.measured_counts_scale.expect("the push measured");
        let proposed = [d.proposed.mice.mouse1.counts_scale, d.proposed.mice.mouse2.counts_scale];
        eprintln!(
            "scale errors {errors:?}: fitted {fitted:?}, proposed {proposed:?}, D {:?}",
            d.measured_spacing_mm
        );
        for i in 0..2 {
            let true_scale = 1.0 / (1.0 + errors[i]);
            assert!(
                (fitted[i] / true_scale - 1.0).abs() < 0.01,
                "{errors:?}: mouse {} fitted {}",
                i + 1,
                fitted[i]
            );
            assert!((proposed[i] / true_scale - 1.0).abs() < 0.01, "{errors:?}: proposed {}", proposed[i]);
            assert!(d.diff.contains(&format!("[mice.mouse{}]", i + 1)), "{}", d.diff);
        }
        assert!(d.diff.contains("+counts_scale = "), "{}", d.diff);
        let faults: Vec<&str> =
            d.findings.iter().filter(|f| f.severity == Severity::Fault).map(|f| f.text.as_str()).collect();
        assert_eq!(faults.len(), 2, "one finding per mouse, nothing else: {faults:#?}");
        let spacing = d.measured_spacing_mm.expect("the hand turn measured");
        assert!((spacing - truth.mouse_spacing_mm).abs() < 1.0, "{errors:?}: D {spacing}");
    }
}

/// The motion check judges only commands that should turn a wheel (a
/// margin above the calibrated dead zone, so that a robot creeping into
/// its arrival radius is not called miswired): every miswiring it and the
/// other checks stopped when every command was judged is stopped the same
/// way, as fast. Both judgements run here, on the same twins and seeds.
#[test]
fn the_dead_zone_margin_catches_every_miswiring_as_fast() {
    let mut inverted = RobotDescription::default();
    inverted.motors.wheel3.inverted = true;
    let mut swapped = RobotDescription::default();
    swapped.motors.wheel1 = MotorWiring { channel: 3, inverted: false };
    swapped.motors.wheel4 = MotorWiring { channel: 0, inverted: false };
    let mut mirrored = RobotDescription::default();
    mirrored.mice.mouse1.mirror_x = true;
    mirrored.mice.mouse2.mirror_x = true;
    let mut rotated = RobotDescription::default();
    rotated.mice.mouse2.rotation_deg = 90.0;
    let lin = Linearizer::paper();
    let mut stopped = 0;
    for (name, truth) in
        [("inverted", inverted), ("swapped", swapped), ("mirrored", mirrored), ("rotated", rotated)]
    {
        for (preset, speed, heading) in [
            (Preset::Line { alpha0_deg: 0.0, length_mm: 200.0 }, 35.0, HeadingSpec::Hold),
            (Preset::Line { alpha0_deg: 45.0, length_mm: 200.0 }, 20.0, HeadingSpec::Hold),
            (Preset::Eight { size_mm: 200.0 }, 20.0, HeadingSpec::Hold),
            // Turning as it drives: rotation commands that a swapped pair cancels.
            (Preset::Eight { size_mm: 200.0 }, 20.0, HeadingSpec::Tangent { offset_deg: 0.0 }),
        ] {
            let trial = Trial {
                twin: twin(&truth, 3),
                described: Some(RobotDescription::default()),
                path: Arc::new(with_heading(preset.build().unwrap(), &heading).unwrap()),
                run: RunConfig { speed_mm_s: speed, ..RunConfig::default() },
                keep_trace: false,
            };
            let judged = |margin| {
                let cfg = SupervisorConfig { motion_margin_pwm: margin, ..SupervisorConfig::default() };
                run_trial_with(&trial, &lin, cfg).expect("the run ends")
            };
            let (every, margin) = (judged(0), judged(SupervisorConfig::default().motion_margin_pwm));
            let why = |r: &TrialResult| {
                r.reason().unwrap_or_default().split([':', '(']).next().unwrap().to_string()
            };
            eprintln!(
                "{name} on {preset:?} {heading:?}: every command judged {:?} after {:.2} s ({}); with the margin {:?} after {:.2} s ({})",
                every.end.state,
                every.end.metrics.duration_s,
                why(&every),
                margin.end.state,
                margin.end.metrics.duration_s,
                why(&margin)
            );
            if every.end.state == RunState::Completed {
                continue;
            }
            stopped += 1;
            assert_eq!(margin.end.state, every.end.state, "{name} on {preset:?}: {:?}", margin.reason());
            assert_eq!(why(&margin), why(&every), "{name} on {preset:?}: stopped for another reason");
            assert!(
                margin.end.metrics.duration_s <= every.end.metrics.duration_s + 0.1,
                "{name} on {preset:?}: stopped after {:.2} s, {:.2} s judging every command",
                margin.end.metrics.duration_s,
                every.end.metrics.duration_s
            );
        }
    }
    assert!(stopped >= 6, "only {stopped} of the miswired runs were stopped at all");
}

#[test]
fn a_robot_as_described_passes() {
    let d = doctor(&RobotDescription::default());
    assert!(!d.changed, "{:#?}", d.findings);
    assert!(d.findings.iter().all(|f| f.severity == Severity::Ok), "{:#?}", d.findings);
}

/// The same bring-up over HTTP, as the UI's Robot tab drives it: a daemon
/// whose twin has wheel 3 wired backwards finds it, applies the proposal
/// and writes `robot.toml`.
#[test]
fn the_daemon_finds_a_backward_motor_and_writes_the_fix() {
    let data = temp_dir("doctor");
    let truth = data.join("truth.toml");
    std::fs::write(&truth, "[motors.wheel3]\nchannel = 2\ninverted = true\n").unwrap();
    let d = Daemon::start(&data, &["--stale-ms", "250", "--twin-robot", truth.to_str().unwrap()]);
    let (code, v) = d.send("POST", "/api/doctor/run", "{\"pwm\": 300}");
    assert_eq!(code, 422, "{v}");
    assert!(v["error"].as_str().unwrap().contains("pwm"), "{v}");
    let path = d.line(45.0, 100.0);
    let (code, v) = d.send("POST", "/api/doctor/run", "{}");
    assert_eq!(code, 202, "{v}");
    let (code, v) = d.send("POST", "/api/runs", &format!("{{\"path_id\": {path}}}"));
    assert_eq!(code, 409, "nothing else starts during the bring-up: {v}");
    d.wait_for("/api/doctor", Duration::from_secs(30), |v| v["job"]["stage"]["step"] == "hand_turn");
    let (code, v) = d.send("POST", "/api/sim/faults", r#"{"kind":"hand_turn","turns":1,"duration_s":2}"#);
    assert_eq!(code, 200, "{v}");
    std::thread::sleep(Duration::from_millis(2400));
    let (code, v) = d.send("POST", "/api/doctor/hand_turn", r#"{"done":true}"#);
    assert_eq!(code, 200, "{v}");
    d.wait_for("/api/doctor", Duration::from_secs(5), |v| v["job"]["stage"]["step"] == "hand_push");
    let (code, v) =
        d.send("POST", "/api/sim/faults", r#"{"kind":"hand_push","forward_mm":400,"duration_s":2}"#);
    assert_eq!(code, 200, "{v}");
    std::thread::sleep(Duration::from_millis(2400));
    let (code, v) = d.send("POST", "/api/doctor/hand_push", r#"{"length_mm":40}"#);
    assert_eq!(code, 422, "too short to measure: {v}");
    assert!(v["error"].as_str().unwrap().contains("length_mm"), "{v}");
    let (code, v) = d.send("POST", "/api/doctor/hand_push", r#"{"length_mm":400}"#);
    assert_eq!(code, 200, "{v}");
    let done = d.wait_for("/api/doctor", Duration::from_secs(10), |v| v["job"]["state"] == "done");
    let diag = &done["job"]["diagnosis"];
    let text = diag["findings"].to_string();
    assert!(text.contains("wheel 3 (rear-right) turns the wrong way"), "{text}");
    assert!(diag["diff"].as_str().unwrap().contains("+inverted = true"), "{diag}");
    let spacing = diag["measured_spacing_mm"].as_f64().unwrap();
    assert!((spacing - 100.0).abs() < 1.5, "{spacing}");
    // The realistic twin's mice read +0.2 % and −0.1 %: within 1 %, kept.
    let scales = &diag["measured_counts_scale"];
    assert!((scales[0].as_f64().unwrap() * 1.002 - 1.0).abs() < 0.005, "{scales}");
    assert!((scales[1].as_f64().unwrap() * 0.999 - 1.0).abs() < 0.005, "{scales}");
    assert!(!diag["diff"].as_str().unwrap().contains("counts_scale"), "{diag}");

    let (code, v) = d.send("PUT", "/api/robot", &diag["proposed"].to_string());
    assert_eq!(code, 200, "{v}");
    let written = std::fs::read_to_string(data.join("robot.toml")).unwrap();
    let back = RobotDescription::from_toml(&written).unwrap();
    assert!(back.motors.wheel3.inverted && !back.motors.wheel1.inverted, "{written}");
    let (_, r) = d.get("/api/robot");
    assert_eq!(r["description"]["motors"]["wheel3"]["inverted"], true);
    let (code, v) = d.send("PUT", "/api/robot", r#"{"mouse_spacing_mm": -5}"#);
    assert_eq!(code, 422, "{v}");
}

/// A description that cannot be a robot is refused at start, naming the field.
#[test]
fn a_bad_description_is_refused_at_start_naming_the_field() {
    for (text, field) in [
        ("mouse_spacing_mm = -100\n", "`mouse_spacing_mm`"),
        ("mouse_spacin_mm = 100\n", "unknown field `mouse_spacin_mm`"),
        ("[motors.wheel1]\nchannel = 1\n", "`motors.wheel2.channel` is 1, already the channel of wheel1"),
    ] {
        let data = temp_dir("badrobot");
        let file = data.join("robot.toml");
        std::fs::write(&file, text).unwrap();
        let err = Daemon::try_start(&data, &["--robot", file.to_str().unwrap()]).err().expect("must refuse");
        assert!(err.contains(field), "{text:?}: {err}");
        // The same file found as ./robot.toml is refused the same way.
        let err = Daemon::try_start(&data, &[]).err().expect("must refuse ./robot.toml");
        assert!(err.contains(field) && err.contains("robot.toml"), "{err}");
    }
}

/// `mwr doctor` from the terminal, on a twin with two wheels swapped and
/// one of them wired backwards: the faults in words, the diff, the file,
/// and exit code 1 (it ran and found faults).
#[test]
fn mwr_doctor_names_the_faults_and_writes_the_fix() {
    let data = temp_dir("cli-doctor");
    let truth = data.join("truth.toml");
    std::fs::write(&truth, "[motors.wheel2]\nchannel = 2\n[motors.wheel3]\nchannel = 1\ninverted = true\n")
        .unwrap();
    let out = data.join("robot.toml");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_mwr"))
        .args(["doctor", "--twin-robot", truth.to_str().unwrap(), "--write", out.to_str().unwrap()])
        .current_dir(&data)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert_eq!(run.status.code(), Some(1), "{stdout}\n{}", String::from_utf8_lossy(&run.stderr));
    assert!(stdout.contains("FAULT wheels 2 (front-left) and 3 (rear-right) are swapped"), "{stdout}");
    assert!(stdout.contains("FAULT wheel 3 (rear-right) turns the wrong way"), "{stdout}");
    assert!(
        stdout.contains("[motors.wheel3]\n-channel = 2\n+channel = 1\n-inverted = false\n+inverted = true"),
        "{stdout}"
    );
    let written = RobotDescription::from_toml(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(
        written.motors,
        RobotDescription::from_toml(&std::fs::read_to_string(&truth).unwrap()).unwrap().motors
    );
    // With the fix written, the same robot checks clean: exit 0.
    let again = std::process::Command::new(env!("CARGO_BIN_EXE_mwr"))
        .args(["doctor", "--no-hand-turn", "--robot", out.to_str().unwrap(), "--twin-robot"])
        .arg(&truth)
        .current_dir(&data)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&again.stdout);
    assert_eq!(again.status.code(), Some(0), "{stdout}\n{}", String::from_utf8_lossy(&again.stderr));
    assert!(!stdout.contains("FAULT"), "{stdout}");
}

/// A fake board behind a pty that sends `bytes` every 20 ms (nothing if empty).
fn fake_board(bytes: Vec<u8>) -> (std::path::PathBuf, std::sync::Arc<std::sync::atomic::AtomicBool>) {
    use nix::fcntl::OFlag;
    use nix::pty::{grantpt, posix_openpt, ptsname_r, unlockpt};
    use std::sync::atomic::{AtomicBool, Ordering};
    let master = posix_openpt(OFlag::O_RDWR | OFlag::O_NOCTTY).unwrap();
    grantpt(&master).unwrap();
    unlockpt(&master).unwrap();
    let path = std::path::PathBuf::from(ptsname_r(&master).unwrap());
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    std::thread::spawn(move || {
        let mut f = std::fs::File::from(std::os::fd::OwnedFd::from(master));
        while !flag.load(Ordering::Relaxed) {
            if !bytes.is_empty() {
                let _ = std::io::Write::write_all(&mut f, &bytes);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    });
    (path, stop)
}

/// The usual failures of a first connection, each in words that say what to do.
#[test]
fn mwr_doctor_explains_a_link_that_does_not_come_up() {
    let hello = {
        let reply = firmware_proto::McuMsg::HelloReply(firmware_proto::HelloReply {
            protocol_version: 99,
            firmware_version: [9, 0, 0],
            um_per_count: 10,
            sample_period_us: 5000,
            watchdog_ms: 100,
        });
        let mut buf = [0u8; firmware_proto::MAX_FRAME_LEN];
        let n = firmware_proto::encode_frame(&reply, &mut buf).unwrap();
        buf[..n].to_vec()
    };
    for (bytes, words) in [
        (Vec::new(), "nothing received"),
        (b"\x13\x37garbage at the wrong baud rate \xff\xfe".to_vec(), "none decodes as an mwr frame"),
        (hello, "protocol mismatch: the robot's firmware speaks version 99"),
    ] {
        let (port, stop) = fake_board(bytes);
        let run = std::process::Command::new(env!("CARGO_BIN_EXE_mwr"))
            .args(["doctor", "--yes", "--serial", port.to_str().unwrap()])
            .output()
            .unwrap();
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "could not run: {stderr}");
        assert!(stderr.contains(words), "{words:?} not in {stderr}");
    }
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_mwr"))
        .args(["doctor", "--serial", "/dev/mwr-no-such-port"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&run.stderr).contains("no such device"));
}
