//! Framing and signing: lengths, every check with its reason, resynchronisation and its bound,
//! and (in [`window`]) the timestamp rules on a manual clock.

use crate::dialect::{MavMessage, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA};
use crate::*;
use mavlink::{calculate_crc, Message};

const KEY: [u8; 32] = [7u8; 32];
/// Signing units of 2025-06-01 (a fixed "now" for the clock tests).
const NOW: u64 = 328_000_000 * SIGNING_UNITS_PER_S;
const S: u64 = SIGNING_UNITS_PER_S;

mod window;

fn pos() -> MavMessage {
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms: 5,
        x: 1.5,
        y: -2.0,
        z: 3.25,
        ..Default::default()
    })
}

fn unsigned(sys: u8) -> Encoder {
    Encoder::new(sys, 191, None)
}

/// A signing encoder and a verifying decoder on manual clocks both reading `t`.
fn signed_at(sys: u8, t: u64) -> (Encoder, SigningClock) {
    let clock = SigningClock::manual(t);
    (
        Encoder::new(sys, 191, Some(Signer::new(KEY, 0, clock.clone()))),
        clock,
    )
}

fn verifying_at(t: u64) -> (Decoder, SigningClock) {
    let clock = SigningClock::manual(t);
    (Decoder::new(Some(Verifier::new(KEY, clock.clone()))), clock)
}

fn frame(enc: &mut Encoder, msg: &MavMessage) -> Vec<u8> {
    let mut out = Vec::new();
    enc.encode(msg, &mut out);
    out
}

/// Every verdict on `buf`: (message id, offset) or the drop reason.
fn verdicts(dec: &mut Decoder, buf: &[u8]) -> Vec<Result<(u32, usize), DropReason>> {
    let mut v = Vec::new();
    dec.decode(buf, |r| v.push(r.map(|f| (f.message_id, f.offset))));
    v
}

fn one(dec: &mut Decoder, buf: &[u8]) -> Result<(), DropReason> {
    match verdicts(dec, buf).as_slice() {
        [Ok((_, 0))] => Ok(()),
        [Err(r)] => Err(*r),
        v => panic!("not one verdict: {v:?}"),
    }
}

fn v2(payload: usize, signed: bool) -> Vec<u8> {
    let mut f = vec![STX_V2, payload as u8, if signed { IFLAG_SIGNED } else { 0 }];
    f.resize(10 + payload + 2 + if signed { 13 } else { 0 }, 0xAA);
    f
}

#[test]
fn frame_lengths() {
    assert_eq!(frame_len(&v2(9, false)), Some(21));
    assert_eq!(frame_len(&v2(9, true)), Some(34));
    let mut v1 = vec![STX_V1, 9];
    v1.resize(17, 0);
    assert_eq!(frame_len(&v1), Some(17));
    assert_eq!(frame_len(&v2(9, false)[..20]), None, "truncated");
    assert_eq!(frame_len(&[0x00, 1, 2]), None, "not MAVLink");
    assert_eq!(frame_len(&[STX_V2]), None, "no length byte");
    assert_eq!(frame_len(&[]), None);
}

