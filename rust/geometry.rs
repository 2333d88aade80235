//! Vertex positions from `P` and `Z` (paper, "Orientation and position").
//!
//! The right angle follows the paper's recursion `x ← (−x ∓ y + h)/2, y ← (±x − y + h)/2`, read
//! from the leaf towards the master, and the 45° vertices come from the table of Figure 11
//! indexed by the orientation. Every coordinate is a dyadic multiple of `h`, so the recursion is
//! carried out exactly in integers (units of `h / 2^S`) and rounded to `f64` once at the end.

use crate::tree::{Tree, MASTER};

/// Figure 11: `(a, b, c, d)` for orientations 0–7 (the number of +135° rotations from the
/// master). The 45° vertices are `(x + aL, y + bL)` (clockwise from the right angle) and
/// `(x + cL, y + dL)` (anticlockwise).
const FIGURE_11: [[i8; 4]; 8] = [
    [0, 1, 1, 0],
    [-1, -1, -1, 1],
    [1, 0, 0, -1],
    [-1, 1, 1, 1],
    [0, -1, -1, 0],
    [1, 1, 1, -1],
    [-1, 0, 0, 1],
    [1, -1, -1, -1],
];

/// Strings longer than this (digits after the master's) do not fit the 127-bit integers of
/// the exact recursion and are computed in `f64`, where each step halves earlier rounding
/// errors: the result is then within a few units in the last place.
pub const EXACT_DIGITS: u32 = 240;

/// Orientation of element `t`: number of +135° rotations from the master, mod 8. Erratum F: it
/// starts at 0 (the paper prints `ttype = 1`, which puts every 45° vertex in the wrong place)
/// and counts +1 for each 0 and −1 for each 1 after the master's own digit.
pub fn orientation(tree: &Tree, t: u32) -> u8 {
    let mut ttype: i64 = 0;
    let mut i = t;
    while i != MASTER {
        ttype += if tree.digit(i) == 0 { 1 } else { -1 };
        i = tree.parent(i);
    }
    ttype.rem_euclid(8) as u8
}

/// `[right angle, clockwise 45° vertex, anticlockwise 45° vertex]` of element `t`, with the
/// grid of unit area and its bottom-left corner at the origin.
pub fn vertices(tree: &Tree, t: u32) -> [[f64; 2]; 3] {
    let h = tree.master_height();
    let steps = tree.depth(t) - 1;
    if steps <= EXACT_DIGITS {
        vertices_exact(tree, t, steps, h)
    } else {
        vertices_f64(tree, t, h)
    }
}

fn vertices_exact(tree: &Tree, t: u32, steps: u32, h: f64) -> [[f64; 2]; 3] {
    // Units of h / 2^s: the right angle after `steps` digits is a multiple of h / 2^⌈steps/2⌉
    // and so is L; one spare bit keeps every intermediate value of the recursion integral.
    let s = steps.div_ceil(2) + 1;
    let hh: i128 = 1 << s;
    // STEP 1 (erratum F: ttype starts at 0).
    let (mut x, mut y, mut l) = (0i128, 0i128, hh);
    let mut count = 1;
    let mut ttype: i64 = 0;
    let mut i = t;
    while i != MASTER {
        // STEP 2
        let (xn, yn) = if tree.digit(i) == 0 {
            ttype += 1;
            (-x - y + hh, x - y + hh)
        } else {
            ttype -= 1;
            (-x + y + hh, -x - y + hh)
        };
        debug_assert!(xn % 2 == 0 && yn % 2 == 0);
        // STEPS 3–5 (the wrap of STEP 3 is the rem_euclid below)
        if count == 1 {
            l /= 2;
        }
        count = 1 - count;
        x = xn / 2;
        y = yn / 2;
        i = tree.parent(i);
    }
    // STEP 7
    let [a, b, c, d] = FIGURE_11[ttype.rem_euclid(8) as usize].map(i128::from);
    let unit = h * (2f64).powi(-(s as i32));
    let pt = |px: i128, py: i128| [px as f64 * unit, py as f64 * unit];
    [pt(x, y), pt(x + a * l, y + b * l), pt(x + c * l, y + d * l)]
}

fn vertices_f64(tree: &Tree, t: u32, h: f64) -> [[f64; 2]; 3] {
    let (mut x, mut y, mut l) = (0f64, 0f64, h);
    let mut count = 1;
    let mut ttype: i64 = 0;
    let mut i = t;
    while i != MASTER {
        let (xn, yn) = if tree.digit(i) == 0 {
            ttype += 1;
            ((-x - y + h) / 2.0, (x - y + h) / 2.0)
        } else {
            ttype -= 1;
            ((-x + y + h) / 2.0, (-x - y + h) / 2.0)
        };
        if count == 1 {
            l /= 2.0;
        }
        count = 1 - count;
        x = xn;
        y = yn;
        i = tree.parent(i);
    }
    let [a, b, c, d] = FIGURE_11[ttype.rem_euclid(8) as usize].map(f64::from);
    [[x, y], [x + a * l, y + b * l], [x + c * l, y + d * l]]
}
