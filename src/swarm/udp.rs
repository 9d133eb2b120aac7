//! [`SwarmTransport`] over one UDP socket: MAVLink 2 datagrams (see [`super::wire`]) to a fixed
//! list of peers, signed when the fleet has a key.
//!
//! Hostile traffic: every datagram is decoded whole and counts at most one drop (see
//! [`super::wire`]); drops are logged through a per-reason token bucket ([`DropLog`]); after
//! [`RECV_BUDGET`] datagrams read the receiver yields to the runtime, so a task `select!`ing
//! between receive and its send timers gets to the timers even under a flood; in an unsigned
//! fleet an optional [`SenderAllowlist`] drops frames that do not come from their sender's
//! configured address ([`DropReason::SenderAddress`]). Only accepted frames are recorded to a
//! .tlog on the receive side (every frame sent is recorded).

use super::faults::{FaultStage, NetFaults};
use super::msg::{SwarmMsg, SwarmTransport, TransportError};
use super::stats::{DropLog, SwarmStats, SwarmStatsSnapshot};
use super::wire::{DropReason, Header, Identity, SwarmCodec};
use crate::fleet::FleetConfig;
use std::collections::{HashMap, HashSet, VecDeque};
use std::io::ErrorKind;
use std::net::SocketAddr;
use std::sync::Arc;
use tokio::net::UdpSocket;

/// Datagrams read before the receiver yields to the runtime once (bounded work per wake-up).
pub const RECV_BUDGET: u32 = 64;

/// Who may send from where, for fleets without a signing key (a key authenticates senders by
/// itself). A frame from a system with a fixed address must come from it; a system allowed
/// anywhere (the operator) may send from any address; any other system is refused.
///
/// Address match: the IP and the port; a configured unspecified IP (0.0.0.0, ::) matches any IP
/// and a configured port 0 (bound at run time, unknown here) any port. IPv4-mapped IPv6 source
/// addresses are compared as IPv4.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SenderAllowlist {
    fixed: HashMap<u8, SocketAddr>,
    anywhere: HashSet<u8>,
}

impl SenderAllowlist {
    /// An empty list (refuses everybody).
    pub fn new() -> Self {
        Self::default()
    }

    /// `system_id` may send from `addr` only.
    pub fn fixed(mut self, system_id: u8, addr: SocketAddr) -> Self {
        self.anywhere.remove(&system_id);
        self.fixed.insert(system_id, addr);
        self
    }

    /// `system_id` may send from any address.
    pub fn anywhere(mut self, system_id: u8) -> Self {
        self.fixed.remove(&system_id);
        self.anywhere.insert(system_id);
        self
    }

    /// A fleet's senders: each UAV at its `swarm_addr`, the coordinator at `coordinator_addr`,
    /// the operator (`operator_system_id`, no configured address) anywhere.
    pub fn for_fleet(fleet: &FleetConfig) -> Self {
        let mut l = SenderAllowlist::new();
        for u in &fleet.uav {
            l = l.fixed(u.id, u.swarm_addr);
        }
        l.fixed(
            fleet.swarm.coordinator_system_id,
            fleet.swarm.coordinator_addr,
        )
        .anywhere(fleet.swarm.operator_system_id)
    }

    /// May `system_id` send from `from`?
    pub fn permits(&self, system_id: u8, from: SocketAddr) -> bool {
        if self.anywhere.contains(&system_id) {
            return true;
        }
        let Some(want) = self.fixed.get(&system_id) else {
            return false;
        };
        let ip_ok =
            want.ip().is_unspecified() || want.ip().to_canonical() == from.ip().to_canonical();
        let port_ok = want.port() == 0 || want.port() == from.port();
        ip_ok && port_ok
    }
}

/// A swarm endpoint on a UDP socket. `recv` and `recv_with_header` are cancel-safe (the awaits
/// are the socket's `recv_from` and a yield between whole datagrams; frames after the first
/// valid one of a datagram wait in a queue), so they can sit in a `tokio::select!` beside timers.
#[derive(Debug)]
pub struct UdpSwarm {
    socket: UdpSocket,
    local: SocketAddr,
    peers: Vec<SocketAddr>,
    /// Peers whose last send failed (warned once per failure streak).
    failing: HashSet<SocketAddr>,
    codec: SwarmCodec,
    stats: Arc<SwarmStats>,
    pending: VecDeque<(Header, SwarmMsg)>,
    buf: Vec<u8>,
    /// Datagrams read since the last yield to the runtime.
    since_yield: u32,
    allowlist: Option<SenderAllowlist>,
    drop_log: DropLog,
    /// Where every datagram sent and every frame accepted is recorded, when asked.
    tlog: Option<crate::tlog::TlogSink>,
    /// Injected network faults on receive (testing through the whole stack), when asked.
    faults: Option<FaultStage<(Header, SwarmMsg)>>,
}

