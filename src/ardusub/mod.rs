//! The BlueROV2 link: ArduSub over MAVLink 2 (heartbeat, MANUAL_CONTROL, arming, modes, vehicle status).
//!
//! [`Link`] speaks to the vehicle as a ground control station over a socket of its own: a sender thread
//! keeps HEARTBEAT at `heartbeat_hz` and MANUAL_CONTROL at a steady `control_hz`, and a receiver thread
//! passes every datagram through an inbound gate (the vehicle's address, system and signature) before it
//! tracks the vehicle's HEARTBEAT, SYS_STATUS, COMMAND_ACK and throttle parameters. The link fails safe on
//! its own: when the vehicle falls silent, leaves the mode the link set or disarms, or the caller stops
//! refreshing the command, it sends neutral sticks. See `docs/ardusub.md`.

mod error;
pub mod heave;
mod link;
pub mod manual_control;
pub mod modes;
mod options;
pub mod params;
pub mod signing;
mod status;

pub use error::LinkError;
pub use heave::ThrottleParams;
pub use link::Link;
/// The link's inbound gate, public for fuzzing: `Inbound::accept(from, bytes)`.
#[doc(hidden)]
pub use link::inbound;
pub use manual_control::{ControlMap, ManualControl, to_manual_control};
pub use modes::Mode;
pub use options::Options;
pub use params::VehicleParams;
pub use status::{Battery, LinkStats, LinkStatus, Override};
