//! The measured push: each mouse's `counts_scale` from a straight push of a
//! length the user measured. Sans-IO.
//!
//! A mouse reports nominal millimetres (counts × the firmware's µm per
//! count); its `counts_scale` is the true travel per nominal millimetre.
//! Pushed straight (no turn), the robot translates, so both mice travel
//! the measured length `L` whatever their mounting: the new scale of mouse
//! `i` is `L / |cᵢ|`, with `cᵢ` its nominal travel — the described scale
//! times `L / |pᵢ|` when `pᵢ` was converted with the described scale.
//! The relative check of the motion test (the two mice against each other)
//! cannot see an error common to both; the ruler can.

use crate::geometry::Vec2;

/// A scale is proposed when it is off by more than this fraction.
pub const SCALE_TOLERANCE: f64 = 0.01;

/// Each mouse's travel over the push, robot frame, mm, converted with the
/// described scales; the measured length; the described scales.
#[derive(Debug, Clone, Copy)]
pub struct Push {
    /// Mouse 1 then 2.
    pub travel_mm: [Vec2; 2],
    /// What the user measured, mm.
    pub length_mm: f64,
    /// `counts_scale` of mouse 1 then 2, as described.
    pub described: [f64; 2],
}

/// What the push says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScaleFit {
    /// Fitted `counts_scale` of mouse 1 then 2.
    pub scales: [f64; 2],
    /// How far the two mice's fitted travels point apart, mm: a turn during
    /// the push (mouse 2 swings about mouse 1) or a mouse that slipped.
    pub disagreement_mm: f64,
}

/// Why a push measures nothing.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PushError {
    /// A mouse counted too little of the push.
    #[error(
        "mouse {mouse} counted {counted_mm:.1} mm of a {length_mm:.0} mm push: it did not see the floor, or the robot was not pushed"
    )]
    TooLittle {
        /// 1 or 2.
        mouse: usize,
        /// What it counted, mm.
        counted_mm: f64,
        /// What was pushed, mm.
        length_mm: f64,
    },
}

impl Push {
    /// The scales that make each mouse count the measured length.
    pub fn fit(&self) -> Result<ScaleFit, PushError> {
        let mut scales = [0.0; 2];
        for (i, (scale, travel)) in scales.iter_mut().zip(self.travel_mm).enumerate() {
            let counted_mm = travel.norm();
            // Less than half the length: no ball mouse is that far off.
            if counted_mm < 0.5 * self.length_mm {
                return Err(PushError::TooLittle { mouse: i + 1, counted_mm, length_mm: self.length_mm });
            }
            *scale = self.described[i] * self.length_mm / counted_mm;
        }
        let fitted: [Vec2; 2] =
            std::array::from_fn(|i| self.travel_mm[i].scale(scales[i] / self.described[i]));
        Ok(ScaleFit { scales, disagreement_mm: (fitted[0] - fitted[1]).norm() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mouse_that_counts_five_percent_long_gets_its_scale() {
        // True travel 500 mm straight ahead; mouse 1 counts +5 %, mouse 2 −3 %.
        let p = Push {
            travel_mm: [Vec2::new(0.0, 525.0), Vec2::new(0.0, 485.0)],
            length_mm: 500.0,
            described: [1.0, 1.0],
        };
        let f = p.fit().unwrap();
        assert!((f.scales[0] - 1.0 / 1.05).abs() < 1e-9 && (f.scales[1] - 1.0 / 0.97).abs() < 1e-9, "{f:?}");
        assert!(f.disagreement_mm < 1e-9);
        // Described scales carry through: a scale already right stays.
        let q =
            Push { travel_mm: [Vec2::new(3.0, 499.0), Vec2::new(3.0, 499.0)], described: [1.2, 0.8], ..p };
        let g = q.fit().unwrap();
        assert!((g.scales[0] - 1.2 * 500.0 / Vec2::new(3.0, 499.0).norm()).abs() < 1e-12);
    }

    #[test]
    fn a_push_a_mouse_did_not_see_is_refused_and_a_turn_shows() {
        let p = Push {
            travel_mm: [Vec2::new(0.0, 500.0), Vec2::new(0.0, 40.0)],
            length_mm: 500.0,
            described: [1.0; 2],
        };
        assert!(p.fit().unwrap_err().to_string().contains("mouse 2 counted 40.0 mm"));
        let turned = Push { travel_mm: [Vec2::new(0.0, 500.0), Vec2::new(-30.0, 499.0)], ..p };
        assert!(turned.fit().unwrap().disagreement_mm > 25.0);
    }
}
