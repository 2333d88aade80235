//! Criterion benches of the engine's own verbs: one pass (`Engine::pass`) with the paper's
//! sampler (one draw per triangle) against the class sampler (one binomial draw per class), on
//! samples of 10^5 and 10^6 triangles grown by the paper's increments (`Engine::increment`), at
//! the stress the growth had reached; and a whole recorded compression of the paper's scene
//! (`Engine::compress_until`) in each formulation.
//!
//!     cargo bench --bench fracture

use std::time::Duration;

use _core::compression::Stop;
use _core::engine::{Config, Engine};
use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion, Throughput};

fn config(sampler: &str, strength: &str) -> Config {
    Config {
        sampler: sampler.into(),
        strength: strength.into(),
        ..Config::default()
    }
}

/// The paper's scene grown by unrecorded increments until it holds `k` triangles; returns the
/// engine and the stress of the last increment.
fn grown(sampler: &str, k: u64) -> (Engine, f64) {
    let mut engine = Engine::new(&config(sampler, "paper")).unwrap();
    engine.reserve_for((k + k / 8) as i64).unwrap();
    let mut sigma = engine.initial_stress().unwrap();
    while engine.tree().n_in_sample() < k {
        engine.increment(sigma, u64::MAX).unwrap();
        sigma *= 1.01;
    }
    (engine, sigma)
}

fn passes(c: &mut Criterion) {
    let mut group = c.benchmark_group("pass");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(5));
    for k in [100_000u64, 1_000_000] {
        for name in ["paper", "classes"] {
            let (engine, sigma) = grown(name, k);
            group.throughput(Throughput::Elements(engine.tree().n_in_sample()));
            group.bench_with_input(BenchmarkId::new(name, k), &k, |b, _| {
                b.iter_batched(
                    || engine.clone(), // lists built outside the timing, as in a run
                    |mut e| e.pass(sigma, i64::MAX).unwrap(),
                    BatchSize::LargeInput,
                )
            });
        }
    }
    group.finish();
}

fn compressions(c: &mut Criterion) {
    let mut group = c.benchmark_group("compress_paper_scene");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(5));
    let stop = Stop::new(Some(130_000), None, None, None).unwrap();
    for (sampler, strength) in [
        ("paper", "paper"),
        ("classes", "paper"),
        ("paper", "quenched"),
    ] {
        let fresh = Engine::new(&config(sampler, strength)).unwrap();
        group.bench_function(format!("{sampler}/{strength}"), |b| {
            b.iter_batched(
                || fresh.clone(),
                |mut e| e.compress_until(&stop, u64::MAX).unwrap(),
                BatchSize::LargeInput,
            )
        });
    }
    group.finish();
}

criterion_group!(benches, passes, compressions);
criterion_main!(benches);
