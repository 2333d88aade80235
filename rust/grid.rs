//! The seam between the dimensions: a sample's grid is the paper's plane of triangles
//! ([`crate::plane`]) or a block of Kuhn tetrahedra ([`crate::kuhn`]), and [`Grid`] is the
//! one type behind which either sits, as deal.II's `Triangulation<dim>` or DUNE's grid
//! interface hide theirs. What differs between the two is here and below: the derivation of
//! the initial grid ([`derive_grid`]) and its sizes (the [`crate::tree::Metric`] it gives the
//! tree: `size(r)`, `d0`, the master's height), the geometry of a split, the neighbours
//! (co-ordination) and the affected elements, and the walk that gives every leaf its number
//! on a load. What is the same is above or below: the tree (the paper's arrays `P`, `C0`/`C1`,
//! `Z`, `F`, [`crate::tree`]) is shared, and the sample ([`crate::split`]), the samplers, the
//! record, the state and the replay are written once for both.
//!
//! Why an enum and not a trait: the dimension is known only at run time (from a parameter or
//! a saved file), and everything above the sample holds one `Sample` type, so a trait would
//! need either type parameters carried up through the engine, the state and the binding, or
//! a virtual call per split that keeps the plane's split (the hot loop of every 2-D run) from
//! being inlined into the samplers' loops. The enum costs one predictable branch per verb,
//! as the `Option` it replaces did (`benches/splits.rs --once` counts the instructions), and
//! each variant is a plain struct with the same verbs, in its own module: a different storage
//! of the arrays (compact records) changes [`crate::tree`] and the walks those modules make
//! through its accessors, not this dispatch.
//!
//! Arrows run down: `split` → `grid` → `plane`, `kuhn` → `search`, `wrap` → `tree`; the tree
//! calls none of them.

use crate::error::{Error, Result};
use crate::kuhn;
pub use crate::kuhn::Solid;
use crate::plane::{self, Plane};
use crate::tree::{Scene, Tree};
use crate::wrap::Boundary;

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

/// Derive the initial grid of `scene` (the paper's `i × j` squares of two triangles, or, with
/// `layers` > 0, `i × j × layers` cubes of six Kuhn tetrahedra), its initial elements given
/// their materials and those at its voids made voids; co-ordination numbers still 0. The one
/// place where a scene chooses its dimension.
pub fn derive_grid(scene: &Scene<'_>) -> Result<Tree> {
    let (i, j) = scene.grid;
    let mut tree = if scene.layers == 0 {
        plane::derive_grid(i, j)?
    } else {
        kuhn::derive_grid(i, j, scene.layers)?
    };
    tree.furnish(scene)?;
    Ok(tree)
}

/// Initial in-sample elements of a grid not yet derived (a saved state is checked against it
/// before its grid is built): `2 i j` triangles, or `6 i j k` tetrahedra for a block of `k`
/// layers of cubes ([`Tree::initial_count`] once derived).
pub fn initial_count(i: u32, j: u32, layers: u32) -> u64 {
    let cells = u64::from(i) * u64::from(j);
    if layers == 0 {
        2 * cells
    } else {
        6 * cells * u64::from(layers)
    }
}

/// A sample's side of the seam: the plane's part ([`Plane`]: the search's scratch space and
/// the wrap-around table) or the block's ([`Solid`]: what is across the faces of the initial
/// tetrahedra, and the split's scratch space). Each verb takes the tree it keeps; the callers
/// ([`crate::split::Sample`]) check that an element is an in-sample leaf first.
#[derive(Debug, Clone)]
pub enum Grid {
    Plane(Plane),
    Block(Solid),
}

impl Grid {
    /// The part for `tree` (a grid of either dimension) with `boundary`.
    pub fn new(tree: &Tree, boundary: Boundary) -> Result<Grid> {
        Ok(match tree.dimension() {
            2 => Grid::Plane(Plane::new(tree, boundary)?),
            _ => Grid::Block(Solid::new(tree, boundary)?),
        })
    }

    /// The three-dimensional part, for Kuhn tetrahedra (`None` in the plane).
    pub fn solid(&self) -> Option<&Solid> {
        match self {
            Grid::Plane(_) => None,
            Grid::Block(solid) => Some(solid),
        }
    }

