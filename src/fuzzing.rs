//! The bodies of the fuzz targets in `fuzz/` (cargo-fuzz, nightly) and of the corpus replay
//! test (`tests/fuzz_corpus.rs`, stable): one function per target, so the code fuzzed is the
//! code the daemons run and the corpus is replayed through the very same checks. Each function
//! panics only when an invariant is broken, which is what the fuzzer and the test look for.
//! Not an API.

use crate::geom::{is_finite, Vec3};
use crate::link::driver::{Driver, DriverConfig};
use crate::link::fix_check::FixBounds;
use crate::link::geo::GeoOrigin;
use crate::swarm::wire::{Datagram, Header, Identity, SigningClock, SwarmCodec};
use crate::swarm::SwarmMsg;
use mavlink::dialects::ardupilotmega::MavMessage;
use std::path::Path;

/// The signing key of the signed swarm target and of its seeds.
pub const KEY: [u8; 32] = [0x5A; 32];
/// The signing clock of the signed swarm target and of its seeds (2025-06-01, in 10 µs units):
/// fixed, so a seed signed at this time stays fresh in every run.
pub const NOW: u64 = 328_000_000 * mavframe::SIGNING_UNITS_PER_S;
/// The vehicle id of the driver target (its seeds speak as this system).
pub const DRIVER_ID: u8 = 3;

/// A swarm codec as the fuzz targets decode with: the coordinator, signed on the fixed clock or
/// unsigned.
pub fn swarm_codec(signed: bool) -> SwarmCodec {
    SwarmCodec::with_clock(
        Identity::coordinator(250),
        signed.then_some(KEY),
        SigningClock::manual(NOW),
    )
}

/// Target `swarm_decode`: one datagram through an unsigned and a signed swarm codec.
pub fn swarm_decode(data: &[u8]) {
    for signed in [false, true] {
        let mut codec = swarm_codec(signed);
        let d = codec.decode(data);
        check_datagram(data, &d);
        for a in &d.accepted {
            check_round_trip(a.header, &a.msg);
        }
    }
}

fn check_datagram(data: &[u8], d: &Datagram) {
    assert!(
        data.is_empty() || !d.accepted.is_empty() || d.dropped.is_some(),
        "a non-empty datagram got no verdict"
    );
    let mut end = 0;
    for a in &d.accepted {
        assert!(
            a.frame.start >= end && a.frame.end <= data.len(),
            "{:?}",
            a.frame
        );
        end = a.frame.end;
        let finite = match a.msg {
            SwarmMsg::State {
                pos_enu_m,
                vel_enu_mps,
                ..
            }
            | SwarmMsg::Goal {
                pos_enu_m,
                vel_enu_mps,
                ..
            } => is_finite(&pos_enu_m) && is_finite(&vel_enu_mps),
            SwarmMsg::Obstacle {
                pos_enu_m,
                radius_m,
                ..
            } => is_finite(&pos_enu_m) && radius_m.is_finite() && radius_m >= 0.0,
            SwarmMsg::Generator { pos_enu_m, .. } => is_finite(&pos_enu_m),
            SwarmMsg::Heartbeat { .. } | SwarmMsg::Mission { .. } => true,
            SwarmMsg::Command { .. } => true,
            SwarmMsg::Status { severity, .. } => severity <= 7,
            SwarmMsg::Counters { counters, .. } => counters.swarm_drop_rate_cpct <= 10_000,
        };
        assert!(finite, "accepted a non-finite message: {:?}", a.msg);
    }
}

/// A decoded message sent again by its sender decodes to the same message (its fields came from
/// f32 on the wire, so they go back exactly).
fn check_round_trip(header: Header, msg: &SwarmMsg) {
    let sender = Identity {
        system_id: header.system_id,
        component_id: header.component_id,
    };
    let mut tx = SwarmCodec::new(sender, None);
    let mut rx = SwarmCodec::new(Identity::coordinator(250), None);
    let back = rx.decode(&tx.encode(msg));
    assert_eq!(back.dropped, None, "{msg:?}");
    assert_eq!(back.accepted.len(), 1);
    assert_eq!(back.accepted[0].header, header);
    assert_eq!(&back.accepted[0].msg, msg, "round trip");
}

/// The driver configuration of the `driver` target; `flags` picks the startup, shutdown,
/// position source and whether fixes are checked.
pub fn driver_config(flags: u8) -> DriverConfig {
    use crate::fleet::config::{PositionSource, ShutdownAction, StartupMode};
    DriverConfig {
        vehicle_id: DRIVER_ID,
        startup: if flags & 1 == 0 {
            StartupMode::Auto
        } else {
            StartupMode::WaitForPilot
        },
        shutdown: if flags & 2 == 0 {
            ShutdownAction::Hold
        } else {
            ShutdownAction::Land
        },
        takeoff_alt_m: 5.0,
        telemetry_hz: 50.0,
        heartbeat_hz: 1.0,
        position_source: if flags & 4 == 0 {
            PositionSource::Global
        } else {
            PositionSource::Local
        },
        origin: GeoOrigin {
            lat_deg: 47.397742,
            lon_deg: 8.545594,
            alt_m: 488.0,
        },
        local_origin_enu_m: Vec3::new(10.0, 20.0, 0.0),
        command_timeout_s: 1.0,
        prestream_s: 1.2,
        fix_bounds: (flags & 8 == 0).then(|| FixBounds::from_limits(&Default::default())),
    }
}

