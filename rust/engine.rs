//! The run: one [`Engine`] owns the sample (the paper's arrays, [`crate::split::Sample`]), the
//! Weibull parameters of eq. (1), the seeded generator, the formulation and the record of the
//! compression, and exposes the run's verbs: [`Engine::split`], [`Engine::pass`],
//! [`Engine::increment`] and the compression ([`crate::compression`]). Every parameter is checked here,
//! once; the Python binding only converts types and errors.
//!
//! Stress stepping is the paper's (the paragraph after eq. (10)): the first stress is where an
//! initial triangle survives with probability `initial_survival` (0.98), each increment
//! multiplies it by `factor` (1.01), and at each stress passes repeat until fewer than
//! `tolerance` (2 %) of the triangles fracture. With strengths drawn once ("quenched") the
//! compression is instead a sequence of events in increasing critical stress (continuous
//! stepping), or the paper's passes with those fixed strengths (increments).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::classes::{classes_pass, ClassBuckets};
use crate::error::{Error, Result};
use crate::material::Materials;
use crate::outcome::{IncrementOutcome, PassOutcome};
use crate::paper::{paper_pass, LeafList};
use crate::quenched::{batch_increment, Quenched};
use crate::record::Record;
use crate::split::{Sample, Split};
use crate::weibull::{check_stress, Weibull};
use crate::wrap::Boundary;

/// Largest sample: element indices are 32-bit, and `N(k) = 2(k + z) − 1` elements hold `k`
/// triangles.
pub const MAX_TRIANGLES: u64 = (1 << 31) - 1;

/// Most increments a run may need to reach its next event or its target stress: past this the
/// stress factor is too close to 1 for the run to make progress (each increment is a row of
/// the record).
pub const MAX_STEPS_TO_PROGRESS: f64 = 1e7;

/// The formulation and the sampler's own state.
#[derive(Debug, Clone)]
pub enum Mode {
    /// The paper's strengths, one uniform draw per triangle per pass.
    Paper(LeafList),
    /// The paper's strengths, one binomial draw per (size order, co-ordination) class.
    Classes(ClassBuckets),
    /// Strengths drawn once, exact event-driven compression.
    Events(Quenched),
    /// Strengths drawn once, the paper's passes at each stress increment.
    Batches(Quenched),
}

impl Mode {
    /// `(sampler, strength, stepping)` as the Python `Sample` names them.
    pub fn names(&self) -> (&'static str, &'static str, &'static str) {
        match self {
            Mode::Paper(_) => ("paper", "paper", "increments"),
            Mode::Classes(_) => ("classes", "paper", "increments"),
            Mode::Events(_) => ("paper", "quenched", "continuous"),
            Mode::Batches(_) => ("paper", "quenched", "increments"),
        }
    }

    pub(crate) fn quenched(&self) -> Option<&Quenched> {
        match self {
            Mode::Events(q) | Mode::Batches(q) => Some(q),
            _ => None,
        }
    }
}

/// Everything a new engine is made from, as a user gives it (unchecked: [`Engine::new`]
/// checks every field and names the one at fault).
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    pub grid: (i64, i64),
    /// Layers `k` of a three-dimensional block of `i × j × k` cubes of Kuhn tetrahedra
    /// ([`crate::kuhn`]); 0 for the paper's plane grid of `i × j` squares.
    pub layers: i64,
    pub m: f64,
    pub a: f64,
    pub sigma0: f64,
    pub seed: i128,
    pub initial_survival: f64,
    pub factor: f64,
    pub tolerance: f64,
    pub max_passes: i64,
    pub snapshot_every: i64,
    pub sampler: String,
    pub strength: String,
    /// `None`: "continuous" for quenched strengths, "increments" otherwise.
    pub stepping: Option<String>,
    /// "walls" (the paper's) or "periodic" (wrap-around, [`crate::wrap`]).
    pub boundary: String,
    /// Positions (in the order of the new grid's leaves) of initial triangles that are voids.
    pub voids: Vec<i64>,
    /// Per-triangle materials: `(m, a, σ0)` sets, and the set of each initial triangle in
    /// the order of the new grid's leaves (`material_map`, voids included); both empty for
    /// `m`, `a`, `sigma0` above everywhere. When given, the scalars are not read.
    pub materials: Vec<[f64; 3]>,
    pub material_map: Vec<u8>,
}

