//! The distributed formation against the centralised one: first the CVT energy of the final
//! formation of each case flown both ways (seed 1, `aviary sim` and `aviary sim --mode
//! distributed`), on the same final barrier, and of the deployments at t = 0 from the same start
//! positions; then the time of one distributed step of one UAV against one warm centralised
//! step of the whole formation (criterion).

use aviary::control::Goal;
use aviary::cvt::barrier::Barrier;
use aviary::cvt::distributed::{
    planner_rng, DistributedConfig, DistributedPlanner, FormationMode, NeighbourGenerator,
};
use aviary::cvt::planner::FormationPlanner;
use aviary::cvt::{empirical_energy, BoxRegion};
use aviary::geom::Vec3;
use aviary::sim::planning::Planning;
use aviary::sim::run::start_positions;
use aviary::sim::simulate;
use aviary::world::scenario::Scenario;
use criterion::{criterion_group, Criterion};
use rand::rngs::StdRng;
use rand::SeedableRng;
use std::path::Path;

/// Samples of the energy integral: one fixed set per barrier, the same for both formations.
const ENERGY_SAMPLES: usize = 1_000_000;

fn load(case: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config")
        .join(format!("{case}.toml"));
    Scenario::load(&path).expect("scenario")
}

fn with_mode(scn: &Scenario, mode: FormationMode) -> Scenario {
    let mut s = scn.clone();
    s.file.formation.mode = Some(mode);
    s
}

/// The CVT energy (mean squared distance of the scenario's density to the nearest goal, m^2)
/// of `goals` on `barrier`'s region.
fn energy(scn: &Scenario, barrier: &Barrier, goals: &[Goal]) -> f64 {
    let region: BoxRegion = barrier.region_local();
    let local: Vec<Vec3> = goals
        .iter()
        .map(|g| barrier.enu_to_local(&g.pos_enu_m))
        .collect();
    let mut samples = Vec::new();
    scn.file.formation.density.sample(
        &region,
        ENERGY_SAMPLES,
        &mut StdRng::seed_from_u64(42),
        &mut samples,
    );
    empirical_energy(&local, &samples)
}

/// The barrier at the end of a flight: stepped at every `dt_s`, as the simulator steps it.
fn final_barrier(scn: &Scenario) -> Barrier {
    let f = &scn.file;
    let mut b = Barrier::new(f.barrier);
    let steps = (f.duration_s / f.dt_s).round() as usize;
    for k in 1..=steps {
        b.step(k as f64 * f.dt_s, &scn.buildings);
    }
    b
}

fn final_goals(scn: &Scenario) -> Vec<Goal> {
    let r = simulate(scn, 1, &mut |_| {});
    let last = r.traj.samples.last().expect("a flight has samples");
    let vel = Vec3::zeros(); // the energy needs positions only
    last.goal_enu_m
        .as_ref()
        .expect("the simulator records goals")
        .iter()
        .map(|p| Goal {
            pos_enu_m: *p,
            vel_enu_mps: vel,
        })
        .collect()
}

fn print_energies() {
    println!("CVT energy (m^2), centralised vs distributed, seed 1:");
    println!("| case | UAVs | deployment at t = 0: centralised / distributed | difference | final formation: centralised / distributed | difference |");
    println!("| --- | --- | --- | --- | --- | --- |");
    let mut notes = Vec::new();
    for case in ["case1", "case2", "case3", "case4"] {
        let scn = load(case);
        let start = start_positions(&scn, &mut StdRng::seed_from_u64(1)).expect("launch pad");
        let deployed = |mode| {
            let p = Planning::new(&with_mode(&scn, mode), &start, 2);
            energy(&scn, p.barrier(), &p.goals())
        };
        let (d0c, d0d) = (
            deployed(FormationMode::Centralised),
            deployed(FormationMode::Distributed),
        );
        let barrier = final_barrier(&scn);
        let (fc, fd) = (
            energy(
                &scn,
                &barrier,
                &final_goals(&with_mode(&scn, FormationMode::Centralised)),
            ),
            energy(
                &scn,
                &barrier,
                &final_goals(&with_mode(&scn, FormationMode::Distributed)),
            ),
        );
        let pct = |c: f64, d: f64| 100.0 * (d - c) / c;
        notes.push(format!("{case}: {}", kept_share(&scn, &start)));
        println!(
            "| {case} | {} | {d0c:.4} / {d0d:.4} | {:+.2} % | {fc:.4} / {fd:.4} | {:+.2} % |",
            scn.n_uavs(),
            pct(d0c, d0d),
            pct(fc, fd)
        );
    }
    for n in notes {
        println!("{n}");
    }
}

