//! The daemon's runtime: three tokio tasks owning their state and talking over channels, around
//! the pure [`UavCore`](super::UavCore) and [`Driver`](crate::link::driver::Driver).
//!
//! - link task: the MAVLink connection to the autopilot (a reader sub-task forwards frames), the
//!   driver's startup sequence, the setpoint stream; no message for `timeouts.link_lost_s` ->
//!   logged and reconnected. On cancellation it runs the shutdown sequence (hold or land, see
//!   the driver) for up to 5 s of scaled time, then ends.
//! - swarm task: the [`SwarmTransport`]: sends own State (with the mission clock) at
//!   `rates.state_hz` and a Heartbeat at `rates.heartbeat_hz` — ACTIVE while the vehicle
//!   follows our setpoints, CRITICAL while it does but holds for a failsafe, STANDBY before
//!   and after — each followed by our Counters (SYS_STATUS); when the control status changes,
//!   a Heartbeat and a Status line (STATUSTEXT) for the operator go out at once (a vehicle the
//!   autopilot took away, by a pilot, a failsafe or a forged command, is announced at
//!   CRITICAL severity); forwards received messages to the control task.
//! - control task: own fixes stamped with their measurement time (the autopilot's
//!   `time_boot_ms` through [`AutopilotClock`]); at `rates.control_hz`, [`UavCore::step`] -> an
//!   acceleration setpoint, or a zero-velocity setpoint when the core holds.
//!
//! One shutdown path: the caller's root [`CancellationToken`]; each task gets a child token and
//! runs in a [`TaskTracker`]; [`run`] returns when all of them have ended.

use super::admission::Refusal;
use super::autopilot_clock::AutopilotClock;
use super::core::{CoreConfig, Decision, GoalSource, HoldReason, UavCore};
use super::neighbours::NeighbourEvent;
use super::predict::Predictor;
use loop_stats::LoopStats;
use status::{ControlCounters, ControlStatus};
use swarm_task::{swarm_task, ControlOutputs, SwarmInputs};

mod loop_stats;
mod status;
mod swarm_task;
use crate::clock::ScaledClock;
use crate::control::UavState;
use crate::fleet::FleetConfig;
use crate::geom::Vec3;
use crate::link::driver::{Driver, DriverConfig, DriverEvent, Fix};
use crate::link::drops::LinkDrops;
use crate::link::{self, AutopilotConnection, LinkAddress, LinkError};
use crate::swarm::{SwarmMsg, SwarmTransport};
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{AsyncMavConnection, MavHeader};
use std::sync::Arc;
use tokio::sync::{mpsc, watch};
use tokio::time::MissedTickBehavior;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use tracing::{debug, info, instrument, warn};

/// Why the daemon could not start.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("uav: no UAV with id {0} in the fleet file")]
    UnknownUav(u8),
    #[error(transparent)]
    Link(#[from] LinkError),
}

/// What the link task tells the control task.
#[derive(Debug, Clone, Copy)]
enum LinkEvent {
    /// A fix arrived at `t_s`; `timesync` = (autopilot minus our clock, round trip), s, once
    /// TIMESYNC has measured them.
    Fix {
        t_s: f64,
        fix: Fix,
        timesync: Option<(f64, f64)>,
    },
    Driver(DriverEvent),
}

/// What the control task asks the link task to stream.
#[derive(Debug, Clone, Copy)]
enum SetpointCmd {
    Accel(Vec3),
    ZeroVelocity,
}

/// Seconds (daemon clock) between two info-level summaries of the autopilot link's drops.
pub const DROPS_SUMMARY_S: f64 = 10.0;

/// The largest autopilot-link round trip the daemon flies across, s (300 ms each way): its
/// setpoints act on the state predicted for when they arrive ([`crate::uav::predict`]);
/// beyond this the prediction is not trusted and the vehicle holds (zero-velocity setpoints:
/// the autopilot brakes and holds on its own estimate, with no link delay in the loop).
pub const MAX_LINK_RTT_S: f64 = 0.6;

