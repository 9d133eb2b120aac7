//! One probabilistic-Lloyd iteration (sampling + assignment + update) at a formation size and at a
//! large size that exercises the grid index and the parallel paths.

use aviary::cvt::{empirical_energy, BoxRegion, Density, Lloyd, LloydParams};
use aviary::geom::Vec3;
use criterion::{criterion_group, criterion_main, Criterion};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn setup(n: usize, q: usize) -> (BoxRegion, Lloyd, LloydParams) {
    let region = BoxRegion::new(Vec3::zeros(), Vec3::new(40.0, 30.0, 20.0));
    let mut rng = StdRng::seed_from_u64(1);
    let gens = (0..n)
        .map(|_| {
            region.min_m
                + region.extent_m().component_mul(&Vec3::new(
                    rng.random(),
                    rng.random(),
                    rng.random(),
                ))
        })
        .collect();
    let params = LloydParams {
        samples_per_iter: q,
        ..LloydParams::default()
    };
    (region, Lloyd::new(gens), params)
}

fn bench_step(c: &mut Criterion) {
    for (name, n, q) in [
        ("step_12gen_10k_3d", 12, 10_000),
        ("step_1000gen_1M_3d", 1_000, 1_000_000),
    ] {
        let (region, lloyd, params) = setup(n, q);
        let density = Density::Uniform;
        let mut group = c.benchmark_group("lloyd");
        if q >= 1_000_000 {
            group.sample_size(10);
        }
        // The same Lloyd state is stepped repeatedly (warm, reusing its sample buffer), as the
        // coordinator does; the per-step cost barely depends on how converged it is.
        let mut lloyd = lloyd;
        let mut rng = StdRng::seed_from_u64(2);
        group.bench_function(name, |b| {
            b.iter(|| lloyd.step(&region, &density, &params, &mut rng))
        });
        group.finish();
    }
}

fn bench_parts(c: &mut Criterion) {
    let mut group = c.benchmark_group("lloyd_parts");
    for (name, n, q) in [
        ("12gen_10k_3d", 12, 10_000),
        ("1000gen_1M_3d", 1_000, 1_000_000),
    ] {
        let (region, lloyd, _) = setup(n, q);
        if q >= 1_000_000 {
            group.sample_size(10);
        }
        let mut rng = StdRng::seed_from_u64(3);
        let mut samples = Vec::new();
        group.bench_function(format!("sample_{name}"), |b| {
            b.iter(|| Density::Uniform.sample(&region, q, &mut rng, &mut samples))
        });
        group.bench_function(format!("energy_{name}"), |b| {
            b.iter(|| empirical_energy(lloyd.generators(), &samples))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_step, bench_parts);
criterion_main!(benches);
