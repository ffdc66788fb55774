//! The BlueROV2 link: ArduSub over MAVLink 2 (heartbeat, MANUAL_CONTROL, arming, modes, vehicle status).
//!
//! [`Link`] speaks to the vehicle as a ground control station: a sender thread keeps HEARTBEAT at
//! `heartbeat_hz` and MANUAL_CONTROL at a steady `control_hz`, and a receiver thread tracks the vehicle's
//! HEARTBEAT, SYS_STATUS and COMMAND_ACK. The link fails safe on its own: when the vehicle falls silent
//! or the caller stops refreshing the command, it sends neutral sticks. See `docs/ardusub.md`.

mod error;
mod link;
pub mod manual_control;
pub mod modes;
mod options;
pub mod signing;
mod status;

pub use error::LinkError;
pub use link::Link;
pub use manual_control::{ControlMap, ManualControl, to_manual_control};
pub use modes::Mode;
pub use options::Options;
pub use status::{Battery, LinkStats, LinkStatus};
