//! Failsafes of the whole stack in-process: sitl_mock (PX4, time scale 5), three `aviary uav`
//! daemons and the coordinator over real loopback UDP, one CancellationToken per process so a
//! test can kill one and start another. Checked on the mock's ground truth: the coordinator
//! killed and restarted, one daemon killed, 20 % loss on the swarm traffic, an autopilot link
//! outage. Every wait is a condition with a generous timeout; no fixed sleeps.
//!
//! The r_s check covers each test's window (from the formation flying with the barrier to the
//! end) and, at shutdown, the whole flight, take-off and initial deployment included. (Which
//! generator each UAV got used to depend on the order their first States reached the
//! coordinator: the first one's was deployed alone, to the barrier's centre. Neighbours then
//! swapped sides while climbing, closing at ~3.8 m/s, and came to 0.15-0.67 m (0.94 m under 20 %
//! loss). Now the coordinator sends no goal before the barrier starts and deploys every
//! generator from its UAV's position then; the whole-flight minimum is the 3 m launch spacing.)

#[path = "common/stack.rs"]
mod stack;
use stack::*;

/// 1. The coordinator of a centralised fleet is killed mid-flight: the daemons fly on along the
/// extrapolated goals, then hold (goal_hold_after_s) apart; a new coordinator on the same address sends goals again and
/// the formation moves with the barrier again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn coordinator_killed_and_restarted() {
    // The centralised mode's failsafe (the fallback's is tests/fallback.rs).
    let mut s = Stack::start(Opts {
        mode: Some(aviary::cvt::distributed::FormationMode::Centralised),
        ..CLEAN
    })
    .await;
    let all: [u8; 3] = [1, 2, 3];
    s.formation_flying(&all).await;
    s.reset_min();
    until(LONG, "a stretch of flight with the barrier", || {
        all.iter().all(|&i| s.pos(i).x > 1.5)
    })
    .await;
    let x_kill: Vec<f64> = all.iter().map(|&i| s.pos(i).x).collect();
    let report = s.stop_coordinator().await;
    assert!(report.goals_sent > 0);
    let t_kill = s.sitl.sim_time();
    eprintln!("coordinator killed at sim {t_kill:.1} s, x {x_kill:.2?}");
    let hold_after = s.fleet.timeouts.goal_hold_after_s;
    // Extrapolation: they keep moving with the barrier for a while.
    until(LONG, "flies on along the extrapolated goals", || {
        all.iter()
            .zip(&x_kill)
            .all(|(&i, x0)| s.pos(i).x > x0 + 0.5 * 0.5 * hold_after)
    })
    .await;
    // Then hold: every vehicle comes to rest and stays.
    until(LONG, "holds after goal_hold_after_s", || {
        s.sitl.sim_time() > t_kill + hold_after && all.iter().all(|&i| s.vel(i).norm() < 0.05)
    })
    .await;
    let t_rest = s.sitl.sim_time();
    assert!(
        t_rest - t_kill > hold_after - 0.5,
        "held only after the goals are {hold_after} s old ({} s)",
        t_rest - t_kill
    );
    let rest: Vec<Vec3> = all.iter().map(|&i| s.pos(i)).collect();
    s.sim_wait(3.0).await;
    for (&i, p) in all.iter().zip(&rest) {
        assert!(
            (s.pos(i) - p).norm() < 0.3,
            "uav {i} holds: {} vs {p}",
            s.pos(i)
        );
    }
    for i in all {
        let u = format!("uav={i}");
        assert!(!log_lines(&[&u, "goal stale: extrapolating"]).is_empty());
        assert!(!log_lines(&[&u, "holding position (no goal)"]).is_empty());
    }
    let (min_hold, _) = s.min_pair();
    assert!(min_hold >= s.r_s(), "pairs while holding: {min_hold}");
    // A new coordinator on the same address: goals flow again, the UAVs follow them.
    let restart = Instant::now();
    s.start_coordinator().await;
    until(LONG, "goals from the new coordinator", || {
        all.iter().all(|&i| {
            s.taps[i as usize - 1]
                .lock()
                .unwrap()
                .is_some_and(|(at, _, _)| at > restart)
        })
    })
    .await;
    until(LONG, "moves off its hold point", || {
        all.iter()
            .zip(&rest)
            .all(|(&i, p)| (s.pos(i) - p).norm() > 1.0)
    })
    .await;
    // The daemons carry the mission clock in their states (frozen since they started holding):
    // the new coordinator resumes the barrier there, so the formation carries on from where it
    // holds instead of flying back to the start.
    let back = s.goal(1).unwrap().0.x;
    assert!(
        back > rest[0].x - 2.0,
        "resumed where it holds: first new goal of uav 1 at x {back:.2}, held at {:.2}",
        rest[0].x
    );
    assert!(!log_lines(&["mission under way: barrier resumed"]).is_empty());
    s.formation_flying(&all).await;
    let x_again: Vec<f64> = all.iter().map(|&i| s.pos(i).x).collect();
    // And they really move on with it.
    until(LONG, "moves on with the barrier", || {
        all.iter()
            .zip(&x_again)
            .all(|(&i, x0)| s.pos(i).x > x0 + 1.0 && s.goal_err(i) < 0.5)
    })
    .await;
    let errs: Vec<f64> = all.iter().map(|&i| s.goal_err(i)).collect();
    let (min_pair, t_min) = s.min_pair();
    eprintln!(
        "coordinator restart: first new goal of uav 1 at x {back:.2} (held at {:.2}),",
        rest[0].x
    );
    eprintln!(
        "coordinator restart: held {:.1} s after the kill, min pair {min_pair:.3} m at t {t_min:.1} s, \
         goal errors {errs:.3?}, positions {:?}",
        t_rest - t_kill,
        all.iter().map(|&i| s.pos(i)).collect::<Vec<_>>()
    );
    assert!(min_pair >= s.r_s(), "min pair {min_pair} < r_s");
    s.shutdown().await;
}

