//! Independent geometric check of the wrap-around boundary and of voids: every contact is
//! recomputed from exact vertex coordinates on the torus (edges on `x = W` moved onto `x = 0`,
//! `y = H` onto `y = 0`, then edges sharing a positive length on one line touch) or, with
//! walls, in the plane with BOUNDARY triangles and the base and left sides, voids touching
//! nothing, and compared with the co-ordination numbers the engine stores, the neighbour lists
//! its search returns and the triangle a split says it affected. The vertices are derived from
//! the binary strings by midpoint splitting, sharing no code with the engine's walks.

use std::collections::HashMap;

use _core::compression::Stop;
use _core::engine::{Config, Engine};
use _core::split::Sample;
use _core::tree::{Scene, Tree, BOUNDARY, DISCARDED, IN_SAMPLE, SPLIT};
use _core::wrap::Boundary;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Exact coordinates in units of h / 2^UNIT_BITS (h: the master's equal side).
const UNIT_BITS: u32 = 110;
type Pt = (i128, i128);
/// (direction, offset) of a lattice line → (start, end, leaf) of the edges on it.
type Lines = HashMap<(u8, i128), Vec<(i128, i128, u32)>>;

/// Vertices (R, A, B counter-clockwise) from a binary string: the master is R = (0, 0),
/// A = (h, 0), B = (0, h); digit 0 gives (M; B, R), digit 1 gives (M; R, A), M the midpoint of
/// AB.
fn vertices_from_string(s: &[u8]) -> [Pt; 3] {
    let h: i128 = 1 << UNIT_BITS;
    let (mut r, mut a, mut b) = ((0, 0), (h, 0), (0, h));
    for &d in &s[1..] {
        assert!((a.0 + b.0) % 2 == 0 && (a.1 + b.1) % 2 == 0, "too deep");
        let m = ((a.0 + b.0) / 2, (a.1 + b.1) / 2);
        (r, a, b) = if d == 0 { (m, b, r) } else { (m, r, a) };
    }
    [r, a, b]
}

/// The base or left side, in a list of contacts.
const SIDE: u32 = u32::MAX;

/// For each in-sample leaf, its contacts on the torus: one entry per (edge of the leaf, edge
/// of another leaf) sharing a positive length, sorted; or with `periodic` false the paper's
/// walls: BOUNDARY leaves touch too,
/// an edge on the base or left side is one contact ([`SIDE`]), and nothing wraps.
fn contacts_of(tree: &Tree, periodic: bool) -> HashMap<u32, Vec<u32>> {
    let (i, j) = tree.grid();
    let unit = 1i128 << (UNIT_BITS - tree.n());
    let (w, h) = (i128::from(i) * unit, i128::from(j) * unit);
    let mut lines = Lines::new();
    let mut contacts: HashMap<u32, Vec<u32>> = HashMap::new();
    for e in 0..tree.len() as u32 {
        let touching = tree.flag(e) == IN_SAMPLE || (!periodic && tree.flag(e) == BOUNDARY);
        if !touching {
            continue;
        }
        let (w, h) = if periodic { (w, h) } else { (-1, -1) };
        let v = vertices_from_string(&tree.binary_string(e));
        for k in 0..3 {
            let (p, q) = (v[k], v[(k + 1) % 3]);
            let (line, lo, hi) = if p.1 == q.1 {
                (
                    (0, if p.1 == h { 0 } else { p.1 }),
                    p.0.min(q.0),
                    p.0.max(q.0),
                )
            } else if p.0 == q.0 {
                (
                    (1, if p.0 == w { 0 } else { p.0 }),
                    p.1.min(q.1),
                    p.1.max(q.1),
                )
            } else if p.0 - p.1 == q.0 - q.1 {
                ((2, p.0 - p.1), p.0.min(q.0), p.0.max(q.0))
            } else {
                assert_eq!(p.0 + p.1, q.0 + q.1, "edge in no lattice direction");
                ((3, p.0 + p.1), p.0.min(q.0), p.0.max(q.0))
            };
            if !periodic && line.0 < 2 && line.1 == 0 && tree.flag(e) == IN_SAMPLE {
                contacts.entry(e).or_default().push(SIDE);
            }
            lines.entry(line).or_default().push((lo, hi, e));
        }
    }
    for (_, mut edges) in lines {
        edges.sort();
        for (x, &(lo, hi, e)) in edges.iter().enumerate() {
            assert!(lo < hi);
            for &(lo2, _, e2) in &edges[x + 1..] {
                if lo2 >= hi {
                    break;
                }
                assert_ne!(e, e2, "a triangle touching itself");
                for (u, v) in [(e, e2), (e2, e)] {
                    if tree.flag(u) == IN_SAMPLE {
                        contacts.entry(u).or_default().push(v);
                    }
                }
            }
        }
    }
    for v in contacts.values_mut() {
        v.sort_unstable();
    }
    contacts
}

/// Stored co-ordination, the search's neighbour lists and co-ordination, all against the
/// torus geometry, for every in-sample leaf; `neighbours` and `coordination` read the engine.
fn check(
    tree: &Tree,
    periodic: bool,
    neighbours: &mut dyn FnMut(u32) -> (Vec<u32>, bool),
    stored: &dyn Fn(u32) -> u32,
) {
    let geo = contacts_of(tree, periodic);
    let voids = tree.voids();
    for &(_, v) in voids {
        assert_eq!(tree.flag(v), DISCARDED, "void {v} split or in the sample");
        assert_eq!(stored(v), 0, "void {v} has a co-ordination");
    }
    for t in tree.leaves().unwrap() {
        let expected = geo.get(&t).cloned().unwrap_or_default();
        assert!(
            !voids.is_empty() || expected.len() >= 3,
            "{t} has fewer than 3 contacts"
        );
        assert_eq!(
            stored(t) as usize,
            expected.len(),
            "stored co-ordination of {t} (string {:?})",
            tree.binary_string(t)
        );
        let (mut found, side) = neighbours(t);
        assert!(!(periodic && side), "a side counted on a torus");
        if side {
            found.push(SIDE);
        }
        found.sort_unstable();
        assert_eq!(found, expected, "neighbours of {t}");
    }
}

fn check_sample(sample: &mut Sample) {
    let tree = sample.tree().clone();
    let stored = |t| tree.coordination_of(t);
    let periodic = sample.boundary() == Boundary::Periodic;
    check(
        &tree,
        periodic,
        &mut |t| sample.neighbours(t).unwrap(),
        &stored,
    );
    // the search's co-ordination (not the stored one) agrees too
    for t in tree.leaves().unwrap().into_iter().step_by(7) {
        assert_eq!(sample.search_coordination(t).unwrap(), stored(t));
    }
}

const GRIDS: [(u32, u32); 9] = [
    (1, 1),
    (1, 2),
    (3, 1),
    (2, 2),
    (5, 5),
    (6, 10),
    (7, 3),
    (2, 9),
    (16, 16),
];

/// Random splits on a torus (with probability `chain` one of the newest leaves, driving the
/// tree deep), each split's affected triangle checked against the paper's routine and, by the
/// next check, geometry; the whole sample checked every `every` splits.
fn run_case(grid: (u32, u32), seed: u64, splits: usize, chain: f64, every: usize) {
    run_scene(grid, &[], Boundary::Periodic, seed, splits, chain, every);
}

fn run_scene(
    grid: (u32, u32),
    voids: &[u32],
    boundary: Boundary,
    seed: u64,
    splits: usize,
    chain: f64,
    every: usize,
) {
    let mut sample = Sample::with_scene(grid.0, grid.1, voids, boundary).unwrap();
    assert_eq!(sample.boundary(), boundary);
    let periodic = boundary == Boundary::Periodic;
    check_sample(&mut sample);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut leaves = sample.tree().leaves().unwrap();
    for s in 0..splits {
        let pos = if rng.random::<f64>() < chain {
            leaves.len() - 1 - rng.random_range(0..2.min(leaves.len()))
        } else {
            rng.random_range(0..leaves.len())
        };
        let t = leaves.swap_remove(pos);
        let before = contacts_of(sample.tree(), periodic);
        let paper_affected = sample.affected_triangle(t).unwrap();
        let split = sample.split(t).unwrap();
        assert_eq!(split.affected, paper_affected);
        let tree = sample.tree();
        assert_eq!(tree.flag(t), SPLIT);
        // A split changes at most one other triangle's co-ordination, by one, and that one is
        // the affected triangle (checked here against geometry before and after).
        let after = contacts_of(tree, periodic);
        for (&u, was) in &before {
            if u == t {
                continue;
            }
            let now = after[&u].len();
            let rise = if Some(u) == split.affected { 1 } else { 0 };
            assert_eq!(now, was.len() + rise, "contacts of {u} after {t} split");
        }
        leaves.push(split.children.0);
        leaves.push(split.children.1);
        if (s + 1) % every == 0 {
            check_sample(&mut sample);
        }
    }
    check_sample(&mut sample);
}

#[test]
fn initial_tori_have_three_contacts_each() {
    for (i, j) in GRIDS.iter().copied().chain([(1, 64), (40, 1), (13, 7)]) {
        let mut s = Sample::with_boundary(i, j, Boundary::Periodic).unwrap();
        let t = s.tree();
        assert!(t
            .leaves()
            .unwrap()
            .iter()
            .all(|&l| t.coordination_of(l) == 3));
        check_sample(&mut s);
    }
}

#[test]
fn random_splits_agree_with_torus_geometry() {
    let mut seed = 0;
    for &grid in &GRIDS {
        for chain in [0.0, 0.5, 0.95] {
            let every = if grid.0 * grid.1 > 30 { 50 } else { 10 };
            let splits = if grid.0 * grid.1 > 100 { 400 } else { 250 };
            run_case(grid, seed, splits, chain, every);
            seed += 1;
        }
    }
}

#[test]
fn deep_chains_on_a_torus() {
    for &grid in &GRIDS[..5] {
        run_case(grid, 77, 160, 1.0, 20);
    }
}

/// Compressions on a torus in every formulation end with every number right.
#[test]
fn compressions_agree_with_torus_geometry() {
    let modes = [
        ("paper", "paper", "increments"),
        ("classes", "paper", "increments"),
        ("paper", "quenched", "continuous"),
    ];
    for (k, (sampler, strength, stepping)) in modes.into_iter().enumerate() {
        for grid in [(5i64, 5i64), (1, 1), (3, 7)] {
            let mut e = Engine::new(&Config {
                grid,
                seed: k as i128,
                sampler: sampler.into(),
                strength: strength.into(),
                stepping: Some(stepping.into()),
                boundary: "periodic".into(),
                ..Config::default()
            })
            .unwrap();
            e.compress_until(&Stop::new(Some(3000), None, None, None).unwrap(), u64::MAX)
                .unwrap();
            let tree = e.tree().clone();
            check(&tree, true, &mut |t| e.neighbours(t).unwrap(), &|t| {
                tree.coordination_of(t)
            });
        }
    }
}

/// The same splits on walls and on a torus give the same tree, and their co-ordination
/// differs exactly where a triangle touches a side.
#[test]
fn walls_and_torus_share_the_tree() {
    let mut walls = Sample::new(5, 5).unwrap();
    let mut torus = Sample::with_boundary(5, 5, Boundary::Periodic).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..2000 {
        let leaves = walls.tree().leaves().unwrap();
        let t = leaves[rng.random_range(0..leaves.len())];
        walls.split(t).unwrap();
        torus.split(t).unwrap();
    }
    let (a, b) = (walls.tree(), torus.tree());
    assert_eq!(a.parents().unwrap(), b.parents().unwrap());
    let differ = a
        .leaves()
        .unwrap()
        .into_iter()
        .filter(|&t| a.coordination_of(t) != b.coordination_of(t))
        .count();
    assert!(differ > 0, "no triangle on a side changed");
    let replayed =
        Sample::from_split_sequence(&Scene::grid(5, 5), &splits_of(b), Boundary::Periodic, true)
            .unwrap();
    assert_eq!(
        replayed.tree().coordination().unwrap(),
        b.coordination().unwrap(),
        "the fill on restore equals the splits' updates"
    );
}

fn splits_of(tree: &Tree) -> Vec<u32> {
    let mut out = vec![0; tree.n_splits()];
    tree.split_sequence_into(0, &mut out);
    out
}

/// Voids (a tenth of the initial triangles, and all but one) on walls and on tori: they never
/// split, touch nothing and have no co-ordination, and every other number agrees with geometry.
#[test]
fn voids_touch_nothing() {
    for (k, &grid) in [(5u32, 5u32), (1, 1), (3, 2), (6, 10)].iter().enumerate() {
        let n = 2 * grid.0 * grid.1;
        let mut rng = ChaCha8Rng::seed_from_u64(k as u64);
        let tenth: Vec<u32> = (0..n).filter(|_| rng.random::<f64>() < 0.1).collect();
        let all_but_one: Vec<u32> = (1..n).collect();
        for voids in [tenth, all_but_one] {
            for boundary in [Boundary::Walls, Boundary::Periodic] {
                run_scene(grid, &voids, boundary, k as u64, 300, 0.3, 25);
            }
        }
    }
    assert!(Sample::with_scene(2, 2, &[0, 1, 2, 3, 4, 5, 6, 7], Boundary::Walls).is_err());
    assert!(Sample::with_scene(2, 2, &[3, 1], Boundary::Walls).is_err());
    assert!(Sample::with_scene(2, 2, &[8], Boundary::Walls).is_err());
}

/// A compression with voids never breaks one, and every number stays right.
#[test]
fn compressions_with_voids() {
    for boundary in ["walls", "periodic"] {
        let voids: Vec<i64> = (0..50).step_by(10).collect();
        let mut e = Engine::new(&Config {
            boundary: boundary.into(),
            voids: voids.clone(),
            ..Config::default()
        })
        .unwrap();
        assert_eq!(e.tree().n_in_sample(), 45);
        e.compress_until(&Stop::new(Some(5000), None, None, None).unwrap(), u64::MAX)
            .unwrap();
        let tree = e.tree().clone();
        assert_eq!(tree.voids().len(), voids.len());
        assert_eq!(
            tree.len() as u64,
            tree.elements_for(tree.n_in_sample()).unwrap()
        );
        let periodic = boundary == "periodic";
        check(&tree, periodic, &mut |t| e.neighbours(t).unwrap(), &|t| {
            tree.coordination_of(t)
        });
    }
}

/// With a = 0 nothing reads co-ordination, so the engine keeps none and its splits skip the
/// search; asked for, the numbers are computed by one walk and equal those a tracking sample
/// keeps for the same splits, on walls and tori, with and without voids.
#[test]
fn a_zero_keeps_no_coordination_but_computes_it_when_asked() {
    for boundary in ["walls", "periodic"] {
        for voids in [vec![], vec![3i64, 17]] {
            for sampler in ["paper", "classes"] {
                let mut e = Engine::new(&Config {
                    a: 0.0,
                    boundary: boundary.into(),
                    voids: voids.clone(),
                    sampler: sampler.into(),
                    ..Config::default()
                })
                .unwrap();
                assert!(!e.sample().tracking());
                e.compress_until(&Stop::new(Some(4000), None, None, None).unwrap(), u64::MAX)
                    .unwrap();
                let tree = e.tree();
                assert!(tree
                    .leaves()
                    .unwrap()
                    .iter()
                    .all(|&t| tree.coordination_of(t) == 0));
                let positions: Vec<u32> = voids.iter().map(|&v| v as u32).collect();
                let b = Boundary::parse(boundary).unwrap();
                let mut kept = Sample::from_split_sequence(
                    &Scene {
                        voids: &positions,
                        ..Scene::grid(5, 5)
                    },
                    &splits_of(tree),
                    b,
                    true,
                )
                .unwrap();
                let asked = e.sample().coordination().unwrap();
                assert_eq!(
                    asked,
                    kept.tree().coordination().unwrap(),
                    "{boundary} {sampler}"
                );
                check_sample(&mut kept);
            }
        }
    }
    let e = Engine::new(&Config::default()).unwrap();
    assert!(e.sample().tracking(), "a = 4 keeps its numbers");
}

/// Per-triangle materials: co-ordination is kept exactly when some material has a ≠ 0.
#[test]
fn materials_keep_coordination_when_some_a_is_not_zero() {
    let per = |a_odd: f64| Config {
        materials: vec![[5.0, 0.0, 1.0], [10.0, a_odd, 1.0]],
        material_map: (0..50).map(|p| (p % 2) as u8).collect(),
        ..Config::default()
    };
    let none = Engine::new(&per(0.0)).unwrap();
    assert!(!none.sample().tracking() && none.materials().len() == 2);
    let mixed = Engine::new(&per(4.0)).unwrap();
    assert!(mixed.sample().tracking());
}