    /// The sample's boundary.
    pub fn boundary(&self) -> Boundary {
        match self {
            Grid::Plane(plane) => plane.boundary(),
            Grid::Block(solid) => solid.boundary(),
        }
    }

    /// Give every in-sample leaf of `tree` its co-ordination number (a load, a new grid).
    pub fn fill(&mut self, tree: &mut Tree) -> Result<()> {
        match self {
            Grid::Plane(plane) => plane.fill(tree),
            Grid::Block(solid) => solid.fill(tree),
        }
    }

    /// The co-ordination number of every element of `tree`, computed now (for a tree whose
    /// stored numbers are not kept).
    pub fn coordination(&self, tree: &Tree) -> Result<Vec<u32>> {
        match self {
            Grid::Plane(plane) => plane.coordination(tree),
            Grid::Block(solid) => solid.coordination(tree),
        }
    }

    /// Split in-sample leaf `t`, keeping the co-ordination numbers current (the plane's
    /// [`Plane::split`], the block's [`Solid::split`]).
    #[inline]
    pub fn split(&mut self, tree: &mut Tree, t: u32) -> Result<Split> {
        match self {
            Grid::Plane(plane) => {
                let (children, affected) = plane.split(tree, t)?;
                Ok(Split {
                    children,
                    affected,
                    also: None,
                })
            }
            Grid::Block(solid) => split_block(solid, tree, t),
        }
    }

    /// Co-ordination of in-sample leaf `t` found now (the paper's search in the plane, the
    /// faces in 3-D), not the stored number.
    pub fn search_coordination(&mut self, tree: &Tree, t: u32) -> Result<u32> {
        match self {
            Grid::Plane(plane) => plane.search_coordination(tree, t),
            Grid::Block(solid) => Ok(solid.neighbours(tree, t).0),
        }
    }

    /// Neighbours of in-sample leaf `t` and whether a side counts ([`Plane::neighbours`]; in
    /// 3-D the in-sample neighbours once per contact, and whether a face lies on a side of
    /// the block, walls).
    pub fn neighbours(&mut self, tree: &Tree, t: u32) -> Result<(Vec<u32>, bool)> {
        match self {
            Grid::Plane(plane) => plane.neighbours(tree, t),
            Grid::Block(solid) => {
                let (c, found) = solid.neighbours(tree, t);
                let on_side = c as usize > found.len();
                Ok((found, on_side))
            }
        }
    }

    /// The plane's one affected triangle of `t`'s split ([`Plane::affected_triangle`]); an
    /// error in 3-D, where a split can raise two.
    pub fn affected_triangle(&mut self, tree: &Tree, t: u32) -> Result<Option<u32>> {
        match self {
            Grid::Plane(plane) => plane.affected_triangle(tree, t),
            Grid::Block(_) => Err(Error::WrongState {
                why: "affected_triangle is the plane's one affected triangle; a tetrahedron's \
                      split can raise two: use affected_elements"
                    .into(),
            }),
        }
    }

    /// Every in-sample element whose co-ordination rises by one when `t` splits, before it
    /// does (none or one in the plane; none, one or two in 3-D).
    pub fn affected_elements(&mut self, tree: &Tree, t: u32) -> Result<Vec<u32>> {
        match self {
            Grid::Plane(plane) => Ok(plane.affected_triangle(tree, t)?.into_iter().collect()),
            Grid::Block(solid) => Ok(solid.affected(tree, t).into_iter().flatten().collect()),
        }
    }

    /// Bytes held (capacity), for memory reports.
    pub fn heap_bytes(&self) -> usize {
        match self {
            Grid::Plane(plane) => plane.heap_bytes(),
            Grid::Block(solid) => solid.heap_bytes(),
        }
    }
}

/// The split of a tetrahedron ([`Solid::split`]), out of line so that the plane's split, the
/// hot loop of every 2-D run, compiles as it did before the third dimension.
#[inline(never)]
fn split_block(solid: &mut Solid, tree: &mut Tree, t: u32) -> Result<Split> {
    let (children, [affected, also]) = solid.split(tree, t)?;
    Ok(Split {
        children,
        affected,
        also,
    })
}
