//! A vehicle's MAVLink link on byte slices (sans-io), over the shared framing and signing of
//! `mavframe`: decoding datagrams into messages with a precise reason for every dropped frame,
//! the target-system/component check, and encoding outgoing messages.
//!
//! Accepts MAVLink 1 and 2 frames (several per datagram, junk between them is skipped), checks
//! the CRC with the dialect's CRC_EXTRA, the signature and its timestamp rules when a key is set
//! (see `mavframe::signing`), and the target system/component. Always sends MAVLink 2, signed
//! (link id 0) when a key is set.

use mavframe::{Decoder, Encoder, Frame, Signer, SigningClock, Verifier};
use mavlink::dialects::ardupilotmega::{MavMessage, MavResult, COMMAND_ACK_DATA};
use mavlink::error::ParserError;
use mavlink::{MavHeader, Message, MessageData};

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
    /// Signed with another key, replayed (old timestamp) or timestamped too far ahead.
    BadSignature,
    /// Addressed to another system or component.
    WrongTarget,
}

impl From<mavframe::DropReason> for DropReason {
    fn from(r: mavframe::DropReason) -> Self {
        use mavframe::DropReason as F;
        match r {
            F::Malformed => DropReason::Malformed,
            F::BadCrc => DropReason::BadCrc,
            F::UnknownMessage => DropReason::UnknownMessage,
            F::Unsigned => DropReason::Unsigned,
            // The mock's statistics keep one counter for every refused signature.
            F::BadSignature | F::Replay | F::FutureTimestamp => DropReason::BadSignature,
        }
    }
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
#[derive(Debug)]
pub struct Codec {
    sysid: u8,
    compid: u8,
    decoder: Decoder,
    encoder: Encoder,
}

impl Codec {
    /// A codec for system `sysid`, component `compid`; with `key`, a signed link (link id 0).
    pub fn new(sysid: u8, compid: u8, key: Option<[u8; 32]>) -> Self {
        Self::with_clock(sysid, compid, key, SigningClock::Wall)
    }

    /// [`Codec::new`] signing and verifying on `clock` (a manual one makes signed traffic
    /// deterministic: the fuzz target and its corpus).
    pub fn with_clock(sysid: u8, compid: u8, key: Option<[u8; 32]>, clock: SigningClock) -> Self {
        Self {
            sysid,
            compid,
            decoder: Decoder::new(key.map(|k| Verifier::new(k, clock.clone()))),
            encoder: Encoder::new(sysid, compid, key.map(|k| Signer::new(k, 0, clock))),
        }
    }

    /// Decodes every frame in `buf`, calling `f` with each accepted frame or drop reason.
    pub fn decode(&mut self, buf: &[u8], mut f: impl FnMut(Result<Inbound, DropReason>)) {
        let (sysid, compid) = (self.sysid, self.compid);
        self.decoder.decode(buf, |r| match r {
            Ok(frame) => f(inbound(sysid, compid, &frame)),
            Err(reason) => f(Err(reason.into())),
        });
    }

    /// Appends `msg` as one MAVLink 2 frame (signed on a signed link) to `out`.
    pub fn encode(&mut self, msg: &MavMessage, out: &mut Vec<u8>) {
        self.encoder.encode(msg, out);
    }

    /// Appends a COMMAND_ACK for a command id outside the dialect.
    pub fn encode_raw_ack(&mut self, command: u16, result: MavResult, out: &mut Vec<u8>) {
        let [lo, hi] = command.to_le_bytes();
        self.encoder
            .encode_payload(COMMAND_ACK_DATA::ID, &[lo, hi, result as u8], out)
            .expect("COMMAND_ACK is in the dialect and its payload is 3 bytes");
    }
}

/// The message of an intact (and, on a signed link, verified) frame, if it is for us.
fn inbound(sysid: u8, compid: u8, frame: &Frame<'_>) -> Result<Inbound, DropReason> {
    let header = frame.header();
    match frame.parse() {
        Ok(msg) => check_target(
            sysid,
            compid,
            msg.target_system_id(),
            msg.target_component_id(),
        )
        .map(|()| Inbound::Message(header, msg)),
        Err(ParserError::InvalidEnum {
            enum_type: "MavCmd",
            value,
        }) if frame.message_id == ID_COMMAND_LONG || frame.message_id == ID_COMMAND_INT => {
            // In both messages the targets follow the u16 command id at offset 28 (a trimmed
            // payload reads as zeros there).
            let at = 30;
            let mut p = [0u8; 64];
            let payload = frame.payload();
            let n = payload.len().min(64);
            p[..n].copy_from_slice(&payload[..n]);
            check_target(sysid, compid, Some(p[at]), Some(p[at + 1]))
                .map(|()| Inbound::UnknownCommand(header, value as u16))
        }
        Err(_) => Err(DropReason::Malformed),
    }
}

fn check_target(
    sysid: u8,
    compid: u8,
    sys: Option<u8>,
    comp: Option<u8>,
) -> Result<(), DropReason> {
    let sys_ok = sys.is_none_or(|t| t == 0 || t == sysid);
    let comp_ok = comp.is_none_or(|t| t == 0 || t == compid);
    if sys_ok && comp_ok {
        Ok(())
    } else {
        Err(DropReason::WrongTarget)
    }
}
