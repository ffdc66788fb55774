//! What the ArduSub link tests share: the peer's address, the checks every MANUAL_CONTROL stream must
//! pass, and a driver that keeps a command fresh.

use std::time::{Duration, Instant};

use diverlink::ardusub::Link;
use diverlink::fsm::Command;

use crate::peer::{Peer, Transcript};

pub(crate) fn udpout(peer: &Peer) -> String {
    format!("udpout:127.0.0.1:{}", peer.port)
}

/// Every MANUAL_CONTROL in range, addressed to vehicle 1 with no buttons pressed.
pub(crate) fn assert_well_formed(t: &Transcript) {
    for r in t.gcs("MANUAL_CONTROL") {
        for axis in ["x", "y", "r"] {
            assert!(
                (-1000..=1000).contains(&r.int(axis)),
                "{axis} out of range: {r:?}"
            );
        }
        assert!((0..=1000).contains(&r.int("z")), "z out of range: {r:?}");
        assert_eq!(r.int("target"), 1, "{r:?}");
        assert_eq!(r.int("buttons"), 0, "{r:?}");
        assert_eq!(r.src_component, 190, "{r:?}");
    }
}

/// Drive `link` with `c` for `d`, refreshing it faster than the command timeout.
pub(crate) fn hold(link: &Link, c: Command, d: Duration) {
    let end = Instant::now() + d;
    while Instant::now() < end {
        link.set_command(c);
        std::thread::sleep(Duration::from_millis(40));
    }
}
