//! Link options, validated before anything is opened.

use std::path::PathBuf;
use std::time::Duration;

use super::{ControlMap, LinkError};

/// How the link identifies itself and paces its messages. Every field is documented in `docs/ardusub.md`.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Our MAVLink system id. ArduSub accepts MANUAL_CONTROL only from its GCS id (`SYSID_MYGCS` /
    /// `MAV_GCS_SYSID`, default 255).
    pub system_id: u8,
    /// Our component id (190 = MAV_COMP_ID_MISSIONPLANNER, what QGroundControl uses).
    pub component_id: u8,
    /// The vehicle's system id (`SYSID_THISMAV`, default 1): MANUAL_CONTROL `target` and command target.
    pub target_system: u8,
    /// The autopilot's component id (1).
    pub target_component: u8,
    /// MANUAL_CONTROL rate in Hz, 10 to 20: steady, well inside ArduSub's 3 s pilot-input failsafe.
    pub control_hz: f64,
    /// HEARTBEAT rate in Hz (at least 1, as ArduSub's GCS failsafe expects).
    pub heartbeat_hz: f64,
    /// A vehicle silent for this long is link loss: `link_alive` goes false and the sticks go neutral.
    pub vehicle_timeout: Duration,
    /// A command not refreshed by the caller for this long is dropped for neutral.
    pub command_timeout: Duration,
    /// How long arm, disarm and mode changes may take to show in the vehicle's HEARTBEAT.
    pub confirm_timeout: Duration,
    /// After link loss (no HEARTBEAT for `vehicle_timeout`) lasting this much longer, a vehicle the link
    /// armed is sent a disarm, once a second, a few times: the vehicle may still hear us though we no
    /// longer hear it. `None`: never.
    pub loss_disarm_after: Option<Duration>,
    /// How long after the first HEARTBEAT the link asks for the vehicle's throttle parameters before it
    /// settles for ArduSub's defaults for those unanswered (see `docs/ardusub.md`).
    pub param_timeout: Duration,
    /// MAVLink 2 signing key file (32 raw bytes or 64 hex digits); `None` sends unsigned.
    pub signing_key: Option<PathBuf>,
    /// Signing link id stamped into our signatures.
    pub signing_link_id: u8,
    /// With signing on, also accept unsigned messages from the network (off: they are dropped).
    pub accept_unsigned: bool,
    /// Wrench-to-stick mapping.
    pub control: ControlMap,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            system_id: 255,
            component_id: 190,
            target_system: 1,
            target_component: 1,
            control_hz: 10.0,
            heartbeat_hz: 1.0,
            vehicle_timeout: Duration::from_secs(3),
            command_timeout: Duration::from_millis(500),
            confirm_timeout: Duration::from_secs(5),
            loss_disarm_after: Some(Duration::from_secs(2)),
            param_timeout: Duration::from_secs(3),
            signing_key: None,
            signing_link_id: 0,
            accept_unsigned: false,
            control: ControlMap::default(),
        }
    }
}

impl Options {
    pub fn validate(&self) -> Result<(), LinkError> {
        let bad = |field, reason: String| Err(LinkError::Option { field, reason });
        if !(10.0..=20.0).contains(&self.control_hz) {
            return bad(
                "control_hz",
                format!("must be 10 to 20 Hz, found {}", self.control_hz),
            );
        }
        if !(1.0..=10.0).contains(&self.heartbeat_hz) {
            return bad(
                "heartbeat_hz",
                format!("must be 1 to 10 Hz, found {}", self.heartbeat_hz),
            );
        }
        let period = Duration::from_secs_f64(1.0 / self.control_hz);
        if self.vehicle_timeout < Duration::from_millis(200) || self.vehicle_timeout > Duration::from_secs(60)
        {
            return bad(
                "vehicle_timeout",
                format!("must be 0.2 to 60 s, found {:?}", self.vehicle_timeout),
            );
        }
        if self.command_timeout < period || self.command_timeout > Duration::from_secs(3) {
            return bad(
                "command_timeout",
                format!(
                    "must be between one control period ({period:?}) and 3 s (ArduSub's pilot-input \
                     timeout), found {:?}",
                    self.command_timeout
                ),
            );
        }
        if self.confirm_timeout.is_zero() {
            return bad("confirm_timeout", "must be positive".into());
        }
        if let Some(d) = self.loss_disarm_after
            && d > Duration::from_secs(60)
        {
            return bad(
                "loss_disarm_after",
                format!("must be 0 to 60 s (or none), found {d:?}"),
            );
        }
        if self.param_timeout > Duration::from_secs(30) {
            return bad(
                "param_timeout",
                format!("must be 0 to 30 s, found {:?}", self.param_timeout),
            );
        }
        if self.system_id == 0 || self.target_system == 0 {
            return bad("system_id", "system ids 0 are broadcast; use 1..=255".into());
        }
        self.control.validate()
    }

    pub fn control_period(&self) -> Duration {
        Duration::from_secs_f64(1.0 / self.control_hz)
    }

    pub fn heartbeat_period(&self) -> Duration {
        Duration::from_secs_f64(1.0 / self.heartbeat_hz)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_out_of_range_values_are_named() {
        assert!(Options::default().validate().is_ok());
        let err = Options {
            control_hz: 50.0,
            ..Options::default()
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(err.contains("control_hz") && err.contains("50"), "{err}");
        let err = Options {
            command_timeout: Duration::from_millis(10),
            ..Options::default()
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(err.contains("command_timeout"), "{err}");
        assert!(
            Options {
                heartbeat_hz: 0.5,
                ..Options::default()
            }
            .validate()
            .is_err()
        );
        assert!(
            Options {
                target_system: 0,
                ..Options::default()
            }
            .validate()
            .is_err()
        );
    }
}
