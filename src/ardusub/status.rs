//! What the link knows about the vehicle and about its own traffic.

use std::net::SocketAddr;
use std::time::Duration;

use diverlink_fsm::VehicleStatus;
use serde::{Deserialize, Serialize};

use super::ManualControl;
use super::heave::ThrottleParams;
use super::params::VehicleParams;

/// Battery as reported by SYS_STATUS (fields the vehicle marks unknown are `None`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Battery {
    pub voltage_v: Option<f64>,
    pub current_a: Option<f64>,
    pub remaining_pct: Option<u8>,
}

/// The vehicle left the state the link put it in: the pilot (or a vehicle fail-safe, such as ArduSub's
/// fall-back to MANUAL when the depth sensor fails) has it now. Latched until the next
/// [`super::Link::engage`]; the link sends only neutral sticks meanwhile and never asks for the mode again.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Override {
    /// The vehicle's HEARTBEAT shows `reported` while the link had set `commanded` (`custom_mode`s).
    ModeChanged { commanded: u32, reported: u32 },
    /// The vehicle disarmed while the link had armed it (and had not asked to disarm).
    Disarmed,
}

impl std::fmt::Display for Override {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Override::ModeChanged { commanded, reported } => write!(
                f,
                "the vehicle left {} for {}",
                super::Mode::describe(*commanded),
                super::Mode::describe(*reported)
            ),
            Override::Disarmed => f.write_str("the vehicle disarmed itself (or its pilot did)"),
        }
    }
}

/// Message counters since the link opened.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinkStats {
    pub heartbeats_sent: u64,
    pub manual_control_sent: u64,
    /// MANUAL_CONTROL messages sent neutral although the caller asked for motion: the vehicle was silent
    /// or overridden, or the command stale.
    pub failsafe_neutral_sent: u64,
    /// Sends that failed, or that a `udpin` link could not address yet (no vehicle locked on).
    pub send_errors: u64,
    /// Messages decoded from the vehicle's address, whatever their system.
    pub received: u64,
    pub vehicle_heartbeats: u64,
    pub sys_status: u64,
    pub command_acks: u64,
    /// PARAM_VALUE messages for a parameter the link reads.
    pub param_values: u64,
    /// PARAM_REQUEST_READ messages sent.
    pub param_requests: u64,
    /// Datagrams with no frame in them (empty, noise, bad checksum), and frames that passed the checksum
    /// but did not decode (bad enum value, oversized payload).
    pub malformed: u64,
    /// Datagrams from an address other than the vehicle's (after the link locked on to it).
    pub foreign_source: u64,
    /// Frames dropped by the signature check (signing on): unsigned, wrongly signed or replayed.
    pub bad_signature: u64,
    /// Messages addressed to another system or component (e.g. a COMMAND_ACK for another GCS).
    pub not_for_us: u64,
    /// Well-formed messages we have no use for, from another system or component, or from a `udpin`
    /// peer before the vehicle's first HEARTBEAT.
    pub ignored: u64,
    /// Transport read errors other than timeouts (e.g. a closed TCP connection).
    pub read_errors: u64,
    /// Times the vehicle left the commanded mode or disarmed on its own (see [`Override`]).
    pub vehicle_overrides: u64,
    /// Disarm commands sent without waiting for confirmation: after a long link loss, or on close.
    pub disarms_unconfirmed: u64,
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
    /// The address the link answers (`udpin`: locked on at the vehicle's first HEARTBEAT).
    pub peer: Option<SocketAddr>,
    /// The mode the link set and has seen confirmed (`custom_mode`).
    pub commanded_mode: Option<u32>,
    /// Set when the vehicle left that mode or disarmed on its own; latched.
    pub overridden: Option<Override>,
    /// The vehicle parameters read so far.
    pub params: VehicleParams,
    /// What the throttle model uses (read values, defaults for the rest).
    pub throttle: ThrottleParams,
    pub stats: LinkStats,
}

impl LinkStatus {
    /// The mission's view: armed, mode and liveness. Armed and mode are only trusted while the link is
    /// alive; a silent vehicle reads as disarmed with an unknown mode. An override stays reported
    /// whatever the link's state.
    pub fn vehicle(&self) -> VehicleStatus {
        VehicleStatus {
            armed: self.link_alive && self.armed,
            mode: if self.link_alive { self.mode } else { None },
            link_alive: self.link_alive,
            overridden: self.overridden.is_some(),
        }
    }
}
