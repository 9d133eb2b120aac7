//! Failsafes of the whole stack in-process: sitl_mock (PX4, time scale 5), three `aviary uav`
//! daemons and the coordinator over real loopback UDP, one CancellationToken per process so a
//! test can kill one and start another. Checked on the mock's ground truth: the coordinator
//! killed and restarted, one daemon killed, 20 % loss on the swarm traffic, an autopilot link
//! outage. Every wait is a condition with a generous timeout; no fixed sleeps.
//!
//! The r_s check covers each test's window (from the formation flying with the barrier to the
//! end) and, at shutdown, the whole flight, take-off and initial deployment included. (Which
//! generator each UAV got used to depend on the order their first States reached the
//! coordinator: the first one's was deployed alone, to the barrier's centre. Neighbours then
//! swapped sides while climbing, closing at ~3.8 m/s, and came to 0.15-0.67 m (0.94 m under 20 %
//! loss). Now the coordinator sends no goal before the barrier starts and deploys every
//! generator from its UAV's position then; the whole-flight minimum is the 3 m launch spacing.)

use aviary::clock::ScaledClock;
use aviary::fleet::FleetConfig;
use aviary::geom::Vec3;
use aviary::sitl::{derive_fleet, SitlAddrs};
use aviary::swarm::{Identity, SwarmMsg, SwarmTransport, TransportError, UdpSwarm};
use aviary::world::scenario::Scenario;
use mavlink::dialects::ardupilotmega::*;
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sitl_mock::{AutopilotKind, Fleet, FleetConfig as SitlConfig, FleetHandle, Spawn, StreamRates};
use std::net::SocketAddr;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::net::UdpSocket;
use tokio::task::JoinHandle;
use tokio::time::{timeout, Instant};
use tokio_util::sync::CancellationToken;

const SCALE: f64 = 5.0;
const N: usize = 3;
/// A generous bound on any single wait (wall time) for a loaded 2-core CI machine.
const LONG: Duration = Duration::from_secs(60);

/// One stack at a time: each is a dozen busy tasks on a 2-core machine.
static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// Three UAVs in a 6 m x 12 m planar barrier at 4 m that waits 8 s, then moves at 0.5 m/s in +x.
/// Its CVT puts them in three strips about 4 m apart across the track.
const SCENARIO: &str = r#"
duration_s = 60.0
dt_s = 0.1
seed = 1

[swarm]
n_uavs = 3
launch_center = [0.0, 0.0, 0.0]
launch_spacing_m = 2.0

[barrier]
center = [0.0, 0.0, 4.0]
size = [6.0, 12.0, 0.0]
velocity = [0.5, 0.0, 0.0]
start_s = 8.0

[control]
avoidance = "off"

[formation]
initial_iters = 100

[lloyd]
samples_per_iter = 1000
"#;

/// The last goal a daemon's transport delivered: (wall time received, position, velocity).
type GoalTap = Arc<Mutex<Option<(Instant, Vec3, Vec3)>>>;

/// A test transport: drops a share of sends and of receives (seeded), and records the last goal
/// it delivered for its UAV.
struct Lossy<T: SwarmTransport> {
    inner: T,
    loss: f64,
    rng: StdRng,
    uav_id: u8,
    tap: GoalTap,
}

impl<T: SwarmTransport> SwarmTransport for Lossy<T> {
    async fn send(&mut self, msg: &SwarmMsg) -> Result<(), TransportError> {
        if self.loss > 0.0 && self.rng.random::<f64>() < self.loss {
            return Ok(());
        }
        self.inner.send(msg).await
    }
    async fn recv(&mut self) -> Result<SwarmMsg, TransportError> {
        loop {
            // The inner recv is cancel-safe; nothing is held across it.
            let m = self.inner.recv().await?;
            if self.loss > 0.0 && self.rng.random::<f64>() < self.loss {
                continue;
            }
            if let SwarmMsg::Goal {
                uav_id,
                pos_enu_m,
                vel_enu_mps,
                ..
            } = m
            {
                if uav_id == self.uav_id {
                    *self.tap.lock().unwrap() = Some((Instant::now(), pos_enu_m, vel_enu_mps));
                }
            }
            return Ok(m);
        }
    }
}

/// Every log line of the stack (INFO and up), for the tests that check what a daemon said.
static LOGS: Mutex<Vec<u8>> = Mutex::new(Vec::new());

