//! One control step of one UAV with 12 neighbours and 10 obstacles (the daemon's hot path).

use aviary::control::{
    compute, AvoidanceMemory, AvoidanceMode, ControlInput, ControlParams, Goal, Limits, UavState,
};
use aviary::geom::Vec3;
use aviary::world::{obstacle_views_into, Obstacle, Shape};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let own = UavState {
        pos_enu_m: Vec3::new(0.0, 0.0, 5.0),
        vel_enu_mps: Vec3::new(1.0, 0.1, 0.0),
    };
    // 12 neighbours in a ring, half of them inside r_d.
    let neighbours: Vec<UavState> = (0..12)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 12.0;
            let r = if k % 2 == 0 { 1.6 } else { 3.0 };
            UavState {
                pos_enu_m: Vec3::new(r * a.cos(), r * a.sin(), 5.0),
                vel_enu_mps: Vec3::new(1.0, 0.0, 0.0),
            }
        })
        .collect();
    // 10 obstacles ahead and around, all within range.
    let obstacles: Vec<Obstacle> = (0..10)
        .map(|k| Obstacle {
            id: k + 1,
            shape: if k % 2 == 0 {
                Shape::Sphere { radius_m: 0.8 }
            } else {
                Shape::Cylinder {
                    radius_m: 0.5,
                    height_m: 10.0,
                }
            },
            center0_enu_m: Vec3::new(2.5 + 0.3 * k as f64, -3.0 + 0.6 * k as f64, 5.0),
            vel_enu_mps: Vec3::zeros(),
            start_s: 0.0,
        })
        .collect();
    for (name, mode) in [
        ("control_step_planar_12n_10o", AvoidanceMode::Planar),
        ("control_step_3d_12n_10o", AvoidanceMode::ThreeD),
    ] {
        let params = ControlParams {
            avoidance: mode,
            ..Default::default()
        };
        let limits = Limits::default();
        let mut mem = AvoidanceMemory::default();
        // Kept across steps, as the daemon keeps it (`UavCore`): the lookup does not allocate.
        let mut views = Vec::new();
        c.bench_function(name, |b| {
            b.iter(|| {
                // The obstacle lookup is part of the step the daemon runs.
                obstacle_views_into(&own.pos_enu_m, 10.0, &[], &obstacles, 5.0, &mut views);
                let input = ControlInput {
                    own,
                    goal: Some(Goal {
                        pos_enu_m: Vec3::new(1.0, 0.5, 5.0),
                        vel_enu_mps: Vec3::x(),
                    }),
                    neighbours: &neighbours,
                    obstacles: &views,
                    barrier_vel_enu_mps: Vec3::x(),
                    dt_s: 0.02,
                };
                black_box(compute(&params, &limits, &mut mem, black_box(&input)))
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
