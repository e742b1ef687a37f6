//! `mwr calibrate`: the linearizer from open-loop step responses.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use mwr::calibrate::file::CalibrationFile;
use mwr::calibrate::plots;
use mwr::calibrate::procedure::{CalibrationConfig, Progress};
use mwr::control::linearizer::Linearizer;
use mwr::harness::calibrate_twin;
use mwr::robot::Actuation;

use super::sim::load_twin_config;

/// Arguments of `mwr calibrate`.
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// Calibrate the lockstep twin (simulated, as fast as the CPU allows).
    #[arg(long, conflicts_with_all = ["serial", "pty"])]
    sim: bool,
    /// Calibrate the robot on this serial port (real hardware, or `mwr sim`'s pty), in real time.
    #[arg(long, conflicts_with = "pty")]
    serial: Option<PathBuf>,
    /// Calibrate the twin behind an in-process pseudo-terminal, in real time (the whole serial path).
    #[arg(long)]
    pty: bool,
    /// Baud rate for --serial.
    #[arg(long, default_value_t = firmware_proto::BAUD)]
    baud: u32,
    /// Do not ask before moving a real robot.
    #[arg(long)]
    yes: bool,
    /// The robot's description (robot.toml); default ./robot.toml, else the paper's robot.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// Twin plant for `--sim` and `--pty`, JSON.
    #[arg(long)]
    twin_config: Option<PathBuf>,
    /// How the `--pty` twin is really built, if not as --robot says.
    #[arg(long)]
    twin_robot: Option<PathBuf>,
    /// Twin seed for `--sim` and `--pty`.
    #[arg(long)]
    seed: Option<u64>,
    /// Where to write the calibration file.
    #[arg(long, default_value = "calibration.json")]
    out: PathBuf,
    /// Also fit the robot's plant (curves, motor lag, dead time, pair
    /// imbalance) and write it as a twin file here, for `mwr serve
    /// --twin-config` (or use `mwr serve --twin-from CALIBRATION`).
    #[arg(long)]
    twin_out: Option<PathBuf>,
    /// Directory for the SVG figures.
    #[arg(long, default_value = "calibration-plots")]
    plots: PathBuf,
    /// Linearizer used to align between steps (a calibration file); default the paper's.
    #[arg(long)]
    calibration: Option<PathBuf>,
    /// Sweep start PWM.
    #[arg(long, default_value_t = 30)]
    pwm_from: u8,
    /// Sweep end PWM.
    #[arg(long, default_value_t = 250)]
    pwm_to: u8,
    /// Sweep increment.
    #[arg(long, default_value_t = 10)]
    pwm_step: u8,
    /// Duration of each step, seconds.
    #[arg(long, default_value_t = 2.0)]
    step_s: f64,
    /// After the pairs, step each wheel alone both ways (each motor's own
    /// dead zone and speeds, for the fitted twin): about 25 min more on top
    /// of the pairs' 10.
    #[arg(long)]
    single_wheel: bool,
}

impl CalibrateArgs {
    fn procedure(&self) -> anyhow::Result<CalibrationConfig> {
        let cfg = CalibrationConfig {
            pwm_from: self.pwm_from,
            pwm_to: self.pwm_to,
            pwm_step: self.pwm_step,
            step_s: self.step_s,
            single_wheel: self.single_wheel,
            ..CalibrationConfig::default()
        };
        cfg.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(cfg)
    }
}

/// Loads a calibration file into a linearizer, or the paper's.
pub fn load_linearizer(path: Option<&PathBuf>) -> anyhow::Result<(String, Linearizer)> {
    match path {
        None => Ok(("paper eqs. 9-12".into(), Linearizer::paper())),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            let f = CalibrationFile::from_json(&text).with_context(|| format!("loading {}", p.display()))?;
            let lin = f.linearizer()?;
            Ok((if f.name.is_empty() { p.display().to_string() } else { f.name }, lin))
        }
    }
}

fn progress_bar() -> ProgressBar {
    let bar = ProgressBar::new(1);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{bar:40}] {pos}/{len} steps {msg}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar
}

