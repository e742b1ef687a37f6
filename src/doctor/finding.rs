//! One thing the bring-up found, in words, and how bad it is.

use serde::Serialize;
use utoipa::ToSchema;

/// How bad a finding is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Severity {
    /// As described.
    Ok,
    /// Worth a look; not a wiring fault.
    Warning,
    /// The robot differs from its description; the proposal fixes it.
    Fault,
}

/// One thing found, in words.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct Finding {
    /// How bad.
    pub severity: Severity,
    /// What, and what to do.
    pub text: String,
}
