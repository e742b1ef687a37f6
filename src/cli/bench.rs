//! `mwr bench paper` and `mwr bench perf`.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use mwr::bench::findings;
use mwr::bench::paper::{PaperOptions, run_suite};
use mwr::bench::report::{self, stat};
use mwr::bench::{estop, perf, resources};
use mwr::control::controller::ControllerKind;
use mwr::daemon::loop_stats::PeriodSummary;
use mwr::experiment::suite::NEAR_90_270;

use mwr::sim::TwinPreset;

use super::calibrate::load_linearizer;

/// `mwr bench …`.
#[derive(Debug, clap::Subcommand)]
pub enum BenchCommand {
    /// The paper's experiments (`docs/method.md` §5) on the lockstep twin, for each controller.
    Paper(PaperArgs),
    /// Control tick cost, lockstep speed, and the daemon's loop timing under load.
    Perf(PerfArgs),
    /// Lockstep speed only: the twin alone and with the host session, median of `--runs`.
    Lockstep(LockstepArgs),
    /// `mwr tune` judged: units of the realistic twin calibrated, tuned on
    /// their fitted twins, then run on themselves; wall time per tune.
    Tune(TuneBenchArgs),
    /// UMBmark (Borenstein & Feng): the square both ways, E_max,syst and the
    /// corrections, on twins with injected errors before and after them; with
    /// `--serial`, the guided procedure on a real robot.
    Umbmark(super::umbmark::UmbmarkArgs),
    /// VDA 5050 fleets of twin daemons on one Mosquitto: messages/s,
    /// order-to-first-motion, state age, CPU, and the 15 ms loop's jitter
    /// beside a bare timer.
    Fleet(super::bench_fleet::FleetArgs),
}

/// Arguments of `mwr bench tune`.
#[derive(Debug, clap::Args)]
pub struct TuneBenchArgs {
    /// Units (`unit_seed`s) of the realistic twin, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "2,5,8")]
    units: Vec<u64>,
    /// Controllers, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "lag,lag_plus")]
    controllers: Vec<String>,
    /// Candidates per tune.
    #[arg(long, default_value_t = mwr::tune::DEFAULT_EVALUATIONS)]
    evaluations: usize,
    /// Worker threads (default: one per CPU).
    #[arg(long)]
    threads: Option<usize>,
}

/// Arguments of `mwr bench lockstep`.
#[derive(Debug, clap::Args)]
pub struct LockstepArgs {
    /// Runs (the median is printed, with the range).
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// Twin time per run, s.
    #[arg(long, default_value_t = 200.0)]
    sim_s: f64,
}

/// Arguments of `mwr bench paper`.
#[derive(Debug, clap::Args)]
pub struct PaperArgs {
    /// Repeats per path (different seeds).
    #[arg(long, default_value_t = 3)]
    repeats: u32,
    /// Base seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output directory.
    #[arg(long, default_value = "bench-results")]
    out: PathBuf,
    /// Controllers, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "lag,ik,lag_plus")]
    controllers: Vec<String>,
    /// Worker threads (default: one per CPU).
    #[arg(long)]
    threads: Option<usize>,
    /// Linearizer (calibration file); default: calibrate the twin first,
    /// as the paper calibrated its robot.
    #[arg(long)]
    calibration: Option<PathBuf>,
    /// Which twin: `realistic` (motors that differ from their curves as
    /// real ones do) or `ideal` (exactly the paper's curves).
    #[arg(long, value_enum, default_value_t = TwinPreset::Realistic)]
    twin_preset: TwinPreset,
    /// `paper` (the paper's 34 paths) or `extended` (turning, smooth and
    /// profiled paths, and the geometry claim).
    #[arg(long, value_enum, default_value_t = Suite::Paper)]
    suite: Suite,
}

/// Which suite `mwr bench paper` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Suite {
    /// The paper's experiments.
    Paper,
    /// Paths as users draw them (`mwr::bench::extended`).
    Extended,
}

