//! Where the log goes, and how much of it.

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