/// Scaled seconds the shutdown sequence may take before the daemon gives up and exits.
pub const SHUTDOWN_TIMEOUT_S: f64 = 5.0;

/// Runs the daemon of UAV `id` until `cancel` is cancelled, then leaves the vehicle holding or
/// landing (per `[[uav]].shutdown`) and returns.
pub async fn run<T: SwarmTransport + 'static>(
    fleet: &FleetConfig,
    id: u8,
    clock: ScaledClock,
    transport: T,
    cancel: CancellationToken,
) -> Result<(), RunError> {
    run_recorded(fleet, id, clock, transport, cancel, None).await
}

/// [`run`], recording the autopilot link's traffic to a .tlog (the swarm transport records its
/// own, see `UdpSwarm::set_tlog`).
pub async fn run_recorded<T: SwarmTransport + 'static>(
    fleet: &FleetConfig,
    id: u8,
    clock: ScaledClock,
    transport: T,
    cancel: CancellationToken,
    tlog: Option<crate::tlog::TlogSink>,
) -> Result<(), RunError> {
    let uav = fleet.uav(id).ok_or(RunError::UnknownUav(id))?;
    LinkAddress::parse(&uav.link)?;
    let driver_cfg = DriverConfig::from_fleet(fleet, id).ok_or(RunError::UnknownUav(id))?;
    let core = UavCore::new(CoreConfig::from_fleet(fleet, id));
    let signing = if fleet.fleet.sign_autopilot_links {
        fleet.signing_key()
    } else {
        None
    };
    info!(
        uav = id,
        link = %uav.link,
        startup = ?uav.startup,
        shutdown = ?uav.shutdown,
        time_scale = clock.scale(),
        signed = signing.is_some(),
        "uav daemon starting"
    );
    let (link_tx, link_rx) = mpsc::channel(256);
    let (swarm_tx, swarm_rx) = mpsc::channel(256);
    let (sp_tx, sp_rx) = mpsc::channel(8);
    let (state_tx, state_rx) = watch::channel(None);
    let (status_tx, status_rx) = watch::channel(ControlStatus::default());
    let (counters_tx, counters_rx) = watch::channel(ControlCounters::default());
    let (link_drops_tx, link_drops_rx) = watch::channel(0u64);
    let tracker = TaskTracker::new();
    tracker.spawn(link_task(LinkTask {
        id,
        link: uav.link.clone(),
        signing,
        driver: Driver::new(driver_cfg),
        clock,
        link_lost_s: fleet.timeouts.link_lost_s,
        events: link_tx,
        setpoints: sp_rx,
        cancel: cancel.child_token(),
        tlog,
        drops_logged: LinkDrops::default(),
        drops_summary: LinkDrops::default(),
        drops_summary_s: 0.0,
        drops_total: link_drops_tx,
    }));
    tracker.spawn(swarm_task(
        id,
        transport,
        clock,
        fleet.rates.state_hz,
        fleet.rates.heartbeat_hz,
        SwarmInputs {
            own: state_rx,
            status: status_rx,
            counters: counters_rx,
            link_drops: link_drops_rx,
        },
        swarm_tx,
        cancel.child_token(),
    ));
    tracker.spawn(control_task(
        core,
        clock,
        fleet.rates.control_hz,
        link_rx,
        swarm_rx,
        sp_tx,
        state_tx,
        ControlOutputs {
            status: status_tx,
            counters: counters_tx,
        },
        cancel.child_token(),
    ));
    tracker.close();
    tracker.wait().await;
    info!(uav = id, "uav daemon stopped");
    Ok(())
}

fn interval(clock: &ScaledClock, period_s: f64) -> tokio::time::Interval {
    let mut i = tokio::time::interval(clock.wall(period_s));
    i.set_missed_tick_behavior(MissedTickBehavior::Skip);
    i
}

