//! The daemon's link task: the MAVLink connection to the autopilot (a reader sub-task forwards
//! frames), the driver's startup sequence, the latest setpoint streamed; reconnects a silent
//! link; on cancellation the shutdown sequence.

use super::{interval, LinkEvent, SetpointCmd, DROPS_SUMMARY_S, SHUTDOWN_TIMEOUT_S};
use crate::clock::ScaledClock;
use crate::link::driver::{Driver, DriverEvent};
use crate::link::drops::LinkDrops;
use crate::link::{self, AutopilotConnection};
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{AsyncMavConnection, MavHeader};
use std::sync::Arc;
use tokio::sync::{mpsc, watch};
use tokio_util::sync::CancellationToken;
use tracing::{debug, info, instrument, warn};

pub(super) struct LinkTask {
    pub id: u8,
    pub link: String,
    pub signing: Option<[u8; 32]>,
    pub driver: Driver,
    pub clock: ScaledClock,
    pub link_lost_s: f64,
    pub events: mpsc::Sender<LinkEvent>,
    pub setpoints: watch::Receiver<Option<SetpointCmd>>,
    pub cancel: CancellationToken,
    /// Records the autopilot link's frames, when asked.
    pub tlog: Option<crate::tlog::TlogSink>,
    /// The drop counts last logged, and when the last summary went out.
    pub drops_logged: LinkDrops,
    pub drops_summary: LinkDrops,
    pub drops_summary_s: f64,
    /// All drops so far, for the swarm task's Counters.
    pub drops_total: watch::Sender<u64>,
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
    // The reader logs under the link task's span (the daemon's `uav=N`).
    let h = tokio::spawn(tracing::Instrument::instrument(
        async move {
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
        },
        tracing::Span::current(),
    ));
    (rx, h)
}

#[instrument(name = "link", skip_all, fields(uav = t.id, link = %t.link))]
pub(super) async fn link_task(mut t: LinkTask) {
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
                Ok(()) = t.setpoints.changed() => {
                    let sp = *t.setpoints.borrow_and_update();
                    let now = t.clock.now_s();
                    let msg = match sp {
                        Some(SetpointCmd::Land) => {
                            t.driver.land(now);
                            None
                        }
                        Some(SetpointCmd::HoldMode) => {
                            t.driver.begin_shutdown(now);
                            None
                        }
                        _ if !t.driver.wants_setpoints() => None,
                        Some(SetpointCmd::Accel(a)) => Some(t.driver.accel_setpoint(now, a)),
                        Some(SetpointCmd::ZeroVelocity) => Some(t.driver.zero_velocity_setpoint(now)),
                        Some(SetpointCmd::Velocity(v)) => Some(t.driver.velocity_setpoint(now, v)),
                        None => None,
                    };
                    if let Some(msg) = msg {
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
