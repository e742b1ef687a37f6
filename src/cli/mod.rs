//! Subcommands of `mwr`.

mod bench;
mod bench_extended;
mod calibrate;
mod doctor;
mod live;
mod ports;
mod replay;
mod robot;
mod serve;
mod sim;
mod tune;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Host daemon for a Mecanum-wheeled robot: ball-mouse localization,
/// linearized actuation and LA-G path tracking.
///
/// Without a subcommand, `mwr` is `mwr serve`: the daemon, with the embedded
/// twin unless `--serial` names a robot.
#[derive(Debug, Parser)]
#[command(name = "mwr", version, about, long_about = None, args_conflicts_with_subcommands = true)]
pub struct Cli {
    /// More logging (-v debug, -vv trace); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    #[command(subcommand)]
    command: Option<Command>,
    /// `mwr serve`'s options, when no subcommand is given.
    #[command(flatten)]
    serve: serve::ServeOptions,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the daemon: the robot (or the embedded twin), the API and the web UI.
    Serve(serve::ServeOptions),
    /// Run the simulated robot behind a pseudo-terminal; prints its device path.
    Sim(sim::SimArgs),
    /// Build the linearizer from open-loop step responses (`docs/method.md` §3).
    Calibrate(calibrate::CalibrateArgs),
    /// Bring-up: check the robot against its description (the mice judge
    /// the wiring) and propose a corrected robot.toml.
    Doctor(doctor::DoctorArgs),
    /// List the serial ports (USB adapters, the Pico's CDC port).
    Ports,
    /// Re-run localization and the fault judgement over a run's recording
    /// (MCAP); optionally with another robot description, or to Foxglove.
    Replay(replay::ReplayArgs),
    /// Search a controller's gains on the twin fitted from a calibration,
    /// before the robot moves; optionally make them the daemon's defaults.
    Tune(tune::TuneArgs),
    /// Reproduce the paper's experiments, and measure performance.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

/// Logs to stderr; `RUST_LOG` (`target=level` directives, e.g.
/// `mwr=debug,info`) wins over `-v`. Colour only when stderr is a terminal
/// and `NO_COLOR` is unset: a log file, a pipe or the journal gets plain
/// text.
///
/// `quiet` commands (the benchmarks, whose output is their report) log
/// warnings only unless `-v` asks for more.
pub fn init_tracing(verbose: u8, quiet: bool) {
    use std::io::IsTerminal;
    use tracing_subscriber::filter::{LevelFilter, Targets};
    use tracing_subscriber::prelude::*;

    let default = match (verbose, quiet) {
        (0, true) => LevelFilter::WARN,
        (0, false) => LevelFilter::INFO,
        (1, _) => LevelFilter::DEBUG,
        _ => LevelFilter::TRACE,
    };
    let filter = std::env::var("RUST_LOG")
        .ok()
        .filter(|v| !v.trim().is_empty())
        .and_then(|v| match v.parse::<Targets>() {
            Ok(t) => Some(t),
            Err(e) => {
                eprintln!("mwr: ignoring RUST_LOG={v:?}: {e}");
                None
            }
        })
        .unwrap_or_else(|| {
            // The SDK's server sits behind the Foxglove front door on a
            // private port; its INFO lines name that port, which nobody
            // can use. Its warnings still show.
            let sdk = if default == LevelFilter::INFO { LevelFilter::WARN } else { default };
            Targets::new().with_default(default).with_target("foxglove", sdk)
        });
    let colour = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty());
    let fmt = tracing_subscriber::fmt::layer().with_writer(std::io::stderr).with_ansi(colour);
    // A client can make the SDK's server log a line per message it sends:
    // those lines have a budget (mwr::dash::log_budget).
    let budget = mwr::dash::log_budget::SdkBudget;
    // The budget after the level filter: only lines that would be written spend it.
    use tracing_subscriber::filter::FilterExt;
    tracing_subscriber::registry().with(fmt.with_filter(filter.and(budget))).init();
}

impl Cli {
    /// Whether the chosen command's output is a report that INFO lines would bury.
    pub fn quiet(&self) -> bool {
        matches!(self.command, Some(Command::Bench(_) | Command::Tune(_)))
    }
}

/// The exit code of a command that ran and found a fault.
pub const FOUND_FAULTS: u8 = 1;
/// The exit code of a command that could not run.
pub const COULD_NOT_RUN: u8 = 2;

/// An error and its causes on one line, as `{:#}` prints them, but a cause
/// whose words the line already holds is not said again: a library error
/// that names its source in its own message (thiserror's `"damaged: {0}"`
/// with `#[from]`) would otherwise print the source twice.
pub fn error_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

/// Runs the chosen subcommand: `Ok` with the exit code of a command that
/// ran (0, or [`FOUND_FAULTS`]); `Err` when it could not run. `matches`
/// tell which of `serve`'s options were given, to lay them over its
/// `--config` file.
pub fn run(cli: Cli, matches: &clap::ArgMatches) -> anyhow::Result<ExitCode> {
    let done = |r: anyhow::Result<()>| r.map(|()| ExitCode::SUCCESS);
    match cli.command {
        None => done(serve::ServeOptions::layered(matches).and_then(serve::run)),
        Some(Command::Serve(_)) => {
            let sub = matches.subcommand_matches("serve").expect("the serve subcommand was parsed");
            done(serve::ServeOptions::layered(sub).and_then(serve::run))
        }
        Some(Command::Sim(a)) => done(sim::run(a)),
        Some(Command::Calibrate(a)) => done(calibrate::run(a)),
        Some(Command::Doctor(a)) => doctor::run(a),
        Some(Command::Ports) => done(ports::run()),
        Some(Command::Replay(a)) => done(replay::run(a)),
        Some(Command::Tune(a)) => done(tune::run(a)),
        Some(Command::Bench(c)) => done(bench::run(c)),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_cause_already_in_the_message_is_said_once() {
        #[derive(Debug, thiserror::Error)]
        #[error("damaged: {0}")]
        struct Outer(#[from] std::io::Error);
        let io = std::io::Error::other("no MCAP magic at byte 0");
        let e = anyhow::Error::new(Outer(io)).context("x.mcap is not a readable recording");
        assert_eq!(format!("{e:#}").matches("no MCAP magic").count(), 2, "anyhow alone repeats it");
        assert_eq!(
            super::error_line(&e),
            "x.mcap is not a readable recording: damaged: no MCAP magic at byte 0"
        );
        let plain = anyhow::anyhow!("port taken").context("the Foxglove server did not start");
        assert_eq!(super::error_line(&plain), "the Foxglove server did not start: port taken");
    }
}
