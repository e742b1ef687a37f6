//! `mwr doctor`: bring-up from the terminal — handshake, firmware, battery
//! and live mouse counts, then (with confirmation) the motion test and the
//! hand turn, then the findings and the proposed robot.toml as a diff.

use std::io::{BufRead, IsTerminal, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use mwr::control::linearizer::Linearizer;
use mwr::doctor::DoctorJob;
use mwr::doctor::{Diagnosis, DoctorConfig, Severity, Stage};
use mwr::robot::RobotDescription;
use mwr::sim::FaultKind;
use mwr::supervisor::Command;

use super::live::Live;
use super::sim::load_twin_config;

/// Arguments of `mwr doctor`.
#[derive(Debug, clap::Args)]
pub struct DoctorArgs {
    /// The robot's serial port (e.g. /dev/ttyACM0; `mwr ports` lists them);
    /// without it, the embedded twin behind a pseudo-terminal.
    #[arg(long)]
    serial: Option<PathBuf>,
    /// Baud rate for --serial.
    #[arg(long, default_value_t = firmware_proto::BAUD)]
    baud: u32,
    /// No sample from the robot for this long stops the bring-up, ms
    /// (10..10000; as `mwr serve --stale-ms`).
    #[arg(long, default_value_t = mwr::supervisor::STALE_AFTER_MS)]
    stale_ms: f64,
    /// The description to check (robot.toml); default ./robot.toml, else the paper's robot.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// How the twin is really built (a robot.toml), to try a miswired robot without hardware.
    #[arg(long, conflicts_with = "serial")]
    twin_robot: Option<PathBuf>,
    /// The twin's plant (JSON).
    #[arg(long, conflicts_with = "serial")]
    twin_config: Option<PathBuf>,
    /// Do not ask before moving the robot.
    #[arg(long)]
    yes: bool,
    /// Skip the hand turn (the mouse spacing is then not checked).
    #[arg(long)]
    no_hand_turn: bool,
    /// Skip the measured push (the mice's scale is then not checked).
    #[arg(long)]
    no_hand_push: bool,
    /// Write the proposed description to this file (e.g. robot.toml).
    #[arg(long)]
    write: Option<PathBuf>,
    /// Duty of the driven wheel, 40..220.
    #[arg(long, default_value_t = 150)]
    pwm: u8,
}

/// Runs `mwr doctor`: exit 0 when every finding is ok or a warning,
/// [`super::exit::FOUND_FAULTS`] when one is a FAULT, an error when the bring-up
/// could not run.
pub fn run(args: DoctorArgs) -> anyhow::Result<std::process::ExitCode> {
    super::bounds::flag(super::bounds::STALE_MS, args.stale_ms)?;
    let cfg = DoctorConfig {
        pwm: args.pwm,
        hand_turn: !args.no_hand_turn,
        hand_push: !args.no_hand_push,
        ..DoctorConfig::default()
    };
    cfg.validate().map_err(|e| anyhow::anyhow!("--pwm: {e}"))?;
    let (robot, source, _) = super::robot::resolve(args.robot.as_ref(), None)?;
    let mut twin = load_twin_config(args.twin_config.as_ref())?;
    twin.robot = match &args.twin_robot {
        Some(p) => super::robot::read(p)?,
        None => robot.clone(),
    };
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let diagnosis = rt.block_on(drive(&args, cfg, robot.clone(), &source, twin))?;
    report(&diagnosis, &source);
    if let Some(path) = &args.write {
        let text = format!("# Robot description, written by mwr doctor.\n\n{}", diagnosis.proposed.to_toml());
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
        println!("written: {}", path.display());
    } else if diagnosis.changed {
        println!("to save it: add --write robot.toml (or apply it from the web UI's Robot tab)");
    }
    Ok(if diagnosis.findings.iter().any(|f| f.severity == Severity::Fault) {
        std::process::ExitCode::from(super::exit::FOUND_FAULTS)
    } else {
        std::process::ExitCode::SUCCESS
    })
}

async fn drive(
    args: &DoctorArgs,
    cfg: DoctorConfig,
    robot: RobotDescription,
    source: &str,
    twin: mwr::sim::TwinConfig,
) -> anyhow::Result<Diagnosis> {
    let paper = ("paper eqs. 9-12".to_string(), Linearizer::paper());
    let live = Live::start(args.serial.as_deref(), args.baud, args.stale_ms, twin, robot, paper, "doctor")?;
    live.wait_ready(Duration::from_secs(5)).await?;
    tokio::time::sleep(Duration::from_millis(600)).await;
    let s = live.handle.status();
    println!(
        "robot on {}{}: firmware {}, battery {}, mice {} µm/count; description from {source}",
        live.port.display(),
        if live.twin.is_some() { " (the twin)" } else { "" },
        s.status.link.firmware.as_deref().unwrap_or("?"),
        s.status.link.battery_mv.map_or("?".into(), |mv| format!("{:.2} V", mv as f64 / 1000.0)),
        s.status.mice.um_per_count,
    );
    anyhow::ensure!(
        s.status.link.samples > 0,
        "the robot answered the handshake but sends no samples: check its firmware's sample timer"
    );
    let c = s.status.mice.counts();
    println!("mouse counts (sensor axes): mouse 1 {:?}, mouse 2 {:?}", c[0], c[1]);
    for (m, silent) in s.status.mice.timeouts().iter().enumerate() {
        if *silent {
            println!("mouse {} is not reporting", m + 1);
        }
    }
    confirm(args, live.twin.is_some(), &cfg)?;
    live.handle
        .command(Command::StartDoctor(cfg))
        .await
        .context("control loop stopped")?
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut ctrl_c = std::pin::pin!(tokio::signal::ctrl_c());
    let mut shown = String::new();
    let (mut asked, mut asked_push) = (false, false);
    let result = loop {
        tokio::select! {
            _ = &mut ctrl_c => {
                live.handle.tell(Command::StopDoctor).await.context("control loop stopped")?;
                live.shutdown().await;
                anyhow::bail!("stopped by Ctrl-C (motors off)");
            }
            _ = tokio::time::sleep(Duration::from_millis(100)) => {}
        }
        let s = live.handle.status();
        anyhow::ensure!(s.alive, "control loop stopped");
        match s.doctor.clone() {
            Some(DoctorJob::Running { stage }) => {
                let line = stage.label();
                if line != shown {
                    println!("{line}");
                    shown = line;
                }
                if matches!(stage, Stage::HandTurn { .. }) && !asked {
                    asked = true;
                    let done = hand_turn(&live).await?;
                    live.handle
                        .command(Command::DoctorHandTurn(done))
                        .await
                        .context("control loop stopped")?
                        .map_err(|e| anyhow::anyhow!("{e}"))?;
                }
                if matches!(stage, Stage::HandPush { .. }) && !asked_push {
                    asked_push = true;
                    let length_mm = hand_push(&live).await?;
                    live.handle
                        .command(Command::DoctorHandPush(length_mm))
                        .await
                        .context("control loop stopped")?
                        .map_err(|e| anyhow::anyhow!("{e}"))?;
                }
            }
            Some(DoctorJob::Done { diagnosis }) => break Ok(*diagnosis),
            Some(DoctorJob::Failed { reason }) => {
                break Err(anyhow::anyhow!("the bring-up stopped: {reason}"));
            }
            None => {}
        }
    };
    live.shutdown().await;
    result
}

fn confirm(args: &DoctorArgs, twin: bool, cfg: &DoctorConfig) -> anyhow::Result<()> {
    if args.yes || twin {
        return Ok(());
    }
    anyhow::ensure!(
        std::io::stdin().is_terminal(),
        "refusing to move a real robot without --yes when not at a terminal"
    );
    print!(
        "the robot will drive each wheel alone, forward then back, at PWM {} for {} s each (about {:.0} s, a \
         few millimetres). Keep a hand on its power switch. Press Enter to start (Ctrl-C cancels) ",
        cfg.pwm,
        cfg.drive_s,
        cfg.motion_duration_s()
    );
    std::io::stdout().flush()?;
    let mut line = String::new();
    std::io::stdin().lock().read_line(&mut line)?;
    Ok(())
}

/// The hand-turn step: the twin is turned for the user; a real robot is
/// turned by the user, who says so. Returns whether it was turned.
async fn hand_turn(live: &Live) -> anyhow::Result<bool> {
    if let Some(twin) = &live.twin {
        println!("the twin: turning it one full turn by hand, over 3 s");
        twin.inject(FaultKind::HandTurn { turns: 1.0 }, 3.0);
        tokio::time::sleep(Duration::from_millis(3300)).await;
        return Ok(true);
    }
    if !std::io::stdin().is_terminal() {
        println!("not at a terminal: skipping the hand turn (the mouse spacing is not checked)");
        return Ok(false);
    }
    print!(
        "turn the robot ONE full turn by hand (either way, about any point), then press Enter (s + Enter skips) "
    );
    std::io::stdout().flush()?;
    let t0 = Instant::now();
    let line = tokio::task::spawn_blocking(|| {
        let mut line = String::new();
        std::io::stdin().lock().read_line(&mut line).map(|_| line)
    })
    .await??;
    let skip = line.trim().eq_ignore_ascii_case("s");
    if !skip && t0.elapsed() < Duration::from_secs(1) {
        println!("(that was quick: if the robot did not turn, the spacing will be flagged as not measured)");
    }
    Ok(!skip)
}

/// The measured push: the twin is pushed for the user; a real robot is
/// pushed by the user, who enters the length. Returns it, or `None` to skip.
async fn hand_push(live: &Live) -> anyhow::Result<Option<f64>> {
    const TWIN_PUSH_MM: f64 = 300.0;
    if let Some(twin) = &live.twin {
        println!("the twin: pushing it {TWIN_PUSH_MM} mm straight ahead by hand, over 3 s");
        twin.inject(FaultKind::HandPush { forward_mm: TWIN_PUSH_MM }, 3.0);
        tokio::time::sleep(Duration::from_millis(3300)).await;
        return Ok(Some(TWIN_PUSH_MM));
    }
    if !std::io::stdin().is_terminal() {
        println!("not at a terminal: skipping the measured push (the mice's scale is not checked)");
        return Ok(None);
    }
    loop {
        print!(
            "push the robot STRAIGHT (no turn) along a ruler or a taped edge, 300 mm or more; then enter the \
             length pushed in mm (Enter alone skips): "
        );
        std::io::stdout().flush()?;
        let line = tokio::task::spawn_blocking(|| {
            let mut line = String::new();
            std::io::stdin().lock().read_line(&mut line).map(|_| line)
        })
        .await??;
        let text = line.trim();
        if text.is_empty() {
            return Ok(None);
        }
        match text
            .parse::<f64>()
            .map_err(|e| e.to_string())
            .and_then(|l| mwr::doctor::procedure::PUSH_LENGTH.check(l).map_err(|e| e.to_string()))
        {
            Ok(l) => return Ok(Some(l)),
            Err(e) => println!("{text:?}: {e}"),
        }
    }
}

fn report(d: &Diagnosis, source: &str) {
    println!();
    for f in &d.findings {
        let tag = match f.severity {
            Severity::Fault => "FAULT",
            Severity::Warning => "warn ",
            Severity::Ok => "ok   ",
        };
        println!("{tag} {}", f.text);
    }
    if let Some(r) = d.fit_residual {
        println!("fit residual {:.2} % of the motion measured", r * 100.0);
    }
    if d.changed {
        println!("\nproposed changes to the description (from {source}):\n{}", d.diff);
    } else {
        println!("\nthe robot matches its description");
    }
}