/// Arguments of `mwr bench perf`.
#[derive(Debug, clap::Args)]
pub struct PerfArgs {
    /// A running daemon (host:port); without it one is started with the embedded twin.
    #[arg(long)]
    url: Option<String>,
    /// WebSocket clients.
    #[arg(long, default_value_t = 100)]
    clients: usize,
    /// Foxglove clients, each subscribed to every topic.
    #[arg(long, default_value_t = 5)]
    foxglove_clients: usize,
    /// REST clients (each ~50 requests/s).
    #[arg(long, default_value_t = 4)]
    rest: usize,
    /// Load duration, seconds.
    #[arg(long, default_value_t = 60.0)]
    duration_s: f64,
    /// Bare-timer baseline duration, seconds.
    #[arg(long, default_value_t = 10.0)]
    baseline_s: f64,
}

/// Runs `mwr bench`.
pub fn run(cmd: BenchCommand) -> anyhow::Result<()> {
    match cmd {
        BenchCommand::Paper(a) => paper(a),
        BenchCommand::Perf(a) => perf_cmd(a),
        BenchCommand::Lockstep(a) => lockstep_cmd(a),
        BenchCommand::Tune(a) => tune_cmd(a),
        BenchCommand::Umbmark(a) => super::umbmark::run(a),
        BenchCommand::Fleet(a) => super::bench_fleet::run(a),
    }
}

fn tune_cmd(a: TuneBenchArgs) -> anyhow::Result<()> {
    let controllers = a
        .controllers
        .iter()
        .map(|c| ControllerKind::from_name(c.trim()).with_context(|| format!("unknown controller {c:?}")))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let threads = a.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
    println!(
        "{:<5} {:<9} {:>7} {:>6} {:>14} {:>14} {:>14} {:>14} {:>12}",
        "unit", "ctrl", "wall s", "cands", "8 twin", "∞ twin", "8 true", "∞ true", "worst path"
    );
    let mut walls = Vec::new();
    for &u in &a.units {
        let t = Instant::now();
        let unit = mwr::bench::tune::unit(u, threads)?;
        let cal_s = t.elapsed().as_secs_f64();
        for &c in &controllers {
            let t = Instant::now();
            let j = mwr::bench::tune::judge(&unit, c, a.evaluations)?;
            // The search alone (judging runs the unit twice more).
            let wall = t.elapsed().as_secs_f64();
            walls.push(wall);
            let pct = |i: usize| 100.0 * j.true_change(i);
            let twin = |i: usize| j.tune.paths[i].iae_change_pct;
            let worst = (0..j.tune.paths.len()).map(pct).fold(f64::NEG_INFINITY, f64::max);
            println!(
                "{u:<5} {:<9} {wall:>7.2} {:>6} {:>13.0}% {:>13.0}% {:>13.0}% {:>13.0}% {:>11.0}%",
                c.name(),
                j.tune.evaluations,
                twin(0),
                twin(1),
                pct(0),
                pct(1),
                worst
            );
        }
        println!("      (unit {u} calibrated and fitted in {cal_s:.2} s)");
    }
    walls.sort_by(f64::total_cmp);
    println!(
        "tune + judge wall: median {:.2} s, max {:.2} s on {threads} threads (IAE change: negative is better; `twin` as predicted, `true` on the unit)",
        walls[walls.len() / 2],
        walls[walls.len() - 1]
    );
    Ok(())
}

fn lockstep_cmd(a: LockstepArgs) -> anyhow::Result<()> {
    super::bounds::flag(super::bounds::RUNS, a.runs as f64)?;
    super::bounds::flag(super::bounds::SIM_S, a.sim_s)?;
    let (mut alone, mut session): (Vec<f64>, Vec<f64>) =
        (0..a.runs).map(|_| perf::lockstep_speed(a.sim_s)).unzip();
    let show = |name: &str, v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        println!(
            "{name:<38} {:>9.0}× real time (median of {}; {:.0}–{:.0})",
            v[v.len() / 2],
            v.len(),
            v[0],
            v[v.len() - 1]
        );
    };
    show("lockstep twin alone", &mut alone);
    show("with session + supervisor + lag_plus run", &mut session);
    Ok(())
}

