//! Weibull fracture under a macroscopic stress (paper, eq. (1) and the passes described after
//! eq. (10)). The tree knows nothing of stress; this module reads sizes and co-ordination
//! numbers from it and splits what fractures.

use rand::RngCore;
use rand_chacha::ChaCha8Rng;

use crate::classes::{classes_pass, ClassBuckets};
use crate::error::{Error, Result};
use crate::tree::Tree;

/// Parameters of eq. (1): `Ps = exp(−(d/d0)² (σ/σ0)^m / (C−2)^a)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weibull {
    /// Weibull modulus `m`, in (0, 1000].
    pub m: f64,
    /// Co-ordination exponent `a` (α of eq. (5)), in [0, 100].
    pub a: f64,
    /// Tensile strength `σ0` of the initial triangles (the paper sets it to 1), in
    /// [1e−300, 1e300].
    pub sigma0: f64,
}

pub const M_RANGE: (f64, f64) = (0.0, 1000.0);
pub const A_RANGE: (f64, f64) = (0.0, 100.0);
pub const SIGMA_RANGE: (f64, f64) = (1e-300, 1e300);

fn invalid(name: &'static str, allowed: &str, got: f64) -> Error {
    Error::InvalidParameter {
        name,
        allowed: allowed.to_string(),
        got: format!("{got}"),
    }
}

/// A stress (σ or σ0) in [1e−300, 1e300].
pub fn check_stress(name: &'static str, s: f64) -> Result<()> {
    if s.is_finite() && (SIGMA_RANGE.0..=SIGMA_RANGE.1).contains(&s) {
        Ok(())
    } else {
        Err(invalid(name, "a finite number in [1e-300, 1e300]", s))
    }
}

impl Weibull {
    pub fn new(m: f64, a: f64, sigma0: f64) -> Result<Weibull> {
        if !(m.is_finite() && m > M_RANGE.0 && m <= M_RANGE.1) {
            return Err(invalid("m", "a finite number in (0, 1000]", m));
        }
        if !(a.is_finite() && (A_RANGE.0..=A_RANGE.1).contains(&a)) {
            return Err(invalid("a", "a finite number in [0, 100]", a));
        }
        check_stress("sigma0", sigma0)?;
        Ok(Weibull { m, a, sigma0 })
    }

    /// `ln x` with `x = (d/d0)² (σ/σ0)^m / (C−2)^a` the exponent of eq. (1), for a triangle of
    /// size order `r` (`(d/d0)² = 2^−r`) and co-ordination `c ≥ 3`. Finite for the allowed
    /// ranges (|ln x| < 1.4·10^6 + r ln 2): the ratio σ/σ0 is formed in log space.
    ///
    /// Every in-sample triangle has C ≥ 3 (three edges, each touching a neighbour or a side of
    /// the sample; the tests assert it); `c.max(3)` only keeps a caller's C < 3 from taking the
    /// logarithm of zero or of a negative number.
    pub fn log_exponent(&self, r: i64, c: u32, sigma: f64) -> f64 {
        debug_assert!(c >= 3, "co-ordination below 3");
        let coordination_term = if self.a == 0.0 {
            0.0 // (C−2)^0 = 1 for every C, without forming 0 · ln(C−2)
        } else {
            self.a * libm::log(f64::from(c.max(3) - 2))
        };
        -(r as f64) * std::f64::consts::LN_2 + self.m * (libm::log(sigma) - libm::log(self.sigma0))
            - coordination_term
    }

    /// Survival probability `Ps` of eq. (1) as `ln Ps = −x` (≤ 0, possibly −∞ when `x`
    /// overflows, which is exact: Ps underflows to 0).
    pub fn log_survival(&self, r: i64, c: u32, sigma: f64) -> f64 {
        -libm::exp(self.log_exponent(r, c, sigma))
    }

