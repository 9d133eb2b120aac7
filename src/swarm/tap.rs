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
//! The tap hands out what it read in batches: each time it runs it reads the socket until it
//! is empty (up to [`TAP_BATCH`] datagrams) and wakes every endpoint once for all of them. On a
//! host of K endpoints a datagram handed out alone is K task wake-ups; when the host is loaded
//! and datagrams queue up, the wake-ups per datagram fall with the queue. An idle host still
//! hands each datagram out as it comes.
//!
//! An endpoint that falls behind loses what it is late for, as a full socket buffer would
//! lose it: a batch read more than the tap's lag bound ago ([`MAX_LAG_S`] of mission time) is
//! skipped, and past [`TAP_CAPACITY`] batches the oldest are gone. Either way the datagrams
//! are counted as its overruns (by the batches' sequence numbers) and logged. The lag bound is
//! a safety bound, not only a memory one: a neighbour's state is aged by the mission clocks up
//! to `uav::core::MAX_STATE_AGE_S` only, so one that sat in a host's queue for longer would be
//! taken for fresher than it is (at 249 UAVs an unbounded queue let two vehicles pass at
//! 0.18 m); skipped, the neighbour goes silent and is avoided as such.

use super::group::{open_hearing, GroupError};
use super::udp::{is_icmp_report, RECV_BUDGET};
use super::wire::{Datagram, Identity, SwarmCodec};
use crate::fleet::config::TransportKind;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::UdpSocket;
use tokio::sync::broadcast;
use tokio_util::sync::CancellationToken;

/// Batches an endpoint may be behind the tap before it loses the oldest: at one datagram a
/// batch (an idle host) more than a 250-UAV swarm sends in a second (states and heartbeats at
/// 10 Hz and 1 Hz, the coordinator's goals), as the group socket's buffer
/// ([`super::group::GROUP_RECV_BUFFER`]) holds.
pub const TAP_CAPACITY: usize = 4_096;

/// How long after the tap read it a batch may still be handed to an endpoint, s of mission
/// time (the host's wall time times its time scale): half of `uav::core::MAX_STATE_AGE_S`, so
/// with the network's own delay a state's age stays within what the daemon can judge.
pub const MAX_LAG_S: f64 = 0.25;

/// Most datagrams in one batch: one receive budget ([`RECV_BUDGET`]), after which the tap
/// yields to the endpoints anyway.
pub const TAP_BATCH: usize = RECV_BUDGET as usize;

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

/// The datagrams the tap read in one go, in order.
#[derive(Debug)]
pub struct TapBatch {
    /// The tap's count of datagrams handed out before this batch: an endpoint that expected
    /// a lower one lost the batches in between.
    pub first_seq: u64,
    /// When the tap read it.
    pub read_at: tokio::time::Instant,
    pub datagrams: Vec<TapDatagram>,
}

/// A hosted endpoint's end of the tap: it subscribed before the tap started running (the
/// tap's [`GroupTap::run`] takes it whole), so it expects sequence number 0 first.
pub type TapReceiver = broadcast::Receiver<Arc<TapBatch>>;

