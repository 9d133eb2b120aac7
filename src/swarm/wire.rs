//! The swarm wire format: [`SwarmMsg`] as MAVLink 2 frames (ardupilotmega dialect), sans-io.
//!
//! | message | MAVLink | from | notes |
//! | --- | --- | --- | --- |
//! | `State` | LOCAL_POSITION_NED | (uav id, 191 ONBOARD_COMPUTER) | fleet NED; `uav_id` = sender system id; `time_boot_ms` = the daemon's mission clock |
//! | `Goal` | SET_POSITION_TARGET_LOCAL_NED | coordinator (or operator) | target (uav id, 191), MAV_FRAME_LOCAL_NED = fleet NED, type_mask 0x0DC0 (position + velocity); from the coordinator `time_boot_ms` = mission clock (ms since the barrier started) |
//! | `Obstacle` | OBSTACLE_DISTANCE_3D | anyone | fleet NED, MAV_FRAME_LOCAL_NED, radius in `min_distance` (and `max_distance`) |
//! | `Heartbeat` | HEARTBEAT | anyone | MAV_TYPE_ONBOARD_CONTROLLER from component 191, MAV_TYPE_GCS otherwise; `system_status` ACTIVE (in control) or STANDBY |
//!
//! Floats travel as f32: positions keep ~1e-7 relative precision (under 1 mm within 10 km of the
//! fleet origin). Every frame sent is MAVLink 2, signed (link id 0) when a key is set; with a key,
//! unsigned frames (MAVLink 1 included), frames signed with another key and replays (a signature
//! timestamp not newer than the last accepted one of the same (link id, system, component) stream,
//! or a new stream more than a minute older than the newest timestamp known) are dropped.
//!
//! Fleets larger than 254 UAVs (MAVLink system ids) are split into several networks, one
//! coordinator and one UDP port range each.

use super::msg::SwarmMsg;
use crate::geom::{enu_to_ned, ned_to_enu, Vec3};
use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavDistanceSensor, MavFrame, MavMessage, MavModeFlag, MavState, MavType,
    PositionTargetTypemask, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, OBSTACLE_DISTANCE_3D_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::{
    calculate_crc, MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message, SigningConfig,
    SigningData,
};
use std::collections::HashMap;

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
/// A new signed stream may start at most this much (10 us units: one minute) before the newest
/// timestamp known.
const NEW_STREAM_WINDOW: u64 = 60 * 100_000;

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
    /// A correctly signed frame whose timestamp is not newer than its stream's last one.
    Replay,
    /// A valid frame we do not use: another message, frame, mask or sender component, or a
    /// message id outside the dialect.
    Unsupported,
    /// NaN or infinity in a field.
    NonFinite,
}

impl DropReason {
    /// Every reason, in [`DropReason::index`] order.
    pub const ALL: [DropReason; 7] = [
        DropReason::Malformed,
        DropReason::BadCrc,
        DropReason::Unsigned,
        DropReason::BadSignature,
        DropReason::Replay,
        DropReason::Unsupported,
        DropReason::NonFinite,
    ];

    /// Dense index 0..7.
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

/// Encoder and decoder of one swarm endpoint. Encoding keeps the sequence number (and the
/// signing timestamp); decoding keeps the per-stream signature timestamps for replay checks.
pub struct SwarmCodec {
    identity: Identity,
    seq: u8,
    key: Option<[u8; 32]>,
    signer: Option<SigningData>,
    /// Last accepted signature timestamp per (link id, system id, component id).
    streams: HashMap<(u8, u8, u8), u64>,
    /// The newest timestamp known (accepted, sent or the wall clock).
    newest: u64,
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
    /// A codec speaking as `identity`; with `signing_key`, signs everything it sends and
    /// requires valid signatures on everything it receives.
    pub fn new(identity: Identity, signing_key: Option<[u8; 32]>) -> Self {
        SwarmCodec {
            identity,
            seq: 0,
            key: signing_key,
            signer: signing_key
                .map(|k| SigningData::from_config(SigningConfig::new(k, 0, true, false))),
            streams: HashMap::new(),
            newest: 0,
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
            SwarmMsg::Heartbeat { active, .. } => MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: if self.identity.component_id == COMP_ONBOARD_COMPUTER {
                    MavType::MAV_TYPE_ONBOARD_CONTROLLER
                } else {
                    MavType::MAV_TYPE_GCS
                },
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: if active {
                    MavState::MAV_STATE_ACTIVE
                } else {
                    MavState::MAV_STATE_STANDBY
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
        match &self.signer {
            Some(sd) => {
                raw.serialize_message_for_signing(header, mav);
                sd.sign_message(&mut raw);
                self.newest = self.newest.max(raw.signature_timestamp());
            }
            None => raw.serialize_message(header, mav),
        }
        raw.raw_bytes().to_vec()
    }

    /// Decodes every frame of one datagram. Junk between frames counts once per run.
    pub fn decode(&mut self, datagram: &[u8]) -> Vec<Decoded> {
        let mut out = Vec::new();
        let buf = datagram;
        let mut i = 0;
        while i < buf.len() {
            if buf[i] != STX_V1 && buf[i] != STX_V2 {
                while i < buf.len() && buf[i] != STX_V1 && buf[i] != STX_V2 {
                    i += 1;
                }
                out.push(Err(DropReason::Malformed));
                continue;
            }
            match self.frame_at(&buf[i..]) {
                Ok((len, verdict)) => {
                    out.push(verdict);
                    i += len;
                }
                Err(reason) => {
                    out.push(Err(reason));
                    i += 1;
                    while i < buf.len() && buf[i] != STX_V1 && buf[i] != STX_V2 {
                        i += 1;
                    }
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
            let ts = raw.signature_timestamp();
            let stream = (raw.signature_link_id(), sys, comp);
            let fresh = match self.streams.get(&stream) {
                Some(&last) => ts > last,
                None => ts + NEW_STREAM_WINDOW >= self.newest.max(wall_timestamp()),
            };
            if !fresh {
                return Ok((len, Err(DropReason::Replay)));
            }
            self.streams.insert(stream, ts);
            self.newest = self.newest.max(ts);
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

fn extra_crc(msgid: u32) -> Option<u8> {
    MavMessage::default_message_from_id(msgid).map(|_| MavMessage::extra_crc(msgid))
}

/// The MAVLink signing clock: 10 us units since 2015-01-01 UTC.
fn wall_timestamp() -> u64 {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_micros())
        .unwrap_or(0);
    (now.saturating_sub(1_420_070_400u128 * 1_000_000) / 10) as u64
}

fn finite(xs: &[f32]) -> Result<(), DropReason> {
    if xs.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(DropReason::NonFinite)
    }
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
            active: d.system_status == MavState::MAV_STATE_ACTIVE,
        }),
        _ => Err(DropReason::Unsupported),
    }
}

#[cfg(test)]
mod tests;
