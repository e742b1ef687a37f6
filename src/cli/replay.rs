//! `mwr replay`: a recorded run driven again through the supervisor;
//! optionally with a corrected robot description, and re-published to
//! Foxglove.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use mwr::control::run::RunState;
use mwr::dash::channels::{Channels, StatusView};
use mwr::dash::live::LiveServer;
use mwr::dash::replay::{ReplayReport, read, replay};

/// Arguments of `mwr replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// The recording (`GET /api/runs/{id}/recording.mcap`).
    file: PathBuf,
    /// Replay with this robot description (robot.toml) instead of the
    /// recorded one: e.g. a corrected mouse spacing. The differences to the
    /// recorded poses are printed.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// Re-publish the replayed run to a Foxglove server on this address
    /// (loopback), paced by the recorded times. Without an address, a free
    /// port (printed), so it never clashes with a running daemon's 8765.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:0")]
    to_foxglove: Option<SocketAddr>,
    /// With --to-foxglove: wait for a Foxglove client to connect before
    /// publishing, so it sees the run from its start.
    #[arg(long, requires = "to_foxglove")]
    wait: bool,
    /// Replay speed for --to-foxglove: 1 is real time, 10 ten times faster (0.01..1000).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Print the report as JSON (with every tick's recorded and replayed pose).
    #[arg(long)]
    json: bool,
    /// Replay a recording cut short by a crash up to where it ends. Without
    /// it such a file is refused: `mwr serve` recovers it at start-up.
    #[arg(long)]
    partial: bool,
}

/// Runs it.
pub fn run(a: ReplayArgs) -> anyhow::Result<()> {
    super::bounds::flag(super::bounds::REPLAY_SPEED, a.speed)?;
    let bytes = mwr::dash::replay::read_file(&a.file)
        .with_context(|| format!("{} is not a readable recording", a.file.display()))?;
    let rec = read(&bytes).with_context(|| format!("{} is not a readable recording", a.file.display()))?;
    if rec.truncated && !a.partial {
        anyhow::bail!(
            "{} is not a readable recording: it ends early (cut short by a crash?), whole records end at byte {} of {}; \
             `mwr serve` recovers such a file at start-up (keeping the cut original in recordings/damaged/), \
             or replay what it holds with --partial",
            a.file.display(),
            rec.readable_bytes,
            bytes.len()
        );
    }
    let robot = a.robot.as_ref().map(|p| super::robot::read(p)).transpose()?;
    if rec.truncated {
        eprintln!("mwr: {} ends early (cut short by a crash?): replaying what it holds", a.file.display());
    }
    // The supervisor logs what it decides as it would live; the report
    // below says it once.
    let report = tracing::subscriber::with_default(tracing::subscriber::NoSubscriber::default(), || {
        replay(&rec, robot.as_ref())
    })
    .with_context(|| format!("replaying {}", a.file.display()))?;
    if a.json {
        let poses: Vec<_> =
            report.poses.iter().map(|p| serde_json::json!([p.t_s, p.recorded, p.replayed])).collect();
        let mut v = serde_json::to_value(&report)?;
        v["poses"] = serde_json::Value::Array(poses);
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print_report(&report, robot.is_some());
    }
    if let Some(addr) = a.to_foxglove {
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
        rt.block_on(republish(addr, a.speed, a.wait, &rec, &report))?;
    }
    Ok(())
}

