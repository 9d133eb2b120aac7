//! Swarm traffic on a group over real loopback: four UAV swarm endpoints (set up by the fleet
//! file as the daemons set theirs up) and the real coordinator on a multicast group, and again
//! on loopback's broadcast address. Each UAV sends one datagram per state whatever the fleet's
//! size, hears every other UAV and its own goals, ignores its own datagrams looped back and the
//! other UAVs' goals (neither is a drop); the coordinator packs its goals; a signed fleet drops
//! junk, unsigned, wrong-key and replayed frames sent to the group, each counted once at every
//! endpoint. Every wait is bounded; no fixed sleeps.

#[path = "common/stack.rs"]
mod stack;

use aviary::fleet::{FleetConfig, TransportKind};
use aviary::geom::Vec3;
use aviary::sitl::{derive_fleet, set_loopback_transport, SitlAddrs};
use aviary::swarm::fleet_udp::{self, Member};
use aviary::swarm::{
    DropReason, GroupTap, Identity, SwarmCodec, SwarmMsg, SwarmStatsSnapshot, SwarmTransport,
    UdpSwarm,
};
use aviary::world::scenario::Scenario;
use std::collections::BTreeSet;
use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::time::timeout;
use tokio_util::sync::CancellationToken;

const N: usize = 4;
const KEY_HEX: &str = "5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a";
const LONG: Duration = Duration::from_secs(60);

/// What one UAV endpoint saw.
#[derive(Debug, Default)]
struct Seen {
    states_from: BTreeSet<u8>,
    goals_for_me: u64,
    /// Goals for another UAV, or anything in our own name, handed out by the transport (must
    /// stay 0).
    wrong: Vec<String>,
    coordinator_heartbeats: u64,
    /// Messages this endpoint sent (each one `send`).
    sent_msgs: u64,
}

fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Binds the UAV endpoints on port 0, writes the fleet with their addresses, and sets each up
/// from it (the daemons' [`fleet_udp`] path): each with its own group socket, or (`hosted`)
/// all hearing the group through one tap, as daemons hosted in one process do; the tap is
/// returned, to be run.
async fn fleet_and_endpoints(
    kind: TransportKind,
    hosted: bool,
) -> (FleetConfig, Vec<UdpSwarm>, Option<GroupTap>) {
    let key = Some([0x5a; 32]);
    let mut eps = Vec::new();
    for id in 1..=N as u8 {
        let lo: SocketAddr = "127.0.0.1:0".parse().unwrap();
        eps.push(
            UdpSwarm::bind(lo, vec![], Identity::uav(id), key)
                .await
                .unwrap(),
        );
    }
    // The stack rig's scenario, with a UAV more and the barrier's clock running at once.
    let text = stack::SCENARIO
        .replace("n_uavs = 3", &format!("n_uavs = {N}"))
        .replace("start_s = 8.0", "start_s = 0.0");
    assert!(text.contains("n_uavs = 4") && text.contains("start_s = 0.0"));
    let scn = Scenario::parse(&text, Path::new("group.toml")).unwrap();
    let addrs = SitlAddrs {
        autopilots: (0..N)
            .map(|i| format!("127.0.0.1:{}", 14540 + i).parse().unwrap())
            .collect(),
        coordinator: format!("127.0.0.1:{}", free_port()).parse().unwrap(),
        daemons: eps.iter().map(|e| e.local_addr()).collect(),
    };
    let mut fleet = derive_fleet(&scn, &addrs, Some(KEY_HEX.into()));
    set_loopback_transport(&mut fleet, kind, free_port());
    // What a fleet file with these keys loads as (validation included).
    let fleet = FleetConfig::parse(&fleet.to_toml(), Path::new("fleet.toml")).unwrap();
    let tap = hosted.then(|| {
        fleet_udp::open_tap(&fleet, eps[0].local_addr(), 1.0)
            .unwrap()
            .expect("a group fleet")
    });
    for (i, ep) in eps.iter_mut().enumerate() {
        fleet_udp::configure_hosted(ep, &fleet, Member::Uav(i as u8 + 1), tap.as_ref()).unwrap();
    }
    (fleet, eps, tap)
}

