//! fractalcrush engine: the binary-triangle representation of a crushable granular sample
//! (Robertson, Bolton & McDowell 1997, *A numerical representation of fracturing granular
//! materials*, Int. J. Numer. Anal. Meth. Geomech. 21, 825–843).
//!
//! The engine is pure Rust. Python sees it through `python.rs` (behind the `python` feature, which
//! maturin turns on), and only through that module.
//!
//! - [`tree`]: the chronological arrays `P`, `C0`, `C1`, `Z`, `F` (kept as one 16-byte record
//!   per element), the derivation of the initial grid and `split`.
//! - [`search`]: the paper's neighbour search (Stages 1–3) and affected-triangle routine, with the
//!   corrections that make them agree with geometry, plus a brute-force reference.
//! - [`geometry`]: vertex positions from `P` and `Z` by the paper's recursion, in exact integer
//!   arithmetic.
//! - [`fracture`]: eq. (1) in log space, the paper's passes and increments.
//! - [`classes`]: the class sampler (a binomial draw per size/co-ordination class).
//! - [`quenched`]: strengths drawn once, and the exact event-driven compression.

pub mod classes;
pub mod error;
pub mod fracture;
pub mod geometry;
pub mod quenched;
pub mod search;
pub mod tree;

#[cfg(feature = "python")]
mod python;

pub use error::Error;
pub use tree::{Flag, Tree};