/// 2. One daemon is killed (its token cancelled): its shutdown leaves the vehicle in AUTO.LOITER,
/// armed, holding. The others stop hearing it: after neighbour_stale_s they keep it as a lost,
/// static vehicle (avoided for lost_neighbour_keep_s), and the coordinator drops it after
/// uav_lost_s, redeploying the two left — measured here on ground truth.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_daemon_killed() {
    let mut s = Stack::start(CLEAN).await;
    let all: [u8; 3] = [1, 2, 3];
    s.formation_flying(&all).await;
    s.reset_min();
    until(LONG, "a stretch of flight with the barrier", || {
        all.iter().all(|&i| s.pos(i).x > 1.5)
    })
    .await;
    // Kill the UAV at the +y edge: the redeployment of the other two moves the middle one
    // towards where it holds.
    let killed = all
        .iter()
        .copied()
        .max_by(|&a, &b| s.pos(a).y.total_cmp(&s.pos(b).y))
        .unwrap();
    let others: Vec<u8> = all.iter().copied().filter(|&i| i != killed).collect();
    let goals_before: Vec<Vec3> = others.iter().map(|&i| s.goal(i).unwrap().0).collect();
    let t_kill = s.sitl.sim_time();
    s.stop_daemon(killed).await;
    let addr = s.sitl.addr(killed).unwrap();
    let hb = wait_heartbeat(
        addr,
        killed,
        "AUTO.LOITER after the daemon's shutdown",
        |hb| hb.custom_mode == PX4_LOITER,
    )
    .await;
    assert!(armed(&hb), "holding in the air, armed");
    until(LONG, "the killed vehicle comes to rest", || {
        s.vel(killed).norm() < 0.05
    })
    .await;
    let hold = s.pos(killed);
    assert!(hold.z > 3.0, "holding in the air: {hold}");
    // The others get redeployed goals: the formation of two, across the barrier's width.
    let lost = s.fleet.timeouts.uav_lost_s;
    until(LONG, "redeployed goals for the two left", || {
        s.sitl.sim_time() > t_kill + lost + 1.0 && others.iter().all(|&i| s.goal_err(i) < 0.5)
    })
    .await;
    s.formation_flying(&others).await;
    assert!(
        !log_lines(&["uav lost: left the formation", &format!("uav_id={killed}")]).is_empty(),
        "the coordinator dropped the killed UAV"
    );
    for &i in &others {
        assert!(
            !log_lines(&[
                &format!("uav={i}"),
                "avoided as a static vehicle",
                &format!("neighbour={killed}")
            ])
            .is_empty(),
            "uav {i} keeps avoiding the silent vehicle"
        );
    }
    let goals_after: Vec<Vec3> = others.iter().map(|&i| s.goal(i).unwrap().0).collect();
    let width_before = (goals_before[0].y - goals_before[1].y).abs();
    let width_after = (goals_after[0].y - goals_after[1].y).abs();
    assert!(
        width_after > width_before + 1.0,
        "redeployed for two: lateral spacing {width_before:.2} -> {width_after:.2} m"
    );
    // Fly on until the two are well past the holding vehicle.
    until(LONG, "the two fly past the holding vehicle", || {
        others.iter().all(|&i| s.pos(i).x > hold.x + 6.0)
    })
    .await;
    assert!((s.pos(killed) - hold).norm() < 0.3, "still holding");
    let (min_pair, t_min) = s.min_pair();
    let closest = others
        .iter()
        .map(|&i| (s.pos(i) - hold).norm())
        .fold(f64::INFINITY, f64::min);
    eprintln!(
        "daemon {killed} killed at sim {t_kill:.1} s, holds at {:?}; goal spacing {width_before:.2} -> \
         {width_after:.2} m; min pair {min_pair:.3} m at t {t_min:.1} s; now {closest:.2} m away",
        hold.as_slice()
    );
    assert!(
        min_pair >= s.r_s(),
        "min pair {min_pair} < r_s at t {t_min}"
    );
    s.shutdown().await;
}

