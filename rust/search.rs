//! The paper's section "Searching for adjacent triangles" (Stages 1–3) and the affected-triangle
//! routine of "Calculating the probabilities", walking `P`, `C0`, `C1`, `Z` and `F` only.
//!
//! The printed pseudo-code does not work as printed. Where this code departs from the text it
//! says so at the spot, with the letter of the erratum (A–E) or slip (1–5) it applies; every
//! departure was needed for the search to agree with the geometric definition of a neighbour
//! (a triangle sharing a piece of edge of positive length), which the tests check
//! independently.
//!
//! Every function here is a query: it reads the tree and changes nothing in it (the buffers it
//! is handed are its own scratch space). [`crate::split`] uses these answers to keep the
//! stored co-ordination numbers current.
//!
//! Notation: the string of a triangle is `a_1 a_2 … a_n` with `a_1 = 0` the master's digit.
//! `digit_buffer` holds the digits read so far, last digit first.

use crate::tree::{
    Arrays, Tree, BOUNDARY, EDGE_H as H, EDGE_LA as LA, EDGE_LB as LB, HINT_FAR, HINT_SIDE,
    IN_SAMPLE, MASTER, SPLIT,
};

/// Reusable buffers of the search, so that a query allocates nothing once warm.
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    pub digits: Vec<u8>,
    pub chain: Ancestors,
    /// The stack of [`count_across`]'s walks along an edge.
    pub descent: Vec<(u32, u8)>,
}

/// Co-ordination number of in-sample leaf `t` by the search: neighbours (IN_SAMPLE or BOUNDARY
/// leaves sharing an edge), plus one for an edge on the base or left side of the sample.
pub fn coordination(tree: &Tree, t: u32, digit_buffer: &mut Vec<u8>) -> u32 {
    let mut count = 0u32;
    let base_or_left = search(tree, t, digit_buffer, &mut |_| count += 1);
    count + u32::from(base_or_left)
}

/// Stage 1: find the divergence points of `t` (the candidates for `k`, the first digit in which
/// a neighbour's string differs) and run Stage 2 from each. Calls `visit` with every neighbour;
/// returns whether `t` lies on the base or left side (condition (14)).
pub fn search(
    tree: &Tree,
    t: u32,
    digit_buffer: &mut Vec<u8>,
    visit: &mut impl FnMut(u32),
) -> bool {
    // STEP 1
    digit_buffer.clear();
    let mut i = t;
    let mut pair_index = 0usize;
    let mut pair_found = [false; 2];
    // STEP 2: k = n, the sibling.
    stage2(tree, i, tree.digit(i), digit_buffer, visit);
    // Every in-sample leaf is at least two splits below the master (the grid takes 2n ≥ 2
    // passes), so the loop below never steps onto the master.
    debug_assert!(tree.parent(t) != MASTER);
    loop {
        // STEP 3
        digit_buffer.push(tree.digit(i));
        i = tree.parent(i);
        // STEP 4: a '00' or '11' pair starting at i's digit is a candidate for k unless an
        // equal pair an even number of digits later was already found (condition (12)).
        let z_i = tree.digit(i);
        if !pair_found[pair_index] && z_i == digit_buffer[digit_buffer.len() - 1] {
            stage2(tree, i, z_i, digit_buffer, visit);
            pair_found[pair_index] = true;
        }
        // STEP 5
        pair_index = 1 - pair_index;
        // STEP 6. Erratum A: repeat STEPS 3–5, not 2–5. Running Stage 2 again at every
        // ancestor would treat every ancestor's sibling as a divergence point and count false
        // neighbours.
        if tree.parent(i) == MASTER {
            break;
        }
    }
    // STEP 7. Erratum B: the test is inverted in print. `pair_found[pair_index]` now records an
    // equal pair starting at an odd position 3, 5, …; with none, the string is '00' or '01'
    // followed by '01'/'10' pairs (condition (14)) and the triangle lies on the left or base.
    !pair_found[pair_index]
}

