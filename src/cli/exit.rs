//! Exit codes, and an error as the one line a script or a person reads.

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
