//! The robot's wheels, their pairs, and Mecanum kinematics (`docs/method.md` §1).
//!
//! Wheel 1 front-right, 2 front-left, 3 rear-right, 4 rear-left, rollers in
//! X configuration. Arrays of four are indexed `wheel − 1`. A wheel's surface
//! speed is positive when it rolls the robot forward.
//!
//! The wheels work in **diagonal pairs**: 1+4 and 2+3. A pair at surface
//! speed `s` moves the robot at `s/√2` along its diagonal — the paper's
//! "45°-angled velocity", the unit of every velocity command here
//! (`v_mm_s` of a wheel = its pair's 45° velocity; surface = `v·√2`).
//!
//! - [`kinematics`]: the wheels, pairs, actuations and the body twist;
//! - [`description`]: a robot as `robot.toml` describes it;
//! - [`diff`]: one description against another, as a person reviews it.

pub mod description;
pub mod diff;
pub mod kinematics;

pub use description::{PAPER_V_MAX_MM_S, RobotDescription, V_MAX_LIMIT_MM_S};
pub use diff::toml_diff;
pub use kinematics::*;