impl Default for Config {
    /// The paper's scene and procedure.
    fn default() -> Config {
        Config {
            grid: (5, 5),
            layers: 0,
            m: 5.0,
            a: 4.0,
            sigma0: 1.0,
            seed: 0,
            initial_survival: 0.98,
            factor: 1.01,
            tolerance: 0.02,
            max_passes: 10_000,
            snapshot_every: 35,
            sampler: "paper".into(),
            strength: "paper".into(),
            stepping: None,
            boundary: "walls".into(),
            voids: Vec::new(),
            materials: Vec::new(),
            material_map: Vec::new(),
        }
    }
}

/// The checked stepping parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stepping {
    pub initial_survival: f64,
    pub factor: f64,
    pub tolerance: f64,
    pub max_passes: u32,
    /// Increments between particle-size snapshots of the history (paper: 35).
    pub snapshot_every: u32,
}

pub(crate) fn integer(name: &'static str, v: i64, lo: u64, hi: u64) -> Result<u64> {
    match u64::try_from(v) {
        Ok(u) if (lo..=hi).contains(&u) => Ok(u),
        _ => Err(Error::parameter(
            name,
            format!("an integer in [{lo}, {hi}]"),
            v,
        )),
    }
}

fn real(name: &'static str, v: f64, lo: f64, hi: f64, lo_open: bool) -> Result<f64> {
    let above = if lo_open { v > lo } else { v >= lo };
    if v.is_finite() && above && v <= hi {
        Ok(v)
    } else {
        let left = if lo_open { "(" } else { "[" };
        Err(Error::parameter(
            name,
            format!("a finite number in {left}{lo}, {hi}]"),
            v,
        ))
    }
}

/// The sample, its model and its run.
#[derive(Debug, Clone)]
pub struct Engine {
    pub(crate) sample: Sample,
    pub(crate) materials: Materials,
    pub(crate) rng: ChaCha8Rng,
    pub(crate) mode: Mode,
    pub(crate) stepping: Stepping,
    pub(crate) seed: u64,
    /// Started by the first compression; `None` before (or after a split outside it).
    pub(crate) record: Option<Record>,
    /// An allocation failed part-way through an increment.
    pub(crate) damaged: bool,
}

impl Engine {
    /// A new sample: the initial grid with its co-ordination numbers, every parameter checked.
    pub fn new(config: &Config) -> Result<Engine> {
        let (materials, map, stepping, seed) = check_config(config)?;
        let (i, j, layers) = check_grid(config)?;
        let voids = void_positions(&config.voids)?;
        let boundary = Boundary::parse(&config.boundary)?;
        let tracking = materials.keeps_coordination();
        let scene = crate::tree::Scene {
            grid: (i, j),
            layers,
            voids: &voids,
            materials: &map,
        };
        let sample = Sample::build(&scene, boundary, tracking)?;
        let mode = make_mode(config, &sample, &materials, seed)?;
        Ok(Engine {
            sample,
            materials,
            rng: ChaCha8Rng::seed_from_u64(seed),
            mode,
            stepping,
            seed,
            record: None,
            damaged: false,
        })
    }

    pub fn sample(&self) -> &Sample {
        &self.sample
    }
    pub fn tree(&self) -> &crate::tree::Tree {
        self.sample.tree()
    }
    /// The materials: eq. (1)'s parameters, one set per material ([`crate::material`]).
    pub fn materials(&self) -> &Materials {
        &self.materials
    }
    pub fn stepping(&self) -> &Stepping {
        &self.stepping
    }
    pub fn seed(&self) -> u64 {
        self.seed
    }
    pub fn mode(&self) -> &Mode {
        &self.mode
    }
    pub fn rng(&self) -> &ChaCha8Rng {
        &self.rng
    }
    /// The record, `None` before the first compression.
    pub fn record(&self) -> Option<&Record> {
        self.record.as_ref()
    }

    /// The first stress of a compression: the weakest initial triangle (`d = d0`, `C = 3`)
    /// survives it with probability `initial_survival`, `σ0 (ln(1/Ps))^(1/m)` (the least over
    /// the materials of the initial triangles that are not voids).
    pub fn initial_stress(&self) -> Result<f64> {
        let tree = self.sample.tree();
        // Initial triangles in the sample or split since (a void is DISCARDED: it never
        // breaks).
        let mut present = [false; crate::material::MAX_MATERIALS];
        for t in 0..tree.initial_elements() {
            let initial = tree.size_order(t) == 0;
            if initial && matches!(tree.flag(t), crate::tree::IN_SAMPLE | crate::tree::SPLIT) {
                present[tree.material(t) as usize] = true;
            }
        }
        self.materials
            .initial_stress(self.stepping.initial_survival, &present)
    }