struct LogWriter;
impl std::io::Write for LogWriter {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        LOGS.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn capture_logs() {
    let _ = tracing_subscriber::fmt()
        .with_writer(|| LogWriter)
        .with_ansi(false)
        .with_max_level(tracing::Level::INFO)
        .try_init();
    LOGS.lock().unwrap().clear();
}

/// Log lines containing every one of `parts`.
fn log_lines(parts: &[&str]) -> Vec<String> {
    String::from_utf8_lossy(&LOGS.lock().unwrap())
        .lines()
        .filter(|l| parts.iter().all(|p| l.contains(p)))
        .map(str::to_string)
        .collect()
}

type Task<T> = (CancellationToken, JoinHandle<T>);

struct Stack {
    sitl: FleetHandle,
    fleet: FleetConfig,
    daemons: Vec<Option<Task<Result<(), aviary::uav::run::RunError>>>>,
    taps: Vec<GoalTap>,
    coord: Option<
        Task<Result<aviary::coordinator::run::RunReport, aviary::coordinator::run::RunError>>,
    >,
    /// Smallest distance between any two vehicles (ground truth) since the last
    /// [`Stack::reset_min`], and when (sim s).
    min_pair: Arc<Mutex<(f64, f64)>>,
    /// The same over the whole flight, take-off and initial deployment included.
    min_whole: Arc<Mutex<(f64, f64)>>,
    monitor: CancellationToken,
    _one: tokio::sync::MutexGuard<'static, ()>,
}

struct Opts {
    loss: f64,
    outage: Option<(u8, f64, f64)>,
    com_of_loss_t: Option<f32>,
    /// Overrides the barrier's start_s (the scenario's 8 s).
    barrier_start_s: Option<f64>,
}

const CLEAN: Opts = Opts {
    loss: 0.0,
    outage: None,
    com_of_loss_t: None,
    barrier_start_s: None,
};

impl Stack {
    async fn start(o: Opts) -> Stack {
        let one = ONE_AT_A_TIME.lock().await;
        capture_logs();
        let scn = Scenario::parse(SCENARIO, Path::new("failsafes.toml")).expect("scenario");
        let spawn: Vec<[f64; 3]> = (0..N).map(|i| [0.0, -3.0 + 3.0 * i as f64, 0.0]).collect();
        let sitl = Fleet::start(SitlConfig {
            vehicles: N,
            autopilot: AutopilotKind::Px4,
            base_port: 0,
            time_scale: SCALE,
            physics_hz: 100.0,
            spawn: Spawn::Explicit(spawn),
            rates: StreamRates {
                position_hz: 20.0,
                attitude_hz: 1.0,
                ..StreamRates::default()
            },
            vehicle_outages: o
                .outage
                .map(|(id, s, e)| {
                    vec![(
                        id,
                        sitl_mock::Window {
                            start_s: s,
                            end_s: e,
                        },
                    )]
                })
                .unwrap_or_default(),
            ..SitlConfig::default()
        })
        .await
        .expect("sitl_mock");
        if let Some(v) = o.com_of_loss_t {
            for id in 1..=N as u8 {
                set_param(sitl.addr(id).unwrap(), id, "COM_OF_LOSS_T", v).await;
            }
        }
        // Bind first, then write the fleet file with the bound addresses.
        let mut swarms = Vec::new();
        for id in 1..=N as u8 {
            swarms.push(
                UdpSwarm::bind(
                    "127.0.0.1:0".parse().unwrap(),
                    vec![],
                    Identity::uav(id),
                    None,
                )
                .await
                .unwrap(),
            );
        }
        // The coordinator binds its own socket (and must get the same address on restart).
        let coordinator = std::net::UdpSocket::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap();
        let addrs = SitlAddrs {
            autopilots: (1..=N as u8).map(|id| sitl.addr(id).unwrap()).collect(),
            coordinator,
            daemons: swarms.iter().map(|s| s.local_addr()).collect(),
        };
        let mut fleet = derive_fleet(&scn, &addrs, None);
        fleet.rates.control_hz = 20.0;
        fleet.rates.telemetry_hz = 20.0;
        fleet.rates.state_hz = 10.0;
        fleet.rates.goal_hz = 10.0;
        if let Some(t) = o.barrier_start_s {
            fleet.barrier.start_s = t;
        }
        let mut stack = Stack {
            sitl,
            fleet,
            daemons: Vec::new(),
            taps: Vec::new(),
            coord: None,
            min_pair: Arc::new(Mutex::new((f64::INFINITY, 0.0))),
            min_whole: Arc::new(Mutex::new((f64::INFINITY, 0.0))),
            monitor: CancellationToken::new(),
            _one: one,
        };
        for (i, mut sw) in swarms.into_iter().enumerate() {
            let id = (i + 1) as u8;
            let mut peers: Vec<SocketAddr> = addrs
                .daemons
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, a)| *a)
                .collect();
            peers.push(coordinator);
            sw.set_peers(peers);
            let tap = GoalTap::default();
            stack.taps.push(tap.clone());
            let t = Lossy {
                inner: sw,
                loss: o.loss,
                rng: StdRng::seed_from_u64(1000 + id as u64),
                uav_id: id,
                tap,
            };
            let cancel = CancellationToken::new();
            let (c, f) = (cancel.clone(), stack.fleet.clone());
            let h = tokio::spawn(async move {
                aviary::uav::run::run(&f, id, ScaledClock::new(SCALE), t, c).await
            });
            stack.daemons.push(Some((cancel, h)));
        }
        stack.start_coordinator().await;
        stack.spawn_monitor();
        stack
    }

    async fn start_coordinator(&mut self) {
        assert!(self.coord.is_none());
        let cancel = CancellationToken::new();
        let (tx, rx) = tokio::sync::oneshot::channel();
        let opts = aviary::coordinator::run::RunOptions {
            time_scale: SCALE,
            goals_csv: None,
            seed: 1,
            on_bound: Some(tx),
            tlog: None,
            swarm_faults: None,
        };
        let h = tokio::spawn(aviary::coordinator::run::run(
            self.fleet.clone(),
            opts,
            cancel.clone(),
        ));
        let bound = timeout(LONG, rx)
            .await
            .expect("coordinator binds")
            .expect("coordinator bound");
        assert_eq!(bound, self.fleet.swarm.coordinator_addr);
        self.coord = Some((cancel, h));
    }

    async fn stop_coordinator(&mut self) -> aviary::coordinator::run::RunReport {
        let (c, h) = self.coord.take().expect("coordinator running");
        c.cancel();
        timeout(LONG, h)
            .await
            .expect("coordinator stops")
            .unwrap()
            .expect("coordinator result")
    }

    async fn stop_daemon(&mut self, id: u8) {
        let (c, h) = self.daemons[id as usize - 1]
            .take()
            .expect("daemon running");
        c.cancel();
        timeout(LONG, h)
            .await
            .expect("daemon stops")
            .unwrap()
            .expect("daemon result");
    }

    fn spawn_monitor(&self) {
        let vehicles: Vec<_> = self.sitl.vehicles().to_vec();
        let min = self.min_pair.clone();
        let whole = self.min_whole.clone();
        let stop = self.monitor.clone();
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_millis(10));
            while !stop.is_cancelled() {
                tick.tick().await;
                let t: Vec<_> = vehicles.iter().map(|v| v.truth()).collect();
                let mut m = min.lock().unwrap();
                let mut w = whole.lock().unwrap();
                for i in 0..t.len() {
                    for j in i + 1..t.len() {
                        let d = (Vec3::from(t[i].pos) - Vec3::from(t[j].pos)).norm();
                        if d < m.0 {
                            *m = (d, t[i].t);
                        }
                        if d < w.0 {
                            *w = (d, t[i].t);
                        }
                    }
                }
            }
        });
    }

    fn pos(&self, id: u8) -> Vec3 {
        Vec3::from(self.sitl.truth(id).unwrap().pos)
    }
    fn vel(&self, id: u8) -> Vec3 {
        Vec3::from(self.sitl.truth(id).unwrap().vel)
    }
    fn r_s(&self) -> f64 {
        self.fleet.control.safety_range_m
    }
    fn min_pair(&self) -> (f64, f64) {
        *self.min_pair.lock().unwrap()
    }
    /// Starts the checked window: from here on every pair must stay beyond r_s.
    fn reset_min(&self) {
        *self.min_pair.lock().unwrap() = (f64::INFINITY, self.sitl.sim_time());
    }
    /// The whole flight's minimum (asserted at shutdown: see the module doc).
    fn min_whole(&self) -> (f64, f64) {
        *self.min_whole.lock().unwrap()
    }

    /// UAV `id`'s last received goal, extrapolated to now as the daemon does.
    fn goal(&self, id: u8) -> Option<(Vec3, f64)> {
        let g = *self.taps[id as usize - 1].lock().unwrap();
        g.map(|(at, p, v)| {
            let age = at.elapsed().as_secs_f64() * SCALE;
            (p + v * age, age)
        })
    }
    /// Distance of UAV `id` to its (fresh) goal.
    fn goal_err(&self, id: u8) -> f64 {
        match self.goal(id) {
            Some((g, age)) if age < 1.0 => (self.pos(id) - g).norm(),
            _ => f64::INFINITY,
        }
    }

    async fn sim_wait(&self, d_s: f64) {
        let t0 = self.sitl.sim_time();
        until(LONG, &format!("{d_s} s of simulated time"), || {
            self.sitl.sim_time() >= t0 + d_s
        })
        .await;
    }

    /// Waits until every UAV flies in formation: at the barrier speed, within 0.5 m of its goal.
    async fn formation_flying(&self, ids: &[u8]) {
        let v = Vec3::from(self.fleet.barrier.velocity);
        let ok = |id: u8| {
            let gv = self.taps[id as usize - 1].lock().unwrap().map(|g| g.2);
            gv.is_some_and(|gv| (gv - v).norm() < 1e-6)
                && self.goal_err(id) < 0.5
                && (self.vel(id) - v).norm() < 0.2
        };
        let r = timeout(LONG, async {
            let mut tick = tokio::time::interval(Duration::from_millis(10));
            while !ids.iter().all(|&id| ok(id)) {
                tick.tick().await;
            }
        })
        .await;
        if r.is_err() {
            let state: Vec<String> = ids
                .iter()
                .map(|&id| {
                    format!(
                        "uav {id}: at {:.2?} v {:.2?} goal {:.2?}",
                        self.pos(id).as_slice(),
                        self.vel(id).as_slice(),
                        self.goal(id).map(|(g, age)| (g.as_slice().to_vec(), age))
                    )
                })
                .collect();
            panic!(
                "timed out waiting for: formation flying with the barrier (sim {:.1} s)\n{}",
                self.sitl.sim_time(),
                state.join("\n")
            );
        }
    }

    /// Asserts r_s over the whole flight, then stops everything.
    async fn shutdown(mut self) {
        let (w, t) = self.min_whole();
        eprintln!("whole flight (take-off and initial deployment included): min pair {w:.3} m at sim {t:.1} s");
        assert!(
            w >= self.r_s(),
            "whole flight: min pair {w:.3} m < r_s at sim {t:.1} s"
        );
        if self.coord.is_some() {
            self.stop_coordinator().await;
        }
        for id in 1..=N as u8 {
            if self.daemons[id as usize - 1].is_some() {
                self.stop_daemon(id).await;
            }
        }
        self.monitor.cancel();
        let Stack { sitl, .. } = self;
        sitl.shutdown().await;
    }
}

