//! What the link knows about the vehicle and about its own traffic.

use std::time::Duration;

use diverlink_fsm::VehicleStatus;
use serde::{Deserialize, Serialize};

use super::ManualControl;

/// Battery as reported by SYS_STATUS (fields the vehicle marks unknown are `None`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Battery {
    pub voltage_v: Option<f64>,
    pub current_a: Option<f64>,
    pub remaining_pct: Option<u8>,
}

/// Message counters since the link opened.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinkStats {
    pub heartbeats_sent: u64,
    pub manual_control_sent: u64,
    /// MANUAL_CONTROL messages sent neutral because the vehicle was silent or the command stale.
    pub failsafe_neutral_sent: u64,
    /// Sends that failed, or that a `udpin` link could not address yet (no packet from the vehicle).
    pub send_errors: u64,
    /// Messages decoded from the network, whatever their source.
    pub received: u64,
    pub vehicle_heartbeats: u64,
    pub sys_status: u64,
    pub command_acks: u64,
    /// Frames that passed the checksum but did not decode (bad enum value, oversized payload).
    pub malformed: u64,
    /// Well-formed messages we have no use for, or from another system or component.
    pub ignored: u64,
    /// Transport read errors other than timeouts (e.g. a closed TCP connection).
    pub read_errors: u64,
}

/// A snapshot of the link's view of the vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LinkStatus {
    /// True once any vehicle HEARTBEAT has arrived.
    pub vehicle_seen: bool,
    /// A vehicle HEARTBEAT arrived within the vehicle timeout.
    pub link_alive: bool,
    pub armed: bool,
    /// `custom_mode` of the last vehicle HEARTBEAT.
    pub mode: Option<u32>,
    /// `system_status` (MAV_STATE) of the last vehicle HEARTBEAT.
    pub system_status: Option<u8>,
    /// Time since the last vehicle HEARTBEAT.
    pub since_heartbeat: Option<Duration>,
    pub battery: Option<Battery>,
    /// The sticks of the last MANUAL_CONTROL sent.
    pub last_sent: Option<ManualControl>,
    pub stats: LinkStats,
}

impl LinkStatus {
    /// The mission's view: armed, mode and liveness. Armed and mode are only trusted while the link is
    /// alive; a silent vehicle reads as disarmed with an unknown mode.
    pub fn vehicle(&self) -> VehicleStatus {
        VehicleStatus {
            armed: self.link_alive && self.armed,
            mode: if self.link_alive { self.mode } else { None },
            link_alive: self.link_alive,
        }
    }
}
