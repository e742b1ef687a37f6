//! `mwr bench umbmark`: UMBmark on the lockstep twin. Twins with a
//! systematic error the description does not know (D ±5 %, mouse 2's scale
//! ±3 %, mouse 2 turned 2°) drive the bidirectional square; the analysis
//! (`doctor::umbmark`) proposes corrections, which are applied to the
//! description and the square driven again on the same twin.

use std::sync::Arc;

use crate::control::linearizer::Linearizer;
use crate::control::run::{RunConfig, RunState};
use crate::doctor::umbmark::{Direction, Square, Umbmark, UmbmarkError, analyse, return_error};
use crate::geometry::{Pose, Vec2};
use crate::harness::{Harness, HarnessError};
use crate::robot::RobotDescription;
use crate::sim::TwinConfig;
use crate::supervisor::{RunStart, SupervisorConfig};

/// A twin with one systematic error, and its name.
#[derive(Debug, Clone)]
pub struct Condition {
    /// E.g. "D +5 %".
    pub name: String,
    /// The twin (its robot is the truth; the described robot is the paper's).
    pub twin: TwinConfig,
}

/// The injected errors of the benchmark, on twins of `seed`: the realistic
/// preset (whose mice already read +0.2 % and −0.1 %) with one more error.
pub fn conditions(seed: u64) -> Vec<Condition> {
    let base = TwinConfig { seed, ..TwinConfig::default() };
    let with = |name: &str, f: &dyn Fn(&mut TwinConfig)| {
        let mut twin = base.clone();
        f(&mut twin);
        Condition { name: name.into(), twin }
    };
    vec![
        with("as described", &|_| {}),
        with("D +5 %", &|t| t.robot.mouse_spacing_mm *= 1.05),
        with("D −5 %", &|t| t.robot.mouse_spacing_mm *= 0.95),
        with("mouse 2 scale +3 %", &|t| t.mice.scale_error[1] += 0.03),
        with("mouse 2 scale −3 %", &|t| t.mice.scale_error[1] -= 0.03),
        with("mouse 2 turned 2°", &|t| t.robot.mice.mouse2.rotation_deg += 2.0),
    ]
}

/// Why a benchmark could not finish.
#[derive(Debug, thiserror::Error)]
pub enum UmbmarkBenchError {
    /// The twin or the supervisor.
    #[error(transparent)]
    Harness(#[from] HarnessError),
    /// A leg of the square did not complete.
    #[error("a leg of the square ended {state:?}: {reason}")]
    Leg {
        /// How it ended.
        state: RunState,
        /// Why.
        reason: String,
    },
    /// A go-to's path could not be built.
    #[error(transparent)]
    Path(#[from] crate::control::path::PathError),
    /// The analysis.
    #[error(transparent)]
    Analysis(#[from] UmbmarkError),
}

/// Drives one square on the harness's twin; returns its return error.
pub fn drive_square(
    h: &mut Harness,
    side_mm: f64,
    dir: Direction,
    next_id: &mut i64,
) -> Result<Vec2, UmbmarkBenchError> {
    let est_start = h.supervisor().session().pose();
    let true_start = h.truth().pose;
    let mut square = Square::new(est_start, side_mm, dir);
    let cfg = crate::control::goto::arrival(RunConfig::default());
    // As `/api/status` gives it: the heading within ±180°, so that a
    // go-to's headings stay within a path's bounds after many turns.
    let now = |h: &Harness| {
        let p = h.supervisor().session().pose();
        Pose { heading_rad: p.heading_deg().to_radians(), ..p }
    };
    while let Some(target) = square.next(now(h)) {
        let path = target.path(now(h))?;
        // The leg at the run's speed, a turn at a few °/s, and margin.
        let limit_s = 60.0 + 4.0 * path.length_mm() / cfg.speed_mm_s.max(1.0);
        *next_id += 1;
        let start = RunStart { id: *next_id, path_id: *next_id, path: Arc::new(path), cfg, plan: None };
        let end = h.run(start, limit_s, |_| {})?;
        if end.state != RunState::Completed {
            return Err(UmbmarkBenchError::Leg { state: end.state, reason: end.reason.unwrap_or_default() });
        }
    }
    // Let the last motion die out before the floor is measured.
    h.run_for_us(500_000);
    Ok(return_error(est_start, h.supervisor().session().pose(), true_start, h.truth().pose))
}

/// `runs` squares each way on `twin`, driven as `described`, analysed.
pub fn umbmark(
    twin: &TwinConfig,
    described: &RobotDescription,
    linearizer: &Linearizer,
    side_mm: f64,
    runs: usize,
) -> Result<Umbmark, UmbmarkBenchError> {
    let cfg = SupervisorConfig { robot: described.clone(), ..SupervisorConfig::default() };
    let mut h = Harness::new(twin.clone(), cfg, linearizer.clone())?;
    let mut id = 0;
    let (mut cw, mut ccw) = (Vec::new(), Vec::new());
    for _ in 0..runs {
        cw.push(drive_square(&mut h, side_mm, Direction::Cw, &mut id)?);
    }
    for _ in 0..runs {
        ccw.push(drive_square(&mut h, side_mm, Direction::Ccw, &mut id)?);
    }
    Ok(analyse(side_mm, &cw, &ccw, described)?)
}

/// One condition before and after its corrections.
#[derive(Debug, Clone)]
pub struct ConditionResult {
    /// The condition's name.
    pub name: String,
    /// Driven with the paper's description.
    pub before: Umbmark,
    /// Driven with `before`'s proposal.
    pub after: Umbmark,
}

impl ConditionResult {
    /// E_max,syst before over after.
    pub fn improvement(&self) -> f64 {
        self.before.e_max_syst_mm / self.after.e_max_syst_mm.max(1e-9)
    }
}

/// Every condition, in parallel (one thread each), before and after.
pub fn bench(
    conditions: &[Condition],
    linearizer: &Linearizer,
    side_mm: f64,
    runs: usize,
) -> Vec<(String, Result<ConditionResult, UmbmarkBenchError>)> {
    let described = RobotDescription::default();
    std::thread::scope(|s| {
        let handles: Vec<_> = conditions
            .iter()
            .map(|c| {
                let described = &described;
                s.spawn(move || {
                    let before = umbmark(&c.twin, described, linearizer, side_mm, runs)?;
                    let after = umbmark(&c.twin, &before.proposed, linearizer, side_mm, runs)?;
                    Ok(ConditionResult { name: c.name.clone(), before, after })
                })
            })
            .collect();
        conditions
            .iter()
            .zip(handles)
            .map(|(c, h)| (c.name.clone(), h.join().expect("a bench thread panicked")))
            .collect()
    })
}
