//! 100 seeded Monte-Carlo runs of every case (random start positions): all of them pass, and so
//! do 100 runs of cases 2 and 3 with a noisy position estimate and an actuator lag, and 12 runs
//! of every case with the distributed formation (every UAV its own generator; the 100-run
//! figures come from `aviary sim --mode distributed --runs 100`). With rough conditions on top
//! (100 ms links and gusts, `ROUGH`) 20 runs of cases 2 and 3 keep every pair at r_s or more and
//! touch nothing; the 1,000-run version is `scripts/montecarlo_rough.sh`. With goal churn (two
//! UAVs' goals exchanged every 10 s, followed through the daemon's goal ramp) 20 runs of cases 2
//! and 3 keep r_s and touch nothing, and the exchanges are really flown. The worst figures are
//! printed for the README (`cargo test --test montecarlo -- --nocapture`).

use aviary::cvt::distributed::FormationMode;
use aviary::sim::montecarlo::{run_many, MonteCarlo};
use aviary::world::scenario::{NoiseSpec, Scenario};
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
    print_worst(name, &mc);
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

fn print_worst(name: &str, mc: &MonteCarlo) {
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
}

/// The rough conditions of `scripts/montecarlo_rough.sh`: 5 cm position noise, a 0.1 s actuator
/// lag, 100 ms each way on the autopilot link, neighbours' states 100 ms old, and gusts of
/// 0.2 m/s^2 per axis (2 s correlation), independent per UAV.
const ROUGH: NoiseSpec = NoiseSpec {
    position_sigma_m: 0.05,
    actuator_tau_s: 0.1,
    autopilot_latency_s: 0.1,
    swarm_latency_s: 0.1,
    gust_sigma_mps2: 0.2,
    gust_tau_s: 2.0,
    goal_swap_interval_s: 0.0,
};

/// Seeds 1-20 of `scn`: every pair at r_s or more and nothing touched in every run (the worst
/// figures and the count passing every check printed under `label`).
fn twenty_safe(label: &str, scn: &Scenario) -> MonteCarlo {
    let mc = run_many(scn, 20, 1, &|_| {});
    print_worst(label, &mc);
    let passed = mc.results.iter().filter(|r| r.passed).count();
    println!("{label}: {passed}/20 passed every check");
    let r_s = scn.file.control.safety_range_m;
    for r in &mc.results {
        assert!(
            r.min_pair_distance_m >= r_s,
            "{label} seed {}: {r:?}",
            r.seed
        );
        assert!(
            r.min_obstacle_clearance_m > 0.0,
            "{label} seed {}: {r:?}",
            r.seed
        );
        assert!(
            r.min_building_clearance_m > 0.0,
            "{label} seed {}: {r:?}",
            r.seed
        );
    }
    mc
}

/// Separation and contact hold in every run. The formation's final RMS is printed, not
/// asserted: a gust the formation law has no integral against moves a UAV `g / K_p` off its
/// goal (0.2 m/s^2 / 3 s^-2 = 7 cm per axis), and some runs end above the 0.25 m check.
fn twenty_rough(name: &str) {
    let mut scn = load(name);
    scn.set_noise(ROUGH).unwrap();
    let label = format!("{name} (rough)");
    let mc = twenty_safe(&label, &scn);
    for r in &mc.results {
        let only_rms = r
            .failures
            .iter()
            .all(|f| f.starts_with("final formation RMS"));
        assert!(only_rms, "{label} seed {}: {:?}", r.seed, r.failures);
    }
}

#[test]
fn case2_rough_twenty_runs() {
    twenty_rough("case2.toml");
}

#[test]
fn case3_rough_twenty_runs() {
    twenty_rough("case3.toml");
}

/// Goal churn: every 10 s from the barrier's start two UAVs' goals are exchanged (often across
/// the formation, through the UAVs between them), every UAV following its goal through the
/// daemon's ramp. Every pair keeps r_s and nothing is touched in all 20 runs; and the churn is
/// real: the recorded goals jump metres at the exchanges, and the UAVs fly to them.
fn twenty_churned(name: &str) {
    let mut scn = load(name);
    let mut noise = scn.file.noise;
    noise.goal_swap_interval_s = 10.0;
    scn.set_noise(noise).unwrap();
    twenty_safe(&format!("{name} (goal churn)"), &scn);
    // One flight looked at closely: the goals of exchanged UAVs jump by metres, and by the end
    // every UAV sits on its (exchanged) goal.
    let flight = aviary::sim::simulate(&scn, 1, &mut |_| {});
    let goals = |k: usize| flight.traj.samples[k].goal_enu_m.clone().unwrap();
    let jumps = (1..flight.traj.samples.len())
        .filter(|&k| {
            goals(k)
                .iter()
                .zip(goals(k - 1))
                .any(|(a, b)| (a - b).norm() > 2.0)
        })
        .count();
    assert!(jumps >= 5, "{name}: only {jumps} goal exchanges seen");
    assert!(
        flight.summary.final_formation_rms_m <= scn.file.checks.formation_rms_max_m,
        "{name}: the UAVs did not reach their exchanged goals: {:?}",
        flight.summary
    );
}

#[test]
fn case2_goal_churn_twenty_runs() {
    twenty_churned("case2.toml");
}

#[test]
fn case3_goal_churn_twenty_runs() {
    twenty_churned("case3.toml");
}
