//! Inbound MAVLink bytes into the link's receiver: one UDP datagram through the link's own inbound gate
//! (`ardusub::inbound::Inbound::accept`, what the receiver thread calls for every datagram), unsigned and
//! with each of the signing set-ups `Link::connect` makes. The same datagram then comes again from the
//! locked peer and from another host, so the lock and the foreign-source path are exercised too.
#![no_main]

use std::net::SocketAddr;

use diverlink::ardusub::Options;
use diverlink::ardusub::inbound::Inbound;
use diverlink::ardusub::signing::SigningKey;
use libfuzzer_sys::fuzz_target;

/// The key the signed seeds were made with (`scripts/make_fuzz_corpus.py`).
const KEY: [u8; 32] = *b"diverlink-fuzz-signing-key-32byt";

fuzz_target!(|data: &[u8]| {
    let key = SigningKey::from_bytes(KEY).expect("a non-zero key");
    let vehicle: SocketAddr = "127.0.0.1:14550".parse().unwrap();
    let other: SocketAddr = "127.0.0.2:14550".parse().unwrap();
    let setups = [(None, true), (Some(&key), true), (Some(&key), false)];
    for (key, accept_unsigned) in setups {
        let opts = Options {
            accept_unsigned,
            ..Options::default()
        };
        // Fresh per datagram: the lock and the replay check keep per-stream state.
        let mut inbound = Inbound::new(&opts, key, None);
        for from in [vehicle, vehicle, other] {
            let _ = inbound.accept(from, data);
        }
    }
});
