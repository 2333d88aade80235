//! Fracture of one triangle (paper, "Calculating the probabilities"): the split orchestrated
//! above the tree ([`crate::tree`], which stores the arrays) and the search
//! ([`crate::search`], which answers queries over them).
//!
//! A [`Sample`] is a tree whose stored co-ordination numbers are current: it is made only by
//! deriving a grid or replaying a split sequence, both of which compute them, and it is
//! changed only by [`Sample::split`], which keeps them so. The samplers split through it.

use crate::error::{push_grow, try_grow, Result};
use crate::kuhn::Solid;
use crate::search::{self, Scratch};
use crate::tree::{Arrays, Scene, Shared, Tree, IN_SAMPLE, SPLIT};
use crate::wrap::{Boundary, Wrap, WrapScratch};

/// What one split did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Split {
    /// The children, digit 0 then digit 1.
    pub children: (u32, u32),
    /// The in-sample triangle whose co-ordination rose by one, if any.
    pub affected: Option<u32>,
    /// In three dimensions a split halves two faces: the second in-sample tetrahedron whose
    /// co-ordination rose by one (by two when it is `affected` too, across a periodic side),
    /// if any. Always `None` in the plane.
    pub also: Option<u32>,
}

impl Split {
    /// Every in-sample element whose co-ordination rose, once each, with the rise (1, or 2
    /// when `also` is `affected`).
    #[inline]
    pub fn raised(&self) -> impl Iterator<Item = (u32, u32)> {
        let twice = self.also.is_some() && self.also == self.affected;
        let first = self.affected.map(|a| (a, 1 + u32::from(twice)));
        first
            .into_iter()
            .chain(self.also.filter(|_| !twice).map(|b| (b, 1)))
    }
}

/// A tree with current co-ordination numbers, and the search's scratch space.
#[derive(Debug, Clone)]
pub struct Sample {
    tree: Tree,
    scratch: Scratch,
    /// The wrap-around table, for a periodic boundary only (walls need none).
    wrap: Option<Wrap>,
    wrap_scratch: WrapScratch,
    /// The stored co-ordination numbers are kept (false when nothing reads them: with a = 0,
    /// eq. (1) does not depend on C, and a split skips the search; they are 0, and
    /// [`Sample::coordination`] computes them when asked).
    tracking: bool,
    /// The seam between the dimensions: `None` for the paper's triangles, the faces of the
    /// initial grid and the search's scratch for Kuhn tetrahedra ([`crate::kuhn`]). Every
    /// verb below goes one way or the other here, and nothing above the sample (samplers,
    /// formulations, record, state) depends on which.
    solid: Option<Box<Solid>>,
}

impl Sample {
    /// The initial `i × j` grid with the paper's walls, co-ordination numbers found by the
    /// search.
    pub fn new(i: u32, j: u32) -> Result<Sample> {
        Sample::with_boundary(i, j, Boundary::Walls)
    }

    /// The initial `i × j` grid with the given boundary.
    pub fn with_boundary(i: u32, j: u32, boundary: Boundary) -> Result<Sample> {
        Sample::with_scene(i, j, &[], boundary)
    }

    /// The initial `i × j` grid with the given boundary and the initial triangles at
    /// `voids` made voids (see [`Tree::make_voids`]).
    pub fn with_scene(i: u32, j: u32, voids: &[u32], boundary: Boundary) -> Result<Sample> {
        let scene = Scene {
            voids,
            ..Scene::grid(i, j)
        };
        Sample::build(&scene, boundary, true)
    }

    /// The initial grid of `scene` (see [`Tree::scene`]), keeping the co-ordination numbers or
    /// not (`tracking`).
    pub fn build(scene: &Scene<'_>, boundary: Boundary, tracking: bool) -> Result<Sample> {
        Sample::from_tree(Tree::scene(scene)?, boundary, tracking)
    }

    /// A tree replayed from a saved split sequence (see [`Tree::from_split_sequence`]), its
    /// co-ordination numbers recomputed by the search for every leaf: nothing derived is
    /// taken from a file.
    pub fn from_split_sequence(
        scene: &Scene<'_>,
        splits: &[u32],
        boundary: Boundary,
        tracking: bool,
    ) -> Result<Sample> {
        let tree = Tree::from_split_sequence(scene, splits)?;
        Sample::from_tree(tree, boundary, tracking)
    }

