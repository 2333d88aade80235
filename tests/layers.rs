//! The engine's layering (`rust/lib.rs`, `rust/grid.rs`): each module uses only modules that
//! do not use it back, the tree calls no module of either dimension, and the sample reaches
//! the dimensions only through the seam. Read from the sources' code (comments left out), so
//! a new `use crate::…` that closes a circle fails here; and the sizes the tree evaluates from
//! the grid's metric are, bit for bit, the closed forms of each dimension.

use std::collections::{BTreeMap, BTreeSet};

use _core::grid;
use _core::tree::Scene;

/// `crate::name` paths used by the code of each module of `rust/`, comments left out.
fn uses() -> BTreeMap<String, BTreeSet<String>> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("rust");
    let mut out = BTreeMap::new();
    for entry in std::fs::read_dir(&dir).expect("rust/") {
        let path = entry.expect("an entry").path();
        if path.extension().map_or(true, |e| e != "rs") {
            continue;
        }
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(&path).expect("a source file");
        let mut used = BTreeSet::new();
        for line in text.lines() {
            let code = line.split("//").next().unwrap_or("");
            let mut rest = code;
            while let Some(k) = rest.find("crate::") {
                rest = &rest[k + "crate::".len()..];
                if let Some(group) = rest.strip_prefix('{') {
                    // `use crate::{a::X, b, c::{..}}` on one line
                    for part in group.split([',', '}']) {
                        let head = part.trim().split("::").next().unwrap_or("");
                        if !head.is_empty() && head != "self" {
                            used.insert(head.to_string());
                        }
                    }
                } else {
                    let head: String = rest
                        .chars()
                        .take_while(|c| c.is_alphanumeric() || *c == '_')
                        .collect();
                    used.insert(head);
                }
            }
        }
        used.remove(&name);
        out.insert(name, used);
    }
    // only modules of the crate count
    let names: BTreeSet<String> = out.keys().cloned().collect();
    for used in out.values_mut() {
        used.retain(|m| names.contains(m));
    }
    out
}

#[test]
fn no_module_circle_and_the_dimensions_behind_the_seam() {
    let uses = uses();
    for m in ["tree", "split", "grid", "plane", "kuhn"] {
        assert!(uses.contains_key(m), "rust/{m}.rs is read");
    }
    // depth-first search for a circle
    fn visit(
        m: &str,
        uses: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) {
        if done.contains(m) {
            return;
        }
        assert!(
            !path.iter().any(|p| p == m),
            "a module circle: {} -> {m}",
            path.join(" -> ")
        );
        path.push(m.to_string());
        for next in &uses[m] {
            visit(next, uses, path, done);
        }
        path.pop();
        done.insert(m.to_string());
    }
    let mut done = BTreeSet::new();
    for m in uses.keys() {
        visit(m, &uses, &mut Vec::new(), &mut done);
    }
    assert_eq!(
        uses["tree"],
        BTreeSet::from(["error".to_string()]),
        "the tree uses no module of either dimension"
    );
    for dimension in ["plane", "kuhn"] {
        assert!(
            !uses["split"].contains(dimension),
            "the sample reaches {dimension} only through the grid"
        );
        assert!(uses["grid"].contains(dimension));
    }
}

#[test]
fn sizes_are_each_dimensions_closed_form() {
    // the plane: d = d0 · 2^(−r/2), d0 = 1 / sqrt(i j), h = 2^n / sqrt(i j)
    for (i, j) in [(5, 5), (1, 4096), (13, 1), (6, 10)] {
        let tree = grid::derive_grid(&Scene::grid(i, j)).unwrap();
        let area = (f64::from(i) * f64::from(j)).sqrt();
        assert_eq!(tree.d0().to_bits(), (1.0 / area).to_bits());
        let h = (2f64).powi(tree.n() as i32) / area;
        assert_eq!(tree.master_height().to_bits(), h.to_bits());
        for r in -(2 * tree.n() as i64)..200 {
            let half = tree.d0() * (2f64).powi(-(r.div_euclid(2) as i32));
            let d = if r.rem_euclid(2) == 1 {
                half * std::f64::consts::FRAC_1_SQRT_2
            } else {
                half
            };
            assert_eq!(tree.metric().size(r).to_bits(), d.to_bits(), "r = {r}");
        }
    }
    // the block: lengths in cube sides, d = 2^(−r/3), h = 2^n
    for (i, j, k) in [(1, 1, 1), (3, 2, 4)] {
        let scene = Scene {
            layers: k,
            ..Scene::grid(i, j)
        };
        let tree = grid::derive_grid(&scene).unwrap();
        assert_eq!(tree.d0(), 1.0);
        assert_eq!(tree.master_height(), (2f64).powi(tree.n() as i32));
        // 2^(−1/3) and 2^(−2/3), correctly rounded (to 1e−19, as the engine has always had them)
        let rest = [1.0, 0.793_700_525_984_099_8, 0.629_960_524_947_436_6];
        for r in -(3 * tree.n() as i64)..300 {
            let size = tree.metric().size(r);
            let d = (2f64).powi(-(r.div_euclid(3) as i32)) * rest[r.rem_euclid(3) as usize];
            assert_eq!(size.to_bits(), d.to_bits(), "r = {r}");
            let power = (2f64).powf(-(r as f64) / 3.0); // its exponent rounded: 1e-14 apart
            assert!((size - power).abs() <= 1e-14 * power, "r = {r}");
        }
    }
}
