//! The swarm wire format: [`SwarmMsg`] as MAVLink 2 frames (ardupilotmega dialect), sans-io.
//!
//! | message | MAVLink | from | notes |
//! | --- | --- | --- | --- |
//! | `State` | LOCAL_POSITION_NED | (uav id, 191 ONBOARD_COMPUTER) | fleet NED; `uav_id` = sender system id; `time_boot_ms` = the daemon's mission clock |
//! | `Goal` | SET_POSITION_TARGET_LOCAL_NED | coordinator (or operator) | target (uav id, 191), MAV_FRAME_LOCAL_NED = fleet NED, type_mask 0x0DC0 (position + velocity); from the coordinator `time_boot_ms` = mission clock (ms since the barrier started) |
//! | `Obstacle` | OBSTACLE_DISTANCE_3D | anyone (unsigned fleets: a fleet member from its address, or the operator; see `UdpSwarm::set_allowlist`) | fleet NED, MAV_FRAME_LOCAL_NED, radius in `min_distance` (and `max_distance`) |
//! | `Heartbeat` | HEARTBEAT | anyone | MAV_TYPE_ONBOARD_CONTROLLER from component 191, MAV_TYPE_GCS otherwise; `system_status` ACTIVE (in control), CRITICAL (in control, holding for a failsafe) or STANDBY |
//! | `Status` | STATUSTEXT | anyone | severity and text; `id` 0, `chunk_seq` 0 (one line per frame) |
//! | `Counters` | SYS_STATUS | anyone | `errors_comm`, `drop_rate_comm`, `errors_count1..3` (see [`Counters`]), saturating at 65,535 |
//!
//! Floats travel as f32: positions keep ~1e-7 relative precision (under 1 mm within 10 km of the
//! fleet origin). Every frame sent is MAVLink 2, signed (link id 0) when a key is set.
//!
//! **Decoding** works on whole datagrams ([`SwarmCodec::decode`]): every valid frame in it is
//! delivered, and whatever is not (junk, a bad frame, a refused one) makes the datagram count as
//! *one* drop, under the first reason met, however long it is. After junk the decoder
//! resynchronises on the next start byte, at most [`MAX_RESYNC`] times per datagram (the rest of
//! a datagram that fails more often is part of the same drop): our senders put one frame per
//! datagram, so that bound only ever cuts floods short.
//!
//! **Signing** (with a key): unsigned frames (MAVLink 1 included) and frames signed with another
//! key are dropped. Signature timestamps (10 µs units since 2015-01-01 UTC) are checked against
//! the codec's [`SigningClock`] (the wall clock, or a manual one in tests), *after* the signature:
//! - more than [`FUTURE_TOLERANCE`] (10 s) ahead of our clock: dropped
//!   ([`DropReason::FutureTimestamp`]) and *nothing is stored*, so one such frame cannot make
//!   every later legitimate frame of its stream look like a replay; a key holder whose clock was
//!   ahead and steps back loses at most that much;
//! - a known (link id, system, component) stream: the timestamp must be newer than its last
//!   accepted one ([`DropReason::Replay`]);
//! - a new stream: the timestamp must be at least the codec's creation (the process start, for
//!   the transports) minus [`NEW_STREAM_SKEW`] (5 s, for senders whose clock lags ours) and not
//!   more than [`NEW_STREAM_WINDOW`] (60 s) behind our clock. So a frame captured before a
//!   restart cannot be replayed to the restarted process; a sender lagging more than 5 s is
//!   accepted once its clock passes our start minus 5 s.
//!
//! Fleets larger than 254 UAVs (MAVLink system ids) are split into several networks, one
//! coordinator and one UDP port range each.

