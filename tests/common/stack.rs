//! The one in-process stack rig for tests: sitl_mock vehicles (PX4), `aviary uav` daemons and
//! the coordinator over real loopback UDP, with goal taps on the daemons' transports and a
//! ground-truth separation monitor. Used by `tests/failsafes.rs`, `tests/goals_stack.rs` and `tests/mission_gcs.rs`
//! (`#[path]`-included, so only the stack tests compile it).
#![allow(dead_code)]
pub use aviary::clock::ScaledClock;
pub use aviary::fleet::FleetConfig;
pub use aviary::geom::Vec3;
pub use aviary::sitl::{derive_fleet, SitlAddrs};
pub use aviary::swarm::{Identity, SwarmMsg, SwarmTransport, TransportError, UdpSwarm};
pub use aviary::world::scenario::Scenario;
pub use mavlink::dialects::ardupilotmega::*;
pub use mavlink::{MavHeader, MavlinkReader, MavlinkVersion};
pub use rand::rngs::StdRng;
pub use rand::{Rng, SeedableRng};
pub use sitl_mock::{
    AutopilotKind, Fleet, FleetConfig as SitlConfig, FleetHandle, Spawn, StreamRates,
};
pub use std::net::SocketAddr;
pub use std::path::Path;
pub use std::sync::{Arc, Mutex};
pub use std::time::Duration;
pub use tokio::net::UdpSocket;
pub use tokio::task::JoinHandle;
pub use tokio::time::{timeout, Instant};
pub use tokio_util::sync::CancellationToken;

pub const SCALE: f64 = 5.0;
pub const N: usize = 3;
/// A generous bound on any single wait (wall time) for a loaded 2-core CI machine.
pub const LONG: Duration = Duration::from_secs(60);

/// One stack at a time: each is a dozen busy tasks on a 2-core machine.
pub static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// Three UAVs in a 6 m x 12 m planar barrier at 4 m that waits 8 s, then moves at 0.5 m/s in +x.
/// Its CVT puts them in three strips about 4 m apart across the track.
pub const SCENARIO: &str = r#"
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
pub type GoalTap = Arc<Mutex<Option<(Instant, Vec3, Vec3)>>>;

/// A test transport: drops a share of sends and of receives (seeded), and records the last goal
/// it delivered for its UAV.
pub struct Lossy<T: SwarmTransport> {
    pub inner: T,
    pub loss: f64,
    pub rng: StdRng,
    pub uav_id: u8,
    pub tap: GoalTap,
    /// Goal churn at the coordinator: while set, this UAV's heartbeats say STANDBY and ACTIVE in
    /// turn, at most one change per second of simulated time (see [`Stack::start_churn`]).
    pub churn: Option<Churn>,
    /// The last counters the daemon published (its SYS_STATUS / Counters message).
    pub counters: CountersTap,
    /// The last generator it published.
    pub generator: GeneratorTap,
}

/// The last counters a daemon sent.
pub type CountersTap = Arc<Mutex<Option<aviary::swarm::Counters>>>;

/// The last CVT generator a daemon published: (wall time sent, position, mission ms).
pub type GeneratorTap = Arc<Mutex<Option<(Instant, Vec3, u32)>>>;

/// Shared switch of the churn: when it started, and the last change (wall time).
pub type Churn = Arc<Mutex<Option<(Instant, bool)>>>;