/// The ancestors of a triangle with their last digits, read from `P[]` and `Z[]` only as far
/// as a search asks: the three searches of a split (the affected triangle and the two children)
/// share one walk, and each stops as soon as its answer is known. Entry 0 is the triangle.
#[derive(Debug, Clone, Default)]
pub struct Ancestors {
    items: Vec<(u32, u8)>,
}

impl Ancestors {
    /// Start the walk at `t` (not the master).
    pub fn start(&mut self, tree: &Tree, t: u32) {
        self.items.clear();
        self.items.push((t, tree.digit(t)));
    }

    /// The `q`-th ancestor (0: the triangle itself) and its digit; the caller stays below
    /// the master (`q` < the triangle's depth − 1).
    #[inline]
    fn get(&mut self, tree: &Tree, q: usize) -> (u32, u8) {
        while self.items.len() <= q {
            let p = tree.parent(self.items[self.items.len() - 1].0);
            self.items.push((p, tree.digit(p)));
        }
        self.items[q]
    }
}

/// [`search`] for a child (`child`, last digit `z_child`) of the triangle whose walk is
/// `parent`: the same Stages 1–3, reading ancestors from the shared walk, and stopping Stage 1
/// once equal pairs of both parities are found. That stop changes nothing: no further Stage 2
/// can start (each parity starts at most one), and condition (14) then fails whatever the
/// remaining digits are, so STEP 7 adds nothing.
pub fn search_child(
    tree: &Tree,
    (child, z_child): (u32, u8),
    parent: &mut Ancestors,
    digit_buffer: &mut Vec<u8>,
    visit: &mut impl FnMut(u32),
) -> bool {
    digit_buffer.clear();
    // Position q of the child's walk: 0 is the child, q ≥ 1 the parent's walk at q − 1. The
    // child of the master is at q = depth − 2.
    let last = tree.depth(child) as usize - 2;
    debug_assert!(
        last >= 1,
        "in-sample leaves lie two or more splits below the master"
    );
    let mut pair_index = 0usize;
    let mut pair_found = [false; 2];
    stage2(tree, child, z_child, digit_buffer, visit);
    let mut z_prev = z_child;
    for q in 1..=last {
        digit_buffer.push(z_prev);
        let (i, z_i) = parent.get(tree, q - 1);
        if !pair_found[pair_index] && z_i == z_prev {
            stage2(tree, i, z_i, digit_buffer, visit);
            pair_found[pair_index] = true;
            if pair_found == [true, true] {
                return false;
            }
        }
        pair_index = 1 - pair_index;
        z_prev = z_i;
    }
    !pair_found[pair_index]
}

/// Co-ordination number by [`search_child`].
pub fn coordination_of_child(
    tree: &Tree,
    child: (u32, u8),
    parent: &mut Ancestors,
    digit_buffer: &mut Vec<u8>,
) -> u32 {
    let mut count = 0u32;
    let base_or_left = search_child(tree, child, parent, digit_buffer, &mut |_| count += 1);
    count + u32::from(base_or_left)
}

/// Resolve a hypotenuse hint ([`Tree::hyp_hint`]) down to `depth` digits for the triangle
/// whose walk is `walk` (started at it, `depth` no deeper than it): STEPS 6–11 of the
/// affected-triangle routine, following the complement of the triangle's digits, but only from
/// the hint down, so that only the digits below the hint's depth are read from the walk (none
/// when the hint is current). Returns the element of `depth` digits on that path, or the leaf
/// (larger) where the path ends, or the hint's sentinel.
pub fn resolve_hint(tree: &Tree, walk: &mut Ancestors, hint: u32, depth: u32) -> u32 {
    if !real(hint) {
        return hint;
    }
    let own = tree.depth(walk.get(tree, 0).0);
    let mut y = hint;
    loop {
        let dy = tree.depth(y);
        if dy >= depth || tree.flag(y) != SPLIT {
            return y;
        }
        // the digit of the string at depth dy + 1 (the walk's entry 0 is at `own`)
        let z = walk.get(tree, (own - dy - 1) as usize).1;
        y = tree.child0(y) + u32::from(1 - z);
    }
}