    /// The stress of the next increment: `σ_1 · factor^k` after `k` complete increments.
    pub fn next_stress(&self) -> Result<f64> {
        self.record
            .as_ref()
            .map_or_else(|| self.initial_stress(), |r| Ok(r.next_stress()))
    }

    /// With quenched strengths, the stress reached by the events so far (0 before any).
    pub fn event_stress(&self) -> Option<f64> {
        self.mode.quenched().map(|q| q.stress)
    }

    /// With quenched strengths, `σ_c` of the weakest in-sample triangle (the next event).
    pub fn next_critical_stress(&mut self) -> Result<f64> {
        let (tree, materials) = (self.sample.tree(), &self.materials);
        match &mut self.mode {
            Mode::Events(q) | Mode::Batches(q) => q.next_critical_stress(tree, materials),
            _ => Err(not_quenched()),
        }
    }

    /// Quenched strengths: the threshold `x*` of element `t`.
    pub fn threshold(&self, t: u32) -> Result<f64> {
        let tree = self.sample.tree();
        tree.check_index(u64::from(t))?;
        let q = self.mode.quenched().ok_or_else(not_quenched)?;
        Ok(q.threshold_of(tree, t))
    }

    /// Quenched strengths: `σ_c` of in-sample triangle `t` at its current co-ordination.
    pub fn critical_stress(&self, t: u32) -> Result<f64> {
        let tree = self.sample.tree();
        tree.check_in_sample(t)?;
        let q = self.mode.quenched().ok_or_else(not_quenched)?;
        Ok(q.critical_stress(tree, &self.materials, t))
    }

    /// Bytes held by the sampler's or the event queue's own lists (capacity).
    pub fn sampler_bytes(&self) -> usize {
        match &self.mode {
            Mode::Paper(l) => l.heap_bytes(),
            Mode::Classes(b) => b.heap_bytes(),
            Mode::Events(q) | Mode::Batches(q) => q.heap_bytes(),
        }
    }

    /// Bytes held by the arrays, the sampler and the record (capacity).
    pub fn heap_bytes(&self) -> usize {
        self.sample.heap_bytes() + self.sampler_bytes()
    }

    /// Neighbours of in-sample leaf `t` by the paper's search (see [`Sample::neighbours`]).
    pub fn neighbours(&mut self, t: u32) -> Result<(Vec<u32>, bool)> {
        self.sample.neighbours(t)
    }
    /// Co-ordination of in-sample leaf `t` by the search, not the stored value.
    pub fn search_coordination(&mut self, t: u32) -> Result<u32> {
        self.sample.search_coordination(t)
    }
    /// The triangle whose co-ordination rises when `t` splits, by the paper's routine.
    pub fn affected_triangle(&mut self, t: u32) -> Result<Option<u32>> {
        self.sample.affected_triangle(t)
    }
    /// Every element whose co-ordination rises when `t` splits (two at most, in 3-D).
    pub fn affected_elements(&mut self, t: u32) -> Result<Vec<u32>> {
        self.sample.affected_elements(t)
    }

    /// `N(k) = 2(k + z) − 1`: elements needed for `k` triangles, `k` in [1, 2^32].
    pub fn elements_for(&self, k: i64) -> Result<u64> {
        self.tree().elements_for(integer("k", k, 1, 1 << 32)?)
    }

    /// Reserve the arrays for `k` triangles at once (`N(k)` elements), `k` in [1, 2^32].
    pub fn reserve_for(&mut self, k: i64) -> Result<()> {
        self.sample.reserve_for(integer("k", k, 1, 1 << 32)?)
    }

    /// Changes outside the stress stepping are allowed only before the compression starts:
    /// the record accounts for every split from then on.
    fn outside_stepping(&mut self, verb: &str) -> Result<()> {
        if self.record.as_ref().is_some_and(|r| !r.is_empty()) {
            return Err(Error::WrongState {
                why: format!(
                    "{verb} after compress() would put the sample out of step with its \
                     history; use it before compressing, or start a new Sample"
                ),
            });
        }
        self.record = None; // remade from the counts of the moment when the run starts
        Ok(())
    }

    pub(crate) fn guard<T>(&mut self, f: impl FnOnce(&mut Engine) -> Result<T>) -> Result<T> {
        if self.damaged {
            return Err(Error::Damaged);
        }
        let out = f(self);
        if let Err(Error::OutOfMemory { .. } | Error::CapacityExceeded { .. }) = &out {
            // A split may have happened before the failure: only a fresh state is trusted.
            self.damaged = true;
        }
        out
    }

