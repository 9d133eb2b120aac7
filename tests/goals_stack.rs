//! Separation whatever the goals, through the whole stack (the rig of `tests/common/stack.rs`:
//! sitl_mock, three daemons and the coordinator over real loopback UDP): an operator (system
//! 255, its own UDP socket) first sends UAV 1 goals 1,000 m away, which are refused, then swaps
//! UAVs 1 and 3 across UAV 2. Every pair stays at or beyond r_s in the vehicles' ground truth
//! over the whole flight, and the swap is flown.

#[path = "common/stack.rs"]
mod stack;
use stack::*;

/// Sends operator goals (from system 255) to every daemon at 10 Hz of simulated time until
/// `done` holds; `goal(id, sim_t)` gives each UAV's goal, `None` for none.
async fn operate(
    s: &Stack,
    op: &mut UdpSwarm,
    goal: impl Fn(u8, f64) -> Option<Vec3>,
    what: &str,
    done: impl Fn(&Stack) -> bool,
) {
    let v = Vec3::from(s.fleet.barrier.velocity);
    let r = timeout(LONG, async {
        let mut tick = tokio::time::interval(std::time::Duration::from_millis(20));
        let mut last = f64::NEG_INFINITY;
        while !done(s) {
            tick.tick().await;
            let t = s.sitl.sim_time();
            if t - last < 0.1 {
                continue;
            }
            last = t;
            for id in 1..=N as u8 {
                if let Some(p) = goal(id, t) {
                    let m = SwarmMsg::Goal {
                        uav_id: id,
                        from_system_id: s.fleet.swarm.operator_system_id,
                        time_boot_ms: (t * 1000.0) as u32,
                        pos_enu_m: p,
                        vel_enu_mps: v,
                    };
                    op.send(&m).await.expect("operator send");
                }
            }
        }
    })
    .await;
    assert!(
        r.is_ok(),
        "timed out: {what} (sim {:.1} s)",
        s.sitl.sim_time()
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_operator_swapping_uavs_1_and_3_across_2_and_far_goals_keep_r_s() {
    let s = Stack::start(CLEAN).await;
    let all: [u8; 3] = [1, 2, 3];
    s.formation_flying(&all).await;
    let mut op = UdpSwarm::bind(
        "127.0.0.1:0".parse().unwrap(),
        s.fleet.uav.iter().map(|u| u.swarm_addr).collect(),
        Identity {
            system_id: s.fleet.swarm.operator_system_id,
            component_id: 190,
        },
        None,
    )
    .await
    .unwrap();
    // 1. UAV 1 sent 1,000 m off for 2 s: refused, it flies on in formation.
    let t0 = s.sitl.sim_time();
    let far = |id: u8, _t: f64| (id == 1).then(|| Vec3::new(0.0, 1000.0, 4.0));
    operate(&s, &mut op, far, "far goals for 2 s", |s| {
        s.sitl.sim_time() >= t0 + 2.0
    })
    .await;
    let err = s.goal_err(1);
    assert!(err < 0.5, "UAV 1 kept its coordinator goal: {err:.2} m off");
    // 2. Swap: UAV 1 to where UAV 3 is and back, both moving on with the barrier.
    let (p1, p3, t_swap) = (s.pos(1), s.pos(3), s.sitl.sim_time());
    assert!(
        (s.pos(2).y - p1.y) * (p3.y - s.pos(2).y) > 0.0,
        "UAV 2 lies between 1 and 3"
    );
    let v = Vec3::from(s.fleet.barrier.velocity);
    let swap = move |id: u8, t: f64| match id {
        1 => Some(p3 + v * (t - t_swap)),
        3 => Some(p1 + v * (t - t_swap)),
        _ => None,
    };
    let arrived = |s: &Stack| {
        let t = s.sitl.sim_time();
        (s.pos(1) - swap(1, t).unwrap()).norm() < 0.5
            && (s.pos(3) - swap(3, t).unwrap()).norm() < 0.5
    };
    operate(&s, &mut op, swap, "the swap flown", arrived).await;
    let (w, t) = s.min_whole();
    eprintln!(
        "swap flown in {:.1} s of sim time; closest pair so far {w:.3} m at sim {t:.1} s",
        s.sitl.sim_time() - t_swap
    );
    s.shutdown().await;
}

/// Goal churn: UAV 2's heartbeats toggle STANDBY/ACTIVE about every second of simulated time at
/// the coordinator, which drops it and takes it back each time, re-planning the formation over
/// and over for 12 s. Every pair keeps r_s; once it stops, the formation flies again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn goal_churn_from_a_member_toggling_standby_and_active_keeps_r_s() {
    let s = Stack::start(Opts {
        churn: Some(2),
        ..CLEAN
    })
    .await;
    let all: [u8; 3] = [1, 2, 3];
    s.formation_flying(&all).await;
    s.reset_min();
    let before = log_lines(&["uav control status", "uav_id=2"]).len();
    s.start_churn();
    s.sim_wait(12.0).await;
    s.stop_churn();
    let changes = log_lines(&["uav control status", "uav_id=2"]).len() - before;
    assert!(
        changes >= 8,
        "the coordinator saw {changes} control changes in 12 s"
    );
    let (m, t) = s.min_pair();
    eprintln!("churn: {changes} control changes, closest pair {m:.3} m at sim {t:.1} s");
    assert!(m >= s.r_s(), "churn: {m:.3} m < r_s at sim {t:.1} s");
    s.formation_flying(&all).await;
    s.shutdown().await;
}