fn show(bar: &ProgressBar, p: &Progress) {
    bar.set_length(p.steps_total as u64);
    bar.set_position(p.steps_done as u64);
    if let Some(s) = p.current {
        match s.wheel {
            Some(w) => bar.set_message(format!("wheel {w} alone ({}) at PWM {}", s.actuation.name(), s.pwm)),
            None => bar.set_message(format!("{} at PWM {}", s.actuation.name(), s.pwm)),
        }
    }
}

/// Runs `mwr calibrate`.
pub fn run(args: CalibrateArgs) -> anyhow::Result<()> {
    let cfg = args.procedure()?;
    let (name, active) = load_linearizer(args.calibration.as_ref())?;
    let mut twin = load_twin_config(args.twin_config.as_ref())?;
    if let Some(s) = args.seed {
        twin.seed = s;
    }
    let (robot, _, _) = super::robot::resolve(args.robot.as_ref(), None)?;
    twin.robot = match &args.twin_robot {
        Some(p) if args.pty => super::robot::read(p)?,
        Some(_) => anyhow::bail!("--twin-robot goes with --pty (the lockstep twin is built as --robot says)"),
        None => robot.clone(),
    };
    if args.serial.is_some() || args.pty {
        return live::run(&args, cfg, (name, active), twin, robot);
    }
    anyhow::ensure!(
        args.sim,
        "choose a robot: --sim (lockstep twin), --pty (twin over a pty) or --serial PATH"
    );
    let bar = progress_bar();
    let t0 = Instant::now();
    let file = calibrate_twin(twin, cfg, active, |p| show(&bar, p))?;
    bar.finish_and_clear();
    let wall = t0.elapsed();
    finish(&file, &args, Some(wall.as_secs_f64()))
}

/// Calibration in real time through the daemon's own control loop and
/// serial code, without its HTTP side.
mod live {
    use std::io::{BufRead, IsTerminal, Write};
    use std::time::Duration;

    use anyhow::Context;
    use mwr::calibrate::file::CalibrationFile;
    use mwr::calibrate::procedure::CalibrationConfig;
    use mwr::control::linearizer::Linearizer;
    use mwr::daemon::storage;
    use mwr::robot::RobotDescription;
    use mwr::sim::TwinConfig;
    use mwr::status::JobState;
    use mwr::supervisor::Command;

    use super::{CalibrateArgs, finish, progress_bar, show};
    use crate::cli::live::Live;

    pub fn run(
        args: &CalibrateArgs,
        cfg: CalibrationConfig,
        active: (String, Linearizer),
        twin: TwinConfig,
        robot: RobotDescription,
    ) -> anyhow::Result<()> {
        let est = cfg.estimated_duration_s();
        let side = 2.0 * cfg.area_half_side_mm(active.1.v_max_mm_s());
        println!(
            "calibration: {} steps, about {:.0} min; the robot needs a clear {side:.0} × {side:.0} mm area around its start",
            cfg.pwms().len() * 4,
            est / 60.0
        );
        if args.serial.is_some() && !args.yes && std::io::stdin().is_terminal() {
            print!("press Enter to start (Ctrl-C to cancel) ");
            std::io::stdout().flush()?;
            let mut line = String::new();
            std::io::stdin().lock().read_line(&mut line)?;
        }
        let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
        let (file, wall) = rt.block_on(drive(args, cfg, active, twin, robot))?;
        finish(&file, args, Some(wall))
    }

