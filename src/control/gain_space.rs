//! What `mwr tune` may change: a controller's gains, their bounds, and the
//! coordinates the search moves in.
//!
//! The search moves in the logarithm of each gain: a gain's effect is about
//! proportional (twice the gain, about half the lag), so equal steps in
//! log space are equal steps in effect, and a gain never crosses zero. The
//! bounds are the validation rules' ([`crate::control::bounds`]), so a
//! tuned configuration is always one the daemon accepts.

use serde::{Deserialize, Serialize};

use crate::bound::Bound;
use crate::control::bounds;
use crate::control::controller::ControllerKind;
use crate::control::run::RunConfig;

/// One tunable gain.
#[derive(Debug, Clone, Copy)]
pub struct Param {
    /// Its bound (and name, as `/api/config` spells it).
    pub bound: Bound,
    /// The smallest value the search tries: a gain of 0 turns a term off,
    /// which a log coordinate cannot reach and a search need not.
    pub floor: f64,
    /// Read it from a configuration.
    pub get: fn(&RunConfig) -> f64,
    /// Write it into a configuration.
    pub set: fn(&mut RunConfig, f64),
}

const POS_KP: Param =
    Param { bound: bounds::POS_KP, floor: 0.2, get: |c| c.pos_kp, set: |c, v| c.pos_kp = v };
const HEAD_KP: Param =
    Param { bound: bounds::HEAD_KP, floor: 0.1, get: |c| c.head_kp, set: |c, v| c.head_kp = v };
const CT_KP: Param =
    Param { bound: bounds::CT_KP, floor: 0.2, get: |c| c.lag_plus.ct_kp, set: |c, v| c.lag_plus.ct_kp = v };
const CT_KI: Param =
    Param { bound: bounds::CT_KI, floor: 0.05, get: |c| c.lag_plus.ct_ki, set: |c, v| c.lag_plus.ct_ki = v };
const PREVIEW_S: Param = Param {
    bound: bounds::PREVIEW_S,
    floor: 0.01,
    get: |c| c.lag_plus.preview_s,
    set: |c, v| c.lag_plus.preview_s = v,
};

/// The gains of `kind` a search tunes: the paper's two for `lag` and
/// `ik`; for `lag_plus` also its cross-track P and I and its preview.
pub fn params(kind: ControllerKind) -> &'static [Param] {
    match kind {
        ControllerKind::Lag | ControllerKind::Ik => &[POS_KP, HEAD_KP],
        ControllerKind::LagPlus => &[POS_KP, HEAD_KP, CT_KP, CT_KI, PREVIEW_S],
    }
}

/// A configuration as search coordinates.
pub fn to_coords(kind: ControllerKind, cfg: &RunConfig) -> Vec<f64> {
    params(kind).iter().map(|p| (p.get)(cfg).max(p.floor).ln()).collect()
}

/// Search coordinates as a configuration: `base` with each gain set, held
/// within its bound (the search may step outside; the configuration never
/// does). A value within rounding of `base`'s is `base`'s, so the start's
/// coordinates give back the start exactly.
pub fn from_coords(kind: ControllerKind, base: &RunConfig, z: &[f64]) -> RunConfig {
    let mut c = *base;
    for (p, z) in params(kind).iter().zip(z) {
        let v = if z.is_finite() { z.exp() } else { p.floor };
        let b = (p.get)(base);
        let v = if (v - b).abs() <= 1e-9 * b.abs() { b } else { v.clamp(p.floor, p.bound.hi) };
        (p.set)(&mut c, v);
    }
    c
}

/// One gain before and after, for the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct GainChange {
    /// Its name in `/api/config` (`lag_plus.ct_kp` for a nested one).
    pub name: String,
    /// The value the search started from.
    pub from: f64,
    /// The tuned value.
    pub to: f64,
}

/// Every tuned gain of `kind`, from `before` to `after`.
pub fn changes(kind: ControllerKind, before: &RunConfig, after: &RunConfig) -> Vec<GainChange> {
    params(kind)
        .iter()
        .map(|p| GainChange { name: p.bound.field.to_string(), from: (p.get)(before), to: (p.get)(after) })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coordinates_round_trip_and_stay_within_the_bounds() {
        for kind in ControllerKind::ALL {
            let base = RunConfig::default();
            let z = to_coords(kind, &base);
            assert_eq!(from_coords(kind, &base, &z), base, "{kind:?}");
            let wild: Vec<f64> = z.iter().map(|_| 40.0).collect();
            let c = from_coords(kind, &base, &wild);
            c.validate(1000.0).unwrap();
            let nan: Vec<f64> = z.iter().map(|_| f64::NAN).collect();
            from_coords(kind, &base, &nan).validate(1000.0).unwrap();
        }
    }

    #[test]
    fn lag_plus_gains_are_named_as_the_config_nests_them() {
        let mut after = RunConfig::default();
        after.lag_plus.ct_ki = 2.0;
        let ch = changes(ControllerKind::LagPlus, &RunConfig::default(), &after);
        let ki = ch.iter().find(|c| c.name == "lag_plus.ct_ki").unwrap();
        assert_eq!((ki.from, ki.to), (1.5, 2.0));
        assert_eq!(ch[0].name, "pos_kp");
    }
}
