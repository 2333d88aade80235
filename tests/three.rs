//! The model in three dimensions against exact geometry: every co-ordination number the engine
//! keeps (and finds again by the tree) is compared with a brute force over all leaf pairs on
//! exact integer coordinates (coplanar faces with opposite normals whose triangles overlap in
//! positive area; a face on a side of the block counts one with walls, or meets the faces on
//! the opposite side, translated, when periodic). The vertices are derived here from the binary
//! strings by the bisection rule as the issue states it, sharing no code with the engine.

use std::collections::HashMap;

use _core::kuhn::{self, Across, OUT};
use _core::split::Sample;
use _core::tree::{Scene, Tree, BOUNDARY, DISCARDED, IN_SAMPLE};
use _core::wrap::Boundary;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Exact coordinates in units of 2^-BITS cube sides.
const BITS: u32 = 40;
type P3 = [i128; 3];
/// A plane: reduced normal and offset.
type Plane = (P3, i128);

/// The master `[0, L e1, L(e1+e2), L(1,1,1)]` (L = 2^n ≥ i + j + k), the block at
/// `(j + k, k, 0)` in it, moved to the origin; digit 0 replaces x_k by the midpoint z of
/// x0–xk, digit 1 is `[x1..xk, z, x(k+1)..]`, tag k → k − 1 (3 after 1), the master's tag 3.
fn vertices_from_string(s: &[u8], grid: (u32, u32, u32)) -> [P3; 4] {
    let (i, j, k) = (grid.0 as i128, grid.1 as i128, grid.2 as i128);
    let mut n = 0;
    while (1i128 << n) < i + j + k {
        n += 1;
    }
    let l: i128 = 1 << (n + BITS);
    let u: i128 = 1 << BITS;
    let o = [(j + k) * u, k * u, 0];
    let mut v = [[0, 0, 0], [l, 0, 0], [l, l, 0], [l, l, l]]
        .map(|p: P3| [p[0] - o[0], p[1] - o[1], p[2] - o[2]]);
    let mut tag = 3;
    for &d in &s[1..] {
        let z = [0, 1, 2].map(|a| {
            assert_eq!((v[0][a] + v[tag][a]) % 2, 0, "units too coarse");
            (v[0][a] + v[tag][a]) / 2
        });
        if d == 0 {
            v[tag] = z;
        } else {
            let old = v;
            v[..tag].copy_from_slice(&old[1..=tag]);
            v[tag] = z;
        }
        tag = if tag == 1 { 3 } else { tag - 1 };
    }
    v
}

fn sub(a: P3, b: P3) -> P3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: P3, b: P3) -> P3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn dot(a: P3, b: P3) -> i128 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn gcd(a: i128, b: i128) -> i128 {
    if b == 0 {
        a.abs()
    } else {
        gcd(b, a % b)
    }
}

/// The outward normal of face `f` (opposite vertex f), reduced, and the face's triangle.
fn face(v: &[P3; 4], f: usize) -> (P3, [P3; 3]) {
    let o: Vec<usize> = (0..4).filter(|&q| q != f).collect();
    let tri = [v[o[0]], v[o[1]], v[o[2]]];
    let mut n = cross(sub(tri[1], tri[0]), sub(tri[2], tri[0]));
    if dot(n, sub(v[f], tri[0])) > 0 {
        n = n.map(|x| -x);
    }
    let g = gcd(gcd(n[0], n[1]), n[2]);
    (n.map(|x| x / g), tri)
}

/// Two coplanar triangles (normal `n`) overlap in positive area: no separating edge normal
/// after projection along the normal's largest component.
fn overlap(n: P3, a: &[P3; 3], b: &[P3; 3]) -> bool {
    let ax = (0..3).max_by_key(|&q| n[q].abs()).unwrap();
    let pr = |p: P3| (p[(ax + 1) % 3], p[(ax + 2) % 3]);
    let (a, b) = (a.map(pr), b.map(pr));
    let separated = |t: &[(i128, i128); 3]| {
        (0..3).any(|e| {
            let (p, q) = (t[e], t[(e + 1) % 3]);
            let axis = (-(q.1 - p.1), q.0 - p.0);
            let proj = |s: &[(i128, i128); 3]| {
                let vals = s.map(|x| x.0 * axis.0 + x.1 * axis.1);
                (*vals.iter().min().unwrap(), *vals.iter().max().unwrap())
            };
            let ((al, ah), (bl, bh)) = (proj(&a), proj(&b));
            ah <= bl || bh <= al
        })
    };
    !separated(&a) && !separated(&b)
}

