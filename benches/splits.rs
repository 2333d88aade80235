//! Random-leaf splits from the paper's 5 × 5 grid to N in-sample triangles, co-ordination kept
//! current: the engine's `Sample::split` (the paper's arrays, its search for the children and
//! the cached hypotenuse neighbour for the affected triangle) against the neighbour-pointer
//! yardstick of `common/pointers.rs` (equal-or-larger neighbour across each edge, SoA arrays,
//! 32-bit indices). Both split the same leaves in the same order (one seed, the same leaf
//! list), so they do the same work; the tests check that they count the same co-ordination.
//!
//!     cargo bench --bench splits                       criterion, N = 10^5 and 10^6
//!     cargo bench --bench splits -- --rates 1e5,1e6,1e7 [--repeats 3]
//!     cargo bench --bench splits -- --load 1e6,1e7 [--repeats 3]
//!     cargo bench --bench splits -- --compress 1e6,1e7 [--repeats 3]
//!     cargo bench --bench splits -- --once KIND N     one run, for callgrind's counts
//!
//! `--once` runs one piece of work and prints its size, for an instruction count under
//! `valgrind --tool=callgrind` (which no load on the machine changes): KIND is `split2` (random
//! leaf splits of the paper's 5 × 5 grid to N triangles), `split3` (of a 3 × 3 × 3 block of
//! Kuhn tetrahedra, periodic), `compress2` (the paper's compression to N triangles, paper
//! sampler) or `compress3` (the same on the 3 × 3 × 3 block).
//!
//! The second form prints one JSON line per N: the median splits per second of each over the
//! repeats, the two run alternately so that a load on the machine falls on both, and their
//! bytes per in-sample triangle (arrays only). `benches/scaling.py` calls it. Rates are per
//! second of the thread's own time on a processor (Linux's schedstat, in nanoseconds), so that
//! other work on a shared machine does not count; wall time where that is not available.

use std::hint::black_box;
use std::time::{Duration, Instant};

use _core::split::Sample;
use criterion::{BenchmarkId, Criterion, SamplingMode, Throughput};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[path = "common/pointers.rs"]
mod pointers;
use pointers::Pointers;

const SEED: u64 = 0x7261_6e64_6f6d_2d6c;
const CRITERION_SIZES: [u64; 2] = [100_000, 1_000_000];

/// Seconds this thread has run on a processor (`/proc/thread-self/schedstat`, field 1, in
/// nanoseconds), or wall seconds since the first call where that file cannot be read.
fn thread_seconds() -> f64 {
    static START: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    let start = *START.get_or_init(Instant::now);
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .map_or_else(|| start.elapsed().as_secs_f64(), |ns| ns as f64 * 1e-9)
}

/// Split uniformly random in-sample leaves until there are `n`; `split` returns the children.
fn grow(leaves: &mut Vec<u32>, n: u64, mut split: impl FnMut(u32) -> (u32, u32)) {
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    while (leaves.len() as u64) < n {
        let t = leaves.swap_remove(rng.random_range(0..leaves.len()));
        let (a, b) = split(t);
        leaves.push(a);
        leaves.push(b);
    }
}

/// The engine to `n` triangles: (seconds, splits, bytes per triangle of the arrays).
fn engine(n: u64) -> (f64, u64, f64) {
    let mut s = Sample::new(5, 5).expect("5 x 5 grid");
    s.reserve_for(n).expect("capacity");
    let mut leaves = s.tree().leaves().expect("leaves");
    let start_leaves = leaves.len() as u64;
    let start = thread_seconds();
    grow(&mut leaves, n, |t| {
        s.split(t).expect("split of an in-sample leaf").children
    });
    let dt = thread_seconds() - start;
    black_box(&s);
    let bytes = s.heap_bytes() as f64 / n as f64;
    (dt, n - start_leaves, bytes)
}

/// The yardstick to `n` triangles, the same way.
fn yardstick(n: u64) -> (f64, u64, f64) {
    let s = Sample::new(5, 5).expect("5 x 5 grid");
    let mut p = Pointers::new(s.tree());
    let elements = s.tree().elements_for(n).expect("capacity") as usize;
    p.reserve(elements);
    let mut leaves = s.tree().leaves().expect("leaves");
    let start_leaves = leaves.len() as u64;
    let start = thread_seconds();
    grow(&mut leaves, n, |t| p.split(t));
    let dt = thread_seconds() - start;
    black_box(&p);
    let bytes = (p.flag.capacity() * Pointers::BYTES_PER_ELEMENT) as f64 / n as f64;
    (dt, n - start_leaves, bytes)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let k = v.len();
    if k % 2 == 1 {
        v[k / 2]
    } else {
        (v[k / 2 - 1] + v[k / 2]) / 2.0
    }
}

