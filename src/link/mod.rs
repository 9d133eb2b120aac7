//! The MAVLink link to this companion's flight controller: connection strings, the connection
//! itself (MAVLink 2, system id = UAV id, component MAV_COMP_ID_ONBOARD_COMPUTER, optional
//! signing), the WGS-84 -> fleet ENU mapping, and the pure autopilot state machine
//! ([`driver::Driver`]) that runs the startup and shutdown sequences.

pub mod delay;
pub mod driver;
pub mod drops;
pub mod fix_check;
pub mod geo;
pub mod socket;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{
    AsyncConnectable, AsyncConnection, AsyncMavConnection, MavHeader, MavlinkVersion,
    SigningConfig, UdpConfig, UdpMode,
};

/// MAV_COMP_ID_ONBOARD_COMPUTER: the component id of this companion.
pub const COMPANION_COMPONENT_ID: u8 = 191;

/// The MAVLink connection to the autopilot (ardupilotmega dialect, a superset of common).
pub type AutopilotConnection = AsyncConnection<MavMessage>;

/// Why a connection string or a connection failed.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("bad link {0:?}: expected udpin:HOST:PORT, udpout:HOST:PORT, tcpout:HOST:PORT or serial:DEVICE:BAUD")]
    BadAddress(String),
    #[error("connecting {link}: {source}")]
    Connect {
        link: String,
        source: std::io::Error,
    },
}

/// A parsed connection string.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkAddress {
    /// Listen for the autopilot on HOST:PORT and answer whoever sent last.
    UdpIn { host: String, port: u16 },
    /// Send to the autopilot at HOST:PORT (and read its answers).
    UdpOut { host: String, port: u16 },
    /// TCP client to HOST:PORT.
    TcpOut { host: String, port: u16 },
    /// Serial device at BAUD.
    Serial { device: String, baud: u32 },
}

impl LinkAddress {
    /// Parses `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcpout:HOST:PORT` or `serial:DEV:BAUD`.
    pub fn parse(s: &str) -> Result<Self, LinkError> {
        let bad = || LinkError::BadAddress(s.to_string());
        let (kind, rest) = s.split_once(':').ok_or_else(bad)?;
        let (a, b) = rest.rsplit_once(':').ok_or_else(bad)?;
        if a.is_empty() {
            return Err(bad());
        }
        let host = a.trim_start_matches('[').trim_end_matches(']').to_string();
        match kind {
            "udpin" | "udpout" | "tcpout" => {
                let port = b.parse::<u16>().map_err(|_| bad())?;
                Ok(match kind {
                    "udpin" => LinkAddress::UdpIn { host, port },
                    "udpout" => LinkAddress::UdpOut { host, port },
                    _ => LinkAddress::TcpOut { host, port },
                })
            }
            "serial" => Ok(LinkAddress::Serial {
                device: a.to_string(),
                baud: b.parse::<u32>().map_err(|_| bad())?,
            }),
            _ => Err(bad()),
        }
    }

    /// The address in the `mavlink` crate's syntax.
    pub fn to_mavlink(&self) -> String {
        let hp = |h: &str, p: u16| {
            if h.contains(':') {
                format!("[{h}]:{p}")
            } else {
                format!("{h}:{p}")
            }
        };
        match self {
            LinkAddress::UdpIn { host, port } => format!("udpin:{}", hp(host, *port)),
            LinkAddress::UdpOut { host, port } => format!("udpout:{}", hp(host, *port)),
            LinkAddress::TcpOut { host, port } => format!("tcpout:{}", hp(host, *port)),
            LinkAddress::Serial { device, baud } => format!("serial:{device}:{baud}"),
        }
    }
}

/// Opens the link of vehicle `vehicle_id`: MAVLink 2 only; with `signing_key`, everything sent
/// is signed and only correctly signed frames are accepted. UDP links are locked onto the
/// autopilot ([`socket`]): connected to its address, so nobody else's datagram reaches the
/// daemon. TCP and serial links are point-to-point already. Returns the connection and, for
/// UDP, the autopilot's address.
pub async fn connect(
    link: &str,
    vehicle_id: u8,
    signing_key: Option<[u8; 32]>,
) -> Result<(AutopilotConnection, Option<std::net::SocketAddr>), LinkError> {
    let addr = LinkAddress::parse(link)?;
    let err = |source| LinkError::Connect {
        link: link.to_string(),
        source,
    };
    let (mut conn, peer) = match &addr {
        LinkAddress::UdpIn { .. } | LinkAddress::UdpOut { .. } => {
            let mut dropped = 0u64;
            let locked = socket::open_locked(&addr, link, vehicle_id, signing_key, |from, why| {
                dropped += 1;
                // Rate-limited: 1, 2, 4, 8, ... (a flood before the lock writes a few lines).
                if dropped.is_power_of_two() {
                    tracing::warn!(%from, reason = ?why, dropped, "datagram before the autopilot's heartbeat dropped");
                }
            })
            .await?;
            let peer = locked.peer;
            let cfg = UdpConfig::from_socket(locked.socket, UdpMode::Udpout).map_err(err)?;
            (
                cfg.connect_async::<MavMessage>().await.map_err(err)?,
                Some(peer),
            )
        }
        _ => (
            mavlink::connect_async::<MavMessage>(&addr.to_mavlink())
                .await
                .map_err(err)?,
            None,
        ),
    };
    conn.set_protocol_version(MavlinkVersion::V2);
    conn.set_allow_recv_any_version(false);
    if let Some(key) = signing_key {
        conn.setup_signing(Some(SigningConfig::new(key, 0, true, false)));
    }
    Ok((conn, peer))
}

/// The header of everything this companion sends (the connection fills in the sequence).
pub fn header(uav_id: u8) -> MavHeader {
    MavHeader {
        system_id: uav_id as u32,
        component_id: COMPANION_COMPONENT_ID,
        sequence: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn connection_strings_parse_and_map() {
        for (s, m) in [
            ("udpin:0.0.0.0:14540", "udpin:0.0.0.0:14540"),
            ("udpout:127.0.0.1:14580", "udpout:127.0.0.1:14580"),
            ("tcpout:10.0.0.2:5760", "tcpout:10.0.0.2:5760"),
            ("serial:/dev/ttyACM0:921600", "serial:/dev/ttyACM0:921600"),
        ] {
            assert_eq!(LinkAddress::parse(s).unwrap().to_mavlink(), m);
        }
        assert_eq!(
            LinkAddress::parse("serial:/dev/ttyUSB0:57600").unwrap(),
            LinkAddress::Serial {
                device: "/dev/ttyUSB0".into(),
                baud: 57600
            }
        );
        for bad in [
            "udp:1.2.3.4:5",
            "udpout:host",
            "udpout::5",
            "serial:/dev/x:fast",
            "x",
        ] {
            assert!(LinkAddress::parse(bad).is_err(), "{bad}");
        }
    }
}