use super::msg::{Counters, StatusText, SwarmMsg};
use crate::geom::{enu_to_ned, ned_to_enu, Vec3};
use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavDistanceSensor, MavFrame, MavMessage, MavModeFlag, MavSeverity, MavState,
    MavType, PositionTargetTypemask, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
    OBSTACLE_DISTANCE_3D_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA, STATUSTEXT_DATA,
    SYS_STATUS_DATA,
};
use mavlink::{calculate_crc, MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message};
use std::collections::HashMap;
use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// MAV_COMP_ID_ONBOARD_COMPUTER: the component of every UAV daemon.
pub const COMP_ONBOARD_COMPUTER: u8 = 191;
/// MAV_COMP_ID_MISSIONPLANNER: the coordinator's component.
pub const COMP_MISSIONPLANNER: u8 = 190;
/// Goals carry position and velocity; acceleration, yaw and yaw rate are ignored.
pub const GOAL_TYPE_MASK: u16 = 0x0DC0;

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
const IFLAG_SIGNED: u8 = 0x01;
const SIGNATURE_LEN: usize = 13;
const MAX_FRAME: usize = mavlink::consts::MAX_FRAME_SIZE;
/// Signing timestamp units per second (they count 10 µs).
pub const SIGNING_UNITS_PER_S: u64 = 100_000;
/// A new signed stream may start at most this long (one minute) before our clock.
pub const NEW_STREAM_WINDOW: u64 = 60 * SIGNING_UNITS_PER_S;
/// A new signed stream may start at most this long (5 s) before the codec was created (the
/// process start): the clock skew tolerated without delay between a sender and us.
pub const NEW_STREAM_SKEW: u64 = 5 * SIGNING_UNITS_PER_S;
/// A signed frame more than this far (10 s) ahead of our clock is refused, and stores nothing.
pub const FUTURE_TOLERANCE: u64 = 10 * SIGNING_UNITS_PER_S;
/// Failed frame starts the decoder resynchronises after, per datagram.
pub const MAX_RESYNC: usize = 16;

/// Who a codec speaks as.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Identity {
    pub system_id: u8,
    pub component_id: u8,
}

impl Identity {
    /// A UAV daemon: (uav id, MAV_COMP_ID_ONBOARD_COMPUTER).
    pub fn uav(id: u8) -> Self {
        Identity {
            system_id: id,
            component_id: COMP_ONBOARD_COMPUTER,
        }
    }

    /// The coordinator: (its system id, MAV_COMP_ID_MISSIONPLANNER).
    pub fn coordinator(system_id: u8) -> Self {
        Identity {
            system_id,
            component_id: COMP_MISSIONPLANNER,
        }
    }
}

/// The sender of a decoded frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Header {
    pub system_id: u8,
    pub component_id: u8,
}

/// Why a frame (or a run of bytes) was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DropReason {
    /// Not a frame: junk, truncated, unknown incompatibility flags, undecodable payload.
    Malformed,
    /// The checksum does not match.
    BadCrc,
    /// A key is set but the frame is unsigned (or MAVLink 1).
    Unsigned,
    /// Signed with another key (or tampered with).
    BadSignature,
    /// A correctly signed frame whose timestamp is not newer than its stream's last one, or a new
    /// stream starting before this process did (see the module doc).
    Replay,
    /// A correctly signed frame timestamped too far in the future (see [`FUTURE_TOLERANCE`]).
    FutureTimestamp,
    /// A valid frame from an address its sender is not configured at (unsigned fleets; see
    /// `UdpSwarm::set_allowlist`), or from a system the fleet does not know.
    SenderAddress,
    /// A valid frame we do not use: another message, frame, mask or sender component, or a
    /// message id outside the dialect.
    Unsupported,
    /// NaN or infinity in a field.
    NonFinite,
}

impl DropReason {
    /// Every reason, in [`DropReason::index`] order.
    pub const ALL: [DropReason; 9] = [
        DropReason::Malformed,
        DropReason::BadCrc,
        DropReason::Unsigned,
        DropReason::BadSignature,
        DropReason::Replay,
        DropReason::FutureTimestamp,
        DropReason::SenderAddress,
        DropReason::Unsupported,
        DropReason::NonFinite,
    ];

    /// Dense index 0..9.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Lower-case name for logs.
    pub fn as_str(self) -> &'static str {
        match self {
            DropReason::Malformed => "malformed",
            DropReason::BadCrc => "bad_crc",
            DropReason::Unsigned => "unsigned",
            DropReason::BadSignature => "bad_signature",
            DropReason::Replay => "replay",
            DropReason::FutureTimestamp => "future_timestamp",
            DropReason::SenderAddress => "sender_address",
            DropReason::Unsupported => "unsupported",
            DropReason::NonFinite => "non_finite",
        }
    }
}

impl std::fmt::Display for DropReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One decoded frame's verdict.
pub type Decoded = Result<(Header, SwarmMsg), DropReason>;

/// A message accepted from a datagram, with the bytes of its frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Accepted {
    pub header: Header,
    pub msg: SwarmMsg,
    /// The frame's bytes within the datagram (for recording it).
    pub frame: Range<usize>,
}