    /// Fracture probability `1 − Ps = −expm1(−x)`, accurate for tiny `x` and exactly 1 when `x`
    /// overflows. Never NaN.
    pub fn fracture_probability(&self, r: i64, c: u32, sigma: f64) -> f64 {
        -libm::expm1(self.log_survival(r, c, sigma))
    }

    /// The stress at which an initial triangle (`d = d0`, `C = 3`) survives with probability
    /// `ps` (paper: `σ = (ln(1/0.98))^(1/m) = 0.458228` for m = 5 and σ0 = 1).
    pub fn initial_stress(&self, ps: f64) -> Result<f64> {
        if !(ps > 0.0 && ps < 1.0) {
            return Err(invalid("initial_survival", "a number in (0, 1)", ps));
        }
        // ln(1/ps) = −ln ps, computed as −ln_1p(ps − 1) when ps is near 1.
        let x = -libm::log1p(ps - 1.0);
        let sigma = self.sigma0 * libm::exp(libm::log(x) / self.m);
        check_stress("initial stress", sigma)?;
        Ok(sigma)
    }
}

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
    fn new(tree: &Tree, weibull: &'w Weibull, sigma: f64) -> ClassTable<'w> {
        let rows = tree.max_size_order().max(0) as usize + 1;
        let stride = tree.max_coordination() as usize + 1;
        ClassTable {
            weibull,
            sigma,
            stride,
            q: vec![f64::NAN; rows * stride],
        }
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
    fn sync(&mut self, tree: &Tree) {
        if self.synced != (tree.len(), tree.n_in_sample()) {
            self.list = tree.leaves();
            self.synced = (tree.len(), tree.n_in_sample());
        }
    }

    /// Bytes held (capacity).
    pub fn heap_bytes(&self) -> usize {
        self.list.capacity() * 4
    }
}

/// What one pass did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PassOutcome {
    /// In-sample triangles at the start of the pass.
    pub candidates: u64,
    /// Splits per size order `r` (index r), i.e. `B_r` of eq. (9) for this pass.
    pub splits: Vec<u64>,
    /// Number of triangles split.
    pub fractured: u64,
    /// The pass selected triangles but splitting them would exceed the memory cap, so none
    /// was split: the sample is as it was before the pass.
    pub capped: bool,
}

/// One pass exactly as the paper: every in-sample triangle is selected with probability
/// `1 − Ps` at stress `sigma` (one uniform draw each, in index order), and the selected
/// triangles are fractured at the end of the pass, in index order, co-ordination numbers being
/// updated as each one splits. If splitting them all would bring the sample above
/// `max_triangles`, nothing is split and `capped` is set.
pub fn paper_pass(
    tree: &mut Tree,
    leaves: &mut LeafList,
    rng: &mut ChaCha8Rng,
    weibull: &Weibull,
    sigma: f64,
    max_triangles: u64,
) -> Result<PassOutcome> {
    leaves.sync(tree);
    let mut table = ClassTable::new(tree, weibull, sigma);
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
            selected.push(t);
        }
    }
    if tree.n_in_sample() + selected.len() as u64 > max_triangles {
        outcome.capped = true;
        return Ok(outcome);
    }
    outcome.splits = vec![0; tree.max_size_order().max(0) as usize + 1];
    let first_new = tree.len() as u32;
    for (x, &t) in selected.iter().enumerate() {
        tree.prefetch_for_splits(&selected, x);
        outcome.splits[tree.size_order(t) as usize] += 1;
        tree.split(t)?;
    }
    outcome.fractured = selected.len() as u64;
    if !selected.is_empty() {
        // `selected` is a subsequence of the list (same order): drop it without touching the
        // records, then append the children.
        let mut next = 0;
        leaves.list.retain(|&t| {
            let split = selected.get(next) == Some(&t);
            next += usize::from(split);
            !split
        });
        leaves.list.extend(first_new..tree.len() as u32);
    }
    leaves.synced = (tree.len(), tree.n_in_sample());
    Ok(outcome)
}

