//! Swarm traffic per daemon against the fleet's size, unicast against multicast: N UAV swarm
//! endpoints and the coordinator's, set up from a signed fleet file as the daemons and the
//! coordinator set theirs up (`swarm::fleet_udp`), each sending what its process sends (a UAV:
//! its state at `state_hz` and a heartbeat with its counters at `heartbeat_hz`; the coordinator:
//! a goal to every UAV at `goal_hz` through `send_addressed`, and its heartbeat and counters),
//! all over real loopback UDP, for a few seconds each. Printed per UAV (mean over the UAVs):
//! datagrams per second out and in as the protocol needs them (from the rates and the packed
//! goals) beside what was measured here, and bytes per second out and in as measured (UDP
//! payload; own echoes on a group not counted). Where measured falls short of needed, the one
//! host running every endpoint was the limit, not the protocol.
//!
//! `cargo bench --bench swarm_traffic -- [--n 8,32,120,249] [--secs 5] [--transport unicast,multicast]`

use aviary::fleet::{FleetConfig, TransportKind};
use aviary::geom::Vec3;
use aviary::sitl::{derive_fleet, set_loopback_transport, SitlAddrs};
use aviary::swarm::fleet_udp::{self, Member};
use aviary::swarm::{
    Counters, Identity, SwarmCodec, SwarmMsg, SwarmStatsSnapshot, SwarmTransport, UdpSwarm,
};
use aviary::world::scenario::Scenario;
use std::net::SocketAddr;
use std::path::Path;
use std::time::{Duration, Instant};
use tokio::time::MissedTickBehavior;
use tokio_util::sync::CancellationToken;

fn scenario(n: usize) -> Scenario {
    let text = format!(
        "duration_s = 10.0\ndt_s = 0.1\nseed = 1\n[swarm]\nn_uavs = {n}\nlaunch_center = [0.0, 0.0, 0.0]\n\
         launch_spacing_m = 3.0\n[barrier]\ncenter = [0.0, 0.0, 10.0]\nsize = [60.0, 60.0, 10.0]\n"
    );
    Scenario::parse(&text, Path::new("bench.toml")).expect("bench scenario")
}

async fn endpoints(n: usize, kind: TransportKind) -> (FleetConfig, Vec<UdpSwarm>, UdpSwarm) {
    let key = Some([0x42; 32]);
    let lo: SocketAddr = "127.0.0.1:0".parse().unwrap();
    let mut uavs = Vec::new();
    for id in 1..=n as u8 {
        uavs.push(
            UdpSwarm::bind(lo, vec![], Identity::uav(id), key)
                .await
                .unwrap(),
        );
    }
    let mut coord = UdpSwarm::bind(lo, vec![], Identity::coordinator(250), key)
        .await
        .unwrap();
    let addrs = SitlAddrs {
        autopilots: (0..n)
            .map(|i| format!("127.0.0.1:{}", 20000 + i).parse().unwrap())
            .collect(),
        coordinator: coord.local_addr(),
        daemons: uavs.iter().map(|u| u.local_addr()).collect(),
    };
    let mut fleet = derive_fleet(&scenario(n), &addrs, Some("42".repeat(32)));
    let port = std::net::UdpSocket::bind(lo)
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    set_loopback_transport(&mut fleet, kind, port);
    for (i, u) in uavs.iter_mut().enumerate() {
        fleet_udp::configure(u, &fleet, Member::Uav(i as u8 + 1)).unwrap();
    }
    fleet_udp::configure(&mut coord, &fleet, Member::Coordinator).unwrap();
    (fleet, uavs, coord)
}

/// Receives (and throws away) until `stop`, sending what `tick` says at `hz` and the
/// heartbeat and counters at `hb_hz`; returns the counters at the stop and the ticks run.
async fn run_endpoint(
    mut ep: UdpSwarm,
    hz: f64,
    hb_hz: f64,
    tick: impl Fn(u64) -> Vec<(SwarmMsg, SocketAddr)>,
    stop: CancellationToken,
) -> (SwarmStatsSnapshot, u64) {
    let me = ep.identity().system_id;
    let mut t = tokio::time::interval(Duration::from_secs_f64(1.0 / hz));
    t.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let mut hb = tokio::time::interval(Duration::from_secs_f64(1.0 / hb_hz));
    hb.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let mut k = 0;
    loop {
        tokio::select! {
            biased;
            _ = stop.cancelled() => return (ep.stats(), k),
            _ = t.tick() => {
                let msgs = tick(k);
                k += 1;
                if msgs.len() == 1 {
                    let _ = ep.send(&msgs[0].0).await;
                } else {
                    ep.send_addressed(&msgs).await;
                }
            }
            _ = hb.tick() => {
                let _ = ep.send(&SwarmMsg::Heartbeat { system_id: me, active: true, holding: false }).await;
                let _ = ep.send(&SwarmMsg::Counters { system_id: me, counters: Counters::default() }).await;
            }
            r = ep.recv() => { r.unwrap(); }
        }
    }
}

struct Row {
    out_dgram: f64,
    out_bytes: f64,
    in_dgram: f64,
    in_bytes: f64,
    need_out: f64,
    need_in: f64,
    need_coord: f64,
    coord_out_dgram: f64,
    coord_out_bytes: f64,
}