/// The group's one socket in a hosting process, and the fan-out to its endpoints.
#[derive(Debug)]
pub struct GroupTap {
    socket: UdpSocket,
    tx: broadcast::Sender<Arc<TapBatch>>,
    /// The check of every frame heard, for all the endpoints (its identity sends nothing).
    checker: SwarmCodec,
    /// How late an endpoint may take a batch (wall time), see [`MAX_LAG_S`].
    max_lag: Duration,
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
            max_lag: Duration::from_secs_f64(MAX_LAG_S),
            group,
            kind,
        })
    }

    /// The group heard.
    pub fn group(&self) -> SocketAddr {
        self.group
    }

    /// For a host running `time_scale` times faster than real time: the lag bound
    /// ([`MAX_LAG_S`] of mission time) in the host's wall time. A positive, finite scale.
    pub fn for_time_scale(mut self, time_scale: f64) -> Self {
        self.max_lag = Duration::from_secs_f64(MAX_LAG_S / time_scale);
        self
    }

    /// How late an endpoint may take a batch, wall time.
    pub fn max_lag(&self) -> Duration {
        self.max_lag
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
        let mut handed_out = 0u64;
        let mut since_yield = 0u32;
        loop {
            if since_yield >= RECV_BUDGET {
                // Let the endpoints (on the same thread in a host) drain what they were given.
                since_yield = 0;
                tokio::task::yield_now().await;
            }
            let first = tokio::select! {
                biased;
                _ = cancel.cancelled() => return Ok(read),
                r = self.socket.recv_from(&mut buf) => r,
            };
            let mut batch = Vec::new();
            let mut received = Some(first);
            while let Some(r) = received.take() {
                match r {
                    Ok((n, from)) => {
                        read += 1;
                        since_yield += 1;
                        // With no endpoint subscribed (yet or any more) nobody needs it checked.
                        if self.tx.receiver_count() > 0 {
                            batch.push(TapDatagram {
                                from,
                                bytes: buf[..n].into(),
                                frames: self.checker.decode(&buf[..n]),
                            });
                        }
                    }
                    Err(e) if is_icmp_report(&e) => {
                        tracing::debug!(error = %e, "swarm group tap: icmp error ignored");
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                    Err(e) => return Err(e),
                }
                // What else is queued goes in the same batch.
                if batch.len() < TAP_BATCH && since_yield < RECV_BUDGET {
                    received = Some(self.socket.try_recv_from(&mut buf));
                }
            }
            if batch.is_empty() {
                continue;
            }
            let first_seq = handed_out;
            handed_out += batch.len() as u64;
            let _ = self.tx.send(Arc::new(TapBatch {
                first_seq,
                read_at: tokio::time::Instant::now(),
                datagrams: batch,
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

    /// An endpoint that falls behind loses the oldest batches, their datagrams counted as its
    /// overruns, and then gets the newest ones whole; the tap itself read every datagram once.
    #[tokio::test]
    async fn an_endpoint_behind_the_tap_counts_what_it_lost_and_reads_on() {
        let port = std::net::UdpSocket::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let group: SocketAddr = format!("239.255.77.9:{port}").parse().unwrap();
        let lo: SocketAddr = "127.0.0.1:0".parse().unwrap();
        // A lag bound far off (250 s): this test is about the backlog, whatever the machine's stalls.
        let tap = GroupTap::with_capacity(TransportKind::Multicast, group, lo, None, 4)
            .unwrap()
            .for_time_scale(1e-3);
        let mut ep = UdpSwarm::bind(lo, vec![], Identity::uav(1), None)
            .await
            .unwrap();
        ep.join_group_via(&tap).unwrap();
        let mut probe = tap.subscribe();
        let stop = CancellationToken::new();
        let running = tokio::spawn(tap.run(stop.clone()));
        // UAV 7 sends 20 states to the group while the endpoint reads nothing; each is sent
        // once the probe (reading along) has seen the one before handed out, so each is a
        // batch of its own.
        let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        tx.set_multicast_loop_v4(true).unwrap();
        let mut codec = SwarmCodec::new(Identity::uav(7), None);
        for seq in 0..20u32 {
            tx.send_to(&codec.encode(&state(seq)), group).unwrap();
            let b = timeout(LONG, probe.recv()).await.unwrap().unwrap();
            assert_eq!((b.first_seq, b.datagrams.len()), (u64::from(seq), 1));
        }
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

    /// Datagrams queued on the group by the time the tap runs go out as one batch: every
    /// endpoint is woken once for all of them, and gets each, in order, with no overrun.
    #[tokio::test]
    async fn what_is_queued_is_handed_out_in_one_batch() {
        let port = std::net::UdpSocket::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let group: SocketAddr = format!("239.255.77.11:{port}").parse().unwrap();
        let lo: SocketAddr = "127.0.0.1:0".parse().unwrap();
        let tap = GroupTap::open(TransportKind::Multicast, group, lo, None)
            .unwrap()
            .for_time_scale(1e-3);
        let mut ep = UdpSwarm::bind(lo, vec![], Identity::uav(1), None)
            .await
            .unwrap();
        ep.join_group_via(&tap).unwrap();
        let mut probe = tap.subscribe();
        // A second hearing of the group, read blocking (this test's one thread: the tap cannot
        // run meanwhile): once it has all ten, the kernel has queued them for the tap too.
        let witness = super::open_hearing(TransportKind::Multicast, group, lo)
            .unwrap()
            .into_std()
            .unwrap();
        witness.set_nonblocking(false).unwrap();
        witness.set_read_timeout(Some(LONG)).unwrap();
        let stop = CancellationToken::new();
        let running = tokio::spawn(tap.run(stop.clone()));
        let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        tx.set_multicast_loop_v4(true).unwrap();
        let mut codec = SwarmCodec::new(Identity::uav(7), None);
        for seq in 0..10 {
            tx.send_to(&codec.encode(&state(seq)), group).unwrap();
        }
        let mut buf = [0u8; 512];
        for _ in 0..10 {
            witness
                .recv_from(&mut buf)
                .expect("the witness hears all ten");
        }
        let b = timeout(LONG, probe.recv()).await.unwrap().unwrap();
        assert_eq!((b.first_seq, b.datagrams.len()), (0, 10));
        for seq in 0..10 {
            let m = timeout(LONG, ep.recv()).await.unwrap().unwrap();
            let SwarmMsg::State { time_boot_ms, .. } = m else {
                panic!("{m:?}")
            };
            assert_eq!(time_boot_ms, seq);
        }
        let st = ep.stats();
        assert_eq!(
            (st.overruns, st.received, st.datagrams_in),
            (0, 10, 10),
            "{st:?}"
        );
        stop.cancel();
        assert_eq!(timeout(LONG, running).await.unwrap().unwrap().unwrap(), 10);
    }

    /// What an endpoint takes from the tap after the lag bound is lost, counted as overruns,
    /// not taken for fresh: five states wait while the endpoint's thread stalls past the
    /// bound; the next one, read after the stall, is the first the endpoint gets.
    #[tokio::test]
    async fn batches_older_than_the_lag_bound_are_skipped_and_counted() {
        let port = std::net::UdpSocket::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let group: SocketAddr = format!("239.255.77.12:{port}").parse().unwrap();
        let lo: SocketAddr = "127.0.0.1:0".parse().unwrap();
        // Time scale 0.1: the bound is 2.5 s of this test's wall time.
        let tap = GroupTap::open(TransportKind::Multicast, group, lo, None)
            .unwrap()
            .for_time_scale(0.1);
        assert_eq!(tap.max_lag(), Duration::from_secs_f64(2.5));
        let mut ep = UdpSwarm::bind(lo, vec![], Identity::uav(1), None)
            .await
            .unwrap();
        ep.join_group_via(&tap).unwrap();
        let mut probe = tap.subscribe();
        let stop = CancellationToken::new();
        let running = tokio::spawn(tap.run(stop.clone()));
        let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        tx.set_multicast_loop_v4(true).unwrap();
        let mut codec = SwarmCodec::new(Identity::uav(7), None);
        let mut handed = 0;
        for seq in 0..5 {
            tx.send_to(&codec.encode(&state(seq)), group).unwrap();
        }
        while handed < 5 {
            handed += timeout(LONG, probe.recv())
                .await
                .unwrap()
                .unwrap()
                .datagrams
                .len();
        }
        // The stall: the whole runtime (one thread) stands still past the bound.
        std::thread::sleep(Duration::from_secs(3));
        tx.send_to(&codec.encode(&state(5)), group).unwrap();
        let m = timeout(LONG, ep.recv()).await.unwrap().unwrap();
        assert!(
            matches!(
                m,
                SwarmMsg::State {
                    time_boot_ms: 5,
                    ..
                }
            ),
            "{m:?}"
        );
        let st = ep.stats();
        assert_eq!(
            (st.overruns, st.received, st.datagrams_in),
            (5, 1, 1),
            "{st:?}"
        );
        stop.cancel();
        timeout(LONG, running).await.unwrap().unwrap().unwrap();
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
        let tap = GroupTap::open(TransportKind::Multicast, group, lo, Some(key))
            .unwrap()
            .for_time_scale(1e-3);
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