/// What one datagram held: the messages accepted and, when anything else was in it, why the
/// datagram counts as a drop (the first reason met; counted once whatever else followed).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Datagram {
    pub accepted: Vec<Accepted>,
    pub dropped: Option<DropReason>,
}

impl Datagram {
    fn drop(&mut self, reason: DropReason) {
        self.dropped.get_or_insert(reason);
    }
}

/// Where a codec reads the MAVLink signing time: 10 µs units since 2015-01-01 UTC.
#[derive(Debug, Clone, Default)]
pub enum SigningClock {
    /// The system's wall clock.
    #[default]
    Wall,
    /// A value its owner sets (deterministic tests; share the `Arc` to move it).
    Manual(Arc<AtomicU64>),
}

impl SigningClock {
    /// A manual clock reading `t` (signing units).
    pub fn manual(t: u64) -> Self {
        SigningClock::Manual(Arc::new(AtomicU64::new(t)))
    }

    /// Sets a manual clock (a wall clock ignores it).
    pub fn set(&self, t: u64) {
        if let SigningClock::Manual(a) = self {
            a.store(t, Ordering::Relaxed);
        }
    }

    /// The time now, in signing units.
    pub fn now(&self) -> u64 {
        match self {
            SigningClock::Wall => wall_timestamp(),
            SigningClock::Manual(a) => a.load(Ordering::Relaxed),
        }
    }
}

/// Encoder and decoder of one swarm endpoint. Encoding keeps the sequence number (and the
/// signing timestamp); decoding keeps the per-stream signature timestamps for replay checks.
pub struct SwarmCodec {
    identity: Identity,
    seq: u8,
    key: Option<[u8; 32]>,
    clock: SigningClock,
    /// The clock when the codec was made: new streams may not start (much) before it.
    started: u64,
    /// The last signature timestamp sent (each frame gets a newer one).
    last_sent: u64,
    /// Last accepted signature timestamp per (link id, system id, component id).
    streams: HashMap<(u8, u8, u8), u64>,
}

impl std::fmt::Debug for SwarmCodec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SwarmCodec")
            .field("identity", &self.identity)
            .field("signed", &self.key.is_some())
            .finish()
    }
}

impl SwarmCodec {
    /// A codec speaking as `identity` on the wall clock; with `signing_key`, signs everything it
    /// sends and requires valid signatures on everything it receives.
    pub fn new(identity: Identity, signing_key: Option<[u8; 32]>) -> Self {
        Self::with_clock(identity, signing_key, SigningClock::Wall)
    }

    /// [`SwarmCodec::new`] on `clock`; its reading now is the start new streams are checked
    /// against.
    pub fn with_clock(
        identity: Identity,
        signing_key: Option<[u8; 32]>,
        clock: SigningClock,
    ) -> Self {
        let started = clock.now();
        SwarmCodec {
            identity,
            seq: 0,
            key: signing_key,
            clock,
            started,
            last_sent: 0,
            streams: HashMap::new(),
        }
    }

    /// Who this codec speaks as.
    pub fn identity(&self) -> Identity {
        self.identity
    }

    /// True when a signing key is set.
    pub fn is_signed(&self) -> bool {
        self.key.is_some()
    }