async fn measure(n: usize, kind: TransportKind, secs: f64) -> Row {
    let (fleet, uavs, coord) = endpoints(n, kind).await;
    let stop = CancellationToken::new();
    let (state_hz, goal_hz, hb_hz) = (
        fleet.rates.state_hz,
        fleet.rates.goal_hz,
        fleet.rates.heartbeat_hz,
    );
    let mut tasks = Vec::new();
    for (i, u) in uavs.into_iter().enumerate() {
        let id = i as u8 + 1;
        let to = u.local_addr();
        tasks.push(tokio::spawn(run_endpoint(
            u,
            state_hz,
            hb_hz,
            move |k| {
                vec![(
                    SwarmMsg::State {
                        uav_id: id,
                        time_boot_ms: k as u32 * 100,
                        pos_enu_m: Vec3::new(i as f64, k as f64 * 0.1, 10.0),
                        vel_enu_mps: Vec3::new(0.0, 1.0, 0.0),
                    },
                    to,
                )]
            },
            stop.clone(),
        )));
    }
    let addrs: Vec<(u8, SocketAddr)> = fleet.uav.iter().map(|u| (u.id, u.swarm_addr)).collect();
    let coord_task = tokio::spawn(run_endpoint(
        coord,
        goal_hz,
        hb_hz,
        move |k| {
            addrs
                .iter()
                .map(|&(id, to)| {
                    let msg = SwarmMsg::Goal {
                        uav_id: id,
                        from_system_id: 250,
                        time_boot_ms: k as u32 * 100,
                        pos_enu_m: Vec3::new(id as f64, k as f64 * 0.1, 10.0),
                        vel_enu_mps: Vec3::new(0.0, 1.0, 0.0),
                    };
                    (msg, to)
                })
                .collect()
        },
        stop.clone(),
    ));
    let t0 = Instant::now();
    tokio::time::sleep(Duration::from_secs_f64(secs)).await;
    stop.cancel();
    let wall = t0.elapsed().as_secs_f64();
    let mut sum = SwarmStatsSnapshot::default();
    for t in tasks {
        let (s, _) = t.await.unwrap();
        sum.sent += s.sent;
        sum.bytes_out += s.bytes_out;
        sum.datagrams_in += s.datagrams_in;
        sum.bytes_in += s.bytes_in;
    }
    let (c, _) = coord_task.await.unwrap();
    let per = |v: u64| v as f64 / n as f64 / wall;
    // What the protocol needs per UAV and second, on any network: out, a state and the two
    // heartbeat-rate messages once on a group, to each of the N peers (N - 1 UAVs and the
    // coordinator) on unicast; in, the same from each of the N - 1 other UAVs plus the
    // coordinator's datagrams (its goal to us on unicast; on a group all goals, packed).
    let per_uav = state_hz + 2.0 * hb_hz;
    let goal = SwarmMsg::Goal {
        uav_id: 1,
        from_system_id: 250,
        time_boot_ms: 1,
        pos_enu_m: Vec3::new(1.0, 2.0, 3.0),
        vel_enu_mps: Vec3::new(0.0, 1.0, 0.0),
    };
    let goal_len = SwarmCodec::new(Identity::coordinator(250), Some([0x42; 32]))
        .encode(&goal)
        .len();
    let per_datagram = (aviary::swarm::udp::MAX_BATCH_BYTES / goal_len).max(1);
    let (need_out, need_coord, coord_to_us) = match kind {
        TransportKind::Unicast => (
            per_uav * n as f64,
            goal_hz * n as f64 + 2.0 * hb_hz * n as f64,
            goal_hz + 2.0 * hb_hz,
        ),
        _ => {
            let c = goal_hz * n.div_ceil(per_datagram) as f64 + 2.0 * hb_hz;
            (per_uav, c, c)
        }
    };
    let need_in = per_uav * (n - 1) as f64 + coord_to_us;
    Row {
        out_dgram: per(sum.sent),
        out_bytes: per(sum.bytes_out),
        in_dgram: per(sum.datagrams_in),
        in_bytes: per(sum.bytes_in),
        need_out,
        need_in,
        need_coord,
        coord_out_dgram: c.sent as f64 / wall,
        coord_out_bytes: c.bytes_out as f64 / wall,
    }
}

fn arg<'a>(args: &'a [String], name: &str) -> Option<&'a str> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(String::as_str)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--help" || a == "-h") {
        println!(
            "swarm_traffic [--n 8,32,120,249] [--secs 5] [--transport unicast,multicast,broadcast]"
        );
        return;
    }
    let ns: Vec<usize> = arg(&args, "--n")
        .unwrap_or("8,32,120,249")
        .split(',')
        .map(|v| v.parse().expect("--n: sizes like 8,32"))
        .collect();
    let secs: f64 = arg(&args, "--secs").map_or(5.0, |v| v.parse().expect("--secs"));
    let kinds: Vec<TransportKind> = arg(&args, "--transport")
        .unwrap_or("unicast,multicast")
        .split(',')
        .map(|v| match v {
            "unicast" => TransportKind::Unicast,
            "multicast" => TransportKind::Multicast,
            "broadcast" => TransportKind::Broadcast,
            _ => panic!("--transport: unicast, multicast or broadcast"),
        })
        .collect();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    println!("Per UAV, datagrams/s as the protocol needs them (measured here); kB/s measured.");
    println!("| N | transport | out datagrams/s | out kB/s | in datagrams/s | in kB/s | coordinator out datagrams/s | coordinator out kB/s |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    for &n in &ns {
        assert!((1..=249).contains(&n), "--n: 1..=249 UAVs per network");
        for &kind in &kinds {
            let r = rt.block_on(measure(n, kind, secs));
            println!(
                "| {n} | {} | {:.0} ({:.0}) | {:.1} | {:.0} ({:.0}) | {:.1} | {:.0} ({:.0}) | {:.1} |",
                kind.as_str(),
                r.need_out,
                r.out_dgram,
                r.out_bytes / 1000.0,
                r.need_in,
                r.in_dgram,
                r.in_bytes / 1000.0,
                r.need_coord,
                r.coord_out_dgram,
                r.coord_out_bytes / 1000.0
            );
        }
    }
}