    fn from_tree(mut tree: Tree, boundary: Boundary, tracking: bool) -> Result<Sample> {
        if tree.dimension() == 3 {
            let mut solid = Solid::new(&tree, boundary == Boundary::Periodic)?;
            if tracking {
                solid.fill(&mut tree)?;
            }
            return Ok(Sample {
                tree,
                scratch: Scratch::default(),
                wrap: None,
                wrap_scratch: WrapScratch::default(),
                tracking,
                solid: Some(Box::new(solid)),
            });
        }
        let wrap = match boundary {
            Boundary::Walls => None,
            Boundary::Periodic => Some(Wrap::new(&tree)?),
        };
        if tracking {
            fill_coordination(&mut tree, wrap.as_ref())?;
        }
        Ok(Sample {
            tree,
            scratch: Scratch::default(),
            wrap,
            wrap_scratch: WrapScratch::default(),
            tracking,
            solid: None,
        })
    }

    /// The three-dimensional part, for Kuhn tetrahedra (`None` in the plane).
    pub fn solid(&self) -> Option<&Solid> {
        self.solid.as_deref()
    }

    /// Whether the stored co-ordination numbers are kept (see the field).
    pub fn tracking(&self) -> bool {
        self.tracking
    }

    /// The co-ordination number of every element (0 for those not in the sample): the stored
    /// numbers, or, when they are not kept, computed now by one walk down the tree (as on a
    /// restore), costing a vector of the elements and the walk.
    pub fn coordination(&self) -> Result<Vec<u32>> {
        if self.tracking {
            return self.tree.coordination();
        }
        if let Some(solid) = &self.solid {
            // a copy that keeps the numbers, filled by the walk from the initial grid
            let mut tree = self.tree.clone();
            solid.clone().fill(&mut tree)?;
            return tree.coordination();
        }
        let mut out = Vec::new();
        try_grow(&mut out, self.tree.len())?;
        out.resize(self.tree.len(), 0);
        let walk = match self.wrap {
            Some(_) => search::Contacts::inside(),
            None => search::Contacts::default(),
        };
        let tree = &self.tree;
        blocks(tree, walk, &mut |t, c, _| {
            if tree.flag(t) == IN_SAMPLE {
                out[t as usize] = c
            }
        })?;
        if let Some(wrap) = &self.wrap {
            wrap.fill(&self.tree, &mut |t| out[t as usize] += 1)?;
        }
        Ok(out)
    }

    /// The sample's boundary.
    pub fn boundary(&self) -> Boundary {
        if self.wrap.is_some() || self.solid.as_ref().is_some_and(|s| !s.walls()) {
            Boundary::Periodic
        } else {
            Boundary::Walls
        }
    }

    /// The arrays (read only: only [`Sample::split`] changes them).
    #[inline]
    pub fn tree(&self) -> &Tree {
        &self.tree
    }

    /// Reserve room for `k` in-sample triangles (see [`Tree::reserve_for`]).
    pub fn reserve_for(&mut self, k: u64) -> Result<()> {
        self.tree.reserve_for(k)
    }

    /// Fracture in-sample leaf `t`: append its two children (digit 0, then 1), give them their
    /// co-ordination numbers, and add one to the co-ordination of the triangle on `t`'s
    /// hypotenuse that is at least as large, if it is in the sample (paper, "Calculating the
    /// probabilities"). The answers are the paper's search's and its affected-triangle
    /// routine's (the tests check them after random splits, and debug builds at every split),
    /// found without them: what is across `t`'s edges comes from the hypotenuse hints
    /// (`Sample::neighbourhood`), and each child counts the leaves along its edges
    /// ([`search::count_across`], the walk a load uses), so a split reads `t`'s ancestors
    /// only as far as a hint is out of date.
    pub fn split(&mut self, t: u32) -> Result<Split> {
        self.tree.check_in_sample(t)?;
        if self.tree.depth(t) >= crate::tree::MAX_DIGITS {
            return Err(crate::error::Error::parameter(
                "string length",
                format!("at most {} digits", crate::tree::MAX_DIGITS),
                format!("a split of element {t}, which already has that many"),
            ));
        }
        if !self.tracking {
            // nothing reads co-ordination: no search, and no one is affected
            let children = self.tree.append_children(t)?;
            self.tree.mark_split(t);
            return Ok(Split {
                children,
                affected: None,
                also: None,
            });
        }
        if let Some(solid) = &mut self.solid {
            return split_solid(solid, &mut self.tree, t);
        }
        let walls = self.wrap.is_none();
        // The affected triangle: across t's hypotenuse, at least as large, in the sample; on a
        // torus, when t's hypotenuse lies on a side, the one across the wrap holding all of it.
        let (across, affected) = self.neighbourhood(t);
        let affected = match (affected, &self.wrap) {
            (None, Some(wrap)) => wrap.affected(&self.tree, t, &mut self.wrap_scratch)?,
            _ => affected,
        };
        let (a, b) = self.tree.append_children(t)?;
        self.tree.mark_split(t);
        let tree = &mut self.tree;
        tree.set_hyp_hint(t, across[0]);
        let children = search::children_across(&*tree, t, across);
        for (child, across) in [a, b].into_iter().zip(children) {
            tree.set_hyp_hint(child, across[0]);
            let mut c = search::count_across(&*tree, across, walls, &mut self.scratch.descent);
            if let Some(wrap) = &self.wrap {
                wrap.contacts(tree, child, &mut self.wrap_scratch, &mut |_| c += 1)?;
            }
            debug_assert_eq!(c, {
                let (found, base_or_left) = search_neighbours(tree, child, &self.wrap);
                found + u32::from(walls && base_or_left)
            });
            tree.set_coordination(child, c);
        }
        Ok(self.raise_affected((a, b), affected))
    }

