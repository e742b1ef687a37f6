//! UMBmark as a guided procedure: mwr drives the square (as go-tos, under
//! the supervisor like any run), the user measures where the robot really
//! stopped relative to a mark at its start, and mwr computes E_max,syst and
//! proposes the corrections. Without `--serial` the twin plays the robot
//! and its ground truth plays the tape measure.

use std::io::{BufRead, IsTerminal, Write};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use mwr::control::goto::arrival;
use mwr::control::run::{RunConfig, RunPlan};
use mwr::daemon::storage::StorageMsg;
use mwr::doctor::umbmark::{Direction, Square, analyse};
use mwr::geometry::{Pose, Vec2};
use mwr::sim::TwinConfig;
use mwr::status::RunPhase;
use mwr::supervisor::RunStart;

use super::live::Live;
use super::umbmark_args::UmbmarkArgs;

/// Runs the guided procedure.
pub fn run(a: &UmbmarkArgs) -> anyhow::Result<()> {
    let (robot, source, _) = super::robot::resolve(a.robot.as_ref(), None)?;
    let linearizer = super::calibrate::load_linearizer(a.calibration.as_ref())?;
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async {
        let live = Live::start(
            a.serial.as_deref(),
            firmware_proto::BAUD,
            100.0,
            TwinConfig { robot: robot.clone(), ..TwinConfig::default() },
            robot.clone(),
            linearizer,
            "umbmark",
        )?;
        live.wait_ready(Duration::from_secs(5)).await?;
        println!(
            "UMBmark on {} (description from {source}): a {:.0} mm square, {} times clockwise then {} times \
             counter-clockwise. Clear a {:.0} mm square ahead of and beside the robot, both ways.",
            live.port.display(),
            a.side_mm,
            a.runs,
            a.runs,
            a.side_mm + 300.0
        );
        let result = squares(&live, a).await;
        live.shutdown().await;
        let (cw, ccw) = result?;
        let u = analyse(a.side_mm, &cw, &ccw, &robot)?;
        println!(
            "E_max,syst {:.1} mm (clockwise centroid {:.1} mm, counter-clockwise {:.1} mm)",
            u.e_max_syst_mm, u.cw.r_cg_mm, u.ccw.r_cg_mm
        );
        let c = &u.corrections;
        println!(
            "turn scale k {:.4} (the estimate's turn over the true one), each side bends {:.3}°/m; \
             explained but for {:.1} mm",
            c.turn_scale, c.bend_deg_per_m, c.unexplained_mm
        );
        if u.diff.is_empty() {
            println!("no correction: the description explains the square");
        } else {
            println!("\nproposed changes to the description:\n{}", u.diff);
            println!(
                "(a turn scale is D or mouse 2's counts_scale: `mwr doctor`'s measured push tells which; \
                 apply D only once the scales are right)"
            );
        }
        if let Some(p) = &a.write {
            std::fs::write(p, u.proposed.to_toml()).with_context(|| format!("writing {}", p.display()))?;
            println!("written to {}", p.display());
        }
        Ok(())
    })
}

async fn squares(live: &Live, a: &UmbmarkArgs) -> anyhow::Result<(Vec<Vec2>, Vec<Vec2>)> {
    let (mut cw, mut ccw) = (Vec::new(), Vec::new());
    for (dir, out) in [(Direction::Cw, &mut cw), (Direction::Ccw, &mut ccw)] {
        for i in 0..a.runs {
            let name = if dir == Direction::Cw { "clockwise" } else { "counter-clockwise" };
            ask(
                live,
                &format!(
                    "{name} square {}/{}: mark the robot's centre and heading on the floor, then press Enter",
                    i + 1,
                    a.runs
                ),
            )?;
            let est_start = pose(live);
            let true_start = live.twin.as_ref().and_then(|t| t.truth()).map(|t| t.pose);
            let mut square = Square::new(est_start, a.side_mm, dir);
            while let Some(target) = square.next(pose(live)) {
                drive(live, target).await?;
            }
            tokio::time::sleep(Duration::from_millis(500)).await;
            let est = est_start.to_robot(pose(live).pos - est_start.pos);
            let measured = match (&live.twin, true_start) {
                (Some(t), Some(t0)) => {
                    let t1 = t.truth().context("the twin's truth")?.pose;
                    let m = t0.to_robot(t1.pos - t0.pos);
                    println!("the twin: measured {:.1} mm right, {:.1} mm ahead of the mark", m.x, m.y);
                    m
                }
                _ => measure()?,
            };
            let e = measured - est;
            println!(
                "return error {:.1} mm right, {:.1} mm ahead (the estimate says {:.1}, {:.1})",
                e.x, e.y, est.x, est.y
            );
            out.push(e);
        }
    }
    Ok((cw, ccw))
}