    /// The MAVLink message a swarm message travels as.
    pub fn to_mavlink(&self, msg: &SwarmMsg) -> MavMessage {
        match *msg {
            SwarmMsg::State {
                time_boot_ms,
                pos_enu_m,
                vel_enu_mps,
                ..
            } => {
                let p = enu_to_ned(pos_enu_m);
                let v = enu_to_ned(vel_enu_mps);
                MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    time_boot_ms,
                    x: p.x as f32,
                    y: p.y as f32,
                    z: p.z as f32,
                    vx: v.x as f32,
                    vy: v.y as f32,
                    vz: v.z as f32,
                })
            }
            SwarmMsg::Goal {
                uav_id,
                time_boot_ms,
                pos_enu_m,
                vel_enu_mps,
                ..
            } => {
                let p = enu_to_ned(pos_enu_m);
                let v = enu_to_ned(vel_enu_mps);
                MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
                    time_boot_ms,
                    x: p.x as f32,
                    y: p.y as f32,
                    z: p.z as f32,
                    vx: v.x as f32,
                    vy: v.y as f32,
                    vz: v.z as f32,
                    afx: 0.0,
                    afy: 0.0,
                    afz: 0.0,
                    yaw: 0.0,
                    yaw_rate: 0.0,
                    type_mask: PositionTargetTypemask::from_bits_truncate(GOAL_TYPE_MASK),
                    target_system: uav_id,
                    target_component: COMP_ONBOARD_COMPUTER,
                    coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
                })
            }
            SwarmMsg::Obstacle {
                obstacle_id,
                time_boot_ms,
                pos_enu_m,
                radius_m,
            } => {
                let p = enu_to_ned(pos_enu_m);
                MavMessage::OBSTACLE_DISTANCE_3D(OBSTACLE_DISTANCE_3D_DATA {
                    time_boot_ms,
                    x: p.x as f32,
                    y: p.y as f32,
                    z: p.z as f32,
                    min_distance: radius_m as f32,
                    max_distance: radius_m as f32,
                    obstacle_id,
                    sensor_type: MavDistanceSensor::MAV_DISTANCE_SENSOR_UNKNOWN,
                    frame: MavFrame::MAV_FRAME_LOCAL_NED,
                })
            }
            SwarmMsg::Status { severity, text, .. } => MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity: severity_of(severity),
                text: text.0.into(),
                ..Default::default()
            }),
            SwarmMsg::Counters { counters: c, .. } => {
                let sat = |n: u64| n.min(u64::from(u16::MAX)) as u16;
                MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                    drop_rate_comm: c.swarm_drop_rate_cpct.min(10_000),
                    errors_comm: sat(c.swarm_dropped),
                    errors_count1: sat(c.link_dropped),
                    errors_count2: sat(c.refused),
                    errors_count3: sat(c.hold_ticks),
                    battery_remaining: -1,
                    current_battery: -1,
                    voltage_battery: u16::MAX,
                    ..Default::default()
                })
            }
            SwarmMsg::Heartbeat {
                active, holding, ..
            } => MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: if self.identity.component_id == COMP_ONBOARD_COMPUTER {
                    MavType::MAV_TYPE_ONBOARD_CONTROLLER
                } else {
                    MavType::MAV_TYPE_GCS
                },
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: match (active, holding) {
                    (true, false) => MavState::MAV_STATE_ACTIVE,
                    (true, true) => MavState::MAV_STATE_CRITICAL,
                    (false, _) => MavState::MAV_STATE_STANDBY,
                },
                mavlink_version: 3,
            }),
        }
    }

    /// One MAVLink 2 frame carrying `msg`, signed when a key is set. The sender is this codec's
    /// identity (a `State`'s `uav_id`, a `Goal`'s `from_system_id` and a `Heartbeat`'s
    /// `system_id` are not sent separately: the receiver takes them from the frame's system id).
    pub fn encode(&mut self, msg: &SwarmMsg) -> Vec<u8> {
        let mav = self.to_mavlink(msg);
        self.encode_mavlink(&mav)
    }

    /// One MAVLink 2 frame carrying any dialect message (tests use it to send what we do not).
    pub fn encode_mavlink(&mut self, mav: &MavMessage) -> Vec<u8> {
        let header = MavHeader {
            system_id: self.identity.system_id as u32,
            component_id: self.identity.component_id,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        let mut raw = MAVLinkV2MessageRaw::new();
        match &self.key {
            Some(key) => {
                raw.serialize_message_for_signing(header, mav);
                // Strictly increasing, on our clock (the MAVLink signing rules).
                let ts = self.clock.now().max(self.last_sent + 1);
                self.last_sent = ts;
                raw.signature_timestamp_bytes_mut()
                    .copy_from_slice(&ts.to_le_bytes()[..6]);
                *raw.signature_link_id_mut() = 0;
                let mut sig = [0u8; 6];
                raw.calculate_signature(key, &mut sig);
                raw.signature_value_mut().copy_from_slice(&sig);
            }
            None => raw.serialize_message(header, mav),
        }
        raw.raw_bytes().to_vec()
    }

    /// Decodes one datagram: every valid frame in it is accepted; anything else makes it one
    /// drop (see the module doc).
    pub fn decode(&mut self, datagram: &[u8]) -> Datagram {
        let mut out = Datagram::default();
        let buf = datagram;
        let mut i = 0;
        let mut resyncs = 0;
        let is_stx = |b: &u8| *b == STX_V1 || *b == STX_V2;
        while i < buf.len() {
            if !is_stx(&buf[i]) {
                out.drop(DropReason::Malformed);
                match buf[i..].iter().position(is_stx) {
                    Some(k) => i += k,
                    None => break,
                }
                continue;
            }
            match self.frame_at(&buf[i..]) {
                Ok((len, verdict)) => {
                    match verdict {
                        Ok((header, msg)) => out.accepted.push(Accepted {
                            header,
                            msg,
                            frame: i..i + len,
                        }),
                        Err(reason) => out.drop(reason),
                    }
                    i += len;
                }
                Err(reason) => {
                    out.drop(reason);
                    resyncs += 1;
                    if resyncs >= MAX_RESYNC {
                        break;
                    }
                    i += 1;
                }
            }
        }
        out
    }

    /// The frame at the start of `b`: Ok((length, verdict)) once a frame is delimited and its
    /// CRC checks, Err when no valid frame starts here (resynchronise).
    fn frame_at(&mut self, b: &[u8]) -> Result<(usize, Decoded), DropReason> {
        let v2 = b[0] == STX_V2;
        let (hdr_len, min) = if v2 { (10, 12) } else { (6, 8) };
        if b.len() < min {
            return Err(DropReason::Malformed);
        }
        let plen = b[1] as usize;
        let signed = v2 && b[2] & IFLAG_SIGNED != 0;
        if v2 && b[2] & !IFLAG_SIGNED != 0 {
            return Err(DropReason::Malformed);
        }
        let len = hdr_len + plen + 2 + if signed { SIGNATURE_LEN } else { 0 };
        if b.len() < len {
            return Err(DropReason::Malformed);
        }
        let (sys, comp, msgid) = if v2 {
            (b[5], b[6], u32::from_le_bytes([b[7], b[8], b[9], 0]))
        } else {
            (b[3], b[4], b[5] as u32)
        };
        let crc_end = hdr_len + plen;
        let Some(extra) = extra_crc(msgid) else {
            // Unknown id: the CRC cannot be checked, so the length cannot be trusted either.
            return Err(DropReason::Unsupported);
        };
        let crc = u16::from_le_bytes([b[crc_end], b[crc_end + 1]]);
        if crc != calculate_crc(&b[1..crc_end], extra) {
            return Err(DropReason::BadCrc);
        }
        if let Some(key) = &self.key {
            if !signed {
                return Ok((len, Err(DropReason::Unsigned)));
            }
            let mut bytes = [0u8; MAX_FRAME];
            bytes[..len].copy_from_slice(&b[..len]);
            let raw = MAVLinkV2MessageRaw::from_bytes_unparsed(bytes);
            let mut sig = [0u8; 6];
            raw.calculate_signature(key, &mut sig);
            if sig[..] != *raw.signature_value() {
                return Ok((len, Err(DropReason::BadSignature)));
            }
            let stream = (raw.signature_link_id(), sys, comp);
            if let Err(reason) = self.check_timestamp(stream, raw.signature_timestamp()) {
                return Ok((len, Err(reason)));
            }
        }
        let header = Header {
            system_id: sys,
            component_id: comp,
        };
        let version = if v2 {
            MavlinkVersion::V2
        } else {
            MavlinkVersion::V1
        };
        let payload = &b[hdr_len..crc_end];
        let verdict = match MavMessage::parse(version, msgid, payload) {
            Ok(mav) => from_mavlink(header, &mav).map(|m| (header, m)),
            Err(_) => Err(DropReason::Malformed),
        };
        Ok((len, verdict))
    }
}