/// The affected triangle of the split of the triangle whose walk is `walk` (started at it),
/// from its hypotenuse hint: the hint resolved to the triangle's size, and the answer of
/// [`affected_triangle`] (the tests compare the two after random splits).
pub fn affected_by_hint(tree: &Tree, walk: &mut Ancestors) -> (u32, Option<u32>) {
    let t = walk.get(tree, 0).0;
    let y = resolve_hint(tree, walk, tree.hyp_hint(t), tree.depth(t));
    (y, (real(y) && tree.flag(y) == IN_SAMPLE).then_some(y))
}

/// STEPS 6–11 of the affected-triangle routine: from `i`, follow the complement of every
/// stored digit (last stored first), no further than the split triangle's own size; the first
/// leaf met is the answer if it is IN_SAMPLE.
fn descend_complement(tree: &Tree, mut i: u32, digit_buffer: &mut Vec<u8>) -> Option<u32> {
    while let Some(digit) = digit_buffer.pop() {
        i = if digit == 0 {
            tree.child1(i)
        } else {
            tree.child0(i)
        };
        match tree.flag(i) {
            IN_SAMPLE => return Some(i),
            SPLIT => {}
            _ => return None,
        }
    }
    None
}

#[inline]
fn is_neighbour_flag(flag: u8) -> bool {
    flag == IN_SAMPLE || flag == BOUNDARY
}

/// Stage 2: from divergence point `i` (whose digit is `a_k`), go to its sibling and follow the
/// mirror image of the digits after `a_k` (condition (13)), stopping at the first leaf; then
/// take one more forced digit (condition (11) or (12)) and hand over to Stage 3.
///
/// Slip 3: the printed `digit_counter`, `count` and `counter` are `digit_buffer.len()` (the
/// number of buffered digits) and a loop counter; STEPS 6–7 test the former.
fn stage2(tree: &Tree, i: u32, z_i: u8, digit_buffer: &[u8], visit: &mut impl FnMut(u32)) {
    // STEP 1: the sibling of i. The children of a split are adjacent (C1 = C0 + 1), so the
    // sibling needs no look-up.
    let mut j = if z_i == 1 { i - 1 } else { i + 1 };
    // STEPS 2–5
    let mut counter = digit_buffer.len();
    loop {
        match tree.flag(j) {
            SPLIT => {}
            flag => {
                if is_neighbour_flag(flag) {
                    visit(j);
                }
                return;
            }
        }
        if counter == 0 {
            break;
        }
        j = if digit_buffer[counter - 1] == 1 {
            tree.child0(j)
        } else {
            tree.child1(j)
        };
        counter -= 1;
    }
    let digit_count = digit_buffer.len();
    // STEP 6: k = n, so digit k+1 repeats digit k (condition (11)).
    if digit_count == 0 {
        j = if tree.digit(j) == 0 {
            tree.child0(j)
        } else {
            tree.child1(j)
        };
    }
    // STEP 7: n − k even and non-zero, so digit n+1 completes a pair: it differs from digit n
    // (condition (12)).
    if digit_count > 0 && digit_count % 2 == 0 {
        j = if tree.digit(j) == 0 {
            tree.child1(j)
        } else {
            tree.child0(j)
        };
    }
    // STEPS 8–9 (a no-op re-check of the same split element when n − k is odd)
    match tree.flag(j) {
        SPLIT => {}
        flag => {
            if is_neighbour_flag(flag) {
                visit(j);
            }
            return;
        }
    }
    // STEP 10
    stage3(tree, j, visit);
}