fn print_report(r: &ReplayReport, corrected: bool) {
    println!("replayed {} samples into {} ticks", r.samples, r.ticks);
    if corrected {
        println!(
            "with the given robot description the poses move by up to {:.3} mm and {:.3}°",
            r.max_position_diff_mm, r.max_heading_diff_deg
        );
        if let Some(last) = r.poses.last() {
            println!(
                "  end: recorded ({:.2}, {:.2}) mm {:.3}°, replayed ({:.2}, {:.2}) mm {:.3}°",
                last.recorded[0],
                last.recorded[1],
                last.recorded[2],
                last.replayed[0],
                last.replayed[1],
                last.replayed[2]
            );
        }
    } else {
        println!(
            "largest difference to the recorded poses: {:.3e} mm, {:.3e}° ({})",
            r.max_position_diff_mm,
            r.max_heading_diff_deg,
            if r.max_position_diff_mm <= 1e-9 { "reproduced" } else { "NOT reproduced" }
        );
    }
    if r.max_pwm_diff == 0 {
        println!("commanded PWM: the same on every tick both drove");
    } else {
        println!("commanded PWM: differs by up to {} on some tick", r.max_pwm_diff);
    }
    match (r.model_error_median_mm, r.max_model_error_diff_mm) {
        (Some(m), Some(d)) => println!(
            "model error (the shadow twin of the recording's model.json): median {m:.2} mm over the run's \
             windows; per tick within {d:.3e} mm of the recorded"
        ),
        (None, Some(d)) => println!("model error: per tick within {d:.3e} mm of the recorded"),
        _ => {
            println!("model error: the recording has no shadow twin (no calibration with traces was active)")
        }
    }
    let end = |state: RunState, reason: &Option<String>| {
        format!("{}{}", state.name(), reason.as_ref().map(|r| format!(" ({r})")).unwrap_or_default())
    };
    match &r.replayed_end {
        Some(e) => println!(
            "replayed end: {} at sample {}, {:.3} s in",
            end(e.state, &e.reason),
            e.sample_seq.map_or("-".into(), |s| s.to_string()),
            e.after_s
        ),
        None => println!(
            "replayed end: still driving where the recording ends — something outside the run ended it \
             (a stop, an e-stop, a lost port, a storage fault or a shutdown)"
        ),
    }
    if let Some(e) = &r.recorded_end {
        println!("recorded end: {}", end(e.state, &e.reason));
    }
    match r.same_end() {
        Some(true) => println!("the replay ends as the recorded run did"),
        Some(false) => println!("the replay ends differently from the recorded run"),
        None => {}
    }
}

async fn republish(
    addr: SocketAddr,
    speed: f64,
    wait: bool,
    rec: &mwr::dash::replay::Recording,
    report: &ReplayReport,
) -> anyhow::Result<()> {
    use std::sync::atomic::Ordering;
    let server = LiveServer::start(addr, "mwr replay", Default::default(), None).await?;
    println!("Foxglove: open ws://{}:{} (replaying at {speed}×; Ctrl-C stops)", server.ip(), server.port());
    if wait {
        println!("waiting for a Foxglove client to connect");
        while server.clients.load(Ordering::Relaxed) == 0 {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => { server.stop(); return Ok(()) }
                _ = tokio::time::sleep(Duration::from_millis(50)) => {}
            }
        }
        // Let the client subscribe to the channels it was just offered.
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    let mut channels = Channels::new(&server.ctx)?;
    let robot = rec.robot.clone().unwrap_or_default();
    let Some(t0) = report.poses.first().map(|p| p.at_ns) else { return Ok(()) };
    let started = tokio::time::Instant::now();
    let wall0 = mwr::dash::live::now_ns();
    let mut statuses = rec.statuses.iter().peekable();
    // Times that run backwards (a damaged or hand-edited file) are held at
    // the latest one, said once: the replay still ends.
    let (mut latest, mut said) = (t0, false);
    for (i, (p, (_, tick))) in report.poses.iter().zip(rec.run_ticks()).enumerate() {
        if p.at_ns < latest && !said {
            eprintln!(
                "mwr: the recording's log times run backwards at tick {i}: replaying them at the latest time"
            );
            said = true;
        }
        latest = latest.max(p.at_ns);
        let offset = Duration::from_secs_f64((latest - t0) as f64 * 1e-9 / speed);
        tokio::time::sleep_until(started + offset).await;
        let ns = wall0 + offset.as_nanos() as u64;
        // The recorded statuses up to this tick, then the tick with its replayed pose.
        while let Some((_, s)) = statuses.next_if(|(at, _)| *at <= p.at_ns) {
            channels.status(&StatusView { status: s, robot: &robot, path: rec.path.as_ref() }, ns);
        }
        let [x_mm, y_mm, heading_deg] = p.replayed;
        channels.tick(&mwr::telemetry::Tick { x_mm, y_mm, heading_deg, ..*tick }, ns);
    }
    // The clients keep what they were sent for as long as they stay
    // connected; the server stays up while one does (or until Ctrl-C).
    println!("replay published; serving until the last client disconnects (Ctrl-C stops)");
    while server.clients.load(Ordering::Relaxed) > 0 {
        tokio::select! {
            _ = tokio::signal::ctrl_c() => break,
            _ = tokio::time::sleep(Duration::from_millis(100)) => {}
        }
    }
    server.stop();
    Ok(())
}
