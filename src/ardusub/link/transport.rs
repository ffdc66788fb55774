//! The link's own sockets. The link frames, signs and numbers what it sends itself, and hands every
//! datagram it receives, with its sender, to [`super::inbound::Inbound`] before anything believes it: the
//! reply address of a `udpin` link is only what that gate locked on to, never simply the last sender.

use std::io::{self, ErrorKind, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::sync::{Mutex, MutexGuard};

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::{MavHeader, MavlinkReader, SigningData};

/// The largest datagram read in one go (UDP's own limit).
pub(super) const DATAGRAM_MAX: usize = 65_535;

pub(super) enum Transport {
    Udp {
        socket: UdpSocket,
        /// Where to send: the vehicle (`udpout`), or whom the inbound gate locked on to (`udpin`).
        peer: Mutex<Option<SocketAddr>>,
    },
    Tcp {
        stream: TcpStream,
        reader: Mutex<MavlinkReader<TcpStream>>,
        peer: SocketAddr,
    },
}

/// Sequence numbers and signatures must follow the order frames go out in: one sender at a time.
struct Outbound {
    sequence: u8,
    signing: Option<SigningData>,
}

pub(super) struct Wire {
    transport: Transport,
    out: Mutex<Outbound>,
}

fn locked<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // Nothing holding these locks leaves the data half-written; keep going after a panic elsewhere.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Wire {
    pub(super) fn new(transport: Transport, signing: Option<SigningData>) -> Wire {
        Wire {
            transport,
            out: Mutex::new(Outbound { sequence: 0, signing }),
        }
    }

    /// The vehicle's address, once known.
    pub(super) fn peer(&self) -> Option<SocketAddr> {
        match &self.transport {
            Transport::Udp { peer, .. } => *locked(peer),
            Transport::Tcp { peer, .. } => Some(*peer),
        }
    }

    /// Called by the receiver when the inbound gate locks on to the vehicle.
    pub(super) fn lock_on(&self, addr: SocketAddr) {
        if let Transport::Udp { peer, .. } = &self.transport {
            locked(peer).get_or_insert(addr);
        }
    }

    /// Frame (MAVLink 2, signed when signing is on) and send one message. `Ok(0)`: nobody to send to yet
    /// (`udpin` before the vehicle's first HEARTBEAT).
    pub(super) fn send(&self, header: &MavHeader, msg: &MavMessage) -> io::Result<usize> {
        let Some(dest) = self.peer() else {
            return Ok(0);
        };
        let mut out = locked(&self.out);
        let header = MavHeader {
            sequence: out.sequence,
            ..*header
        };
        let mut buf = [0u8; mavlink::consts::MAX_FRAME_SIZE];
        let len = {
            let mut cursor: &mut [u8] = &mut buf;
            mavlink::write_v2_msg_signed(&mut cursor, header, msg, out.signing.as_ref())
                .map_err(|e| io::Error::other(e.to_string()))?
        };
        out.sequence = out.sequence.wrapping_add(1);
        let frame = &buf[..len];
        match &self.transport {
            Transport::Udp { socket, .. } => socket.send_to(frame, dest),
            Transport::Tcp { stream, .. } => {
                let mut s: &TcpStream = stream;
                s.write_all(frame).map(|()| len)
            }
        }
    }

    /// Wait (up to the socket's read timeout) for the next datagram, or on TCP the next frame, into `buf`.
    /// Returns its sender and length; timeouts are `WouldBlock` / `TimedOut`, a closed TCP stream
    /// `UnexpectedEof`.
    pub(super) fn recv(&self, buf: &mut [u8]) -> io::Result<(SocketAddr, usize)> {
        match &self.transport {
            Transport::Udp { socket, .. } => socket.recv_from(buf).map(|(n, from)| (from, n)),
            Transport::Tcp { reader, peer, .. } => {
                let raw = locked(reader)
                    .read_any_raw_message::<MavMessage>()
                    .map_err(|e| match e {
                        MessageReadError::Io(e) => e,
                        other => io::Error::new(ErrorKind::InvalidData, other.to_string()),
                    })?;
                let bytes = match &raw {
                    mavlink::MAVLinkMessageRaw::V1(r) => r.raw_bytes(),
                    mavlink::MAVLinkMessageRaw::V2(r) => r.raw_bytes(),
                };
                let n = bytes.len().min(buf.len());
                buf[..n].copy_from_slice(&bytes[..n]);
                Ok((*peer, n))
            }
        }
    }

    /// Stop a blocked TCP read (UDP reads time out on their own).
    pub(super) fn shutdown(&self) {
        if let Transport::Tcp { stream, .. } = &self.transport {
            let _ = stream.shutdown(std::net::Shutdown::Both);
        }
    }
}