/// Stage 3: every leaf below `start` reached by '01' ("left") and '10' ("right") pairs, or by
/// the first digit of a pair, touches the given triangle along the divergence line. Depth-first,
/// left branches first, as the paper's four-mode walk.
fn stage3(tree: &Tree, start: u32, visit: &mut impl FnMut(u32)) {
    // Slip 2: `visited_start` and `visited_home` are one variable.
    let mut visited_home = 0u8;
    let mut mode = 0u8;
    let mut i = start;
    // Climb out of a finished right branch: go up pair by pair while the pair was '10' (its
    // last digit 0); if that stops below the start, the pair was '01' and the next branch to
    // search is the right one of the pair node above it.
    let climb = |mut i: u32| -> u32 {
        while i > start && tree.digit(i) == 0 {
            i = tree.parent(tree.parent(i));
        }
        if i > start {
            i = tree.parent(tree.parent(i));
        }
        i
    };
    loop {
        // STEP 2
        i = if mode == 0 || mode == 3 {
            tree.child0(i)
        } else {
            tree.child1(i)
        };
        let leaf = tree.flag(i) != SPLIT;
        // Erratum C: each branch that meets an un-split triangle counts it; the printed steps
        // never count. The only DISCARDED leaves reached here are voids (a split element
        // overlaps the sample, so the line it shares with the given triangle is inside it),
        // which are not neighbours: the flag is checked rather than assumed.
        if leaf && is_neighbour_flag(tree.flag(i)) {
            visit(i);
        }
        // STEPS 3–4.3. Slip 5: the final "otherwise let mode = …" belongs to the outer
        // `If F[i] ≠ SPLIT`; a leaf in mode 2 or 3 leaves the mode at 2 (or unchanged when the
        // climb ends at the start, which ends the search). Slip 1: STEP 4.3's `PP[[i]]` is
        // `P[P[i]]`.
        match (mode, leaf) {
            (0, true) => {
                i = tree.parent(i);
                mode = 2;
            }
            (0, false) => mode = 1,
            (1, true) => {
                i = tree.parent(tree.parent(i));
                mode = 2;
            }
            (1, false) => mode = 0,
            (2, true) => {
                i = climb(tree.parent(i));
                mode = 2;
            }
            (2, false) => mode = 3,
            (3, true) => {
                i = climb(tree.parent(tree.parent(i)));
                mode = 2;
            }
            (_, false) => mode = 0,
            _ => unreachable!(),
        }
        // STEP 5. Erratum D: the test is `i ≤ start` (back at the start), not `i < start`,
        // which never holds since the walk stays in start's subtree.
        if i <= start {
            visited_home += 1;
            // STEP 6: the upper and the lower branches are both done.
            if visited_home == 2 {
                return;
            }
        }
    }
}

/// The triangle that lies along the hypotenuse of in-sample leaf `t`, is at least as large and
/// is IN_SAMPLE: the only triangle whose co-ordination changes (by +1) when `t` splits.
/// BOUNDARY triangles return `None`: their co-ordination is not tracked.
pub fn affected_triangle(tree: &Tree, t: u32, digit_buffer: &mut Vec<u8>) -> Option<u32> {
    // STEP 1
    digit_buffer.clear();
    let mut i = t;
    let mut pair_index = 1u8;
    let mut pair_found = false;
    loop {
        // STEP 2. Erratum E: compare with the last digit stored, `digit_buffer[digit_count − 1]`;
        // the printed `digit_buffer[digit_count]` is a slot not yet written.
        if pair_index == 0 && tree.digit(i) == digit_buffer[digit_buffer.len() - 1] {
            pair_found = true;
        }
        // STEP 3
        digit_buffer.push(tree.digit(i));
        pair_index = 1 - pair_index;
        i = tree.parent(i);
        // STEP 4
        if i == MASTER || pair_found {
            break;
        }
    }
    // STEP 5
    if !pair_found {
        return None;
    }
    // STEPS 6–11
    descend_complement(tree, i, digit_buffer)
}

/// Beyond the master's hypotenuse: nothing.
const FAR: u32 = HINT_FAR;
/// The master's legs, `y = 0` and `x = 0`: the sample's base and left sides.
const SIDE: u32 = HINT_SIDE;

/// An element, not one of the sentinels [`FAR`] and [`SIDE`].
#[inline]
fn real(x: u32) -> bool {
    x != FAR && x != SIDE
}

