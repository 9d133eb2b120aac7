//! Three UDP swarm endpoints on loopback exchange signed State / Goal / Obstacle traffic while an
//! attacker sends garbage, unsigned and wrong-key frames: those are dropped and counted, valid
//! traffic keeps flowing. Every wait is bounded by a timeout; no fixed sleeps.

use aviary::geom::Vec3;
use aviary::swarm::{DropReason, Identity, SwarmCodec, SwarmMsg, SwarmTransport, UdpSwarm};
use std::net::SocketAddr;
use std::time::Duration;
use tokio::net::UdpSocket;
use tokio::time::timeout;

const KEY: [u8; 32] = [0x5A; 32];
const T: Duration = Duration::from_secs(5);

fn lo() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

fn state(p: Vec3) -> SwarmMsg {
    SwarmMsg::State {
        uav_id: 0,
        time_boot_ms: 10,
        pos_enu_m: p,
        vel_enu_mps: Vec3::new(1.0, 0.0, 0.0),
    }
}

/// Receives until `pred` matches (other valid messages are skipped), bounded by `T`.
async fn recv_until(
    ep: &mut UdpSwarm,
    mut pred: impl FnMut(&aviary::swarm::Header, &SwarmMsg) -> bool,
) -> SwarmMsg {
    timeout(T, async {
        loop {
            let (h, m) = ep.recv_with_header().await.expect("recv");
            if pred(&h, &m) {
                return m;
            }
        }
    })
    .await
    .expect("timed out waiting for a message")
}

#[tokio::test]
async fn signed_traffic_flows_and_attacks_are_dropped_and_counted() {
    let mut coord = UdpSwarm::bind(lo(), vec![], Identity::coordinator(250), Some(KEY))
        .await
        .unwrap();
    let mut u1 = UdpSwarm::bind(lo(), vec![], Identity::uav(1), Some(KEY))
        .await
        .unwrap();
    let mut u2 = UdpSwarm::bind(lo(), vec![], Identity::uav(2), Some(KEY))
        .await
        .unwrap();
    let (c, a1, a2) = (coord.local_addr(), u1.local_addr(), u2.local_addr());
    assert_ne!(c.port(), 0);
    coord.set_peers(vec![a1, a2]);
    u1.set_peers(vec![c, a2]);
    u2.set_peers(vec![c, a1]);

    // State from UAV 1 reaches the coordinator and UAV 2.
    u1.send(&state(Vec3::new(1.0, 2.0, 3.0))).await.unwrap();
    for ep in [&mut coord, &mut u2] {
        let m = recv_until(ep, |h, _| h.system_id == 1).await;
        let SwarmMsg::State {
            uav_id, pos_enu_m, ..
        } = m
        else {
            panic!("{m:?}")
        };
        assert_eq!(uav_id, 1);
        assert!((pos_enu_m - Vec3::new(1.0, 2.0, 3.0)).norm() < 1e-5);
    }

    // The attacker: garbage, an unsigned frame, a wrong-key frame, a replay, to the coordinator.
    let attacker = UdpSocket::bind(lo()).await.unwrap();
    let mut unsigned = SwarmCodec::new(Identity::uav(1), None);
    let mut forger = SwarmCodec::new(Identity::uav(1), Some([0x11; 32]));
    let mut replay_src = SwarmCodec::new(Identity::uav(7), Some(KEY));
    let replayed = replay_src.encode(&state(Vec3::zeros()));
    attacker
        .send_to(&[0xFD, 0x01, 0x02, 0x03], c)
        .await
        .unwrap();
    attacker.send_to(b"hello world", c).await.unwrap();
    attacker
        .send_to(&unsigned.encode(&state(Vec3::new(9.0, 9.0, 9.0))), c)
        .await
        .unwrap();
    attacker
        .send_to(&forger.encode(&state(Vec3::new(9.0, 9.0, 9.0))), c)
        .await
        .unwrap();
    attacker.send_to(&replayed, c).await.unwrap();
    attacker.send_to(&replayed, c).await.unwrap();

    // Valid traffic still flows: UAV 2's state and an obstacle report arrive, the forged 9s never.
    u2.send(&state(Vec3::new(-1.0, -2.0, 3.0))).await.unwrap();
    u2.send(&SwarmMsg::Obstacle {
        from_system_id: 2,
        obstacle_id: 4,
        time_boot_ms: 20,
        pos_enu_m: Vec3::new(60.0, 0.0, 5.0),
        radius_m: 1.0,
    })
    .await
    .unwrap();
    let mut seen_state = false;
    let got = recv_until(&mut coord, |h, m| {
        if let SwarmMsg::State { pos_enu_m, .. } = m {
            assert!(pos_enu_m.x != 9.0, "forged state leaked");
            seen_state |= h.system_id == 2;
        }
        matches!(m, SwarmMsg::Obstacle { .. })
    })
    .await;
    assert!(seen_state);
    assert!(matches!(
        got,
        SwarmMsg::Obstacle {
            from_system_id: 2,
            obstacle_id: 4,
            ..
        }
    ));

    // The datagrams were all read before UAV 2's (loopback keeps order per socket pair only, so
    // wait until every drop is counted).
    let s = timeout(T, async {
        loop {
            let s = coord.stats();
            if s.dropped(DropReason::Unsigned) >= 1
                && s.dropped(DropReason::BadSignature) >= 1
                && s.dropped(DropReason::Replay) >= 1
                && s.dropped(DropReason::Malformed) >= 2
            {
                return s;
            }
            // Pump the socket: a heartbeat from UAV 1 gives recv something valid to return.
            u1.send(&SwarmMsg::Heartbeat {
                system_id: 1,
                active: true,
                holding: false,
            })
            .await
            .unwrap();
            let _ = recv_until(&mut coord, |_, m| matches!(m, SwarmMsg::Heartbeat { .. })).await;
        }
    })
    .await
    .expect("drops counted");
    assert!(s.received >= 3, "{s:?}");

    // Goals from the coordinator, one per UAV, addressed by target system.
    for (id, addr) in [(1u8, a1), (2u8, a2)] {
        let g = SwarmMsg::Goal {
            uav_id: id,
            from_system_id: 250,
            time_boot_ms: 30,
            pos_enu_m: Vec3::new(id as f64, 0.0, 5.0),
            vel_enu_mps: Vec3::new(1.0, 0.0, 0.0),
        };
        coord.send_to(&g, addr).await.unwrap();
    }
    for (id, ep) in [(1u8, &mut u1), (2u8, &mut u2)] {
        let m = recv_until(ep, |_, m| matches!(m, SwarmMsg::Goal { .. })).await;
        let SwarmMsg::Goal {
            uav_id, pos_enu_m, ..
        } = m
        else {
            unreachable!()
        };
        assert_eq!(uav_id, id);
        assert!((pos_enu_m - Vec3::new(id as f64, 0.0, 5.0)).norm() < 1e-5);
    }
    assert!(coord.stats().sent >= 2);
}

