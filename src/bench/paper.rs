//! The paper's experiments (`docs/method.md` §5) on the lockstep twin, for every controller.
//!
//! 32 straight paths of 300 mm (α0 = 0°, 5.625°, …, 84.375° and 180°, …,
//! 264.375°, step reference) and the 8 and the ∞ (200 mm, ramp at 20 mm/s),
//! each repeated with different seeds. Every run faces the same robot (one
//! `unit_seed`: its motors' spread and deviations) — calibrated once, as
//! the paper's was — while the noise (`seed`: slip, mice, timing) differs
//! per path and repeat, shared across controllers.

use serde::Serialize;

use crate::control::controller::ControllerKind;
use crate::control::linearizer::Linearizer;
use crate::control::metrics::TrackingMetrics;
use crate::experiment::pool::run_all;
use crate::experiment::suite::{SuitePath, suite};
use crate::experiment::{TracePoint, paper_run_config, paper_trial, run_trial};
use crate::sim::TwinConfig;

/// Metrics as `results.json` spells them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Scores {
    /// Integral of absolute cross-track error, mm·s.
    pub iae_mm_s: f64,
    /// Integral of squared cross-track error, mm²·s.
    pub ise_mm2_s: f64,
    /// Largest cross-track error, mm.
    pub max_error_mm: f64,
    /// RMS cross-track error, mm.
    pub rms_error_mm: f64,
}

impl From<TrackingMetrics> for Scores {
    fn from(m: TrackingMetrics) -> Self {
        Self {
            iae_mm_s: m.iae_mm_s,
            ise_mm2_s: m.ise_mm2_s,
            max_error_mm: m.max_error_mm,
            rms_error_mm: m.rms_error_mm,
        }
    }
}

/// One run of the suite.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRun {
    /// Controller name.
    pub controller: &'static str,
    /// Path name.
    pub path: String,
    /// Repeat index.
    pub repeat: u32,
    /// Twin seed.
    pub seed: u64,
    /// Whether the run completed.
    pub completed: bool,
    /// Why not, if it did not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Scores of the true pose.
    #[serde(rename = "true")]
    pub truth: Scores,
    /// Scores of the estimated pose.
    pub est: Scores,
    /// Run duration, s.
    pub duration_s: f64,
    /// Ticks (kept for the figures; not in `results.json`).
    #[serde(skip)]
    pub trace: Vec<TracePoint>,
}

/// Options of a suite run.
#[derive(Debug, Clone)]
pub struct PaperOptions {
    /// Repeats per path and controller.
    pub repeats: u32,
    /// Base seed; repeat r of path p uses `seed + 1000·r + p`.
    pub seed: u64,
    /// Controllers to run.
    pub controllers: Vec<ControllerKind>,
    /// Worker threads.
    pub threads: usize,
    /// The robot: the twin every run is built from (its `unit_seed` fixes
    /// the unit; `seed` is set per run).
    pub twin: TwinConfig,
}

impl Default for PaperOptions {
    fn default() -> Self {
        Self {
            repeats: 3,
            seed: 1,
            controllers: ControllerKind::ALL.to_vec(),
            threads: std::thread::available_parallelism().map_or(2, |n| n.get()),
            twin: TwinConfig { unit_seed: Some(1), ..TwinConfig::default() },
        }
    }
}

/// Runs the suite; `progress(done, total)` after each run. Traces are kept
/// for repeat 0 only (they feed the figures).
pub fn run_suite(
    opts: &PaperOptions,
    linearizer: &Linearizer,
    progress: impl Fn(usize, usize) + Sync,
) -> Vec<BenchRun> {
    let paths = suite();
    let mut jobs = Vec::new();
    for (pi, p) in paths.iter().enumerate() {
        for r in 0..opts.repeats {
            for &c in &opts.controllers {
                jobs.push((pi, p, r, c));
            }
        }
    }
    // Long runs first, so the workers finish together.
    jobs.sort_by_key(|j| j.1.alpha0_deg.is_some());
    let mut runs = run_all(&jobs, opts.threads, progress, |&(pi, p, r, c)| {
        let seed = opts.seed + 1000 * r as u64 + pi as u64;
        one(p.clone(), r, c, &TwinConfig { seed, ..opts.twin.clone() }, linearizer)
    });
    // Report order: path (suite order), then repeat, then controller.
    let order = |r: &BenchRun| {
        let pi = paths.iter().position(|p| p.name == r.path).unwrap_or(0);
        let ci = ControllerKind::ALL.iter().position(|c| c.name() == r.controller).unwrap_or(0);
        (pi, r.repeat, ci)
    };
    runs.sort_by_key(order);
    runs
}

/// One run of `p` on `twin`.
pub fn one(
    p: SuitePath,
    repeat: u32,
    controller: ControllerKind,
    twin: &TwinConfig,
    lin: &Linearizer,
) -> BenchRun {
    let seed = twin.seed;
    let cfg = crate::control::run::RunConfig { controller, ..paper_run_config(&p.preset) };
    let mut trial = paper_trial(&p.preset, cfg, seed, Vec::new());
    trial.twin = twin.clone();
    trial.keep_trace = repeat == 0;
    match run_trial(&trial, lin) {
        Ok(r) => BenchRun {
            controller: controller.name(),
            path: p.name.clone(),
            repeat,
            seed,
            completed: r.completed(),
            reason: r.reason().map(str::to_string),
            truth: r.truth.into(),
            est: r.est.into(),
            duration_s: r.truth.duration_s,
            trace: r.trace,
        },
        Err(e) => BenchRun {
            controller: controller.name(),
            path: p.name.clone(),
            repeat,
            seed,
            completed: false,
            reason: Some(e.to_string()),
            truth: TrackingMetrics::default().into(),
            est: TrackingMetrics::default().into(),
            duration_s: 0.0,
            trace: Vec::new(),
        },
    }
}
