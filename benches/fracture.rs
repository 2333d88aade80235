//! Criterion benches of the fracture pass: the paper's sampler (one draw per triangle) against
//! the class sampler (one binomial draw per class), on samples of 10^5 and 10^6 triangles grown
//! by the paper's compression, at the stress the compression had reached.
//!
//!     cargo bench --bench fracture

use std::time::Duration;

use _core::classes::ClassBuckets;
use _core::fracture::{increment, Sampler, Weibull};
use _core::tree::Tree;
use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion, Throughput};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The paper's scene compressed (class sampler, seed 0) until it holds `k` triangles; returns
/// the tree and the stress of the last increment.
fn grown(k: u64) -> (Tree, f64, Weibull) {
    let weibull = Weibull::new(5.0, 4.0, 1.0).unwrap();
    let mut tree = Tree::new(5, 5).unwrap();
    tree.reserve_for(k + k / 8).unwrap();
    let mut sampler = Sampler::Classes(ClassBuckets::new(&tree));
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut sigma = weibull.initial_stress(0.98).unwrap();
    while tree.n_in_sample() < k {
        increment(
            &mut tree,
            &mut sampler,
            &mut rng,
            &weibull,
            sigma,
            0.02,
            10_000,
            u64::MAX,
        )
        .unwrap();
        sigma *= 1.01;
    }
    (tree, sigma, weibull)
}

fn passes(c: &mut Criterion) {
    let mut group = c.benchmark_group("pass");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(5));
    for k in [100_000u64, 1_000_000] {
        let (tree, sigma, weibull) = grown(k);
        group.throughput(Throughput::Elements(tree.n_in_sample()));
        for name in ["paper", "classes"] {
            group.bench_with_input(BenchmarkId::new(name, k), &k, |b, _| {
                b.iter_batched(
                    || {
                        let t = tree.clone();
                        let mut s = match name {
                            "paper" => Sampler::Paper(Default::default()),
                            _ => Sampler::Classes(ClassBuckets::new(&t)),
                        };
                        s.prepare(&t); // lists built outside the timing, as in a run

                        (t, s, ChaCha8Rng::seed_from_u64(1))
                    },
                    |(mut t, mut s, mut rng)| {
                        s.pass(&mut t, &mut rng, &weibull, sigma, u64::MAX).unwrap()
                    },
                    BatchSize::LargeInput,
                )
            });
        }
    }
    group.finish();
}

criterion_group!(benches, passes);
criterion_main!(benches);
