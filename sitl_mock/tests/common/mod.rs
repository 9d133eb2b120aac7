//! A small MAVLink client for the integration tests, built on the `mavlink` crate alone (not on
//! sitl_mock's codec), over a real loopback UDP socket.
#![allow(dead_code)]

use mavlink::dialects::ardupilotmega::*;
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion, SigningConfig, SigningData};
use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::UdpSocket;
use tokio::time::{timeout, Instant};

/// How long any single wait may take before a test fails.
pub const WAIT: Duration = Duration::from_secs(10);

pub struct Client {
    pub sock: Arc<UdpSocket>,
    pub to: SocketAddr,
    pub signing: Option<Arc<SigningData>>,
    pub sysid: u8,
    seq: u8,
    pending: VecDeque<(MavHeader, MavMessage)>,
    /// Raw datagrams seen (for byte-level checks).
    pub raw: Vec<Vec<u8>>,
    pub keep_raw: bool,
}

pub fn signing(key: [u8; 32], link: u8) -> Arc<SigningData> {
    Arc::new(SigningData::from_config(SigningConfig::new(
        key, link, true, false,
    )))
}

pub fn encode(hdr: MavHeader, msg: &MavMessage, signing: Option<&SigningData>) -> Vec<u8> {
    let mut buf = Vec::new();
    mavlink::write_v2_msg_signed(&mut buf, hdr, msg, signing).expect("encode");
    buf
}

impl Client {
    pub async fn new(to: SocketAddr) -> Self {
        let sock = UdpSocket::bind("127.0.0.1:0").await.expect("bind client");
        Self {
            sock: Arc::new(sock),
            to,
            signing: None,
            sysid: 255,
            seq: 0,
            pending: VecDeque::new(),
            raw: Vec::new(),
            keep_raw: false,
        }
    }

    pub fn header(&mut self) -> MavHeader {
        self.seq = self.seq.wrapping_add(1);
        MavHeader {
            system_id: self.sysid as u32,
            component_id: 190,
            sequence: self.seq,
        }
    }

    pub async fn send(&mut self, msg: &MavMessage) {
        let h = self.header();
        let buf = encode(h, msg, self.signing.as_deref());
        self.sock.send_to(&buf, self.to).await.expect("send");
    }

    pub async fn send_raw(&self, bytes: &[u8]) {
        self.sock.send_to(bytes, self.to).await.expect("send raw");
    }

    pub async fn heartbeat(&mut self) {
        self.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            mavlink_version: 3,
            ..Default::default()
        }))
        .await;
    }

    /// Next message, or None after `d`.
    pub async fn recv(&mut self, d: Duration) -> Option<(MavHeader, MavMessage)> {
        let deadline = Instant::now() + d;
        loop {
            if let Some(m) = self.pending.pop_front() {
                return Some(m);
            }
            let mut buf = [0u8; 65536];
            let left = deadline.checked_duration_since(Instant::now())?;
            let (n, _) = timeout(left, self.sock.recv_from(&mut buf))
                .await
                .ok()?
                .ok()?;
            if self.keep_raw {
                self.raw.push(buf[..n].to_vec());
            }
            let mut r = MavlinkReader::new(&buf[..n]);
            while let Ok(m) =
                r.read_message_signed::<MavMessage>(MavlinkVersion::V2, self.signing.as_deref())
            {
                self.pending.push_back(m);
            }
        }
    }

    /// Waits until `f` returns Some for a message (up to `d`).
    pub async fn wait_for<T>(
        &mut self,
        d: Duration,
        mut f: impl FnMut(&MavHeader, &MavMessage) -> Option<T>,
    ) -> Option<T> {
        let deadline = Instant::now() + d;
        loop {
            let left = deadline.checked_duration_since(Instant::now())?;
            let (h, m) = self.recv(left).await?;
            if let Some(t) = f(&h, &m) {
                return Some(t);
            }
        }
    }

    pub async fn heartbeat_of(&mut self, sysid: u8) -> HEARTBEAT_DATA {
        self.wait_for(WAIT, |h, m| match m {
            MavMessage::HEARTBEAT(hb) if h.system_id == sysid as u32 => Some(hb.clone()),
            _ => None,
        })
        .await
        .expect("heartbeat")
    }

    pub async fn command(&mut self, target: u8, cmd: MavCmd, p: [f32; 7]) -> MavResult {
        self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command: cmd,
            target_system: target,
            target_component: 1,
            confirmation: 0,
        }))
        .await;
        self.wait_for(WAIT, |h, m| match m {
            MavMessage::COMMAND_ACK(a) if a.command == cmd && h.system_id == target as u32 => {
                Some(a.result)
            }
            _ => None,
        })
        .await
        .expect("command ack")
    }

    /// Latest LOCAL_POSITION_NED of `sysid` after this call.
    pub async fn local_position(&mut self, sysid: u8) -> LOCAL_POSITION_NED_DATA {
        self.wait_for(WAIT, |h, m| match m {
            MavMessage::LOCAL_POSITION_NED(p) if h.system_id == sysid as u32 => Some(p.clone()),
            _ => None,
        })
        .await
        .expect("LOCAL_POSITION_NED")
    }
}

/// SET_POSITION_TARGET_LOCAL_NED with an acceleration (NED) only: type_mask 0x0C3F.
pub fn accel_setpoint(target: u8, a_ned: [f32; 3]) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        afx: a_ned[0],
        afy: a_ned[1],
        afz: a_ned[2],
        type_mask: PositionTargetTypemask::from_bits_retain(0x0C3F),
        target_system: target,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    })
}

/// SET_POSITION_TARGET_LOCAL_NED with a velocity (NED) only: type_mask 0x0DC7.
pub fn velocity_setpoint(target: u8, v_ned: [f32; 3]) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        vx: v_ned[0],
        vy: v_ned[1],
        vz: v_ned[2],
        type_mask: PositionTargetTypemask::from_bits_retain(0x0DC7),
        target_system: target,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    })
}

/// Streams the setpoint held in `current` every `period` of wall time until it is set to None
/// (then the task ends).
pub fn spawn_streamer(
    sock: Arc<UdpSocket>,
    to: SocketAddr,
    signing: Option<Arc<SigningData>>,
    period: Duration,
    current: tokio::sync::watch::Receiver<Option<MavMessage>>,
) -> tokio::task::JoinHandle<u64> {
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(period);
        let mut seq = 100u8;
        let mut sent = 0;
        loop {
            tick.tick().await;
            let Some(msg) = current.borrow().clone() else {
                return sent;
            };
            seq = seq.wrapping_add(1);
            let h = MavHeader {
                system_id: 255,
                component_id: 190,
                sequence: seq,
            };
            let buf = encode(h, &msg, signing.as_deref());
            sock.send_to(&buf, to).await.expect("stream send");
            sent += 1;
        }
    })
}

pub fn px4_offboard_custom_mode() -> u32 {
    6 << 16
}
