//! The link over loopback UDP: signing, malformed input (a seeded fuzz), misaddressed frames,
//! the parameter and stream protocols, several clients, faults, and the ground-truth CSV.

mod common;

use common::*;
use mavlink::dialects::ardupilotmega::*;
use mavlink::{calculate_crc, MavHeader, MessageData};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sitl_mock::{AutopilotKind, FaultConfig, Fleet, FleetConfig, StreamRates, Window};
use std::time::Duration;

fn cfg(kind: AutopilotKind) -> FleetConfig {
    FleetConfig {
        vehicles: 1,
        autopilot: kind,
        base_port: 0,
        time_scale: 5.0,
        ..FleetConfig::default()
    }
}

const ARM: [f32; 7] = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
const KEY: [u8; 32] = [7u8; 32];

fn arm_msg(target: u8) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: 1.0,
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        target_system: target,
        target_component: 1,
        ..Default::default()
    })
}

#[tokio::test]
async fn signed_link_accepts_only_correctly_signed_frames_and_signs_its_own() {
    let fleet = Fleet::start(FleetConfig {
        signing_key: Some(KEY),
        ..cfg(AutopilotKind::Px4)
    })
    .await
    .unwrap();
    let addr = fleet.addr(1).unwrap();
    // Unsigned: dropped and counted, no answer.
    let mut plain = Client::new(addr).await;
    plain.send(&arm_msg(1)).await;
    let none = plain.recv(Duration::from_millis(500)).await;
    assert!(
        none.is_none(),
        "an unsigned client gets nothing back: {none:?}"
    );
    // Signed with another key: dropped as a bad signature.
    let mut forger = Client::new(addr).await;
    forger.signing = Some(signing([8u8; 32], 1));
    forger.send(&arm_msg(1)).await;
    // Correct key: accepted, and every frame that comes back is signed with it.
    let mut good = Client::new(addr).await;
    good.signing = Some(signing(KEY, 2));
    good.keep_raw = true;
    let arm = good
        .command(1, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM)
        .await;
    assert_eq!(arm, MavResult::MAV_RESULT_ACCEPTED);
    good.heartbeat_of(1).await;
    assert!(!good.raw.is_empty());
    for d in &good.raw {
        assert_eq!(d[0], 0xFD);
        assert_eq!(d[2] & 1, 1, "signed flag set");
    }
    // A replay of a signed frame (same timestamp) is refused too.
    let h = good.header();
    let frame = encode(h, &arm_msg(1), good.signing.as_deref());
    good.send_raw(&frame).await;
    good.send_raw(&frame).await;
    // Datagrams are handled in order: once this ack is back, the replays were judged.
    let disarm = [0.0; 7];
    let r = good
        .command(1, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, disarm)
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    let s = fleet.stats(1).unwrap();
    assert!(s.drop_unsigned >= 1, "{s:?}");
    assert!(s.drop_bad_signature >= 2, "forged and replayed: {s:?}");
    assert!(s.rx_frames >= 2);
    fleet.shutdown().await;
}

/// A valid COMMAND_LONG frame whose command id is patched to `cmd` (outside the dialect).
fn command_with_raw_id(cmd: u16, target: u8) -> Vec<u8> {
    let mut f = encode(
        MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        },
        &arm_msg(target),
        None,
    );
    let plen = f[1] as usize;
    let mut payload = f[10..10 + plen].to_vec();
    payload.resize(33, 0);
    payload[28..30].copy_from_slice(&cmd.to_le_bytes());
    let mut out = f[..10].to_vec();
    out[1] = 33;
    out.extend_from_slice(&payload);
    let crc = calculate_crc(&out[1..], COMMAND_LONG_DATA::EXTRA_CRC);
    out.extend_from_slice(&crc.to_le_bytes());
    f.clear();
    out
}