/// The elements across the edges (H, LA, LB) of the children of split element `t` (digit 0,
/// then 1), from those across `t`'s own (`across`): each element of `t`'s size across an edge
/// that is split gives its child on that edge; a larger leaf (or `t`'s size and a leaf) stays
/// what the children meet there. Digit 0 is `(M; B, R)`: H = the parent's RB, LA = MB (half
/// of AB), LB = MR (the median); digit 1 is `(M; R, A)`: H = the parent's RA, LA = MR, LB = MA.
#[inline]
pub fn children_across<A: Arrays + ?Sized>(tree: &A, t: u32, across: [u32; 3]) -> [[u32; 3]; 2] {
    let depth = tree.depth(t);
    let child = |x: u32, second: bool| {
        if real(x) && tree.flag(x) == SPLIT && tree.depth(x) == depth {
            tree.child0(x) + u32::from(second)
        } else {
            x
        }
    };
    let c0 = tree.child0(t);
    let [h, la, lb] = across;
    [
        [child(lb, true), child(h, true), c0 + 1],
        [child(la, false), c0, child(h, false)],
    ]
}

/// Co-ordination of the in-sample leaf whose edges have `across` (as [`children_across`]
/// gives them): the IN_SAMPLE leaves (and, with `walls`, BOUNDARY leaves and one for an edge
/// on the base or left side, condition (14)) along its three edges. Across H is the other
/// element's H, across LA its LB, across LB its LA.
#[inline]
pub fn count_across<A: Arrays + ?Sized>(
    tree: &A,
    across: [u32; 3],
    walls: bool,
    descent: &mut Vec<(u32, u8)>,
) -> u32 {
    let mut c = u32::from(walls && across.contains(&SIDE));
    for (x, edge) in across.into_iter().zip([H, LB, LA]) {
        c += count_along(tree, x, edge, walls, descent);
    }
    c
}

/// IN_SAMPLE (and, with `walls`, BOUNDARY) leaves of `x`'s subtree, or `x` itself, a leaf,
/// that reach its edge `edge`.
fn count_along<A: Arrays + ?Sized>(
    tree: &A,
    x: u32,
    edge: u8,
    walls: bool,
    descent: &mut Vec<(u32, u8)>,
) -> u32 {
    if !real(x) {
        return 0;
    }
    let counted = |flag: u8| u32::from(flag == IN_SAMPLE || (walls && flag == BOUNDARY));
    let flag = tree.flag(x);
    if flag != SPLIT {
        return counted(flag);
    }
    descent.clear();
    descent.push((x, edge));
    let mut count = 0;
    while let Some((m, e)) = descent.pop() {
        let flag = tree.flag(m);
        if flag != SPLIT {
            count += counted(flag);
            continue;
        }
        let c0 = tree.child0(m);
        match e {
            // both children have half of the hypotenuse as a leg
            H => descent.extend([(c0, LA), (c0 + 1, LB)]),
            // a leg is the hypotenuse of one child
            LA => descent.push((c0 + 1, H)),
            _ => descent.push((c0, H)),
        }
    }
    count
}

/// Every in-sample leaf's co-ordination number in one walk down the tree, at a cost
/// proportional to the number of elements and contacts rather than to triangles × depth: the
/// answers of the paper's search (the tests check that they agree, leaf by leaf), found by
/// another route, for a sample rebuilt from its split sequence.
///
/// Each element carries, for each of its edges, the element of the same size across it in
/// the uniform triangulation of its level, or the larger leaf that covers that place, or one
/// of the master's sides ([`children_across`]). A leaf then counts the IN_SAMPLE and BOUNDARY
/// leaves along each edge: the larger leaf across it, or the leaves of the same-size element's
/// subtree that reach the edge, plus one for an edge on the base or left side
/// ([`count_across`]). What is across the hypotenuse is the element's exact hypotenuse hint.
///
/// [`Contacts::inside`] counts only the IN_SAMPLE leaves inside the sample, and nothing for
/// its sides: the part of a wrap-around boundary's co-ordination that does not cross a side
/// (the crossings are [`crate::wrap`]'s).
#[derive(Debug, Clone)]
pub struct Contacts {
    /// Elements still to visit, with the elements across their edges (H, LA, LB).
    stack: Vec<(u32, [u32; 3])>,
    descent: Vec<(u32, u8)>,
    /// The paper's sides: BOUNDARY leaves count, and so do the base and left sides.
    walls: bool,
}