    /// What is across the edges (H, LA, LB) of in-sample leaf `t`, each the element of `t`'s
    /// size there or the larger leaf that covers the place (or a sentinel for the master's
    /// sides), and the affected triangle of its split by the tree alone (the in-sample leaf
    /// across the hypotenuse, if any). The hypotenuse is `t`'s hint resolved to its size
    /// ([`Tree::hyp_hint`]); the leg that is the median of the parent has the sibling; the leg
    /// that is half of the parent's hypotenuse has the parent's hint, resolved one digit
    /// further (their strings scan alike up to the divergence point of the affected-triangle
    /// routine, so the complement of `t`'s digits leads down from either). No search: a walk
    /// of `t`'s ancestors only as far as a hint is out of date.
    fn neighbourhood(&mut self, t: u32) -> ([u32; 3], Option<u32>) {
        let tree = &self.tree;
        let chain = &mut self.scratch.chain;
        chain.start(tree, t);
        let (h, affected) = search::affected_by_hint(tree, chain);
        let depth = tree.depth(t);
        let outer = search::resolve_hint(tree, chain, tree.hyp_hint(tree.parent(t)), depth);
        let across = if tree.digit(t) == 0 {
            // (M; B, R) of the parent: LA = MB, half of its hypotenuse; LB = MR, the median
            [h, outer, t + 1]
        } else {
            // (M; R, A): LA = MR, the median; LB = MA
            [h, t - 1, outer]
        };
        (across, affected)
    }

    /// The affected triangle's co-ordination rises by one (it now touches both halves of the
    /// split triangle's hypotenuse).
    #[inline(always)]
    fn raise_affected(&mut self, children: (u32, u32), affected: Option<u32>) -> Split {
        if let Some(x) = affected {
            let c = self.tree.coordination_of(x) + 1;
            self.tree.set_coordination(x, c);
        }
        Split {
            children,
            affected,
            also: None,
        }
    }

    /// Co-ordination number of in-sample leaf `t` by the paper's search (Stages 1–3), not the
    /// stored value (on a torus: the in-sample neighbours and the contacts across the wrap).
    pub fn search_coordination(&mut self, t: u32) -> Result<u32> {
        self.tree.check_in_sample(t)?;
        if let Some(solid) = &mut self.solid {
            return Ok(solid.neighbours(&self.tree, t).0);
        }
        if self.wrap.is_some() {
            return Ok(self.neighbours(t)?.0.len() as u32);
        }
        Ok(search::coordination(
            &self.tree,
            t,
            &mut self.scratch.digits,
        ))
    }

    /// Neighbours of in-sample leaf `t` by the paper's search, in the order the search meets
    /// them, and whether `t` has an edge on the base or left side of the sample (which counts
    /// one). On a torus: the in-sample neighbours, then those across the wrap, once per
    /// contact (a neighbour met across two edges is listed twice), and no side counts
    /// (`false`).
    pub fn neighbours(&mut self, t: u32) -> Result<(Vec<u32>, bool)> {
        self.tree.check_in_sample(t)?;
        if let Some(solid) = &mut self.solid {
            // in 3-D: the in-sample neighbours, once per contact, and whether a face lies on a
            // side of the block (walls)
            let (c, found) = solid.neighbours(&self.tree, t);
            return Ok((found.clone(), c as usize > found.len()));
        }
        let mut found = Vec::new();
        let tree = &self.tree;
        let base_or_left = search::search(tree, t, &mut self.scratch.digits, &mut |j| {
            if self.wrap.is_none() || tree.flag(j) == IN_SAMPLE {
                found.push(j)
            }
        });
        let Some(wrap) = &self.wrap else {
            return Ok((found, base_or_left));
        };
        let mut across = Vec::new();
        wrap.contacts(tree, t, &mut self.wrap_scratch, &mut |j| across.push(j))?;
        try_grow(&mut found, across.len())?;
        found.extend(across);
        Ok((found, false))
    }

