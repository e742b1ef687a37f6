//! `mwr tune`: a controller's gains searched on a twin of *your* robot,
//! before the robot moves.
//!
//! The twin is the one the calibration fitted ([`crate::sim::fit`]),
//! driven with the calibration's linearizer. Each candidate runs every
//! path once per noise seed ([`objective`]); Nelder–Mead (`argmin`)
//! searches the gains' logarithms ([`gain_space`](crate::control::gain_space)) from the current defaults.
//! The report gives, per path, what the twin predicts for the defaults and
//! for the tuned gains. Sans-IO: no clock, no files; the caller reports
//! progress and may stop the search from the progress callback.

pub mod objective;

use std::cell::RefCell;
use std::collections::HashMap;

use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use serde::Serialize;

pub use crate::calibrate::tunes::{PathPrediction, PathScore, TuneResult};
use crate::control::controller::ControllerKind;
use crate::control::gain_space;
pub use crate::control::gain_space::GainChange;
use crate::control::run::RunConfig;
use crate::experiment::suite::{SuitePath, suite};
pub use objective::Bench;

/// The paths a tune runs unless told: the paper's two shapes and two
/// lines, one of them near 90° where LA-G needs a small pair difference.
pub const DEFAULT_PATHS: [&str; 4] = ["eight", "infinity", "line_22.5", "line_84.375"];
/// Noise seeds per candidate unless told.
pub const DEFAULT_SEEDS: usize = 2;
/// Candidates evaluated unless told.
pub const DEFAULT_EVALUATIONS: usize = 40;
/// Noise seeds per candidate a daemon accepts (`POST /api/tune`).
pub const SEEDS: crate::bound::Bound = crate::bound::Bound::closed("seeds", 1.0, 8.0);
/// Candidates per search a daemon accepts (`POST /api/tune`).
pub const EVALUATIONS: crate::bound::Bound = crate::bound::Bound::closed("evaluations", 1.0, 500.0);
/// The initial simplex: each gain in turn ×1.65 (e^0.5) from the start.
const SIMPLEX_STEP: f64 = 0.5;

/// What to tune.
#[derive(Debug, Clone)]
pub struct TuneRequest {
    /// Where the search starts and what it keeps (speed, tolerances, …);
    /// its `controller` is the one tuned.
    pub base: RunConfig,
    /// Candidates to evaluate at most (each: every path × every seed).
    pub max_evaluations: usize,
}

/// How far a search has come.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct TuneProgress {
    /// Candidates evaluated (the defaults are the first).
    pub evaluations: usize,
    /// At most this many.
    pub max_evaluations: usize,
    /// Best cost so far (the defaults cost 1).
    pub best_cost: f64,
}

/// Why a search could not run.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    /// A path name that is not in the suite.
    #[error(
        "unknown path `{0}`: use `eight`, `infinity` or `line_<α0>` with α0 a multiple of 5.625° in 0–84.375 or 180–264.375"
    )]
    UnknownPath(String),
    /// Nothing to run.
    #[error("a tune needs at least one path, one seed and one evaluation")]
    Empty,
    /// The starting configuration is not one the daemon accepts.
    #[error(transparent)]
    Setting(#[from] crate::bound::SettingError),
    /// The defaults did not complete a single run on the twin.
    #[error("with the starting gains no run completed on the twin: {0}")]
    DefaultsFail(String),
    /// The search's thread could not start, or ended without an answer.
    #[error("the search ended without an answer: {0}")]
    Lost(String),
    /// The calibration does not make a twin.
    #[error("the calibration cannot be fitted into a twin: {0}")]
    Fit(#[from] crate::sim::fit::PlantFitError),
}

/// A bench on the twin fitted from `file` (the robot as `robot` describes
/// it), driven with `file`'s linearizer, with noise seeds 1..=`seeds`.
pub fn fitted_bench(
    file: &crate::calibrate::file::CalibrationFile,
    robot: &crate::robot::RobotDescription,
    paths: Vec<SuitePath>,
    seeds: usize,
    threads: usize,
) -> Result<(Bench, crate::sim::fit::PlantFit), TuneError> {
    use crate::sim::fit::{PlantFitError, fit_plant};
    let fit = fit_plant(file, robot)?;
    let linearizer = file.linearizer().map_err(PlantFitError::File)?;
    Ok((Bench::new(fit.twin.clone(), linearizer, paths, seeds, threads), fit))
}

/// The suite's paths by name.
pub fn paths_named<S: AsRef<str>>(names: &[S]) -> Result<Vec<SuitePath>, TuneError> {
    let all = suite();
    names
        .iter()
        .map(|n| {
            let n = n.as_ref().trim();
            all.iter().find(|p| p.name == n).cloned().ok_or_else(|| TuneError::UnknownPath(n.to_string()))
        })
        .collect()
}

/// The cost function argmin sees: every candidate is memoised by the
/// configuration it maps to (the search often steps outside a bound, and
/// so onto a configuration it has already run), and the best is kept here
/// so a stopped search still answers.
struct Problem<'a> {
    bench: &'a Bench,
    request: &'a TuneRequest,
    baseline: Vec<PathScore>,
    progress: RefCell<&'a mut dyn FnMut(&TuneProgress) -> bool>,
    state: RefCell<SearchState>,
}

