//! The body of the `mock_codec` fuzz target in `fuzz/` and of its corpus replay test (in the
//! workspace root's `tests/fuzz_corpus.rs`): the code fuzzed is the vehicles' own codec. Panics
//! only when an invariant is broken. Not an API.

use crate::codec::{Codec, Inbound};
use mavframe::SigningClock;
use mavlink::dialects::ardupilotmega::MavMessage;

/// The signing key of the signed codec in the target and its seeds.
pub const KEY: [u8; 32] = [0x5A; 32];
/// The signing clock of the signed codec (2025-06-01 in 10 µs units): fixed, so signed seeds
/// stay fresh in every run.
pub const NOW: u64 = 328_000_000 * mavframe::SIGNING_UNITS_PER_S;

/// The vehicle codec of the target: system 1, component 1, signed with [`KEY`] on the fixed
/// clock or unsigned.
pub fn vehicle_codec(signed: bool) -> Codec {
    Codec::with_clock(1, 1, signed.then_some(KEY), SigningClock::manual(NOW))
}

/// Target `mock_codec`: one datagram into an unsigned and a signed vehicle codec (system 1,
/// component 1). Every datagram gets a verdict; an accepted message re-encoded by the mock
/// decodes to the same payload.
pub fn codec(data: &[u8]) {
    for signed in [false, true] {
        let mut c = vehicle_codec(signed);
        let mut verdicts = 0usize;
        let mut accepted: Vec<MavMessage> = Vec::new();
        c.decode(data, |r| {
            verdicts += 1;
            if let Ok(Inbound::Message(_, m)) = r {
                accepted.push(m);
            }
        });
        assert!(data.is_empty() || verdicts > 0, "no verdict");
        for m in accepted {
            check_round_trip(&m);
        }
    }
}

/// `m` encoded, decoded and encoded again gives the same payload bytes (fields compared as
/// bits, so NaN payloads count as equal).
fn check_round_trip(m: &MavMessage) {
    let mut tx = Codec::new(1, 1, None);
    let mut first = Vec::new();
    tx.encode(m, &mut first);
    let mut rx = Codec::new(1, 1, None);
    let mut back = Vec::new();
    rx.decode(&first, |r| {
        if let Ok(Inbound::Message(_, m2)) = r {
            back.push(m2);
        }
    });
    assert_eq!(back.len(), 1, "{m:?} re-encoded did not decode");
    let mut second = Vec::new();
    tx.encode(&back[0], &mut second);
    // The sequence number (byte 4) and so the CRC (the last two bytes, unsigned) differ;
    // system, component, message id and payload must not.
    assert_eq!(
        first[5..first.len() - 2],
        second[5..second.len() - 2],
        "{m:?}"
    );
}