impl SwarmCodec {
    /// The timestamp rules of the module doc; stores the timestamp only when it is accepted.
    fn check_timestamp(&mut self, stream: (u8, u8, u8), ts: u64) -> Result<(), DropReason> {
        let now = self.clock.now();
        if ts > now.saturating_add(FUTURE_TOLERANCE) {
            return Err(DropReason::FutureTimestamp);
        }
        let fresh = match self.streams.get(&stream) {
            Some(&last) => ts > last,
            None => {
                ts >= self.started.saturating_sub(NEW_STREAM_SKEW)
                    && ts.saturating_add(NEW_STREAM_WINDOW) >= now
            }
        };
        if !fresh {
            return Err(DropReason::Replay);
        }
        self.streams.insert(stream, ts);
        Ok(())
    }
}

/// Signing units for a Unix time in microseconds.
pub fn signing_units_from_unix_us(unix_us: u128) -> u64 {
    (unix_us.saturating_sub(1_420_070_400u128 * 1_000_000) / 10) as u64
}

fn extra_crc(msgid: u32) -> Option<u8> {
    MavMessage::default_message_from_id(msgid).map(|_| MavMessage::extra_crc(msgid))
}

/// The MAVLink signing clock: 10 us units since 2015-01-01 UTC.
pub fn wall_timestamp() -> u64 {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_micros())
        .unwrap_or(0);
    signing_units_from_unix_us(now)
}