struct LinkTask {
    id: u8,
    link: String,
    signing: Option<[u8; 32]>,
    driver: Driver,
    clock: ScaledClock,
    link_lost_s: f64,
    events: mpsc::Sender<LinkEvent>,
    setpoints: mpsc::Receiver<SetpointCmd>,
    cancel: CancellationToken,
    /// Records the autopilot link's frames, when asked.
    tlog: Option<crate::tlog::TlogSink>,
    /// The drop counts last logged, and when the last summary went out.
    drops_logged: LinkDrops,
    drops_summary: LinkDrops,
    drops_summary_s: f64,
    /// All drops so far, for the swarm task's Counters.
    drops_total: watch::Sender<u64>,
}

type Frames = mpsc::Receiver<(MavHeader, MavMessage)>;

impl LinkTask {
    async fn send(&self, conn: &AutopilotConnection, msg: &MavMessage) {
        let header = link::header(self.id);
        match conn.send(&header, msg).await {
            Ok(_) => {
                if let Some(t) = &self.tlog {
                    t.record(&crate::tlog::mavlink2_bytes(header, msg));
                }
            }
            // The link task notices a dead link by its silence and reconnects; each failed send
            // is still reported.
            Err(e) => warn!(error = %e, "autopilot send failed"),
        }
    }

    async fn forward_events(&mut self) {
        for e in self.driver.take_events() {
            match e {
                DriverEvent::Engaged { hold_enu_m } => info!(
                    autopilot = ?self.driver.autopilot(),
                    hold = ?hold_enu_m.as_slice(),
                    "vehicle engaged: following our setpoints"
                ),
                DriverEvent::Released { custom_mode, armed } => warn!(
                    custom_mode,
                    armed, "vehicle left our control (pilot or failsafe); not taking it back"
                ),
            }
            let _ = self.events.send(LinkEvent::Driver(e)).await;
        }
    }

    async fn on_frame(&mut self, h: MavHeader, m: MavMessage) {
        if let Some(t) = &self.tlog {
            t.record(&crate::tlog::mavlink2_bytes(h, &m));
        }
        let now = self.clock.now_s();
        let before = (
            self.driver.phase(),
            self.driver.custom_mode(),
            self.driver.armed(),
        );
        if let Some(fix) = self.driver.on_message(now, &h, &m) {
            let d = self.driver.delay();
            let timesync = d.offset_s().zip(d.rtt_s());
            let _ = self
                .events
                .send(LinkEvent::Fix {
                    t_s: now,
                    fix,
                    timesync,
                })
                .await;
        }
        let drops = self.driver.drops();
        if drops != self.drops_logged {
            for (reason, count) in drops.newly_notable(&self.drops_logged) {
                if reason == "reanchored" {
                    warn!(
                        count,
                        "own telemetry jumped and a new consistent stream was adopted"
                    );
                } else {
                    warn!(
                        reason,
                        count,
                        system_id = h.system_id,
                        component_id = h.component_id,
                        "autopilot-link frame dropped"
                    );
                }
            }
            self.drops_logged = drops;
            self.drops_total.send_replace(drops.total());
        }
        let after = (
            self.driver.phase(),
            self.driver.custom_mode(),
            self.driver.armed(),
        );
        if before != after {
            info!(
                phase = ?after.0,
                custom_mode = after.1,
                armed = after.2,
                autopilot = ?self.driver.autopilot(),
                "autopilot state"
            );
        }
        self.forward_events().await;
    }

    /// Every [`DROPS_SUMMARY_S`], the drop counts at info level when they changed.
    fn log_drops_summary(&mut self, now_s: f64) {
        if now_s - self.drops_summary_s < DROPS_SUMMARY_S {
            return;
        }
        self.drops_summary_s = now_s;
        let d = self.driver.drops();
        if d != self.drops_summary {
            info!(dropped = %d, "autopilot link drops");
            self.drops_summary = d;
        }
    }

