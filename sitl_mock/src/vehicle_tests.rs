//! Tests of the sans-io vehicle core: bytes in, bytes out, time advanced by hand.

use crate::config::{FleetConfig, NoiseConfig, WindConfig};
use crate::faults::FaultConfig;
use crate::stats::VehicleStats;
use crate::vehicle::VehicleCore;
use mavlink::dialects::ardupilotmega::*;
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion};
use std::net::SocketAddr;
use std::sync::Arc;

fn client() -> SocketAddr {
    "127.0.0.1:40000".parse().unwrap()
}

fn frame(msg: &MavMessage) -> Vec<u8> {
    let mut b = Vec::new();
    mavlink::write_v2_msg(
        &mut b,
        MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        },
        msg,
    )
    .unwrap();
    b
}

fn decode_all(core: &VehicleCore) -> Vec<MavMessage> {
    let (dgs, _) = core.ready();
    let mut out = Vec::new();
    for d in dgs {
        let mut r = MavlinkReader::new(&d[..]);
        while let Ok((_, m)) = r.read_message::<MavMessage>(MavlinkVersion::V2) {
            out.push(m);
        }
    }
    out
}

fn arm() -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: 1.0,
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

#[test]
fn a_command_datagram_is_answered_to_its_sender() {
    let stats = Arc::new(VehicleStats::default());
    let mut core = VehicleCore::new(&FleetConfig::default(), 1, vec![], stats.clone());
    core.on_datagram(client(), &frame(&arm()));
    let msgs = decode_all(&core);
    assert!(msgs.iter().any(|m| matches!(m, MavMessage::COMMAND_ACK(a)
        if a.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && a.result == MavResult::MAV_RESULT_ACCEPTED)));
    let dests: Vec<_> = core.ready().1.copied().collect();
    assert_eq!(dests, vec![client()]);
    core.clear_ready();
    // Telemetry at t = 0 and the heartbeat a second later, in simulated time.
    core.advance_to(1.0);
    let msgs = decode_all(&core);
    assert!(
        msgs.iter()
            .filter(|m| matches!(m, MavMessage::HEARTBEAT(_)))
            .count()
            == 2
    );
    assert_eq!(stats.snapshot().rx_frames, 1);
}

#[test]
fn junk_does_not_make_a_peer() {
    let stats = Arc::new(VehicleStats::default());
    let mut core = VehicleCore::new(&FleetConfig::default(), 1, vec![], stats.clone());
    core.on_datagram(client(), &[0x55; 40]);
    core.advance_to(0.5);
    assert_eq!(core.ready().1.count(), 0);
    assert_eq!(stats.snapshot().drop_malformed, 1);
}

fn flown(seed: u64) -> Vec<[f64; 3]> {
    let cfg = FleetConfig {
        seed,
        wind: WindConfig {
            gust_sigma_mps2: 1.0,
            gust_tau_s: 1.0,
        },
        noise: NoiseConfig {
            pos_sigma_m: 0.2,
            vel_sigma_mps: 0.1,
        },
        ..FleetConfig::default()
    };
    let mut core = VehicleCore::new(&cfg, 1, vec![], Arc::new(VehicleStats::default()));
    core.on_datagram(client(), &frame(&arm()));
    let takeoff = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param7: f32::NAN,
        command: MavCmd::MAV_CMD_NAV_TAKEOFF,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    core.on_datagram(client(), &frame(&takeoff));
    let mut out = Vec::new();
    for k in 1..=40 {
        core.advance_to(k as f64 * 0.25);
        out.push(core.truth_now().pos);
    }
    out
}

#[test]
fn gusts_and_noise_are_seeded() {
    let a = flown(3);
    assert_eq!(a, flown(3), "same seed, same flight");
    assert_ne!(a, flown(4), "another seed, other gusts");
    // Gusts push it around but the position hold copes.
    let last = a.last().unwrap();
    assert!(
        last[0].abs() < 1.5 && (last[2] - 2.5).abs() < 1.0,
        "{last:?}"
    );
}

#[test]
fn outgoing_latency_delays_datagrams_in_simulated_time() {
    let cfg = FleetConfig {
        faults: FaultConfig {
            latency_s: 0.5,
            ..FaultConfig::default()
        },
        ..FleetConfig::default()
    };
    let mut core = VehicleCore::new(&cfg, 1, vec![], Arc::new(VehicleStats::default()));
    core.on_datagram(client(), &frame(&arm()));
    // The command itself waits 0.5 s on the way in, its ack 0.5 s on the way out.
    core.advance_to(0.9);
    assert!(!decode_all(&core)
        .iter()
        .any(|m| matches!(m, MavMessage::COMMAND_ACK(_))));
    core.advance_to(1.05);
    assert!(decode_all(&core)
        .iter()
        .any(|m| matches!(m, MavMessage::COMMAND_ACK(_))));
}

fn param_set(name: &str, value: f32) -> MavMessage {
    MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: value,
        target_system: 1,
        target_component: 1,
        param_id: name.into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

#[test]
fn sim_link_cut_s_answers_then_cuts_both_ways_then_restores() {
    let stats = Arc::new(VehicleStats::default());
    let mut core = VehicleCore::new(&FleetConfig::default(), 1, vec![], stats.clone());
    core.advance_to(1.0);
    core.clear_ready();
    core.on_datagram(client(), &frame(&param_set("SIM_LINK_CUT_S", 2.0)));
    // The answer still goes out, echoing the value set.
    let msgs = decode_all(&core);
    assert!(
        msgs.iter().any(|m| matches!(m, MavMessage::PARAM_VALUE(p)
            if p.param_id.to_str() == Ok("SIM_LINK_CUT_S") && p.param_value == 2.0)),
        "{msgs:?}"
    );
    core.clear_ready();
    // During the cut [1, 3): no telemetry out, and commands in are lost (never acted upon).
    core.advance_to(1.5);
    core.on_datagram(client(), &frame(&arm()));
    core.advance_to(2.99);
    assert!(core.ready().0.is_empty(), "nothing leaves during the cut");
    assert!(!core.autopilot().armed(), "nothing arrives during the cut");
    assert!(stats.snapshot().drop_fault > 10);
    // Restored at 3 s: telemetry resumes, stamped from 3 s on, and the trigger reads 0.
    core.advance_to(3.2);
    let msgs = decode_all(&core);
    let times: Vec<u32> = msgs
        .iter()
        .filter_map(|m| match m {
            MavMessage::LOCAL_POSITION_NED(p) => Some(p.time_boot_ms),
            _ => None,
        })
        .collect();
    assert!(!times.is_empty() && times[0] >= 3000, "{times:?}");
    assert_eq!(core.autopilot().params().get("SIM_LINK_CUT_S"), 0.0);
    core.clear_ready();
    core.on_datagram(client(), &frame(&arm()));
    assert!(core.autopilot().armed(), "commands work again");
}