/// A UAV's swarm side: a state and an ACTIVE heartbeat every 50 ms, everything received noted.
async fn uav(
    mut ep: UdpSwarm,
    id: u8,
    seen: Arc<Mutex<Seen>>,
    stop: CancellationToken,
) -> SwarmStatsSnapshot {
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    loop {
        tokio::select! {
            biased;
            _ = stop.cancelled() => return ep.stats(),
            _ = tick.tick() => {
                let p = Vec3::new(0.0, 3.0 * id as f64 - 7.5, 4.0);
                ep.send(&SwarmMsg::State { uav_id: id, time_boot_ms: 0, pos_enu_m: p, vel_enu_mps: Vec3::zeros() }).await.unwrap();
                ep.send(&SwarmMsg::Heartbeat { system_id: id, active: true, holding: false }).await.unwrap();
                seen.lock().unwrap().sent_msgs += 2;
            }
            r = ep.recv_with_header() => {
                let (h, m) = r.unwrap();
                let mut s = seen.lock().unwrap();
                if h.system_id == id {
                    s.wrong.push(format!("in our own name: {m:?}"));
                }
                match m {
                    SwarmMsg::State { uav_id, .. } => { s.states_from.insert(uav_id); }
                    SwarmMsg::Goal { uav_id, from_system_id: 250, .. } if uav_id == id => s.goals_for_me += 1,
                    SwarmMsg::Goal { .. } => s.wrong.push(format!("not our goal: {m:?}")),
                    SwarmMsg::Heartbeat { system_id: 250, .. } => s.coordinator_heartbeats += 1,
                    _ => {}
                }
            }
        }
    }
}

/// Sends to the group what an attacker on the network would: junk, an unsigned state, one
/// signed with another key and a replay of a datagram UAV 2 sent (captured off the group).
/// Returns how many datagrams it sent.
async fn attack(group: SocketAddr, uav2: SocketAddr, kind: TransportKind) -> u64 {
    let SocketAddr::V4(g) = group else { panic!() };
    let listen = socket2::Socket::new(socket2::Domain::IPV4, socket2::Type::DGRAM, None).unwrap();
    listen.set_reuse_address(true).unwrap();
    listen.bind(&SocketAddr::V4(g).into()).unwrap();
    if kind == TransportKind::Multicast {
        listen
            .join_multicast_v4(g.ip(), &Ipv4Addr::LOCALHOST)
            .unwrap();
    }
    let listen: UdpSocket = listen.into();
    let captured = tokio::task::spawn_blocking(move || {
        listen
            .set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        let mut buf = [0u8; 2048];
        let t0 = std::time::Instant::now();
        while t0.elapsed() < LONG {
            if let Ok((n, from)) = listen.recv_from(&mut buf) {
                if from == uav2 {
                    return buf[..n].to_vec();
                }
            }
        }
        panic!("no datagram of UAV 2 on the group");
    })
    .await
    .unwrap();
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_broadcast(true).unwrap();
    let state = SwarmMsg::State {
        uav_id: 3,
        time_boot_ms: 0,
        pos_enu_m: Vec3::new(9.0, 9.0, 9.0),
        vel_enu_mps: Vec3::zeros(),
    };
    let unsigned = SwarmCodec::new(Identity::uav(3), None).encode(&state);
    let forged = SwarmCodec::new(Identity::uav(3), Some([7; 32])).encode(&state);
    let datagrams: [&[u8]; 4] = [&[0xFD, 1, 2, 3], &unsigned, &forged, &captured];
    for d in datagrams {
        sock.send_to(d, group).unwrap();
    }
    datagrams.len() as u64
}

async fn until(what: &str, mut f: impl FnMut() -> bool) {
    let r = timeout(LONG, async {
        let mut tick = tokio::time::interval(Duration::from_millis(10));
        while !f() {
            tick.tick().await;
        }
    })
    .await;
    assert!(r.is_ok(), "timed out waiting for: {what}");
}