#[tokio::test]
async fn fuzz_random_bytes_bad_crc_and_foreign_targets_are_dropped_and_counted() {
    let fleet = Fleet::start(cfg(AutopilotKind::ArduPilot)).await.unwrap();
    let addr = fleet.addr(1).unwrap();
    let mut c = Client::new(addr).await;
    let mut rng = StdRng::seed_from_u64(0x5EED);
    let valid = encode(MavHeader::default(), &arm_msg(1), None);
    for i in 0..3000 {
        let d: Vec<u8> = match i % 4 {
            // Pure noise, sometimes starting with a MAVLink start byte.
            0 => {
                let n = rng.random_range(1..300);
                let mut v: Vec<u8> = (0..n).map(|_| rng.random()).collect();
                if rng.random::<bool>() {
                    v[0] = 0xFD;
                }
                v
            }
            // A valid frame with one flipped byte (bad CRC or worse).
            1 => {
                let mut v = valid.clone();
                let k = rng.random_range(1..v.len());
                v[k] ^= rng.random_range(1..=255u8);
                v
            }
            // Truncated.
            2 => valid[..rng.random_range(1..valid.len())].to_vec(),
            // Noise around a frame.
            _ => {
                let mut v: Vec<u8> = (0..rng.random_range(0..20)).map(|_| rng.random()).collect();
                v.extend_from_slice(&valid);
                v.extend((0..rng.random_range(0..20)).map(|_| rng.random::<u8>()));
                v
            }
        };
        c.send_raw(&d).await;
    }
    // Frames for system 7 are for someone else.
    for _ in 0..5 {
        c.send(&arm_msg(7)).await;
    }
    // Still alive and answering; an unknown command id gets UNSUPPORTED. Datagrams are handled
    // in order, so the raw ack is in before the ack of the next (known) command.
    c.keep_raw = true;
    c.send_raw(&command_with_raw_id(42_424, 1)).await;
    let guided = [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert_eq!(
        c.command(1, MavCmd::MAV_CMD_DO_SET_MODE, guided).await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let unsupported = c.raw.iter().any(|d| {
        let mut i = 0;
        let mut found = false;
        while i + 12 <= d.len() && d[i] == 0xFD {
            let plen = d[i + 1] as usize;
            let id = u32::from_le_bytes([d[i + 7], d[i + 8], d[i + 9], 0]);
            if id == 77 && d[i + 10..i + 12] == 42_424u16.to_le_bytes() && d[i + 12] == 3 {
                found = true;
            }
            i += 12 + plen;
        }
        found
    });
    assert!(unsupported, "COMMAND_ACK(42424, UNSUPPORTED) came back");
    let s = fleet.stats(1).unwrap();
    assert!(s.drop_malformed > 500, "{s:?}");
    assert!(s.drop_bad_crc > 100, "{s:?}");
    assert!(s.drop_wrong_target >= 5, "{s:?}");
    assert!(
        s.rx_frames > 700,
        "frames embedded in noise still decode: {s:?}"
    );
    fleet.shutdown().await;
}

#[test]
fn codec_fuzz_never_panics() {
    let mut codec = sitl_mock::codec::Codec::new(1, 1, Some(KEY));
    let mut plain = sitl_mock::codec::Codec::new(1, 1, None);
    let mut rng = StdRng::seed_from_u64(99);
    let mut outcomes = 0u64;
    for _ in 0..50_000 {
        let n = rng.random_range(0..600);
        let mut v: Vec<u8> = (0..n).map(|_| rng.random()).collect();
        for _ in 0..rng.random_range(0..4) {
            if !v.is_empty() {
                let k = rng.random_range(0..v.len());
                v[k] = if rng.random() { 0xFD } else { 0xFE };
            }
        }
        codec.decode(&v, |_| outcomes += 1);
        plain.decode(&v, |_| outcomes += 1);
    }
    assert!(outcomes > 50_000);
}

#[tokio::test]
async fn parameters_streams_and_several_clients() {
    let fleet = Fleet::start(cfg(AutopilotKind::Px4)).await.unwrap();
    let addr = fleet.addr(1).unwrap();
    let mut a = Client::new(addr).await;
    let mut b = Client::new(addr).await;
    a.heartbeat().await;
    b.heartbeat().await;
    a.heartbeat_of(1).await;
    b.heartbeat_of(1).await;
    // Parameter list.
    a.send(&MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
    }))
    .await;
    let mut names = std::collections::BTreeSet::new();
    let count = a
        .wait_for(WAIT, |_, m| match m {
            MavMessage::PARAM_VALUE(p) => {
                names.insert(p.param_id.to_str().unwrap().to_string());
                (names.len() == p.param_count as usize).then_some(p.param_count)
            }
            _ => None,
        })
        .await
        .unwrap();
    assert!(count >= 10 && names.contains("COM_OF_LOSS_T") && names.contains("MPC_ACC_HOR_MAX"));
    // Set one, read it back.
    a.send(&MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: 2.5,
        target_system: 1,
        target_component: 1,
        param_id: "COM_OF_LOSS_T".into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    }))
    .await;
    let v = a
        .wait_for(WAIT, |_, m| match m {
            MavMessage::PARAM_VALUE(p) if p.param_id.to_str() == Ok("COM_OF_LOSS_T") => {
                Some(p.param_value)
            }
            _ => None,
        })
        .await
        .unwrap();
    assert_eq!(v, 2.5);
    // 50 Hz LOCAL_POSITION_NED on request (measured in simulated time).
    let r = a
        .command(
            1,
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [32.0, 20_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    let first = a.local_position(1).await.time_boot_ms;
    let mut n = 0;
    let last = a
        .wait_for(WAIT, |_, m| match m {
            MavMessage::LOCAL_POSITION_NED(p) => {
                n += 1;
                (n == 100).then_some(p.time_boot_ms)
            }
            _ => None,
        })
        .await
        .unwrap();
    let hz = 100.0 / ((last - first) as f64 / 1000.0);
    assert!((hz - 50.0).abs() < 3.0, "{hz} Hz");
    // One-shot request.
    let r = a
        .command(
            1,
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    a.wait_for(WAIT, |_, m| {
        matches!(m, MavMessage::AUTOPILOT_VERSION(_)).then_some(())
    })
    .await
    .unwrap();
    // The other client hears the same vehicle, including the ack of a's command.
    b.wait_for(WAIT, |_, m| {
        matches!(m, MavMessage::AUTOPILOT_VERSION(_)).then_some(())
    })
    .await
    .unwrap();
    // Takeoff while disarmed is refused.
    let nan = f32::NAN;
    let r = b
        .command(
            1,
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, nan, nan, nan, nan],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
    fleet.shutdown().await;
}

#[tokio::test]
async fn faults_silence_outage_and_drops() {
    let fleet = Fleet::start(FleetConfig {
        vehicles: 3,
        // Silent from 4 s: the mock heartbeats at 1 Hz of simulated time, only to clients it has
        // heard, so the heartbeats at 1, 2 and 3 s reach this test's client even on a loaded
        // machine (silence at 1 s raced the first heartbeat it could get).
        silent: vec![(2, 4.0)],
        vehicle_outages: vec![(
            3,
            Window {
                start_s: 0.0,
                end_s: 3.0,
            },
        )],
        rates: StreamRates {
            position_hz: 20.0,
            ..StreamRates::default()
        },
        ..cfg(AutopilotKind::Px4)
    })
    .await
    .unwrap();
    // Vehicle 2 answers before t = 4 s, never after (watched for 4 s of simulated time after
    // its last heartbeat).
    let mut c2 = Client::new(fleet.addr(2).unwrap()).await;
    c2.heartbeat().await;
    c2.heartbeat_of(2).await;
    c2.wait_for(Duration::from_millis(800), |_, m| match m {
        MavMessage::LOCAL_POSITION_NED(p) => (p.time_boot_ms >= 4500).then_some(()),
        _ => None,
    })
    .await
    .map(|_| panic!("vehicle 2 still talks after going silent"));
    // Vehicle 3 is cut off until t = 3 s, then talks.
    let mut c3 = Client::new(fleet.addr(3).unwrap()).await;
    loop {
        c3.heartbeat().await;
        if let Some(p) = c3
            .wait_for(Duration::from_millis(200), |_, m| match m {
                MavMessage::LOCAL_POSITION_NED(p) => Some(p.time_boot_ms),
                _ => None,
            })
            .await
        {
            assert!(p >= 3000, "heard during the outage at {p} ms");
            break;
        }
        assert!(fleet.sim_time() < 20.0, "vehicle 3 never came back");
    }
    assert!(fleet.stats(2).unwrap().drop_fault > 0);
    assert!(fleet.stats(3).unwrap().drop_fault > 0);
    fleet.shutdown().await;

    // Half the datagrams lost, each way.
    let fleet = Fleet::start(FleetConfig {
        faults: FaultConfig {
            drop_rate: 0.5,
            latency_s: 0.05,
            ..FaultConfig::default()
        },
        rates: StreamRates {
            position_hz: 50.0,
            ..StreamRates::default()
        },
        ..cfg(AutopilotKind::Px4)
    })
    .await
    .unwrap();
    let mut c = Client::new(fleet.addr(1).unwrap()).await;
    let mut got = 0;
    let mut times = Vec::new();
    while got < 60 {
        c.heartbeat().await;
        if let Some(t) = c
            .wait_for(Duration::from_millis(100), |_, m| match m {
                MavMessage::LOCAL_POSITION_NED(p) => Some(p.time_boot_ms),
                _ => None,
            })
            .await
        {
            got += 1;
            times.push(t);
        }
        assert!(fleet.sim_time() < 60.0);
    }
    let s = fleet.stats(1).unwrap();
    let lost =
        s.drop_fault as f64 / (s.tx_datagrams as f64 + s.drop_fault as f64 + s.rx_datagrams as f64);
    assert!(lost > 0.2, "{s:?}");
    fleet.shutdown().await;
}

#[tokio::test]
async fn ground_truth_csv_has_the_header_and_fleet_frame_rows() {
    let path = std::env::temp_dir().join(format!("sitl_mock_truth_{}.csv", std::process::id()));
    let fleet = Fleet::start(FleetConfig {
        vehicles: 2,
        truth_csv: Some(path.clone()),
        time_scale: 10.0,
        ..cfg(AutopilotKind::Px4)
    })
    .await
    .unwrap();
    let mut c = Client::new(fleet.addr(2).unwrap()).await;
    assert_eq!(
        c.command(2, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM)
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let nan = f32::NAN;
    let r = c
        .command(
            2,
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, nan, nan, nan, nan],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    c.wait_for(WAIT, |_, m| match m {
        MavMessage::LOCAL_POSITION_NED(p) => (p.z < -2.4).then_some(()),
        _ => None,
    })
    .await
    .unwrap();
    fleet.shutdown().await;
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::remove_file(&path).ok();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,id,x,y,z,vx,vy,vz"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert!(rows.len() > 20);
    let mut last_t = [-1.0f64; 3];
    let mut max_z = [0.0f64; 3];
    for r in &rows {
        let id = r[1] as usize;
        assert!(r[0] > last_t[id], "time increases per vehicle");
        last_t[id] = r[0];
        assert!(r[4] >= 0.0, "never below ground");
        max_z[id] = max_z[id].max(r[4]);
        // Grid spawn, 2 m spacing: vehicle 2 is 2 m east of vehicle 1.
        assert!((r[2] - 2.0 * (id as f64 - 1.0)).abs() < 1e-3, "{r:?}");
    }
    assert!(
        (rows[1][0] - rows[0][0]).abs() < 1e-9 && rows[2][0] > rows[0][0],
        "rows sorted by t then id"
    );
    assert!(max_z[2] > 2.3 && max_z[1] == 0.0, "{max_z:?}");
}
