//! The paper's pass (the description after eq. (10)): one uniform draw per in-sample
//! triangle, selected if `u > Ps` of eq. (1), the selected triangles split at the end of the
//! pass in index order. The draws are taken in index order against a one-byte class code per
//! element ([`LeafList`]), so a pass reads one byte per element, not each triangle's record.

use std::collections::BTreeMap;

use rand::RngCore;
use rand_chacha::ChaCha8Rng;

use crate::error::{try_grow, Result};
use crate::material::Materials;
use crate::outcome::PassOutcome;
use crate::split::Sample;
use crate::tree::{Tree, IN_SAMPLE};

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

/// Fracture probabilities of the escaped triangles' classes (those without a code), each
/// evaluated once per pass: one table of (size order, co-ordination) per material, made when
/// a triangle of that material is first met, so that a pass pays only for the materials its
/// escapes have.
struct EscapeTable<'w> {
    materials: &'w Materials,
    sigma: f64,
    rows: usize,
    stride: usize,
    planes: Vec<Vec<f64>>,
}

impl<'w> EscapeTable<'w> {
    fn new(tree: &Tree, materials: &'w Materials, sigma: f64) -> EscapeTable<'w> {
        EscapeTable {
            materials,
            sigma,
            rows: tree.max_size_order().max(0) as usize + 1,
            stride: tree.max_coordination() as usize + 1,
            planes: vec![Vec::new(); materials.len()],
        }
    }

    #[inline]
    fn get(&mut self, (k, r, c): Class) -> Result<f64> {
        let plane = &mut self.planes[k as usize];
        if plane.is_empty() {
            try_grow(plane, self.rows * self.stride)?;
            plane.resize(self.rows * self.stride, f64::NAN);
        }
        let slot = &mut plane[r as usize * self.stride + c as usize];
        if slot.is_nan() {
            *slot = self
                .materials
                .get(k)
                .fracture_probability(i64::from(r), c, self.sigma);
        }
        Ok(*slot)
    }
}

/// A triangle's class: (material, size order, co-ordination).
type Class = (u8, u32, u32);

/// A class code that names no entry of the table: the triangle's (r, C) is read from the
/// tree.
const ESCAPE: u8 = u8::MAX;
/// The code of an element that is not an in-sample triangle (split, or outside the sample).
const NOT_LEAF: u8 = u8::MAX - 1;
/// In `code_of`: a class without a code yet.
const NO_CODE: u8 = u8::MAX;
/// Codes that name a class of the table.
const CODES: usize = NOT_LEAF as usize;

/// One byte per element naming the (material, size order, co-ordination) class of each in-sample
/// triangle in a table of up to 254 classes (the commonest; `ESCAPE` for the rest), or
/// `NOT_LEAF`. A pass reads this byte per element and a table of 254 probabilities computed
/// once per pass, instead of each triangle's 16-byte record: eq. (1) depends on nothing else.
/// Being indexed by element, the codes stay in the paper's index order with no list to
/// compact: a split marks its triangle, appends its children's codes, and re-codes the
/// triangle whose co-ordination it raised ([`crate::split::Split::affected`]). The draws,
/// and so the results, are those of the paper's pass exactly. Rebuilt from the tree if the
/// tree was split by other means (and when the triangles outside the table pass 1/64 of the
/// sample).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LeafList {
    class: Vec<u8>,
    /// (material, r, C) of each code.
    codes: Vec<Class>,
    /// Code of each class in `codes`, at `(r · materials + material) · stride + C`
    /// (`NO_CODE` for the others).
    code_of: Vec<u8>,
    stride: usize,
    /// Number of materials (the rows of `code_of` interleave them).
    materials: usize,
    /// In-sample triangles coded [`ESCAPE`].
    escapes: u64,
    /// `escapes` just after the last recode: with more classes than codes (many materials)
    /// the escapes stay many after a recode, and recoding again would not lower them.
    escapes_at_recode: u64,
    synced: (usize, u64),
}

impl LeafList {
    /// Rebuild from `tree` if it changed since the codes were last used.
    pub fn sync(&mut self, tree: &Tree, materials: &Materials) -> Result<()> {
        if self.materials != materials.len() {
            self.materials = materials.len();
            self.synced = (0, 0);
        }
        if self.synced != (tree.len(), tree.n_in_sample()) {
            self.recode(tree)?;
            self.synced = (tree.len(), tree.n_in_sample());
        }
        Ok(())
    }

