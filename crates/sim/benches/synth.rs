//! Throughput of synthetic pile generation at 640x480 (the target: at least 20
//! labelled piles a second on a 2-core machine, i.e. under ~100 ms of one core per pile
//! including writing). Run with `cargo bench -p mtgrasp-sim`.

use criterion::{Criterion, criterion_group, criterion_main};
use mtgrasp_data::DatasetFormat;
use mtgrasp_sim::output::write_pile;
use mtgrasp_sim::{PileConfig, PileKind, SynthOptions, generate_pile};
use std::hint::black_box;
use std::time::Duration;

fn bench(c: &mut Criterion) {
    let cfg = PileConfig::default();
    let mut group = c.benchmark_group("synth_640x480");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(8));

    // Rendering alone (colour, depth, instances, normals, sensor noise) of settled piles.
    let piles: Vec<_> = (0..8).map(|i| generate_pile(&cfg, 1, i).unwrap()).collect();
    let mut k = 0;
    group.bench_function("render", |b| {
        b.iter(|| {
            k = (k + 1) % piles.len();
            black_box(piles[k].state.render().unwrap())
        })
    });

    // A whole mixed pile: compose, settle, render, label (retries included).
    let mut i = 0u64;
    group.bench_function("generate_mixed", |b| {
        b.iter(|| {
            i += 1;
            black_box(generate_pile(&cfg, 2, i).unwrap())
        })
    });

    // Encoding and writing one pile's files (JPEG, 16-bit PNG depth, XML, grasps, JSON).
    let dir = tempfile::tempdir().unwrap();
    let opts = SynthOptions {
        format: DatasetFormat::Vmrd,
        piles: 1,
        seed: 1,
        pile: PileConfig {
            kind: PileKind::Mixed,
            ..PileConfig::default()
        },
        test_fraction: 0.1,
        resume: false,
    };
    group.bench_function("write_vmrd", |b| {
        b.iter(|| {
            k = (k + 1) % piles.len();
            black_box(write_pile(&piles[k], &opts, dir.path()).unwrap())
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