impl<T: SwarmTransport> SwarmTransport for Lossy<T> {
    async fn send(&mut self, msg: &SwarmMsg) -> Result<(), TransportError> {
        if self.loss > 0.0 && self.rng.random::<f64>() < self.loss {
            return Ok(());
        }
        if let SwarmMsg::Counters { counters, .. } = msg {
            *self.counters.lock().unwrap() = Some(*counters);
        }
        if let SwarmMsg::Generator {
            pos_enu_m,
            time_boot_ms,
            ..
        } = msg
        {
            *self.generator.lock().unwrap() = Some((Instant::now(), *pos_enu_m, *time_boot_ms));
        }
        if let (
            Some(c),
            SwarmMsg::Heartbeat {
                system_id, holding, ..
            },
        ) = (&self.churn, msg)
        {
            // The guard is gone before the await (the transport future must be Send).
            let churned = c.lock().unwrap().as_mut().map(|(last, active)| {
                if last.elapsed().as_secs_f64() * SCALE >= 0.9 {
                    *last = Instant::now();
                    *active = !*active;
                }
                SwarmMsg::Heartbeat {
                    system_id: *system_id,
                    active: *active,
                    holding: *holding,
                }
            });
            if let Some(m) = churned {
                return self.inner.send(&m).await;
            }
        }
        self.inner.send(msg).await
    }
    async fn recv(&mut self) -> Result<SwarmMsg, TransportError> {
        loop {
            // The inner recv is cancel-safe; nothing is held across it.
            let m = self.inner.recv().await?;
            if let Some(m) = self.received(m) {
                return Ok(m);
            }
        }
    }
    fn try_recv(&mut self) -> Option<SwarmMsg> {
        while let Some(m) = self.inner.try_recv() {
            if let Some(m) = self.received(m) {
                return Some(m);
            }
        }
        None
    }
}

