//! Checks shared by the simulator and SITL tests: the requirements, evaluated on a
//! trajectory read back from trajectory.csv, independently of the run's own summary.
#![allow(dead_code)]

use aviary::geom::Vec3;
use aviary::sim::{Summary, Trajectory};
use aviary::world::scenario::Scenario;
use std::path::Path;

/// A scenario from config/.
pub fn load(name: &str) -> Scenario {
    Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("config")
            .join(name),
    )
    .expect("scenario loads")
}

/// The checks of the issue, on the CSV: pairs at or beyond r_s, no contact, through the gap.
pub fn check_csv(scn: &Scenario, traj: &Trajectory, summary: &Summary) {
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
            // Scripted obstacles move on the scenario's clock (the barrier's, which starts
            // later than the mock's in SITL).
            for o in &scn.obstacles {
                min_obs = min_obs.min(o.clearance(p, s.t_s - summary.mission_start_s));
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
    // Through the gap: everybody ends beyond the last building along the route.
    assert!(aviary::sim::metrics::past_buildings(
        scn,
        &traj.samples.last().unwrap().pos_enu_m
    ));
    assert!(
        summary.final_formation_rms_m <= 0.25,
        "formation recovered: {}",
        summary.final_formation_rms_m
    );
    assert!(summary.passed, "{:?}", summary.failures);
}

/// Lateral spread (max y - min y) of the swarm at the sample whose centroid is nearest `x`.
pub fn spread_at(traj: &Trajectory, x: f64) -> f64 {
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
pub fn check_formation_change(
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
