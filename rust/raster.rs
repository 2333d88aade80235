//! A picture of the sample (the paper's Figure 12 at any size): every pixel of a fixed-size
//! image takes the size order `r` (or the co-ordination `C`) of the in-sample triangle under
//! its centre, scan-converted from each leaf's exact vertices ("Orientation and position").
//!
//! The vertices come from one walk of the tree from the master down, each child's from its
//! parent's by the midpoint rule of Figure 2 (digit 0: `(M; B, R)`, digit 1: `(M; R, A)`, with
//! `M` the midpoint of the hypotenuse `AB`), so a leaf costs one step rather than a walk of its
//! whole string; in units of the master's side `h` every coordinate is a dyadic rational and the
//! midpoints are exact in `f64` down to strings of about a hundred digits (far finer than any
//! pixel). Subtrees wholly outside the window are not entered, so a zoom costs what it shows.
//!
//! A triangle covers the pixels whose centres it contains (edges included). A triangle that
//! contains no pixel centre (smaller than a pixel, or a sliver between centres) is given to
//! the pixel holding its centroid. Where several triangles claim one pixel the finest size
//! order wins (then the larger `C`): regions crushed below the pixel size show their finest
//! order, not a blend. The cost is one step per element in the window plus one test per pixel
//! centre in each leaf's bounding box (about twice the pixels it covers): it grows with the
//! triangles plus the pixels, never with their product.

use crate::error::{try_grow, Error, Result};
use crate::tree::{Tree, IN_SAMPLE, MASTER, SPLIT};

/// What each pixel shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Size order `r` (`d/d0 = 2^(−r/2)`).
    SizeOrder,
    /// Stored co-ordination number `C`.
    Coordination,
}

/// Largest image: 2^13 pixels a side (64 Mpixel, 512 MB of working keys).
pub const MAX_PIXELS_SIDE: usize = 1 << 13;

/// The region drawn, `[x0, x1] × [y0, y1]`, in the unit of [`crate::geometry::vertices`]
/// (grid of unit area, bottom-left corner at the origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    pub x0: f64,
    pub x1: f64,
    pub y0: f64,
    pub y1: f64,
}

impl Window {
    /// The whole sample, `[0, i d0] × [0, j d0]`.
    pub fn sample(tree: &Tree) -> Window {
        let (i, j) = tree.grid();
        let d0 = tree.d0();
        Window {
            x0: 0.0,
            x1: f64::from(i) * d0,
            y0: 0.0,
            y1: f64::from(j) * d0,
        }
    }

    fn check(&self) -> Result<()> {
        let ok = [self.x0, self.x1, self.y0, self.y1]
            .iter()
            .all(|v| v.is_finite())
            && self.x1 > self.x0
            && self.y1 > self.y0;
        if ok {
            Ok(())
        } else {
            Err(Error::parameter(
                "extent",
                "finite (x0, x1, y0, y1) with x0 < x1 and y0 < y1",
                format!("({}, {}, {}, {})", self.x0, self.x1, self.y0, self.y1),
            ))
        }
    }
}

/// A picture: `values[row * width + col]`, row 0 at the bottom (`y0`). `leaves` counts the
/// in-sample triangles met in the window (those drawn).
#[derive(Debug, Clone, PartialEq)]
pub struct Image<T> {
    pub width: usize,
    pub height: usize,
    pub values: Vec<T>,
    pub leaves: u64,
}

/// What [`rasterise`] draws: a size order or co-ordination per pixel, −1 where no in-sample
/// triangle lies (outside the sample).
pub type Raster = Image<i32>;

/// What [`edge_coverage`] draws: the covered area per pixel.
pub type Coverage = Image<f32>;

type Pt = [f64; 2];