    /// The in-sample triangle whose co-ordination rises when `t` splits, by the paper's own
    /// affected-triangle routine (the split uses the shared-walk version); on a torus, the
    /// one across the wrap when `t`'s hypotenuse lies on a side. In three dimensions a split
    /// can raise two tetrahedra, which one element cannot say: use [`Self::affected_elements`].
    pub fn affected_triangle(&mut self, t: u32) -> Result<Option<u32>> {
        self.tree.check_in_sample(t)?;
        if self.solid.is_some() {
            return Err(crate::error::Error::WrongState {
                why: "affected_triangle is the plane's one affected triangle; a tetrahedron's \
                      split can raise two: use affected_elements"
                    .into(),
            });
        }
        let inside = search::affected_triangle(&self.tree, t, &mut self.scratch.digits);
        match (&self.wrap, inside) {
            (Some(wrap), None) => wrap.affected(&self.tree, t, &mut self.wrap_scratch),
            _ => Ok(inside),
        }
    }

    /// Every in-sample element whose co-ordination rises by one when `t` splits, before it
    /// does: the plane's affected triangle (none or one), or in three dimensions the
    /// tetrahedra across the two faces the split halves that are at least as large as `t`
    /// (none, one or two; the same one twice when both faces meet it across a periodic side).
    pub fn affected_elements(&mut self, t: u32) -> Result<Vec<u32>> {
        if let Some(solid) = &mut self.solid {
            self.tree.check_in_sample(t)?;
            return Ok(solid
                .affected(&self.tree, t)
                .into_iter()
                .flatten()
                .collect());
        }
        Ok(self.affected_triangle(t)?.into_iter().collect())
    }

    /// Bytes held by the arrays and the scratch space (capacity), for memory reports.
    pub fn heap_bytes(&self) -> usize {
        self.tree.heap_bytes()
            + self.scratch.digits.capacity()
            + self.wrap.as_ref().map_or(0, Wrap::heap_bytes)
            + self.solid.as_ref().map_or(0, |s| s.heap_bytes())
    }
}

/// The split of a tetrahedron ([`crate::kuhn::Solid::split`]), out of line so that the
/// plane's split, the hot loop of every 2-D run, compiles as it did before the third
/// dimension (the instruction counts of `benches/splits.rs` are unchanged).
#[inline(never)]
fn split_solid(solid: &mut Solid, tree: &mut Tree, t: u32) -> Result<Split> {
    let (children, [affected, also]) = solid.split(tree, t)?;
    Ok(Split {
        children,
        affected,
        also,
    })
}

/// The paper's search for in-sample leaf `t` (with, on a torus, the contacts across the wrap
/// and in-sample neighbours only): the number of neighbours and whether `t` lies on the base
/// or left side. The debug builds check every split's counts against it.
fn search_neighbours(tree: &Tree, t: u32, wrap: &Option<Wrap>) -> (u32, bool) {
    let mut digits = Vec::new();
    let mut found = 0u32;
    let base_or_left = search::search(tree, t, &mut digits, &mut |j| {
        found += u32::from(wrap.is_none() || tree.flag(j) == IN_SAMPLE)
    });
    if let Some(wrap) = wrap {
        let mut ws = WrapScratch::default();
        wrap.contacts(tree, t, &mut ws, &mut |_| found += 1)
            .expect("contacts of an in-sample leaf");
    }
    (found, base_or_left)
}

/// Leaves answered per block by [`fill_coordination`]: their numbers wait in a buffer of this
/// size (12 bytes each) before they are stored.
const FILL_BLOCK: usize = 1 << 16;

/// Give every in-sample leaf its co-ordination number, by one walk down the tree
/// ([`search::Contacts`], which the tests check against the paper's search leaf by leaf); on a
/// torus the in-sample contacts, then those across the wrap ([`Wrap::fill`]).
fn fill_coordination(tree: &mut Tree, wrap: Option<&Wrap>) -> Result<()> {
    fill_parallel(tree, wrap.is_none())?;
    if let Some(wrap) = wrap {
        let mut across = Vec::new();
        let mut failed = Ok(());
        wrap.fill(tree, &mut |t| {
            if failed.is_ok() {
                failed = push_grow(&mut across, t, 1024);
            }
        })?;
        failed?;
        for t in across {
            let c = tree.coordination_of(t) + 1;
            tree.set_coordination(t, c);
        }
    }
    Ok(())
}

