//! Property tests of the whole control step and the collision profile.

use super::*;
use crate::world::SurfacePoint;
use proptest::prelude::*;

fn vec3(range: f64) -> impl Strategy<Value = Vec3> {
    (-range..range, -range..range, -range..range).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn state(range: f64) -> impl Strategy<Value = UavState> {
    (vec3(range), vec3(10.0)).prop_map(|(p, v)| UavState {
        pos_enu_m: p,
        vel_enu_mps: v,
    })
}

fn within(a: &Vec3, l: &Limits) -> bool {
    let eps = 1e-9;
    (a.x * a.x + a.y * a.y).sqrt() <= l.accel_hor_max_mps2 + eps
        && a.z <= l.accel_up_max_mps2 + eps
        && a.z >= -l.accel_down_max_mps2 - eps
}

fn obstacle_view() -> impl Strategy<Value = ObstacleView> {
    (0u32..5, -1.0..5.0f64, vec3(1.0), 0.0..3.0f64, vec3(1.0)).prop_map(|(key, c, n, r, v)| {
        let n = if n.norm() > 1e-6 {
            n.normalize()
        } else {
            Vec3::x()
        };
        ObstacleView {
            key,
            surface: SurfacePoint {
                point_enu_m: Vec3::zeros(),
                clearance_m: c,
                outward: n,
            },
            radius_m: r,
            vel_enu_mps: v,
        }
    })
}

proptest! {
    #[test]
    fn command_is_finite_and_within_limits(
        own in state(20.0),
        goal in proptest::option::of((vec3(50.0), vec3(3.0))),
        neighbours in proptest::collection::vec(state(20.0), 0..12),
        obstacles in proptest::collection::vec(obstacle_view(), 0..10),
        mode in prop_oneof![Just(AvoidanceMode::Off), Just(AvoidanceMode::Planar), Just(AvoidanceMode::ThreeD)],
        vb in vec3(2.0),
        dt in 0.001..0.5f64,
    ) {
        let params = ControlParams { avoidance: mode, ..Default::default() };
        let limits = Limits::default();
        let mut mem = AvoidanceMemory::default();
        let input = ControlInput {
            own,
            goal: goal.map(|(p, v)| Goal { pos_enu_m: p, vel_enu_mps: v }),
            neighbours: &neighbours,
            obstacles: &obstacles,
            barrier_vel_enu_mps: vb,
            dt_s: dt,
        };
        let cmd = compute(&params, &limits, &mut mem, &input);
        prop_assert!(is_finite(&cmd.accel_enu_mps2));
        prop_assert!(within(&cmd.accel_enu_mps2, &limits), "{:?}", cmd.accel_enu_mps2);
        prop_assert!((0.0..=1.0).contains(&cmd.formation_share));
    }

    #[test]
    fn collision_magnitude_is_monotone_and_finite(d1 in 0.0..3.0f64, d2 in 0.0..3.0f64) {
        let p = ControlParams::default();
        let f = |d| collision::repulsion_magnitude(p.k_c1, d, p.safety_range_m, p.detection_range_m, p.repulsion_max_mps2);
        let (near, far) = if d1 <= d2 { (d1, d2) } else { (d2, d1) };
        prop_assert!(f(near).is_finite() && f(far).is_finite());
        prop_assert!(f(near) >= f(far), "f({near}) = {} < f({far}) = {}", f(near), f(far));
        prop_assert!(f(near) <= p.repulsion_max_mps2);
    }

    #[test]
    fn non_finite_inputs_never_reach_the_setpoint(
        own in state(20.0),
        bad in prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)],
        which in 0usize..4,
    ) {
        let params = ControlParams { avoidance: AvoidanceMode::ThreeD, ..Default::default() };
        let limits = Limits::default();
        let mut mem = AvoidanceMemory::default();
        let mut own = own;
        let mut neighbour = UavState { pos_enu_m: own.pos_enu_m + Vec3::x() * 1.2, vel_enu_mps: Vec3::zeros() };
        let mut goal = Goal { pos_enu_m: Vec3::zeros(), vel_enu_mps: Vec3::x() };
        match which {
            0 => own.pos_enu_m.x = bad,
            1 => neighbour.vel_enu_mps.y = bad,
            2 => goal.pos_enu_m.z = bad,
            _ => own.vel_enu_mps.z = bad,
        }
        let input = ControlInput {
            own, goal: Some(goal), neighbours: &[neighbour], obstacles: &[],
            barrier_vel_enu_mps: Vec3::x(), dt_s: 0.02,
        };
        let cmd = compute(&params, &limits, &mut mem, &input);
        prop_assert!(is_finite(&cmd.accel_enu_mps2));
        prop_assert!(within(&cmd.accel_enu_mps2, &limits));
    }
}

#[test]
fn a_close_neighbour_beats_a_goal_behind_it() {
    // The goal lies 5 m beyond a neighbour 1.3 m away: the command must not point at the neighbour.
    let params = ControlParams::default();
    let limits = Limits::default();
    let mut mem = AvoidanceMemory::default();
    let own = UavState {
        pos_enu_m: Vec3::zeros(),
        vel_enu_mps: Vec3::zeros(),
    };
    let other = UavState {
        pos_enu_m: Vec3::new(1.3, 0.0, 0.0),
        vel_enu_mps: Vec3::zeros(),
    };
    let input = ControlInput {
        own,
        goal: Some(Goal {
            pos_enu_m: Vec3::new(6.0, 0.0, 0.0),
            vel_enu_mps: Vec3::zeros(),
        }),
        neighbours: &[other],
        obstacles: &[],
        barrier_vel_enu_mps: Vec3::zeros(),
        dt_s: 0.02,
    };
    let cmd = compute(&params, &limits, &mut mem, &input);
    assert!(
        cmd.terms.formation.x > 10.0,
        "the goal pulls hard: {:?}",
        cmd.terms
    );
    assert!(cmd.accel_enu_mps2.x <= 0.0, "separation wins: {:?}", cmd);
    assert_eq!(cmd.formation_share, 0.0);
}

#[test]
fn no_goal_means_avoidance_only() {
    let params = ControlParams::default();
    let limits = Limits::default();
    let mut mem = AvoidanceMemory::default();
    let own = UavState {
        pos_enu_m: Vec3::zeros(),
        vel_enu_mps: Vec3::zeros(),
    };
    let input = ControlInput {
        own,
        goal: None,
        neighbours: &[],
        obstacles: &[],
        barrier_vel_enu_mps: Vec3::x(),
        dt_s: 0.02,
    };
    assert_eq!(
        compute(&params, &limits, &mut mem, &input).accel_enu_mps2,
        Vec3::zeros()
    );
}