/// Polls `f` every 10 ms of wall time until it is true; panics with `what` after `d`.
async fn until(d: Duration, what: &str, mut f: impl FnMut() -> bool) {
    let r = timeout(d, async {
        let mut tick = tokio::time::interval(Duration::from_millis(10));
        loop {
            tick.tick().await;
            if f() {
                return;
            }
        }
    })
    .await;
    assert!(r.is_ok(), "timed out waiting for: {what}");
}

fn gcs_frame(msg: &MavMessage) -> Vec<u8> {
    let mut buf = Vec::new();
    let hdr = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    mavlink::write_v2_msg_signed(&mut buf, hdr, msg, None).unwrap();
    buf
}

/// Sets a REAL32 parameter of vehicle `id` and waits for its PARAM_VALUE echo.
async fn set_param(to: SocketAddr, id: u8, name: &str, value: f32) {
    let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let r = timeout(LONG, async {
        let mut buf = vec![0u8; 65536];
        loop {
            let msg = MavMessage::PARAM_SET(PARAM_SET_DATA {
                param_value: value,
                target_system: id,
                target_component: 1,
                param_id: name.into(),
                param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
            });
            sock.send_to(&gcs_frame(&msg), to).await.unwrap();
            let deadline = Instant::now() + Duration::from_millis(300);
            while let Ok(Ok((n, _))) =
                tokio::time::timeout_at(deadline, sock.recv_from(&mut buf)).await
            {
                let mut r = MavlinkReader::new(&buf[..n]);
                while let Ok((_, m)) = r.read_message_signed::<MavMessage>(MavlinkVersion::V2, None)
                {
                    if let MavMessage::PARAM_VALUE(p) = m {
                        if p.param_id.to_str() == Ok(name) && p.param_value == value {
                            return;
                        }
                    }
                }
            }
        }
    })
    .await;
    assert!(r.is_ok(), "parameter {name} not set");
}

