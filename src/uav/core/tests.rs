//! UavCore failsafes with explicit times.

use super::*;

fn core() -> UavCore {
    UavCore::new(CoreConfig {
        uav_id: 2,
        control: ControlParams::default(),
        limits: Limits::default(),
        timeouts: Timeouts {
            position_stale_s: 0.5,
            goal_stale_s: 1.0,
            goal_hold_after_s: 5.0,
            neighbour_stale_s: 1.0,
            link_lost_s: 2.0,
            uav_lost_s: 3.0,
        },
        dt_s: 0.02,
        buildings: Vec::new(),
        obstacles: Vec::new(),
    })
}

fn state(p: [f64; 3], v: [f64; 3]) -> UavState {
    UavState {
        pos_enu_m: Vec3::from(p),
        vel_enu_mps: Vec3::from(v),
    }
}

fn goal(uav_id: u8, p: [f64; 3], v: [f64; 3]) -> SwarmMsg {
    SwarmMsg::Goal {
        uav_id,
        time_boot_ms: 0,
        pos_enu_m: Vec3::from(p),
        vel_enu_mps: Vec3::from(v),
    }
}

fn accel(d: Decision) -> (Vec3, Option<Goal>, GoalSource) {
    match d {
        Decision::Accel {
            command,
            goal,
            source,
        } => (command.accel_enu_mps2, goal, source),
        Decision::Hold(r) => panic!("hold: {r:?}"),
    }
}

#[test]
fn no_or_stale_position_holds() {
    let mut c = core();
    assert_eq!(c.step(0.0), Decision::Hold(HoldReason::NoPosition));
    c.on_own_state(1.0, state([0.0, 0.0, 5.0], [0.0; 3]));
    c.on_swarm(1.0, &goal(2, [10.0, 0.0, 5.0], [0.0; 3]));
    let (a, _, src) = accel(c.step(1.4));
    assert_eq!(src, GoalSource::Fresh);
    assert!(a.x > 0.0, "towards the goal: {a}");
    match c.step(1.51) {
        Decision::Hold(HoldReason::PositionStale { age_s }) => assert!((age_s - 0.51).abs() < 1e-9),
        d => panic!("{d:?}"),
    }
    // Positions come back: control resumes.
    c.on_own_state(2.0, state([0.0, 0.0, 5.0], [0.0; 3]));
    accel(c.step(2.0));
    // Non-finite states are not taken.
    c.on_own_state(2.1, state([f64::NAN, 0.0, 5.0], [0.0; 3]));
    assert_eq!(c.own().unwrap().1, 2.0);
}

#[test]
fn goal_loss_extrapolates_then_holds_where_it_was() {
    let mut c = core();
    c.on_own_state(0.0, state([0.0, 0.0, 5.0], [1.0, 0.0, 0.0]));
    // Goals for other UAVs are ignored.
    c.on_swarm(0.0, &goal(3, [50.0, 0.0, 5.0], [0.0; 3]));
    let (_, g, src) = accel(c.step(0.0));
    assert_eq!((g, src), (None, GoalSource::None));
    c.on_swarm(0.0, &goal(2, [1.0, 0.0, 5.0], [1.0, 0.0, 0.0]));
    let (_, g, src) = accel(c.step(0.5));
    assert_eq!(src, GoalSource::Fresh);
    assert!((g.unwrap().pos_enu_m - Vec3::new(1.5, 0.0, 5.0)).norm() < 1e-12);
    // Stale goal: keeps moving with its velocity.
    c.on_own_state(3.0, state([3.5, 0.0, 5.0], [1.0, 0.0, 0.0]));
    let (_, g, src) = accel(c.step(3.0));
    assert_eq!(src, GoalSource::Extrapolated);
    let g = g.unwrap();
    assert!((g.pos_enu_m - Vec3::new(4.0, 0.0, 5.0)).norm() < 1e-12);
    assert_eq!(g.vel_enu_mps, Vec3::new(1.0, 0.0, 0.0));
    // Past goal_hold_after_s: hold where the UAV was when holding started.
    c.on_own_state(5.2, state([5.6, 0.0, 5.0], [1.0, 0.0, 0.0]));
    let (a, g, src) = accel(c.step(5.2));
    assert_eq!(src, GoalSource::Hold);
    assert_eq!(
        g.unwrap(),
        Goal {
            pos_enu_m: Vec3::new(5.6, 0.0, 5.0),
            vel_enu_mps: Vec3::zeros()
        }
    );
    assert!(a.x < 0.0, "brakes: {a}");
    // The hold point stays put while the UAV drifts on.
    c.on_own_state(6.0, state([6.0, 0.0, 5.0], [0.2, 0.0, 0.0]));
    let (_, g, _) = accel(c.step(6.0));
    assert_eq!(g.unwrap().pos_enu_m, Vec3::new(5.6, 0.0, 5.0));
    // A new goal ends the hold.
    c.on_swarm(6.1, &goal(2, [9.0, 0.0, 5.0], [0.0; 3]));
    let (_, g, src) = accel(c.step(6.1));
    assert_eq!(src, GoalSource::Fresh);
    assert_eq!(g.unwrap().pos_enu_m, Vec3::new(9.0, 0.0, 5.0));
}

