//! 100 seeded Monte-Carlo runs of every case (random start positions): all of them pass, and so
//! do 100 runs of cases 2 and 3 with a noisy position estimate and an actuator lag. The worst
//! figures are printed for the README (`cargo test --test montecarlo -- --nocapture`).

use aviary::sim::montecarlo::run_many;
use aviary::world::scenario::Scenario;
use std::path::Path;

fn load(name: &str) -> Scenario {
    Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("config")
            .join(name),
    )
    .unwrap()
}

fn hundred_of(name: &str, scn: &Scenario) {
    let mc = run_many(scn, 100, 1, &|_| {});
    println!(
        "{name}: success_rate {:.2}, worst pair {:.3} m, worst to UAV 1 {:.3} m, \
         worst obstacle clearance {:.3} m, worst building clearance {:.3} m, worst final RMS {:.3} m",
        mc.success_rate,
        mc.worst_min_pair_distance_m,
        mc.worst_min_distance_to_uav1_m,
        mc.worst_min_obstacle_clearance_m,
        mc.worst_min_building_clearance_m,
        mc.worst_final_formation_rms_m
    );
    let failed: Vec<_> = mc
        .results
        .iter()
        .filter(|r| !r.passed)
        .map(|r| (r.seed, r.failures.clone()))
        .collect();
    assert!(failed.is_empty(), "{name}: failed runs: {failed:?}");
    assert_eq!(mc.success_rate, 1.0);
    assert!(mc.worst_min_pair_distance_m >= scn.file.control.safety_range_m);
}

fn hundred(name: &str) {
    hundred_of(name, &load(name));
}

/// The case with a 5 cm position noise and a 0.1 s first-order actuator lag.
fn hundred_noisy(name: &str) {
    let mut scn = load(name);
    scn.file.noise.position_sigma_m = 0.05;
    scn.file.noise.actuator_tau_s = 0.1;
    hundred_of(&format!("{name} (noisy)"), &scn);
}

#[test]
fn case1_hundred_runs() {
    hundred("case1.toml");
}

#[test]
fn case2_hundred_runs() {
    hundred("case2.toml");
}

#[test]
fn case3_hundred_runs() {
    hundred("case3.toml");
}

#[test]
fn case4_hundred_runs() {
    hundred("case4.toml");
}

#[test]
fn case2_noisy_hundred_runs() {
    hundred_noisy("case2.toml");
}

#[test]
fn case3_noisy_hundred_runs() {
    hundred_noisy("case3.toml");
}