/// Rasterise the in-sample triangles of `tree` inside `window` into `width × height` pixels.
pub fn rasterise(
    tree: &Tree,
    window: Window,
    width: usize,
    height: usize,
    quantity: Quantity,
) -> Result<Raster> {
    window.check()?;
    check_size(width, height)?;
    // Key of a claim: (r + 1) in the high half and C in the low half, so that the largest key
    // is the finest order (then the largest C); 0 is "nothing here".
    let mut keys: Vec<u64> = Vec::new();
    try_grow(&mut keys, width * height)?;
    keys.resize(width * height, 0);
    let (wf, hf) = (width as f64, height as f64);
    let base = i64::from(2 * tree.n() + 1);
    let leaves = walk_leaves(tree, window, width, height, |t, px| {
        let order = i64::from(tree.depth(t)) - base;
        let key = ((order.max(0) as u64 + 1) << 32) | u64::from(tree.coordination_of(t));
        let claimed = cover(&mut keys, width, height, px, key);
        if !claimed {
            // No pixel centre inside: the pixel holding the centroid.
            let cx = (px[0][0] + px[1][0] + px[2][0]) / 3.0;
            let cy = (px[0][1] + px[1][1] + px[2][1]) / 3.0;
            if (0.0..wf).contains(&cx) && (0.0..hf).contains(&cy) {
                let slot = &mut keys[cy as usize * width + cx as usize];
                *slot = (*slot).max(key);
            }
        }
    })?;
    let mut values: Vec<i32> = Vec::new();
    try_grow(&mut values, keys.len())?;
    values.extend(keys.iter().map(|&k| match (k, quantity) {
        (0, _) => -1,
        (k, Quantity::SizeOrder) => ((k >> 32) - 1).min(i32::MAX as u64) as i32,
        (k, Quantity::Coordination) => (k & 0xffff_ffff).min(i32::MAX as u64) as i32,
    }));
    Ok(Image {
        width,
        height,
        values,
        leaves,
    })
}

/// The ink of the triangles' edges: for each pixel (`values[row * width + col]`, row 0 at
/// `y0`), the area of it, in pixels, covered by strokes `line_width` pixels wide drawn along
/// the three edges of every in-sample triangle in the window: each triangle's own outline,
/// so that an edge two triangles share is drawn twice, once by each (as a vector drawing of
/// every triangle's outline draws it). Summed over the strokes, not clamped at 1: what the
/// overlapping strokes make of a pixel is the caller's to say (one compound path adds them,
/// and a coverage of 1 or more is a black pixel).
///
/// Each stroke's area in each pixel is exact, for a stroke whose ends are cut square to the
/// axis its segment runs closer to (not to the segment: less than the width squared apart at
/// each end; the joins between segments are left out alike). `leaves` counts the in-sample
/// triangles met. Cost: one step per element in the window plus, for each edge, a few
/// steps per pixel column (or row) it runs through.
pub fn edge_coverage(
    tree: &Tree,
    window: Window,
    width: usize,
    height: usize,
    line_width: f64,
) -> Result<Coverage> {
    window.check()?;
    check_size(width, height)?;
    if !(line_width.is_finite() && line_width > 0.0 && line_width <= MAX_LINE_WIDTH) {
        return Err(Error::parameter(
            "line_width",
            format!("in (0, {MAX_LINE_WIDTH}] (pixels)"),
            line_width,
        ));
    }
    let mut values: Vec<f32> = Vec::new();
    try_grow(&mut values, width * height)?;
    values.resize(width * height, 0.0);
    let leaves = walk_leaves(tree, window, width, height, |_, px| {
        for (p, q) in [(px[0], px[1]), (px[1], px[2]), (px[2], px[0])] {
            stroke(&mut values, width, height, p, q, line_width);
        }
    })?;
    Ok(Image {
        width,
        height,
        values,
        leaves,
    })
}

/// Widest stroke [`edge_coverage`] takes, in pixels (its cost grows with the width, and the
/// ends and joins it leaves out grow with it too).
pub const MAX_LINE_WIDTH: f64 = 4.0;

/// Add to each pixel the area of it covered by the stroke of the segment `pq`, `line_width`
/// wide: exactly, for the stroke as the parallelogram swept by its cross-section along the
/// major axis of the segment (its ends cut square to that axis, not to the segment: a
/// difference of less than the width squared at each end).
fn stroke(values: &mut [f32], width: usize, height: usize, p: Pt, q: Pt, line_width: f64) {
    let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
    let length = dx.hypot(dy);
    if length == 0.0 {
        return;
    }
    // Along the major axis u, the stroke's cross-section in the minor axis v is `line_width`
    // over the cosine of the angle between the segment and u.
    if dx.abs() >= dy.abs() {
        let band = line_width * length / dx.abs();
        sweep(
            values,
            (width, height),
            [p[0], p[1], q[0], q[1]],
            band,
            |c, r| r * width + c,
        );
    } else {
        let band = line_width * length / dy.abs();
        sweep(
            values,
            (height, width),
            [p[1], p[0], q[1], q[0]],
            band,
            |c, r| c * width + r,
        );
    }
}