/// Waits for a HEARTBEAT of vehicle `id` (as a GCS) with `pred`; returns it.
async fn wait_heartbeat(
    to: SocketAddr,
    id: u8,
    what: &str,
    pred: impl Fn(&HEARTBEAT_DATA) -> bool,
) -> HEARTBEAT_DATA {
    let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let hb = gcs_frame(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        mavlink_version: 3,
        ..Default::default()
    }));
    let r = timeout(LONG, async {
        let mut buf = vec![0u8; 65536];
        let mut last_ping = Instant::now() - Duration::from_secs(1);
        loop {
            if last_ping.elapsed() > Duration::from_millis(200) {
                sock.send_to(&hb, to).await.unwrap();
                last_ping = Instant::now();
            }
            let Ok(Ok((n, _))) =
                timeout(Duration::from_millis(100), sock.recv_from(&mut buf)).await
            else {
                continue;
            };
            let mut r = MavlinkReader::new(&buf[..n]);
            while let Ok((h, m)) = r.read_message_signed::<MavMessage>(MavlinkVersion::V2, None) {
                if let MavMessage::HEARTBEAT(hb) = m {
                    if h.system_id == u32::from(id) && pred(&hb) {
                        return hb;
                    }
                }
            }
        }
    })
    .await;
    r.unwrap_or_else(|_| panic!("timed out waiting for heartbeat: {what}"))
}

fn armed(hb: &HEARTBEAT_DATA) -> bool {
    hb.base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
}

const PX4_OFFBOARD: u32 = 6 << 16;
const PX4_LOITER: u32 = (4 << 16) | (3 << 24);

