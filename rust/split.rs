//! Fracture of one element (paper, "Calculating the probabilities"): the split orchestrated
//! above the tree ([`crate::tree`], which stores the arrays) and the grid ([`crate::grid`],
//! the plane's triangles or the block's tetrahedra, which knows their geometry).
//!
//! A [`Sample`] is a tree whose stored co-ordination numbers are current: it is made only by
//! deriving a grid or replaying a split sequence, both of which compute them, and it is
//! changed only by [`Sample::split`], which keeps them so. The samplers split through it, and
//! nothing here or above depends on the dimension: each verb is the tree's, checked, and the
//! grid's.

use crate::error::{Error, Result};
use crate::grid::{self, Grid};
use crate::tree::{Scene, Tree};
use crate::wrap::Boundary;

pub use crate::grid::Split;
pub use crate::pool::{in_own_pool, PARALLEL_FILL_ELEMENTS};

/// A tree with current co-ordination numbers, and its grid's part of the sample.
#[derive(Debug, Clone)]
pub struct Sample {
    tree: Tree,
    /// The seam between the dimensions ([`Grid`]): the plane's scratch space and wrap-around
    /// table, or the block's faces of the initial grid. Every verb below hands its work
    /// there, and nothing above the sample (samplers, formulations, record, state) depends on
    /// which.
    grid: Grid,
    /// The stored co-ordination numbers are kept (false when nothing reads them: with a = 0,
    /// eq. (1) does not depend on C, and a split skips the search; they are 0, and
    /// [`Sample::coordination`] computes them when asked).
    tracking: bool,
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

    /// The initial grid of `scene` (see [`grid::derive_grid`]), keeping the co-ordination numbers
    /// or not (`tracking`).
    pub fn build(scene: &Scene<'_>, boundary: Boundary, tracking: bool) -> Result<Sample> {
        Sample::from_tree(grid::derive_grid(scene)?, boundary, tracking)
    }

    /// A tree replayed from a saved split sequence (see [`Tree::replay`]), its co-ordination
    /// numbers recomputed for every leaf: nothing derived is taken from a file.
    pub fn from_split_sequence(
        scene: &Scene<'_>,
        splits: &[u32],
        boundary: Boundary,
        tracking: bool,
    ) -> Result<Sample> {
        let tree = grid::derive_grid(scene)?.replay(splits)?;
        Sample::from_tree(tree, boundary, tracking)
    }

    fn from_tree(mut tree: Tree, boundary: Boundary, tracking: bool) -> Result<Sample> {
        let mut grid = Grid::new(&tree, boundary)?;
        if tracking {
            grid.fill(&mut tree)?;
        }
        Ok(Sample {
            tree,
            grid,
            tracking,
        })
    }

    /// The grid's part of the sample (the seam between the dimensions).
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The three-dimensional part, for Kuhn tetrahedra (`None` in the plane).
    pub fn solid(&self) -> Option<&grid::Solid> {
        self.grid.solid()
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
        self.grid.coordination(&self.tree)
    }

    /// The sample's boundary.
    pub fn boundary(&self) -> Boundary {
        self.grid.boundary()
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
    /// co-ordination numbers, and add one to the co-ordination of each in-sample element
    /// across the split's halved edge (the plane's triangle on `t`'s hypotenuse) or faces
    /// (in 3-D) that is at least as large (paper, "Calculating the probabilities"), by the
    /// grid's geometry ([`Grid::split`]).
    #[inline]
    pub fn split(&mut self, t: u32) -> Result<Split> {
        self.tree.check_in_sample(t)?;
        if self.tree.depth(t) >= crate::tree::MAX_DIGITS {
            return Err(Error::parameter(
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
        self.grid.split(&mut self.tree, t)
    }

    /// Co-ordination number of in-sample leaf `t` by the paper's search (Stages 1–3), not the
    /// stored value (on a torus: the in-sample neighbours and the contacts across the wrap;
    /// in 3-D: the faces, found by the tree).
    pub fn search_coordination(&mut self, t: u32) -> Result<u32> {
        self.tree.check_in_sample(t)?;
        self.grid.search_coordination(&self.tree, t)
    }

    /// Neighbours of in-sample leaf `t` by the paper's search, in the order the search meets
    /// them, and whether `t` has an edge on the base or left side of the sample (which counts
    /// one). On a torus: the in-sample neighbours, then those across the wrap, once per
    /// contact (a neighbour met across two edges is listed twice), and no side counts
    /// (`false`). In 3-D: the in-sample neighbours once per contact, and whether a face lies
    /// on a side of the block (walls).
    pub fn neighbours(&mut self, t: u32) -> Result<(Vec<u32>, bool)> {
        self.tree.check_in_sample(t)?;
        self.grid.neighbours(&self.tree, t)
    }

    /// The in-sample triangle whose co-ordination rises when `t` splits, by the paper's own
    /// affected-triangle routine (the split uses the shared-walk version); on a torus, the
    /// one across the wrap when `t`'s hypotenuse lies on a side. In three dimensions a split
    /// can raise two tetrahedra, which one element cannot say: use [`Self::affected_elements`].
    pub fn affected_triangle(&mut self, t: u32) -> Result<Option<u32>> {
        self.tree.check_in_sample(t)?;
        self.grid.affected_triangle(&self.tree, t)
    }

    /// Every in-sample element whose co-ordination rises by one when `t` splits, before it
    /// does: the plane's affected triangle (none or one), or in three dimensions the
    /// tetrahedra across the two faces the split halves that are at least as large as `t`
    /// (none, one or two; the same one twice when both faces meet it across a periodic side).
    pub fn affected_elements(&mut self, t: u32) -> Result<Vec<u32>> {
        self.tree.check_in_sample(t)?;
        self.grid.affected_elements(&self.tree, t)
    }

    /// Bytes held by the arrays and the grid's tables and scratch space (capacity), for
    /// memory reports.
    pub fn heap_bytes(&self) -> usize {
        self.tree.heap_bytes() + self.grid.heap_bytes()
    }
}