#[derive(Default)]
struct SearchState {
    seen: HashMap<Vec<u64>, f64>,
    evaluations: usize,
    best: Option<(f64, RunConfig, Vec<PathScore>)>,
    stopped: bool,
}

/// A candidate's identity: its gains' bits.
fn key_of(kind: ControllerKind, cfg: &RunConfig) -> Vec<u64> {
    gain_space::params(kind).iter().map(|p| (p.get)(cfg).to_bits()).collect()
}

impl CostFunction for Problem<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, z: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        let kind = self.request.base.controller;
        let cfg = gain_space::from_coords(kind, &self.request.base, z);
        let key = key_of(kind, &cfg);
        if let Some(&c) = self.state.borrow().seen.get(&key) {
            return Ok(c);
        }
        // Once the budget is spent or the caller stopped, every candidate
        // is infinitely bad: the simplex no longer moves and the remaining
        // iterations cost nothing. (Not an `Err`: argmin unwraps the costs
        // of its initial simplex.)
        if self.state.borrow().stopped || self.state.borrow().evaluations >= self.request.max_evaluations {
            return Ok(f64::INFINITY);
        }
        let e = self.bench.evaluate(&cfg);
        let cost = e.cost(&self.baseline);
        let mut st = self.state.borrow_mut();
        st.seen.insert(key, cost);
        st.evaluations += 1;
        if st.best.as_ref().is_none_or(|b| cost < b.0) {
            st.best = Some((cost, cfg, e.paths));
        }
        let p = TuneProgress {
            evaluations: st.evaluations + 1,
            max_evaluations: self.request.max_evaluations + 1,
            best_cost: st.best.as_ref().map_or(1.0, |b| b.0),
        };
        drop(st);
        if !(self.progress.borrow_mut())(&p) {
            self.state.borrow_mut().stopped = true;
        }
        Ok(cost)
    }
}

/// Searches `request.base.controller`'s gains on `bench`; `progress` after
/// each candidate, returning `false` to stop (the best so far is the answer).
pub fn tune(
    bench: &Bench,
    request: &TuneRequest,
    progress: &mut dyn FnMut(&TuneProgress) -> bool,
) -> Result<TuneResult, TuneError> {
    if bench.paths.is_empty() || bench.seeds.is_empty() || request.max_evaluations == 0 {
        return Err(TuneError::Empty);
    }
    request.base.validate(f64::INFINITY)?;
    let kind = request.base.controller;
    let start = bench.evaluate(&request.base);
    if start.paths.iter().all(|p| p.completed == 0.0) {
        return Err(TuneError::DefaultsFail(format!(
            "{} paths × {} seeds",
            bench.paths.len(),
            bench.seeds.len()
        )));
    }
    let baseline = start.paths.clone();
    let default_cost = start.cost(&baseline);
    if !progress(&TuneProgress {
        evaluations: 1,
        max_evaluations: request.max_evaluations + 1,
        best_cost: default_cost,
    }) {
        return Ok(report(
            bench,
            request,
            &baseline,
            (default_cost, request.base, baseline.clone()),
            1,
            true,
        ));
    }
    let z0 = gain_space::to_coords(kind, &request.base);
    let mut simplex = vec![z0.clone()];
    for i in 0..z0.len() {
        let mut z = z0.clone();
        z[i] += SIMPLEX_STEP;
        simplex.push(z);
    }
    let problem = Problem {
        bench,
        request,
        baseline: baseline.clone(),
        progress: RefCell::new(progress),
        state: RefCell::new(SearchState {
            seen: HashMap::from([(key_of(kind, &request.base), default_cost)]),
            best: Some((default_cost, request.base, baseline.clone())),
            ..SearchState::default()
        }),
    };
    // Converged when the simplex's costs differ by less than 0.1 % of the defaults'.
    let solver =
        NelderMead::new(simplex.clone()).with_sd_tolerance(1e-3).unwrap_or_else(|_| NelderMead::new(simplex));
    let state = {
        let exec = Executor::new(&problem, solver)
            .configure(|s| s.max_iters(request.max_evaluations as u64))
            .timer(false);
        // The answer is the best candidate seen, whatever argmin ends with.
        let _ = exec.run();
        problem.state.into_inner()
    };
    let best = state.best.unwrap_or((default_cost, request.base, baseline.clone()));
    Ok(report(bench, request, &baseline, best, state.evaluations + 1, state.stopped))
}