/// Co-ordination of every in-sample leaf by brute force on exact geometry (per contact).
fn brute_force(tree: &Tree, grid: (u32, u32, u32), periodic: bool) -> HashMap<u32, u32> {
    let dims = [grid.0, grid.1, grid.2].map(|d| i128::from(d) << BITS);
    let leaves: Vec<u32> = (0..tree.len() as u32)
        .filter(|&t| tree.flag(t) == IN_SAMPLE)
        .collect();
    // faces by plane (normal, offset)
    let mut planes: HashMap<Plane, Vec<(u32, [P3; 3])>> = HashMap::new();
    let mut all = Vec::new();
    for &t in &leaves {
        let v = vertices_from_string(&tree.binary_string(t), grid);
        for f in 0..4 {
            let (n, tri) = face(&v, f);
            planes
                .entry((n, dot(n, tri[0])))
                .or_default()
                .push((t, tri));
            all.push((t, n, tri));
        }
    }
    let mut out: HashMap<u32, u32> = leaves.iter().map(|&t| (t, 0)).collect();
    for (t, n, tri) in all {
        let opposite = n.map(|x| -x);
        let meet = |tri: &[P3; 3]| -> u32 {
            planes
                .get(&(opposite, dot(opposite, tri[0])))
                .map_or(0, |list| {
                    list.iter()
                        .filter(|(u, other)| *u != t && overlap(n, tri, other))
                        .count() as u32
                })
        };
        let mut c = meet(&tri);
        for a in 0..3 {
            let low = tri.iter().all(|p| p[a] == 0);
            let high = tri.iter().all(|p| p[a] == dims[a]);
            if !(low || high) {
                continue;
            }
            if periodic {
                let shift = if low { dims[a] } else { -dims[a] };
                c += meet(&tri.map(|p| {
                    let mut q = p;
                    q[a] += shift;
                    q
                }));
            } else {
                c += 1;
            }
        }
        *out.get_mut(&t).unwrap() += c;
    }
    out
}

fn new_sample(grid: (u32, u32, u32), periodic: bool) -> Sample {
    let scene = Scene {
        grid: (grid.0, grid.1),
        layers: grid.2,
        voids: &[],
        materials: &[],
    };
    let boundary = if periodic {
        Boundary::Periodic
    } else {
        Boundary::Walls
    };
    Sample::build(&scene, boundary, true).unwrap()
}

/// Volumes of the in-sample leaves tile the block exactly (6V = |det| in exact integers).
fn check_volumes(tree: &Tree, grid: (u32, u32, u32)) {
    let mut six_v = 0i128;
    for t in 0..tree.len() as u32 {
        if tree.flag(t) == IN_SAMPLE {
            let v = vertices_from_string(&tree.binary_string(t), grid);
            let det = dot(sub(v[1], v[0]), cross(sub(v[2], v[0]), sub(v[3], v[0])));
            assert!(det != 0);
            assert_eq!(
                det.abs() % (1 << (2 * BITS)),
                0,
                "strings too deep for the units"
            );
            six_v += det.abs() >> (2 * BITS);
        }
    }
    let cells = i128::from(grid.0 * grid.1 * grid.2);
    assert_eq!(six_v, (6 * cells) << BITS, "volumes do not tile the block");
}

