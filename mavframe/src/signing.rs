//! MAVLink 2 signing: the clock signatures are stamped with, verification with per-stream
//! timestamps, and signing outgoing frames.
//!
//! Timestamps count 10 µs units since 2015-01-01 UTC. A [`Verifier`] checks them against its
//! [`SigningClock`] *after* the signature (so only a key holder can move its state). A frame's
//! timestamp must not run ahead of our clock, and a stream new here must start within a window
//! of it:
//! - more than [`FUTURE_TOLERANCE`] (1 s) ahead: refused ([`DropReason::FutureTimestamp`]) and
//!   *nothing is stored*;
//! - a known (link id, system, component) stream: the timestamp must be newer than its last
//!   accepted one ([`DropReason::Replay`]); it may lag our clock (a station that moves its
//!   signing clock up by one unit per frame sent, as pymavlink does, drifts behind), since every
//!   frame it sent before is older than the last one taken;
//! - a new stream: the timestamp must be at most [`PAST_TOLERANCE`] (2 s) behind our clock and
//!   not before the verifier's creation (the process start; [`DropReason::Replay`]), so a frame
//!   sent to another receiver cannot be replayed here later, and one captured before a restart
//!   is refused after it.
//!
//! The widths: the senders' clocks follow NTP or GPS (milliseconds apart), and an autopilot's
//! signing clock moves up to the timestamps of the signed frames it accepts from us; the past
//! side also covers the network's delay and a receiver that reads its socket late. What is left
//! open is bounded by the window:
//! - an accepted frame stamped ahead (by at most [`FUTURE_TOLERANCE`]) makes its stream's later
//!   frames look like replays only until the sender's clock passes that stamp: at most
//!   [`FUTURE_TOLERANCE`] after we accepted it for a sender in step with us (a sender lagging
//!   by L, L longer);
//! - a frame can be replayed to a receiver that has not heard its stream only within
//!   [`PAST_TOLERANCE`] of its stamp, and never across the receiver's start;
//! - a new stream whose clock lags ours by L is accepted L after our start; a sender whose clock
//!   lags ours by more than [`PAST_TOLERANCE`] or leads it by more than [`FUTURE_TOLERANCE`] is
//!   refused until the clocks agree.

use crate::frame::Frame;
use crate::{DropReason, MAX_FRAME};
use mavlink::MAVLinkV2MessageRaw;
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Signing timestamp units per second (they count 10 µs).
pub const SIGNING_UNITS_PER_S: u64 = 100_000;
/// A signed frame more than this far (1 s) ahead of our clock is refused, and stores nothing;
/// also the longest a stream is locked out by an accepted frame stamped ahead (see the module
/// doc).
pub const FUTURE_TOLERANCE: u64 = SIGNING_UNITS_PER_S;
/// A signed frame more than this far (2 s) behind our clock is refused as a replay: clock
/// offset, the network's delay and a receiver reading late fit in it.
pub const PAST_TOLERANCE: u64 = 2 * SIGNING_UNITS_PER_S;

/// Signing units for a Unix time in microseconds.
pub fn signing_units_from_unix_us(unix_us: u128) -> u64 {
    (unix_us.saturating_sub(1_420_070_400u128 * 1_000_000) / 10) as u64
}

/// The MAVLink signing clock: 10 us units since 2015-01-01 UTC.
pub fn wall_timestamp() -> u64 {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_micros())
        .unwrap_or(0);
    signing_units_from_unix_us(now)
}

/// Where signing time is read: 10 µs units since 2015-01-01 UTC.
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

/// The 6-byte signature of a signed MAVLink 2 frame's bytes under `key` (the frame's own link id
/// and timestamp are part of what is signed): the first 6 bytes of SHA-256 over the key and
/// the frame from its start byte to its timestamp, hashed off the slice (no copy).
fn signature_of(key: &[u8; 32], frame: &[u8]) -> [u8; 6] {
    use sha2::{Digest, Sha256};
    let signed = &frame[..frame.len().min(MAX_FRAME).saturating_sub(6)];
    let mut hasher = Sha256::new();
    hasher.update(key);
    hasher.update(signed);
    let mut sig = [0u8; 6];
    sig.copy_from_slice(&hasher.finalize()[..6]);
    sig
}

/// Checks signatures and the timestamp rules of the module doc; remembers the last accepted
/// timestamp of every stream.
pub struct Verifier {
    key: [u8; 32],
    clock: SigningClock,
    /// The clock when the verifier was made: new streams may not start before it.
    started: u64,
    /// Last accepted timestamp per (link id, system id, component id). Only correctly signed
    /// frames add entries, so only a key holder can grow it (at most 2^24 streams).
    streams: HashMap<(u8, u8, u8), u64>,
}

impl std::fmt::Debug for Verifier {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Verifier")
            .field("started", &self.started)
            .field("streams", &self.streams.len())
            .finish_non_exhaustive()
    }
}

impl Verifier {
    /// A verifier for `key` on `clock`; its reading now is the start new streams are checked
    /// against.
    pub fn new(key: [u8; 32], clock: SigningClock) -> Self {
        let started = clock.now();
        Verifier {
            key,
            clock,
            started,
            streams: HashMap::new(),
        }
    }

    /// Ok when `frame` is signed with our key and its timestamp passes the rules; stores the
    /// timestamp only then.
    pub fn verify(&mut self, frame: &Frame<'_>) -> Result<(), DropReason> {
        let Some(sig) = frame.signature() else {
            return Err(DropReason::Unsigned);
        };
        if signature_of(&self.key, frame.bytes) != sig.value {
            return Err(DropReason::BadSignature);
        }
        let stream = (sig.link_id, frame.system_id, frame.component_id);
        let ts = sig.timestamp;
        let now = self.clock.now();
        if ts > now.saturating_add(FUTURE_TOLERANCE) {
            return Err(DropReason::FutureTimestamp);
        }
        let fresh = match self.streams.get(&stream) {
            Some(&last) => ts > last,
            None => ts >= self.started && ts.saturating_add(PAST_TOLERANCE) >= now,
        };
        if !fresh {
            return Err(DropReason::Replay);
        }
        self.streams.insert(stream, ts);
        Ok(())
    }
}

/// Signs outgoing frames: the timestamp is our clock, strictly increasing frame to frame (the
/// MAVLink signing rules), with a fixed link id.
pub struct Signer {
    key: [u8; 32],
    link_id: u8,
    clock: SigningClock,
    /// The last timestamp sent.
    last_sent: u64,
}

impl std::fmt::Debug for Signer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Signer")
            .field("link_id", &self.link_id)
            .field("last_sent", &self.last_sent)
            .finish_non_exhaustive()
    }
}

impl Signer {
    /// A signer for `key` on link `link_id`, stamping `clock`.
    pub fn new(key: [u8; 32], link_id: u8, clock: SigningClock) -> Self {
        Signer {
            key,
            link_id,
            clock,
            last_sent: 0,
        }
    }

    /// Fills the signature block of `raw` (whose signed flag is set and whose CRC is final).
    pub fn sign(&mut self, raw: &mut MAVLinkV2MessageRaw) {
        let ts = self.clock.now().max(self.last_sent + 1);
        self.last_sent = ts;
        raw.signature_timestamp_bytes_mut()
            .copy_from_slice(&ts.to_le_bytes()[..6]);
        *raw.signature_link_id_mut() = self.link_id;
        let mut sig = [0u8; 6];
        raw.calculate_signature(&self.key, &mut sig);
        raw.signature_value_mut().copy_from_slice(&sig);
    }
}
