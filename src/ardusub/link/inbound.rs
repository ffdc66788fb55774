//! The gate every inbound byte passes before the link believes it.
//!
//! One datagram (or, on TCP, one frame) at a time: frames are parsed, their signature checked when signing
//! is on, and only messages from the vehicle's address and system, addressed to us or to everyone, come
//! out. A `udpin` link does not know the vehicle's address until the vehicle speaks: it locks on to the
//! sender of the first authentic autopilot HEARTBEAT (system `target_system`, component
//! `target_component`, not a GCS, signed when signing is on) and never changes it, so no other host can
//! take the command stream. Nothing here blocks or sleeps, whatever the bytes.
//!
//! [`Inbound::accept`] is the entry point for fuzzing "inbound MAVLink bytes into the link's receiver".

use std::net::SocketAddr;

use mavlink::dialects::ardupilotmega::{MavMessage, MavType};
use mavlink::{MAVLinkMessageRaw, MavHeader, MavlinkReader, Message, SigningData};

use crate::ardusub::Options;
use crate::ardusub::signing::SigningKey;

/// What the link trusts, and whom it has locked on to.
pub struct Inbound {
    target_system: u8,
    target_component: u8,
    our_system: u8,
    our_component: u8,
    signing: Option<SigningData>,
    accept_unsigned: bool,
    peer: Option<SocketAddr>,
}

/// The outcome of one datagram: the messages to act on, and the count of what was dropped and why.
#[derive(Debug, Default)]
pub struct Accepted {
    /// Authentic messages from the vehicle's address and `target_system`, for us or broadcast.
    pub messages: Vec<(MavHeader, MavMessage)>,
    /// This datagram locked the link on to its sender.
    pub locked: Option<SocketAddr>,
    /// No frame in the datagram (empty, noise, bad checksum), or a frame that did not decode.
    pub malformed: u32,
    /// The datagram came from another address than the vehicle's.
    pub foreign_source: u32,
    /// Frames dropped by the signature check.
    pub bad_signature: u32,
    /// Messages addressed to another system or component.
    pub not_for_us: u32,
    /// Messages from another system, or anything before a `udpin` link has locked on.
    pub ignored: u32,
}

impl Inbound {
    /// A gate for `opts`' systems. `key`: signing on (with `opts.accept_unsigned`). `peer`: the
    /// vehicle's address when known up front (`udpout`, `tcpout`); `None` locks on to the first vehicle.
    pub fn new(opts: &Options, key: Option<&SigningKey>, peer: Option<SocketAddr>) -> Inbound {
        Inbound {
            target_system: opts.target_system,
            target_component: opts.target_component,
            our_system: opts.system_id,
            our_component: opts.component_id,
            signing: key
                .map(|k| SigningData::from_config(k.config(opts.signing_link_id, opts.accept_unsigned))),
            accept_unsigned: opts.accept_unsigned,
            peer,
        }
    }

    /// The vehicle's address, once known.
    pub fn peer(&self) -> Option<SocketAddr> {
        self.peer
    }

    /// Judge one datagram of `bytes` from `from`.
    pub fn accept(&mut self, from: SocketAddr, bytes: &[u8]) -> Accepted {
        let mut out = Accepted::default();
        if self.peer.is_some_and(|p| p != from) {
            out.foreign_source = 1;
            return out;
        }
        if bytes.is_empty() {
            out.malformed = 1;
            return out;
        }
        let mut reader = MavlinkReader::new(bytes);
        let mut frames = 0u32;
        // Over a byte slice the reader fails only at the end of the bytes.
        while let Ok(raw) = reader.read_any_raw_message::<MavMessage>() {
            frames += 1;
            self.frame(from, &raw, &mut out);
        }
        if frames == 0 {
            out.malformed += 1;
        }
        out
    }

    fn signature_ok(&self, raw: &MAVLinkMessageRaw) -> bool {
        match (&self.signing, raw) {
            (None, _) => true,
            // MAVLink 1 has no signature.
            (Some(_), MAVLinkMessageRaw::V1(_)) => self.accept_unsigned,
            (Some(s), MAVLinkMessageRaw::V2(v2)) => s.verify_signature(v2),
        }
    }

    fn frame(&mut self, from: SocketAddr, raw: &MAVLinkMessageRaw, out: &mut Accepted) {
        if !self.signature_ok(raw) {
            out.bad_signature += 1;
            return;
        }
        let msg = match MavMessage::parse(raw.version(), raw.message_id(), raw.payload()) {
            Ok(m) => m,
            Err(_) => {
                out.malformed += 1;
                return;
            }
        };
        let header = MavHeader {
            system_id: raw.system_id(),
            component_id: raw.component_id(),
            sequence: raw.sequence(),
        };
        if header.system_id != u32::from(self.target_system) {
            out.ignored += 1;
            return;
        }
        if self.peer.is_none() {
            let autopilot = header.component_id == self.target_component
                && matches!(&msg, MavMessage::HEARTBEAT(hb) if hb.mavtype != MavType::MAV_TYPE_GCS);
            if !autopilot {
                out.ignored += 1;
                return;
            }
            self.peer = Some(from);
            out.locked = Some(from);
        }
        // 0 is MAVLink's broadcast address. ArduPilot fills COMMAND_ACK's targets with the requester's ids,
        // but over MAVLink 1 those extension fields do not exist and decode as 0: accepting 0 keeps such a
        // vehicle usable, and the sender was already checked to be the vehicle itself.
        let for_us = |t: Option<u8>, ours: u8| t.is_none_or(|t| t == 0 || t == ours);
        if !for_us(msg.target_system_id(), self.our_system)
            || !for_us(msg.target_component_id(), self.our_component)
        {
            out.not_for_us += 1;
            return;
        }
        out.messages.push((header, msg));
    }
}