impl UdpSwarm {
    /// Binds `local` (port 0 picks one) and speaks as `identity`; with `signing_key`, signs all
    /// it sends and drops every frame not validly signed.
    pub async fn bind(
        local: SocketAddr,
        peers: Vec<SocketAddr>,
        identity: Identity,
        signing_key: Option<[u8; 32]>,
    ) -> Result<UdpSwarm, TransportError> {
        let socket = UdpSocket::bind(local).await?;
        let local = socket.local_addr()?;
        Ok(UdpSwarm {
            socket,
            local,
            peers,
            failing: HashSet::new(),
            codec: SwarmCodec::new(identity, signing_key),
            stats: Arc::new(SwarmStats::new()),
            pending: VecDeque::new(),
            faults: None,
            buf: vec![0u8; 65_536],
            since_yield: 0,
            allowlist: None,
            drop_log: DropLog::new(),
            tlog: None,
        })
    }

    /// Records every datagram this transport sends and every frame it accepts to a .tlog.
    pub fn set_tlog(&mut self, sink: crate::tlog::TlogSink) {
        self.tlog = Some(sink);
    }

    /// Accepts frames only as `allowlist` permits (meant for unsigned fleets); others are
    /// dropped as [`DropReason::SenderAddress`].
    /// Loses and delays what this socket receives ([`super::faults`]; `seed` makes it
    /// reproducible). For fault tests through the whole stack only.
    pub fn set_faults(&mut self, faults: NetFaults, seed: u64) {
        self.faults = (!faults.is_none()).then(|| FaultStage::new(faults, seed));
    }

    /// Datagrams lost to injected faults so far.
    pub fn fault_losses(&self) -> u64 {
        self.faults.as_ref().map_or(0, |f| f.lost)
    }

    pub fn set_allowlist(&mut self, allowlist: SenderAllowlist) {
        self.allowlist = Some(allowlist);
    }

    /// The bound address (with the real port when bound to port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// Who this endpoint speaks as.
    pub fn identity(&self) -> Identity {
        self.codec.identity()
    }

    /// The peers `send` goes to.
    pub fn peers(&self) -> &[SocketAddr] {
        &self.peers
    }

    /// Replaces the peer list.
    pub fn set_peers(&mut self, peers: Vec<SocketAddr>) {
        self.failing.retain(|p| peers.contains(p));
        self.peers = peers;
    }

    /// The counters now.
    pub fn stats(&self) -> SwarmStatsSnapshot {
        self.stats.snapshot()
    }

    /// A handle on the live counters, readable from other tasks.
    pub fn stats_handle(&self) -> Arc<SwarmStats> {
        Arc::clone(&self.stats)
    }

    /// Sends one message to one address only (e.g. a goal to its UAV). A failure is logged,
    /// counted and returned.
    pub async fn send_to(
        &mut self,
        msg: &SwarmMsg,
        peer: SocketAddr,
    ) -> Result<(), TransportError> {
        let frame = self.codec.encode(msg);
        self.send_frame(&frame, peer)
            .await
            .map_err(TransportError::Io)
    }

    async fn send_frame(&mut self, frame: &[u8], peer: SocketAddr) -> std::io::Result<()> {
        match self.socket.send_to(frame, peer).await {
            Ok(_) => {
                if let Some(t) = &self.tlog {
                    t.record(frame);
                }
                self.stats.add_sent();
                if self.failing.remove(&peer) {
                    tracing::info!(%peer, "swarm peer reachable again");
                }
                Ok(())
            }
            Err(e) => {
                self.stats.add_send_error();
                // ECONNREFUSED on loopback just means the peer is not up (yet): warn once per
                // failure streak, then debug.
                if self.failing.insert(peer) {
                    tracing::warn!(%peer, error = %e, "swarm send failed");
                } else {
                    tracing::debug!(%peer, error = %e, "swarm send failed again");
                }
                Err(e)
            }
        }
    }

    /// Waits for the next valid message and its sender. A datagram holding anything else is
    /// one drop, counted under its first reason and logged (rate-limited) with its source.
    pub async fn recv_with_header(&mut self) -> Result<(Header, SwarmMsg), TransportError> {
        loop {
            if let Some(stage) = &mut self.faults {
                // Decoded frames wait out their injected delay.
                let now = tokio::time::Instant::now();
                while let Some(m) = self.pending.pop_front() {
                    stage.hold(now, m);
                }
                if let Some(m) = stage.pop_due(now) {
                    self.stats.add_received();
                    return Ok(m);
                }
            } else if let Some(m) = self.pending.pop_front() {
                self.stats.add_received();
                return Ok(m);
            }
            if self.since_yield >= RECV_BUDGET {
                // Let the caller's other branches (send timers) and other tasks run.
                self.since_yield = 0;
                tokio::task::yield_now().await;
            }
            let next_due = self.faults.as_ref().and_then(|f| f.next_due());
            let received = match next_due {
                Some(due) => tokio::select! {
                    r = self.socket.recv_from(&mut self.buf) => r,
                    _ = tokio::time::sleep_until(due) => continue,
                },
                None => self.socket.recv_from(&mut self.buf).await,
            };
            let (n, from) = match received {
                Ok(r) => r,
                // ICMP errors from earlier sends (reported on some platforms): not fatal.
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::ConnectionRefused | ErrorKind::ConnectionReset
                    ) =>
                {
                    tracing::debug!(error = %e, "swarm recv: icmp error ignored");
                    continue;
                }
                Err(e) => return Err(TransportError::Io(e)),
            };
            self.since_yield += 1;
            if self.faults.as_mut().is_some_and(|f| f.lose()) {
                continue;
            }
            self.on_datagram(n, from);
        }
    }

    fn on_datagram(&mut self, n: usize, from: SocketAddr) {
        let datagram = &self.buf[..n];
        let mut d = self.codec.decode(datagram);
        for a in d.accepted.drain(..) {
            if let Some(allow) = &self.allowlist {
                if !allow.permits(a.header.system_id, from) {
                    d.dropped.get_or_insert(DropReason::SenderAddress);
                    continue;
                }
            }
            if let Some(t) = &self.tlog {
                t.record(&datagram[a.frame.clone()]);
            }
            self.pending.push_back((a.header, a.msg));
        }
        if let Some(reason) = d.dropped {
            self.stats.add_dropped(reason);
            if let Some(suppressed) = self.drop_log.allow(reason, std::time::Instant::now()) {
                tracing::warn!(%from, %reason, bytes = n, suppressed,
                    "swarm datagram dropped (rate-limited log: `suppressed` since the last line)");
            }
        }
    }
}

