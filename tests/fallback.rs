//! The formation without its coordinator, in-process on the one stack rig
//! (`tests/common/stack.rs`: sitl_mock PX4 at time scale 5, three `aviary uav` daemons, real
//! loopback UDP): under the fallback (the fleet default) the coordinator is killed, the
//! daemons carry the formation on with their own distributed CVT at the barrier's speed, and
//! a restarted coordinator takes over from their generators without a jump; in a distributed
//! fleet (no coordinator), and in a fallback fleet whose coordinator is gone, a daemon is lost
//! and the others' cells grow over its place. Every
//! wait is a condition with a timeout; no fixed sleeps.

#[path = "common/stack.rs"]
mod stack;
use aviary::cvt::distributed::FormationMode;
use stack::*;

/// Every UAV flies its own generator (within 0.5 m) at the barrier's speed.
fn flying_own_generators(s: &Stack, ids: &[u8]) -> bool {
    let v = Vec3::from(s.fleet.barrier.velocity);
    ids.iter().all(|&i| {
        s.generator(i)
            .is_some_and(|(g, age)| age < 0.5 && (s.pos(i) - g).norm() < 0.5)
            && (s.vel(i) - v).norm() < 0.2
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn coordinator_killed_and_restarted_under_the_fallback_hands_over_both_ways_without_a_jump() {
    let mut s = Stack::start(CLEAN).await;
    assert_eq!(s.fleet.formation_mode(), FormationMode::Fallback);
    let all: [u8; 3] = [1, 2, 3];
    s.formation_flying(&all).await;
    s.reset_min();
    until(LONG, "a stretch of flight with the barrier", || {
        all.iter().all(|&i| s.pos(i).x > 1.5)
    })
    .await;
    // While the coordinator leads, each daemon publishes its goal as its generator.
    for &i in &all {
        let (g, _) = s.generator(i).expect("a generator published");
        let (goal, _) = s.goal(i).unwrap();
        assert!(
            (g - goal).norm() < 0.2,
            "uav {i}: generator {g} vs goal {goal}"
        );
    }
    let x_kill: Vec<f64> = all.iter().map(|&i| s.pos(i).x).collect();
    // (Each daemon held at its take-off point before the first goal.)
    let held = |i: u8| log_lines(&[&format!("uav={i}"), "holding position (no goal)"]).len();
    let held_before: Vec<usize> = all.iter().map(|&i| held(i)).collect();
    s.stop_coordinator().await;
    let t_kill = s.sitl.sim_time();
    // Each daemon switches to its own planner once the goals are goal_stale_s old...
    until(LONG, "every daemon flies its own generator", || {
        all.iter().all(|&i| {
            !log_lines(&[&format!("uav={i}"), "flying the distributed formation"]).is_empty()
        })
    })
    .await;
    // ... and the formation flies on at the barrier's speed well past where the centralised
    // mode holds (goal_hold_after_s after the kill), each UAV on its generator.
    let hold_after = s.fleet.timeouts.goal_hold_after_s;
    let v = s.fleet.barrier.velocity[0];
    until(LONG, "flies on past the centralised hold", || {
        s.sitl.sim_time() > t_kill + 2.0 * hold_after
            && all
                .iter()
                .zip(&x_kill)
                .all(|(&i, x0)| s.pos(i).x > x0 + 1.5 * v * hold_after)
            && flying_own_generators(&s, &all)
    })
    .await;
    for (&i, n) in all.iter().zip(&held_before) {
        assert_eq!(held(i), *n, "uav {i} did not hold after the kill");
    }
    // A new coordinator: its first goals are where the daemons' generators are.
    let restart = Instant::now();
    s.start_coordinator().await;
    let mut sent: Vec<Vec<(Instant, Vec3)>> = vec![Vec::new(); all.len()];
    let mut jumps: Vec<Option<f64>> = vec![None; all.len()];
    until(
        LONG,
        "the new coordinator's first goal to every UAV",
        || {
            for (k, &i) in all.iter().enumerate() {
                if jumps[k].is_some() {
                    continue;
                }
                let tap = *s.generator_taps[k].lock().unwrap();
                if let Some((at, p, _)) = tap {
                    if sent[k].last().is_none_or(|l| l.0 != at) {
                        sent[k].push((at, p));
                    }
                }
                let goal = *s.taps[k].lock().unwrap();
                if let Some((got, gp, gv)) = goal.filter(|g| g.0 > restart) {
                    // The daemon's own generator last published before that goal arrived,
                    // carried on with the barrier to the goal's arrival.
                    let (at, p) = *sent[k].iter().rev().find(|(at, _)| *at < got).unwrap();
                    let dt = (got - at).as_secs_f64() * SCALE;
                    let jump = (gp - (p + gv * dt)).norm();
                    eprintln!("uav {i}: first new goal {jump:.3} m from its generator");
                    jumps[k] = Some(jump);
                }
            }
            jumps.iter().all(Option::is_some)
        },
    )
    .await;
    let largest = jumps.iter().flatten().fold(0.0f64, |a, &b| a.max(b));
    assert!(
        !log_lines(&["took over from the daemons' generators"]).is_empty(),
        "the coordinator took over from the generators"
    );
    s.formation_flying(&all).await;
    let (min_pair, t_min) = s.min_pair();
    eprintln!(
        "fallback: coordinator killed at sim {t_kill:.1} s, hand-back jump {largest:.3} m, \
         min pair {min_pair:.3} m at t {t_min:.1} s"
    );
    assert!(largest < 0.5, "hand-back jump {largest:.3} m");
    assert!(min_pair >= s.r_s(), "min pair {min_pair} < r_s");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_daemon_lost_in_a_distributed_fleet_the_others_spread_over_its_cell() {
    let mut s = Stack::start(Opts {
        mode: Some(FormationMode::Distributed),
        ..CLEAN
    })
    .await;
    assert!(s.coord.is_none(), "no coordinator in a distributed fleet");
    let all: [u8; 3] = [1, 2, 3];
    until(
        LONG,
        "the distributed formation flies with the barrier",
        || flying_own_generators(&s, &all) && all.iter().all(|&i| s.pos(i).x > 1.5),
    )
    .await;
    lose_a_daemon(&mut s, &all, "distributed").await;
    s.shutdown().await;
}

/// The fallback's distributed phase: the coordinator is gone and the daemons fly their own
/// formation when one of them is lost too; the two left redeploy over its cell as in a
/// distributed fleet.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_daemon_lost_after_the_coordinator_under_the_fallback_the_others_spread_over_its_cell() {
    let mut s = Stack::start(CLEAN).await;
    assert_eq!(s.fleet.formation_mode(), FormationMode::Fallback);
    let all: [u8; 3] = [1, 2, 3];
    s.formation_flying(&all).await;
    s.stop_coordinator().await;
    until(LONG, "every daemon flies its own generator", || {
        all.iter().all(|&i| {
            !log_lines(&[&format!("uav={i}"), "flying the distributed formation"]).is_empty()
        }) && flying_own_generators(&s, &all)
            && all.iter().all(|&i| s.pos(i).x > 1.5)
    })
    .await;
    lose_a_daemon(&mut s, &all, "fallback").await;
    s.shutdown().await;
}

/// Stops the daemon of the UAV farthest to +y of a formation flying its own generators, then
/// waits for the two left to spread over its cell and fly past it, and checks r_s throughout.
async fn lose_a_daemon(s: &mut Stack, all: &[u8], what: &str) {
    s.reset_min();
    let killed = all
        .iter()
        .copied()
        .max_by(|&a, &b| s.pos(a).y.total_cmp(&s.pos(b).y))
        .unwrap();
    let others: Vec<u8> = all.iter().copied().filter(|&i| i != killed).collect();
    let spacing = |s: &Stack| {
        let g: Vec<Vec3> = others.iter().map(|&i| s.generator(i).unwrap().0).collect();
        (g[0].y - g[1].y).abs()
    };
    let before = spacing(s);
    s.stop_daemon(killed).await;
    let t_kill = s.sitl.sim_time();
    until(LONG, "the killed vehicle comes to rest", || {
        s.vel(killed).norm() < 0.05
    })
    .await;
    let hold = s.pos(killed);
    // Its generator ages out (generator_max_age_s): the two left share its cell, their
    // generators spread across the barrier's width, and they fly them.
    until(LONG, "the two spread over the lost UAV's cell", || {
        spacing(s) > before + 1.0 && flying_own_generators(s, &others)
    })
    .await;
    let after = spacing(s);
    until(LONG, "the two fly past the holding vehicle", || {
        others.iter().all(|&i| s.pos(i).x > hold.x + 6.0)
    })
    .await;
    let (min_pair, t_min) = s.min_pair();
    eprintln!(
        "{what}: daemon {killed} lost at sim {t_kill:.1} s; generator spacing of the two \
         left {before:.2} -> {after:.2} m; min pair {min_pair:.3} m at t {t_min:.1} s"
    );
    assert!(
        min_pair >= s.r_s(),
        "min pair {min_pair} < r_s at t {t_min}"
    );
}
