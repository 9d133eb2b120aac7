//! Whole headless flights: case 3 (12 UAVs, 140 s) and case 4 (50 UAVs, 200 s).

use aviary::sim::simulate;
use aviary::world::scenario::Scenario;
use criterion::{criterion_group, criterion_main, Criterion};
use std::path::Path;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("simulation");
    g.sample_size(10);
    for case in ["case3", "case4"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("config")
            .join(format!("{case}.toml"));
        let scn = Scenario::load(&path).expect("scenario");
        g.bench_function(format!("{case}_whole_flight"), |b| {
            b.iter(|| simulate(&scn, 1, &mut |_| {}))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