fn pose(live: &Live) -> Pose {
    let p = live.handle.status().status.pose;
    Pose { pos: Vec2::new(p.x_mm, p.y_mm), heading_rad: p.heading_deg.to_radians() }
}

/// One go-to, stored like `POST /api/goto`'s, driven to its end.
async fn drive(live: &Live, target: mwr::control::goto::Target) -> anyhow::Result<()> {
    let (points, shape) = target.route(pose(live));
    let path = Arc::new(shape.build(&points)?);
    let path_id = live
        .db
        .ask(|reply| StorageMsg::SavePath {
            name: target.describe(),
            points: points.iter().map(|p| [p.x, p.y]).collect(),
            preset: None,
            shape: serde_json::to_string(&shape).unwrap_or_default(),
            length_mm: path.length_mm(),
            purpose: Some("goto"),
            reply,
        })
        .await?;
    let cfg = arrival(RunConfig::default());
    let cfg = RunConfig { reference: cfg.reference.resolve(&path), ..cfg };
    let robot = live.handle.status().robot.clone();
    let plan = Some(Arc::new(RunPlan::new(&path, &cfg, &robot)));
    let started = live
        .handle
        .start_run(RunStart { id: 0, path_id, path, cfg, plan })
        .await
        .context("control loop stopped")?
        .map_err(|e| anyhow::anyhow!("{}: {e}", target.describe()))?;
    let mut watch = live.handle.watch();
    let ended = watch
        .wait_for(|s| {
            !s.alive || (s.status.run.id == Some(started.id) && s.status.run.state != RunPhase::Running)
        })
        .await
        .context("control loop stopped")?
        .clone();
    anyhow::ensure!(ended.alive, "control loop stopped");
    let run = &ended.status.run;
    anyhow::ensure!(
        run.state == RunPhase::Completed,
        "{}: the run ended {:?}: {}",
        target.describe(),
        run.state,
        run.reason.clone().unwrap_or_default()
    );
    Ok(())
}

fn ask(live: &Live, prompt: &str) -> anyhow::Result<()> {
    if live.twin.is_some() {
        println!("{prompt} (the twin: marked)");
        return Ok(());
    }
    anyhow::ensure!(
        std::io::stdin().is_terminal(),
        "the guided UMBmark needs a terminal to ask for the measurements"
    );
    print!("{prompt} ");
    std::io::stdout().flush()?;
    std::io::stdin().lock().read_line(&mut String::new())?;
    Ok(())
}

/// The user's measurement: where the robot's centre is relative to the
/// mark, in the mark's frame.
fn measure() -> anyhow::Result<Vec2> {
    loop {
        print!(
            "where is the robot's centre now relative to the mark? x (mm to the right of the start heading) and y (mm ahead), e.g. `-12 35`: "
        );
        std::io::stdout().flush()?;
        let mut line = String::new();
        std::io::stdin().lock().read_line(&mut line)?;
        let v: Vec<f64> =
            line.split([' ', ',', '\t']).filter(|s| !s.is_empty()).filter_map(|s| s.parse().ok()).collect();
        match v[..] {
            [x, y] if x.is_finite() && y.is_finite() && x.abs() < 5000.0 && y.abs() < 5000.0 => {
                return Ok(Vec2::new(x, y));
            }
            _ => println!("{:?}: two numbers in mm, each within ±5000", line.trim()),
        }
    }
}
