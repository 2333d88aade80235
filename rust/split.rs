//! Fracture of one triangle (paper, "Calculating the probabilities"): the split orchestrated
//! above the tree ([`crate::tree`], which stores the arrays) and the search
//! ([`crate::search`], which answers queries over them).
//!
//! A [`Sample`] is a tree whose stored co-ordination numbers are current: it is made only by
//! deriving a grid or replaying a split sequence, both of which compute them, and it is
//! changed only by [`Sample::split`], which keeps them so. The samplers split through it.

use crate::error::{try_grow, Result};
use crate::search::{self, Scratch};
use crate::tree::Tree;

/// What one split did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Split {
    /// The children, digit 0 then digit 1.
    pub children: (u32, u32),
    /// The in-sample triangle whose co-ordination rose by one, if any.
    pub affected: Option<u32>,
}

/// A tree with current co-ordination numbers, and the search's scratch space.
#[derive(Debug, Clone)]
pub struct Sample {
    tree: Tree,
    scratch: Scratch,
}

impl Sample {
    /// The initial `i × j` grid, co-ordination numbers found by the search.
    pub fn new(i: u32, j: u32) -> Result<Sample> {
        Sample::from_tree(Tree::new(i, j)?)
    }

    /// A tree replayed from a saved split sequence (see [`Tree::from_split_sequence`]), its
    /// co-ordination numbers recomputed by the search for every leaf: nothing derived is
    /// taken from a file.
    pub fn from_split_sequence(i: u32, j: u32, splits: &[u32]) -> Result<Sample> {
        Sample::from_tree(Tree::from_split_sequence(i, j, splits)?)
    }

    fn from_tree(mut tree: Tree) -> Result<Sample> {
        fill_coordination(&mut tree)?;
        Ok(Sample {
            tree,
            scratch: Scratch::default(),
        })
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
    /// co-ordination numbers by the search, and add one to the co-ordination of the triangle on
    /// `t`'s hypotenuse that is at least as large, if it is in the sample (paper, "Calculating
    /// the probabilities"). The three searches share one walk of `t`'s ancestors.
    pub fn split(&mut self, t: u32) -> Result<Split> {
        self.tree.check_in_sample(t)?;
        if self.tree.depth(t) >= crate::tree::MAX_DIGITS {
            return Err(crate::error::Error::parameter(
                "string length",
                format!("at most {} digits", crate::tree::MAX_DIGITS),
                format!("a split of element {t}, which already has that many"),
            ));
        }
        let Scratch { digits, chain } = &mut self.scratch;
        chain.start(&self.tree, t);
        let affected = search::affected_from(&self.tree, chain, digits);
        let (a, b) = self.tree.append_children(t)?;
        self.tree.mark_split(t);
        for (child, digit) in [(a, 0u8), (b, 1u8)] {
            let c = search::coordination_of_child(&self.tree, (child, digit), chain, digits);
            self.tree.set_coordination(child, c);
        }
        if let Some(x) = affected {
            let c = self.tree.coordination_of(x) + 1;
            self.tree.set_coordination(x, c);
        }
        Ok(Split {
            children: (a, b),
            affected,
        })
    }

    /// Co-ordination number of in-sample leaf `t` by the paper's search (Stages 1–3), not the
    /// stored value.
    pub fn search_coordination(&mut self, t: u32) -> Result<u32> {
        self.tree.check_in_sample(t)?;
        Ok(search::coordination(
            &self.tree,
            t,
            &mut self.scratch.digits,
        ))
    }

    /// Neighbours of in-sample leaf `t` by the paper's search, in the order the search meets
    /// them, and whether `t` has an edge on the base or left side of the sample.
    pub fn neighbours(&mut self, t: u32) -> Result<(Vec<u32>, bool)> {
        self.tree.check_in_sample(t)?;
        let mut found = Vec::new();
        let base_or_left = search::search(&self.tree, t, &mut self.scratch.digits, &mut |j| {
            found.push(j)
        });
        Ok((found, base_or_left))
    }

    /// The in-sample triangle whose co-ordination rises when `t` splits, by the paper's own
    /// affected-triangle routine (the split uses the shared-walk version).
    pub fn affected_triangle(&mut self, t: u32) -> Result<Option<u32>> {
        self.tree.check_in_sample(t)?;
        Ok(search::affected_triangle(
            &self.tree,
            t,
            &mut self.scratch.digits,
        ))
    }

    /// Bytes held by the arrays and the scratch space (capacity), for memory reports.
    pub fn heap_bytes(&self) -> usize {
        self.tree.heap_bytes() + self.scratch.digits.capacity()
    }
}

/// Leaves answered per block by [`fill_coordination`]: their numbers wait in a buffer of this
/// size (8 bytes each) before they are stored.
const FILL_BLOCK: usize = 1 << 16;

/// Give every in-sample leaf its co-ordination number, by one walk down the tree
/// ([`search::Contacts`], which the tests check against the paper's search leaf by leaf).
fn fill_coordination(tree: &mut Tree) -> Result<()> {
    let mut walk = search::Contacts::default();
    let mut block = Vec::new();
    try_grow(&mut block, FILL_BLOCK)?;
    loop {
        block.clear();
        let more = walk.next_block(tree, &mut block, FILL_BLOCK);
        for &(t, c) in &block {
            tree.set_coordination(t, c);
        }
        if !more {
            return Ok(());
        }
    }
}
