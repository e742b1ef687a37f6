//! `mwr sim`: the twin in real time behind a pseudo-terminal.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use mwr::sim::{PtyTwin, TwinConfig, TwinPreset};

/// Arguments of `mwr sim`.
#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// Twin configuration, JSON (see `TwinConfig`); defaults to the paper's robot.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Seed of the twin's random processes (overrides the file).
    #[arg(long)]
    seed: Option<u64>,
    /// UART speed to model, baud (overrides the file).
    #[arg(long)]
    baud: Option<u32>,
    /// Only the plant and the mice, stepped over stdin/stdout by a firmware
    /// emulated at its pins (`tests/firmware/`): four duties in, the mice's
    /// counts and the true pose out, one line per physics step.
    #[arg(long)]
    plant: bool,
}

/// Loads a twin configuration from JSON (laid over its `preset`), or the
/// realistic default.
pub fn load_twin_config(path: Option<&PathBuf>) -> anyhow::Result<TwinConfig> {
    load_twin(path, None)
}

/// As [`load_twin_config`], with `preset` (if given) as the base instead of
/// the file's own.
pub fn load_twin(path: Option<&PathBuf>, preset: Option<TwinPreset>) -> anyhow::Result<TwinConfig> {
    match path {
        None => Ok(preset.unwrap_or_default().config()),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            let mut v: serde_json::Value = serde_json::from_str(&text)
                .with_context(|| format!("parsing twin config {}", p.display()))?;
            if let (Some(preset), Some(obj)) = (preset, v.as_object_mut()) {
                obj.insert("preset".into(), serde_json::to_value(preset)?);
            }
            TwinConfig::from_json(&v.to_string())
                .map_err(|e| anyhow::anyhow!("twin config {}: {e}", p.display()))
        }
    }
}

/// Prints the device path on the first line of stdout, then serves until killed.
pub fn run(args: SimArgs) -> anyhow::Result<()> {
    let mut cfg = load_twin_config(args.config.as_ref())?;
    if let Some(s) = args.seed {
        cfg.seed = s;
    }
    if let Some(b) = args.baud {
        super::bounds::flag(super::bounds::BAUD, b as f64)?;
        cfg.baud = b;
    }
    if args.plant {
        let steps =
            mwr::sim::at_pins::AtPins::new(&cfg).serve(std::io::stdin().lock(), std::io::stdout().lock())?;
        tracing::info!(steps, "plant: input ended");
        return Ok(());
    }
    let twin = PtyTwin::spawn(cfg).context("opening a pseudo-terminal for the twin")?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "{}", twin.path().display())?;
    out.flush()?;
    drop(out);
    tracing::info!(path = %twin.path().display(), "twin running; stop with Ctrl-C");
    loop {
        std::thread::park();
    }
}