/// 3. 20 % loss on the swarm traffic: every daemon's transport drops 20 % of its sends and 20 %
/// of its receives (so daemon-to-daemon States lose ~36 %, coordinator traffic 20 % each way: the
/// coordinator owns its socket, so its side of the loss is applied at the daemons). About 30 s of
/// simulated flight: all pairs stay beyond r_s and the formation converges on its goals.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lossy_swarm_traffic() {
    let s = Stack::start(Opts { loss: 0.2, ..CLEAN }).await;
    let all: [u8; 3] = [1, 2, 3];
    s.formation_flying(&all).await;
    s.reset_min();
    until(LONG, "30 s of simulated flight", || {
        s.sitl.sim_time() > 30.0
    })
    .await;
    // Converged: each UAV within 0.5 m of its (fresh) goal, at the barrier's speed.
    s.formation_flying(&all).await;
    let errs: Vec<f64> = all.iter().map(|&i| s.goal_err(i)).collect();
    let (min_pair, t_min) = s.min_pair();
    eprintln!(
        "20 % loss: at sim {:.1} s goal errors {errs:.3?} m, min pair {min_pair:.3} m at t {t_min:.1} s, x {:?}",
        s.sitl.sim_time(),
        all.iter().map(|&i| s.pos(i).x).collect::<Vec<_>>()
    );
    assert!(errs.iter().all(|e| *e < 0.5), "{errs:?}");
    assert!(s.pos(1).x > 8.0, "flew with the barrier");
    assert!(
        min_pair >= s.r_s(),
        "min pair {min_pair} < r_s at t {t_min}"
    );
    s.shutdown().await;
}