/// Every face's neighbour of the same level found by the tree meets it vertex to vertex
/// under the stored correspondence (translated across a periodic side): the label tables
/// re-derived from exact geometry.
fn check_faces(sample: &Sample, grid: (u32, u32, u32)) {
    let tree = sample.tree();
    let mut solid = sample.solid().unwrap().clone();
    let dims = [grid.0, grid.1, grid.2].map(|d| i128::from(d) << BITS);
    for t in 0..tree.len() as u32 {
        if tree.flag(t) != IN_SAMPLE {
            continue;
        }
        let v = vertices_from_string(&tree.binary_string(t), grid);
        for f in 0..4 {
            let a: Across = solid.across(tree, t, f);
            if a.e == OUT || tree.depth(a.e) != tree.depth(t) {
                continue;
            }
            let w = vertices_from_string(&tree.binary_string(a.e), grid);
            let delta = sub(w[a.image((f + 1) % 4)], v[(f + 1) % 4]);
            for q in (0..4).filter(|&q| q != f) {
                assert_eq!(sub(w[a.image(q)], v[q]), delta, "t {t} face {f}");
            }
            assert!(delta.iter().zip(dims).all(|(d, s)| *d == 0 || d.abs() == s));
            assert_ne!(
                sub(w[a.image(f)], delta),
                v[f],
                "the opposite vertices differ"
            );
        }
    }
}

#[test]
fn initial_grid_is_six_kuhn_tetrahedra_per_cube() {
    for grid in [(1, 1, 1), (2, 3, 1), (3, 2, 4), (5, 5, 5)] {
        let s = new_sample(grid, false);
        let tree = s.tree();
        let cells = u64::from(grid.0 * grid.1 * grid.2);
        assert_eq!(tree.n_in_sample(), 6 * cells);
        for t in tree.leaves().unwrap() {
            assert_eq!(tree.size_order(t), 0);
            let v = vertices_from_string(&tree.binary_string(t), grid);
            // a Kuhn tetrahedron of a unit cube: a path along three distinct axes
            let u = 1i128 << BITS;
            let mut axes = Vec::new();
            for q in 0..3 {
                let d = sub(v[q + 1], v[q]);
                let nz: Vec<usize> = (0..3).filter(|&a| d[a] != 0).collect();
                assert_eq!(nz.len(), 1, "{:?}", v);
                assert_eq!(d[nz[0]].abs(), u);
                axes.push(nz[0]);
            }
            axes.sort();
            assert_eq!(axes, vec![0, 1, 2]);
            // the engine's own vertices agree, exactly
            let mine = kuhn::vertices(tree, t);
            for q in 0..4 {
                for a in 0..3 {
                    assert_eq!(mine[q][a], v[q][a] as f64 / u as f64);
                }
            }
        }
        check_volumes(tree, grid);
        // outside leaves touching the block are BOUNDARY, the rest DISCARDED
        assert!((0..tree.len() as u32).any(|t| tree.flag(t) == BOUNDARY));
        assert!((0..tree.len() as u32)
            .all(|t| tree.flag(t) != DISCARDED || !tree.leaves().unwrap().contains(&t)));
    }
}

#[test]
fn initial_coordination_in_a_block() {
    // A 1x1x1 cube with walls: each Kuhn tetrahedron has two faces on the cube's sides and
    // two inside, each shared with one other tetrahedron: C = 4.
    let s = new_sample((1, 1, 1), false);
    for t in s.tree().leaves().unwrap() {
        assert_eq!(s.tree().coordination_of(t), 4);
    }
    for (grid, periodic) in [((3, 2, 2), false), ((3, 2, 2), true), ((1, 1, 1), true)] {
        let s = new_sample(grid, periodic);
        let bf = brute_force(s.tree(), grid, periodic);
        for (t, c) in bf {
            assert_eq!(s.tree().coordination_of(t), c, "{grid:?} {periodic} {t}");
            assert_eq!(c, 4);
        }
    }
}