/// 1. The coordinator is killed mid-flight: the daemons fly on along the extrapolated goals, then
/// hold (goal_hold_after_s) apart; a new coordinator on the same address sends goals again and
/// the formation moves with the barrier again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn coordinator_killed_and_restarted() {
    let mut s = Stack::start(CLEAN).await;
    let all: [u8; 3] = [1, 2, 3];
    s.formation_flying(&all).await;
    s.reset_min();
    until(LONG, "a stretch of flight with the barrier", || {
        all.iter().all(|&i| s.pos(i).x > 1.5)
    })
    .await;
    let x_kill: Vec<f64> = all.iter().map(|&i| s.pos(i).x).collect();
    let report = s.stop_coordinator().await;
    assert!(report.goals_sent > 0);
    let t_kill = s.sitl.sim_time();
    eprintln!("coordinator killed at sim {t_kill:.1} s, x {x_kill:.2?}");
    let hold_after = s.fleet.timeouts.goal_hold_after_s;
    // Extrapolation: they keep moving with the barrier for a while.
    until(LONG, "flies on along the extrapolated goals", || {
        all.iter()
            .zip(&x_kill)
            .all(|(&i, x0)| s.pos(i).x > x0 + 0.5 * 0.5 * hold_after)
    })
    .await;
    // Then hold: every vehicle comes to rest and stays.
    until(LONG, "holds after goal_hold_after_s", || {
        s.sitl.sim_time() > t_kill + hold_after && all.iter().all(|&i| s.vel(i).norm() < 0.05)
    })
    .await;
    let t_rest = s.sitl.sim_time();
    assert!(
        t_rest - t_kill > hold_after - 0.5,
        "held only after the goals are {hold_after} s old ({} s)",
        t_rest - t_kill
    );
    let rest: Vec<Vec3> = all.iter().map(|&i| s.pos(i)).collect();
    s.sim_wait(3.0).await;
    for (&i, p) in all.iter().zip(&rest) {
        assert!(
            (s.pos(i) - p).norm() < 0.3,
            "uav {i} holds: {} vs {p}",
            s.pos(i)
        );
    }
    for i in all {
        let u = format!("uav={i}");
        assert!(!log_lines(&[&u, "goal stale: extrapolating"]).is_empty());
        assert!(!log_lines(&[&u, "holding position (no goal)"]).is_empty());
    }
    let (min_hold, _) = s.min_pair();
    assert!(min_hold >= s.r_s(), "pairs while holding: {min_hold}");
    // A new coordinator on the same address: goals flow again, the UAVs follow them.
    let restart = Instant::now();
    s.start_coordinator().await;
    until(LONG, "goals from the new coordinator", || {
        all.iter().all(|&i| {
            s.taps[i as usize - 1]
                .lock()
                .unwrap()
                .is_some_and(|(at, _, _)| at > restart)
        })
    })
    .await;
    until(LONG, "moves off its hold point", || {
        all.iter()
            .zip(&rest)
            .all(|(&i, p)| (s.pos(i) - p).norm() > 1.0)
    })
    .await;
    // The daemons carry the mission clock in their states (frozen since they started holding):
    // the new coordinator resumes the barrier there, so the formation carries on from where it
    // holds instead of flying back to the start.
    let back = s.goal(1).unwrap().0.x;
    assert!(
        back > rest[0].x - 2.0,
        "resumed where it holds: first new goal of uav 1 at x {back:.2}, held at {:.2}",
        rest[0].x
    );
    assert!(!log_lines(&["mission under way: barrier resumed"]).is_empty());
    s.formation_flying(&all).await;
    let x_again: Vec<f64> = all.iter().map(|&i| s.pos(i).x).collect();
    // And they really move on with it.
    until(LONG, "moves on with the barrier", || {
        all.iter()
            .zip(&x_again)
            .all(|(&i, x0)| s.pos(i).x > x0 + 1.0 && s.goal_err(i) < 0.5)
    })
    .await;
    let errs: Vec<f64> = all.iter().map(|&i| s.goal_err(i)).collect();
    let (min_pair, t_min) = s.min_pair();
    eprintln!(
        "coordinator restart: first new goal of uav 1 at x {back:.2} (held at {:.2}),",
        rest[0].x
    );
    eprintln!(
        "coordinator restart: held {:.1} s after the kill, min pair {min_pair:.3} m at t {t_min:.1} s, \
         goal errors {errs:.3?}, positions {:?}",
        t_rest - t_kill,
        all.iter().map(|&i| s.pos(i)).collect::<Vec<_>>()
    );
    assert!(min_pair >= s.r_s(), "min pair {min_pair} < r_s");
    s.shutdown().await;
}