#[tokio::test]
async fn a_dead_peer_is_counted_and_does_not_stop_the_others() {
    // A port nobody listens on: bind, note the address, close.
    let dead = {
        let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        s.local_addr().unwrap()
    };
    let mut rx = UdpSwarm::bind(lo(), vec![], Identity::coordinator(250), None)
        .await
        .unwrap();
    let mut tx = UdpSwarm::bind(lo(), vec![dead, rx.local_addr()], Identity::uav(3), None)
        .await
        .unwrap();
    for _ in 0..3 {
        tx.send(&state(Vec3::new(3.0, 0.0, 0.0))).await.unwrap();
        let m = recv_until(&mut rx, |_, _| true).await;
        assert!(matches!(m, SwarmMsg::State { uav_id: 3, .. }));
    }
    let s = tx.stats();
    assert!(s.sent >= 3, "{s:?}");
    // Linux reports ECONNREFUSED on a later send to the dead port (the ICMP of an earlier one):
    // counted, not fatal. Other platforms may report nothing.
    assert_eq!(s.sent + s.send_errors, 6, "{s:?}");
}

#[tokio::test]
async fn an_unsigned_endpoint_accepts_senders_only_from_their_addresses() {
    use aviary::swarm::SenderAllowlist;
    let mut rx = UdpSwarm::bind(lo(), vec![], Identity::uav(1), None)
        .await
        .unwrap();
    let at = rx.local_addr();
    let mut u2 = UdpSwarm::bind(lo(), vec![at], Identity::uav(2), None)
        .await
        .unwrap();
    let mut coord = UdpSwarm::bind(lo(), vec![at], Identity::coordinator(250), None)
        .await
        .unwrap();
    // The operator (255) sends from wherever it likes: here an ephemeral socket.
    let op_sock = UdpSocket::bind(lo()).await.unwrap();
    let mut op = SwarmCodec::new(
        Identity {
            system_id: 255,
            component_id: 190,
        },
        None,
    );
    rx.set_allowlist(
        SenderAllowlist::new()
            .fixed(2, u2.local_addr())
            // Unspecified IP: only the port must match.
            .fixed(
                250,
                format!("0.0.0.0:{}", coord.local_addr().port())
                    .parse()
                    .unwrap(),
            )
            .anywhere(255),
    );
    // The attacker speaks as UAV 2, the coordinator, and an unknown system 77.
    let attacker = UdpSocket::bind(lo()).await.unwrap();
    let mut as2 = SwarmCodec::new(Identity::uav(2), None);
    let mut as250 = SwarmCodec::new(Identity::coordinator(250), None);
    let mut as77 = SwarmCodec::new(Identity::uav(77), None);
    let forged = Vec3::new(9.0, 9.0, 9.0);
    let goal = |from: u8| SwarmMsg::Goal {
        uav_id: 1,
        from_system_id: from,
        time_boot_ms: 1,
        pos_enu_m: Vec3::new(1.0, 2.0, 3.0),
        vel_enu_mps: Vec3::zeros(),
    };
    for f in [
        as2.encode(&state(forged)),
        as2.encode(&SwarmMsg::Heartbeat {
            system_id: 2,
            active: false,
            holding: false,
        }),
        as250.encode(&goal(250)),
        as77.encode(&state(forged)),
    ] {
        attacker.send_to(&f, at).await.unwrap();
    }
    // A datagram holding a real frame of UAV 2 after a forged one, from the attacker: both
    // refused (the address is the datagram's), one drop.
    let two = [as2.encode(&state(forged)), as2.encode(&state(forged))].concat();
    attacker.send_to(&two, at).await.unwrap();
    // The real ones.
    u2.send(&state(Vec3::new(2.0, 0.0, 0.0))).await.unwrap();
    coord.send(&goal(250)).await.unwrap();
    op_sock.send_to(&op.encode(&goal(255)), at).await.unwrap();
    let mut got = Vec::new();
    timeout(T, async {
        while got.len() < 3 {
            let (h, m) = rx.recv_with_header().await.unwrap();
            if let SwarmMsg::State { pos_enu_m, .. } = m {
                assert_ne!(pos_enu_m, forged, "forged state accepted");
            }
            assert!(
                !matches!(m, SwarmMsg::Heartbeat { .. }),
                "forged heartbeat accepted"
            );
            got.push(h.system_id);
        }
    })
    .await
    .expect("the three real senders get through");
    got.sort();
    assert_eq!(got, vec![2, 250, 255]);
    // Loopback delivers one socket pair's datagrams in order, but the attacker's and the real
    // senders' may interleave: pump until the five attacker datagrams are counted.
    let s = timeout(T, async {
        loop {
            let s = rx.stats();
            if s.dropped(DropReason::SenderAddress) >= 5 {
                return s;
            }
            u2.send(&state(Vec3::new(2.0, 0.0, 0.0))).await.unwrap();
            let _ = rx.recv_with_header().await.unwrap();
        }
    })
    .await
    .expect("drops counted");
    assert_eq!(s.dropped(DropReason::SenderAddress), 5, "{s:?}");
    assert_eq!(s.dropped_total(), 5, "{s:?}");
}