    /// Split in-sample leaf `t` outside the stress stepping (before any compression).
    pub fn split(&mut self, t: u32) -> Result<Split> {
        self.sample.tree().check_in_sample(t)?;
        self.outside_stepping("split()")?;
        self.guard(|e| e.sample.split(t))
    }

    /// One pass of the paper's strengths at `sigma`, outside the stress stepping (before any
    /// compression): every triangle fractures with probability `1 − Ps` of eq. (1).
    pub fn pass(&mut self, sigma: f64, max_triangles: i64) -> Result<PassOutcome> {
        check_stress("stress", sigma)?;
        let max_triangles = integer("max_triangles", max_triangles, 1, i64::MAX as u64)?;
        if self.mode.quenched().is_some() {
            return Err(Error::parameter(
                "strength",
                "'paper' for a pass (a trial with Ps of eq. (1))",
                "'quenched'",
            ));
        }
        self.outside_stepping("fracture_pass()")?;
        self.guard(|e| e.one_pass(sigma, max_triangles))
    }

    fn one_pass(&mut self, sigma: f64, max_triangles: u64) -> Result<PassOutcome> {
        let (sample, rng, materials) = (&mut self.sample, &mut self.rng, &self.materials);
        match &mut self.mode {
            Mode::Paper(l) => paper_pass(sample, l, rng, materials, sigma, max_triangles),
            Mode::Classes(b) => classes_pass(sample, b, rng, materials, sigma, max_triangles),
            Mode::Events(_) | Mode::Batches(_) => Err(not_quenched()),
        }
    }

    /// One stress increment at `sigma`, not recorded (so, like a split, only before the
    /// recorded compression starts): the paper's passes until fewer than
    /// `tolerance × (triangles)` fracture (at most `max_passes`), or with quenched strengths
    /// the events up to `sigma` (continuous) or batch passes at `sigma`. Nothing that would
    /// bring the sample above `max_triangles` is applied.
    pub fn increment(&mut self, sigma: f64, max_triangles: u64) -> Result<IncrementOutcome> {
        check_stress("stress", sigma)?;
        self.outside_stepping("increment()")?;
        self.guard(|e| e.increment_unchecked(sigma, max_triangles))
    }

