//! What a candidate's gains are worth: runs on a twin, scored against the
//! defaults' runs on the same twin, paths and seeds.
//!
//! Every path counts the same however long it is: a path's cost is its
//! IAE over the defaults' IAE, plus a quarter of its time over theirs
//! minus one (a slower arrival costs, a faster one earns), plus a quarter of
//! its final error over theirs (each +1 mm, so a near-perfect end does not
//! divide by nearly 0). The defaults therefore cost 1 per path. A run that
//! does not complete costs [`FAILED_COST`]: no IAE makes up for it.

use crate::calibrate::tunes::PathScore;
use crate::control::linearizer::Linearizer;
use crate::control::run::RunConfig;
use crate::experiment::pool::run_all;
use crate::experiment::suite::SuitePath;
use crate::experiment::{paper_run_config, paper_trial, run_trial};
use crate::sim::TwinConfig;

/// The cost of a run that did not complete (the defaults' cost is 1).
pub const FAILED_COST: f64 = 10.0;
/// Weight of the time and of the final error against the IAE.
const SIDE_WEIGHT: f64 = 0.25;

/// Where candidates are run: the twin, the linearizer it is driven with,
/// the paths and the noise seeds.
#[derive(Debug, Clone)]
pub struct Bench {
    /// The twin (its `unit_seed` fixes the robot; `seed` is set per run).
    pub twin: TwinConfig,
    /// The calibration's linearizer.
    pub linearizer: Linearizer,
    /// The paths.
    pub paths: Vec<SuitePath>,
    /// Noise seeds; every candidate runs every path once per seed.
    pub seeds: Vec<u64>,
    /// Worker threads.
    pub threads: usize,
}

/// One run's scores, or `None` if it did not complete.
fn score_one(bench: &Bench, path: &SuitePath, seed: u64, cfg: &RunConfig) -> Option<PathScore> {
    let run = RunConfig { reference: paper_run_config(&path.preset).reference, ..*cfg };
    let mut trial = paper_trial(&path.preset, run, seed, Vec::new());
    trial.twin = TwinConfig { seed, ..bench.twin.clone() };
    let r = run_trial(&trial, &bench.linearizer).ok()?;
    r.completed().then(|| PathScore {
        iae_mm_s: r.truth.iae_mm_s,
        final_error_mm: r.end.metrics.final_error_mm.unwrap_or_default(),
        duration_s: r.truth.duration_s,
        completed: 1.0,
    })
}

impl Bench {
    /// A bench with noise seeds 1..=`seeds`.
    pub fn new(
        twin: TwinConfig,
        linearizer: Linearizer,
        paths: Vec<SuitePath>,
        seeds: usize,
        threads: usize,
    ) -> Self {
        Self { twin, linearizer, paths, seeds: (1..=seeds as u64).collect(), threads }
    }

    /// Every path of `cfg`, each run once per seed: the per-path means of
    /// the runs that completed, and the per-run results for the cost.
    pub fn evaluate(&self, cfg: &RunConfig) -> Evaluation {
        let jobs: Vec<(usize, u64)> =
            (0..self.paths.len()).flat_map(|p| self.seeds.iter().map(move |&s| (p, s))).collect();
        let runs = run_all(&jobs, self.threads, |_, _| {}, |&(p, s)| score_one(self, &self.paths[p], s, cfg));
        let mut paths = vec![PathScore::default(); self.paths.len()];
        let mut counts = vec![0usize; self.paths.len()];
        for (&(p, _), r) in jobs.iter().zip(&runs) {
            if let Some(r) = r {
                let m = &mut paths[p];
                m.iae_mm_s += r.iae_mm_s;
                m.final_error_mm += r.final_error_mm;
                m.duration_s += r.duration_s;
                counts[p] += 1;
            }
        }
        for (m, &n) in paths.iter_mut().zip(&counts) {
            if n > 0 {
                let k = n as f64;
                *m = PathScore {
                    iae_mm_s: m.iae_mm_s / k,
                    final_error_mm: m.final_error_mm / k,
                    duration_s: m.duration_s / k,
                    completed: k / self.seeds.len() as f64,
                };
            }
        }
        Evaluation { paths, runs: jobs.iter().map(|j| j.0).zip(runs).collect() }
    }
}

/// A candidate's runs.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// Per path, the means over the runs that completed.
    pub paths: Vec<PathScore>,
    /// Every run: its path and its scores (`None`: did not complete).
    pub runs: Vec<(usize, Option<PathScore>)>,
}

impl Evaluation {
    /// The mean cost of every run against `baseline` (the defaults'
    /// per-path means; a path the defaults never completed is judged
    /// against the candidate itself).
    pub fn cost(&self, baseline: &[PathScore]) -> f64 {
        let costs: Vec<f64> = self
            .runs
            .iter()
            .map(|(p, r)| match r {
                None => FAILED_COST,
                Some(r) => {
                    let b = baseline.get(*p).filter(|b| b.completed > 0.0).copied().unwrap_or(*r);
                    r.iae_mm_s / b.iae_mm_s.max(1e-6)
                        + SIDE_WEIGHT * (r.duration_s / b.duration_s.max(1e-6) - 1.0)
                        + SIDE_WEIGHT * (r.final_error_mm + 1.0) / (b.final_error_mm + 1.0)
                        - SIDE_WEIGHT
                }
            })
            .collect();
        costs.iter().sum::<f64>() / costs.len().max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn score(iae: f64) -> PathScore {
        PathScore { iae_mm_s: iae, final_error_mm: 1.0, duration_s: 10.0, completed: 1.0 }
    }

    #[test]
    fn the_defaults_cost_one_and_a_failure_costs_more_than_any_iae() {
        let base = vec![score(40.0), score(10.0)];
        let same =
            Evaluation { paths: base.clone(), runs: vec![(0, Some(score(40.0))), (1, Some(score(10.0)))] };
        assert!((same.cost(&base) - 1.0).abs() < 1e-12);
        let half =
            Evaluation { paths: base.clone(), runs: vec![(0, Some(score(20.0))), (1, Some(score(5.0)))] };
        assert!((half.cost(&base) - 0.5).abs() < 1e-12);
        let failed = Evaluation { paths: base.clone(), runs: vec![(0, Some(score(4.0))), (1, None)] };
        assert!(failed.cost(&base) > same.cost(&base) * 4.0);
    }
}
