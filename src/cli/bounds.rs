//! The command line's numeric ranges, each a [`Bound`] — the one rule every
//! setting of mwr is refused by — and the refusal worded as the flag.

use mwr::bound::Bound;

/// `--period-ms` (`period_ms` in a `--config` file): the control period.
pub const PERIOD_MS: Bound = Bound::closed("period_ms", 1.0, 1000.0);
/// `--stale-ms`: no sample for this long is a stale link.
pub const STALE_MS: Bound = Bound::closed("stale_ms", 10.0, 10_000.0);
/// `--vda-state-interval-s`: the standard asks for a state at least every 30 s.
pub const VDA_STATE_S: Bound = Bound::closed("vda_state_interval_s", 0.1, 30.0);
/// `--vda-visualization-ms`: from every control tick to every 10 s.
pub const VDA_VISUALIZATION_MS: Bound = Bound::closed("vda_visualization_ms", 15.0, 10_000.0);
/// `--baud`.
pub const BAUD: Bound = Bound::closed("baud", 1200.0, u32::MAX as f64);
/// `mwr replay --speed`: times real time.
pub const REPLAY_SPEED: Bound = Bound::closed("speed", 0.01, 1000.0);
/// `mwr bench paper --repeats`.
pub const REPEATS: Bound = Bound::closed("repeats", 1.0, 1000.0);
/// `mwr bench lockstep --runs`.
pub const RUNS: Bound = Bound::closed("runs", 1.0, 1000.0);
/// `mwr bench lockstep --sim-s`: simulated seconds per run.
pub const SIM_S: Bound = Bound::open("sim_s", 0.0, 1e6);
/// `mwr bench perf --duration-s`.
pub const DURATION_S: Bound = Bound::open("duration_s", 0.0, 86_400.0);
/// `mwr bench perf --baseline-s`.
pub const BASELINE_S: Bound = Bound::open("baseline_s", 0.0, 86_400.0);

/// `v` if `b` holds it; else the error, naming the flag:
/// ``--period-ms must be a number in [1, 1000], got 0``.
pub fn flag(b: Bound, v: f64) -> anyhow::Result<f64> {
    b.check(v).map_err(|e| {
        let text = e.to_string();
        let named = format!("field `{}`", b.field);
        anyhow::anyhow!("{}", text.replacen(&named, &format!("--{}", b.field.replace('_', "-")), 1))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refusal_names_the_flag_and_the_range() {
        assert_eq!(flag(PERIOD_MS, 15.0).unwrap(), 15.0);
        let e = flag(PERIOD_MS, 0.0).unwrap_err().to_string();
        assert_eq!(e, "--period-ms must be a number in [1, 1000], got 0");
        assert!(
            flag(SIM_S, 0.0).is_err() && flag(BAUD, 1199.0).is_err() && flag(REPLAY_SPEED, f64::NAN).is_err()
        );
    }
}
