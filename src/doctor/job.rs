//! The bring-up's whole state, as `GET /api/doctor` serves it (the
//! published [`Status`](crate::status::Status) has it in brief).

use serde::Serialize;
use utoipa::ToSchema;

use super::analysis::Diagnosis;
use super::procedure::Stage;

/// The bring-up run from the API or `mwr doctor`, as it stands.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum DoctorJob {
    /// Testing.
    Running {
        /// Where it is.
        stage: Stage,
    },
    /// Finished: what was found, and the description proposed.
    Done {
        /// The result.
        diagnosis: Box<Diagnosis>,
    },
    /// Stopped before it finished.
    Failed {
        /// Why.
        reason: String,
    },
}
