//! Gathers [`LinkFacts`] over the autopilot link exactly as the daemon opens it:
//! [`crate::link::connect`] (locked UDP socket, MAVLink 2 only, the fleet key when
//! `sign_autopilot_links`) and the daemon's [`Driver`] in `wait_for_pilot` mode, which sends our
//! HEARTBEAT, asks for the position stream, runs TIMESYNC, answers the autopilot's, filters
//! frames to our autopilot and maps positions into the fleet frame. Preflight adds only
//! requests: AUTOPILOT_VERSION, GPS_RAW_INT, GPS_GLOBAL_ORIGIN and HOME_POSITION
//! (MAV_CMD_REQUEST_MESSAGE), PARAM_REQUEST_READ, extra TIMESYNC, and (disarmed only) the
//! daemon's OFFBOARD/GUIDED request followed by the previous mode.
//!
//! Its clock is the Unix time, so its TIMESYNC requests, whose answers reach every client of a
//! shared port, look like answers to nothing (a negative round trip) to a daemon that runs.

use super::judge::{LinkFacts, ModeTry};
use super::session::{spawn_reader, Session};
use super::{GATHER_S, HEARTBEAT_WAIT_S, TIMESYNC_SAMPLES};
use crate::fleet::config::StartupMode;
use crate::fleet::FleetConfig;
use crate::link;
use crate::link::delay::LinkDelay;
use crate::link::driver::{Autopilot, Driver, DriverConfig};
use mavlink::dialects::ardupilotmega::*;
use mavlink::{AsyncMavConnection, MAVLinkMessageRaw, Message, MessageData};
use std::sync::Arc;
use std::time::Duration;

/// What to gather.
#[derive(Debug, Clone, Copy)]
pub struct GatherOptions {
    /// Wait this long for the first heartbeat, s.
    pub heartbeat_wait_s: f64,
    /// Gather this long after it, s.
    pub gather_s: f64,
    /// Try the control mode on a disarmed vehicle.
    pub try_mode: bool,
}

impl Default for GatherOptions {
    fn default() -> Self {
        GatherOptions {
            heartbeat_wait_s: HEARTBEAT_WAIT_S,
            gather_s: GATHER_S,
            try_mode: true,
        }
    }
}

pub(super) fn unix_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Gathers the facts of UAV `id`'s autopilot link (`id` must be in `fleet`).
pub async fn gather_link(fleet: &FleetConfig, id: u8, opt: &GatherOptions) -> LinkFacts {
    let Some(uav) = fleet.uav(id) else {
        return LinkFacts::new("?");
    };
    let mut facts = LinkFacts::new(&uav.link);
    let key = fleet.autopilot_key();
    facts.signed = key.is_some();
    let Some(mut cfg) = DriverConfig::from_fleet(fleet, id) else {
        return facts;
    };
    cfg.startup = StartupMode::WaitForPilot;
    let wait = Duration::from_secs_f64(opt.heartbeat_wait_s);
    let conn = match tokio::time::timeout(wait, link::connect(&uav.link, id, key)).await {
        Err(_) => None,
        Ok(Err(e)) => {
            facts.open_error = Some(e.to_string());
            return facts;
        }
        Ok(Ok((c, _))) => Some(c),
    };
    if let Some(conn) = conn {
        let conn = Arc::new(conn);
        let (frames, reader) = spawn_reader(conn.clone());
        let mut s = Session {
            id,
            conn,
            frames,
            reader,
            driver: Driver::new(cfg),
            origin: cfg.origin,
            facts,
            acks: Vec::new(),
            text: None,
        };
        s.run_until(
            opt.heartbeat_wait_s,
            |s| s.facts.heartbeat.is_some(),
            |_| Vec::new(),
        )
        .await;
        if let Some(hb) = s.facts.heartbeat {
            let names = super::params::names(hb.autopilot);
            let mut ticks = 0u32;
            s.run_until(
                opt.gather_s,
                |s| s.complete(names),
                |s| {
                    ticks += 1;
                    let mut out = if ticks % 20 == 1 {
                        s.requests(names)
                    } else {
                        Vec::new()
                    };
                    if s.driver.delay().samples() < TIMESYNC_SAMPLES && ticks % 2 == 0 {
                        out.push(MavMessage::TIMESYNC(TIMESYNC_DATA {
                            tc1: 0,
                            ts1: LinkDelay::request_ts1(unix_s()),
                            ..Default::default()
                        }));
                    }
                    out
                },
            )
            .await;
            let d = s.driver.delay();
            s.facts.rtt = d
                .rtt_s()
                .zip(d.rtt_max_s())
                .map(|(m, x)| (m, x, d.samples()));
            s.facts.mode = if opt.try_mode {
                s.try_mode().await
            } else {
                ModeTry::NotTried("--no-mode-check".into())
            };
        }
        s.reader.abort();
        facts = s.facts;
        if facts.heartbeat.is_some() {
            return facts;
        }
    }
    probe(&uav.link, id, opt, &mut facts).await;
    facts
}

/// No heartbeat on the link as the daemon opens it: listen again without the key and the
/// version filter, to tell a wrong key, MAVLink 1 or another system id from silence.
async fn probe(link_str: &str, id: u8, opt: &GatherOptions, facts: &mut LinkFacts) {
    let wait = Duration::from_secs_f64(opt.heartbeat_wait_s.min(3.0));
    let Ok(Ok((mut conn, _))) = tokio::time::timeout(wait, link::connect(link_str, id, None)).await
    else {
        return;
    };
    conn.set_allow_recv_any_version(true);
    let deadline = tokio::time::Instant::now() + wait;
    let mut v1 = false;
    let mut v2 = false;
    while let Ok(Ok(raw)) = tokio::time::timeout_at(deadline, conn.recv_raw()).await {
        if raw.message_id() != HEARTBEAT_DATA::ID {
            continue;
        }
        let Ok(MavMessage::HEARTBEAT(hb)) =
            MavMessage::parse(raw.version(), raw.message_id(), raw.payload())
        else {
            continue;
        };
        if Autopilot::from_heartbeat(hb.autopilot).is_none() {
            continue;
        }
        if raw.system_id() != id as u32 {
            facts.other_autopilots.insert(raw.system_id() as u8);
            continue;
        }
        match &raw {
            MAVLinkMessageRaw::V1(_) => v1 = true,
            MAVLinkMessageRaw::V2(r) => {
                v2 = true;
                let signed = r.incompatibility_flags() & 1 != 0;
                if facts.signed || signed {
                    facts.heard_without_key = Some(signed);
                }
            }
        }
    }
    facts.mavlink1_only = v1 && !v2;
}
