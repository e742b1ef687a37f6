//! Why the supervisor stopped the motors and ended a job: one enum, and the
//! sentences stored with the run (the API's `reason`).

/// Why a job was ended early.
#[derive(Debug, Clone, PartialEq)]
pub enum StopReason {
    /// The port closed or failed (the text says how).
    LinkLost(String),
    /// No sample for this long, ms (`None`: never one).
    LinkStale(Option<f64>),
    /// A sample carried the MCU's `RESET` flag after the handshake.
    McuReset,
    /// The MCU's watchdog stopped the motors: commands stopped arriving.
    WatchdogTripped,
    /// A mouse stopped sending packets (0 = mouse 1, 1 = mouse 2).
    MouseTimeout(usize),
    /// The two mice disagree along their common axis: one is lifted or slipping.
    MiceDisagree,
    /// The e-stop.
    EStop,
    /// A user (API, CLI) asked for it.
    Requested,
    /// The daemon is shutting down.
    Shutdown,
    /// The mice say the robot does not move as commanded (in words).
    MotionMismatch(String),
    /// The cross-track error grew past the limit, mm.
    Diverging(f64),
    /// The robot stayed put this long, s, while its reference moved on.
    Stalled(f64),
    /// So many samples in a row were lost that dead reckoning cannot
    /// bridge them safely (the count, and how long they cover, ms).
    LocalizationGap(u32, f64),
    /// A telemetry or recording write failed (the storage's own words):
    /// driving on would lose what the run is for.
    Storage(String),
}

impl StopReason {
    /// Whether the run it ends is `failed` (it could not do its work)
    /// rather than `aborted` (stopped on purpose or for the robot's safety).
    pub fn fails_the_run(&self) -> bool {
        matches!(self, StopReason::Storage(_))
    }
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StopReason::LinkLost(why) => write!(f, "serial link lost: {why}"),
            StopReason::LinkStale(Some(ms)) => {
                write!(f, "link stale: no sample from the robot for {ms:.0} ms")
            }
            StopReason::LinkStale(None) => {
                write!(f, "link stale: no sample from the robot since the handshake")
            }
            StopReason::McuReset => write!(f, "the robot's MCU reset"),
            StopReason::WatchdogTripped => {
                write!(f, "the robot's watchdog stopped the motors (commands not arriving)")
            }
            StopReason::MouseTimeout(m) => write!(f, "mouse {} stopped reporting (timeout)", m + 1),
            StopReason::MiceDisagree => {
                write!(f, "mouse fault: the two mice disagree (one lifted or slipping)")
            }
            StopReason::EStop => write!(f, "e-stop"),
            StopReason::Requested => write!(f, "stopped by request"),
            StopReason::Shutdown => write!(f, "the daemon is shutting down"),
            StopReason::MotionMismatch(w) => write!(
                f,
                "the robot does not move as commanded ({w}): check the motor wiring and the mice's mounting \
                 (mwr doctor)"
            ),
            StopReason::Diverging(e) => write!(f, "diverging: {e:.0} mm off the path"),
            StopReason::Stalled(s) => write!(
                f,
                "stalled: the robot has not moved for {s:.0} s while its reference moved on: the dead zones \
                 may be wider than the calibration says (calibrate), or the wiring differs from the \
                 description (mwr doctor)"
            ),
            StopReason::Storage(why) => write!(f, "storage: {why}"),
            StopReason::LocalizationGap(n, ms) => {
                write!(f, "localization gap: {n} samples ({ms:.0} ms) lost in a row, too long to bridge")
            }
        }
    }
}
