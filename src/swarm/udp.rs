//! [`SwarmTransport`] over one UDP socket: MAVLink 2 datagrams (see [`super::wire`]) to a fixed
//! list of peers, signed when the fleet has a key.

use super::msg::{SwarmMsg, SwarmTransport, TransportError};
use super::stats::{SwarmStats, SwarmStatsSnapshot};
use super::wire::{Header, Identity, SwarmCodec};
use std::collections::{HashSet, VecDeque};
use std::io::ErrorKind;
use std::net::SocketAddr;
use std::sync::Arc;
use tokio::net::UdpSocket;

/// A swarm endpoint on a UDP socket. `recv` and `recv_with_header` are cancel-safe (the only
/// await is the socket's `recv_from`; frames after the first valid one of a datagram wait in a
/// queue), so they can sit in a `tokio::select!` beside timers.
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
    /// Where every datagram sent and received is recorded, when asked.
    tlog: Option<crate::tlog::TlogSink>,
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
            buf: vec![0u8; 65_536],
            tlog: None,
        })
    }

    /// Records every datagram this transport sends or receives (valid or not) to a .tlog.
    pub fn set_tlog(&mut self, sink: crate::tlog::TlogSink) {
        self.tlog = Some(sink);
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

    /// Waits for the next valid message and its sender. Invalid frames are dropped, counted and
    /// logged (debug) with reason and source.
    pub async fn recv_with_header(&mut self) -> Result<(Header, SwarmMsg), TransportError> {
        loop {
            if let Some(m) = self.pending.pop_front() {
                self.stats.add_received();
                return Ok(m);
            }
            let (n, from) = match self.socket.recv_from(&mut self.buf).await {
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
            if let Some(t) = &self.tlog {
                t.record(&self.buf[..n]);
            }
            for verdict in self.codec.decode(&self.buf[..n]) {
                match verdict {
                    Ok(m) => self.pending.push_back(m),
                    Err(reason) => {
                        self.stats.add_dropped(reason);
                        tracing::debug!(%from, %reason, "swarm frame dropped");
                    }
                }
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
}
