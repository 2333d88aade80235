//! Independent geometric check of the search: neighbours are recomputed from exact vertex
//! coordinates (edges sharing a positive length on a common line) and compared with the
//! co-ordination numbers the engine stores and the neighbour lists its search returns. The
//! vertices are derived here from the binary strings by midpoint splitting, sharing no code
//! with the engine's search or its vertex recursion.

use std::collections::{BTreeSet, HashMap};

use _core::geometry;
use _core::split::Sample;
use _core::tree::{Tree, BOUNDARY, IN_SAMPLE, SPLIT};
use proptest::prelude::*;
use proptest::test_runner::{RngAlgorithm, TestRng, TestRunner};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Exact coordinates in units of h / 2^UNIT_BITS (h: the master's equal side).
const UNIT_BITS: u32 = 110;
type Pt = (i128, i128);
/// (direction class, offset) of a lattice line.
type Line = (u8, i128);
/// (start, end, element) of an edge along its line.
type EdgeSpan = (i128, i128, u32);

/// Vertices (right angle R, then A, B counter-clockwise) from a binary string: the master is
/// R = (0, 0), A = (h, 0), B = (0, h); digit 0 gives (M; B, R), digit 1 gives (M; R, A), with M
/// the midpoint of AB (the paper's Figure 2: +135° and −135° rotations).
fn vertices_from_string(s: &[u8]) -> [Pt; 3] {
    let h: i128 = 1 << UNIT_BITS;
    let (mut r, mut a, mut b) = ((0, 0), (h, 0), (0, h));
    for &d in &s[1..] {
        assert!(
            (a.0 + b.0) % 2 == 0 && (a.1 + b.1) % 2 == 0,
            "string too deep for UNIT_BITS"
        );
        let m = ((a.0 + b.0) / 2, (a.1 + b.1) / 2);
        (r, a, b) = if d == 0 { (m, b, r) } else { (m, r, a) };
    }
    (r, a, b).into()
}

/// The line an edge lies on and the interval it covers along it.
fn edge_key(p: Pt, q: Pt) -> ((u8, i128), (i128, i128)) {
    let lo = |u: i128, v: i128| (u.min(v), u.max(v));
    if p.1 == q.1 {
        ((0, p.1), lo(p.0, q.0))
    } else if p.0 == q.0 {
        ((1, p.0), lo(p.1, q.1))
    } else if p.0 - p.1 == q.0 - q.1 {
        ((2, p.0 - p.1), lo(p.0, q.0))
    } else {
        assert_eq!(p.0 + p.1, q.0 + q.1, "edge in no direction of the lattice");
        ((3, p.0 + p.1), lo(p.0, q.0))
    }
}

struct Geometry {
    /// For each in-sample leaf, its IN_SAMPLE/BOUNDARY neighbours by geometry.
    neighbours: HashMap<u32, BTreeSet<u32>>,
    /// In-sample leaves with an edge of positive length on the base (y = 0) or left (x = 0).
    base_or_left: BTreeSet<u32>,
    vertices: HashMap<u32, [Pt; 3]>,
}

fn geometry_of(tree: &Tree) -> Geometry {
    let f = tree.flags().unwrap();
    let mut vertices = HashMap::new();
    let mut lines: HashMap<Line, Vec<EdgeSpan>> = HashMap::new();
    for e in 0..tree.len() as u32 {
        let flag = f[e as usize];
        if flag != IN_SAMPLE && flag != BOUNDARY {
            continue;
        }
        let v = vertices_from_string(&tree.binary_string(e));
        vertices.insert(e, v);
        for k in 0..3 {
            let (line, (lo, hi)) = edge_key(v[k], v[(k + 1) % 3]);
            lines.entry(line).or_default().push((lo, hi, e));
        }
    }
    let mut neighbours: HashMap<u32, BTreeSet<u32>> = HashMap::new();
    let mut base_or_left = BTreeSet::new();
    for (line, mut edges) in lines {
        edges.sort();
        for (x, &(lo, hi, e)) in edges.iter().enumerate() {
            if (line.0 == 0 || line.0 == 1) && line.1 == 0 && f[e as usize] == IN_SAMPLE {
                base_or_left.insert(e);
            }
            for &(lo2, _, e2) in &edges[x + 1..] {
                if lo2 >= hi {
                    break;
                }
                assert!(lo < hi && e != e2);
                // Two leaves cannot overlap, so edges overlapping on one line lie on opposite
                // sides of it: the leaves are neighbours.
                for (u, w) in [(e, e2), (e2, e)] {
                    if f[u as usize] == IN_SAMPLE {
                        neighbours.entry(u).or_default().insert(w);
                    }
                }
            }
        }
    }
    Geometry {
        neighbours,
        base_or_left,
        vertices,
    }
}

/// Everything the geometric definition fixes, checked on every in-sample leaf.
fn check_against_geometry(sample: &mut Sample) {
    let g = geometry_of(sample.tree());
    let h: i128 = 1 << UNIT_BITS;
    // Twice the in-sample area, in units², as counts of powers of two: leg² is 2^e exactly
    // (legs are h · 2^(-q/2)) and too large for i128, so the sum is kept in binary.
    let mut area2: std::collections::BTreeMap<u32, u64> = Default::default();
    for t in sample.tree().leaves().unwrap() {
        let (found, base_or_left) = sample.neighbours(t).unwrap();
        let tree = sample.tree();
        let geo = g.neighbours.get(&t).cloned().unwrap_or_default();
        let expected = geo.len() as u32 + u32::from(g.base_or_left.contains(&t));
        assert_eq!(
            tree.coordination_of(t),
            expected,
            "stored co-ordination of {t} (string {:?})",
            tree.binary_string(t)
        );
        let found_set: BTreeSet<u32> = found.iter().copied().collect();
        assert_eq!(found.len(), found_set.len(), "search met a neighbour twice");
        assert_eq!(found_set, geo, "neighbours of {t}");
        assert_eq!(base_or_left, g.base_or_left.contains(&t));
        let [r, a, _] = g.vertices[&t];
        let (dx, dy) = ((a.0 - r.0).unsigned_abs(), (a.1 - r.1).unsigned_abs());
        let e = if dx == 0 || dy == 0 {
            assert!((dx | dy).is_power_of_two());
            2 * (dx | dy).trailing_zeros()
        } else {
            assert!(dx == dy && dx.is_power_of_two());
            2 * dx.trailing_zeros() + 1
        };
        *area2.entry(e).or_default() += 1; // area = leg² / 2
                                           // The engine's vertex recursion agrees with the exact geometry (same rounding path).
        let unit = tree.master_height() * (2f64).powi(-(UNIT_BITS as i32));
        let [er, ecw, eccw] = geometry::vertices(tree, t);
        let [r, a, b] = g.vertices[&t];
        let to_f = |p: Pt| [p.0 as f64 * unit, p.1 as f64 * unit];
        // clockwise from R is B, anticlockwise is A (R, A, B run counter-clockwise)
        assert_eq!(
            [er, ecw, eccw],
            [to_f(r), to_f(b), to_f(a)],
            "vertices of {t}"
        );
    }
    // In-sample area is exactly i·j grid squares of side h / 2^n.
    let tree = sample.tree();
    let (i, j) = tree.grid();
    let mut e = 0;
    while e <= *area2.keys().last().unwrap() + 64 {
        let c = area2.remove(&e).unwrap_or(0);
        if c > 1 {
            *area2.entry(e + 1).or_default() += c / 2;
        }
        if c % 2 == 1 {
            area2.insert(e, 1);
        }
        e += 1;
        if area2.range(e..).next().is_none() {
            break;
        }
    }
    // expected: 2 i j (h / 2^n)² = 2 i j · 2^(2 (UNIT_BITS − n))
    let expected: std::collections::BTreeMap<u32, u64> = (0..64)
        .filter(|b| (2 * u64::from(i) * u64::from(j)) >> b & 1 == 1)
        .map(|b| (b + 2 * (UNIT_BITS - tree.n()), 1))
        .collect();
    assert_eq!(area2, expected, "in-sample area is not exactly the grid's");
    let _ = h;
    // Children tile their parent: by the engine's own vertex recursion, each child has its
    // right angle at the midpoint M of the parent's hypotenuse AB and keeps one 45° vertex and
    // the right angle R of the parent, so (M, R, B) and (M, A, R) cover (R, A, B) exactly.
    let close =
        |p: [f64; 2], q: [f64; 2]| (p[0] - q[0]).abs() < 1e-12 && (p[1] - q[1]).abs() < 1e-12;
    for e in 0..tree.len() as u32 {
        if tree.flag(e) != SPLIT {
            continue;
        }
        let [r, b, a] = geometry::vertices(tree, e); // right angle, clockwise, anticlockwise
        let m = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
        let [r0, cw0, ccw0] = geometry::vertices(tree, tree.child0(e));
        let [r1, cw1, ccw1] = geometry::vertices(tree, tree.child1(e));
        assert!(
            close(r0, m) && close(cw0, r) && close(ccw0, b),
            "child 0 of {e}"
        );
        assert!(
            close(r1, m) && close(cw1, a) && close(ccw1, r),
            "child 1 of {e}"
        );
    }
    // Symmetry among in-sample triangles.
    for (&t, ns) in &g.neighbours {
        for &u in ns {
            if tree.flag(u) == IN_SAMPLE {
                assert!(g.neighbours[&u].contains(&t));
            }
        }
    }
}

const GRIDS: [(u32, u32); 6] = [(1, 1), (5, 5), (6, 10), (7, 3), (16, 16), (2, 9)];

/// Takes a leaf out of `leaves` to split: with probability `chain` one of the two newest (driving
/// the tree deep), otherwise a uniformly chosen one.
fn take_leaf(leaves: &mut Vec<u32>, rng: &mut ChaCha8Rng, chain: f64) -> u32 {
    let pos = if rng.random::<f64>() < chain {
        leaves.len() - 1 - rng.random_range(0..2.min(leaves.len()))
    } else {
        rng.random_range(0..leaves.len())
    };
    leaves.swap_remove(pos)
}

/// Random splits (`take_leaf`), checking the whole sample every `every` splits and at the end.
fn run_case(grid: (u32, u32), seed: u64, splits: usize, chain: f64, every: usize) -> u32 {
    let mut sample = Sample::new(grid.0, grid.1).unwrap();
    check_against_geometry(&mut sample);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut leaves = sample.tree().leaves().unwrap();
    for s in 0..splits {
        let t = take_leaf(&mut leaves, &mut rng, chain);
        let parent_c = sample.tree().coordination_of(t);
        // The paper's affected-triangle routine (its own ancestor walk) and the one the split
        // runs (the shared ancestor chain) agree; geometry checks the result below.
        let paper_affected = sample.affected_triangle(t).unwrap();
        let listed = sample.affected_elements(t).unwrap();
        assert_eq!(listed, paper_affected.into_iter().collect::<Vec<_>>());
        let split = sample.split(t).unwrap();
        let ((a, b), affected) = (split.children, split.affected);
        assert_eq!(affected, paper_affected);
        let tree = sample.tree();
        assert_eq!(tree.flag(t), SPLIT);
        // Children never exceed the parent's co-ordination, and both equal it only at 3
        // (paper, "Adjacency and co-ordination number").
        let (ca, cb) = (tree.coordination_of(a), tree.coordination_of(b));
        assert!(
            ca <= parent_c && cb <= parent_c,
            "children {ca}, {cb} of a parent with {parent_c}"
        );
        assert!(
            !(ca == parent_c && cb == parent_c) || parent_c == 3,
            "both children equal {parent_c}"
        );
        leaves.push(a);
        leaves.push(b);
        if (s + 1) % every == 0 {
            check_against_geometry(&mut sample);
        }
    }
    check_against_geometry(&mut sample);
    leaves
        .iter()
        .map(|&t| sample.tree().depth(t))
        .max()
        .unwrap()
}

#[test]
fn initial_grids_have_coordination_three_and_the_papers_z() {
    let t = _core::plane::derive_grid(5, 5).unwrap();
    assert!(t
        .leaves()
        .unwrap()
        .iter()
        .all(|&l| t.coordination_of(l) == 0)); // not the tree's job
    assert_eq!(
        (t.n_in_sample(), t.outside(), t.len()),
        (50, 28, 2 * (50 + 28) - 1)
    );
    assert!((t.master_height() - 3.2).abs() < 1e-15);
    for (i, j) in GRIDS.iter().copied().chain([(1, 4096), (4096, 3), (13, 1)]) {
        let mut s = Sample::new(i, j).unwrap();
        let t = s.tree();
        assert_eq!(t.n_in_sample(), 2 * u64::from(i) * u64::from(j));
        assert_eq!(t.len() as u64, t.elements_for(t.n_in_sample()).unwrap());
        assert!(t
            .leaves()
            .unwrap()
            .iter()
            .all(|&l| t.coordination_of(l) == 3));
        if i * j <= 256 {
            check_against_geometry(&mut s);
        }
    }
}

#[test]
fn elements_follow_n_of_k_after_splits() {
    let mut s = Sample::new(6, 10).unwrap();
    for _ in 0..500 {
        let l = *s.tree().leaves().unwrap().last().unwrap();
        s.split(l).unwrap();
        let t = s.tree();
        assert_eq!(t.len() as u64, t.elements_for(t.n_in_sample()).unwrap());
    }
}

#[test]
fn deep_chains_beyond_64_digits() {
    for &grid in &GRIDS {
        let depth = run_case(grid, 7, 180, 1.0, 1);
        assert!(depth > 100, "{grid:?} reached only {depth} digits");
    }
}

#[test]
fn splitting_a_non_leaf_is_an_error() {
    let mut s = Sample::new(5, 5).unwrap();
    assert!(s.split(0).is_err());
    assert!(s.split(10_000).is_err());
    let l = s.tree().leaves().unwrap()[0];
    s.split(l).unwrap();
    assert!(s.split(l).is_err());
    let boundary = (0..s.tree().len() as u32)
        .find(|&e| s.tree().flag(e) == BOUNDARY)
        .unwrap();
    assert!(s.split(boundary).is_err());
}

/// 1,500 random cases, drawn from proptest's deterministic generator so that a failure in CI
/// replays anywhere (the seed of each case is printed with it).
#[test]
fn random_splits_agree_with_geometry() {
    let config = ProptestConfig {
        cases: 1500,
        failure_persistence: None,
        ..ProptestConfig::default()
    };
    let mut runner =
        TestRunner::new_with_rng(config, TestRng::deterministic_rng(RngAlgorithm::ChaCha));
    let cases = (0..GRIDS.len(), any::<u64>(), 0usize..120, 0.0f64..1.0);
    runner
        .run(&cases, |(g, seed, splits, chain)| {
            let grid = GRIDS[g];
            let every = if grid.0 * grid.1 > 50 { 40 } else { 1 };
            run_case(grid, seed, splits, chain, every);
            Ok(())
        })
        .unwrap();
}

#[test]
fn long_random_runs_agree_with_geometry() {
    for (n, &grid) in GRIDS.iter().enumerate() {
        run_case(grid, 1000 + n as u64, 3000, 0.3, 500);
    }
}

#[path = "../benches/common/pointers.rs"]
mod pointers;

/// The neighbour-pointer yardstick of the benches (`benches/common/pointers.rs`) counts what
/// the engine counts: the same split sequence on both, every element's co-ordination equal
/// after every split's neighbourhood and, in full, every 500 splits; geometry checks the
/// engine's at the end. Uniform and strongly graded (newest-leaf) sequences.
#[test]
fn the_pointer_yardstick_counts_what_the_engine_counts() {
    for (n, &grid) in GRIDS.iter().enumerate() {
        for chain in [0.0, 0.6] {
            let mut sample = Sample::new(grid.0, grid.1).unwrap();
            let mut yard = pointers::Pointers::new(sample.tree());
            let mut rng = ChaCha8Rng::seed_from_u64(77 + n as u64);
            let mut leaves = sample.tree().leaves().unwrap();
            for s in 0..6000 {
                let t = take_leaf(&mut leaves, &mut rng, chain);
                let split = sample.split(t).unwrap();
                assert_eq!(yard.split(t), split.children);
                let tree = sample.tree();
                let (a, b) = split.children;
                for e in [a, b].into_iter().chain(split.affected) {
                    assert_eq!(yard.coordination[e as usize], tree.coordination_of(e));
                }
                leaves.extend([a, b]);
                if s % 500 == 0 {
                    assert_eq!(yard.coordination, tree.coordination().unwrap(), "{grid:?}");
                }
            }
            assert_eq!(yard.coordination, sample.tree().coordination().unwrap());
            // and built afresh from the final tree, the pointers give the same numbers
            let fresh = pointers::Pointers::new(sample.tree());
            assert_eq!(fresh.coordination, yard.coordination);
            check_against_geometry(&mut sample);
        }
    }
}

/// The hypotenuse hints that splits keep (and that find the affected triangle) resolve, for
/// every in-sample leaf, to the exact hint a fresh rebuild of the same tree computes by its
/// walk, and give the paper's affected-triangle routine's answer; walls and wrap-around
/// boundaries, uniform and strongly graded split sequences.
#[test]
fn hypotenuse_hints_stay_current_after_random_splits() {
    use _core::search::{affected_by_hint, affected_triangle, Ancestors};
    use _core::tree::Scene;
    use _core::wrap::Boundary;
    for boundary in [Boundary::Walls, Boundary::Periodic] {
        for (n, &grid) in GRIDS.iter().enumerate() {
            for chain in [0.0, 0.7] {
                let mut sample = Sample::with_boundary(grid.0, grid.1, boundary).unwrap();
                let mut rng = ChaCha8Rng::seed_from_u64(500 + n as u64);
                let mut leaves = sample.tree().leaves().unwrap();
                let (mut walk, mut digits) = (Ancestors::default(), Vec::new());
                for s in 1..=3000 {
                    let t = take_leaf(&mut leaves, &mut rng, chain);
                    let (a, b) = sample.split(t).unwrap().children;
                    leaves.extend([a, b]);
                    if s % 600 != 0 {
                        continue;
                    }
                    let tree = sample.tree();
                    let splits: Vec<u32> = {
                        let mut v = vec![0; tree.n_splits()];
                        tree.split_sequence_into(0, &mut v);
                        v
                    };
                    let fresh = Sample::from_split_sequence(
                        &Scene::grid(grid.0, grid.1),
                        &splits,
                        boundary,
                        true,
                    )
                    .unwrap();
                    for &t in &leaves {
                        walk.start(tree, t);
                        let (resolved, affected) = affected_by_hint(tree, &mut walk);
                        assert_eq!(resolved, fresh.tree().hyp_hint(t), "hint of {t}, {grid:?}");
                        assert_eq!(affected, affected_triangle(tree, t, &mut digits), "{t}");
                    }
                }
            }
        }
    }
}

/// A load's replay of the split sequence gives the records the splits made, and its walk,
/// shared out over the threads by subtrees, stores exactly what one serial walk down the
/// whole tree finds (every element's co-ordination and hypotenuse hint), and what the splits
/// kept: on trees large enough to be shared out (2·10^5 triangles, uniform and
/// graded), walls and wrap-around boundaries.
#[test]
fn a_parallel_load_equals_the_serial_walk_and_the_splits() {
    use _core::search::Contacts;
    use _core::tree::Scene;
    use _core::wrap::Boundary;
    for boundary in [Boundary::Walls, Boundary::Periodic] {
        for (seed, chain) in [(1u64, 0.0), (2, 0.8)] {
            let mut sample = Sample::with_boundary(5, 5, boundary).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut leaves = sample.tree().leaves().unwrap();
            while leaves.len() < 200_000 {
                let t = take_leaf(&mut leaves, &mut rng, chain);
                let (a, b) = sample.split(t).unwrap().children;
                leaves.extend([a, b]);
            }
            let tree = sample.tree();
            assert!(tree.len() >= _core::split::PARALLEL_FILL_ELEMENTS); // (shared out)
            let mut splits = vec![0; tree.n_splits()];
            tree.split_sequence_into(0, &mut splits);
            let loaded =
                Sample::from_split_sequence(&Scene::grid(5, 5), &splits, boundary, true).unwrap();
            // the replay's records are the splits' (P, C0, F, the size order, the material)
            let (a, b) = (loaded.tree(), tree);
            let whole = |t: &Tree| (t.len(), t.n_in_sample(), t.max_size_order());
            assert_eq!(whole(a), whole(b));
            for e in 0..b.len() as u32 {
                let record = |t: &Tree| {
                    (
                        t.parent(e),
                        t.child0(e),
                        t.flag(e),
                        t.size_order(e),
                        t.material(e),
                    )
                };
                assert_eq!(record(a), record(b), "record of {e}");
            }
            assert_eq!(
                loaded.tree().coordination().unwrap(),
                tree.coordination().unwrap()
            );
            let max = *tree.coordination().unwrap().iter().max().unwrap();
            assert!(loaded.tree().max_coordination() >= max);
            let mut walk = match boundary {
                Boundary::Walls => Contacts::default(),
                Boundary::Periodic => Contacts::inside(),
            };
            let mut block = Vec::new();
            let mut seen = 0;
            loop {
                block.clear();
                let more = walk.next_block(tree, &mut block, 4096);
                for &(e, _, hint) in &block {
                    assert_eq!(loaded.tree().hyp_hint(e), hint, "hint of {e}");
                    seen += 1;
                }
                if !more {
                    break;
                }
            }
            let expected = (1..tree.len() as u32)
                .filter(|&e| matches!(tree.flag(e), SPLIT | IN_SAMPLE))
                .count();
            assert_eq!(seen, expected);
        }
    }
}
