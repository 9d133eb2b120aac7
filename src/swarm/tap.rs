//! One hearing of a swarm group for every endpoint a process hosts: a single socket on the
//! group reads each datagram once, checks its frames once (CRC, signature and replay, with the
//! fleet's key), and hands the same bytes and verdicts to each hosted endpoint, which then
//! treats them as if its own group socket had read and checked them (its own echo skipped by
//! source, a frame in its own name from elsewhere, allowlist, others' goals, drop counters and
//! their log, .tlog).
//!
//! Why: with a group socket per endpoint the kernel delivers every datagram once per socket,
//! so a host of K simulated UAVs in a swarm of N pays K x N deliveries a state period, which a
//! real companion computer (one vehicle, one network interface) never does. Through the tap the
//! host pays N, like one such computer. The same goes for the checks: K endpoints each
//! verifying every frame's signature paid K x N SHA-256s a state period (a fifth of a host of
//! 125 daemons at 249 UAVs); one process is one trust domain, and its one check stands for all.
//!
//! An endpoint that falls more than [`TAP_CAPACITY`] datagrams behind loses the oldest ones,
//! as a full socket buffer would; they are counted as its overruns, and logged.

use super::group::{open_hearing, GroupError};
use super::udp::{is_icmp_report, RECV_BUDGET};
use super::wire::{Datagram, Identity, SwarmCodec};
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

/// One datagram heard on the group: its source, its bytes (the UDP payload) and what the
/// tap's check of its frames found.
#[derive(Debug)]
pub struct TapDatagram {
    pub from: SocketAddr,
    pub bytes: Box<[u8]>,
    /// The frames accepted (valid, signed with the fleet's key when it has one, not replayed)
    /// and the drop, if anything else was in the datagram.
    pub frames: Datagram,
}

/// A hosted endpoint's end of the tap.
pub type TapReceiver = broadcast::Receiver<Arc<TapDatagram>>;

/// The group's one socket in a hosting process, and the fan-out to its endpoints.
#[derive(Debug)]
pub struct GroupTap {
    socket: UdpSocket,
    tx: broadcast::Sender<Arc<TapDatagram>>,
    /// The check of every frame heard, for all the endpoints (its identity sends nothing).
    checker: SwarmCodec,
    group: SocketAddr,
    kind: TransportKind,
}

impl GroupTap {
    /// Opens the hearing of `group` for endpoints whose own addresses are on the interface of
    /// `own` (a unicast IPv4 address of this host; for multicast the group is joined there).
    /// With `signing_key` (the fleet's), only validly signed frames are accepted, as each
    /// endpoint's own codec would.
    pub fn open(
        kind: TransportKind,
        group: SocketAddr,
        own: SocketAddr,
        signing_key: Option<[u8; 32]>,
    ) -> Result<GroupTap, GroupError> {
        Self::with_capacity(kind, group, own, signing_key, TAP_CAPACITY)
    }

    /// [`GroupTap::open`] with another backlog per endpoint (tests).
    pub fn with_capacity(
        kind: TransportKind,
        group: SocketAddr,
        own: SocketAddr,
        signing_key: Option<[u8; 32]>,
        capacity: usize,
    ) -> Result<GroupTap, GroupError> {
        let socket = open_hearing(kind, group, own)?;
        let (tx, _) = broadcast::channel(capacity.max(1));
        Ok(GroupTap {
            socket,
            tx,
            // Decoding does not depend on who the codec speaks as; the tap never encodes.
            checker: SwarmCodec::new(Identity::uav(0), signing_key),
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
    pub async fn run(mut self, cancel: CancellationToken) -> std::io::Result<u64> {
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
            // No endpoint subscribed (yet or any more): nobody to check it for.
            if self.tx.receiver_count() == 0 {
                continue;
            }
            let frames = self.checker.decode(&buf[..n]);
            let _ = self.tx.send(Arc::new(TapDatagram {
                from,
                bytes: buf[..n].into(),
                frames,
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
        let tap = GroupTap::with_capacity(TransportKind::Multicast, group, lo, None, 4).unwrap();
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

    /// Two endpoints hosted on one tap of a signed fleet: the tap's one check stands for both.
    /// A frame signed with another key and a replay of a valid one are dropped by each, counted
    /// under their reasons; the valid frames before and after reach both.
    #[tokio::test]
    async fn the_taps_one_check_drops_forgeries_and_replays_for_every_endpoint() {
        let key = [7u8; 32];
        let port = std::net::UdpSocket::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let group: SocketAddr = format!("239.255.77.10:{port}").parse().unwrap();
        let lo: SocketAddr = "127.0.0.1:0".parse().unwrap();
        let tap = GroupTap::open(TransportKind::Multicast, group, lo, Some(key)).unwrap();
        let mut eps = Vec::new();
        for id in [1, 2] {
            let mut ep = UdpSwarm::bind(lo, vec![], Identity::uav(id), Some(key))
                .await
                .unwrap();
            ep.join_group_via(&tap).unwrap();
            eps.push(ep);
        }
        let stop = CancellationToken::new();
        let running = tokio::spawn(tap.run(stop.clone()));
        let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        tx.set_multicast_loop_v4(true).unwrap();
        let mut codec = SwarmCodec::new(Identity::uav(7), Some(key));
        let mut forger = SwarmCodec::new(Identity::uav(7), Some([8u8; 32]));
        let first = codec.encode(&state(1));
        tx.send_to(&first, group).unwrap();
        tx.send_to(&forger.encode(&state(2)), group).unwrap();
        tx.send_to(&first, group).unwrap(); // the replay
        tx.send_to(&codec.encode(&state(3)), group).unwrap();
        for ep in &mut eps {
            let mut got = Vec::new();
            for _ in 0..2 {
                let m = timeout(LONG, ep.recv()).await.unwrap().unwrap();
                let SwarmMsg::State { time_boot_ms, .. } = m else {
                    panic!("{m:?}")
                };
                got.push(time_boot_ms);
            }
            assert_eq!(got, vec![1, 3], "uav {}", ep.identity().system_id);
            let st = ep.stats();
            assert_eq!(
                st.dropped(crate::swarm::DropReason::BadSignature),
                1,
                "{st:?}"
            );
            assert_eq!(st.dropped(crate::swarm::DropReason::Replay), 1, "{st:?}");
            assert_eq!(st.dropped_total(), 2, "{st:?}");
            assert_eq!(st.datagrams_in, 4, "{st:?}");
        }
        stop.cancel();
        timeout(LONG, running).await.unwrap().unwrap().unwrap();
    }
}
