//! MAVLink framing on byte slices (sans-io): decoding datagrams into messages with a precise
//! reason for every dropped frame, encoding outgoing messages, and MAVLink 2 signing.
//!
//! Accepts MAVLink 1 and 2 frames (several per datagram, junk between them is skipped), checks
//! the CRC with the dialect's CRC_EXTRA, the signature when a key is set, and the target
//! system/component. Always sends MAVLink 2, signed when a key is set.

use mavlink::dialects::ardupilotmega::{MavMessage, MavResult, COMMAND_ACK_DATA};
use mavlink::error::ParserError;
use mavlink::{
    calculate_crc, MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message, MessageData,
    SigningConfig, SigningData,
};

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
const IFLAG_SIGNED: u8 = 0x01;
const SIGNATURE_LEN: usize = 13;
const MAX_FRAME: usize = mavlink::consts::MAX_FRAME_SIZE;
const ID_COMMAND_INT: u32 = 75;
const ID_COMMAND_LONG: u32 = 76;

/// Why a frame (or a run of bytes) was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DropReason {
    /// Not a frame: junk bytes, a truncated frame, unknown incompatibility flags, or a payload
    /// that does not decode.
    Malformed,
    /// The checksum does not match.
    BadCrc,
    /// A message id the dialect does not know (its CRC cannot be checked).
    UnknownMessage,
    /// Unsigned (or MAVLink 1) frame on a signed link.
    Unsigned,
    /// Signed with another key, or replayed (old timestamp).
    BadSignature,
    /// Addressed to another system or component.
    WrongTarget,
}

/// A frame that passed every check.
#[derive(Debug, Clone)]
pub enum Inbound {
    /// A message of the dialect.
    Message(MavHeader, MavMessage),
    /// COMMAND_LONG / COMMAND_INT for us with a command id the dialect does not define.
    UnknownCommand(MavHeader, u16),
}

/// Decoder and encoder of one vehicle's link.
pub struct Codec {
    sysid: u8,
    compid: u8,
    seq: u8,
    signing: Option<SigningData>,
}

impl std::fmt::Debug for Codec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Codec")
            .field("sysid", &self.sysid)
            .field("signed", &self.signing.is_some())
            .finish()
    }
}

impl Codec {
    /// A codec for system `sysid`, component `compid`; with `key`, a signed link (link id 0).
    pub fn new(sysid: u8, compid: u8, key: Option<[u8; 32]>) -> Self {
        Self {
            sysid,
            compid,
            seq: 0,
            signing: key.map(|k| SigningData::from_config(SigningConfig::new(k, 0, true, false))),
        }
    }

    /// Decodes every frame in `buf`, calling `f` with each accepted frame or drop reason.
    pub fn decode(&self, buf: &[u8], mut f: impl FnMut(Result<Inbound, DropReason>)) {
        let mut i = 0;
        while i < buf.len() {
            if buf[i] != STX_V1 && buf[i] != STX_V2 {
                // Skip a run of junk up to the next start byte; count it once.
                while i < buf.len() && buf[i] != STX_V1 && buf[i] != STX_V2 {
                    i += 1;
                }
                f(Err(DropReason::Malformed));
                continue;
            }
            match self.frame_at(&buf[i..]) {
                Ok((len, r)) => {
                    f(r);
                    i += len;
                }
                Err(reason) => {
                    f(Err(reason));
                    // Resynchronise on the next start byte.
                    i += 1;
                    while i < buf.len() && buf[i] != STX_V1 && buf[i] != STX_V2 {
                        i += 1;
                    }
                }
            }
        }
    }