fn report(
    bench: &Bench,
    request: &TuneRequest,
    baseline: &[PathScore],
    best: (f64, RunConfig, Vec<PathScore>),
    evaluations: usize,
    stopped: bool,
) -> TuneResult {
    let (cost, config, scores) = best;
    let kind = request.base.controller;
    TuneResult {
        controller: kind,
        gains: gain_space::changes(kind, &request.base, &config),
        config,
        paths: bench
            .paths
            .iter()
            .zip(baseline.iter().zip(&scores))
            .map(|(p, (d, t))| PathPrediction {
                path: p.name.clone(),
                default: *d,
                tuned: *t,
                iae_change_pct: 100.0 * (t.iae_mm_s / d.iae_mm_s.max(1e-9) - 1.0),
            })
            .collect(),
        cost,
        evaluations,
        seeds: bench.seeds.clone(),
        stopped,
        tuned_on: String::new(),
    }
}

impl<'a> CostFunction for &Problem<'a> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, z: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        (**self).cost(z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::linearizer::Linearizer;
    use crate::sim::TwinConfig;

    fn bench() -> Bench {
        Bench {
            twin: TwinConfig::ideal(),
            linearizer: Linearizer::paper(),
            paths: paths_named(&["line_0"]).unwrap(),
            seeds: vec![1],
            threads: 1,
        }
    }

    #[test]
    fn a_stopped_search_answers_with_the_best_so_far() {
        let request = TuneRequest { base: RunConfig::default(), max_evaluations: 10 };
        let mut seen = Vec::new();
        let r = tune(&bench(), &request, &mut |p| {
            seen.push(*p);
            p.evaluations < 3
        })
        .unwrap();
        assert!(r.stopped);
        assert_eq!(r.evaluations, 3);
        assert_eq!(seen.iter().map(|p| p.evaluations).collect::<Vec<_>>(), [1, 2, 3]);
        assert!(seen.windows(2).all(|w| w[1].best_cost <= w[0].best_cost));
        assert!(r.cost <= 1.0 + 1e-12, "the defaults cost 1; the best is no worse: {}", r.cost);
        assert_eq!(r.paths[0].path, "line_0");
    }

    #[test]
    fn a_budget_of_one_candidate_is_kept() {
        let request = TuneRequest { base: RunConfig::default(), max_evaluations: 1 };
        let r = tune(&bench(), &request, &mut |_| true).unwrap();
        assert_eq!((r.evaluations, r.stopped), (2, false));
    }

    #[test]
    fn unknown_paths_and_bad_gains_are_named() {
        assert_eq!(
            paths_named(&["eight", "line_7"]).unwrap_err().to_string().split(':').next(),
            Some("unknown path `line_7`")
        );
        let base = RunConfig { pos_kp: 50.0, ..RunConfig::default() };
        let e = tune(&bench(), &TuneRequest { base, max_evaluations: 5 }, &mut |_| true).unwrap_err();
        assert!(e.to_string().contains("pos_kp"), "{e}");
    }
}
