//! Connection addresses (`udpin:`, `udpout:`, `tcpout:`): checked before anything is opened, then opened.

use std::net::{SocketAddr, TcpStream, ToSocketAddrs, UdpSocket};
use std::sync::Mutex;
use std::time::Duration;

use mavlink::MavlinkReader;

use super::RECV_POLL;
use super::transport::Transport;
use crate::ardusub::LinkError;

/// How long a `tcpout` connect may take.
const TCP_CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Kind {
    /// Listen; the vehicle's address is learnt from its first HEARTBEAT.
    UdpIn,
    /// Send to the vehicle's address, and hear only that address.
    UdpOut,
    TcpOut,
}

pub(super) fn parse_address(address: &str) -> Result<(Kind, SocketAddr), LinkError> {
    let bad = |reason: String| LinkError::Address {
        address: address.to_string(),
        reason,
    };
    let (proto, rest) = address
        .split_once(':')
        .ok_or_else(|| bad("no transport prefix".into()))?;
    let kind = match proto {
        "udpin" => Kind::UdpIn,
        "udpout" => Kind::UdpOut,
        "tcpout" => Kind::TcpOut,
        // tcpin blocks until a client connects and cannot be shut down cleanly; BlueOS listens on TCP
        // itself (tcpin 127.0.0.1:5777), so the engine connects out.
        "tcpin" => {
            return Err(bad(
                "tcpin is not supported; connect out with tcpout:HOST:PORT".into()
            ));
        }
        other => return Err(bad(format!("unknown transport {other:?}"))),
    };
    let (host, port) = rest.rsplit_once(':').ok_or_else(|| bad("missing :PORT".into()))?;
    if host.is_empty() {
        return Err(bad("missing host".into()));
    }
    port.parse::<u16>()
        .map_err(|_| bad(format!("port {port:?} is not a number 0..65535")))?;
    let addr = rest
        .to_socket_addrs()
        .map_err(|e| bad(format!("cannot resolve {rest}: {e}")))?
        .next()
        .ok_or_else(|| bad(format!("{rest} resolves to no address")))?;
    // A udpout link hears only the address it sends to; replies to "any address" come from elsewhere.
    if kind == Kind::UdpOut && addr.ip().is_unspecified() {
        return Err(bad(format!(
            "udpout needs the vehicle's address, not {}",
            addr.ip()
        )));
    }
    Ok((kind, addr))
}

/// Open the socket for `kind` at `addr`, reads timing out after [`RECV_POLL`].
pub(super) fn open(address: &str, kind: Kind, addr: SocketAddr) -> Result<Transport, LinkError> {
    let connect_err = |source| LinkError::Connect {
        address: address.to_string(),
        source,
    };
    match kind {
        Kind::UdpIn | Kind::UdpOut => {
            let (bind, peer) = match kind {
                Kind::UdpIn => (addr, None),
                _ if addr.is_ipv4() => (SocketAddr::from(([0, 0, 0, 0], 0)), Some(addr)),
                _ => (SocketAddr::from(([0u16; 8], 0)), Some(addr)),
            };
            let socket = UdpSocket::bind(bind).map_err(connect_err)?;
            socket.set_read_timeout(Some(RECV_POLL)).map_err(connect_err)?;
            Ok(Transport::Udp {
                socket,
                peer: Mutex::new(peer),
            })
        }
        Kind::TcpOut => {
            let stream = TcpStream::connect_timeout(&addr, TCP_CONNECT_TIMEOUT).map_err(connect_err)?;
            stream.set_read_timeout(Some(RECV_POLL)).map_err(connect_err)?;
            let _ = stream.set_nodelay(true);
            let reader = stream.try_clone().map_err(connect_err)?;
            Ok(Transport::Tcp {
                peer: stream.peer_addr().map_err(connect_err)?,
                stream,
                reader: Mutex::new(MavlinkReader::new(reader)),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_are_checked_before_opening() {
        assert!(matches!(
            parse_address("udpin:0.0.0.0:14550"),
            Ok((Kind::UdpIn, _))
        ));
        assert!(matches!(
            parse_address("udpout:127.0.0.1:14550"),
            Ok((Kind::UdpOut, _))
        ));
        assert!(matches!(
            parse_address("tcpout:127.0.0.1:5777"),
            Ok((Kind::TcpOut, _))
        ));
        for (bad, says) in [
            ("14550", "no transport prefix"),
            ("serial:/dev/ttyACM0:115200", "unknown transport"),
            ("udpin:0.0.0.0", "missing :PORT"),
            ("udpout:127.0.0.1:http", "not a number"),
            ("tcpin:0.0.0.0:5777", "tcpin is not supported"),
            ("udpout::14550", "missing host"),
            ("udpout:0.0.0.0:14550", "needs the vehicle's address"),
        ] {
            let err = parse_address(bad)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            assert!(err.contains(says) && err.contains(bad), "{bad}: {err}");
        }
    }
}
