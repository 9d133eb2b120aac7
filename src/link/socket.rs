//! The autopilot link's UDP socket, locked onto the one autopilot: bound to the configured
//! address only and `connect()`ed to the autopilot's address, so the kernel itself drops every
//! datagram from any other source (a forger on the network must spoof the autopilot's IP and
//! port, not just its system id).
//!
//! - `udpout:HOST:PORT`: the socket is connected to HOST:PORT (the kernel then binds it to the
//!   local address its route to HOST uses, e.g. 127.0.0.1 for a loopback autopilot, not
//!   0.0.0.0).
//! - `udpin:HOST:PORT`: the socket is bound to HOST:PORT and waits for the first datagram that
//!   holds a HEARTBEAT of a PX4 or ArduPilot autopilot with our vehicle's system id (correctly
//!   signed on a signed link); it is then connected to that datagram's source. Everything
//!   before it is dropped and counted. If the locked peer falls silent the link task
//!   reconnects, and the lock is taken afresh.

use super::{LinkAddress, LinkError};
use mavlink::dialects::ardupilotmega::{MavAutopilot, MavMessage};
use mavlink::{MavlinkReader, MavlinkVersion, SigningConfig, SigningData};
use std::net::SocketAddr;
use tokio::net::UdpSocket;

/// A socket locked onto its autopilot.
#[derive(Debug)]
pub struct LockedSocket {
    pub socket: std::net::UdpSocket,
    /// Where the autopilot is.
    pub peer: SocketAddr,
    /// Datagrams dropped before the lock (udpin): not from our autopilot.
    pub dropped_before_lock: u64,
}

/// Resolves `host:port` (an IP literal or a name) to one socket address.
async fn resolve(host: &str, port: u16, link: &str) -> Result<SocketAddr, LinkError> {
    let err = |source| LinkError::Connect {
        link: link.to_string(),
        source,
    };
    tokio::net::lookup_host((host, port))
        .await
        .map_err(err)?
        .next()
        .ok_or_else(|| {
            err(std::io::Error::new(
                std::io::ErrorKind::AddrNotAvailable,
                "host has no address",
            ))
        })
}

/// Opens a UDP link (`udpin` or `udpout`) and locks it onto the autopilot of `vehicle_id`.
/// `on_drop` is called for every datagram refused while waiting for the lock.
pub async fn open_locked(
    addr: &LinkAddress,
    link: &str,
    vehicle_id: u8,
    signing_key: Option<[u8; 32]>,
    mut on_drop: impl FnMut(SocketAddr, DropBeforeLock),
) -> Result<LockedSocket, LinkError> {
    let io = |source| LinkError::Connect {
        link: link.to_string(),
        source,
    };
    match addr {
        LinkAddress::UdpOut { host, port } => {
            let peer = resolve(host, *port, link).await?;
            let any: SocketAddr = if peer.is_ipv4() {
                "0.0.0.0:0".parse().expect("literal")
            } else {
                "[::]:0".parse().expect("literal")
            };
            let socket = UdpSocket::bind(any).await.map_err(io)?;
            socket.connect(peer).await.map_err(io)?;
            Ok(LockedSocket {
                socket: socket.into_std().map_err(io)?,
                peer,
                dropped_before_lock: 0,
            })
        }
        LinkAddress::UdpIn { host, port } => {
            let local = resolve(host, *port, link).await?;
            let socket = UdpSocket::bind(local).await.map_err(io)?;
            let signing = signing_key
                .map(|k| SigningData::from_config(SigningConfig::new(k, 0, true, false)));
            let mut buf = vec![0u8; 65_536];
            let mut dropped = 0u64;
            loop {
                let (n, from) = socket.recv_from(&mut buf).await.map_err(io)?;
                match autopilot_heartbeat_in(&buf[..n], vehicle_id, signing.as_ref()) {
                    Ok(()) => {
                        socket.connect(from).await.map_err(io)?;
                        return Ok(LockedSocket {
                            socket: socket.into_std().map_err(io)?,
                            peer: from,
                            dropped_before_lock: dropped,
                        });
                    }
                    Err(reason) => {
                        dropped += 1;
                        on_drop(from, reason);
                    }
                }
            }
        }
        _ => Err(LinkError::BadAddress(link.to_string())),
    }
}

