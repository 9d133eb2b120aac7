//! The paper's case studies (and case 4) flown in the headless simulator, checked on the written
//! trajectory.csv over the whole flight, independently of the simulator's own summary.

mod common;

use aviary::sim::output::write_flight;
use aviary::sim::{simulate, Summary, Trajectory};
use aviary::world::scenario::Scenario;
use common::{check_csv, check_formation_change, load};

/// Flies the case, writes its outputs, reads trajectory.csv and summary.json back.
fn fly(name: &str) -> (Scenario, Trajectory, Summary) {
    let scn = load(name);
    let result = simulate(&scn, scn.file.seed, &mut |_| {});
    let dir = tempfile::tempdir().unwrap();
    let files = write_flight(dir.path(), &scn, &result.traj, &result.summary, true).unwrap();
    for plot in [
        "plan_view.svg",
        "plan_view.png",
        "distances.svg",
        "distances.png",
    ] {
        assert!(files.iter().any(|f| f.ends_with(plot)), "{plot} written");
    }
    assert_eq!(
        files.iter().any(|f| f.ends_with("view_3d.png")),
        scn.is_3d()
    );
    let text = std::fs::read_to_string(dir.path().join("trajectory.csv")).unwrap();
    assert!(text.starts_with("t,id,x,y,z,vx,vy,vz\n"));
    let traj = Trajectory::read_csv(text.as_bytes()).unwrap();
    let summary: Summary =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    (scn, traj, summary)
}

#[test]
fn case1_formation_change_between_buildings() {
    let (scn, traj, summary) = fly("case1.toml");
    check_csv(&scn, &traj, &summary);
    check_formation_change(&traj, 37.5, 8.0, 10.0, 100.0);
    assert!(
        summary.max_above_goal_m < 0.05 && summary.max_below_goal_m < 0.05,
        "planar flight"
    );
}

#[test]
fn case2_obstacles_in_and_near_the_gap() {
    let (scn, traj, summary) = fly("case2.toml");
    check_csv(&scn, &traj, &summary);
    check_formation_change(&traj, 37.5, 8.0, 10.0, 100.0);
    // The obstacles were really in the way: someone passed within r_d of each.
    let r_d = scn.file.control.detection_range_m;
    for o in &scn.obstacles {
        let closest = traj
            .samples
            .iter()
            .flat_map(|s| s.pos_enu_m.iter().map(move |p| o.clearance(p, s.t_s)))
            .fold(f64::INFINITY, f64::min);
        assert!(
            closest < r_d,
            "obstacle {} never approached ({closest} m)",
            o.id
        );
    }
}

#[test]
fn case3_passes_over_and_under() {
    let (scn, traj, summary) = fly("case3.toml");
    assert!(scn.is_3d());
    check_csv(&scn, &traj, &summary);
    check_formation_change(&traj, 37.5, 10.0, 10.0, 100.0);
    assert!(
        summary.max_above_goal_m > 0.5,
        "some UAV climbed over: {}",
        summary.max_above_goal_m
    );
    assert!(
        summary.max_below_goal_m > 0.5,
        "some UAV dived under: {}",
        summary.max_below_goal_m
    );
}

#[test]
fn case4_fifty_uavs_through_a_city_block() {
    let (scn, traj, summary) = fly("case4.toml");
    assert_eq!(traj.n_uavs, 50);
    check_csv(&scn, &traj, &summary);
}

/// 1,000 UAVs from a launch grid into a 3D barrier: every pair at r_s or more from t = 0 (checked
/// here over every sample, all pairs, apart from the simulator's own summary) and the formation
/// converged at the end. Before the simulator flew its goals through the daemon's goal ramp, the
/// climb brought two UAVs to 0.43 m.
#[test]
fn a_thousand_uavs_launch_and_converge() {
    let scn = load("scale1000.toml");
    let started = std::time::Instant::now();
    let result = simulate(&scn, scn.file.seed, &mut |_| {});
    let wall_s = started.elapsed().as_secs_f64();
    let r_s = scn.file.control.safety_range_m;
    let mut min_pair = f64::INFINITY;
    for s in &result.traj.samples {
        assert_eq!(s.pos_enu_m.len(), 1000);
        for (i, p) in s.pos_enu_m.iter().enumerate() {
            for q in &s.pos_enu_m[i + 1..] {
                min_pair = min_pair.min((p - q).norm());
            }
        }
    }
    let sm = &result.summary;
    eprintln!(
        "1,000 UAVs: min pair {min_pair:.3} m, final RMS {:.3} m, {wall_s:.1} s wall for {} s",
        sm.final_formation_rms_m, scn.file.duration_s
    );
    assert!(min_pair >= r_s, "two UAVs at {min_pair} m");
    assert!((sm.min_pair_distance_m - min_pair).abs() < 1e-9, "{sm:?}");
    assert!(
        sm.final_formation_rms_m <= scn.file.checks.formation_rms_max_m,
        "{sm:?}"
    );
    assert!(sm.passed, "{:?}", sm.failures);
}

#[test]
fn the_same_seed_flies_the_same_flight() {
    let scn = load("case2.toml");
    let a = simulate(&scn, 7, &mut |_| {});
    let b = simulate(&scn, 7, &mut |_| {});
    let c = simulate(&scn, 8, &mut |_| {});
    assert_eq!(a.traj, b.traj);
    assert_ne!(
        a.traj.samples[0].pos_enu_m, c.traj.samples[0].pos_enu_m,
        "seeds randomise the start"
    );
}
