//! Subcommands of `mwr`.

mod bench;
mod bench_extended;
mod bench_fleet;
mod bounds;
mod calibrate;
mod doctor;
mod exit;
mod live;
mod logging;
mod ports;
mod replay;
mod robot;
mod serve;
mod sim;
mod tune;
mod umbmark;
mod umbmark_args;
mod umbmark_guided;

use std::process::ExitCode;

use clap::{Parser, Subcommand};
pub use exit::{COULD_NOT_RUN, error_line};
pub use logging::init_tracing;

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

// `Serve` holds every daemon option (with the fleet's, over 500 bytes); the
// command is parsed once, so boxing it would buy nothing.
#[allow(clippy::large_enum_variant)]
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

impl Cli {
    /// Whether the chosen command's output is a report that INFO lines would bury.
    pub fn quiet(&self) -> bool {
        matches!(self.command, Some(Command::Bench(_) | Command::Tune(_)))
    }
}

/// Runs the chosen subcommand: `Ok` with the exit code of a command that
/// ran (0, or [`exit::FOUND_FAULTS`]); `Err` when it could not run. `matches`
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