#[test]
fn engage_hold_point_before_any_goal() {
    let mut c = core();
    c.set_hold(Vec3::new(0.0, 0.0, 5.0));
    c.on_own_state(0.0, state([0.0, 0.0, 0.0], [0.0; 3]));
    let (a, g, src) = accel(c.step(0.0));
    assert_eq!(src, GoalSource::Hold);
    assert_eq!(g.unwrap().pos_enu_m, Vec3::new(0.0, 0.0, 5.0));
    assert!(a.z > 0.0, "climbs: {a}");
}

#[test]
fn stale_neighbours_are_dropped_and_own_state_is_not_a_neighbour() {
    let mut c = core();
    c.on_own_state(0.0, state([0.0, 0.0, 5.0], [0.0; 3]));
    let n = |id, x: f64| SwarmMsg::State {
        uav_id: id,
        time_boot_ms: 0,
        pos_enu_m: Vec3::new(x, 0.0, 5.0),
        vel_enu_mps: Vec3::zeros(),
    };
    c.on_swarm(0.0, &n(2, 0.5)); // our own id: ignored
    c.on_swarm(0.0, &n(3, 0.6));
    c.on_swarm(0.5, &n(4, -0.6));
    let (a, _, _) = accel(c.step(0.5));
    assert_eq!(c.neighbour_ids(), vec![3, 4]);
    assert!(a.norm() < 1e-9, "symmetric neighbours cancel: {a}");
    c.on_own_state(1.2, state([0.0, 0.0, 5.0], [0.0; 3]));
    let (a, _, _) = accel(c.step(1.2));
    assert_eq!(c.neighbour_ids(), vec![4]);
    assert!(a.x > 0.0, "pushed away from 4 at -x: {a}");
    c.on_own_state(1.6, state([0.0, 0.0, 5.0], [0.0; 3]));
    c.step(1.6);
    assert!(c.neighbour_ids().is_empty());
}

#[test]
fn live_obstacles_are_avoided_and_expire() {
    let mut c = core();
    c.on_own_state(0.0, state([0.0, 0.0, 5.0], [0.0; 3]));
    let o = |x: f64| SwarmMsg::Obstacle {
        obstacle_id: 7,
        time_boot_ms: 0,
        pos_enu_m: Vec3::new(x, 0.0, 5.0),
        radius_m: 0.5,
    };
    c.on_swarm(0.0, &o(1.0));
    let (a, _, _) = accel(c.step(0.0));
    assert_eq!(c.live_obstacle_count(), 1);
    assert!(a.x < 0.0, "pushed away from the obstacle: {a}");
    c.on_own_state(5.5, state([0.0, 0.0, 5.0], [0.0; 3]));
    c.step(5.5);
    assert_eq!(c.live_obstacle_count(), 0);
}

#[test]
fn neighbours_are_carried_on_with_their_velocity() {
    // A neighbour heard 0.5 s ago at 3 m, closing at 2 m/s: it is at 2 m now... and 0.4 s later
    // at 1.2 m, inside r_d, so the UAV is pushed away although no new state arrived.
    let mut c = core();
    c.on_swarm(
        0.0,
        &SwarmMsg::State {
            uav_id: 3,
            time_boot_ms: 0,
            pos_enu_m: Vec3::new(3.0, 0.0, 5.0),
            vel_enu_mps: Vec3::new(-2.0, 0.0, 0.0),
        },
    );
    c.on_own_state(0.9, state([0.0, 0.0, 5.0], [0.0; 3]));
    let (a, _, _) = accel(c.step(0.9));
    assert!(a.x < -1.0, "repelled by where the neighbour is now: {a}");
    // Without the carry-on it would have sat at 3 m, beyond r_d: no push at all.
}