impl<T: SwarmTransport> Lossy<T> {
    /// A message the inner transport received, unless it is lost; a goal for this UAV is noted.
    fn received(&mut self, m: SwarmMsg) -> Option<SwarmMsg> {
        if self.loss > 0.0 && self.rng.random::<f64>() < self.loss {
            return None;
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
        Some(m)
    }
}

/// Every log line of the stack (INFO and up), for the tests that check what a daemon said.
pub static LOGS: Mutex<Vec<u8>> = Mutex::new(Vec::new());

pub struct LogWriter;
impl std::io::Write for LogWriter {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        LOGS.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

pub fn capture_logs() {
    let _ = tracing_subscriber::fmt()
        .with_writer(|| LogWriter)
        .with_ansi(false)
        .with_max_level(tracing::Level::INFO)
        .try_init();
    LOGS.lock().unwrap().clear();
}

/// Log lines containing every one of `parts`.
pub fn log_lines(parts: &[&str]) -> Vec<String> {
    String::from_utf8_lossy(&LOGS.lock().unwrap())
        .lines()
        .filter(|l| parts.iter().all(|p| l.contains(p)))
        .map(str::to_string)
        .collect()
}

pub type Task<T> = (CancellationToken, JoinHandle<T>);

pub struct Stack {
    pub sitl: FleetHandle,
    pub fleet: FleetConfig,
    pub daemons: Vec<Option<Task<Result<(), aviary::uav::run::RunError>>>>,
    pub taps: Vec<GoalTap>,
    pub counter_taps: Vec<CountersTap>,
    pub generator_taps: Vec<GeneratorTap>,
    pub coord: Option<
        Task<Result<aviary::coordinator::run::RunReport, aviary::coordinator::run::RunError>>,
    >,
    /// Smallest distance between any two vehicles (ground truth) since the last
    /// [`Stack::reset_min`], and when (sim s).
    pub min_pair: Arc<Mutex<(f64, f64)>>,
    /// The same over the whole flight, take-off and initial deployment included.
    pub min_whole: Arc<Mutex<(f64, f64)>>,
    pub monitor: CancellationToken,
    /// The churn switch of [`Opts::churn`]'s UAV.
    pub churn: Churn,
    /// The starved daemon's stall after each control step, scaled s (`Opts::stall`).
    pub stall: Option<tokio::sync::watch::Sender<f64>>,
    pub _one: tokio::sync::MutexGuard<'static, ()>,
}

pub struct Opts {
    pub loss: f64,
    pub outage: Option<(u8, f64, f64)>,
    pub com_of_loss_t: Option<f32>,
    /// Overrides the barrier's start_s (the scenario's 8 s).
    pub barrier_start_s: Option<f64>,
    /// This UAV's heartbeats can be made to churn ([`Stack::start_churn`]).
    pub churn: Option<u8>,
    /// How the swarm traffic travels: unicast, or a loopback multicast or broadcast group
    /// (`aviary::sitl::set_loopback_transport`, on a free port).
    pub transport: aviary::fleet::TransportKind,
    /// `[formation] mode` of the fleet (None: the fleet default, fallback). A distributed
    /// fleet starts no coordinator.
    pub mode: Option<aviary::cvt::distributed::FormationMode>,
    /// This UAV's control task can be starved ([`Stack::set_stall`]).
    pub stall: Option<u8>,
    /// The coordinator's `[gcs]` section (None: no ground-station endpoint).
    pub gcs: Option<aviary::fleet::GcsSection>,
}

pub const CLEAN: Opts = Opts {
    loss: 0.0,
    outage: None,
    com_of_loss_t: None,
    barrier_start_s: None,
    churn: None,
    transport: aviary::fleet::TransportKind::Unicast,
    mode: None,
    stall: None,
    gcs: None,
};

impl Stack {
    pub async fn start(o: Opts) -> Stack {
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
        // The coordinator binds its own socket (and must get the same address on restart), and
        // the group port is bound by every member: both from below the ephemeral range, where
        // no port-0 bind of a test beside this one takes them before they are bound (seen once:
        // "coordinator bound: RecvError", its bind refused). Free now, the probes closed.
        let spare = aviary::sitl::ports::PortProbes::bind(2)
            .expect("free UDP ports")
            .addrs();
        let (coordinator, group_port) = (spare[0], spare[1].port());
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
        fleet.formation.mode = o.mode;
        fleet.gcs = o.gcs;
        aviary::sitl::set_loopback_transport(&mut fleet, o.transport, group_port);
        let mut stack = Stack {
            sitl,
            fleet,
            daemons: Vec::new(),
            taps: Vec::new(),
            counter_taps: Vec::new(),
            generator_taps: Vec::new(),
            coord: None,
            min_pair: Arc::new(Mutex::new((f64::INFINITY, 0.0))),
            min_whole: Arc::new(Mutex::new((f64::INFINITY, 0.0))),
            monitor: CancellationToken::new(),
            churn: Churn::default(),
            stall: None,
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
            if let Some((kind, group)) = stack.fleet.group() {
                sw.join_group(kind, group).unwrap();
            }
            let tap = GoalTap::default();
            let counters = CountersTap::default();
            stack.counter_taps.push(counters.clone());
            let generator = GeneratorTap::default();
            stack.generator_taps.push(generator.clone());
            stack.taps.push(tap.clone());
            let t = Lossy {
                inner: sw,
                loss: o.loss,
                rng: StdRng::seed_from_u64(1000 + id as u64),
                uav_id: id,
                tap,
                churn: (o.churn == Some(id)).then(|| stack.churn.clone()),
                counters: counters.clone(),
                generator,
            };
            let cancel = CancellationToken::new();
            let (c, f) = (cancel.clone(), stack.fleet.clone());
            let control_stall_s = (o.stall == Some(id)).then(|| {
                let (tx, rx) = tokio::sync::watch::channel(0.0);
                stack.stall = Some(tx);
                rx
            });
            let opts = aviary::uav::run::DaemonOptions {
                control_stall_s,
                ..Default::default()
            };
            let h = tokio::spawn(async move {
                aviary::uav::run::run_with(&f, id, ScaledClock::new(SCALE), t, c, opts).await
            });
            stack.daemons.push(Some((cancel, h)));
        }
        if stack.fleet.formation_mode() != aviary::cvt::distributed::FormationMode::Distributed {
            stack.start_coordinator().await;
        }
        stack.spawn_monitor();
        stack
    }