impl Default for Contacts {
    fn default() -> Contacts {
        Contacts {
            stack: vec![Contacts::ROOT],
            descent: Vec::new(),
            walls: true,
        }
    }
}

impl Contacts {
    /// The walk of the subtree of `t` only, whose edges have `across` (as
    /// [`children_across`] gives them), counting as `walls` says ([`Contacts::inside`]).
    pub fn subtree(t: u32, across: [u32; 3], walls: bool) -> Contacts {
        Contacts {
            stack: vec![(t, across)],
            descent: Vec::new(),
            walls,
        }
    }

    /// The walk starts at the master, whose hypotenuse faces nothing and whose legs are the
    /// base and left sides.
    pub const ROOT: (u32, [u32; 3]) = (MASTER, [FAR, SIDE, SIDE]);

    /// In-sample neighbours only, nothing for the sides.
    pub fn inside() -> Contacts {
        Contacts {
            walls: false,
            ..Contacts::default()
        }
    }

    /// Walk on, appending `(element, co-ordination, hypotenuse hint)` for in-sample leaves
    /// and split elements (co-ordination 0), until `out` holds `max` entries; returns false
    /// once every element was visited.
    pub fn next_block<A: Arrays + ?Sized>(
        &mut self,
        tree: &A,
        out: &mut Vec<(u32, u32, u32)>,
        max: usize,
    ) -> bool {
        while let Some((t, across)) = self.stack.pop() {
            match tree.flag(t) {
                SPLIT => {
                    if t != MASTER {
                        out.push((t, 0, across[0]));
                    }
                    let [zero, one] = children_across(tree, t, across);
                    let c0 = tree.child0(t);
                    self.stack.push((c0 + 1, one));
                    self.stack.push((c0, zero));
                }
                IN_SAMPLE => {
                    let c = count_across(tree, across, self.walls, &mut self.descent);
                    out.push((t, c, across[0]));
                }
                _ => {}
            }
            if out.len() >= max {
                return true;
            }
        }
        false
    }
}

/// Adjacency of two leaves decided from their strings alone by conditions (11)–(13), with no
/// use of the tree: the reference the brute-force search is built on.
pub fn adjacent_by_strings(a: &[u8], b: &[u8]) -> bool {
    let common = a.len().min(b.len());
    // k: first differing digit (0-based index here).
    let Some(k) = (0..common).find(|&q| a[q] != b[q]) else {
        return false; // one is an ancestor of the other, or they are the same
    };
    let pattern = |s: &[u8]| {
        // (11): the digit after k repeats digit k.
        if k + 1 < s.len() && s[k + 1] != s[k] {
            return false;
        }
        // (12): pairs (k+2, k+3), (k+4, k+5), … differ.
        let mut q = k + 2;
        while q + 1 < s.len() {
            if s[q] == s[q + 1] {
                return false;
            }
            q += 2;
        }
        true
    };
    // (13): digits after k differ where both exist.
    pattern(a) && pattern(b) && (k + 1..common).all(|q| a[q] != b[q])
}

/// Condition (14) from the string alone: '00' or '01' followed by '01'/'10' pairs.
pub fn base_or_left_by_string(s: &[u8]) -> bool {
    let mut q = 2;
    while q + 1 < s.len() {
        if s[q] == s[q + 1] {
            return false;
        }
        q += 2;
    }
    true
}

/// Brute-force co-ordination of `t`: conditions (11)–(13) tested against every IN_SAMPLE or
/// BOUNDARY leaf, whose strings the caller supplies (`strings[e]` for element `e`, empty for
/// elements that are not leaves). The baseline the benches compare the search with.
pub fn brute_force_coordination(tree: &Tree, t: u32, strings: &[Vec<u8>]) -> u32 {
    let own = &strings[t as usize];
    let mut count = u32::from(base_or_left_by_string(own));
    for (e, s) in strings.iter().enumerate() {
        if e as u32 != t && is_neighbour_flag(tree.flag(e as u32)) && adjacent_by_strings(own, s) {
            count += 1;
        }
    }
    count
}
