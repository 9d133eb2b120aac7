//! Separation whatever the goals, through the whole stack (the rig of `tests/common/stack.rs`:
//! sitl_mock, three daemons and the coordinator over real loopback UDP): an operator (system
//! 255, its own UDP socket) swapping UAVs 1 and 3 across UAV 2; goals 1,000 m away from the
//! operator and from the coordinator's id; a member toggling STANDBY/ACTIVE at the coordinator.
//! Every pair stays at or beyond r_s in the vehicles' ground truth over the whole flight, and
//! each ends as it should: the swap flown, the far goals refused and counted, the formation
//! flying again after the churn.

#[path = "common/stack.rs"]
mod stack;
use stack::*;

/// Sends operator goals (from system 255) to every daemon at 10 Hz of simulated time until
/// `done` holds; `goal(id, sim_t)` gives each UAV's goal, `None` for none. Returns how many
/// goals it sent.
async fn operate(
    s: &Stack,
    op: &mut UdpSwarm,
    goal: impl Fn(u8, f64) -> Option<Vec3>,
    what: &str,
    done: impl Fn(&Stack) -> bool,
) -> u64 {
    let mut sent = 0;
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
                        from_system_id: op.identity().system_id,
                        time_boot_ms: (t * 1000.0) as u32,
                        pos_enu_m: p,
                        vel_enu_mps: v,
                    };
                    op.send(&m).await.expect("operator send");
                    sent += 1;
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
    sent
}

/// A ground station's socket sending as `system_id` to every daemon.
async fn operator(s: &Stack, system_id: u8) -> UdpSwarm {
    UdpSwarm::bind(
        "127.0.0.1:0".parse().unwrap(),
        s.fleet.uav.iter().map(|u| u.swarm_addr).collect(),
        Identity {
            system_id,
            component_id: 190,
        },
        None,
    )
    .await
    .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_operator_swapping_uavs_1_and_3_across_2_keeps_r_s() {
    swap_1_and_3(CLEAN).await;
}

/// The same swap with the daemons and the coordinator on a loopback multicast group (the
/// operator still sends to each daemon's own address, which a daemon on a group hears too).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_swap_on_a_multicast_group_keeps_r_s() {
    swap_1_and_3(Opts {
        transport: aviary::fleet::TransportKind::Multicast,
        ..CLEAN
    })
    .await;
}

async fn swap_1_and_3(o: Opts) {
    let s = Stack::start(o).await;
    let all: [u8; 3] = [1, 2, 3];
    s.formation_flying(&all).await;
    let mut op = operator(&s, s.fleet.swarm.operator_system_id).await;
    // Swap: UAV 1 to where UAV 3 is and back, both moving on with the barrier.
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

/// Goals 1,000 m away for UAV 1 for 3 s of simulated time, from the operator (refused by the
/// daemon's core: outside the region plus the operator's margin) and from the coordinator's
/// system id (this rig's transports have no sender allowlist, so they reach the core too, which
/// refuses them as outside the region). UAV 1 flies on in formation, and the refusals in its
/// published counters are exactly the goals sent.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn far_goals_from_the_operator_and_the_coordinators_id_are_refused_and_counted() {
    let s = Stack::start(CLEAN).await;
    let all: [u8; 3] = [1, 2, 3];
    s.formation_flying(&all).await;
    s.reset_min();
    let zero = aviary::swarm::Counters::default();
    until(LONG, "UAV 1's counters", || s.counters(1).is_some()).await;
    let before = s.counters(1).unwrap_or(zero);
    let mut op = operator(&s, s.fleet.swarm.operator_system_id).await;
    let mut spoof = operator(&s, s.fleet.swarm.coordinator_system_id).await;
    let (t0, y0) = (s.sitl.sim_time(), s.pos(1).y);
    let far = |id: u8, _t: f64| (id == 1).then(|| Vec3::new(0.0, 1000.0, 4.0));
    // 10 Hz each for 3 s: about 30 of each kind.
    let (a, b) = tokio::join!(
        operate(&s, &mut op, far, "operator far goals", |s| s
            .sitl
            .sim_time()
            >= t0 + 3.0),
        operate(&s, &mut spoof, far, "coordinator-id far goals", |s| {
            s.sitl.sim_time() >= t0 + 3.0
        })
    );
    let sent = a + b;
    assert!(a >= 10 && b >= 10, "sent {a} and {b}");
    // It did not go: it flies on along the track (the far goals were 1,000 m across it) and
    // on its coordinator goal once the next one has reached the tap.
    let dy = (s.pos(1).y - y0).abs();
    assert!(dy < 0.5, "UAV 1 moved {dy:.2} m across the track");
    until(LONG, "UAV 1 on its coordinator goal", || {
        s.goal_err(1) < 0.5
    })
    .await;
    until(
        LONG,
        "the far goals counted in UAV 1's published counters",
        || {
            let c = s.counters(1).unwrap_or(zero);
            c.refused >= before.refused + sent
        },
    )
    .await;
    let c = s.counters(1).unwrap_or(zero);
    assert_eq!(
        c.refused - before.refused,
        sent,
        "every far goal refused, nothing else"
    );
    let (m, t) = s.min_pair();
    eprintln!(
        "far goals: {sent} sent, {} refused; closest pair {m:.3} m at sim {t:.1} s",
        c.refused - before.refused
    );
    assert!(m >= s.r_s(), "far goals: {m:.3} m < r_s at sim {t:.1} s");
    s.shutdown().await;
}
