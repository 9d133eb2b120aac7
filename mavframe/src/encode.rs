//! Outgoing MAVLink 2 frames: a dialect message or a raw payload, with this endpoint's system,
//! component and sequence number, signed when a [`Signer`] is set.

use crate::crc::mavlink_crc;
use crate::dialect::MavMessage;
use crate::frame::extra_crc;
use crate::signing::Signer;
use crate::{IFLAG_SIGNED, MAX_FRAME, STX_V2};
use mavlink::{MAVLinkV2MessageRaw, MavHeader};

/// Why a raw payload could not be framed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    #[error("message id {0} is not in the dialect")]
    UnknownMessage(u32),
    #[error("payload of {0} bytes (at most 255)")]
    PayloadTooLong(usize),
}

/// The sending half of one MAVLink endpoint.
#[derive(Debug)]
pub struct Encoder {
    system_id: u8,
    component_id: u8,
    seq: u8,
    signer: Option<Signer>,
}

impl Encoder {
    /// Frames from (`system_id`, `component_id`), signed by `signer` when set.
    pub fn new(system_id: u8, component_id: u8, signer: Option<Signer>) -> Self {
        Encoder {
            system_id,
            component_id,
            seq: 0,
            signer,
        }
    }

    /// True when frames are signed.
    pub fn is_signed(&self) -> bool {
        self.signer.is_some()
    }

    /// The header of the next frame (the sequence number moves on).
    pub fn next_header(&mut self) -> MavHeader {
        let h = MavHeader {
            system_id: u32::from(self.system_id),
            component_id: self.component_id,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        h
    }

    /// Appends `msg` as one MAVLink 2 frame.
    pub fn encode(&mut self, msg: &MavMessage, out: &mut Vec<u8>) {
        let header = self.next_header();
        let mut raw = MAVLinkV2MessageRaw::new();
        match &mut self.signer {
            Some(s) => {
                raw.serialize_message_for_signing(header, msg);
                s.sign(&mut raw);
            }
            None => raw.serialize_message(header, msg),
        }
        out.extend_from_slice(raw.raw_bytes());
    }

    /// Appends one MAVLink 2 frame of message `msgid` carrying `payload` as given (for payloads
    /// the dialect's types cannot hold, such as a COMMAND_ACK for a command id it does not
    /// define). Trailing zeros are trimmed, as MAVLink 2 requires.
    pub fn encode_payload(
        &mut self,
        msgid: u32,
        payload: &[u8],
        out: &mut Vec<u8>,
    ) -> Result<(), EncodeError> {
        let extra = extra_crc(msgid).ok_or(EncodeError::UnknownMessage(msgid))?;
        if payload.len() > 255 {
            return Err(EncodeError::PayloadTooLong(payload.len()));
        }
        // At least one payload byte stays (MAVLink 2 never sends an empty payload): an all-zero
        // or empty payload goes out as one zero byte.
        let n = payload.iter().rposition(|&b| b != 0).map_or(1, |k| k + 1);
        let payload = &payload[..n.min(payload.len())];
        let h = self.next_header();
        let mut b = [0u8; MAX_FRAME];
        let id = msgid.to_le_bytes();
        b[..10].copy_from_slice(&[
            STX_V2,
            n as u8,
            if self.signer.is_some() {
                IFLAG_SIGNED
            } else {
                0
            },
            0,
            h.sequence,
            self.system_id,
            self.component_id,
            id[0],
            id[1],
            id[2],
        ]);
        b[10..10 + payload.len()].copy_from_slice(payload);
        let crc = mavlink_crc(&b[1..10 + n], extra);
        b[10 + n..12 + n].copy_from_slice(&crc.to_le_bytes());
        let mut raw = MAVLinkV2MessageRaw::from_bytes_unparsed(b);
        if let Some(s) = &mut self.signer {
            s.sign(&mut raw);
        }
        out.extend_from_slice(raw.raw_bytes());
        Ok(())
    }
}