/// Subtrees the walk of [`fill_parallel`] is shared out in (rayon's threads take them in
/// turn, so a few large ones and many small ones keep both cores busy).
const FILL_TASKS: usize = 4096;

/// [`search::Contacts`]'s walk, the top of the tree serially (breadth first, until the
/// frontier holds [`FILL_TASKS`] subtrees or only leaves), then the subtrees of the frontier
/// in parallel, each thread storing its own elements' numbers and hints through
/// [`crate::tree::Shared`]. Every element's numbers depend on the tree alone, not on the
/// order of the walk: the result is the serial walk's (a test compares them).
fn fill_parallel(tree: &mut Tree, walls: bool) -> Result<()> {
    use rayon::prelude::*;
    let mut level = Vec::new();
    push_grow(&mut level, search::Contacts::ROOT, 1)?;
    while level.len() < FILL_TASKS && level.iter().any(|&(t, _)| tree.flag(t) == SPLIT) {
        let mut next = Vec::new();
        try_grow(&mut next, 2 * level.len())?;
        for &(t, across) in &level {
            if tree.flag(t) != SPLIT {
                next.push((t, across));
                continue;
            }
            if t != crate::tree::MASTER {
                tree.set_hyp_hint(t, across[0]);
            }
            let c0 = tree.child0(t);
            let [zero, one] = search::children_across(&*tree, t, across);
            next.extend([(c0, zero), (c0 + 1, one)]);
        }
        level = next;
    }
    let elements = tree.len();
    let shared = Shared::new(tree);
    let subtree = |&(t, across): &(u32, [u32; 3])| {
        let mut walk = search::Contacts::subtree(t, across, walls);
        let mut block = Vec::with_capacity(1024);
        let mut max = 0;
        loop {
            block.clear();
            let more = walk.next_block(&shared, &mut block, 1024);
            for &(e, c, hint) in &block {
                if shared.flag(e) == SPLIT {
                    shared.set_split_hint(e, hint);
                } else {
                    shared.set_leaf(e, c, hint);
                    max = max.max(c);
                }
            }
            if !more {
                return max;
            }
        }
    };
    // A small tree is walked on this thread alone, a large one on a pool of its own
    // ([`in_own_pool`]; on this thread should its threads not start).
    let parallel = || in_own_pool(|| level.par_iter().map(subtree).max());
    let max = if elements < PARALLEL_FILL_ELEMENTS {
        level.iter().map(subtree).max()
    } else {
        parallel().unwrap_or_else(|| level.iter().map(subtree).max())
    }
    .unwrap_or(0);
    tree.raise_max_coordination(max);
    Ok(())
}

/// `work` on a pool of threads made for it and ended with it (rayon's `build_scoped` joins
/// them before it returns), so that no thread of the engine outlives a call: a process that
/// forks afterwards (the command line draws a figure so) forks only the threads it knows of.
/// `None` if the threads could not be started (the caller then does the work on its own).
/// Rayon's parallel iterators inside `work` run on this pool, never on a global one.
pub(crate) fn in_own_pool<R: Send>(work: impl FnOnce() -> R + Send) -> Option<R> {
    rayon::ThreadPoolBuilder::new()
        .build_scoped(|thread| thread.run(), |pool| pool.install(work))
        .ok()
}

/// Elements below which a load's walk of the tree (the co-ordination numbers and hints) runs
/// on one thread: starting threads would cost more than they save.
pub const PARALLEL_FILL_ELEMENTS: usize = 1 << 18;

/// Every in-sample leaf's number and every split element's and in-sample leaf's hypotenuse
/// hint by `walk`, handed to `set` block by block.
fn blocks(
    tree: &Tree,
    mut walk: search::Contacts,
    set: &mut impl FnMut(u32, u32, u32),
) -> Result<()> {
    let mut block = Vec::new();
    try_grow(&mut block, FILL_BLOCK)?;
    loop {
        block.clear();
        let more = walk.next_block(tree, &mut block, FILL_BLOCK);
        for &(t, c, hint) in &block {
            set(t, c, hint);
        }
        if !more {
            return Ok(());
        }
    }
}