    /// Give the 254 commonest classes a code and re-code every element (one read of every
    /// record: when the codes are built, and again only when the triangles outside the table
    /// pass 1/64 of the sample).
    fn recode(&mut self, tree: &Tree) -> Result<()> {
        let mut counts: BTreeMap<Class, u64> = BTreeMap::new();
        for t in 0..tree.len() as u32 {
            if tree.flag(t) == IN_SAMPLE {
                *counts.entry(class_of(tree, t)).or_default() += 1;
            }
        }
        let mut by_count: Vec<(Class, u64)> = counts.into_iter().collect();
        by_count.sort_by(|x, y| y.1.cmp(&x.1).then(x.0.cmp(&y.0)));
        self.codes = by_count.iter().take(CODES).map(|&(k, _)| k).collect();
        self.code_of.clear();
        self.stride = 0;
        for i in 0..self.codes.len() {
            let class = self.codes[i];
            *self.slot(class)? = i as u8;
        }
        self.class.clear();
        try_grow(&mut self.class, tree.len())?;
        self.escapes = 0;
        for t in 0..tree.len() as u32 {
            let code = if tree.flag(t) == IN_SAMPLE {
                self.code(tree, t)?
            } else {
                NOT_LEAF
            };
            self.escapes += u64::from(code == ESCAPE);
            self.class.push(code);
        }
        self.escapes_at_recode = self.escapes;
        Ok(())
    }

    /// `code_of`'s entry for a class, the table grown (and re-laid) to hold it.
    fn slot(&mut self, (k, r, c): Class) -> Result<&mut u8> {
        // One row per (size order, material): with one material, a row per size order.
        let r = r as usize * self.materials.max(1) + k as usize;
        let c = c as usize;
        if c >= self.stride || (r + 1) * self.stride > self.code_of.len() {
            // Rare: the largest order or co-ordination met grew. Room for some more of both.
            let stride = self.stride.max(c + 1 + c / 4).max(16);
            let rows = (self.code_of.len() / self.stride.max(1))
                .max(r + 1 + r / 4)
                .max(8);
            let mut grown = Vec::new();
            try_grow(&mut grown, rows * stride)?;
            grown.resize(rows * stride, NO_CODE);
            for (i, &code) in self.code_of.iter().enumerate() {
                if code != NO_CODE {
                    grown[(i / self.stride) * stride + i % self.stride] = code;
                }
            }
            self.code_of = grown;
            self.stride = stride;
        }
        Ok(&mut self.code_of[r * self.stride + c])
    }

    /// The code of in-sample triangle `t`'s class, assigning a free one if there is.
    fn code(&mut self, tree: &Tree, t: u32) -> Result<u8> {
        let class = class_of(tree, t);
        let code = self.codes.len();
        let slot = self.slot(class)?;
        if *slot != NO_CODE {
            return Ok(*slot);
        }
        if code == CODES {
            return Ok(ESCAPE); // every code taken
        }
        *slot = code as u8;
        self.codes.push(class);
        Ok(code as u8)
    }

    /// Set element `t`'s code to `code`, keeping the count of escapes.
    fn set(&mut self, t: u32, code: u8) {
        let slot = &mut self.class[t as usize];
        self.escapes -= u64::from(*slot == ESCAPE);
        self.escapes += u64::from(code == ESCAPE);
        *slot = code;
    }

    /// Bytes held (capacity).
    pub fn heap_bytes(&self) -> usize {
        self.class.capacity() + self.code_of.capacity() + self.codes.capacity() * 12
    }
}

fn class_of(tree: &Tree, t: u32) -> Class {
    (
        tree.material(t),
        tree.size_order(t) as u32,
        tree.coordination_of(t),
    )
}