/// The area in each pixel of the band `v ∈ [v(u) − h/2, v(u) + h/2]` along the segment from
/// `(pu, pv)` to `(qu, qv)` (`|slope| ≤ 1`), pixel `(c, r)` being `[c, c + 1] × [r, r + 1]`
/// in `(u, v)` and at `values[at(c, r)]`; `n` = the pixels along u and along v.
fn sweep(
    values: &mut [f32],
    n: (usize, usize),
    [pu, pv, qu, qv]: [f64; 4],
    h: f64,
    at: impl Fn(usize, usize) -> usize,
) {
    let (pu, pv, qu, qv) = if pu <= qu {
        (pu, pv, qu, qv)
    } else {
        (qu, qv, pu, pv)
    };
    let slope = (qv - pv) / (qu - pu);
    let (u_lo, u_hi) = (pu.max(0.0), qu.min(n.0 as f64));
    if u_lo >= u_hi {
        return;
    }
    // ∫ clamp(v, 0, 1) dv: the area under the overlap of [−∞, v] with a pixel's [0, 1].
    let ramp = |v: f64| {
        if v <= 0.0 {
            0.0
        } else if v >= 1.0 {
            v - 0.5
        } else {
            0.5 * v * v
        }
    };
    let half = 0.5 * h;
    let mut c = u_lo.floor() as usize;
    while c < n.0 && (c as f64) < u_hi {
        let (a, b) = (u_lo.max(c as f64), u_hi.min(c as f64 + 1.0));
        let (va, vb) = (pv + slope * (a - pu), pv + slope * (b - pu));
        let (lo, hi) = (va.min(vb) - half, va.max(vb) + half);
        let r0 = lo.floor().max(0.0);
        let r1 = hi.floor().min(n.1 as f64 - 1.0);
        let mut r = r0;
        while r <= r1 {
            // Overlap of [v − h/2, v + h/2] with [r, r + 1], integrated over u in [a, b].
            let area = if (vb - va).abs() > 1e-9 {
                let q = |v: f64| ramp(v + half - r) - ramp(v - half - r);
                (b - a) / (vb - va) * (q(vb) - q(va))
            } else {
                let v = 0.5 * (va + vb) - r;
                (b - a) * ((v + half).clamp(0.0, 1.0) - (v - half).clamp(0.0, 1.0))
            };
            values[at(c, r as usize)] += area as f32;
            r += 1.0;
        }
        c += 1;
    }
}

fn check_size(width: usize, height: usize) -> Result<()> {
    for (name, v) in [("width", width), ("height", height)] {
        if !(1..=MAX_PIXELS_SIDE).contains(&v) {
            return Err(Error::parameter(
                name,
                format!("an integer in [1, {MAX_PIXELS_SIDE}] (pixels)"),
                v,
            ));
        }
    }
    Ok(())
}