/// 4. The autopilot link of UAV 2 goes down from sim 14 s to 17 s. The daemon notices (no message
/// for link_lost_s) and reconnects; meanwhile PX4's COM_OF_LOSS_T (1 s) failsafe puts the vehicle
/// in AUTO.LOITER, and the daemon, by design, does not take a vehicle back once it left its
/// control: the vehicle holds where the failsafe caught it, armed, while the others fly on.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn autopilot_link_outage_and_reconnect() {
    let (t0, t1) = (14.0, 17.0);
    let s = Stack::start(Opts {
        outage: Some((2, t0, t1)),
        ..CLEAN
    })
    .await;
    let all: [u8; 3] = [1, 2, 3];
    s.formation_flying(&all).await;
    s.reset_min();
    assert!(s.sitl.sim_time() < t0, "in formation before the outage");
    let addr = s.sitl.addr(2).unwrap();
    let hb = wait_heartbeat(addr, 2, "OFFBOARD before the outage", |hb| {
        hb.custom_mode == PX4_OFFBOARD
    })
    .await;
    assert!(armed(&hb));
    until(LONG, "the outage is over", || s.sitl.sim_time() > t1 + 0.5).await;
    let hb = wait_heartbeat(addr, 2, "the vehicle answers after the outage", |_| true).await;
    let t_after = s.sitl.sim_time();
    eprintln!(
        "after the outage (sim {t_after:.1} s): custom_mode {:#x}, armed {}",
        hb.custom_mode,
        armed(&hb)
    );
    assert!(armed(&hb), "still armed and flying");
    s.sim_wait(4.0).await;
    let hb = wait_heartbeat(addr, 2, "mode after the outage", |_| true).await;
    let p2 = s.pos(2);
    let e2 = s.goal_err(2);
    let (min_pair, t_min) = s.min_pair();
    eprintln!(
        "link outage: uav 2 mode {:#x} at sim {:.1} s, at {:?}, goal error {e2:.2} m; \
         others' errors {:.3} {:.3}; min pair {min_pair:.3} m at t {t_min:.1} s",
        hb.custom_mode,
        s.sitl.sim_time(),
        p2.as_slice(),
        s.goal_err(1),
        s.goal_err(3)
    );
    // The daemon noticed and reconnected.
    let lost = log_lines(&["uav=2", "autopilot link lost"]);
    let reopened = log_lines(&["uav=2", "autopilot link open"]);
    let released = log_lines(&["uav=2", "not taking it back"]);
    eprintln!(
        "link outage logs:\n{}",
        [&lost[..], &released[..]].concat().join("\n")
    );
    assert!(!lost.is_empty(), "the daemon logs the lost link");
    assert!(reopened.len() >= 2, "and opens it again: {reopened:?}");
    assert!(log_lines(&["uav=1", "autopilot link lost"]).is_empty());
    if hb.custom_mode == PX4_OFFBOARD {
        // Under control again: it follows its goals.
        until(LONG, "uav 2 follows its goal again", || s.goal_err(2) < 0.5).await;
    } else {
        // PX4's failsafe took it; the daemon does not re-engage. It holds safely, its daemon
        // says so (STANDBY) and keeps publishing its state for the others to avoid; the
        // coordinator takes it out of the formation and sends it no more goals.
        assert_eq!(hb.custom_mode, PX4_LOITER, "PX4 offboard-loss hold");
        assert!(!released.is_empty(), "the daemon logs that it lost control");
        assert!(s.vel(2).norm() < 0.1 && p2.z > 3.0, "holding in the air");
        until(
            LONG,
            "the coordinator takes uav 2 out of the formation",
            || !log_lines(&["no longer under its daemon's control", "uav_id=2"]).is_empty(),
        )
        .await;
        // And the operator is told, by the daemon's STATUSTEXT the coordinator logs.
        until(LONG, "the coordinator logs uav 2's release", || {
            !log_lines(&["UAV status", "uav=2", "left our control"]).is_empty()
        })
        .await;
        s.sim_wait(1.0).await;
        let last_goal = s.taps[1].lock().unwrap().map(|g| g.0);
        s.formation_flying(&[1, 3]).await;
        s.sim_wait(2.0).await;
        assert_eq!(
            s.taps[1].lock().unwrap().map(|g| g.0),
            last_goal,
            "no goals for a vehicle the daemon does not command"
        );
    }
    assert!(
        min_pair >= s.r_s(),
        "min pair {min_pair} < r_s at t {t_min}"
    );
    s.shutdown().await;
}

/// Kills the UAV at the +y edge once the formation is deployed and before the barrier moves;
/// returns the closest approach of any pair from then until the two left are 6 m past it.
async fn kill_edge_uav_before_the_barrier_moves(barrier_start_s: f64) -> (f64, f64) {
    let mut s = Stack::start(Opts {
        barrier_start_s: Some(barrier_start_s),
        ..CLEAN
    })
    .await;
    let all: [u8; 3] = [1, 2, 3];
    // Deployed and airborne by sim 6.5 s (the barrier waits until barrier_start_s); a take-off
    // that swapped neighbours may still be settling, so this waits on the clock, not on the goals.
    until(LONG, "airborne, barrier still waiting", || {
        s.sitl.sim_time() > 6.5 && all.iter().all(|&i| s.pos(i).z > 3.0 && s.goal(i).is_some())
    })
    .await;
    s.reset_min();
    let killed = all
        .iter()
        .copied()
        .max_by(|&a, &b| s.pos(a).y.total_cmp(&s.pos(b).y))
        .unwrap();
    let others: Vec<u8> = all.iter().copied().filter(|&i| i != killed).collect();
    let t_kill = s.sitl.sim_time();
    s.stop_daemon(killed).await;
    until(LONG, "the killed vehicle comes to rest", || {
        s.vel(killed).norm() < 0.05
    })
    .await;
    let hold = s.pos(killed);
    until(LONG, "the two fly past the holding vehicle", || {
        others.iter().all(|&i| s.pos(i).x > hold.x + 6.0)
    })
    .await;
    assert!((s.pos(killed) - hold).norm() < 0.3, "still holding");
    let (min_pair, t_min) = s.min_pair();
    eprintln!(
        "barrier start {barrier_start_s} s: daemon {killed} killed at sim {t_kill:.1} s before the \
         barrier moved, holds at {:?}; min pair {min_pair:.3} m at t {t_min:.1} s",
        hold.as_slice()
    );
    s.shutdown().await;
    (min_pair, t_min)
}