impl SwarmTransport for UdpSwarm {
    /// Sends to every peer; a failing peer is logged and counted and does not stop the others.
    /// Returns Ok once every peer was tried (UDP is best effort; see [`UdpSwarm::stats`]).
    async fn send(&mut self, msg: &SwarmMsg) -> Result<(), TransportError> {
        let frame = self.codec.encode(msg);
        let peers = self.peers.clone();
        for peer in peers {
            let _ = self.send_frame(&frame, peer).await;
        }
        Ok(())
    }

    async fn recv(&mut self) -> Result<SwarmMsg, TransportError> {
        self.recv_with_header().await.map(|(_, m)| m)
    }

    fn stats(&self) -> Option<SwarmStatsSnapshot> {
        Some(self.stats.snapshot())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn a(s: &str) -> SocketAddr {
        s.parse().unwrap()
    }

    #[tokio::test]
    async fn receive_yields_after_its_budget_of_datagrams() {
        use std::future::Future;
        use std::task::Poll;
        let mut rx = UdpSwarm::bind(
            "127.0.0.1:0".parse().unwrap(),
            vec![],
            Identity::uav(1),
            None,
        )
        .await
        .unwrap();
        let stats = rx.stats_handle();
        let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        // Junk already queued in the socket (loopback delivers during send_to).
        let queued = 200u64; // fits the default receive buffer
        for _ in 0..queued {
            tx.send_to(&[0xFD; 64], rx.local_addr()).unwrap();
        }
        let mut fut = std::pin::pin!(rx.recv());
        let mut chunks = Vec::new();
        for _ in 0..10_000 {
            let before = stats.snapshot().dropped_total();
            let r = std::future::poll_fn(|cx| Poll::Ready(fut.as_mut().poll(cx))).await;
            assert!(r.is_pending(), "junk only: nothing to return");
            let after = stats.snapshot().dropped_total();
            if after > before {
                chunks.push(after - before);
            }
            if after == queued {
                break;
            }
            tokio::task::yield_now().await;
        }
        assert_eq!(chunks.iter().sum::<u64>(), queued, "{chunks:?}");
        assert!(
            chunks.iter().all(|c| *c <= RECV_BUDGET as u64),
            "{chunks:?}"
        );
        assert!(
            chunks.len() >= (queued / RECV_BUDGET as u64) as usize,
            "{chunks:?}"
        );
    }

    #[test]
    fn allowlist_matches_ip_and_port_unspecified_ip_any() {
        let l = SenderAllowlist::new()
            .fixed(1, a("127.0.0.1:5001"))
            .fixed(2, a("0.0.0.0:5002"))
            .fixed(3, a("127.0.0.1:0"))
            .fixed(250, a("[::]:6000"))
            .anywhere(255);
        assert!(l.permits(1, a("127.0.0.1:5001")));
        assert!(l.permits(1, a("[::ffff:127.0.0.1]:5001")), "v4-mapped");
        assert!(!l.permits(1, a("127.0.0.1:5002")), "port");
        assert!(!l.permits(1, a("127.0.0.2:5001")), "ip");
        assert!(l.permits(2, a("10.1.2.3:5002")));
        assert!(!l.permits(2, a("10.1.2.3:5003")));
        assert!(l.permits(3, a("127.0.0.1:40000")), "port 0: any port");
        assert!(!l.permits(3, a("127.0.0.9:40000")));
        assert!(l.permits(250, a("192.168.1.9:6000")));
        assert!(l.permits(255, a("8.8.8.8:1")));
        assert!(!l.permits(77, a("127.0.0.1:5001")), "unknown system");
        // Re-declaring moves a system between the kinds.
        let l = l.anywhere(1).fixed(255, a("127.0.0.1:1"));
        assert!(l.permits(1, a("1.1.1.1:1")) && !l.permits(255, a("1.1.1.1:1")));
    }
}