/// Call `visit(t, [R, A, B])` for every in-sample triangle `t` whose bounding box meets the
/// window, its vertices in pixel coordinates (pixel `(col, row)` is `[col, col + 1] ×
/// [row, row + 1]`, row 0 at `y0`); the number of them.
fn walk_leaves(
    tree: &Tree,
    window: Window,
    width: usize,
    height: usize,
    mut visit: impl FnMut(u32, &[Pt; 3]),
) -> Result<u64> {
    // Pixel coordinates: p = (x·h − x0) / dx.
    let h = tree.master_height();
    let (sx, sy) = (
        h * width as f64 / (window.x1 - window.x0),
        h * height as f64 / (window.y1 - window.y0),
    );
    let (ox, oy) = (
        window.x0 * width as f64 / (window.x1 - window.x0),
        window.y0 * height as f64 / (window.y1 - window.y0),
    );
    let to_px = |p: Pt| [p[0] * sx - ox, p[1] * sy - oy];
    let (wf, hf) = (width as f64, height as f64);
    let mut leaves = 0u64;
    // Depth-first from the master, (element, [R, A, B] in units of h), on LANES stacks taken
    // in turn: each step's record was asked for (prefetched) when it was pushed, LANES steps
    // earlier, so the walk waits on LANES cache misses at once rather than one after another
    // (a walk of 10^8 triangles is bound by those misses). A lane that runs dry takes the
    // oldest entry (the largest pending subtree) of the longest lane.
    let mut lanes: Vec<Vec<(u32, [Pt; 3])>> = Vec::new();
    try_grow(&mut lanes, LANES)?;
    for _ in 0..LANES {
        let mut lane = Vec::new();
        try_grow(&mut lane, 64)?;
        lanes.push(lane);
    }
    lanes[0].push((MASTER, [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]));
    let mut idle = 0;
    while idle < LANES {
        idle = 0;
        for k in 0..LANES {
            let Some((t, [r, a, b])) = lanes[k].pop().or_else(|| steal(&mut lanes)) else {
                idle += 1;
                continue;
            };
            let px = [to_px(r), to_px(a), to_px(b)];
            let (lo_x, hi_x) = min_max(px[0][0], px[1][0], px[2][0]);
            let (lo_y, hi_y) = min_max(px[0][1], px[1][1], px[2][1]);
            if hi_x < 0.0 || lo_x > wf || hi_y < 0.0 || lo_y > hf {
                continue; // nothing of this triangle, nor of its descendants, is in the window
            }
            match tree.flag(t) {
                SPLIT => {
                    let c0 = tree.child0(t);
                    tree.prefetch(c0);
                    tree.prefetch(c0 + 1);
                    let m = [(a[0] + b[0]) * 0.5, (a[1] + b[1]) * 0.5];
                    let lane = &mut lanes[k];
                    if lane.capacity() - lane.len() < 2 {
                        let extra = lane.len().max(2);
                        try_grow(lane, extra)?;
                    }
                    lane.push((c0 + 1, [m, r, a]));
                    lane.push((c0, [m, b, r]));
                }
                IN_SAMPLE => {
                    leaves += 1;
                    visit(t, &px);
                }
                _ => {} // outside the sample
            }
        }
    }
    Ok(leaves)
}

/// Stacks walked in turn (see [`rasterise`]).
const LANES: usize = 16;

/// The oldest entry of the longest lane (at least two entries), for a lane that ran dry.
fn steal(lanes: &mut [Vec<(u32, [Pt; 3])>]) -> Option<(u32, [Pt; 3])> {
    let (k, len) = lanes
        .iter()
        .enumerate()
        .map(|(k, l)| (k, l.len()))
        .max_by_key(|&(_, len)| len)?;
    (len >= 2).then(|| lanes[k].remove(0))
}

fn min_max(a: f64, b: f64, c: f64) -> (f64, f64) {
    (a.min(b).min(c), a.max(b).max(c))
}

/// Claim, with `key`, every pixel whose centre lies in the (closed) triangle `p`; whether any.
fn cover(keys: &mut [u64], width: usize, height: usize, p: &[Pt; 3], key: u64) -> bool {
    let (lo_x, hi_x) = min_max(p[0][0], p[1][0], p[2][0]);
    let (lo_y, hi_y) = min_max(p[0][1], p[1][1], p[2][1]);
    // Centres c + 1/2 with lo ≤ c + 1/2 ≤ hi, clipped to the image.
    let first = |lo: f64| (lo - 0.5).ceil().max(0.0) as usize;
    let last = |hi: f64, n: usize| ((hi - 0.5).floor()).min(n as f64 - 1.0);
    let (c0, r0) = (first(lo_x), first(lo_y));
    let (c1, r1) = (last(hi_x, width), last(hi_y, height));
    if c1 < c0 as f64 || r1 < r0 as f64 {
        return false;
    }
    let (c1, r1) = (c1 as usize, r1 as usize);
    // Edge functions, oriented so that the interior is where all three are ≥ 0.
    let area =
        (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[1][1] - p[0][1]) * (p[2][0] - p[0][0]);
    let sign = if area < 0.0 { -1.0 } else { 1.0 };
    let edges = [(p[0], p[1]), (p[1], p[2]), (p[2], p[0])].map(|(u, v)| {
        // e(x, y) = ex·x + ey·y + e0
        let ex = -(v[1] - u[1]) * sign;
        let ey = (v[0] - u[0]) * sign;
        let e0 = -(ex * u[0] + ey * u[1]);
        [ex, ey, e0]
    });
    let mut any = false;
    for row in r0..=r1 {
        let y = row as f64 + 0.5;
        let line = &mut keys[row * width..(row + 1) * width];
        for (col, slot) in line.iter_mut().enumerate().take(c1 + 1).skip(c0) {
            let x = col as f64 + 0.5;
            if edges.iter().all(|e| e[0] * x + e[1] * y + e[2] >= 0.0) {
                *slot = (*slot).max(key);
                any = true;
            }
        }
    }
    any
}

