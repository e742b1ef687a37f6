//! `mwr`: the command-line entry point. Each subcommand lives in `cli/`.

mod cli;

use clap::{CommandFactory, FromArgMatches};

/// Exit codes (README, "Exit codes"): 0 done and nothing wrong; 1 the
/// command ran and found a fault (`mwr doctor`'s FAULT findings); 2 it
/// could not run (bad arguments, an unreadable file, no robot, a taken
/// port) — clap's own code for a usage error.
fn main() -> std::process::ExitCode {
    let matches = cli::Cli::command().get_matches();
    let args = cli::Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    cli::init_tracing(args.verbose, args.quiet());
    match cli::run(args, &matches) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("mwr: {}", cli::error_line(&e));
            std::process::ExitCode::from(cli::COULD_NOT_RUN)
        }
    }
}
