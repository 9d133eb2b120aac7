//! One hearing of a swarm group for every endpoint a process hosts: a single socket on the
//! group reads each datagram once and hands the same bytes to each hosted endpoint, which
//! then treats them exactly as if its own group socket had read them (its own echo skipped by
//! source, decoding, signature and replay checks, allowlist, drop counters, .tlog).
//!
//! Why: with a group socket per endpoint the kernel delivers every datagram once per socket,
//! so a host of K simulated UAVs in a swarm of N pays K x N deliveries a state period, which a
//! real companion computer (one vehicle, one network interface) never does. Through the tap the
//! host pays N, like one such computer, and every daemon still checks every frame itself.
//!
//! An endpoint that falls more than [`TAP_CAPACITY`] datagrams behind loses the oldest ones,
//! as a full socket buffer would; they are counted as its overruns, and logged.

use super::group::{open_hearing, GroupError};
use super::udp::{is_icmp_report, RECV_BUDGET};
use crate::fleet::config::TransportKind;
use std::net::SocketAddr;
use std::sync::Arc;
use tokio::net::UdpSocket;
use tokio::sync::broadcast;
use tokio_util::sync::CancellationToken;

/// Datagrams an endpoint may be behind the tap before it loses the oldest: more than a
/// 250-UAV swarm sends in a second (states and heartbeats at 10 Hz and 1 Hz, the coordinator's
/// goals), as the group socket's buffer ([`super::group::GROUP_RECV_BUFFER`]) holds.
pub const TAP_CAPACITY: usize = 4_096;

/// One datagram heard on the group: its source and its bytes (the UDP payload).
#[derive(Debug)]
pub struct TapDatagram {
    pub from: SocketAddr,
    pub bytes: Box<[u8]>,
}

/// A hosted endpoint's end of the tap.
pub type TapReceiver = broadcast::Receiver<Arc<TapDatagram>>;

/// The group's one socket in a hosting process, and the fan-out to its endpoints.
#[derive(Debug)]
pub struct GroupTap {
    socket: UdpSocket,
    tx: broadcast::Sender<Arc<TapDatagram>>,
    group: SocketAddr,
    kind: TransportKind,
}

impl GroupTap {
    /// Opens the hearing of `group` for endpoints whose own addresses are on the interface of
    /// `own` (a unicast IPv4 address of this host; for multicast the group is joined there).
    pub fn open(
        kind: TransportKind,
        group: SocketAddr,
        own: SocketAddr,
    ) -> Result<GroupTap, GroupError> {
        Self::with_capacity(kind, group, own, TAP_CAPACITY)
    }

    /// [`GroupTap::open`] with another backlog per endpoint (tests).
    pub fn with_capacity(
        kind: TransportKind,
        group: SocketAddr,
        own: SocketAddr,
        capacity: usize,
    ) -> Result<GroupTap, GroupError> {
        let socket = open_hearing(kind, group, own)?;
        let (tx, _) = broadcast::channel(capacity.max(1));
        Ok(GroupTap {
            socket,
            tx,
            group,
            kind,
        })
    }

    /// The group heard.
    pub fn group(&self) -> SocketAddr {
        self.group
    }

    /// Multicast or broadcast.
    pub fn kind(&self) -> TransportKind {
        self.kind
    }

    /// A new endpoint's end: it gets every datagram read from now on.
    pub fn subscribe(&self) -> TapReceiver {
        self.tx.subscribe()
    }

    /// Reads the group and hands every datagram to the endpoints until `cancel` is cancelled;
    /// returns how many datagrams it read. A socket error other than an ICMP report of an
    /// earlier send ends it with that error (the endpoints then see their transport closed).
    pub async fn run(self, cancel: CancellationToken) -> std::io::Result<u64> {
        let mut buf = vec![0u8; 65_536];
        let mut read = 0u64;
        let mut since_yield = 0u32;
        loop {
            if since_yield >= RECV_BUDGET {
                // Let the endpoints (on the same thread in a host) drain what they were given.
                since_yield = 0;
                tokio::task::yield_now().await;
            }
            let received = tokio::select! {
                biased;
                _ = cancel.cancelled() => return Ok(read),
                r = self.socket.recv_from(&mut buf) => r,
            };
            let (n, from) = match received {
                Ok(r) => r,
                Err(e) if is_icmp_report(&e) => {
                    tracing::debug!(error = %e, "swarm group tap: icmp error ignored");
                    continue;
                }
                Err(e) => return Err(e),
            };
            read += 1;
            since_yield += 1;
            // No endpoint subscribed (yet or any more): nobody to hand it to.
            let _ = self.tx.send(Arc::new(TapDatagram {
                from,
                bytes: buf[..n].into(),
            }));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Vec3;
    use crate::swarm::{Identity, SwarmCodec, SwarmMsg, SwarmTransport, UdpSwarm};
    use std::time::Duration;
    use tokio::time::timeout;

    const LONG: Duration = Duration::from_secs(30);

    fn state(seq: u32) -> SwarmMsg {
        SwarmMsg::State {
            uav_id: 7,
            time_boot_ms: seq,
            pos_enu_m: Vec3::new(seq as f64, 0.0, 5.0),
            vel_enu_mps: Vec3::zeros(),
        }
    }

    /// An endpoint that falls behind loses the oldest datagrams, counted as its overruns, and
    /// then gets the newest ones whole; the tap itself read every datagram once.
    #[tokio::test]
    async fn an_endpoint_behind_the_tap_counts_what_it_lost_and_reads_on() {
        let port = std::net::UdpSocket::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let group: SocketAddr = format!("239.255.77.9:{port}").parse().unwrap();
        let lo: SocketAddr = "127.0.0.1:0".parse().unwrap();
        let tap = GroupTap::with_capacity(TransportKind::Multicast, group, lo, 4).unwrap();
        let mut ep = UdpSwarm::bind(lo, vec![], Identity::uav(1), None)
            .await
            .unwrap();
        ep.join_group_via(&tap).unwrap();
        let mut probe = tap.subscribe();
        let stop = CancellationToken::new();
        let running = tokio::spawn(tap.run(stop.clone()));
        // UAV 7 sends 20 states to the group while the endpoint reads nothing.
        let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        tx.set_multicast_loop_v4(true).unwrap();
        let mut codec = SwarmCodec::new(Identity::uav(7), None);
        for seq in 0..20 {
            tx.send_to(&codec.encode(&state(seq)), group).unwrap();
        }
        // The probe (as far behind) sees the tap hand out all 20.
        let mut seen = 0u64;
        timeout(LONG, async {
            while seen < 20 {
                match probe.recv().await {
                    Ok(_) => seen += 1,
                    Err(broadcast::error::RecvError::Lagged(n)) => seen += n,
                    Err(e) => panic!("{e}"),
                }
            }
        })
        .await
        .expect("the tap read the 20 datagrams");
        let mut got = Vec::new();
        for _ in 0..4 {
            let m = timeout(LONG, ep.recv()).await.unwrap().unwrap();
            let SwarmMsg::State { time_boot_ms, .. } = m else {
                panic!("{m:?}")
            };
            got.push(time_boot_ms);
        }
        assert_eq!(
            got,
            vec![16, 17, 18, 19],
            "the newest four, whole and in order"
        );
        let st = ep.stats();
        assert_eq!(st.overruns, 16, "{st:?}");
        assert_eq!(st.received, 4);
        assert_eq!(st.dropped_total(), 0);
        stop.cancel();
        let read = timeout(LONG, running).await.unwrap().unwrap().unwrap();
        assert_eq!(read, 20);
    }
}