    pub async fn start_coordinator(&mut self) {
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

    pub async fn stop_coordinator(&mut self) -> aviary::coordinator::run::RunReport {
        let (c, h) = self.coord.take().expect("coordinator running");
        c.cancel();
        timeout(LONG, h)
            .await
            .expect("coordinator stops")
            .unwrap()
            .expect("coordinator result")
    }

    pub async fn stop_daemon(&mut self, id: u8) {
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

    pub fn spawn_monitor(&self) {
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

    /// Starts the churn of [`Opts::churn`]'s UAV (STANDBY first).
    pub fn start_churn(&self) {
        *self.churn.lock().unwrap() = Some((Instant::now(), true));
    }
    /// Ends it: the heartbeats are the daemon's own again.
    pub fn stop_churn(&self) {
        *self.churn.lock().unwrap() = None;
    }

    /// Starves the `Opts::stall` daemon's control task: after each step it waits `s` scaled
    /// seconds (0: fed again).
    pub fn set_stall(&self, s: f64) {
        self.stall.as_ref().expect("Opts::stall").send_replace(s);
    }

    /// The last counters daemon `id` published.
    pub fn counters(&self, id: u8) -> Option<aviary::swarm::Counters> {
        *self.counter_taps[id as usize - 1].lock().unwrap()
    }

    pub fn pos(&self, id: u8) -> Vec3 {
        Vec3::from(self.sitl.truth(id).unwrap().pos)
    }
    pub fn vel(&self, id: u8) -> Vec3 {
        Vec3::from(self.sitl.truth(id).unwrap().vel)
    }
    pub fn r_s(&self) -> f64 {
        self.fleet.control.safety_range_m
    }
    pub fn min_pair(&self) -> (f64, f64) {
        *self.min_pair.lock().unwrap()
    }
    /// Starts the checked window: from here on every pair must stay beyond r_s.
    pub fn reset_min(&self) {
        *self.min_pair.lock().unwrap() = (f64::INFINITY, self.sitl.sim_time());
    }
    /// The whole flight's minimum (asserted at shutdown: see the module doc).
    pub fn min_whole(&self) -> (f64, f64) {
        *self.min_whole.lock().unwrap()
    }

    /// UAV `id`'s last published generator carried on to now with the barrier (its goal while
    /// it plans), with its age (sim s).
    pub fn generator(&self, id: u8) -> Option<(Vec3, f64)> {
        let v = Vec3::from(self.fleet.barrier.velocity);
        let g = *self.generator_taps[id as usize - 1].lock().unwrap();
        g.map(|(at, p, _)| {
            let age = at.elapsed().as_secs_f64() * SCALE;
            (p + v * age, age)
        })
    }

    /// UAV `id`'s last received goal, extrapolated to now as the daemon does.
    pub fn goal(&self, id: u8) -> Option<(Vec3, f64)> {
        let g = *self.taps[id as usize - 1].lock().unwrap();
        g.map(|(at, p, v)| {
            let age = at.elapsed().as_secs_f64() * SCALE;
            (p + v * age, age)
        })
    }
    /// Distance of UAV `id` to its (fresh) goal.
    pub fn goal_err(&self, id: u8) -> f64 {
        match self.goal(id) {
            Some((g, age)) if age < 1.0 => (self.pos(id) - g).norm(),
            _ => f64::INFINITY,
        }
    }

    pub async fn sim_wait(&self, d_s: f64) {
        let t0 = self.sitl.sim_time();
        until(LONG, &format!("{d_s} s of simulated time"), || {
            self.sitl.sim_time() >= t0 + d_s
        })
        .await;
    }

    /// Waits until every UAV flies in formation: at the barrier speed, within 0.5 m of its goal.
    pub async fn formation_flying(&self, ids: &[u8]) {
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
    pub async fn shutdown(mut self) {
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
pub async fn until(d: Duration, what: &str, mut f: impl FnMut() -> bool) {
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

pub fn gcs_frame(msg: &MavMessage) -> Vec<u8> {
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
pub async fn set_param(to: SocketAddr, id: u8, name: &str, value: f32) {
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
pub async fn wait_heartbeat(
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

pub fn armed(hb: &HEARTBEAT_DATA) -> bool {
    hb.base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
}

pub const PX4_OFFBOARD: u32 = 6 << 16;
pub const PX4_LOITER: u32 = (4 << 16) | (3 << 24);