/// 2. One daemon is killed (its token cancelled): its shutdown leaves the vehicle in AUTO.LOITER,
/// armed, holding. The others stop hearing it: after neighbour_stale_s they keep it as a lost,
/// static vehicle (avoided for lost_neighbour_keep_s), and the coordinator drops it after
/// uav_lost_s, redeploying the two left — measured here on ground truth.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_daemon_killed() {
    let mut s = Stack::start(CLEAN).await;
    let all: [u8; 3] = [1, 2, 3];
    s.formation_flying(&all).await;
    s.reset_min();
    until(LONG, "a stretch of flight with the barrier", || {
        all.iter().all(|&i| s.pos(i).x > 1.5)
    })
    .await;
    // Kill the UAV at the +y edge: the redeployment of the other two moves the middle one
    // towards where it holds.
    let killed = all
        .iter()
        .copied()
        .max_by(|&a, &b| s.pos(a).y.total_cmp(&s.pos(b).y))
        .unwrap();
    let others: Vec<u8> = all.iter().copied().filter(|&i| i != killed).collect();
    let goals_before: Vec<Vec3> = others.iter().map(|&i| s.goal(i).unwrap().0).collect();
    let t_kill = s.sitl.sim_time();
    s.stop_daemon(killed).await;
    let addr = s.sitl.addr(killed).unwrap();
    let hb = wait_heartbeat(
        addr,
        killed,
        "AUTO.LOITER after the daemon's shutdown",
        |hb| hb.custom_mode == PX4_LOITER,
    )
    .await;
    assert!(armed(&hb), "holding in the air, armed");
    until(LONG, "the killed vehicle comes to rest", || {
        s.vel(killed).norm() < 0.05
    })
    .await;
    let hold = s.pos(killed);
    assert!(hold.z > 3.0, "holding in the air: {hold}");
    // The others get redeployed goals: the formation of two, across the barrier's width.
    let lost = s.fleet.timeouts.uav_lost_s;
    until(LONG, "redeployed goals for the two left", || {
        s.sitl.sim_time() > t_kill + lost + 1.0 && others.iter().all(|&i| s.goal_err(i) < 0.5)
    })
    .await;
    s.formation_flying(&others).await;
    assert!(
        !log_lines(&["uav lost: left the formation", &format!("uav_id={killed}")]).is_empty(),
        "the coordinator dropped the killed UAV"
    );
    for &i in &others {
        assert!(
            !log_lines(&[
                &format!("uav={i}"),
                "avoided as a static vehicle",
                &format!("neighbour={killed}")
            ])
            .is_empty(),
            "uav {i} keeps avoiding the silent vehicle"
        );
    }
    let goals_after: Vec<Vec3> = others.iter().map(|&i| s.goal(i).unwrap().0).collect();
    let width_before = (goals_before[0].y - goals_before[1].y).abs();
    let width_after = (goals_after[0].y - goals_after[1].y).abs();
    assert!(
        width_after > width_before + 1.0,
        "redeployed for two: lateral spacing {width_before:.2} -> {width_after:.2} m"
    );
    // Fly on until the two are well past the holding vehicle.
    until(LONG, "the two fly past the holding vehicle", || {
        others.iter().all(|&i| s.pos(i).x > hold.x + 6.0)
    })
    .await;
    assert!((s.pos(killed) - hold).norm() < 0.3, "still holding");
    let (min_pair, t_min) = s.min_pair();
    let closest = others
        .iter()
        .map(|&i| (s.pos(i) - hold).norm())
        .fold(f64::INFINITY, f64::min);
    eprintln!(
        "daemon {killed} killed at sim {t_kill:.1} s, holds at {:?}; goal spacing {width_before:.2} -> \
         {width_after:.2} m; min pair {min_pair:.3} m at t {t_min:.1} s; now {closest:.2} m away",
        hold.as_slice()
    );
    assert!(
        min_pair >= s.r_s(),
        "min pair {min_pair} < r_s at t {t_min}"
    );
    s.shutdown().await;
}

/// 3. 20 % loss on the swarm traffic: every daemon's transport drops 20 % of its sends and 20 %
/// of its receives (so daemon-to-daemon States lose ~36 %, coordinator traffic 20 % each way: the
/// coordinator owns its socket, so its side of the loss is applied at the daemons). About 30 s of
/// simulated flight: all pairs stay beyond r_s and the formation converges on its goals.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lossy_swarm_traffic() {
    let s = Stack::start(Opts { loss: 0.2, ..CLEAN }).await;
    let all: [u8; 3] = [1, 2, 3];
    s.formation_flying(&all).await;
    s.reset_min();
    until(LONG, "30 s of simulated flight", || {
        s.sitl.sim_time() > 30.0
    })
    .await;
    // Converged: each UAV within 0.5 m of its (fresh) goal, at the barrier's speed.
    s.formation_flying(&all).await;
    let errs: Vec<f64> = all.iter().map(|&i| s.goal_err(i)).collect();
    let (min_pair, t_min) = s.min_pair();
    eprintln!(
        "20 % loss: at sim {:.1} s goal errors {errs:.3?} m, min pair {min_pair:.3} m at t {t_min:.1} s, x {:?}",
        s.sitl.sim_time(),
        all.iter().map(|&i| s.pos(i).x).collect::<Vec<_>>()
    );
    assert!(errs.iter().all(|e| *e < 0.5), "{errs:?}");
    assert!(s.pos(1).x > 8.0, "flew with the barrier");
    assert!(
        min_pair >= s.r_s(),
        "min pair {min_pair} < r_s at t {t_min}"
    );
    s.shutdown().await;
}