/// How a pass selects the triangles that fracture. Both have the distribution of the paper's
/// pass; they consume the random stream differently, so their runs differ draw by draw.
#[derive(Debug, Clone, PartialEq)]
pub enum Sampler {
    /// One uniform draw per in-sample triangle per pass, in index order (the paper).
    Paper(LeafList),
    /// One binomial draw per (size order, co-ordination) class per pass (see
    /// [`crate::classes`]).
    Classes(ClassBuckets),
}

impl Sampler {
    pub fn name(&self) -> &'static str {
        match self {
            Sampler::Paper(_) => "paper",
            Sampler::Classes(_) => "classes",
        }
    }

    /// Bring the sampler's lists up to date with `tree` now rather than at the next pass.
    pub fn prepare(&mut self, tree: &Tree) {
        match self {
            Sampler::Paper(leaves) => leaves.sync(tree),
            Sampler::Classes(b) => b.sync(tree),
        }
    }

    /// One pass at stress `sigma`.
    pub fn pass(
        &mut self,
        tree: &mut Tree,
        rng: &mut ChaCha8Rng,
        weibull: &Weibull,
        sigma: f64,
        max_triangles: u64,
    ) -> Result<PassOutcome> {
        match self {
            Sampler::Paper(leaves) => paper_pass(tree, leaves, rng, weibull, sigma, max_triangles),
            Sampler::Classes(b) => classes_pass(tree, b, rng, weibull, sigma, max_triangles),
        }
    }
}

/// What one stress increment did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct IncrementOutcome {
    pub passes: u32,
    /// Splits per size order over all passes of the increment.
    pub splits: Vec<u64>,
    pub fractured: u64,
    /// Stopped because `max_passes` passes were made while still above the tolerance.
    pub hit_max_passes: bool,
    /// Stopped because the next pass would exceed `max_triangles` (that pass was not applied).
    pub capped: bool,
}

impl IncrementOutcome {
    /// Count one more pass that split `fractured` triangles, `splits[r]` of size order r.
    pub fn absorb(&mut self, splits: &[u64], fractured: u64) {
        self.passes += 1;
        if self.splits.len() < splits.len() {
            self.splits.resize(splits.len(), 0);
        }
        for (acc, s) in self.splits.iter_mut().zip(splits) {
            *acc += s;
        }
        self.fractured += fractured;
    }
}

/// Passes at a fixed stress until fewer than `tolerance × (triangles in the sample)` fracture in
/// a pass (paper: 2 per cent); `tolerance = 0` means until a pass with no fracture. At most
/// `max_passes` passes.
#[allow(clippy::too_many_arguments)]
pub fn increment(
    tree: &mut Tree,
    sampler: &mut Sampler,
    rng: &mut ChaCha8Rng,
    weibull: &Weibull,
    sigma: f64,
    tolerance: f64,
    max_passes: u32,
    max_triangles: u64,
) -> Result<IncrementOutcome> {
    check_stress("stress", sigma)?;
    if !(tolerance.is_finite() && (0.0..=1.0).contains(&tolerance)) {
        return Err(invalid("tolerance", "a number in [0, 1]", tolerance));
    }
    if max_passes == 0 {
        return Err(Error::InvalidParameter {
            name: "max_passes",
            allowed: "an integer >= 1".into(),
            got: "0".into(),
        });
    }
    let mut out = IncrementOutcome::default();
    loop {
        let pass = sampler.pass(tree, rng, weibull, sigma, max_triangles)?;
        if pass.capped {
            out.capped = true;
            return Ok(out);
        }
        out.absorb(&pass.splits, pass.fractured);
        let done = if tolerance == 0.0 {
            pass.fractured == 0
        } else {
            (pass.fractured as f64) < tolerance * pass.candidates as f64
        };
        if done {
            return Ok(out);
        }
        if out.passes >= max_passes {
            out.hit_max_passes = true;
            return Ok(out);
        }
    }
}