    async fn drive(
        args: &CalibrateArgs,
        cfg: CalibrationConfig,
        active: (String, Linearizer),
        twin_cfg: TwinConfig,
        robot: RobotDescription,
    ) -> anyhow::Result<(CalibrationFile, f64)> {
        let live = Live::start(
            args.serial.as_deref(),
            args.baud,
            mwr::supervisor::STALE_AFTER_MS,
            twin_cfg,
            robot,
            active,
            "calibrate",
        )?;
        let t0 = std::time::Instant::now();
        live.wait_ready(Duration::from_secs(10)).await?;
        let handle = &live.handle;
        handle
            .command(Command::StartCalibration(cfg))
            .await
            .context("control loop stopped")?
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let bar = progress_bar();
        let mut ctrl_c = std::pin::pin!(tokio::signal::ctrl_c());
        let mut stopping = false;
        let id = loop {
            tokio::select! {
                _ = &mut ctrl_c, if !stopping => {
                    bar.println("Ctrl-C: stopping the motors; keeping the steps measured so far");
                    handle.tell(Command::StopCalibration).await.context("control loop stopped")?;
                    stopping = true;
                }
                _ = tokio::time::sleep(Duration::from_millis(200)) => {}
            }
            let s = handle.status();
            anyhow::ensure!(s.alive, "control loop stopped");
            match s.status.calibration.job.clone() {
                Some(j) if j.state == JobState::Running => {
                    if let Some(p) = &j.progress {
                        show(&bar, p)
                    }
                }
                Some(j) if j.state == JobState::Done => break j.calibration_id.unwrap_or_default(),
                Some(j) if j.state == JobState::Failed => {
                    anyhow::bail!("calibration failed: {}", j.reason.unwrap_or_default())
                }
                _ => {}
            }
        };
        bar.finish_and_clear();
        let json = live
            .db
            .read(move |c| storage::calibration_json(c, Some(id)))
            .await?
            .map(|(_, json)| json)
            .context("calibration result not stored")?;
        let port = live.port.clone();
        live.shutdown().await;
        let mut file = CalibrationFile::from_json(&json).map_err(|e| anyhow::anyhow!("{e}"))?;
        file.name = format!("{} on {}", file.name, port.display());
        Ok((file, t0.elapsed().as_secs_f64()))
    }
}

/// Writes the file and the plots, prints the summary table.
pub fn finish(file: &CalibrationFile, args: &CalibrateArgs, wall_s: Option<f64>) -> anyhow::Result<()> {
    std::fs::write(&args.out, file.to_json_pretty())
        .with_context(|| format!("writing {}", args.out.display()))?;
    let figures = plots::write(file, &args.plots)
        .with_context(|| format!("writing plots to {}", args.plots.display()))?;
    println!("{}", summary(file));
    if let Some(w) = wall_s {
        println!("{} steps in {:.2} s wall", file.steps.len(), w);
    }
    println!("calibration: {}", args.out.display());
    for f in figures {
        println!("plot:        {}", f.display());
    }
    if let Some(path) = &args.twin_out {
        let (robot, _, _) = super::robot::resolve(args.robot.as_ref(), None)?;
        let fit = mwr::sim::fit::fit_plant(file, &robot).context("fitting the plant")?;
        println!("{}", plant_summary(&fit));
        std::fs::write(path, serde_json::to_string_pretty(&fit.twin)?)
            .with_context(|| format!("writing {}", path.display()))?;
        println!("twin:        {}", path.display());
    }
    Ok(())
}

/// One line of what a plant fit found.
pub fn plant_summary(fit: &mwr::sim::fit::PlantFit) -> String {
    format!(
        "plant: dead time {:.1} ms, motor lag {:.1} ms (fit RMS {:.3} mm over {} steps), pair imbalance W1W4 {:+.2} %, W2W3 {:+.2} %",
        fit.dead_time_ms,
        fit.motor_tau_ms,
        fit.response_rms_mm,
        fit.steps,
        fit.pair_imbalance[0] * 100.0,
        fit.pair_imbalance[1] * 100.0
    )
}

/// The table SysId users expect: fit quality per actuation.
pub fn summary(file: &CalibrationFile) -> String {
    let mut s = format!(
        "{:<9} {:>9} {:>8} {:>10} {:>6} {:>9}  PWM(v) = c3·v³ + c2·v² + c1·v + c0\n",
        "actuation", "dead zone", "R²", "RMSE [PWM]", "steps", "outliers"
    );
    for a in Actuation::ALL {
        {
            let e = file.actuations.get(a);
            let [c3, c2, c1, c0] = e.coeffs;
            s += &format!(
                "{:<9} {:>9} {:>8.5} {:>10.2} {:>6} {:>9}  {c3:.5} v³ {c2:+.4} v² {c1:+.4} v {c0:+.3}\n",
                a.name(),
                e.dead_zone_pwm,
                e.r2.unwrap_or(f64::NAN),
                e.rmse_pwm.unwrap_or(f64::NAN),
                e.points,
                e.outlier_pwms.len(),
            );
        }
    }
    s += &format!(
        "v_max: {} mm/s{}",
        file.v_max_mm_s,
        if file.complete { "" } else { "  (INCOMPLETE: stopped early)" }
    );
    s
}
