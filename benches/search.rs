//! Cost of the paper's co-ordination search against the brute-force string test, and of
//! `Sample::split`, on graded samples of 10^3 to 10^6 in-sample triangles.
//!
//! The samples are grown once, outside every timed closure, from a 5 × 5 grid by splitting
//! random in-sample leaves with a fixed-seed RNG. The choice is graded, as the physics is
//! (fragments of a crushed grain are loaded by the same force chain and tend to crush again):
//! with probability `P_NEWEST` one of the `NEWEST` most recently created leaves is split,
//! otherwise a uniformly random leaf, accepted with a probability rising with its depth. The
//! depth distribution then widens as the sample grows instead of staying a uniform refinement.
//!
//! The search walks a few ancestors and descendants of the queried leaf, so its cost per query
//! follows the depth of the leaf and its co-ordination, not N; the brute force tests every leaf,
//! so it grows linearly in N. The mean depth and co-ordination of the queried leaves are printed
//! once per sample so that the two can be read side by side.

use std::hint::black_box;
use std::time::{Duration, Instant};

use _core::search;
use _core::split::Sample as Grains;
use _core::tree::{Tree, BOUNDARY, IN_SAMPLE};
use criterion::{
    criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion, SamplingMode, Throughput,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Sample sizes (in-sample triangles) of the search benches.
const SIZES: [u64; 4] = [1_000, 10_000, 100_000, 1_000_000];
/// Brute force is run for these sizes only if one batch of queries takes at most
/// `BRUTE_MAX_BATCH` (measured once, outside the timing).
const BRUTE_MAX_BATCH: Duration = Duration::from_secs(3);
/// Queries per iteration of the search bench.
const SEARCH_QUERIES: usize = 1024;
/// Queries per iteration of the brute-force bench.
const BRUTE_QUERIES: usize = 16;
/// Shortest measurement time of the brute-force bench.
const BRUTE_MEASUREMENT: Duration = Duration::from_secs(2);
/// Size of the sample the split bench starts from, and number of leaves it splits.
const SPLIT_SAMPLE: u64 = 100_000;
const SPLIT_COUNT: usize = 10_000;

/// Probability that a step splits one of the `NEWEST` most recently created leaves.
const P_NEWEST: f64 = 0.25;
const NEWEST: usize = 8;
/// A uniformly chosen leaf of size order `r` (splits below the grid) is accepted with
/// probability `min(1, (r + 1) / ACCEPT_SCALE)`.
const ACCEPT_SCALE: f64 = 12.0;

const GROW_SEED: u64 = 0x6672_6163_7461_6c21;
const QUERY_SEED: u64 = 0x7175_6572_7921;
const SPLIT_SEED: u64 = 0x7370_6c69_7421;

/// A growing sample and its in-sample leaves (in no particular order; `swap_remove` keeps the
/// most recent ones near the end).
struct Grower {
    tree: Grains,
    leaves: Vec<u32>,
    rng: ChaCha8Rng,
}

impl Grower {
    fn new() -> Grower {
        let tree = Grains::new(5, 5).expect("5 x 5 grid");
        let leaves = tree.tree().leaves().expect("leaves");
        Grower {
            tree,
            leaves,
            rng: ChaCha8Rng::seed_from_u64(GROW_SEED),
        }
    }

    fn grow_to(&mut self, n_in_sample: u64) {
        self.tree.reserve_for(n_in_sample).expect("capacity");
        while self.tree.tree().n_in_sample() < n_in_sample {
            self.step();
        }
    }

    fn step(&mut self) {
        let len = self.leaves.len();
        let k = if self.rng.random_bool(P_NEWEST) {
            len - 1 - self.rng.random_range(0..NEWEST.min(len))
        } else {
            loop {
                let k = self.rng.random_range(0..len);
                let r = self.tree.tree().size_order(self.leaves[k]);
                let accept = ((r + 1) as f64 / ACCEPT_SCALE).clamp(1.0 / ACCEPT_SCALE, 1.0);
                if self.rng.random_bool(accept) {
                    break k;
                }
            }
        };
        let t = self.leaves.swap_remove(k);
        let (a, b) = self
            .tree
            .split(t)
            .expect("split of an in-sample leaf")
            .children;
        self.leaves.push(a);
        self.leaves.push(b);
    }
}

/// A prepared sample: the tree, its leaves and the fixed query list.
struct Sample {
    n: u64,
    tree: Grains,
    leaves: Vec<u32>,
    queries: Vec<u32>,
}

/// Grow one sample through all of `SIZES`, keeping a copy at each size.
fn build_samples() -> Vec<Sample> {
    let mut grower = Grower::new();
    let mut query_rng = ChaCha8Rng::seed_from_u64(QUERY_SEED);
    let mut samples = Vec::with_capacity(SIZES.len());
    for &n in &SIZES {
        let start = Instant::now();
        grower.grow_to(n);
        let tree = grower.tree.clone();
        let leaves = grower.leaves.clone();
        let queries: Vec<u32> = (0..SEARCH_QUERIES)
            .map(|_| leaves[query_rng.random_range(0..leaves.len())])
            .collect();
        let mut sample = Sample {
            n,
            tree,
            leaves,
            queries,
        };
        report(&mut sample, start.elapsed());
        samples.push(sample);
    }
    samples
}

/// Print the depth and co-ordination of the queried leaves, checking the search against the
/// stored co-ordination numbers on the way.
fn report(sample: &mut Sample, grow_time: Duration) {
    let tree = &mut sample.tree;
    let (mut depth_sum, mut coord_sum) = (0u64, 0u64);
    for &t in &sample.queries {
        let c = tree.search_coordination(t).expect("in-sample");
        assert_eq!(
            c,
            tree.tree().coordination_of(t),
            "search vs stored, leaf {t}"
        );
        depth_sum += u64::from(tree.tree().depth(t));
        coord_sum += u64::from(c);
    }
    let q = sample.queries.len() as f64;
    let tree = tree.tree();
    let depths = sample.leaves.iter().map(|&t| tree.depth(t));
    let (min_d, max_d) = (depths.clone().min().unwrap(), depths.max().unwrap());
    eprintln!(
        "sample N = {:>9}: {} elements, grown in {:.2?}; queried leaves: mean depth {:.2} \
         digits, mean co-ordination {:.3} (all leaves: depth {}..={})",
        sample.n,
        tree.len(),
        grow_time,
        depth_sum as f64 / q,
        coord_sum as f64 / q,
        min_d,
        max_d,
    );
}

/// `strings[e]`: binary string of IN_SAMPLE/BOUNDARY leaf `e`, empty for every other element.
fn leaf_strings(tree: &Tree) -> Vec<Vec<u8>> {
    let f = tree.flags().expect("flags");
    (0..tree.len() as u32)
        .map(|e| match f[e as usize] {
            IN_SAMPLE | BOUNDARY => tree.binary_string(e),
            _ => Vec::new(),
        })
        .collect()
}

fn bench_search(c: &mut Criterion, samples: &mut [Sample]) {
    let mut group = c.benchmark_group("search_coordination");
    group
        .sample_size(20)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .throughput(Throughput::Elements(SEARCH_QUERIES as u64));
    for sample in samples.iter_mut() {
        let Sample { tree, queries, .. } = sample;
        group.bench_function(BenchmarkId::from_parameter(sample.n), |b| {
            b.iter(|| {
                let mut sum = 0u32;
                for &t in queries.iter() {
                    sum += tree.search_coordination(black_box(t)).expect("in-sample");
                }
                sum
            })
        });
    }
    group.finish();
}

fn bench_brute_force(c: &mut Criterion, samples: &[Sample]) {
    let mut group = c.benchmark_group("brute_force_coordination");
    group
        .sample_size(10)
        .sampling_mode(SamplingMode::Flat)
        .warm_up_time(Duration::from_millis(500))
        .throughput(Throughput::Elements(BRUTE_QUERIES as u64));
    for sample in samples {
        let tree = sample.tree.tree();
        let queries = &sample.queries[..BRUTE_QUERIES];
        let strings = leaf_strings(tree);
        // One untimed batch: checks the brute force against the stored co-ordination numbers
        // and decides whether this size is affordable.
        let start = Instant::now();
        for &t in queries {
            let c = search::brute_force_coordination(tree, t, &strings);
            assert_eq!(
                c,
                tree.coordination_of(t),
                "brute force vs stored, leaf {t}"
            );
        }
        let batch = start.elapsed();
        if batch > BRUTE_MAX_BATCH {
            eprintln!(
                "brute force, N = {}: one batch of {BRUTE_QUERIES} queries took {batch:.2?}, skipped",
                sample.n
            );
            continue;
        }
        // Flat sampling runs every sample for the same number of iterations (at least one):
        // leave room for ten samples and the warm-up, so criterion need not extend the time.
        group.measurement_time(BRUTE_MEASUREMENT.max(batch * 12));
        group.bench_function(BenchmarkId::from_parameter(sample.n), |b| {
            b.iter(|| {
                let mut sum = 0u32;
                for &t in queries {
                    sum += search::brute_force_coordination(tree, black_box(t), &strings);
                }
                sum
            })
        });
    }
    group.finish();
}

fn bench_split(c: &mut Criterion, samples: &[Sample]) {
    let sample = samples
        .iter()
        .find(|s| s.n == SPLIT_SAMPLE)
        .expect("a sample of SPLIT_SAMPLE triangles");
    // SPLIT_COUNT distinct leaves of the sample, in random order: splitting one leaf leaves the
    // others in the sample, so every split of the list is valid.
    let mut rng = ChaCha8Rng::seed_from_u64(SPLIT_SEED);
    let mut pool = sample.leaves.clone();
    let targets: Vec<u32> = (0..SPLIT_COUNT)
        .map(|_| pool.swap_remove(rng.random_range(0..pool.len())))
        .collect();
    let mut group = c.benchmark_group("split");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .throughput(Throughput::Elements(SPLIT_COUNT as u64));
    group.bench_function(BenchmarkId::new("random_leaves", SPLIT_SAMPLE), |b| {
        b.iter_batched(
            || {
                let mut tree = sample.tree.clone();
                // Room for the new elements, so the timing has no array reallocation.
                tree.reserve_for(SPLIT_SAMPLE + SPLIT_COUNT as u64)
                    .expect("capacity");
                tree
            },
            |mut tree| {
                for &t in &targets {
                    black_box(tree.split(t).expect("split of an in-sample leaf"));
                }
                tree
            },
            BatchSize::LargeInput,
        )
    });
    group.finish();
}

fn benches(c: &mut Criterion) {
    let mut samples = build_samples();
    bench_search(c, &mut samples);
    bench_brute_force(c, &samples);
    bench_split(c, &samples);
}

criterion_group!(search_benches, benches);
criterion_main!(search_benches);
