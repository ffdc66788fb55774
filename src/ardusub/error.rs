//! What can go wrong on the vehicle link.

use std::path::PathBuf;
use std::time::Duration;

/// An error from [`super::Link`] or its set-up.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error(
        "bad MAVLink address {address:?}: {reason} (expected udpin:HOST:PORT, udpout:HOST:PORT, \
         tcpout:HOST:PORT or tcpin:HOST:PORT, e.g. udpin:0.0.0.0:14550)"
    )]
    Address { address: String, reason: String },
    #[error("cannot open MAVLink connection {address}: {source}")]
    Connect {
        address: String,
        #[source]
        source: std::io::Error,
    },
    #[error("invalid link option {field}: {reason}")]
    Option { field: &'static str, reason: String },
    #[error("signing key {path}: {reason}")]
    SigningKey { path: PathBuf, reason: String },
    #[error(
        "no HEARTBEAT from vehicle system {system} within {waited:?}; is the address right and the vehicle on?"
    )]
    NoVehicle { system: u8, waited: Duration },
    #[error("the vehicle rejected {action}: COMMAND_ACK {result}")]
    Rejected { action: String, result: String },
    #[error("{action} not confirmed within {waited:?}: {detail}")]
    Timeout {
        action: String,
        waited: Duration,
        detail: String,
    },
    #[error("the vehicle link is down (no HEARTBEAT for {silent:?}) during {action}")]
    LinkDown { action: String, silent: Duration },
    #[error("{cause}; the vehicle had been armed for it: {disarm}")]
    NotEngaged {
        #[source]
        cause: Box<LinkError>,
        disarm: String,
    },
    #[error("sending {what} failed: {reason}")]
    Send { what: &'static str, reason: String },
    #[error("the link is closed")]
    Closed,
}
