//! Connection addresses (`udpin:`, `udpout:`, `tcpout:`): checked before anything is opened, then opened.

use std::net::ToSocketAddrs;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{Connectable, UdpConfig, UdpMode};

use super::{Conn, RECV_POLL};
use crate::ardusub::LinkError;

pub(super) enum Transport {
    Udp(UdpMode),
    TcpOut,
}

pub(super) fn parse_address(address: &str) -> Result<(Transport, String), LinkError> {
    let bad = |reason: String| LinkError::Address {
        address: address.to_string(),
        reason,
    };
    let (proto, rest) = address
        .split_once(':')
        .ok_or_else(|| bad("no transport prefix".into()))?;
    let transport = match proto {
        "udpin" => Transport::Udp(UdpMode::Udpin),
        "udpout" => Transport::Udp(UdpMode::Udpout),
        "tcpout" => Transport::TcpOut,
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
    rest.to_socket_addrs()
        .map_err(|e| bad(format!("cannot resolve {rest}: {e}")))?
        .next()
        .ok_or_else(|| bad(format!("{rest} resolves to no address")))?;
    Ok((transport, rest.to_string()))
}

pub(super) fn open(address: &str, transport: Transport, host_port: &str) -> Result<Conn, LinkError> {
    let connect_err = |source| LinkError::Connect {
        address: address.to_string(),
        source,
    };
    match transport {
        Transport::Udp(mode) => UdpConfig::new(host_port.to_string(), mode)
            .read_timeout(RECV_POLL)
            .connect()
            .map_err(connect_err),
        // The crate's tcpout sets a 100 ms read timeout itself.
        Transport::TcpOut => mavlink::connect::<MavMessage>(address).map_err(connect_err),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_are_checked_before_opening() {
        assert!(matches!(
            parse_address("udpin:0.0.0.0:14550"),
            Ok((Transport::Udp(UdpMode::Udpin), _))
        ));
        assert!(matches!(
            parse_address("udpout:127.0.0.1:14550"),
            Ok((Transport::Udp(UdpMode::Udpout), _))
        ));
        assert!(matches!(
            parse_address("tcpout:127.0.0.1:5777"),
            Ok((Transport::TcpOut, _))
        ));
        for (bad, says) in [
            ("14550", "no transport prefix"),
            ("serial:/dev/ttyACM0:115200", "unknown transport"),
            ("udpin:0.0.0.0", "missing :PORT"),
            ("udpout:127.0.0.1:http", "not a number"),
            ("tcpin:0.0.0.0:5777", "tcpin is not supported"),
            ("udpout::14550", "missing host"),
        ] {
            let err = parse_address(bad)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            assert!(err.contains(says) && err.contains(bad), "{bad}: {err}");
        }
    }
}