/// Target `driver`: the first byte picks the configuration, the rest is a stream of MAVLink
/// frames from "the autopilot"; each frame's sequence number advances the clock (0 to 2.55 s),
/// so the fuzzer steers timing too. Between frames the driver is polled as the daemon does.
pub fn driver(data: &[u8]) {
    let Some((&flags, rest)) = data.split_first() else {
        return;
    };
    let mut d = Driver::new(driver_config(flags));
    let mut now = 0.0;
    let mut decoder = mavframe::Decoder::new(None);
    let mut frames = Vec::new();
    decoder.decode(rest, |r| {
        if let Ok(f) = r {
            if let Ok(msg) = f.parse() {
                frames.push((f.header(), msg));
            }
        }
    });
    for (i, (h, msg)) in frames.iter().enumerate() {
        now += f64::from(h.sequence) * 0.01;
        if let Some(fix) = d.on_message(now, h, msg) {
            assert!(
                is_finite(&fix.pos_enu_m)
                    && is_finite(&fix.vel_enu_mps)
                    && fix.autopilot_time_s.is_finite(),
                "non-finite fix {fix:?} from {msg:?}"
            );
        }
        for out in d.poll(now) {
            check_outgoing(&out);
        }
        check_outgoing(&d.accel_setpoint(now, Vec3::new(0.5, -0.5, 1.0)));
        for e in d.take_events() {
            if let crate::link::driver::DriverEvent::Engaged { hold_enu_m } = e {
                assert!(is_finite(&hold_enu_m), "hold {hold_enu_m:?}");
            }
        }
        // The daemon's other inputs, at points the input chooses.
        match (flags >> 4, i % 16) {
            (1, 7) => d.begin_shutdown(now),
            (2, 7) => d.on_link_lost(),
            (3, _) => d.on_setpoint_sent(now),
            _ => {}
        }
    }
}

/// Setpoints the driver sends are finite (an autopilot takes NaN as "ignore" or worse).
fn check_outgoing(m: &MavMessage) {
    if let MavMessage::SET_POSITION_TARGET_LOCAL_NED(s) = m {
        let v = [s.x, s.y, s.z, s.vx, s.vy, s.vz, s.afx, s.afy, s.afz];
        assert!(v.iter().all(|x| x.is_finite()), "non-finite setpoint {s:?}");
    }
}

/// Target `tlog`: a .tlog read back, and a datagram split into frames, never read past their
/// input, and what they return is the input's own bytes, in order.
pub fn tlog(data: &[u8]) {
    let mut again = Vec::new();
    for (t, frame) in crate::tlog::records(data) {
        assert_eq!(crate::tlog::frame_len(frame), Some(frame.len()));
        crate::tlog::encode_record(t, frame, &mut again);
    }
    assert_eq!(
        &data[..again.len()],
        &again[..],
        "records are the log's bytes"
    );
    let frames = crate::tlog::split_frames(data);
    let joined: Vec<u8> = frames.concat();
    assert_eq!(
        &data[..joined.len()],
        &joined[..],
        "frames are the datagram's bytes"
    );
}

/// Target `fleet`: a fleet file either loads, and then writes back to a file that loads to the
/// same configuration and gives every UAV a driver configuration, or is refused with a typed
/// error naming the file.
pub fn fleet(data: &[u8]) {
    use crate::fleet::config::{FleetConfig, FleetError};
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz-fleet.toml");
    match FleetConfig::parse(text, path) {
        Ok(cfg) => {
            let again = FleetConfig::parse(&cfg.to_toml(), path).expect("written back, it loads");
            assert_eq!(again, cfg, "round trip");
            for u in &cfg.uav {
                assert!(DriverConfig::from_fleet(&cfg, u.id).is_some());
            }
            assert_eq!(
                cfg.signing_key().is_some(),
                cfg.fleet.signing_key_hex.is_some(),
                "a key that passed validation parses"
            );
        }
        Err(FleetError::Invalid { path: p, key, .. }) => {
            assert_eq!(p, path);
            assert!(!key.is_empty(), "the error names a key");
        }
        Err(e) => panic!("parsing text gave {e:?}"),
    }
}

/// Target `scenario`: a scenario file either loads, with one obstacle per spec, or is refused
/// with a typed error naming the file and a key.
pub fn scenario(data: &[u8]) {
    use crate::world::scenario::{Scenario, ScenarioError};
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz-scenario.toml");
    match Scenario::parse(text, path) {
        Ok(s) => {
            assert_eq!(s.buildings.len(), s.file.buildings.len());
            assert_eq!(s.obstacles.len(), s.file.obstacles.len());
            assert!(s.n_uavs() >= 1);
        }
        Err(ScenarioError::Invalid { path: p, key, .. }) => {
            assert_eq!(p, path);
            assert!(!key.is_empty(), "the error names a key");
        }
        Err(e) => panic!("parsing text gave {e:?}"),
    }
}
