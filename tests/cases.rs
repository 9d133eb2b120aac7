//! The paper's case studies (and case 4) flown in the headless simulator, checked on the written
//! trajectory.csv over the whole flight, independently of the simulator's own summary.

use aviary::geom::Vec3;
use aviary::sim::output::write_flight;
use aviary::sim::{simulate, Summary, Trajectory};
use aviary::world::scenario::Scenario;
use std::path::Path;

fn load(name: &str) -> Scenario {
    Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("config")
            .join(name),
    )
    .expect("scenario loads")
}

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

/// The checks of the issue, on the CSV: pairs at or beyond r_s, no contact, through the gap.
fn check_csv(scn: &Scenario, traj: &Trajectory, summary: &Summary) {
    let f = &scn.file;
    assert_eq!(traj.n_uavs, f.swarm.n_uavs);
    let steps = (f.duration_s / f.dt_s).round() as usize;
    assert_eq!(
        traj.samples.len(),
        steps + 1,
        "one sample every dt_s from 0 to the end"
    );
    for (k, s) in traj.samples.iter().enumerate() {
        assert!((s.t_s - k as f64 * f.dt_s).abs() < 1e-3);
    }
    let mut min_pair = f64::INFINITY;
    let mut min_obs = f64::INFINITY;
    let mut min_bld = f64::INFINITY;
    for s in &traj.samples {
        for (i, p) in s.pos_enu_m.iter().enumerate() {
            for q in &s.pos_enu_m[i + 1..] {
                min_pair = min_pair.min((p - q).norm());
            }
            for o in &scn.obstacles {
                min_obs = min_obs.min(o.clearance(p, s.t_s));
            }
            for b in &scn.buildings {
                min_bld = min_bld.min(b.clearance(p, s.t_s));
            }
        }
    }
    let r_s = f.control.safety_range_m;
    assert!(
        min_pair >= r_s,
        "{}: pair distance {min_pair} < r_s",
        scn.name()
    );
    assert!(
        min_obs > 0.0,
        "{}: obstacle contact ({min_obs})",
        scn.name()
    );
    assert!(
        min_bld > 0.0,
        "{}: building contact ({min_bld})",
        scn.name()
    );
    // summary.json agrees with trajectory.csv (which rounds to 0.1 mm).
    assert!(
        (summary.min_pair_distance_m - min_pair).abs() < 1e-3,
        "{} vs {min_pair}",
        summary.min_pair_distance_m
    );
    if min_obs.is_finite() {
        assert!((summary.min_obstacle_clearance_m - min_obs).abs() < 1e-3);
    }
    assert!((summary.min_building_clearance_m - min_bld).abs() < 1e-3);
    assert_eq!(summary.n_uavs, traj.n_uavs);
    assert!((summary.duration_s - f.duration_s).abs() < 1e-6);
    // Through the gap: everybody ends beyond the last building.
    let far_x = scn
        .buildings
        .iter()
        .map(|b| b.aabb_at(0.0).1.x)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(traj
        .samples
        .last()
        .unwrap()
        .pos_enu_m
        .iter()
        .all(|p| p.x > far_x));
    assert!(
        summary.final_formation_rms_m <= 0.25,
        "formation recovered: {}",
        summary.final_formation_rms_m
    );
    assert!(summary.passed, "{:?}", summary.failures);
}

/// Lateral spread (max y - min y) of the swarm at the sample whose centroid is nearest `x`.
fn spread_at(traj: &Trajectory, x: f64) -> f64 {
    let centroid = |ps: &[Vec3]| ps.iter().map(|p| p.x).sum::<f64>() / ps.len() as f64;
    let s = traj
        .samples
        .iter()
        .min_by(|a, b| {
            (centroid(&a.pos_enu_m) - x)
                .abs()
                .total_cmp(&(centroid(&b.pos_enu_m) - x).abs())
        })
        .unwrap();
    let ys = s.pos_enu_m.iter().map(|p| p.y);
    ys.clone().fold(f64::NEG_INFINITY, f64::max) - ys.fold(f64::INFINITY, f64::min)
}

/// The formation changes to pass the gap and recovers after.
fn check_formation_change(
    traj: &Trajectory,
    gap_x: f64,
    gap_width: f64,
    before_x: f64,
    after_x: f64,
) {
    let before = spread_at(traj, before_x);
    let inside = spread_at(traj, gap_x);
    let after = spread_at(traj, after_x);
    assert!(inside < gap_width - 2.0, "narrow in the gap: {inside} m");
    assert!(
        before > inside + 2.0,
        "wider before: {before} m vs {inside} m in the gap"
    );
    assert!(
        after > inside + 2.0 && (after - before).abs() < 1.5,
        "recovered: {before} -> {after} m"
    );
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
