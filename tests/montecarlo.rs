//! 100 seeded Monte-Carlo runs of every case (random start positions): all of them pass, and so
//! do 100 runs of cases 2 and 3 with a noisy position estimate and an actuator lag, and 12 runs
//! of every case with the distributed formation (every UAV its own generator; the 100-run
//! figures come from `aviary sim --mode distributed --runs 100`). The worst figures are printed
//! for the README (`cargo test --test montecarlo -- --nocapture`).

use aviary::cvt::distributed::FormationMode;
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

fn runs_of(name: &str, scn: &Scenario, runs: usize) {
    let mc = run_many(scn, runs, 1, &|_| {});
    assert_eq!(mc.results.len(), runs);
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
    runs_of(name, &load(name), 100);
}

/// Seeds 1-12 of the case with the distributed formation.
fn distributed(name: &str) {
    let mut scn = load(name);
    scn.file.formation.mode = Some(FormationMode::Distributed);
    runs_of(&format!("{name} (distributed)"), &scn, 12);
}

/// The case with a 5 cm position noise and a 0.1 s first-order actuator lag.
fn hundred_noisy(name: &str) {
    let mut scn = load(name);
    scn.file.noise.position_sigma_m = 0.05;
    scn.file.noise.actuator_tau_s = 0.1;
    runs_of(&format!("{name} (noisy)"), &scn, 100);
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

#[test]
fn case1_distributed_runs() {
    distributed("case1.toml");
}

#[test]
fn case2_distributed_runs() {
    distributed("case2.toml");
}

#[test]
fn case3_distributed_runs() {
    distributed("case3.toml");
}

#[test]
fn case4_distributed_runs() {
    distributed("case4.toml");
}