/// Give raised tetrahedron `b` its new code, unless it was made in this pass (out of line:
/// the plane never comes here).
#[inline(never)]
fn recode_raised(sample: &Sample, leaves: &mut LeafList, b: u32, first_new: u32) -> Result<()> {
    if b < first_new {
        let code = leaves.code(sample.tree(), b)?;
        leaves.set(b, code);
    }
    Ok(())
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
    materials: &Materials,
    sigma: f64,
    max_triangles: u64,
) -> Result<PassOutcome> {
    let tree = sample.tree();
    leaves.sync(tree, materials)?;
    // Recode when the escapes pass 1/64 of the sample, and, if a recode left many (more
    // classes than codes: many materials), only once they have doubled since: each recode
    // reads every record, and one that cannot lower them would be repeated every pass.
    let n = tree.n_in_sample();
    if leaves.escapes > (n / 64).max(2 * leaves.escapes_at_recode) {
        leaves.recode(tree)?;
    }
    // 1 − Ps of each coded class, once per pass; the escapes' from their own table (the same
    // function of the same (material, r, C), so the same values).
    let coded: Vec<f64> = leaves
        .codes
        .iter()
        .map(|&(k, r, c)| {
            materials
                .get(k)
                .fracture_probability(i64::from(r), c, sigma)
        })
        .collect();
    let mut escaped = EscapeTable::new(tree, materials, sigma);
    let mut selected = Vec::new();
    let mut outcome = PassOutcome {
        candidates: tree.n_in_sample(),
        ..PassOutcome::default()
    };
    for (t, &code) in leaves.class.iter().enumerate() {
        let q = match code {
            NOT_LEAF => continue,
            ESCAPE => escaped.get(class_of(tree, t as u32))?,
            _ => coded[code as usize],
        };
        // Selected if u > Ps, written as v < 1 − Ps with v = 1 − u, so that it is exact for
        // fracture probabilities below 2^−53 (see `uniform_fine`).
        if uniform_fine(rng) < q {
            crate::error::push_grow(&mut selected, t as u32, 1024)?;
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
        let split = sample.split(t)?;
        leaves.set(t, NOT_LEAF);
        // The triangle whose co-ordination rose changes class (one made in this pass gets its
        // code below, with the others made in it).
        if let Some(a) = split.affected.filter(|&a| a < first_new) {
            let code = leaves.code(sample.tree(), a)?;
            leaves.set(a, code);
        }
        if let Some(b) = split.also {
            // in 3-D a second tetrahedron may rise (recoding is idempotent)
            recode_raised(sample, leaves, b, first_new)?;
        }
    }
    outcome.fractured = selected.len() as u64;
    let tree = sample.tree();
    let added = tree.len() - first_new as usize;
    if added > 0 {
        let grow = added.max(leaves.class.len() / 8);
        if leaves.class.capacity() - leaves.class.len() < added {
            try_grow(&mut leaves.class, grow)?;
        }
        for t in first_new..tree.len() as u32 {
            let code = leaves.code(tree, t)?;
            leaves.escapes += u64::from(code == ESCAPE);
            leaves.class.push(code);
        }
    }
    leaves.synced = (tree.len(), tree.n_in_sample());
    Ok(outcome)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// Every code names its triangle's current class, and the list is the tree's leaves.
    fn check(leaves: &LeafList, tree: &Tree) {
        assert_eq!(leaves.class.len(), tree.len());
        let mut escapes = 0;
        for (t, &code) in leaves.class.iter().enumerate() {
            let t = t as u32;
            assert_eq!(code == NOT_LEAF, tree.flag(t) != IN_SAMPLE, "element {t}");
            if code == ESCAPE {
                escapes += 1;
                assert!(leaves.codes.len() == CODES, "escape with codes free");
            } else if code != NOT_LEAF {
                assert_eq!(
                    leaves.codes[code as usize],
                    class_of(tree, t),
                    "triangle {t}"
                );
            }
        }
        assert_eq!(escapes, leaves.escapes);
    }

    #[test]
    fn class_codes_follow_every_split() {
        let weibull = crate::weibull::Weibull::new(5.0, 4.0, 1.0).unwrap();
        let materials = Materials::uniform(weibull);
        let mut sample = Sample::new(5, 5).unwrap();
        let mut leaves = LeafList::default();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut sigma = weibull.initial_stress(0.98).unwrap();
        let mut saw_escape = false;
        while sample.tree().n_in_sample() < 60_000 {
            paper_pass(
                &mut sample,
                &mut leaves,
                &mut rng,
                &materials,
                sigma,
                u64::MAX,
            )
            .unwrap();
            check(&leaves, sample.tree());
            saw_escape |= leaves.escapes > 0;
            sigma *= 1.02;
        }
        // With a = 4 the classes outnumber the codes: the escape path is taken too.
        assert!(saw_escape && leaves.codes.len() == CODES);
    }
}