async fn fly_on_a_group(kind: TransportKind, hosted: bool) {
    let (fleet, eps, tap) = fleet_and_endpoints(kind, hosted).await;
    let tap_stop = CancellationToken::new();
    let tap = tap.map(|t| tokio::spawn(t.run(tap_stop.clone())));
    let group = fleet.swarm.group_addr.unwrap();
    let uav2 = eps[1].local_addr();
    let stats: Vec<_> = eps.iter().map(|e| e.stats_handle()).collect();
    let stop = CancellationToken::new();
    let seen: Vec<Arc<Mutex<Seen>>> = (0..N).map(|_| Arc::default()).collect();
    let uavs: Vec<_> = eps
        .into_iter()
        .enumerate()
        .map(|(i, ep)| tokio::spawn(uav(ep, i as u8 + 1, seen[i].clone(), stop.clone())))
        .collect();
    let coord_stop = CancellationToken::new();
    let coordinator = tokio::spawn(aviary::coordinator::run::run(
        fleet.clone(),
        aviary::coordinator::run::RunOptions::default(),
        coord_stop.clone(),
    ));

    until(
        "every UAV hears the others, the coordinator and 20 goals of its own",
        || {
            seen.iter().enumerate().all(|(i, s)| {
                let s = s.lock().unwrap();
                let others: BTreeSet<u8> = (1..=N as u8).filter(|&j| j != i as u8 + 1).collect();
                s.states_from == others && s.goals_for_me >= 20 && s.coordinator_heartbeats >= 1
            })
        },
    )
    .await;
    let forged = attack(group, uav2, kind).await;
    until("every UAV counted each forged datagram", || {
        stats.iter().all(|s| s.snapshot().dropped_total() >= forged)
    })
    .await;
    stop.cancel();
    coord_stop.cancel();
    let report = timeout(LONG, coordinator).await.unwrap().unwrap().unwrap();
    for (i, h) in uavs.into_iter().enumerate() {
        let st = timeout(LONG, h).await.unwrap().unwrap();
        let s = seen[i].lock().unwrap();
        let id = i + 1;
        eprintln!("{kind:?} uav {id}: {st:?}; sent {} messages", s.sent_msgs);
        assert!(s.wrong.is_empty(), "uav {id}: {:?}", s.wrong);
        // O(1): one datagram per message, with 3 peers as with 249.
        assert_eq!(st.sent, s.sent_msgs, "uav {id}: one datagram per message");
        assert_eq!(st.send_errors, 0);
        // Every own datagram comes back once and is ignored, not dropped (the last ones may
        // still have been queued at the stop).
        assert!(
            st.own_echoes <= st.sent && st.own_echoes + 2 >= st.sent,
            "uav {id}: {st:?}"
        );
        assert!(st.others_goals > 0, "uav {id} heard the others' goals");
        assert_eq!(
            st.dropped_total(),
            forged,
            "uav {id}: {}",
            st.dropped_by_reason()
        );
        assert_eq!(st.dropped(DropReason::Malformed), 1);
        assert_eq!(st.dropped(DropReason::Unsigned), 1);
        assert_eq!(st.dropped(DropReason::BadSignature), 1);
        // The replay: a replay to those who had UAV 2's frame, a frame in its own name from
        // another address to UAV 2 on its own socket; through a tap (which checked UAV 2's
        // own frame for the others) a replay to UAV 2 too.
        let want = if id == 2 && !hosted {
            DropReason::SenderAddress
        } else {
            DropReason::Replay
        };
        assert_eq!(st.dropped(want), 1, "uav {id}: {}", st.dropped_by_reason());
        assert_eq!(st.overruns, 0, "uav {id}");
    }
    if let Some(tap) = tap {
        tap_stop.cancel();
        let read = timeout(LONG, tap).await.unwrap().unwrap().unwrap();
        // Once per datagram on the group for all four endpoints: what each of them took in
        // (its own echoes included) came through the one socket.
        let per_endpoint: Vec<u64> = stats
            .iter()
            .map(|s| {
                let s = s.snapshot();
                s.datagrams_in + s.own_echoes
            })
            .collect();
        eprintln!("{kind:?} tap read {read} datagrams; endpoints took {per_endpoint:?}");
        assert!(
            per_endpoint.iter().all(|&n| n <= read && n > 0),
            "{per_endpoint:?} of {read}"
        );
    }
    let cs = report.stats;
    eprintln!(
        "{kind:?} coordinator: {cs:?}; goals sent {}",
        report.goals_sent
    );
    assert_eq!(cs.dropped_total(), forged, "{}", cs.dropped_by_reason());
    assert_eq!(cs.dropped(DropReason::Replay), 1);
    assert!(cs.own_echoes > 0 && cs.own_echoes <= cs.sent);
    // Four goals a tick in one datagram: far fewer datagrams than goals (heartbeats included).
    assert!(
        report.goals_sent >= 20 * N as u64 && cs.sent * 2 < report.goals_sent,
        "{} datagrams for {} goals",
        cs.sent,
        report.goals_sent
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn four_uavs_and_the_coordinator_on_a_loopback_multicast_group() {
    fly_on_a_group(TransportKind::Multicast, false).await;
}

/// The same four UAVs hosted in one process: they hear the group through one tap, and each
/// sees, accepts, ignores and drops exactly what it did with a group socket of its own.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn four_hosted_uavs_hear_a_multicast_group_through_one_tap() {
    fly_on_a_group(TransportKind::Multicast, true).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn four_uavs_and_the_coordinator_on_loopback_broadcast() {
    fly_on_a_group(TransportKind::Broadcast, false).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn four_hosted_uavs_hear_loopback_broadcast_through_one_tap() {
    fly_on_a_group(TransportKind::Broadcast, true).await;
}

/// An unsigned fleet on a group: the allowlist holds as on unicast (each member sends from its
/// own address), so a state in UAV 3's name from another address is dropped and UAV 3's own
/// is taken.
#[tokio::test]
async fn an_unsigned_group_accepts_members_only_from_their_addresses() {
    let (mut fleet, eps, _) = fleet_and_endpoints(TransportKind::Multicast, false).await;
    fleet.fleet.signing_key_hex = None;
    fleet.fleet.sign_autopilot_links = false;
    let mut rx = fleet_udp::bind(&fleet, Member::Coordinator).await.unwrap();
    // UAV 3's endpoint again, unsigned, on its fleet address.
    let addr3 = eps[2].local_addr();
    drop(eps);
    let mut u3 = UdpSwarm::bind(addr3, vec![], Identity::uav(3), None)
        .await
        .unwrap();
    fleet_udp::configure(&mut u3, &fleet, Member::Uav(3)).unwrap();
    let group = fleet.swarm.group_addr.unwrap();
    let state = |p: Vec3| SwarmMsg::State {
        uav_id: 3,
        time_boot_ms: 0,
        pos_enu_m: p,
        vel_enu_mps: Vec3::zeros(),
    };
    let spoof = UdpSocket::bind("127.0.0.1:0").unwrap();
    let forged = SwarmCodec::new(Identity::uav(3), None).encode(&state(Vec3::new(9.0, 9.0, 9.0)));
    spoof.send_to(&forged, group).unwrap();
    u3.send(&state(Vec3::new(1.0, 2.0, 3.0))).await.unwrap();
    let got = timeout(LONG, async {
        loop {
            let (h, m) = rx.recv_with_header().await.unwrap();
            if h.system_id == 3 {
                return m;
            }
        }
    })
    .await
    .expect("UAV 3's own state");
    assert!(
        matches!(got, SwarmMsg::State { pos_enu_m, .. } if pos_enu_m == Vec3::new(1.0, 2.0, 3.0))
    );
    let st = rx.stats();
    assert_eq!(
        st.dropped(DropReason::SenderAddress),
        1,
        "{}",
        st.dropped_by_reason()
    );
    assert_eq!(st.dropped_total(), 1);
}