/// Paint the leaves of the prefix `..end` of the tree's elements that lie in `first..end`
/// onto `keys` (the working keys of a `width × height` picture of `window`, row 0 at `y0`, as
/// [`rasterise`] keeps them: see [`key_value`]), each claiming its pixels as in [`rasterise`]
/// (the finest order wins, then the larger `C`); returns how many were painted.
///
/// The tree's elements are in the order of its splits (each split appends its pair of
/// children), so the sample as it was after any increment is the prefix of the elements that
/// existed then: the in-sample ones among `..end` that are leaves or split only at or after
/// `end`. A movie paints `0..E_0` for its first frame (the initial grid) and then
/// `E_(k−1)..E_k` for each frame (the children made since), over the last frame's keys:
/// children exactly cover their parent and are finer, so they win every pixel centre the
/// parent held, and the picture equals [`rasterise`] of the sample after increment `k`
/// wherever no triangle is smaller than a pixel. (A pixel given to a sub-pixel triangle by
/// its centroid keeps that claim after the triangle splits: there it shows the finest order
/// any triangle under it has had, which [`rasterise`] would give only to the current ones.)
///
/// The cost is one walk from the element to the master per element painted (its vertices by
/// the midpoint rule of Figure 2, in the exact arithmetic of [`rasterise`], so that both
/// claim the same pixels) plus the pixel tests of its bounding box: it grows with the
/// elements painted, not with the sample.
pub fn paint_prefix(
    tree: &Tree,
    window: Window,
    (width, height): (usize, usize),
    keys: &mut [u64],
    first: usize,
    end: usize,
) -> Result<u64> {
    if first > end || end > tree.len() {
        return Err(Error::parameter(
            "increments",
            format!("element ranges within 0..={} in order", tree.len()),
            format!("{first}..{end}"),
        ));
    }
    let mut painter = Painter::new(tree, window, (width, height), keys)?;
    let mut painted = 0u64;
    for t in first..end {
        let t = t as u32;
        let leaf_then = match tree.flag(t) {
            IN_SAMPLE => true,
            SPLIT => tree.child0(t) as usize >= end,
            _ => false, // outside the sample
        };
        if leaf_then {
            painter.paint(t);
            painted += 1;
        }
    }
    Ok(painted)
}

/// Paint in-sample leaves `elements` onto `keys` (as [`paint_prefix`]), each with its key now:
/// a movie coloured by co-ordination repaints the triangles whose `C` has grown since the
/// last frame (a split only ever adds neighbours, so a larger key is the newer). Elements not
/// in the sample are an error.
pub fn paint_elements(
    tree: &Tree,
    window: Window,
    (width, height): (usize, usize),
    keys: &mut [u64],
    elements: &[u32],
) -> Result<u64> {
    if let Some(&t) = elements
        .iter()
        .find(|&&t| (t as usize) >= tree.len() || tree.flag(t) != IN_SAMPLE)
    {
        return Err(Error::parameter(
            "elements",
            format!("in-sample leaves (indices below {})", tree.len()),
            t,
        ));
    }
    let mut painter = Painter::new(tree, window, (width, height), keys)?;
    for &t in elements {
        painter.paint(t);
    }
    Ok(elements.len() as u64)
}

/// What a pixel of `keys` shows: the size order `r` or co-ordination `C` of its claim, −1 for
/// none (the values of [`Raster`]).
pub fn key_value(key: u64, quantity: Quantity) -> i32 {
    match (key, quantity) {
        (0, _) => -1,
        (k, Quantity::SizeOrder) => ((k >> 32) - 1).min(i32::MAX as u64) as i32,
        (k, Quantity::Coordination) => (k & 0xffff_ffff).min(i32::MAX as u64) as i32,
    }
}

/// One picture's keys and its pixel coordinates, for painting elements one by one.
struct Painter<'a> {
    tree: &'a Tree,
    keys: &'a mut [u64],
    width: usize,
    height: usize,
    scale: Pt,
    offset: Pt,
    base: i64,
    digits: Vec<u8>,
}

