//! fractalcrush engine: the binary-triangle representation of a crushable granular sample
//! (Robertson, Bolton & McDowell 1997, *A numerical representation of fracturing granular
//! materials*, Int. J. Numer. Anal. Meth. Geomech. 21, 825–843).
//!
//! The engine is pure Rust. Python sees it through `python.rs` (behind the `python` feature, which
//! maturin turns on), and only through that module, which converts types and errors.
//!
//! Each module uses only those listed above it (no circles):
//!
//! - [`error`]: the one error type.
//! - [`weibull`]: eq. (1), `Ps = exp(−(d/d0)² (σ/σ0)^m / (C−2)^a)`, in log space.
//! - [`tree`]: the chronological arrays `P`, `C0`, `C1`, `Z`, `F` of "Representation of
//!   triangles" (one 16-byte record per element), shared by both dimensions: the replay of a
//!   split sequence, materials and voids, sizes by the grid's [`tree::Metric`].
//! - [`pool`]: a pool of threads made for one piece of work and ended with it.
//! - [`material`]: per-triangle materials (the discussion's second scene): the distinct sets
//!   of eq. (1)'s parameters, indexed by a byte of each element's record.
//! - [`search`]: "Searching for adjacent triangles" (Stages 1–3) and the affected-triangle
//!   routine of "Calculating the probabilities", with the corrections that make them agree with
//!   geometry, plus a brute-force reference: queries that change nothing.
//! - [`wrap`]: wrap-around boundaries (the discussion's first scene): the contacts across
//!   the sides of a periodic sample, by walking the arrays from the initial grid's sides.
//! - [`geometry`]: "Orientation and position": vertices from `P` and `Z` in exact integers.
//! - [`plane`]: the paper's plane: the "Derivation of the initial grid" of triangles, their
//!   sizes, and the split that keeps the stored co-ordination numbers current through each
//!   element's hypotenuse hint and the contacts along the children's edges (the search's
//!   answers, which the tests check), and the load's walk on every core.
//! - [`kuhn`]: the model in three dimensions: Kuhn tetrahedra bisected from one master
//!   tetrahedron in the same arrays, their initial block, sizes, vertices, face neighbours
//!   and split.
//! - [`grid`]: the seam between the dimensions: one type, the plane or the block, behind
//!   which each verb (derive, split, neighbours, affected, fill) goes one way or the other.
//! - [`split`]: the sample: a tree with current co-ordination numbers, the same for both
//!   dimensions, changed only by the fracture of one element.
//! - [`outcome`]: what a pass or an increment did (`B_r` of eq. (9)).
//! - [`paper`]: the paper's pass (one uniform draw per triangle).
//! - [`classes`]: the class sampler (one binomial draw per size/co-ordination class).
//! - [`quenched`]: strengths drawn once, and the exact event-driven compression.
//! - [`raster`]: Figure 12 as a picture: each pixel takes the size order or co-ordination of
//!   the triangle under it, scan-converted from exact vertices.
//! - [`record`]: the per-increment record of a compression.
//! - [`engine`]: the run: parameters, formulation, stress stepping and stopping rules.
//! - [`state`]: the saved state (one schema of plain arrays), and its validation on restore.
//! - [`replay`]: the sample as it was after any increment, from the split sequence.

pub mod classes;
pub mod compression;
pub mod engine;
pub mod error;
pub mod geometry;
pub mod grid;
pub mod kuhn;
pub mod material;
pub mod outcome;
pub mod paper;
pub mod plane;
pub mod pool;
pub mod quenched;
pub mod raster;
pub mod record;
pub mod replay;
pub mod search;
pub mod split;
pub mod state;
pub mod tree;
pub mod weibull;
pub mod wrap;

#[cfg(feature = "python")]
mod python;

pub use compression::Stop;
pub use engine::{Config, Engine};
pub use error::Error;
pub use tree::{Flag, Tree};