#[tokio::test]
async fn a_flood_datagram_is_one_drop_and_good_frames_in_it_still_arrive() {
    let mut rx = UdpSwarm::bind(lo(), vec![], Identity::coordinator(250), Some(KEY))
        .await
        .unwrap();
    let at = rx.local_addr();
    let sock = UdpSocket::bind(lo()).await.unwrap();
    let mut tx = SwarmCodec::new(Identity::uav(3), Some(KEY));
    // 50 datagrams of 0xFD runs and junk (60 kB each), then one with junk + 3 good frames.
    for i in 0..50u32 {
        let d = if i % 2 == 0 {
            vec![0xFD; 60_000]
        } else {
            (0..60_000u32)
                .map(|k| (k.wrapping_mul(2_654_435_761) >> 24) as u8)
                .collect()
        };
        sock.send_to(&d, at).await.unwrap();
    }
    let mut mixed = vec![0x55; 100];
    for k in 0..3 {
        mixed.extend(tx.encode(&state(Vec3::new(k as f64, 0.0, 0.0))));
    }
    sock.send_to(&mixed, at).await.unwrap();
    for k in 0..3 {
        let m = timeout(T, rx.recv()).await.unwrap().unwrap();
        let SwarmMsg::State { pos_enu_m, .. } = m else {
            panic!("{m:?}")
        };
        assert_eq!(pos_enu_m.x, k as f64);
    }
    let s = rx.stats();
    // Loopback may drop datagrams when the socket buffer is full, never add any.
    assert!(s.dropped_total() <= 51 && s.dropped_total() >= 1, "{s:?}");
    assert_eq!(s.received, 3);
}
