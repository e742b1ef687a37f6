//! How much a request may ask of the daemon.

/// Largest request body: 100,000 path points with realistic decimals fit
/// (`[-12345.678,98765.432],` is 23 bytes a point).
pub const BODY_LIMIT: usize = 4 << 20;