    pub(crate) fn increment_unchecked(
        &mut self,
        sigma: f64,
        max_triangles: u64,
    ) -> Result<IncrementOutcome> {
        let Stepping {
            tolerance,
            max_passes,
            ..
        } = self.stepping;
        match &mut self.mode {
            Mode::Events(q) => {
                let ev = q.advance(&mut self.sample, &self.materials, sigma, max_triangles)?;
                Ok(IncrementOutcome {
                    passes: 0,
                    splits: ev.splits,
                    fractured: ev.fractured,
                    hit_max_passes: false,
                    capped: ev.capped,
                })
            }
            Mode::Batches(q) => batch_increment(
                q,
                &mut self.sample,
                &self.materials,
                sigma,
                max_passes,
                max_triangles,
            ),
            Mode::Paper(_) | Mode::Classes(_) => {
                let mut out = IncrementOutcome::default();
                loop {
                    let pass = self.one_pass(sigma, max_triangles)?;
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
        }
    }
}

/// The grid of `config`: `(i, j, 0)` for the plane, each side in [1, 4096]; `(i, j, k)` for a
/// block of cubes, each in [1, [`crate::kuhn::MAX_BLOCK_SIDE`]].
pub(crate) fn check_grid(config: &Config) -> Result<(u32, u32, u32)> {
    let (i, j) = config.grid;
    if config.layers == 0 {
        let side = |name, v: i64| integer(name, v, 1, u64::from(crate::tree::MAX_GRID_SIDE));
        return Ok((
            side("grid columns i", i)? as u32,
            side("grid rows j", j)? as u32,
            0,
        ));
    }
    let max = i64::from(crate::kuhn::MAX_BLOCK_SIDE);
    let k = config.layers;
    if [i, j, k].iter().all(|v| (1..=max).contains(v)) {
        Ok((i as u32, j as u32, k as u32))
    } else {
        Err(Error::parameter(
            "grid",
            format!("(i, j, k) with each side an integer in [1, {max}]"),
            format!("({i}, {j}, {k})"),
        ))
    }
}

fn not_quenched() -> Error {
    Error::parameter(
        "strength",
        "'quenched' for thresholds and critical stresses (this sample has the paper's \
         strengths, a fresh trial every pass)",
        "'paper'",
    )
}

/// Check every parameter of `config` but the grid: (materials, the material of each initial
/// triangle or empty for one material, stepping, seed).
pub(crate) fn check_config(config: &Config) -> Result<(Materials, Vec<u8>, Stepping, u64)> {
    let (materials, map) = if config.materials.is_empty() {
        let weibull = Weibull::new(config.m, config.a, config.sigma0)?;
        (Materials::uniform(weibull), Vec::new())
    } else {
        let (materials, map) = Materials::from_sets(&config.materials, &config.material_map)?;
        // One material: the scalars' scene exactly, with nothing per triangle to keep.
        let map = if materials.is_uniform() {
            Vec::new()
        } else {
            map
        };
        (materials, map)
    };
    // eq. (1)'s least co-ordination: 3 for triangles, 4 for tetrahedra
    let materials = materials.in_dimension(if config.layers > 0 { 3 } else { 2 });
    let seed = u64::try_from(config.seed)
        .map_err(|_| Error::parameter("seed", "an integer in [0, 2^64 - 1]", config.seed))?;
    // One range, (0, 1), in one message: at 1 the first stress would be 0.
    let initial_survival = config.initial_survival;
    if !(initial_survival > 0.0 && initial_survival < 1.0) {
        return Err(Error::parameter(
            "initial_survival",
            "a finite number in (0, 1)",
            initial_survival,
        ));
    }
    let stepping = Stepping {
        initial_survival,
        factor: real("factor", config.factor, 1.0, 100.0, true)?,
        tolerance: real("tolerance", config.tolerance, 0.0, 1.0, false)?,
        max_passes: integer("max_passes", config.max_passes, 1, u64::from(u32::MAX))? as u32,
        snapshot_every: integer(
            "snapshot_every",
            config.snapshot_every,
            1,
            u64::from(u32::MAX),
        )? as u32,
    };
    // (a first stress outside [1e-300, 1e300] is refused when a compression starts: eq. (1)
    // itself can still be evaluated for such a sample)
    Ok((materials, map, stepping, seed))
}

/// The void positions of a scene, sorted; each must be a distinct position of an initial
/// triangle ([`crate::tree::Tree::make_voids`] checks the range against the grid).
pub(crate) fn void_positions(voids: &[i64]) -> Result<Vec<u32>> {
    let mut out = Vec::new();
    crate::error::try_grow(&mut out, voids.len())?;
    for &v in voids {
        let p = u32::try_from(v)
            .map_err(|_| Error::parameter("voids", "positions of initial triangles (>= 0)", v))?;
        out.push(p);
    }
    out.sort_unstable();
    if let Some(w) = out.windows(2).find(|w| w[0] == w[1]) {
        return Err(Error::parameter(
            "voids",
            "distinct positions",
            format!("{} twice", w[0]),
        ));
    }
    Ok(out)
}

/// The mode named by `config` (checked), for `sample`.
pub(crate) fn make_mode(
    config: &Config,
    sample: &Sample,
    materials: &Materials,
    seed: u64,
) -> Result<Mode> {
    let quenched = match config.strength.as_str() {
        "paper" => false,
        "quenched" => true,
        other => {
            return Err(Error::parameter(
                "strength",
                "'paper' or 'quenched'",
                format!("{other:?}"),
            ))
        }
    };
    let stepping =
        config
            .stepping
            .as_deref()
            .unwrap_or(if quenched { "continuous" } else { "increments" });
    if !matches!(stepping, "increments" | "continuous") {
        return Err(Error::parameter(
            "stepping",
            "'increments' or 'continuous'",
            format!("{stepping:?}"),
        ));
    }
    if !matches!(config.sampler.as_str(), "paper" | "classes") {
        return Err(Error::parameter(
            "sampler",
            "'paper' or 'classes'",
            format!("{:?}", config.sampler),
        ));
    }
    let tree = sample.tree();
    Ok(match (config.sampler.as_str(), quenched, stepping) {
        ("paper", false, "increments") => Mode::Paper(LeafList::default()),
        ("classes", false, "increments") => Mode::Classes(ClassBuckets::new(tree)?),
        (_, false, _) => {
            return Err(Error::parameter(
                "stepping",
                "'increments' with strength='paper' (every pass is a fresh trial: there is no \
                 event to step to)",
                "'continuous'",
            ))
        }
        ("paper", true, "continuous") => Mode::Events(Quenched::new(tree, materials, seed)?),
        ("paper", true, _) => Mode::Batches(Quenched::new(tree, materials, seed)?),
        _ => {
            return Err(Error::parameter(
                "sampler",
                "'paper' with strength='quenched' (quenched strengths need no draws per pass)",
                "'classes'",
            ))
        }
    })
}