/// 12,000 random splits over grids 1x1x1 to 4x4x4, walls and periodic: at checkpoints every
/// stored co-ordination equals the brute force, the tree's own recount and the load's walk;
/// volumes tile the block; faces meet vertex to vertex.
#[test]
fn random_splits_agree_with_geometry() {
    let grids = [
        (1, 1, 1),
        (2, 1, 1),
        (1, 2, 3),
        (2, 2, 2),
        (3, 2, 1),
        (4, 4, 4),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let mut total = 0;
    for (g, &grid) in grids.iter().enumerate() {
        for periodic in [false, true] {
            let mut s = new_sample(grid, periodic);
            let mut leaves = s.tree().leaves().unwrap();
            for step in 1..=1000 {
                // mostly the newest leaves, so that some grow deep strings
                let pos = if rng.random::<f64>() < 0.3 {
                    leaves.len() - 1 - rng.random_range(0..2.min(leaves.len()))
                } else {
                    rng.random_range(0..leaves.len())
                };
                let t = leaves.swap_remove(pos);
                let split = s.split(t).unwrap();
                leaves.push(split.children.0);
                leaves.push(split.children.1);
                total += 1;
                if step % 250 == 0 {
                    let tree = s.tree();
                    let bf = brute_force(tree, grid, periodic);
                    assert_eq!(bf.len() as u64, tree.n_in_sample());
                    for (&t, &c) in &bf {
                        assert_eq!(
                            tree.coordination_of(t),
                            c,
                            "grid {grid:?} periodic {periodic} step {step} leaf {t}"
                        );
                        assert!(c >= 4, "a tetrahedron has four faces, each touching");
                    }
                    // the counts are not all alike: deeper splits make crowded neighbours
                    assert!(bf.values().any(|&c| c > 5));
                    let mut again = s.clone();
                    for &t in bf.keys().take(50) {
                        assert_eq!(again.search_coordination(t).unwrap(), bf[&t]);
                    }
                    check_volumes(tree, grid);
                    check_faces(&s, grid);
                    // the load's walk (a sample rebuilt from its split sequence)
                    let mut seq = vec![0u32; tree.n_splits()];
                    tree.split_sequence_into(0, &mut seq);
                    let scene = Scene {
                        grid: (grid.0, grid.1),
                        layers: grid.2,
                        voids: &[],
                        materials: &[],
                    };
                    let boundary = s.boundary();
                    let loaded = Sample::from_split_sequence(&scene, &seq, boundary, true).unwrap();
                    assert_eq!(
                        loaded.tree().coordination().unwrap(),
                        tree.coordination().unwrap()
                    );
                    let untracked =
                        Sample::from_split_sequence(&scene, &seq, boundary, false).unwrap();
                    assert_eq!(
                        untracked.coordination().unwrap(),
                        tree.coordination().unwrap()
                    );
                }
            }
            let _ = g;
        }
    }
    assert!(total >= 10_000);
}

#[test]
fn affected_tetrahedra_are_those_whose_count_rises() {
    let grid = (2, 2, 1);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for periodic in [false, true] {
        let mut s = new_sample(grid, periodic);
        for _ in 0..400 {
            let leaves = s.tree().leaves().unwrap();
            let t = leaves[rng.random_range(0..leaves.len())];
            let before = s.tree().coordination().unwrap();
            let mut predicted = s.affected_elements(t).unwrap();
            assert!(
                s.affected_triangle(t).is_err(),
                "one element cannot say two"
            );
            let split = s.split(t).unwrap();
            let after = s.tree().coordination().unwrap();
            let mut risen: Vec<u32> = (0..before.len() as u32)
                .filter(|&e| e != t && after[e as usize] != before[e as usize])
                .collect();
            risen.sort();
            let mut raised: Vec<u32> = split.raised().map(|(e, _)| e).collect();
            raised.sort();
            for (e, rise) in split.raised() {
                assert_eq!(after[e as usize], before[e as usize] + rise);
            }
            assert_eq!(risen, raised);
            let mut expanded: Vec<u32> = split
                .raised()
                .flat_map(|(e, rise)| std::iter::repeat_n(e, rise as usize))
                .collect();
            expanded.sort();
            predicted.sort();
            assert_eq!(
                predicted, expanded,
                "affected_elements before the split of {t}"
            );
        }
    }
}

/// Voids: initial tetrahedra taken out (DISCARDED) count for no one, walls or periodic.
#[test]
fn voids_count_for_no_one() {
    let grid = (2, 2, 2);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for boundary in [Boundary::Walls, Boundary::Periodic] {
        let scene = Scene {
            grid: (2, 2),
            layers: 2,
            voids: &[0, 7, 20, 33],
            materials: &[],
        };
        let mut s = Sample::build(&scene, boundary, true).unwrap();
        assert_eq!(s.tree().n_in_sample(), 48 - 4);
        for step in 1..=600 {
            let leaves = s.tree().leaves().unwrap();
            s.split(leaves[rng.random_range(0..leaves.len())]).unwrap();
            if step % 200 == 0 {
                let bf = brute_force(s.tree(), grid, boundary == Boundary::Periodic);
                for (&t, &c) in &bf {
                    assert_eq!(s.tree().coordination_of(t), c);
                }
                assert!(
                    bf.values().any(|&c| c < 4),
                    "a face against a void counts nothing"
                );
            }
        }
    }
}

#[test]
fn bad_grids_are_refused_naming_grid() {
    for grid in [(0, 1, 1), (1, 0, 1), (1, 1, 0), (257, 1, 1)] {
        let scene = Scene {
            grid: (grid.0, grid.1),
            layers: grid.2.max(1),
            voids: &[],
            materials: &[],
        };
        let scene = if grid.2 == 0 {
            // layers = 0 is the plane: a zero layer count is refused by the engine's config
            continue;
        } else {
            scene
        };
        let err = Sample::build(&scene, Boundary::Walls, true).unwrap_err();
        assert!(err.to_string().contains("grid"), "{err}");
    }
}

/// A compression in every formulation, walls and periodic, keeps every co-ordination equal to
/// the brute force, eq. (1) with `C − 3`, and the record's splits per size order the tree's.
#[test]
fn compressions_in_every_formulation_agree_with_geometry() {
    use _core::compression::Stop;
    use _core::engine::{Config, Engine};
    let formulations = [
        ("paper", "paper", "increments"),
        ("classes", "paper", "increments"),
        ("paper", "quenched", "continuous"),
        ("paper", "quenched", "increments"),
    ];
    for (f, (sampler, strength, stepping)) in formulations.into_iter().enumerate() {
        for boundary in ["walls", "periodic"] {
            let config = Config {
                grid: (2, 2),
                layers: 2,
                sampler: sampler.into(),
                strength: strength.into(),
                stepping: Some(stepping.into()),
                boundary: boundary.into(),
                seed: f as i128,
                ..Config::default()
            };
            let mut e = Engine::new(&config).unwrap();
            assert_eq!(e.materials().get(0).least, 4);
            let stop = Stop::new(Some(3000), None, None, None).unwrap();
            e.compress_until(&stop, u64::MAX).unwrap();
            let tree = e.tree();
            assert!(tree.n_in_sample() >= 3000);
            let bf = brute_force(tree, (2, 2, 2), boundary == "periodic");
            for (&t, &c) in &bf {
                assert_eq!(
                    tree.coordination_of(t),
                    c,
                    "{sampler} {strength} {boundary}"
                );
            }
            let record = e.record().unwrap();
            let total: u64 = record.initial_counts.iter().sum::<u64>()
                + (0..record.len())
                    .map(|r| record.row(r).iter().sum::<u64>())
                    .sum::<u64>();
            assert_eq!(total, tree.n_in_sample(), "each split adds one tetrahedron");
            check_volumes(tree, (2, 2, 2));
        }
    }
}

/// Eq. (1) in 3-D: `C − 3 = 1` at the least co-ordination, and the first stress is where an
/// initial tetrahedron (V = V0, C = 4) survives with `initial_survival`.
#[test]
fn eq_1_in_three_dimensions() {
    use _core::engine::{Config, Engine};
    let e = Engine::new(&Config {
        grid: (1, 1),
        layers: 1,
        ..Config::default()
    })
    .unwrap();
    let w = *e.materials().get(0);
    let sigma = e.initial_stress().unwrap();
    assert!((w.log_survival(0, 4, sigma) - (0.98f64).ln()).abs() < 1e-15);
    // C = 5: (C − 3)^a = 2^4
    let x4 = w.log_exponent(0, 4, sigma);
    assert!((w.log_exponent(0, 5, sigma) - (x4 - 4.0 * std::f64::consts::LN_2)).abs() < 1e-12);
    // V/V0 = 2^-r
    assert!((w.log_exponent(3, 4, sigma) - (x4 - 3.0 * std::f64::consts::LN_2)).abs() < 1e-12);
    // the plane keeps C − 2
    let plane = Engine::new(&Config::default()).unwrap();
    assert_eq!(plane.materials().get(0).least, 3);
}
