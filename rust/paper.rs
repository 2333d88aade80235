//! The paper's pass (the description after eq. (10)): one uniform draw per in-sample
//! triangle, selected if `u > Ps` of eq. (1), the selected triangles split at the end of the
//! pass in index order.

use rand::RngCore;
use rand_chacha::ChaCha8Rng;

use crate::error::{try_grow, Result};
use crate::outcome::PassOutcome;
use crate::split::Sample;
use crate::tree::Tree;
use crate::weibull::Weibull;

/// A uniform variate on (0, 1) whose resolution near 0 is that of `f64` itself (not 2^−53): the
/// selection test `v < 1 − Ps` then has probability `1 − Ps` even for fracture probabilities
/// far below 2^−53. Leading zero words extend the exponent; a second word fills the mantissa
/// when the first has too few significant bits. Same input stream → same value on any machine.
#[inline]
pub fn uniform_fine(rng: &mut ChaCha8Rng) -> f64 {
    const TWO_M64: f64 = 1.0 / 18_446_744_073_709_551_616.0;
    let mut scale = TWO_M64;
    loop {
        let x = rng.next_u64();
        if x != 0 {
            let low = if x.leading_zeros() > 10 {
                rng.next_u64() as f64 * TWO_M64
            } else {
                0.5
            };
            // x close to 2^64 rounds up to 1.0 in the first call; keep the interval open.
            return ((x as f64 + low) * scale).min(1.0 - f64::EPSILON / 2.0);
        }
        scale *= TWO_M64;
        if scale == 0.0 {
            return f64::MIN_POSITIVE; // 2^-1022: reached with probability 2^-1024
        }
    }
}

/// Fracture probabilities of the (size order, co-ordination) classes met in a pass, each
/// evaluated once: eq. (1) depends on nothing else.
struct ClassTable<'w> {
    weibull: &'w Weibull,
    sigma: f64,
    stride: usize,
    q: Vec<f64>,
}

impl<'w> ClassTable<'w> {
    fn new(tree: &Tree, weibull: &'w Weibull, sigma: f64) -> Result<ClassTable<'w>> {
        let rows = tree.max_size_order().max(0) as usize + 1;
        let stride = tree.max_coordination() as usize + 1;
        let mut q = Vec::new();
        try_grow(&mut q, rows * stride)?;
        q.resize(rows * stride, f64::NAN);
        Ok(ClassTable {
            weibull,
            sigma,
            stride,
            q,
        })
    }

    #[inline]
    fn get(&mut self, r: i64, c: u32) -> f64 {
        let slot = &mut self.q[r as usize * self.stride + c as usize];
        if slot.is_nan() {
            *slot = self.weibull.fracture_probability(r, c, self.sigma);
        }
        *slot
    }
}

/// The in-sample triangles in index order, kept between passes so that a pass visits the
/// triangles only, not every element (half of which are split). A pass's children come after
/// every older element, so dropping the split triangles and appending the new elements keeps
/// the order. Rebuilt from the tree if the tree was split by other means.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LeafList {
    list: Vec<u32>,
    synced: (usize, u64),
}

impl LeafList {
    /// Rebuild from `tree` if it changed since the list was last used.
    pub fn sync(&mut self, tree: &Tree) -> Result<()> {
        if self.synced != (tree.len(), tree.n_in_sample()) {
            self.list = tree.leaves()?;
            self.synced = (tree.len(), tree.n_in_sample());
        }
        Ok(())
    }

    /// Bytes held (capacity).
    pub fn heap_bytes(&self) -> usize {
        self.list.capacity() * 4
    }
}

/// One pass exactly as the paper: every in-sample triangle is selected with probability
/// `1 − Ps` at stress `sigma` (one uniform draw each, in index order), and the selected
/// triangles are fractured at the end of the pass, in index order, co-ordination numbers being
/// updated as each one splits. If splitting them all would bring the sample above
/// `max_triangles`, nothing is split and `capped` is set.
pub fn paper_pass(
    sample: &mut Sample,
    leaves: &mut LeafList,
    rng: &mut ChaCha8Rng,
    weibull: &Weibull,
    sigma: f64,
    max_triangles: u64,
) -> Result<PassOutcome> {
    let tree = sample.tree();
    leaves.sync(tree)?;
    let mut table = ClassTable::new(tree, weibull, sigma)?;
    let mut selected = Vec::new();
    let mut outcome = PassOutcome {
        candidates: tree.n_in_sample(),
        ..PassOutcome::default()
    };
    for (x, &t) in leaves.list.iter().enumerate() {
        // The records of successive triangles are close but not adjacent (split elements lie
        // between them): ask for them a little ahead.
        if let Some(&ahead) = leaves.list.get(x + 32) {
            tree.prefetch(ahead);
        }
        let q = table.get(tree.size_order(t), tree.coordination_of(t));
        // Selected if u > Ps, written as v < 1 − Ps with v = 1 − u, so that it is exact for
        // fracture probabilities below 2^−53 (see `uniform_fine`).
        if uniform_fine(rng) < q {
            crate::error::push_grow(&mut selected, t, 1024)?;
        }
    }
    if tree.n_in_sample() + selected.len() as u64 > max_triangles {
        outcome.capped = true;
        return Ok(outcome);
    }
    outcome.splits = vec![0; tree.max_size_order().max(0) as usize + 1];
    let first_new = tree.len() as u32;
    for (x, &t) in selected.iter().enumerate() {
        sample.tree().prefetch_for_splits(&selected, x);
        outcome.splits[sample.tree().size_order(t) as usize] += 1;
        sample.split(t)?;
    }
    outcome.fractured = selected.len() as u64;
    let tree = sample.tree();
    if !selected.is_empty() {
        // `selected` is a subsequence of the list (same order): drop it without touching the
        // records, then append the children.
        let mut next = 0;
        leaves.list.retain(|&t| {
            let split = selected.get(next) == Some(&t);
            next += usize::from(split);
            !split
        });
        try_grow(&mut leaves.list, tree.len() - first_new as usize)?;
        leaves.list.extend(first_new..tree.len() as u32);
    }
    leaves.synced = (tree.len(), tree.n_in_sample());
    Ok(outcome)
}