/// 4. The autopilot link of UAV 2 goes down from sim 14 s to 17 s. The daemon notices (no message
/// for link_lost_s) and reconnects; meanwhile PX4's COM_OF_LOSS_T (1 s) failsafe puts the vehicle
/// in AUTO.LOITER, and the daemon, by design, does not take a vehicle back once it left its
/// control: the vehicle holds where the failsafe caught it, armed, while the others fly on.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn autopilot_link_outage_and_reconnect() {
    let (t0, t1) = (14.0, 17.0);
    let s = Stack::start(Opts {
        outage: Some((2, t0, t1)),
        ..CLEAN
    })
    .await;
    let all: [u8; 3] = [1, 2, 3];
    s.formation_flying(&all).await;
    s.reset_min();
    assert!(s.sitl.sim_time() < t0, "in formation before the outage");
    let addr = s.sitl.addr(2).unwrap();
    let hb = wait_heartbeat(addr, 2, "OFFBOARD before the outage", |hb| {
        hb.custom_mode == PX4_OFFBOARD
    })
    .await;
    assert!(armed(&hb));
    until(LONG, "the outage is over", || s.sitl.sim_time() > t1 + 0.5).await;
    let hb = wait_heartbeat(addr, 2, "the vehicle answers after the outage", |_| true).await;
    let t_after = s.sitl.sim_time();
    eprintln!(
        "after the outage (sim {t_after:.1} s): custom_mode {:#x}, armed {}",
        hb.custom_mode,
        armed(&hb)
    );
    assert!(armed(&hb), "still armed and flying");
    s.sim_wait(4.0).await;
    let hb = wait_heartbeat(addr, 2, "mode after the outage", |_| true).await;
    let p2 = s.pos(2);
    let e2 = s.goal_err(2);
    let (min_pair, t_min) = s.min_pair();
    eprintln!(
        "link outage: uav 2 mode {:#x} at sim {:.1} s, at {:?}, goal error {e2:.2} m; \
         others' errors {:.3} {:.3}; min pair {min_pair:.3} m at t {t_min:.1} s",
        hb.custom_mode,
        s.sitl.sim_time(),
        p2.as_slice(),
        s.goal_err(1),
        s.goal_err(3)
    );
    // The daemon noticed and reconnected.
    let lost = log_lines(&["uav=2", "autopilot link lost"]);
    let reopened = log_lines(&["uav=2", "autopilot link open"]);
    let released = log_lines(&["uav=2", "not taking it back"]);
    eprintln!(
        "link outage logs:\n{}",
        [&lost[..], &released[..]].concat().join("\n")
    );
    assert!(!lost.is_empty(), "the daemon logs the lost link");
    assert!(reopened.len() >= 2, "and opens it again: {reopened:?}");
    assert!(log_lines(&["uav=1", "autopilot link lost"]).is_empty());
    if hb.custom_mode == PX4_OFFBOARD {
        // Under control again: it follows its goals.
        until(LONG, "uav 2 follows its goal again", || s.goal_err(2) < 0.5).await;
    } else {
        // PX4's failsafe took it; the daemon does not re-engage. It holds safely, its daemon
        // says so (STANDBY) and keeps publishing its state for the others to avoid; the
        // coordinator takes it out of the formation and sends it no more goals.
        assert_eq!(hb.custom_mode, PX4_LOITER, "PX4 offboard-loss hold");
        assert!(!released.is_empty(), "the daemon logs that it lost control");
        assert!(s.vel(2).norm() < 0.1 && p2.z > 3.0, "holding in the air");
        until(
            LONG,
            "the coordinator takes uav 2 out of the formation",
            || !log_lines(&["no longer under its daemon's control", "uav_id=2"]).is_empty(),
        )
        .await;
        // And the operator is told, by the daemon's STATUSTEXT the coordinator logs.
        until(LONG, "the coordinator logs uav 2's release", || {
            !log_lines(&["UAV status", "uav=2", "left our control"]).is_empty()
        })
        .await;
        s.sim_wait(1.0).await;
        let last_goal = s.taps[1].lock().unwrap().map(|g| g.0);
        s.formation_flying(&[1, 3]).await;
        s.sim_wait(2.0).await;
        assert_eq!(
            s.taps[1].lock().unwrap().map(|g| g.0),
            last_goal,
            "no goals for a vehicle the daemon does not command"
        );
    }
    assert!(
        min_pair >= s.r_s(),
        "min pair {min_pair} < r_s at t {t_min}"
    );
    s.shutdown().await;
}

