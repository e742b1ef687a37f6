//! Subcommands of `mwr`.

mod bench;
mod calibrate;
mod doctor;
mod live;
mod ports;
mod replay;
mod robot;
mod serve;
mod sim;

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
    serve: serve::ServeArgs,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the daemon: the robot (or the embedded twin), the API and the web UI.
    Serve(serve::ServeArgs),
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
    /// Reproduce the paper's experiments, and measure performance.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

/// Logs to stderr; `RUST_LOG` wins over `-v`.
pub fn init_tracing(verbose: u8) {
    let default = match verbose {
        0 => "info",
        1 => "debug",
        _ => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
}

/// Runs the chosen subcommand.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        None => serve::run(cli.serve),
        Some(Command::Serve(a)) => serve::run(a),
        Some(Command::Sim(a)) => sim::run(a),
        Some(Command::Calibrate(a)) => calibrate::run(a),
        Some(Command::Doctor(a)) => doctor::run(a),
        Some(Command::Ports) => ports::run(),
        Some(Command::Replay(a)) => replay::run(a),
        Some(Command::Bench(c)) => bench::run(c),
    }
}
