//! The bounds of a command's settings, written once: the supervisor refuses
//! what is outside them (whoever asks — the API, the lockstep harness, the
//! bench, the CLI), and a test holds the OpenAPI schema's
//! `minimum`/`maximum` to them. A run's bounds are here; a calibration's,
//! a bring-up's and a robot description's sit beside their types and use
//! the same [`Bound`] and [`SettingError`] (see [`crate::bound`] for why a
//! table).

pub use crate::bound::{Bound, SettingError};

/// Ramp speed, mm/s; beyond any robot of this class (see also the active
/// calibration's own limit).
pub const SPEED_MM_S: Bound = Bound::open("speed_mm_s", 0.0, 1000.0);
/// Position P gain, 1/s.
pub const POS_KP: Bound = Bound::open("pos_kp", 0.0, 20.0);
/// Heading P gain, mm/s per degree; 0 turns heading control off.
pub const HEAD_KP: Bound = Bound::closed("head_kp", 0.0, 20.0);
/// Arrival tolerance, mm.
pub const TOLERANCE_MM: Bound = Bound::open("tolerance_mm", 0.0, 100.0);
/// Settling time, s.
pub const SETTLE_S: Bound = Bound::open("settle_s", 0.0, 60.0);
/// Stall time, s.
pub const STALL_S: Bound = Bound::open("stall_s", 0.0, 600.0);
/// Arrival radius of a stall, mm.
pub const STALL_ACCEPT_MM: Bound = Bound::open("stall_accept_mm", 0.0, 1000.0);
/// Run timeout, s (a day).
pub const TIMEOUT_S: Bound = Bound::open("timeout_s", 0.0, 86_400.0);
/// Leash of the ramp target, mm.
pub const MAX_LEAD_MM: Bound = Bound::open("max_lead_mm", 0.0, 1000.0);

/// Heading tolerance of an arrival, degrees.
pub const HEADING_TOLERANCE_DEG: Bound = Bound::open("heading_tolerance_deg", 0.0, 45.0);

/// Every bound of a run's configuration, for the schema test.
pub const RUN_CONFIG: [Bound; 10] = [
    SPEED_MM_S,
    POS_KP,
    HEAD_KP,
    TOLERANCE_MM,
    SETTLE_S,
    STALL_S,
    STALL_ACCEPT_MM,
    TIMEOUT_S,
    MAX_LEAD_MM,
    HEADING_TOLERANCE_DEG,
];

/// `lag_plus`'s cross-track P gain, 1/s.
pub const CT_KP: Bound = Bound::open("lag_plus.ct_kp", 0.0, 20.0);
/// `lag_plus`'s cross-track I gain, 1/s²; 0 turns the integral off.
pub const CT_KI: Bound = Bound::closed("lag_plus.ct_ki", 0.0, 20.0);
/// `lag_plus`'s feed-forward preview, s.
pub const PREVIEW_S: Bound = Bound::closed("lag_plus.preview_s", 0.0, 1.0);

/// Every bound of `lag_plus`'s gains (a run configuration's `lag_plus`).
pub const LAG_PLUS: [Bound; 3] = [CT_KP, CT_KI, PREVIEW_S];

/// `lag_plus`'s gains against their bounds.
pub fn check_lag_plus(g: &crate::control::controller::lag_plus::LagPlusGains) -> Result<(), SettingError> {
    CT_KP.check(g.ct_kp)?;
    CT_KI.check(g.ct_ki)?;
    PREVIEW_S.check(g.preview_s)?;
    Ok(())
}

/// The tuning of a running run (speed and gains) against its bounds and
/// the active calibration's limit.
pub fn check_tuning(speed_mm_s: f64, pos_kp: f64, head_kp: f64, v_max_mm_s: f64) -> Result<(), SettingError> {
    SPEED_MM_S.check(speed_mm_s)?;
    POS_KP.check(pos_kp)?;
    HEAD_KP.check(head_kp)?;
    if speed_mm_s > v_max_mm_s {
        return Err(SettingError::AboveCalibration { speed_mm_s, v_max_mm_s });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_message_names_the_field_and_the_range() {
        let e = POS_KP.check(50.0).unwrap_err();
        assert_eq!(e.to_string(), "field `pos_kp` must be a number in (0, 20], got 50");
        let e = HEAD_KP.check(f64::NAN).unwrap_err();
        assert_eq!(e.to_string(), "field `head_kp` must be a number in [0, 20], got NaN");
    }

    #[test]
    fn ends_are_as_declared() {
        assert!(HEAD_KP.contains(0.0) && !POS_KP.contains(0.0));
        assert!(POS_KP.contains(20.0) && !POS_KP.contains(20.000_001));
        assert!(!SPEED_MM_S.contains(f64::INFINITY));
    }

    #[test]
    fn a_speed_above_the_calibration_is_its_own_error() {
        assert!(matches!(check_tuning(30.0, 2.0, 1.0, 25.0), Err(SettingError::AboveCalibration { .. })));
        assert!(matches!(
            check_tuning(30.0, 0.0, 1.0, 25.0),
            Err(SettingError::OutOfRange { field: "pos_kp", .. })
        ));
        check_tuning(20.0, 2.0, 0.0, 25.0).unwrap();
    }
}
