//! End-to-end flights over loopback UDP with the `mavlink` crate as the client: the PX4
//! offboard sequence and the ArduPilot guided sequence, several vehicles at once.

mod common;

use common::*;
use mavlink::dialects::ardupilotmega::*;
use sitl_mock::{AutopilotKind, Fleet, FleetConfig, Spawn, StreamRates, VehicleHandle};
use std::time::Duration;
use tokio::sync::watch;
use tokio::time::Instant;

const SCALE: f64 = 5.0;
/// 10 Hz of simulated time at SCALE = 5.
const STREAM_PERIOD: Duration = Duration::from_millis(20);
const N: usize = 3;

fn config(kind: AutopilotKind) -> FleetConfig {
    FleetConfig {
        vehicles: N,
        autopilot: kind,
        base_port: 0,
        time_scale: SCALE,
        rates: StreamRates {
            position_hz: 20.0,
            attitude_hz: 5.0,
            ..StreamRates::default()
        },
        ..FleetConfig::default()
    }
}

fn px4_loiter() -> u32 {
    (4 << 16) | (3 << 24)
}

fn speed(p: &LOCAL_POSITION_NED_DATA) -> f32 {
    (p.vx * p.vx + p.vy * p.vy + p.vz * p.vz).sqrt()
}

async fn px4_sequence(v: VehicleHandle) {
    let id = v.id;
    let mut c = Client::new(v.addr).await;
    c.heartbeat().await;
    let hb = c.heartbeat_of(id).await;
    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_QUADROTOR);
    assert_eq!(hb.custom_mode, px4_loiter());
    let offboard = [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert_eq!(
        c.command(id, MavCmd::MAV_CMD_DO_SET_MODE, offboard).await,
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        "OFFBOARD before any setpoint"
    );
    // Stream zero-acceleration setpoints, then OFFBOARD is accepted (after ~1 s of stream).
    let (tx, rx) = watch::channel(Some(accel_setpoint(id, [0.0; 3])));
    let streamer = spawn_streamer(c.sock.clone(), v.addr, None, STREAM_PERIOD, rx);
    let deadline = Instant::now() + WAIT;
    let mut tries = 0;
    loop {
        tries += 1;
        let r = c.command(id, MavCmd::MAV_CMD_DO_SET_MODE, offboard).await;
        if r == MavResult::MAV_RESULT_ACCEPTED {
            break;
        }
        assert_eq!(r, MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
        assert!(Instant::now() < deadline, "OFFBOARD never accepted");
    }
    assert!(tries > 1, "OFFBOARD must need a prior stream");
    let arm = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert_eq!(
        c.command(id, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, arm)
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let hb = c
        .wait_for(WAIT, |h, m| match m {
            MavMessage::HEARTBEAT(hb) if h.system_id == id as u32 => Some(hb.clone()),
            _ => None,
        })
        .await
        .unwrap();
    assert!(hb
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
    assert_eq!(hb.custom_mode, px4_offboard_custom_mode());

    // Fly by acceleration: a PD loop on LOCAL_POSITION_NED to a point 5 m up.
    let target = [3.0f32, -2.0, -5.0];
    let deadline = Instant::now() + Duration::from_secs(20);
    let last = loop {
        let p = c.local_position(id).await;
        let e = [target[0] - p.x, target[1] - p.y, target[2] - p.z];
        let a = [
            (1.2 * e[0] - 2.0 * p.vx).clamp(-3.0, 3.0),
            (1.2 * e[1] - 2.0 * p.vy).clamp(-3.0, 3.0),
            (1.2 * e[2] - 2.0 * p.vz).clamp(-3.0, 3.0),
        ];
        tx.send_replace(Some(accel_setpoint(id, a)));
        if e.iter().all(|x| x.abs() < 0.3) && speed(&p) < 0.3 {
            break p;
        }
        assert!(
            Instant::now() < deadline,
            "vehicle {id} never reached the target: {p:?}"
        );
    };
    // Ground truth is in the fleet frame: spawn + local (ENU = (e, n, -d)).
    let spawn = Spawn::Grid { spacing_m: 2.0 }.position(id, N);
    let truth = v.truth();
    let expect = [
        spawn[0] + last.y as f64,
        spawn[1] + last.x as f64,
        -last.z as f64,
    ];
    for k in 0..3 {
        assert!(
            (truth.pos[k] - expect[k]).abs() < 0.5,
            "truth {truth:?} vs {expect:?}"
        );
    }
    // Stop streaming: after COM_OF_LOSS_T (1 s) PX4 leaves OFFBOARD and holds.
    tx.send_replace(None);
    let sent = streamer.await.unwrap();
    assert!(sent > 20);
    let t_stop = c.local_position(id).await.time_boot_ms;
    let mut t_seen = t_stop;
    let mut text = false;
    let t_fs = c
        .wait_for(WAIT, |h, m| {
            match m {
                MavMessage::LOCAL_POSITION_NED(p) if h.system_id == id as u32 => {
                    t_seen = p.time_boot_ms
                }
                MavMessage::STATUSTEXT(_) => text = true,
                MavMessage::HEARTBEAT(hb)
                    if h.system_id == id as u32 && hb.custom_mode == px4_loiter() =>
                {
                    return Some(t_seen)
                }
                _ => {}
            }
            None
        })
        .await
        .expect("failsafe to hold");
    let dt = (t_fs - t_stop) as f64 / 1000.0;
    assert!(
        (0.8..=2.6).contains(&dt),
        "failsafe after {dt} s of simulated time"
    );
    assert!(text, "a STATUSTEXT announces the failsafe");
    // Holds where it was.
    let p = c
        .wait_for(WAIT, |h, m| match m {
            MavMessage::LOCAL_POSITION_NED(p) if h.system_id == id as u32 && speed(p) < 0.05 => {
                Some(p.clone())
            }
            _ => None,
        })
        .await
        .expect("holds");
    assert!((p.z - target[2]).abs() < 1.0, "{p:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_offboard_acceleration_flight_and_failsafe_on_three_vehicles() {
    let fleet = Fleet::start(config(AutopilotKind::Px4)).await.unwrap();
    let mut set = tokio::task::JoinSet::new();
    for v in fleet.vehicles() {
        set.spawn(px4_sequence(v.clone()));
    }
    while let Some(r) = set.join_next().await {
        r.expect("vehicle sequence");
    }
    let s = fleet.total_stats();
    assert_eq!(s.dropped_frames(), 0, "{s:?}");
    assert_eq!(s.send_errors, 0);
    fleet.shutdown().await;
}

async fn ardupilot_sequence(v: VehicleHandle) {
    let id = v.id;
    let mut c = Client::new(v.addr).await;
    c.heartbeat().await;
    let hb = c.heartbeat_of(id).await;
    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
    assert_eq!(hb.custom_mode, 0, "boots in STABILIZE");
    let takeoff = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 5.0];
    assert_eq!(
        c.command(id, MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff).await,
        MavResult::MAV_RESULT_FAILED,
        "takeoff while disarmed"
    );
    let guided = [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert_eq!(
        c.command(id, MavCmd::MAV_CMD_DO_SET_MODE, guided).await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let arm = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert_eq!(
        c.command(id, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, arm)
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    c.wait_for(WAIT, |h, m| match m {
        MavMessage::HEARTBEAT(hb) if h.system_id == id as u32 => (hb.custom_mode == 4
            && hb
                .base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED))
        .then_some(()),
        _ => None,
    })
    .await
    .expect("GUIDED and armed");
    assert_eq!(
        c.command(id, MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff).await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    c.wait_for(Duration::from_secs(15), |h, m| match m {
        MavMessage::LOCAL_POSITION_NED(p) if h.system_id == id as u32 => {
            ((p.z + 5.0).abs() < 0.15 && p.vz.abs() < 0.1).then_some(())
        }
        _ => None,
    })
    .await
    .expect("reaches 5 m");
    // Velocity setpoints: 1.5 m/s north.
    let (tx, rx) = watch::channel(Some(velocity_setpoint(id, [1.5, 0.0, 0.0])));
    let streamer = spawn_streamer(c.sock.clone(), v.addr, None, STREAM_PERIOD, rx);
    c.wait_for(WAIT, |h, m| match m {
        MavMessage::LOCAL_POSITION_NED(p) if h.system_id == id as u32 => {
            ((p.vx - 1.5).abs() < 0.05).then_some(())
        }
        _ => None,
    })
    .await
    .expect("reaches 1.5 m/s");
    tx.send_replace(None);
    streamer.await.unwrap();
    let t_last = c.local_position(id).await.time_boot_ms;
    // Keeps going until GUID_TIMEOUT (3 s), then stops.
    let t_stopped = c
        .wait_for(Duration::from_secs(15), |h, m| match m {
            MavMessage::LOCAL_POSITION_NED(p) if h.system_id == id as u32 => {
                let since = (p.time_boot_ms - t_last) as f64 / 1000.0;
                if since < 2.7 {
                    assert!(
                        p.vx > 1.3,
                        "slowed down early, {since} s after the last setpoint: {p:?}"
                    );
                }
                (speed(p) < 0.1).then_some(p.time_boot_ms)
            }
            _ => None,
        })
        .await
        .expect("stops after GUID_TIMEOUT");
    let dt = (t_stopped - t_last) as f64 / 1000.0;
    assert!(
        (3.0..=6.0).contains(&dt),
        "stopped {dt} s after the last setpoint"
    );
    let hb = c.heartbeat_of(id).await;
    assert_eq!(hb.custom_mode, 4, "still GUIDED");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_guided_takeoff_velocity_and_guid_timeout_on_three_vehicles() {
    let fleet = Fleet::start(config(AutopilotKind::ArduPilot))
        .await
        .unwrap();
    let mut set = tokio::task::JoinSet::new();
    for v in fleet.vehicles() {
        set.spawn(ardupilot_sequence(v.clone()));
    }
    while let Some(r) = set.join_next().await {
        r.expect("vehicle sequence");
    }
    assert_eq!(fleet.total_stats().dropped_frames(), 0);
    fleet.shutdown().await;
}
