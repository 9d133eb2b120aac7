//! The overload hold: a daemon that cannot keep its deadlines holds where it is with the
//! control law (and so avoidance) on, and rejoins through the goal ramp.

use super::tests::{accel, core, goal, nb, state};
use super::*;

#[test]
fn an_overloaded_core_holds_where_it_is_with_avoidance_on_then_rejoins_through_the_ramp() {
    let mut c = core();
    c.on_own_state(0.0, state([0.0, 0.0, 5.0], [1.0, 0.0, 0.0]));
    c.on_swarm(0.0, &goal(2, [1.0, 0.0, 5.0], [1.0, 0.0, 0.0]));
    let (_, _, src) = accel(c.step(0.0));
    assert_eq!(src, GoalSource::Fresh);
    // Overloaded: the next step fixes the hold point where the UAV is, and brakes.
    c.set_overload_hold(true);
    c.on_own_state(0.5, state([0.5, 0.0, 5.0], [1.0, 0.0, 0.0]));
    c.on_swarm(0.5, &goal(2, [1.5, 0.0, 5.0], [1.0, 0.0, 0.0]));
    let (a, g, src) = accel(c.step(0.5));
    assert_eq!(src, GoalSource::Hold);
    assert_eq!(
        g.unwrap(),
        Goal {
            pos_enu_m: Vec3::new(0.5, 0.0, 5.0),
            vel_enu_mps: Vec3::zeros()
        }
    );
    assert!(a.x < 0.0, "brakes: {a}");
    // Avoidance stays on: a neighbour coming at it from +y, 1.6 m away, pushes it to -y.
    c.set_overload_hold(true);
    c.on_own_state(1.0, state([0.8, 0.0, 5.0], [0.0, 0.0, 0.0]));
    c.on_swarm(1.0, &nb(3, [0.8, 1.6, 5.0], [0.0, -0.5, 0.0]));
    c.on_swarm(1.0, &goal(2, [2.0, 0.0, 5.0], [1.0, 0.0, 0.0]));
    let (a, g, src) = accel(c.step(1.0));
    assert_eq!(src, GoalSource::Hold);
    assert_eq!(
        g.unwrap().pos_enu_m,
        Vec3::new(0.5, 0.0, 5.0),
        "the point stays"
    );
    assert!(a.y < -1.0, "avoids the neighbour: {a}");
    // Over: the goal, 2.5 m from the hold point, is followed through the ramp from there (the
    // point rides on with the goal's velocity, 0.2 s since the last hold step, then 1 m at
    // once), not jumped to.
    c.set_overload_hold(false);
    c.on_own_state(1.2, state([0.55, -0.1, 5.0], [0.0, 0.0, 0.0]));
    c.on_swarm(1.2, &goal(2, [3.0, 0.0, 5.0], [1.0, 0.0, 0.0]));
    let (_, g, src) = accel(c.step(1.2));
    assert_eq!(src, GoalSource::Fresh);
    let g = g.unwrap();
    assert!(
        (g.pos_enu_m - Vec3::new(1.7, 0.0, 5.0)).norm() < 1e-9,
        "from the hold point, 1 m on: {g:?}"
    );
}