#[test]
fn encoded_frames_decode_with_their_header_and_message() {
    let mut enc = unsigned(3);
    let a = frame(&mut enc, &pos());
    let b = frame(&mut enc, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    let buf = [a.clone(), b].concat();
    let mut frames = Vec::new();
    Decoder::new(None).decode(&buf, |r| frames.push(r.expect("accepted")));
    assert_eq!(frames.len(), 2);
    assert_eq!(frames[0].bytes, &a[..]);
    assert_eq!((frames[1].offset, frames[1].sequence), (a.len(), 1));
    let h = frames[0].header();
    assert_eq!((h.system_id, h.component_id, h.sequence), (3, 191, 0));
    assert_eq!(frames[0].parse().unwrap(), pos());
    assert_eq!(frames[0].signature(), None);
    // MAVLink 1 frames are accepted unsigned.
    let mut raw = mavlink::MAVLinkV1MessageRaw::new();
    raw.serialize_message(frames[0].header(), &pos());
    let f1 = raw.raw_bytes().to_vec();
    let mut got = Vec::new();
    Decoder::new(None).decode(&f1, |r| got.push(r.unwrap().parse().unwrap()));
    assert_eq!(got, vec![pos()]);
    let (mut signed_rx, _) = verifying_at(NOW);
    assert_eq!(one(&mut signed_rx, &f1), Err(DropReason::Unsigned));
}

#[test]
fn each_check_names_its_reason() {
    let mut enc = unsigned(3);
    let good = frame(&mut enc, &pos());
    let mut dec = Decoder::new(None);
    let mut bad_crc = good.clone();
    *bad_crc.last_mut().unwrap() ^= 0xFF;
    assert_eq!(one(&mut dec, &bad_crc), Err(DropReason::BadCrc));
    let mut flags = good.clone();
    flags[2] = 0x02; // IFLAG_SYSID32-like: an unknown layout
    assert_eq!(one(&mut dec, &flags), Err(DropReason::Malformed));
    assert_eq!(
        one(&mut dec, &good[..good.len() - 1]),
        Err(DropReason::Malformed)
    );
    let mut unknown = good.clone();
    unknown[7] = 0xFF;
    unknown[8] = 0xFF;
    assert_eq!(one(&mut dec, &unknown), Err(DropReason::UnknownMessage));
    assert_eq!(one(&mut dec, &[1, 2, 3]), Err(DropReason::Malformed));
}

#[test]
fn junk_is_skipped_and_resynchronisation_is_bounded() {
    let mut enc = unsigned(3);
    let f = frame(&mut enc, &pos());
    // Junk, a failed start with junk after it, then a frame: one drop each, then the frame.
    let mut buf = vec![1, 2, 3, STX_V2, 9, 0x80, 7, 7];
    buf.extend(&f);
    let v = verdicts(&mut Decoder::new(None), &buf);
    assert_eq!(
        v,
        vec![
            Err(DropReason::Malformed),
            Err(DropReason::Malformed),
            Ok((32, 8))
        ]
    );
    // A run of start bytes fails once per byte; bounded, the scan stops at the bound.
    let mut flood = vec![STX_V2; 15];
    flood.extend(&f);
    let v = verdicts(&mut Decoder::new(None).with_max_resync(16), &flood);
    assert_eq!((v.len(), v[15]), (16, Ok((32, 15))));
    let mut flood = vec![STX_V2; 16];
    flood.extend(&f);
    let v = verdicts(&mut Decoder::new(None).with_max_resync(16), &flood);
    assert_eq!(v.len(), 16);
    assert!(v.iter().all(|r| r.is_err()));
    // Unbounded, a long flood is still one pass and the frame after it is found.
    let mut long = vec![STX_V2; 65_000];
    long.extend(&f);
    let v = verdicts(&mut Decoder::new(None), &long);
    assert_eq!(v.last(), Some(&Ok((32, 65_000))));
}

#[test]
fn signed_frames_need_our_key_and_fresh_timestamps() {
    let (mut tx, _) = signed_at(1, NOW);
    let (mut rx, _) = verifying_at(NOW);
    let f = frame(&mut tx, &pos());
    assert_eq!(f[2] & IFLAG_SIGNED, IFLAG_SIGNED);
    assert!(one(&mut rx, &f).is_ok());
    assert_eq!(one(&mut rx, &f), Err(DropReason::Replay));
    assert_eq!(
        one(&mut rx, &frame(&mut unsigned(1), &pos())),
        Err(DropReason::Unsigned)
    );
    let clock = SigningClock::manual(NOW);
    let mut forger = Encoder::new(1, 191, Some(Signer::new([8; 32], 0, clock)));
    assert_eq!(
        one(&mut rx, &frame(&mut forger, &pos())),
        Err(DropReason::BadSignature)
    );
    // Tampering with the payload and fixing the CRC still fails the signature.
    let mut t = frame(&mut tx, &pos());
    t[12] ^= 0x40;
    let plen = t[1] as usize;
    let crc = calculate_crc(&t[1..10 + plen], MavMessage::extra_crc(32));
    t[10 + plen..12 + plen].copy_from_slice(&crc.to_le_bytes());
    assert_eq!(one(&mut rx, &t), Err(DropReason::BadSignature));
    assert!(one(&mut rx, &frame(&mut tx, &pos())).is_ok());
    // Without a verifier signed frames are accepted (they cannot be checked).
    assert!(one(&mut Decoder::new(None), &f).is_ok());
}

#[test]
fn signed_timestamps_are_our_clock_strictly_increasing() {
    let (mut tx, clock) = signed_at(1, NOW);
    let ts = |f: &[u8]| {
        let mut got = None;
        Decoder::new(None).decode(f, |r| got = r.unwrap().signature());
        got.unwrap().timestamp
    };
    let a = frame(&mut tx, &pos());
    let b = frame(&mut tx, &pos());
    assert_eq!((ts(&a), ts(&b)), (NOW, NOW + 1));
    clock.set(NOW + 5 * S);
    assert_eq!(ts(&frame(&mut tx, &pos())), NOW + 5 * S);
    let mut wall = Encoder::new(1, 191, Some(Signer::new(KEY, 0, SigningClock::Wall)));
    let w = ts(&frame(&mut wall, &pos()));
    assert!(w.abs_diff(wall_timestamp()) < 10 * S, "{w}");
}

#[test]
fn raw_payloads_are_framed_trimmed_and_signed() {
    let (mut tx, _) = signed_at(1, NOW);
    let (mut rx, _) = verifying_at(NOW);
    let mut out = Vec::new();
    // COMMAND_ACK (77) for command 42424, result 3, as raw bytes with trailing zeros.
    tx.encode_payload(77, &[0xB8, 0xA5, 3, 0, 0], &mut out)
        .unwrap();
    let mut payloads = Vec::new();
    rx.decode(&out, |r| payloads.push(r.unwrap().payload().to_vec()));
    assert_eq!(payloads, vec![vec![0xB8, 0xA5, 3]]);
    assert_eq!(
        tx.encode_payload(0xFF_FFFF, &[1], &mut out),
        Err(EncodeError::UnknownMessage(0xFF_FFFF))
    );
    assert_eq!(
        tx.encode_payload(77, &[1; 256], &mut out),
        Err(EncodeError::PayloadTooLong(256))
    );
    let mut zero = Vec::new();
    unsigned(1).encode_payload(0, &[], &mut zero).unwrap();
    assert_eq!((zero[1], zero.len()), (1, 13), "one zero byte");
    assert!(one(&mut Decoder::new(None), &zero).is_ok());
}

#[test]
fn random_bytes_never_panic_and_always_get_a_verdict() {
    // A small xorshift: no dev-dependency for this.
    let mut s = 0x2545_F491_4F6C_DD1Du64;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let (mut tx, _) = signed_at(5, NOW);
    for i in 0..5_000 {
        let mut buf: Vec<u8> = (0..next() % 400).map(|_| next() as u8).collect();
        if i % 2 == 0 {
            let mut f = frame(&mut tx, &pos());
            let k = next() as usize % f.len();
            f[k] ^= next() as u8 | 1;
            buf.splice(0..0, f);
        }
        for dec in [
            &mut Decoder::new(None),
            &mut verifying_at(NOW).0,
            &mut Decoder::new(None).with_max_resync(16),
        ] {
            let v = verdicts(dec, &buf);
            assert_eq!(buf.is_empty(), v.is_empty());
        }
    }
}