/// Kills the UAV at the +y edge once the formation is deployed and before the barrier moves;
/// returns the closest approach of any pair from then until the two left are 6 m past it.
async fn kill_edge_uav_before_the_barrier_moves(barrier_start_s: f64) -> (f64, f64) {
    let mut s = Stack::start(Opts {
        barrier_start_s: Some(barrier_start_s),
        ..CLEAN
    })
    .await;
    let all: [u8; 3] = [1, 2, 3];
    // Deployed and airborne by sim 6.5 s (the barrier waits until barrier_start_s); a take-off
    // that swapped neighbours may still be settling, so this waits on the clock, not on the goals.
    until(LONG, "airborne, barrier still waiting", || {
        s.sitl.sim_time() > 6.5 && all.iter().all(|&i| s.pos(i).z > 3.0 && s.goal(i).is_some())
    })
    .await;
    s.reset_min();
    let killed = all
        .iter()
        .copied()
        .max_by(|&a, &b| s.pos(a).y.total_cmp(&s.pos(b).y))
        .unwrap();
    let others: Vec<u8> = all.iter().copied().filter(|&i| i != killed).collect();
    let t_kill = s.sitl.sim_time();
    s.stop_daemon(killed).await;
    until(LONG, "the killed vehicle comes to rest", || {
        s.vel(killed).norm() < 0.05
    })
    .await;
    let hold = s.pos(killed);
    until(LONG, "the two fly past the holding vehicle", || {
        others.iter().all(|&i| s.pos(i).x > hold.x + 6.0)
    })
    .await;
    assert!((s.pos(killed) - hold).norm() < 0.3, "still holding");
    let (min_pair, t_min) = s.min_pair();
    eprintln!(
        "barrier start {barrier_start_s} s: daemon {killed} killed at sim {t_kill:.1} s before the \
         barrier moved, holds at {:?}; min pair {min_pair:.3} m at t {t_min:.1} s",
        hold.as_slice()
    );
    s.shutdown().await;
    (min_pair, t_min)
}

/// 2b. The same kill before the barrier moves: the redeployed middle UAV's new goal (y ~ +3)
/// lies about 1 m across from where the killed one holds (y ~ +4); the barrier has started
/// moving by the time the coordinator redeploys (uav_lost_s later), so the new goal passes
/// ahead of the holding vehicle.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_daemon_killed_before_the_barrier_moves() {
    let (min_pair, t_min) = kill_edge_uav_before_the_barrier_moves(10.0).await;
    assert!(min_pair >= 1.0, "min pair {min_pair} < r_s at t {t_min}");
}

/// 2c. The same, with the barrier still waiting at the redeployment: the middle UAV's new goal
/// lies beside the holding vehicle it no longer hears. Before lost neighbours were kept as static
/// vehicles it flew there and passed the holding one at 0.98 m; now it stops short of r_s.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_daemon_killed_redeployment_beside_the_holding_vehicle() {
    let (min_pair, t_min) = kill_edge_uav_before_the_barrier_moves(25.0).await;
    assert!(min_pair >= 1.0, "min pair {min_pair} < r_s at t {t_min}");
}

/// 4b. The same outage with PX4's COM_OF_LOSS_T raised to 10 s, longer than the outage: PX4 stays
/// in OFFBOARD, the daemon reconnects and takes up control again: UAV 2 rejoins its goal.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn autopilot_link_outage_shorter_than_offboard_loss_resumes_control() {
    let (t0, t1) = (14.0, 17.0);
    let s = Stack::start(Opts {
        outage: Some((2, t0, t1)),
        com_of_loss_t: Some(10.0),
        ..CLEAN
    })
    .await;
    let all: [u8; 3] = [1, 2, 3];
    s.formation_flying(&all).await;
    s.reset_min();
    assert!(s.sitl.sim_time() < t0, "in formation before the outage");
    until(LONG, "the outage is over", || s.sitl.sim_time() > t1 + 0.5).await;
    let addr = s.sitl.addr(2).unwrap();
    // Worst goal error from the end of the outage until it is back in formation.
    let mut worst = 0.0f64;
    until(LONG, "uav 2 back on its goal", || {
        worst = worst.max(s.goal_err(2).min(1e3));
        s.goal_err(2) < 0.3
    })
    .await;
    let t_back = s.sitl.sim_time();
    let hb = wait_heartbeat(addr, 2, "OFFBOARD after the outage", |_| true).await;
    assert_eq!(hb.custom_mode, PX4_OFFBOARD, "still OFFBOARD");
    assert!(armed(&hb));
    s.formation_flying(&all).await;
    assert!(!log_lines(&["uav=2", "autopilot link lost"]).is_empty());
    assert!(log_lines(&["uav=2", "not taking it back"]).is_empty());
    let (min_pair, t_min) = s.min_pair();
    eprintln!(
        "short outage: uav 2 back on its goal at sim {t_back:.1} s (worst error after the outage \
         {worst:.2} m), errors {:.3} {:.3} {:.3}; min pair {min_pair:.3} m at t {t_min:.1} s",
        s.goal_err(1),
        s.goal_err(2),
        s.goal_err(3)
    );
    assert!(
        min_pair >= s.r_s(),
        "min pair {min_pair} < r_s at t {t_min}"
    );
    s.shutdown().await;
}