fn finite(xs: &[f32]) -> Result<(), DropReason> {
    if xs.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(DropReason::NonFinite)
    }
}

/// MAV_SEVERITY from its number (0 emergency .. 7 debug; larger numbers read as debug).
fn severity_of(n: u8) -> MavSeverity {
    use MavSeverity::*;
    [
        MAV_SEVERITY_EMERGENCY,
        MAV_SEVERITY_ALERT,
        MAV_SEVERITY_CRITICAL,
        MAV_SEVERITY_ERROR,
        MAV_SEVERITY_WARNING,
        MAV_SEVERITY_NOTICE,
        MAV_SEVERITY_INFO,
        MAV_SEVERITY_DEBUG,
    ][usize::from(n.min(7))]
}

fn vec_ned(x: f32, y: f32, z: f32) -> Vec3 {
    ned_to_enu(Vec3::new(x as f64, y as f64, z as f64))
}

/// The swarm message a decoded MAVLink message stands for, or why it is not one.
pub fn from_mavlink(header: Header, mav: &MavMessage) -> Result<SwarmMsg, DropReason> {
    match mav {
        MavMessage::LOCAL_POSITION_NED(d) => {
            // Only daemons speak for the fleet frame; an autopilot's LOCAL_POSITION_NED is in its
            // own EKF frame.
            if header.component_id != COMP_ONBOARD_COMPUTER {
                return Err(DropReason::Unsupported);
            }
            finite(&[d.x, d.y, d.z, d.vx, d.vy, d.vz])?;
            Ok(SwarmMsg::State {
                uav_id: header.system_id,
                time_boot_ms: d.time_boot_ms,
                pos_enu_m: vec_ned(d.x, d.y, d.z),
                vel_enu_mps: vec_ned(d.vx, d.vy, d.vz),
            })
        }
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) => {
            // Position and velocity must both be used (the ignore bits 0..=5 clear).
            let pv_used = d.type_mask.bits() & 0x3F == 0;
            if d.coordinate_frame != MavFrame::MAV_FRAME_LOCAL_NED
                || !pv_used
                || d.target_component != COMP_ONBOARD_COMPUTER
            {
                return Err(DropReason::Unsupported);
            }
            finite(&[d.x, d.y, d.z, d.vx, d.vy, d.vz])?;
            Ok(SwarmMsg::Goal {
                uav_id: d.target_system,
                from_system_id: header.system_id,
                time_boot_ms: d.time_boot_ms,
                pos_enu_m: vec_ned(d.x, d.y, d.z),
                vel_enu_mps: vec_ned(d.vx, d.vy, d.vz),
            })
        }
        MavMessage::OBSTACLE_DISTANCE_3D(d) => {
            if d.frame != MavFrame::MAV_FRAME_LOCAL_NED {
                return Err(DropReason::Unsupported);
            }
            finite(&[d.x, d.y, d.z, d.min_distance])?;
            if d.min_distance < 0.0 {
                return Err(DropReason::Malformed);
            }
            Ok(SwarmMsg::Obstacle {
                obstacle_id: d.obstacle_id,
                time_boot_ms: d.time_boot_ms,
                pos_enu_m: vec_ned(d.x, d.y, d.z),
                radius_m: d.min_distance as f64,
            })
        }
        MavMessage::HEARTBEAT(d) => Ok(SwarmMsg::Heartbeat {
            system_id: header.system_id,
            active: matches!(
                d.system_status,
                MavState::MAV_STATE_ACTIVE | MavState::MAV_STATE_CRITICAL
            ),
            holding: d.system_status == MavState::MAV_STATE_CRITICAL,
        }),
        MavMessage::STATUSTEXT(d) => Ok(SwarmMsg::Status {
            system_id: header.system_id,
            severity: d.severity as u8,
            text: StatusText(<[u8; 50]>::from(d.text)),
        }),
        MavMessage::SYS_STATUS(d) => Ok(SwarmMsg::Counters {
            system_id: header.system_id,
            counters: Counters {
                swarm_dropped: d.errors_comm.into(),
                swarm_drop_rate_cpct: d.drop_rate_comm.min(10_000),
                link_dropped: d.errors_count1.into(),
                refused: d.errors_count2.into(),
                hold_ticks: d.errors_count3.into(),
            },
        }),
        _ => Err(DropReason::Unsupported),
    }
}

#[cfg(test)]
mod tests;