/// Why a datagram did not lock the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DropBeforeLock {
    /// No valid (CRC-correct, signed on a signed link) MAVLink 2 frame in it.
    NoFrame,
    /// Frames, but no autopilot HEARTBEAT of our vehicle's system id.
    NoAutopilotHeartbeat,
}

/// Ok when `datagram` holds a HEARTBEAT of a PX4 or ArduPilot autopilot from system
/// `vehicle_id` (pure: the lock decision, tested without sockets).
pub fn autopilot_heartbeat_in(
    datagram: &[u8],
    vehicle_id: u8,
    signing: Option<&SigningData>,
) -> Result<(), DropBeforeLock> {
    let mut reader = MavlinkReader::new(datagram);
    let mut any = false;
    // The reader resynchronises past junk; it ends with an error at the datagram's end.
    while let Ok((h, m)) = reader.read_message_signed::<MavMessage>(MavlinkVersion::V2, signing) {
        any = true;
        if let MavMessage::HEARTBEAT(hb) = m {
            let autopilot = matches!(
                hb.autopilot,
                MavAutopilot::MAV_AUTOPILOT_PX4 | MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
            );
            if autopilot && h.system_id == vehicle_id as u32 {
                return Ok(());
            }
        }
    }
    Err(if any {
        DropBeforeLock::NoAutopilotHeartbeat
    } else {
        DropBeforeLock::NoFrame
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{MavModeFlag, MavState, MavType, HEARTBEAT_DATA};
    use mavlink::{MAVLinkV2MessageRaw, MavHeader};

    fn heartbeat(sysid: u8, autopilot: MavAutopilot, key: Option<[u8; 32]>) -> Vec<u8> {
        let header = MavHeader {
            system_id: sysid as u32,
            component_id: 1,
            sequence: 0,
        };
        let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        });
        let mut raw = MAVLinkV2MessageRaw::new();
        match key {
            Some(k) => {
                raw.serialize_message_for_signing(header, &msg);
                SigningData::from_config(SigningConfig::new(k, 0, true, false))
                    .sign_message(&mut raw);
            }
            None => raw.serialize_message(header, &msg),
        }
        raw.raw_bytes().to_vec()
    }

    #[test]
    fn only_our_autopilots_heartbeat_locks() {
        let px4 = MavAutopilot::MAV_AUTOPILOT_PX4;
        assert_eq!(
            autopilot_heartbeat_in(&heartbeat(3, px4, None), 3, None),
            Ok(())
        );
        let apm = MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA;
        assert_eq!(
            autopilot_heartbeat_in(&heartbeat(3, apm, None), 3, None),
            Ok(())
        );
        // Another vehicle, a GCS (no autopilot), junk, nothing.
        assert_eq!(
            autopilot_heartbeat_in(&heartbeat(4, px4, None), 3, None),
            Err(DropBeforeLock::NoAutopilotHeartbeat)
        );
        assert_eq!(
            autopilot_heartbeat_in(
                &heartbeat(3, MavAutopilot::MAV_AUTOPILOT_INVALID, None),
                3,
                None
            ),
            Err(DropBeforeLock::NoAutopilotHeartbeat)
        );
        assert_eq!(
            autopilot_heartbeat_in(&[0xFD; 300], 3, None),
            Err(DropBeforeLock::NoFrame)
        );
        assert_eq!(
            autopilot_heartbeat_in(&[], 3, None),
            Err(DropBeforeLock::NoFrame)
        );
        // Junk in front of a heartbeat: the reader resynchronises.
        let mut d = vec![0xFD, 0x09, 0x00];
        d.extend(heartbeat(3, px4, None));
        assert_eq!(autopilot_heartbeat_in(&d, 3, None), Ok(()));
    }

    #[test]
    fn on_a_signed_link_only_a_correctly_signed_heartbeat_locks() {
        let key = [7u8; 32];
        let sd = SigningData::from_config(SigningConfig::new(key, 0, true, false));
        let px4 = MavAutopilot::MAV_AUTOPILOT_PX4;
        assert_eq!(
            autopilot_heartbeat_in(&heartbeat(3, px4, None), 3, Some(&sd)),
            Err(DropBeforeLock::NoFrame)
        );
        assert_eq!(
            autopilot_heartbeat_in(&heartbeat(3, px4, Some([8u8; 32])), 3, Some(&sd)),
            Err(DropBeforeLock::NoFrame)
        );
        assert_eq!(
            autopilot_heartbeat_in(&heartbeat(3, px4, Some(key)), 3, Some(&sd)),
            Ok(())
        );
    }

    #[tokio::test]
    async fn udpin_locks_onto_the_first_autopilot_and_the_kernel_drops_the_rest() {
        let probe = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let port = probe.local_addr().unwrap().port();
        drop(probe);
        let addr = LinkAddress::UdpIn {
            host: "127.0.0.1".into(),
            port,
        };
        let target: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
        let attacker = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let autopilot = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let px4 = MavAutopilot::MAV_AUTOPILOT_PX4;
        let link = format!("udpin:127.0.0.1:{port}");
        let open = tokio::spawn(async move {
            let mut drops = Vec::new();
            let s = open_locked(&addr, &link, 3, None, |from, why| drops.push((from, why)))
                .await
                .unwrap();
            (s, drops)
        });
        // Until the lock, send junk and another vehicle's heartbeat; then ours, repeated
        // until the lock is taken (the listener may not be bound yet: no fixed sleep).
        let attacker_addr = attacker.local_addr().unwrap();
        let ours = heartbeat(3, px4, None);
        let mut tries = 0;
        let (locked, drops) = loop {
            tries += 1;
            assert!(tries < 500, "no lock within 5 s");
            attacker.send_to(&[0xFD; 40], target).await.unwrap();
            attacker
                .send_to(&heartbeat(9, px4, None), target)
                .await
                .unwrap();
            autopilot.send_to(&ours, target).await.unwrap();
            tokio::time::sleep(std::time::Duration::from_millis(10)).await;
            if open.is_finished() {
                break open.await.unwrap();
            }
        };
        assert_eq!(locked.peer, autopilot.local_addr().unwrap());
        assert!(drops.iter().all(|(from, _)| *from == attacker_addr));
        // After the lock only the autopilot's datagrams arrive.
        let sock = UdpSocket::from_std({
            locked.socket.set_nonblocking(true).unwrap();
            locked.socket
        })
        .unwrap();
        attacker.send_to(b"forged", target).await.unwrap();
        autopilot.send_to(b"real", target).await.unwrap();
        let mut buf = [0u8; 64];
        let n = tokio::time::timeout(std::time::Duration::from_secs(2), sock.recv(&mut buf))
            .await
            .unwrap()
            .unwrap();
        assert_eq!(&buf[..n], b"real");
        // And nothing else is queued (the forged datagram never reached the socket).
        let mut more = [0u8; 64];
        assert!(sock.try_recv(&mut more).is_err());
    }

    #[tokio::test]
    async fn udpout_is_connected_to_the_autopilot_and_bound_to_its_route() {
        let autopilot = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let port = autopilot.local_addr().unwrap().port();
        let addr = LinkAddress::UdpOut {
            host: "127.0.0.1".into(),
            port,
        };
        let s = open_locked(&addr, "udpout", 3, None, |_, _| {})
            .await
            .unwrap();
        assert_eq!(s.peer, autopilot.local_addr().unwrap());
        assert_eq!(s.socket.peer_addr().unwrap(), s.peer);
        // Bound to loopback, not to every interface.
        assert_eq!(s.socket.local_addr().unwrap().ip().to_string(), "127.0.0.1");
    }
}