impl<'a> Painter<'a> {
    fn new(
        tree: &'a Tree,
        window: Window,
        (width, height): (usize, usize),
        keys: &'a mut [u64],
    ) -> Result<Painter<'a>> {
        window.check()?;
        if width == 0 || height == 0 || keys.len() != width * height {
            return Err(Error::parameter(
                "keys",
                format!("{width} × {height} keys, one per pixel"),
                keys.len(),
            ));
        }
        // The pixel coordinates of [`rasterise`], computed the same way so that both give
        // the same pixels the same claims.
        let h = tree.master_height();
        let (w, hh) = (width as f64, height as f64);
        let scale = [
            h * w / (window.x1 - window.x0),
            h * hh / (window.y1 - window.y0),
        ];
        let offset = [
            window.x0 * w / (window.x1 - window.x0),
            window.y0 * hh / (window.y1 - window.y0),
        ];
        let mut digits = Vec::new();
        try_grow(&mut digits, 64)?;
        Ok(Painter {
            tree,
            keys,
            width,
            height,
            scale,
            offset,
            base: i64::from(2 * tree.n() + 1),
            digits,
        })
    }

    /// Claim `t`'s pixels (its centres, or else the pixel of its centroid) with its key.
    fn paint(&mut self, t: u32) {
        let tree = self.tree;
        // [R, A, B] in units of h, from the master's down by the rule of [`rasterise`].
        self.digits.clear();
        let mut i = t;
        while i != MASTER {
            self.digits.push(tree.digit(i));
            i = tree.parent(i);
        }
        let mut rab: [Pt; 3] = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        for &d in self.digits.iter().rev() {
            let [r, a, b] = rab;
            let m = [(a[0] + b[0]) * 0.5, (a[1] + b[1]) * 0.5];
            rab = if d == 0 { [m, b, r] } else { [m, r, a] };
        }
        let px = rab.map(|p| {
            [
                p[0] * self.scale[0] - self.offset[0],
                p[1] * self.scale[1] - self.offset[1],
            ]
        });
        let order = i64::from(tree.depth(t)) - self.base;
        let key = ((order.max(0) as u64 + 1) << 32) | u64::from(tree.coordination_of(t));
        let (wf, hf) = (self.width as f64, self.height as f64);
        if !cover(self.keys, self.width, self.height, &px, key) {
            let cx = (px[0][0] + px[1][0] + px[2][0]) / 3.0;
            let cy = (px[0][1] + px[1][1] + px[2][1]) / 3.0;
            if (0.0..wf).contains(&cx) && (0.0..hf).contains(&cy) {
                let slot = &mut self.keys[cy as usize * self.width + cx as usize];
                *slot = (*slot).max(key);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::split::Sample;

    #[test]
    fn every_pixel_of_the_initial_grid_is_order_zero() {
        let s = Sample::new(5, 5).unwrap();
        let r = rasterise(
            s.tree(),
            Window::sample(s.tree()),
            40,
            40,
            Quantity::SizeOrder,
        )
        .unwrap();
        assert!(r.values.iter().all(|&v| v == 0));
        assert_eq!(r.leaves, 50);
    }

    #[test]
    fn bad_windows_and_sizes_are_errors() {
        let s = Sample::new(2, 2).unwrap();
        let w = Window::sample(s.tree());
        let flat = Window { x1: w.x0, ..w };
        assert!(rasterise(s.tree(), flat, 10, 10, Quantity::SizeOrder).is_err());
        let nan = Window { y0: f64::NAN, ..w };
        assert!(rasterise(s.tree(), nan, 10, 10, Quantity::SizeOrder).is_err());
        assert!(rasterise(s.tree(), w, 0, 10, Quantity::SizeOrder).is_err());
        assert!(rasterise(s.tree(), w, 10, MAX_PIXELS_SIDE + 1, Quantity::SizeOrder).is_err());
    }

    /// Splits of the first leaf in a xorshift order: a sample with triangles of many sizes.
    fn split_some(s: &mut Sample, n: usize) {
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..n {
            let leaves = s.tree().leaves().unwrap();
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            s.split(leaves[(x % leaves.len() as u64) as usize]).unwrap();
        }
    }

    #[test]
    fn the_ink_of_the_edges_is_their_width_times_their_length() {
        // Each stroke's area is exact, so over a window holding every edge the ink is the line
        // width times the summed perimeters (an edge two triangles share counted twice).
        let mut s = Sample::new(3, 2).unwrap();
        split_some(&mut s, 400);
        let tree = s.tree();
        let w = Window::sample(tree);
        let side = (w.x1 - w.x0).max(w.y1 - w.y0) + 0.2; // square: one scale in x and y
        let wide = Window {
            x0: w.x0 - 0.1,
            x1: w.x0 - 0.1 + side,
            y0: w.y0 - 0.1,
            y1: w.y0 - 0.1 + side,
        };
        let (px, line) = (300, 0.3);
        let c = edge_coverage(tree, wide, px, px, line).unwrap();
        let scale = px as f64 / (wide.x1 - wide.x0); // pixels per unit, both axes
        let perimeters: f64 = tree
            .leaves()
            .unwrap()
            .iter()
            .map(|&t| {
                let v = crate::geometry::vertices(tree, t);
                (0..3)
                    .map(|k| {
                        let (p, q) = (v[k], v[(k + 1) % 3]);
                        (q[0] - p[0]).hypot(q[1] - p[1])
                    })
                    .sum::<f64>()
            })
            .sum();
        let ink: f64 = c.values.iter().map(|&v| f64::from(v)).sum();
        let want = line * perimeters * scale;
        assert!(
            (ink / want - 1.0).abs() < 1e-4,
            "ink {ink}, width × length {want}"
        );
        assert_eq!(c.leaves as usize, tree.leaves().unwrap().len());
    }

    #[test]
    fn a_stroke_covers_what_a_fine_sampling_of_it_covers() {
        // One right-angled triangle, its edges against 64 × 64 samples per pixel of the three
        // strokes (the parallelograms swept along each edge's major axis), pixel by pixel.
        let s = Sample::new(1, 1).unwrap();
        let tree = s.tree();
        let (px, line) = (12, 0.7);
        let c = edge_coverage(tree, Window::sample(tree), px, px, line).unwrap();
        let h = px as f64 / Window::sample(tree).x1; // pixels per unit
        let n = 64;
        let edges: Vec<[Pt; 2]> = tree
            .leaves()
            .unwrap()
            .iter()
            .flat_map(|&t| {
                let v = crate::geometry::vertices(tree, t).map(|p| [p[0] * h, p[1] * h]);
                [[v[0], v[1]], [v[1], v[2]], [v[2], v[0]]]
            })
            .collect();
        let inside = |x: f64, y: f64, [p, q]: [Pt; 2]| {
            let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
            let (u, v, pu, pv, du, dv) = if dx.abs() >= dy.abs() {
                (x, y, p[0], p[1], dx, dy)
            } else {
                (y, x, p[1], p[0], dy, dx)
            };
            let band = line * dx.hypot(dy) / du.abs() / 2.0;
            let f = (u - pu) / du;
            (0.0..=1.0).contains(&f) && (v - (pv + f * dv)).abs() <= band
        };
        for row in 0..px {
            for col in 0..px {
                let mut hits = 0usize;
                for k in 0..n * n {
                    let x = col as f64 + ((k % n) as f64 + 0.5) / n as f64;
                    let y = row as f64 + ((k / n) as f64 + 0.5) / n as f64;
                    hits += edges.iter().filter(|&&e| inside(x, y, e)).count();
                }
                let sampled = hits as f64 / (n * n) as f64;
                let got = f64::from(c.values[row * px + col]);
                assert!(
                    (got - sampled).abs() < 0.03,
                    "pixel ({col}, {row}): {got} vs {sampled}"
                );
            }
        }
    }

    #[test]
    fn bad_line_widths_are_errors() {
        let s = Sample::new(1, 1).unwrap();
        let w = Window::sample(s.tree());
        for bad in [0.0, -1.0, f64::NAN, MAX_LINE_WIDTH * 2.0] {
            assert!(edge_coverage(s.tree(), w, 10, 10, bad).is_err(), "{bad}");
        }
        assert!(edge_coverage(s.tree(), w, 0, 10, 0.5).is_err());
    }

    #[test]
    fn outside_the_sample_is_minus_one() {
        let s = Sample::new(2, 1).unwrap();
        let w = Window::sample(s.tree());
        let wide = Window {
            x1: 2.0 * w.x1,
            ..w
        };
        let r = rasterise(s.tree(), wide, 20, 5, Quantity::SizeOrder).unwrap();
        for row in 0..5 {
            for col in 0..20 {
                let v = r.values[row * 20 + col];
                assert_eq!(v, if col < 10 { 0 } else { -1 }, "pixel ({col}, {row})");
            }
        }
    }

    /// Splits in stages (every third in-sample leaf, in turn), the element count after each.
    fn staged(s: &mut Sample, stages: usize) -> Vec<usize> {
        let mut ends = vec![s.tree().len()];
        for stage in 0..stages {
            let leaves = s.tree().leaves().unwrap();
            for (k, &t) in leaves.iter().enumerate() {
                if k % 3 == stage % 3 {
                    s.split(t).unwrap();
                }
            }
            ends.push(s.tree().len());
        }
        ends
    }

    fn values(keys: &[u64], quantity: Quantity) -> Vec<i32> {
        keys.iter().map(|&k| key_value(k, quantity)).collect()
    }

    #[test]
    fn painting_the_whole_sample_is_its_raster() {
        let mut s = Sample::new(3, 2).unwrap();
        staged(&mut s, 4);
        let tree = s.tree();
        let w = Window::sample(tree);
        // coarse pixels, so that many triangles are smaller than one (claimed by centroid)
        for (width, height) in [(7, 5), (64, 40)] {
            let mut keys = vec![0u64; width * height];
            paint_prefix(tree, w, (width, height), &mut keys, 0, tree.len()).unwrap();
            for q in [Quantity::SizeOrder, Quantity::Coordination] {
                let r = rasterise(tree, w, width, height, q).unwrap();
                assert_eq!(values(&keys, q), r.values, "{width} × {height}, {q:?}");
            }
        }
    }

    #[test]
    fn painting_each_stage_over_the_last_is_the_raster_of_that_stage() {
        let mut s = Sample::new(2, 2).unwrap();
        let (width, height) = (96, 96);
        let w = Window {
            x0: 0.1,
            x1: 0.9,
            y0: 0.0,
            y1: 0.7,
        };
        let mut keys = vec![0u64; width * height];
        let mut from = 0;
        let mut ends = vec![];
        let mut expected = vec![];
        for _ in 0..5 {
            let end = s.tree().len();
            paint_prefix(s.tree(), w, (width, height), &mut keys, from, end).unwrap();
            let r = rasterise(s.tree(), w, width, height, Quantity::SizeOrder).unwrap();
            assert_eq!(
                values(&keys, Quantity::SizeOrder),
                r.values,
                "stage ending at {end}"
            );
            ends.push(end);
            expected.push(r.values);
            from = end;
            staged(&mut s, 1);
        }
        // The same frames from the final tree, whose elements split after a frame's end.
        let mut keys = vec![0u64; width * height];
        let mut from = 0;
        for (end, want) in ends.iter().zip(&expected) {
            paint_prefix(s.tree(), w, (width, height), &mut keys, from, *end).unwrap();
            assert_eq!(&values(&keys, Quantity::SizeOrder), want);
            from = *end;
        }
    }

    #[test]
    fn painting_checks_its_arguments() {
        let mut s = Sample::new(2, 2).unwrap();
        staged(&mut s, 1);
        let tree = s.tree();
        let w = Window::sample(tree);
        let mut keys = vec![0u64; 100];
        let n = tree.len();
        assert!(paint_prefix(tree, w, (10, 10), &mut keys, 0, n + 1).is_err());
        assert!(paint_prefix(tree, w, (10, 10), &mut keys, 5, 4).is_err());
        assert!(paint_prefix(tree, w, (10, 9), &mut keys, 0, n).is_err());
        let flat = Window { x1: w.x0, ..w };
        assert!(paint_prefix(tree, flat, (10, 10), &mut keys, 0, n).is_err());
        let split = (0..n as u32).find(|&t| tree.flag(t) == SPLIT).unwrap();
        assert!(paint_elements(tree, w, (10, 10), &mut keys, &[split]).is_err());
        assert!(paint_elements(tree, w, (10, 10), &mut keys, &[n as u32]).is_err());
        assert_eq!(keys, vec![0u64; 100], "a refused call paints nothing");
        let leaves = tree.leaves().unwrap();
        assert_eq!(
            paint_elements(tree, w, (10, 10), &mut keys, &leaves).unwrap(),
            leaves.len() as u64
        );
        let r = rasterise(tree, w, 10, 10, Quantity::Coordination).unwrap();
        assert_eq!(values(&keys, Quantity::Coordination), r.values);
    }
}