/// `--rates`: one JSON line per size.
fn rates(sizes: &[u64], repeats: usize) {
    for &n in sizes {
        let (mut e_rate, mut p_rate, mut e_bytes, mut p_bytes) = (vec![], vec![], 0.0, 0.0);
        for _ in 0..repeats {
            let (dt, k, b) = engine(n);
            e_rate.push(k as f64 / dt);
            e_bytes = b;
            let (dt, k, b) = yardstick(n);
            p_rate.push(k as f64 / dt);
            p_bytes = b;
        }
        let ratios: Vec<f64> = p_rate.iter().zip(&e_rate).map(|(p, e)| p / e).collect();
        println!(
            "{{\"n\": {n}, \"repeats\": {repeats}, \"engine_splits_per_s\": {:.6e}, \
             \"pointers_splits_per_s\": {:.6e}, \"ratio_median\": {:.4}, \
             \"engine_bytes_per_triangle\": {e_bytes:.2}, \
             \"pointers_bytes_per_triangle\": {p_bytes:.2}}}",
            median(e_rate),
            median(p_rate),
            median(ratios),
        );
    }
}

/// `--load`: the tree of `n` triangles rebuilt from its split sequence, as a load does
/// (replay, then the walk that stores every co-ordination number and hint), with rayon's
/// threads and with one, alternated: medians of wall seconds, one JSON line per size.
fn loads(sizes: &[u64], repeats: usize) {
    use _core::grid;
    use _core::tree::Scene;
    use _core::wrap::Boundary;
    for &n in sizes {
        let mut s = Sample::new(5, 5).expect("5 x 5 grid");
        s.reserve_for(n).expect("capacity");
        let mut leaves = s.tree().leaves().expect("leaves");
        grow(&mut leaves, n, |t| {
            s.split(t).expect("split of an in-sample leaf").children
        });
        let mut splits = vec![0; s.tree().n_splits()];
        s.tree().split_sequence_into(0, &mut splits);
        drop(s);
        let scene = Scene::grid(5, 5);
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .expect("a pool of one thread");
        let (mut replay, mut all, mut serial) = (vec![], vec![], vec![]);
        for _ in 0..repeats {
            let t0 = Instant::now();
            black_box(
                grid::derive_grid(&scene)
                    .and_then(|t| t.replay(&splits))
                    .expect("replay"),
            );
            replay.push(t0.elapsed().as_secs_f64());
            let t0 = Instant::now();
            black_box(
                Sample::from_split_sequence(&scene, &splits, Boundary::Walls, true).expect("load"),
            );
            all.push(t0.elapsed().as_secs_f64());
            let t0 = Instant::now();
            one.install(|| {
                black_box(
                    Sample::from_split_sequence(&scene, &splits, Boundary::Walls, true)
                        .expect("load"),
                )
            });
            serial.push(t0.elapsed().as_secs_f64());
        }
        println!(
            "{{\"n\": {n}, \"threads\": {}, \"replay_s\": {:.4}, \"load_s\": {:.4}, \
             \"load_one_thread_s\": {:.4}}}",
            rayon::current_num_threads(),
            median(replay),
            median(all),
            median(serial),
        );
    }
}

/// `--compress`: the paper's scene compressed to `n` triangles by each formulation (class
/// sampler, paper sampler, quenched events), splits per second of thread time, medians over
/// the repeats (seeds 0, 1, ...), the formulations alternated; one JSON line per size.
fn compressions(sizes: &[u64], repeats: usize) {
    use _core::compression::Stop;
    use _core::engine::{Config, Engine};
    let modes = [
        ("classes", "paper"),
        ("paper", "paper"),
        ("paper", "quenched"),
    ];
    for &n in sizes {
        let mut rates = vec![Vec::new(); modes.len()];
        for seed in 0..repeats {
            for (k, &(sampler, strength)) in modes.iter().enumerate() {
                let config = Config {
                    seed: seed as i128,
                    sampler: sampler.into(),
                    strength: strength.into(),
                    ..Config::default()
                };
                let mut e = Engine::new(&config).expect("the paper's scene");
                let stop = Stop::new(Some(n as i64), None, None, Some(4 * n as i64)).expect("stop");
                let start = thread_seconds();
                e.compress_until(&stop, u64::MAX).expect("compression");
                let dt = thread_seconds() - start;
                rates[k].push((e.tree().n_in_sample() - 50) as f64 / dt);
            }
        }
        let [c, p, q] = [0, 1, 2].map(|k| median(rates[k].clone()));
        println!(
            "{{\"n\": {n}, \"classes_splits_per_s\": {c:.6e}, \"paper_splits_per_s\": {p:.6e}, \
             \"quenched_splits_per_s\": {q:.6e}}}"
        );
    }
}

