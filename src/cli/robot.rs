//! Where the robot description comes from, for every subcommand:
//! `--robot FILE`, else a `[robot]` table of `--config`, else `./robot.toml`
//! if there is one, else the paper's robot.

use std::path::{Path, PathBuf};

use anyhow::Context;
use mwr::robot::RobotDescription;

/// The default file, looked for in the working directory.
pub const DEFAULT_FILE: &str = "robot.toml";

/// Reads and validates a description file.
pub fn read(path: &Path) -> anyhow::Result<RobotDescription> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    RobotDescription::from_toml(&text).with_context(|| format!("{}", path.display()))
}

/// The description to use, where it came from (in words), and the file a
/// changed description is written to (`None` when it came from the
/// `[robot]` table of a config file, which mwr does not rewrite).
pub fn resolve(
    flag: Option<&PathBuf>,
    from_config: Option<RobotDescription>,
) -> anyhow::Result<(RobotDescription, String, Option<PathBuf>)> {
    if let Some(p) = flag {
        return Ok((read(p)?, p.display().to_string(), Some(absolute(p))));
    }
    if let Some(d) = from_config {
        d.validate().context("the [robot] table of --config")?;
        return Ok((d, "the [robot] table of --config".into(), None));
    }
    let default = Path::new(DEFAULT_FILE);
    let file = Some(absolute(default));
    if default.exists() {
        return Ok((read(default)?, DEFAULT_FILE.into(), file));
    }
    Ok((RobotDescription::default(), "built in (the paper's robot)".into(), file))
}

fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}