    /// Parses the frame at the start of `b`: Ok((frame length, verdict)) or Err when no frame
    /// can be delimited there.
    fn frame_at(&self, b: &[u8]) -> Result<(usize, Result<Inbound, DropReason>), DropReason> {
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
        let (seq, sys, comp, msgid) = if v2 {
            (b[4], b[5], b[6], u32::from_le_bytes([b[7], b[8], b[9], 0]))
        } else {
            (b[2], b[3], b[4], b[5] as u32)
        };
        let crc_end = hdr_len + plen;
        let payload = &b[hdr_len..crc_end];
        if MavMessage::default_message_from_id(msgid).is_none() {
            return Err(DropReason::UnknownMessage);
        }
        let crc = u16::from_le_bytes([b[crc_end], b[crc_end + 1]]);
        if crc != calculate_crc(&b[1..crc_end], MavMessage::extra_crc(msgid)) {
            return Err(DropReason::BadCrc);
        }
        if let Some(sd) = &self.signing {
            if !signed {
                return Ok((len, Err(DropReason::Unsigned)));
            }
            let mut raw = [0u8; MAX_FRAME];
            raw[..len].copy_from_slice(&b[..len]);
            if !sd.verify_signature(&MAVLinkV2MessageRaw::from_bytes_unparsed(raw)) {
                return Ok((len, Err(DropReason::BadSignature)));
            }
        }
        let header = MavHeader {
            system_id: sys as u32,
            component_id: comp,
            sequence: seq,
        };
        let version = if v2 {
            MavlinkVersion::V2
        } else {
            MavlinkVersion::V1
        };
        let verdict = match MavMessage::parse(version, msgid, payload) {
            Ok(msg) => self
                .check_target(msg.target_system_id(), msg.target_component_id())
                .map(|()| Inbound::Message(header, msg)),
            Err(ParserError::InvalidEnum {
                enum_type: "MavCmd",
                value,
            }) if msgid == ID_COMMAND_LONG || msgid == ID_COMMAND_INT => {
                // In both messages the targets follow the u16 command id at offset 28.
                let at = 30;
                let mut p = [0u8; 64];
                let n = payload.len().min(64);
                p[..n].copy_from_slice(&payload[..n]);
                self.check_target(Some(p[at]), Some(p[at + 1]))
                    .map(|()| Inbound::UnknownCommand(header, value as u16))
            }
            Err(_) => Err(DropReason::Malformed),
        };
        Ok((len, verdict))
    }

    fn check_target(&self, sys: Option<u8>, comp: Option<u8>) -> Result<(), DropReason> {
        let sys_ok = sys.is_none_or(|t| t == 0 || t == self.sysid);
        let comp_ok = comp.is_none_or(|t| t == 0 || t == self.compid);
        if sys_ok && comp_ok {
            Ok(())
        } else {
            Err(DropReason::WrongTarget)
        }
    }

    fn next_header(&mut self) -> MavHeader {
        let h = MavHeader {
            system_id: self.sysid as u32,
            component_id: self.compid,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        h
    }

    /// Appends `msg` as one MAVLink 2 frame (signed on a signed link) to `out`.
    pub fn encode(&mut self, msg: &MavMessage, out: &mut Vec<u8>) {
        let header = self.next_header();
        let mut raw = MAVLinkV2MessageRaw::new();
        match &self.signing {
            Some(sd) => {
                raw.serialize_message_for_signing(header, msg);
                sd.sign_message(&mut raw);
            }
            None => raw.serialize_message(header, msg),
        }
        out.extend_from_slice(raw.raw_bytes());
    }

    /// Appends a COMMAND_ACK for a command id outside the dialect.
    pub fn encode_raw_ack(&mut self, command: u16, result: MavResult, out: &mut Vec<u8>) {
        let h = self.next_header();
        let signed = self.signing.is_some();
        let payload = [command as u8, (command >> 8) as u8, result as u8];
        let mut b = [0u8; MAX_FRAME];
        b[..10].copy_from_slice(&[
            STX_V2,
            payload.len() as u8,
            if signed { IFLAG_SIGNED } else { 0 },
            0,
            h.sequence,
            h.system_id as u8,
            h.component_id,
            COMMAND_ACK_DATA::ID as u8,
            0,
            0,
        ]);
        b[10..13].copy_from_slice(&payload);
        let crc = calculate_crc(&b[1..13], COMMAND_ACK_DATA::EXTRA_CRC);
        b[13..15].copy_from_slice(&crc.to_le_bytes());
        let mut raw = MAVLinkV2MessageRaw::from_bytes_unparsed(b);
        if let Some(sd) = &self.signing {
            sd.sign_message(&mut raw);
        }
        out.extend_from_slice(raw.raw_bytes());
    }
}