/// `--once`: one run of `kind` to `n` elements (see the module).
fn once(kind: &str, n: u64) {
    use _core::compression::Stop;
    use _core::engine::{Config, Engine};
    use _core::tree::Scene;
    use _core::wrap::Boundary;
    let block = Scene {
        layers: 3,
        ..Scene::grid(3, 3)
    };
    let grown = match kind {
        "split2" | "split3" => {
            let mut s = if kind == "split2" {
                Sample::new(5, 5).expect("5 x 5 grid")
            } else {
                Sample::build(&block, Boundary::Periodic, true).expect("3 x 3 x 3 block")
            };
            s.reserve_for(n).expect("capacity");
            let mut leaves = s.tree().leaves().expect("leaves");
            grow(&mut leaves, n, |t| {
                s.split(t).expect("split of an in-sample leaf").children
            });
            black_box(&s).tree().n_in_sample()
        }
        "compress2" | "compress3" => {
            let config = Config {
                grid: if kind == "compress2" { (5, 5) } else { (3, 3) },
                layers: if kind == "compress2" { 0 } else { 3 },
                ..Config::default()
            };
            let mut e = Engine::new(&config).expect("the scene");
            let stop = Stop::new(Some(n as i64), None, None, Some(4 * n as i64)).expect("stop");
            e.compress_until(&stop, u64::MAX).expect("compression");
            e.tree().n_in_sample()
        }
        _ => panic!("--once split2|split3|compress2|compress3 N"),
    };
    println!("{{\"kind\": \"{kind}\", \"n_in_sample\": {grown}}}");
}

fn criterion_benches(c: &mut Criterion) {
    let mut group = c.benchmark_group("random_leaf_splits_to");
    group
        .sample_size(10)
        .sampling_mode(SamplingMode::Flat)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(5));
    for n in CRITERION_SIZES {
        group.throughput(Throughput::Elements(n - 50));
        group.bench_function(BenchmarkId::new("engine", n), |b| {
            b.iter_custom(|iters| (0..iters).map(|_| secs(engine(n).0)).sum())
        });
        group.bench_function(BenchmarkId::new("neighbour_pointers", n), |b| {
            b.iter_custom(|iters| (0..iters).map(|_| secs(yardstick(n).0)).sum())
        });
    }
    group.finish();
}

fn secs(s: f64) -> Duration {
    Duration::from_secs_f64(s)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let repeats = args
        .iter()
        .position(|a| a == "--repeats")
        .and_then(|r| args.get(r + 1))
        .map_or(3, |v| v.parse().expect("--repeats N"));
    let sizes = |k: usize| -> Vec<u64> {
        args.get(k + 1)
            .map_or("1e5,1e6,1e7", String::as_str)
            .split(',')
            .map(|v| v.parse::<f64>().expect("sizes like 1e5,1e6") as u64)
            .collect()
    };
    if let Some(k) = args.iter().position(|a| a == "--rates") {
        rates(&sizes(k), repeats);
        return;
    }
    if let Some(k) = args.iter().position(|a| a == "--compress") {
        compressions(&sizes(k), repeats);
        return;
    }
    if let Some(k) = args.iter().position(|a| a == "--once") {
        let n = args
            .get(k + 2)
            .map_or(1e6, |v| v.parse().expect("N like 1e6"));
        once(args.get(k + 1).map_or("split2", String::as_str), n as u64);
        return;
    }
    if let Some(k) = args.iter().position(|a| a == "--load") {
        loads(&sizes(k), repeats);
        return;
    }
    let mut c = Criterion::default().configure_from_args();
    criterion_benches(&mut c);
    c.final_summary();
}