/// The share of each UAV's samples that land in its cell, one step after the distributed
/// deployment (every UAV hearing every other).
fn kept_share(scn: &Scenario, start: &[Vec3]) -> String {
    let Planning::Distributed(fleet) =
        Planning::new(&with_mode(scn, FormationMode::Distributed), start, 2)
    else {
        unreachable!("the distributed mode")
    };
    let heard: Vec<NeighbourGenerator> = fleet
        .planners()
        .iter()
        .map(|p| NeighbourGenerator {
            id: p.id(),
            pos_enu_m: p.generator_enu_m(),
            age_s: 0.0,
        })
        .collect();
    let q = scn.file.formation.distributed.samples_per_step as f64;
    let shares: Vec<f64> = fleet
        .planners()
        .iter()
        .map(|p| {
            let mut p = p.clone();
            p.iterate(&heard, &mut planner_rng(9, p.id()))
                .samples_in_cell as f64
                / q
        })
        .collect();
    let mean = shares.iter().sum::<f64>() / shares.len() as f64;
    let min = shares.iter().copied().fold(f64::INFINITY, f64::min);
    format!(
        "samples landing in the own cell: mean {:.0} %, least {:.0} %",
        100.0 * mean,
        100.0 * min
    )
}

/// One step of UAV 1 in case 4's deployed formation (50 UAVs, 3D, every other generator
/// heard) against one warm step of the coordinator's planner for all 50; and the planner's
/// warm step for 249 (config/scale249.toml).
fn bench_steps(c: &mut Criterion) {
    let scn = load("case4");
    let f = &scn.file;
    let start = start_positions(&scn, &mut StdRng::seed_from_u64(1)).expect("launch pad");
    let central = FormationPlanner::new(
        Barrier::new(f.barrier),
        &start,
        f.lloyd,
        f.formation.density,
        f.formation.initial_iters,
        f.formation.iters_per_step,
        2,
    );
    let goals = central.goals();
    let heard: Vec<NeighbourGenerator> = goals
        .iter()
        .enumerate()
        .skip(1)
        .map(|(i, g)| NeighbourGenerator {
            id: i as u32 + 1,
            pos_enu_m: g.pos_enu_m,
            age_s: 0.1,
        })
        .collect();
    let cfg = DistributedConfig {
        lloyd: f.lloyd,
        density: f.formation.density,
        params: f.formation.distributed,
    };
    let mut group = c.benchmark_group("formation_step");
    let mut own = DistributedPlanner::from_goal(1, central.barrier().clone(), &goals[0], 100, cfg);
    let mut rng = planner_rng(1, 1);
    group.bench_function("distributed_one_uav_of_50_3d", |b| {
        b.iter(|| own.iterate(&heard, &mut rng))
    });
    let mut warm = central.clone();
    let mut t = 0.0;
    group.bench_function("centralised_all_50_3d", |b| {
        b.iter(|| {
            t += 0.1;
            warm.step(t, &scn.buildings)
        })
    });
    // The coordinator of a full MAVLink network: one warm step for 249 UAVs (its period at
    // `goal_hz` 10 is 100 ms).
    let big = load("scale249");
    let start = start_positions(&big, &mut StdRng::seed_from_u64(1)).expect("launch pad");
    let bf = &big.file;
    let mut warm = FormationPlanner::new(
        Barrier::new(bf.barrier),
        &start,
        bf.lloyd,
        bf.formation.density,
        bf.formation.initial_iters,
        bf.formation.iters_per_step,
        2,
    );
    let mut t = 0.0;
    group.bench_function("centralised_all_249_3d", |b| {
        b.iter(|| {
            t += 0.1;
            warm.step(t, &big.buildings)
        })
    });
    group.finish();
}

criterion_group!(benches, bench_steps);

fn main() {
    print_energies();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