    /// The shutdown sequence on an open connection.
    async fn shutdown(&mut self, conn: &AutopilotConnection, frames: &mut Frames) {
        let now = self.clock.now_s();
        self.driver.begin_shutdown(now);
        let deadline = tokio::time::Instant::now() + self.clock.wall(SHUTDOWN_TIMEOUT_S);
        let mut tick = interval(&self.clock, 0.05);
        while !self.driver.shutdown_done() {
            tokio::select! {
                biased;
                _ = tokio::time::sleep_until(deadline) => {
                    warn!(phase = ?self.driver.phase(), "shutdown command not acknowledged in time");
                    return;
                }
                Some((h, m)) = frames.recv() => self.on_frame(h, m).await,
                _ = tick.tick() => {
                    for m in self.driver.poll(self.clock.now_s()) {
                        self.send(conn, &m).await;
                    }
                }
            }
        }
        info!(
            last_custom_mode = self.driver.custom_mode(),
            "shutdown command accepted: vehicle left holding or landing"
        );
    }
}

fn spawn_reader(conn: Arc<AutopilotConnection>) -> (Frames, tokio::task::JoinHandle<()>) {
    let (tx, rx) = mpsc::channel(512);
    let h = tokio::spawn(async move {
        loop {
            match conn.recv().await {
                Ok(frame) => {
                    if tx.send(frame).await.is_err() {
                        return;
                    }
                }
                Err(mavlink::error::MessageReadError::Io(e)) => {
                    warn!(error = %e, "autopilot link read failed");
                    return;
                }
                Err(e) => debug!(error = %e, "undecodable autopilot frame dropped"),
            }
        }
    });
    (rx, h)
}