/// 2b. The same kill before the barrier moves: the redeployed middle UAV's new goal (y ~ +3)
/// lies about 1 m across from where the killed one holds (y ~ +4); the barrier has started
/// moving by the time the coordinator redeploys (uav_lost_s later), so the new goal passes
/// ahead of the holding vehicle.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_daemon_killed_before_the_barrier_moves() {
    let (min_pair, t_min) = kill_edge_uav_before_the_barrier_moves(10.0).await;
    assert!(min_pair >= 1.0, "min pair {min_pair} < r_s at t {t_min}");
}

/// 2c. The same, with the barrier still waiting at the redeployment: the middle UAV's new goal
/// lies beside the holding vehicle it no longer hears. Before lost neighbours were kept as static
/// vehicles it flew there and passed the holding one at 0.98 m; now it stops short of r_s.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_daemon_killed_redeployment_beside_the_holding_vehicle() {
    let (min_pair, t_min) = kill_edge_uav_before_the_barrier_moves(25.0).await;
    assert!(min_pair >= 1.0, "min pair {min_pair} < r_s at t {t_min}");
}

/// 4b. The same outage with PX4's COM_OF_LOSS_T raised to 10 s, longer than the outage: PX4 stays
/// in OFFBOARD, the daemon reconnects and takes up control again: UAV 2 rejoins its goal.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn autopilot_link_outage_shorter_than_offboard_loss_resumes_control() {
    let (t0, t1) = (14.0, 17.0);
    let s = Stack::start(Opts {
        outage: Some((2, t0, t1)),
        com_of_loss_t: Some(10.0),
        ..CLEAN
    })
    .await;
    let all: [u8; 3] = [1, 2, 3];
    s.formation_flying(&all).await;
    s.reset_min();
    assert!(s.sitl.sim_time() < t0, "in formation before the outage");
    until(LONG, "the outage is over", || s.sitl.sim_time() > t1 + 0.5).await;
    let addr = s.sitl.addr(2).unwrap();
    // Worst goal error from the end of the outage until it is back in formation.
    let mut worst = 0.0f64;
    until(LONG, "uav 2 back on its goal", || {
        worst = worst.max(s.goal_err(2).min(1e3));
        s.goal_err(2) < 0.3
    })
    .await;
    let t_back = s.sitl.sim_time();
    let hb = wait_heartbeat(addr, 2, "OFFBOARD after the outage", |_| true).await;
    assert_eq!(hb.custom_mode, PX4_OFFBOARD, "still OFFBOARD");
    assert!(armed(&hb));
    s.formation_flying(&all).await;
    assert!(!log_lines(&["uav=2", "autopilot link lost"]).is_empty());
    assert!(log_lines(&["uav=2", "not taking it back"]).is_empty());
    let (min_pair, t_min) = s.min_pair();
    eprintln!(
        "short outage: uav 2 back on its goal at sim {t_back:.1} s (worst error after the outage \
         {worst:.2} m), errors {:.3} {:.3} {:.3}; min pair {min_pair:.3} m at t {t_min:.1} s",
        s.goal_err(1),
        s.goal_err(2),
        s.goal_err(3)
    );
    assert!(
        min_pair >= s.r_s(),
        "min pair {min_pair} < r_s at t {t_min}"
    );
    s.shutdown().await;
}