fn paper(a: PaperArgs) -> anyhow::Result<()> {
    let controllers = a
        .controllers
        .iter()
        .map(|c| {
            ControllerKind::from_name(c.trim())
                .with_context(|| format!("unknown controller {c:?} (lag, ik, lag_plus)"))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    super::bounds::flag(super::bounds::REPEATS, a.repeats as f64)?;
    let twin = mwr::sim::TwinConfig { seed: a.seed, unit_seed: Some(a.seed), ..a.twin_preset.config() };
    let lin = match &a.calibration {
        Some(_) => load_linearizer(a.calibration.as_ref())?.1,
        None => {
            let t = Instant::now();
            let lin = mwr::experiment::calibrated(&twin).context("calibrating the twin")?;
            println!(
                "calibrated the {:?} twin (unit {}) in {:.2} s wall",
                a.twin_preset,
                a.seed,
                t.elapsed().as_secs_f64()
            );
            lin
        }
    };
    let mut opts =
        PaperOptions { repeats: a.repeats, seed: a.seed, controllers, twin, ..PaperOptions::default() };
    if let Some(t) = a.threads {
        opts.threads = t.max(1);
    }
    if a.suite == Suite::Extended {
        return super::bench_extended::run(&opts, &lin, &a.out);
    }
    let bar = ProgressBar::new(1);
    bar.set_style(
        ProgressStyle::with_template("[{bar:40}] {pos}/{len} runs {elapsed}")?.progress_chars("=> "),
    );
    let t0 = Instant::now();
    let runs = run_suite(&opts, &lin, |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    });
    let widened = if opts.controllers.contains(&ControllerKind::Lag) {
        findings::widened_dead_zone_runs(&opts, &lin)
    } else {
        Vec::new()
    };
    let found = findings::judge(&runs, &widened);
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();
    let files = report::write_all(&a.out, &runs, &opts, wall, &found)
        .with_context(|| format!("writing {}", a.out.display()))?;
    println!("{} runs in {wall:.2} s wall ({} threads)\n", runs.len(), opts.threads);
    print_summary(&runs, &opts.controllers);
    println!("\n(IAE in mm·s of the true pose, means over repeats)");
    if !found.is_empty() {
        println!("\nthe paper's findings, on this twin ({:?}, unit {}), `lag`:", a.twin_preset, a.seed);
        for f in &found {
            println!(
                "  [{}] {}\n        twin: {}",
                if f.reproduced { "yes" } else { " no" },
                f.paper,
                f.twin
            );
        }
    }
    for f in files {
        println!("wrote {}", f.display());
    }
    Ok(())
}

/// One line per controller: completed runs, the lines' IAE, the lines near
/// 90°/270°, and the 8 and the ∞.
fn print_summary(runs: &[mwr::bench::paper::BenchRun], controllers: &[ControllerKind]) {
    println!(
        "{:<9} {:>9} {:>14} {:>14} {:>16} {:>16}",
        "", "completed", "lines IAE", "near 90/270", "8 IAE (max mm)", "∞ IAE (max mm)"
    );
    for k in controllers {
        let mine: Vec<_> = runs.iter().filter(|r| r.controller == k.name()).collect();
        let ok = mine.iter().filter(|r| r.completed).count();
        let lines = stat(
            &mine
                .iter()
                .filter(|r| r.path.starts_with("line_"))
                .map(|r| r.truth.iae_mm_s)
                .collect::<Vec<_>>(),
        );
        let near: Vec<f64> = mine
            .iter()
            .filter(|r| NEAR_90_270.contains(&r.path.as_str()))
            .map(|r| r.truth.iae_mm_s)
            .collect();
        let shape = |p: &str| {
            let v: Vec<_> = mine.iter().filter(|r| r.path == p).collect();
            let iae = stat(&v.iter().map(|r| r.truth.iae_mm_s).collect::<Vec<_>>()).mean;
            let max = v.iter().map(|r| r.truth.max_error_mm).fold(0.0, f64::max);
            format!("{iae:.1} ({max:.1})")
        };
        println!(
            "{:<9} {:>9} {:>14.1} {:>14.1} {:>16} {:>16}",
            k.name(),
            format!("{ok}/{}", mine.len()),
            lines.mean,
            stat(&near).mean,
            shape("eight"),
            shape("infinity")
        );
    }
}

fn row(name: &str, s: &PeriodSummary, extra: &str) {
    println!("{name:<56} {:>8.3} {:>8.3} {:>8.3} {:>9.3}  {extra}", s.p50, s.p99, s.max, s.p99_jitter);
}

/// The daemon `mwr bench perf` loads: the one at `url`, or one it starts
/// with the embedded twin (returned, with its data directory, to be
/// stopped and removed).
fn bench_daemon(
    url: Option<&str>,
) -> anyhow::Result<(Option<(std::process::Child, std::path::PathBuf)>, String)> {
    if let Some(u) = url {
        return Ok((None, u.trim_start_matches("http://").trim_end_matches('/').to_string()));
    }
    let data = std::env::temp_dir().join(format!("mwr-bench-{}", std::process::id()));
    let mut c = Command::new(std::env::current_exe()?)
        .args(["serve", "--bind", "127.0.0.1:0", "--foxglove", "127.0.0.1:0", "--data"])
        .arg(&data)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .context("starting a daemon")?;
    let mut line = String::new();
    BufReader::new(c.stdout.take().context("daemon stdout")?).read_line(&mut line)?;
    let addr = line.trim().trim_start_matches("mwr listening on http://").trim_end_matches('/').to_string();
    Ok((Some((c, data)), addr))
}

fn perf_cmd(a: PerfArgs) -> anyhow::Result<()> {
    super::bounds::flag(super::bounds::DURATION_S, a.duration_s)?;
    super::bounds::flag(super::bounds::BASELINE_S, a.baseline_s)?;
    println!("control tick (localization + controller + linearizer):");
    for k in ControllerKind::ALL {
        println!("  {:<9} {:>8.0} ns", k.name(), perf::tick_cost_ns(k, 200_000));
    }
    let (alone, session) = perf::lockstep_speed(200.0);
    println!("lockstep twin: {alone:.0}× real time alone, {session:.0}× with session + supervisor + run");
    // What a path's size costs a tick: the same run on a small path and on
    // the largest one a user may store, both with the speed profile.
    let profile = mwr::control::reference::ReferenceKind::Profile;
    let small =
        perf::run_speed(mwr::control::path::Preset::Circle { radius_mm: 2000.0 }.build()?, profile, 60.0);
    let big = perf::run_speed(perf::long_spiral(100_000), profile, 60.0);
    let tick_us = |x: f64| 15e3 / x;
    println!(
        "a run's tick (twin included), profile reference: {:.1} µs on a circle, {:.1} µs on a 100,000-vertex spiral\n",
        tick_us(small),
        tick_us(big)
    );

    let period = mwr::supervisor::SupervisorConfig::default().period();
    println!("{:<56} {:>8} {:>8} {:>8} {:>9}", "loop period [ms]", "p50", "p99", "max", "p99 |Δ|");
    let (base, base_over) = perf::timer_baseline(period, Duration::from_secs_f64(a.baseline_s));
    let expected = (a.baseline_s / period.as_secs_f64()) as u64;
    row(
        &format!("bare timerfd thread, {:.0} s", a.baseline_s),
        &base,
        &format!("{base_over} overruns in ~{expected} ticks (the machine's floor)"),
    );

    let (child, addr) = bench_daemon(a.url.as_deref())?;
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let report = rt.block_on(async {
        // Wait for the robot.
        let http = perf::agent();
        for _ in 0..100 {
            if let Ok(s) = perf::get_json(&http, &addr, "/api/status")
                && s["link"]["state"] == "ready"
            {
                break;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        perf::load(&addr, a.clients, a.foxglove_clients, a.rest, Duration::from_secs_f64(a.duration_s)).await
    });
    let estop = report.as_ref().ok().map(|_| estop_figures(&addr));
    // What the daemon holds: only a daemon of this bench's own has a /proc
    // entry and a database here to look at.
    let held = match (&child, &report) {
        (Some((c, data)), Ok(r)) if r.runs > 0 => Some(held_under_load(&addr, c.id(), data)),
        _ => None,
    };
    if let Some((mut c, data)) = child {
        let _ = Command::new("kill").arg("-TERM").arg(c.id().to_string()).status();
        let _ = c.wait();
        let _ = std::fs::remove_dir_all(data);
    }
    let r = report.map_err(|e| anyhow::anyhow!("load test against {addr}: {e}"))?;
    row(
        &format!(
            "daemon, {} WS + {} Foxglove + {} REST, recording, {:.0} s",
            a.clients, a.foxglove_clients, a.rest, a.duration_s
        ),
        &r.loop_periods,
        &format!("{} ticks, {} overruns", r.ticks, r.overruns),
    );
    println!(
        "\nWebSocket: {:.1} messages/s per client ({} failures); Foxglove: {:.0} messages/s per client ({} failures); REST: {:.0} requests/s, latency p50 {:.2} ms, p99 {:.2} ms ({} failed); {} runs driven",
        r.ws_rate,
        r.ws_failures,
        r.fx_rate,
        r.fx_failures,
        r.rest_rate,
        r.rest_latency_ms.0,
        r.rest_latency_ms.1,
        r.rest_failed,
        r.runs
    );
    if let Some(e) = estop {
        print_estop(e);
    }
    match held {
        Some(Ok((rest, dl))) => println!("\nresources: {rest}\nresources: {dl}"),
        Some(Err(e)) => println!("\nresources: not measured: {e}"),
        None => println!("\nresources: measured only on a daemon the bench starts (no --url)"),
    }
    Ok(())
}

/// Clients sending big previews in [`estop_figures`], and their points.
const PREVIEW_CLIENTS: usize = 3;
const PREVIEW_POINTS: usize = 100_000;

/// The e-stop's answer time on the daemon at `addr`, alone and while
/// [`PREVIEW_CLIENTS`] clients send big previews (30 e-stops each).
fn estop_figures(addr: &str) -> Result<[estop::EStopFigures; 2], String> {
    let http = perf::agent();
    let line = r#"{"name":"bench e-stop line","preset":{"kind":"line","alpha0_deg":0,"length_mm":300}}"#;
    let p = perf::post_json(&http, addr, "/api/paths", line)?;
    let id = p["id"].as_i64().ok_or("no path id")?;
    Ok([estop::measure(addr, id, 30, 0, 0)?, estop::measure(addr, id, 30, PREVIEW_CLIENTS, PREVIEW_POINTS)?])
}

fn print_estop(e: Result<[estop::EStopFigures; 2], String>) {
    let [alone, loaded] = match e {
        Ok(f) => f,
        Err(e) => return println!("\ne-stop: not measured: {e}"),
    };
    let ms = |(a, b, c): (f64, f64, f64)| format!("p50 {a:.2}, p99 {b:.2}, max {c:.2} ms");
    println!(
        "\ne-stop answer (the motors are stopped before it), a run driving, {} e-stops each:",
        alone.samples
    );
    println!("  alone: {}; /api/health p99 {:.2} ms", ms(alone.estop_ms), alone.health_ms.1);
    println!(
        "  {PREVIEW_CLIENTS} clients sending {PREVIEW_POINTS}-point previews: {}; /api/health p50 {:.2}, p99 {:.2} ms; \
         {} previews answered, {} refused busy (503)",
        ms(loaded.estop_ms),
        loaded.health_ms.0,
        loaded.health_ms.1,
        loaded.previews.0,
        loaded.previews.1
    );
}

/// The REST and download loads of [`resources`] on the bench's daemon,
/// downloading the largest recording its runs left.
fn held_under_load(
    addr: &str,
    pid: u32,
    data: &std::path::Path,
) -> std::io::Result<(resources::RestLoad, resources::Downloads)> {
    let db = data.join("mwr.db");
    let rest =
        resources::rest_load(addr, pid, &db, 100, Duration::from_secs(10), Duration::from_millis(100))?;
    let largest = std::fs::read_dir(data.join("recordings"))?
        .flatten()
        .filter_map(|e| {
            let id =
                e.file_name().to_str()?.strip_prefix("run-")?.strip_suffix(".mcap")?.parse::<i64>().ok()?;
            Some((e.metadata().ok()?.len(), id))
        })
        .max()
        .ok_or_else(|| std::io::Error::other("the load left no recording"))?;
    let dl = resources::downloads(addr, pid, &db, largest.1, 30)?;
    Ok((rest, dl))
}
