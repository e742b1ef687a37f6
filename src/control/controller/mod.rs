//! Path-tracking controllers behind one small trait, chosen per run.
//!
//! A controller turns the pose and the reference into four wheel velocity
//! commands (45° pair velocities, mm/s); the run hands them to the
//! linearizer. Three are provided:
//!
//! - [`lag::Lag`]: the paper's — LA-G with P position control and P heading
//!   control with priority;
//! - [`ik::Ik`]: the conventional baseline the paper argues against — body
//!   velocity P control through Mecanum inverse kinematics;
//! - [`lag_plus::LagPlus`]: this project's answer to the weaknesses the paper
//!   names (see its module docs).

pub mod contract;
pub mod ik;
pub mod lag;
pub mod lag_plus;

use serde::{Deserialize, Serialize};

use crate::robot::WheelGeometry;
pub use contract::{ControlInput, ControlOutput, Controller, Gains, scale_to_limit};

/// Which controller a run uses.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    Hash,
    Serialize,
    Deserialize,
    utoipa::ToSchema,
    schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// Paper-faithful LA-G.
    #[default]
    Lag,
    /// Inverse-kinematics baseline.
    Ik,
    /// LA-G improved.
    LagPlus,
}

impl ControllerKind {
    /// All kinds, in report order.
    pub const ALL: [ControllerKind; 3] = [ControllerKind::Lag, ControllerKind::Ik, ControllerKind::LagPlus];

    /// The API name.
    pub const fn name(self) -> &'static str {
        match self {
            ControllerKind::Lag => "lag",
            ControllerKind::Ik => "ik",
            ControllerKind::LagPlus => "lag_plus",
        }
    }

    /// Parses the API name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }

    /// A fresh controller of this kind. `geometry` (the description's) is
    /// `ik`'s kinematics; `lag` and `lag_plus` use it only for the
    /// feed-forward of a turning path's rotation. `lag_plus` takes its own
    /// `gains`; the others ignore them.
    pub fn build(self, geometry: WheelGeometry, gains: lag_plus::LagPlusGains) -> Box<dyn Controller> {
        match self {
            ControllerKind::Lag => Box::new(lag::Lag::new(geometry)),
            ControllerKind::Ik => Box::new(ik::Ik::new(geometry)),
            ControllerKind::LagPlus => {
                Box::new(lag_plus::LagPlus::new(lag_plus::LagPlusConfig::with_gains(gains), geometry))
            }
        }
    }
}
