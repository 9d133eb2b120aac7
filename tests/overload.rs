//! A daemon that cannot keep its deadlines, on the one stack rig (`tests/common/stack.rs`:
//! sitl_mock PX4 at time scale 5, three `aviary uav` daemons, the coordinator, real loopback
//! UDP): its control task is starved (after each step it waits 0.45 s of scaled time before it
//! takes its next input), it says it is overloaded (log, STATUSTEXT, SYS_STATUS counters), slows
//! to a hold with avoidance on (velocity setpoints, at the hold speed once stopped) while the
//! others fly on, and rejoins the formation when it is fed again; no pair comes under r_s.
//! Every wait is a condition with a timeout.

#[path = "common/stack.rs"]
mod stack;
use stack::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_starved_daemon_says_so_holds_with_avoidance_on_and_rejoins_when_fed() {
    let s = Stack::start(Opts {
        stall: Some(2),
        ..CLEAN
    })
    .await;
    let all: [u8; 3] = [1, 2, 3];
    s.formation_flying(&all).await;
    until(LONG, "a stretch of flight with the barrier", || {
        all.iter().all(|&i| s.pos(i).x > 1.0)
    })
    .await;
    s.reset_min();
    assert!(log_lines(&["uav=2", "overloaded"]).is_empty(), "not before");
    s.set_stall(0.45);
    until(LONG, "daemon 2 says it is overloaded", || {
        !log_lines(&["uav=2", "overloaded: the loop cannot keep its deadlines"]).is_empty()
    })
    .await;
    until(LONG, "its STATUSTEXT says so", || {
        !log_lines(&["uav=2", "Aviary: failsafe hold: overloaded"]).is_empty()
    })
    .await;
    until(
        LONG,
        "its SYS_STATUS counts late steps and hold ticks",
        || {
            s.counters(2)
                .is_some_and(|c| c.late_steps > 0 && c.hold_ticks > 0)
        },
    )
    .await;
    // It holds while the others fly 2 m on with the barrier.
    let held = s.pos(2);
    let x_others: Vec<f64> = [1u8, 3].iter().map(|&i| s.pos(i).x).collect();
    let mut fastest_held = 0.0f64;
    until(LONG, "the others fly on", || {
        fastest_held = fastest_held.max(s.vel(2).norm());
        [1u8, 3]
            .iter()
            .zip(&x_others)
            .all(|(&i, x0)| s.pos(i).x > x0 + 2.0)
    })
    .await;
    let drift = (s.pos(2) - held).norm();
    eprintln!(
        "starved daemon 2 held within {drift:.2} m (at most {fastest_held:.2} m/s) while the \
         others flew 2 m on"
    );
    assert!(drift < 0.5, "daemon 2 moved {drift:.2} m while holding");
    // Its hold goes out as velocity setpoints no faster than the hold speed, which the
    // vehicle keeps through each 0.45 s stall without gaining speed.
    assert!(
        fastest_held <= aviary::uav::hold::HOLD_SPEED_MPS + 0.1,
        "daemon 2 reached {fastest_held:.2} m/s while holding"
    );
    assert!(
        log_lines(&["uav=2", "overload over"]).is_empty(),
        "no recovery while starved"
    );
    // Fed again: after RECOVER_S of kept deadlines it rejoins the formation.
    s.set_stall(0.0);
    until(LONG, "daemon 2 says the overload is over", || {
        !log_lines(&["uav=2", "overload over: deadlines kept again"]).is_empty()
    })
    .await;
    s.formation_flying(&all).await;
    let (min_pair, t_min) = s.min_pair();
    let late = s.counters(2).map_or(0, |c| c.late_steps);
    eprintln!(
        "overload: daemon 2 reported {late} late steps; min pair {min_pair:.3} m at t {t_min:.1} s"
    );
    assert!(
        min_pair >= s.r_s(),
        "min pair {min_pair} < r_s at t {t_min}"
    );
    s.shutdown().await;
}
