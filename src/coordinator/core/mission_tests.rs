//! The mission gate, pause / continue and route progress of the coordinator core.

use super::tests::{fleet, fly};
use super::*;
use crate::mission::{EndAction, Plan, PlanWaypoint};

/// Waypoints at x = 3 and x = 8 along the barrier's path (x), ending with a landing.
fn plan() -> Plan {
    let w = |seq, x| PlanWaypoint {
        seq,
        pos_enu_m: Vec3::new(x, 0.0, 5.0),
        speed_mps: 1.0,
    };
    Plan {
        waypoints: vec![w(1, 3.0), w(2, 8.0)],
        end: EndAction::Land,
        end_seq: Some(3),
    }
}

#[test]
fn a_stored_mission_holds_the_barrier_until_mission_start() {
    let mut c = Coordinator::new(&fleet(""), 1);
    c.set_plan(Some(plan()));
    assert!(c.waiting_for_start());
    assert_eq!(c.pause(0.0), Err(MissionDenied::NotStarted));
    let goals = fly(&mut c, &[1, 2, 3], 0.0, START_WAIT_S + 1.0);
    assert!(goals.is_empty(), "no goals while the mission waits");
    assert_eq!(c.t_barrier(), None);
    assert_eq!(c.route_progress(), None);
    c.start_mission(11.0).unwrap();
    let goals = fly(&mut c, &[1, 2, 3], 11.0, 12.0);
    assert_eq!(goals.len(), 3);
    assert!(c.t_barrier().unwrap() > 0.5);
}

#[test]
fn mission_start_without_a_mission_is_denied_and_without_one_the_barrier_starts_as_before() {
    let mut c = Coordinator::new(&fleet(""), 1);
    assert_eq!(c.start_mission(0.0), Err(MissionDenied::NoMission));
    fly(&mut c, &[1, 2, 3], 0.0, 1.0);
    assert!(c.t_barrier().is_some());
}

#[test]
fn pause_stops_the_mission_clock_and_continue_runs_it_on_from_there() {
    let mut c = Coordinator::new(&fleet(""), 1);
    fly(&mut c, &[1, 2, 3], 0.0, 3.0);
    c.pause(3.0).unwrap();
    let t_pause = c.t_barrier().unwrap();
    assert!(
        (t_pause - 3.0).abs() < 1e-9,
        "paused at the command's time: {t_pause}"
    );
    let goals = fly(&mut c, &[1, 2, 3], 3.0, 8.0);
    assert_eq!(c.t_barrier(), Some(t_pause), "the clock stands");
    assert!(
        goals.iter().all(|(_, g)| g.vel_enu_mps == Vec3::zeros()),
        "no velocity while paused"
    );
    let x = c.planner().unwrap().barrier().origin_enu_m().x;
    c.resume(8.0);
    let goals = fly(&mut c, &[1, 2, 3], 8.0, 9.05);
    let t = c.t_barrier().unwrap();
    assert!(
        (t - (t_pause + 1.0)).abs() < 0.11,
        "runs on from the pause: {t} vs {t_pause}"
    );
    assert!(goals.iter().all(|(_, g)| g.vel_enu_mps.x > 0.5));
    assert!(c.planner().unwrap().barrier().origin_enu_m().x > x);
}

#[test]
fn route_progress_follows_the_one_leg_barrier() {
    let mut c = Coordinator::new(&fleet(""), 1);
    c.set_plan(Some(plan()));
    c.start_mission(0.0).unwrap();
    fly(&mut c, &[1, 2, 3], 0.0, 1.0);
    assert_eq!(
        c.route_progress(),
        Some(RouteProgress {
            current_seq: 1,
            reached: vec![]
        })
    );
    // The barrier centre moves from x = 0 at 1 m/s.
    fly(&mut c, &[1, 2, 3], 1.0, 4.5);
    assert_eq!(
        c.route_progress(),
        Some(RouteProgress {
            current_seq: 2,
            reached: vec![1]
        })
    );
    fly(&mut c, &[1, 2, 3], 4.5, 9.5);
    assert_eq!(
        c.route_progress(),
        Some(RouteProgress {
            current_seq: 3,
            reached: vec![1, 2]
        })
    );
    // Clearing the mission does not stop the barrier.
    c.set_plan(None);
    fly(&mut c, &[1, 2, 3], 9.5, 10.0);
    assert!(c.t_barrier().unwrap() > 9.0);
    assert_eq!(c.route_progress(), None);
}