#[instrument(name = "link", skip_all, fields(uav = t.id, link = %t.link))]
async fn link_task(mut t: LinkTask) {
    let mut attempt = 0u32;
    loop {
        let conn = tokio::select! {
            _ = t.cancel.cancelled() => return,
            c = link::connect(&t.link, t.id, t.signing) => c,
        };
        let conn = match conn {
            Ok((c, peer)) => {
                match peer {
                    Some(p) => {
                        info!(autopilot_addr = %p, "autopilot link open, locked onto the autopilot's address")
                    }
                    None => info!("autopilot link open"),
                }
                Arc::new(c)
            }
            Err(e) => {
                attempt += 1;
                warn!(error = %e, attempt, "cannot open the autopilot link; retrying");
                tokio::select! {
                    _ = t.cancel.cancelled() => return,
                    _ = tokio::time::sleep(t.clock.wall(1.0)) => continue,
                }
            }
        };
        let (mut frames, reader) = spawn_reader(conn.clone());
        let opened_s = t.clock.now_s();
        let mut tick = interval(&t.clock, 0.05);
        let lost = loop {
            tokio::select! {
                biased;
                _ = t.cancel.cancelled() => break false,
                Some((h, m)) = frames.recv() => t.on_frame(h, m).await,
                Some(sp) = t.setpoints.recv() => {
                    if t.driver.wants_setpoints() {
                        let now = t.clock.now_s();
                        let msg = match sp {
                            SetpointCmd::Accel(a) => t.driver.accel_setpoint(now, a),
                            SetpointCmd::ZeroVelocity => t.driver.zero_velocity_setpoint(now),
                        };
                        t.send(&conn, &msg).await;
                        t.driver.on_setpoint_sent(now);
                    }
                }
                _ = tick.tick() => {
                    let now = t.clock.now_s();
                    for m in t.driver.poll(now) {
                        t.send(&conn, &m).await;
                    }
                    t.forward_events().await;
                    t.log_drops_summary(now);
                    let heard = t.driver.heard_s().map_or(opened_s, |h| h.max(opened_s));
                    if now - heard > t.link_lost_s {
                        break true;
                    }
                }
            }
        };
        if lost {
            warn!(
                silent_s = t.link_lost_s,
                phase = ?t.driver.phase(),
                "autopilot link lost: no message; reconnecting"
            );
            reader.abort();
            t.driver.on_link_lost();
            continue;
        }
        t.shutdown(&conn, &mut frames).await;
        reader.abort();
        return;
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    Control(GoalSource),
    Hold(&'static str),
}

#[allow(clippy::too_many_arguments)]
#[instrument(name = "control", skip_all, fields(uav = core.uav_id()))]
async fn control_task(
    mut core: UavCore,
    clock: ScaledClock,
    control_hz: f64,
    mut link: mpsc::Receiver<LinkEvent>,
    mut swarm: mpsc::Receiver<(f64, SwarmMsg)>,
    setpoints: mpsc::Sender<SetpointCmd>,
    own: watch::Sender<Option<(UavState, f64)>>,
    out: ControlOutputs,
    cancel: CancellationToken,
) {
    let mut tick = interval(&clock, 1.0 / control_hz);
    let mut loop_stats = LoopStats::new(clock.wall(1.0 / control_hz));
    let mut mode = None;
    let mut drops_logged_s = 0.0f64;
    let mut drops_logged_total = 0u64;
    let mut autopilot_clock = AutopilotClock::default();
    let mut predictor = Predictor::default();
    // The autopilot link's round trip (TIMESYNC), s; half of it is the uplink delay.
    let mut rtt_s: Option<f64> = None;
    loop {
        tokio::select! {
            biased;
            _ = cancel.cancelled() => {
                loop_stats.log();
                return;
            }
            Some(ev) = link.recv() => match ev {
                LinkEvent::Fix { t_s, fix, timesync } => {
                    let measured_s = match timesync {
                        // Measured, so a constant delay is seen (never after the arrival).
                        Some((offset_s, rtt)) => {
                            if rtt_s.is_none_or(|r| (r - rtt).abs() > 0.02) {
                                info!(rtt_ms = format_args!("{:.0}", rtt * 1e3), "autopilot link delay (TIMESYNC)");
                            }
                            rtt_s = Some(rtt);
                            (fix.autopilot_time_s - offset_s).min(t_s)
                        }
                        None => autopilot_clock.measured_at(t_s, fix.autopilot_time_s),
                    };
                    core.on_own_state(measured_s, UavState {
                        pos_enu_m: fix.pos_enu_m,
                        vel_enu_mps: fix.vel_enu_mps,
                    })
                }
                LinkEvent::Driver(DriverEvent::Engaged { hold_enu_m }) => {
                    core.set_hold(hold_enu_m);
                    out.status.send_modify(|s| {
                        s.active = true;
                        s.released = None;
                    });
                }
                LinkEvent::Driver(DriverEvent::Released { custom_mode, armed }) => {
                    out.status.send_modify(|s| {
                        s.active = false;
                        s.released = Some((custom_mode, armed));
                    });
                }
            },
            Some((t_s, msg)) = swarm.recv() => {
                if let Err(reason) = core.admit(t_s, None, &msg) {
                    // Rate-limited: the 1st, 2nd, 4th, ... refusal of each reason (goals meant
                    // for other UAVs are routine and only counted).
                    let n = core.drops().get(reason);
                    if n.is_power_of_two() && reason != Refusal::NotForUs {
                        warn!(reason = reason.as_str(), count = n, msg = ?msg, "swarm message refused");
                    }
                }
            }
            _ = tick.tick() => {
                loop_stats.on_tick(tokio::time::Instant::now());
                let now = clock.now_s();
                if now - drops_logged_s >= DROPS_SUMMARY_S {
                    drops_logged_s = now;
                    let d = core.drops();
                    if d.total() != drops_logged_total {
                        drops_logged_total = d.total();
                        let by_reason: Vec<String> = d
                            .iter()
                            .filter(|(_, n)| *n > 0)
                            .map(|(r, n)| format!("{}={n}", r.as_str()))
                            .collect();
                        info!(total = d.total(), refused = %by_reason.join(" "), "swarm messages refused by the core");
                    }
                }
                let uplink_s = 0.5 * rtt_s.unwrap_or(0.0);
                let act_s = now + uplink_s;
                let own_at = |t: f64| core.own().map(|(s, m)| predictor.state_at(m, s, t, uplink_s));
                let own_at_act = own_at(act_s);
                let own_now = own_at(now);
                let too_slow = rtt_s.is_some_and(|r| r > MAX_LINK_RTT_S);
                let decision = core.step_at(now, act_s, own_at_act);
                // Beyond the delay it flies across, the daemon holds; its fix is still fresh.
                let delay_hold = too_slow && matches!(decision, Decision::Accel { .. });
                for e in core.take_events() {
                    match e {
                        NeighbourEvent::Lost { uav_id, last_enu_m } => warn!(neighbour = uav_id,
                            last = ?last_enu_m.as_slice(), "neighbour silent: avoided as a static vehicle"),
                        NeighbourEvent::Back { uav_id } => info!(neighbour = uav_id, "lost neighbour heard again"),
                        NeighbourEvent::Forgotten { uav_id } => info!(neighbour = uav_id, "lost neighbour forgotten"),
                    }
                }
                let (cmd, m) = match decision {
                    Decision::Accel { .. } if delay_hold => (SetpointCmd::ZeroVelocity, Mode::Hold("autopilot link too slow")),
                    Decision::Accel { command, source, .. } => {
                        (SetpointCmd::Accel(command.accel_enu_mps2), Mode::Control(source))
                    }
                    Decision::Hold(r) => (SetpointCmd::ZeroVelocity, Mode::Hold(match r {
                        HoldReason::NoPosition => "no position yet",
                        HoldReason::PositionStale { .. } => "position stale",
                    })),
                };
                // Only a vehicle that follows our setpoints acts on them (not before OFFBOARD /
                // GUIDED, nor during ArduPilot's own take-off, nor after a release).
                let following = out.status.borrow().active;
                predictor.on_sent(now, match cmd {
                    SetpointCmd::Accel(a) if following => Some(a),
                    _ => None,
                });
                if mode != Some(m) {
                    match m {
                        Mode::Control(GoalSource::Fresh) => info!(goal = "fresh", "control"),
                        Mode::Control(GoalSource::Extrapolated) => warn!(goal = "extrapolated", "goal stale: extrapolating with its velocity"),
                        Mode::Control(GoalSource::Override) => warn!(goal = "override", "following the operator's goal"),
                        Mode::Control(GoalSource::Hold) => info!(goal = "hold", "holding position (no goal)"),
                        Mode::Control(GoalSource::None) => info!(goal = "none", "no goal: avoidance only"),
                        Mode::Hold(reason) => warn!(reason, "failsafe: zero-velocity hold"),
                    }
                    mode = Some(m);
                }
                let hold = match m {
                    Mode::Hold(r) => Some(r),
                    Mode::Control(_) => None,
                };
                out.status.send_if_modified(|s| {
                    let changed = s.hold != hold;
                    s.hold = hold;
                    changed
                });
                out.counters.send_modify(|c| {
                    c.refused = core.drops().total();
                    c.hold_ticks += u64::from(hold.is_some());
                });
                // Published: our state as predicted for now (not the fix as it arrived, one
                // downlink delay old), while the fix is fresh.
                let fresh = matches!(m, Mode::Control(_)) || delay_hold;
                let mission_s = core.mission_s(now);
                own.send_replace(if fresh { own_now.map(|s| (s, mission_s)) } else { None });
                let _ = setpoints.try_send(cmd);
            }
        }
    }
}