#[cfg(test)]
mod tests {
    use mavlink::dialects::ardupilotmega::{
        COMMAND_ACK_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavModeFlag, MavResult, MavState,
    };
    use mavlink::{MAVLinkV2MessageRaw, MavlinkVersion};

    use super::*;

    fn frame(sys: u8, comp: u8, msg: &MavMessage) -> Vec<u8> {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message(
            MavHeader {
                system_id: u32::from(sys),
                component_id: comp,
                sequence: 0,
            },
            msg,
        );
        raw.raw_bytes().to_vec()
    }

    fn heartbeat(mavtype: MavType) -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 19,
            mavtype,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn ack(target_system: u8, target_component: u8) -> MavMessage {
        MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            result: MavResult::MAV_RESULT_DENIED,
            target_system,
            target_component,
            ..COMMAND_ACK_DATA::default()
        })
    }

    fn addr(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

    #[test]
    fn udpin_locks_on_the_first_autopilot_heartbeat_and_never_moves() {
        let mut gate = Inbound::new(&Options::default(), None, None);
        let vehicle = frame(1, 1, &heartbeat(MavType::MAV_TYPE_SUBMARINE));
        // Nothing else locks: garbage, an empty datagram, a GCS heartbeat, a camera, another system.
        for (bytes, why) in [
            (vec![], "empty"),
            (vec![0xfd, 1, 2, 3], "noise"),
            (frame(1, 1, &heartbeat(MavType::MAV_TYPE_GCS)), "a GCS"),
            (frame(1, 100, &heartbeat(MavType::MAV_TYPE_SUBMARINE)), "a camera"),
            (
                frame(42, 1, &heartbeat(MavType::MAV_TYPE_SUBMARINE)),
                "another system",
            ),
        ] {
            let a = gate.accept(addr(9), &bytes);
            assert!(a.messages.is_empty() && a.locked.is_none(), "{why}: {a:?}");
        }
        assert_eq!(gate.peer(), None);
        let a = gate.accept(addr(7), &vehicle);
        assert_eq!((a.locked, a.messages.len()), (Some(addr(7)), 1));
        // The same bytes from anywhere else are counted and dropped.
        let a = gate.accept(addr(9), &vehicle);
        assert_eq!((a.foreign_source, a.messages.len()), (1, 0));
        assert_eq!(gate.peer(), Some(addr(7)));
    }

    #[test]
    fn acks_for_another_target_are_not_ours() {
        let mut gate = Inbound::new(&Options::default(), None, Some(addr(7)));
        assert_eq!(gate.accept(addr(7), &frame(1, 1, &ack(77, 190))).not_for_us, 1);
        assert_eq!(gate.accept(addr(7), &frame(1, 1, &ack(255, 191))).not_for_us, 1);
        assert_eq!(
            gate.accept(addr(7), &frame(1, 1, &ack(255, 190))).messages.len(),
            1
        );
        assert_eq!(gate.accept(addr(7), &frame(1, 1, &ack(0, 0))).messages.len(), 1);
    }

    #[test]
    fn signing_drops_unsigned_frames_before_they_can_lock() {
        let key = SigningKey::from_bytes([7; 32]).unwrap();
        let mut gate = Inbound::new(&Options::default(), Some(&key), None);
        let a = gate.accept(addr(7), &frame(1, 1, &heartbeat(MavType::MAV_TYPE_SUBMARINE)));
        assert_eq!((a.bad_signature, a.locked), (1, None));
        // Signed with the key: locks.
        let signer = SigningData::from_config(key.config(0, false));
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message_for_signing(
            MavHeader {
                system_id: 1,
                component_id: 1,
                sequence: 0,
            },
            &heartbeat(MavType::MAV_TYPE_SUBMARINE),
        );
        signer.sign_message(&mut raw);
        let signed = raw.raw_bytes().to_vec();
        let a = gate.accept(addr(7), &signed);
        assert_eq!((a.locked, a.messages.len()), (Some(addr(7)), 1));
        // Replayed: same timestamp, dropped.
        assert_eq!(gate.accept(addr(7), &signed).bad_signature, 1);
    }

    #[test]
    fn several_frames_in_one_datagram_and_v1() {
        let mut gate = Inbound::new(&Options::default(), None, Some(addr(7)));
        let mut bytes = frame(1, 1, &heartbeat(MavType::MAV_TYPE_SUBMARINE));
        bytes.extend(frame(1, 1, &ack(255, 190)));
        assert_eq!(gate.accept(addr(7), &bytes).messages.len(), 2);
        let mut v1 = mavlink::MAVLinkV1MessageRaw::new();
        v1.serialize_message(
            MavHeader {
                system_id: 1,
                component_id: 1,
                sequence: 0,
            },
            &heartbeat(MavType::MAV_TYPE_SUBMARINE),
        );
        let a = gate.accept(addr(7), v1.raw_bytes());
        assert_eq!(a.messages.len(), 1);
        assert_eq!(MavlinkVersion::V1, MAVLinkMessageRaw::V1(v1).version(), "sanity");
    }
}
