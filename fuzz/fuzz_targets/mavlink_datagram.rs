//! Inbound MAVLink bytes as the link's receiver sees them: one UDP datagram, read frame by frame with the
//! receiver's settings (MAVLink 1 or 2 accepted, the ardupilotmega dialect), unsigned and with each of
//! the signing set-ups `Link::connect` makes. A malformed frame is skipped, as the receiver does; the
//! datagram ends at end of input.
//!
//! `receive` is the one place that knows how the receiver parses: when the link gets a public entry
//! point for a datagram, it calls that instead (see docs/fuzzing.md).
#![no_main]

use std::io::Cursor;

use diverlink::ardusub::signing::SigningKey;
use libfuzzer_sys::fuzz_target;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::{MavlinkReader, SigningData};

/// The key the signed seeds were made with (`fuzz/seeds.py`).
const KEY: [u8; 32] = *b"diverlink-fuzz-signing-key-32byt";

/// Every frame of one datagram, as the receiver reads them.
fn receive(datagram: &[u8], signing: Option<&SigningData>) {
    let mut reader = MavlinkReader::new(Cursor::new(datagram));
    loop {
        match reader.read_any_message_signed::<MavMessage>(signing) {
            Ok(_) | Err(MessageReadError::Parse(_)) => {}
            Err(MessageReadError::Io(_)) => return,
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let key = SigningKey::from_bytes(KEY).expect("a non-zero key");
    receive(data, None);
    for accept_unsigned in [true, false] {
        // Fresh per datagram: the replay check keeps per-stream timestamps.
        let signing = SigningData::from_config(key.config(0, accept_unsigned));
        receive(data, Some(&signing));
    }
});
