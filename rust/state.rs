//! The saved state of an [`Engine`]: named scalars and plain arrays, one schema ([`ARRAYS`]),
//! written here once. Saving hands the arrays out in chunks, so a caller can stream them to a
//! file without a second copy of the sample; restoring is validation: every array's length is
//! checked against the others before the sample is built, and every derived quantity (the
//! arrays `P`, `C0`, `C1`, `Z`, `F`, the co-ordination numbers, the class membership, the
//! queue of critical stresses) is recomputed from the split sequence or checked in full.
//!
//! The tree is saved as its split sequence: the element split to make each appended pair of
//! children, in order. The paper's arrays follow from it (each pair's parent is `P`, its
//! digits are 0 and 1, `C0` of the parent is the pair's first index, `F` is SPLIT for a parent
//! and IN_SAMPLE for a new leaf), and a sequence can only be replayed if every split names an
//! in-sample leaf of its moment, so no file can describe a cycle or a shared child.

use std::collections::BTreeMap;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::classes::ClassBuckets;
use crate::engine::{check_config, Config, Engine, Mode};
use crate::error::{try_grow, Error, Result};
use crate::paper::LeafList;
use crate::quenched::Quenched;
use crate::record::{PassCounting, Record, RowsIn, StopReason};
use crate::split::Sample;
use crate::tree::{Tree, IN_SAMPLE, SPLIT};
use crate::wrap::Boundary;

/// Version of the schema below; a file of another version is refused.
pub const STATE_VERSION: u32 = 5;

/// Element type of a saved array (little-endian in a file).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dtype {
    U8,
    U32,
    U64,
    F64,
}

impl Dtype {
    /// numpy's name of the type, little-endian.
    pub fn numpy(self) -> &'static str {
        match self {
            Dtype::U8 => "|u1",
            Dtype::U32 => "<u4",
            Dtype::U64 => "<u8",
            Dtype::F64 => "<f8",
        }
    }
}

/// The arrays of a saved state, in file order.
pub const ARRAYS: &[(&str, Dtype)] = &[
    // F of the initial grid's elements as derived (a SPLIT later split is IN_SAMPLE here):
    // checked against the derivation, and it makes a file's size grow with its grid.
    ("grid_flags", Dtype::U8),
    // Positions (in the order of the new grid's leaves) of the initial triangles that are
    // voids, increasing.
    ("voids", Dtype::U32),
    // Per-triangle materials (empty for one material, whose parameters are the scalars m, a,
    // sigma0): (m, a, sigma0) of each material, then the material of each initial triangle
    // by position.
    ("materials", Dtype::F64),
    ("material_map", Dtype::U8),
    ("split_sequence", Dtype::U32),
    // The class sampler: (r, C, live members, entries) per class, then the entries.
    ("class_lists", Dtype::U64),
    ("class_entries", Dtype::U32),
    ("history_initial_counts", Dtype::U64),
    ("history_stress", Dtype::F64),
    ("history_n_triangles", Dtype::U64),
    ("history_passes", Dtype::U64),
    ("history_hit_max_passes", Dtype::U8),
    ("history_complete", Dtype::U8),
    // rows × `record_width`, row-major
    ("history_splits", Dtype::U64),
    // Version 5, for `crate::replay` (absent from older files): each row's own width; the
    // generator's word position and (quenched) the event stress at the record's start and
    // after each row; the class sampler's two words per pass (triangles selected, word
    // position once its counts were drawn).
    ("history_row_width", Dtype::U64),
    ("history_word_pos", Dtype::U64),
    ("history_event_stress", Dtype::F64),
    ("class_passes", Dtype::U64),
];

/// A scalar of the saved state.
#[derive(Debug, Clone, PartialEq)]
pub enum Scalar {
    Int(i128),
    Float(f64),
    Str(String),
    Bool(bool),
    Null,
}

/// A chunk of a saved array, handed out by [`Engine::state_chunk`].
#[derive(Debug, Clone, PartialEq)]
pub enum ArrayBuf {
    U8(Vec<u8>),
    U32(Vec<u32>),
    U64(Vec<u64>),
    F64(Vec<f64>),
}

/// A saved array handed to [`Engine::from_state`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ArrayIn<'a> {
    U8(&'a [u8]),
    U32(&'a [u32]),
    U64(&'a [u64]),
    F64(&'a [f64]),
}

impl Engine {
    /// The scalars of the state, by name.
    pub fn state_scalars(&self) -> Vec<(&'static str, Scalar)> {
        let (sampler, strength, stepping) = self.mode.names();
        let (i, j) = self.tree().grid();
        // (one material: the scene's parameters; several: the first initial triangle's, the
        // arrays `materials` and `material_map` holding all)
        let w = self.materials.get(0);
        let st = &self.stepping;
        let q = self.mode_quenched();
        let r = self.record.as_ref();
        let seed_hex: String = self
            .rng
            .get_seed()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        let int = |v: u64| Scalar::Int(i128::from(v));
        let opt = |v: Option<Scalar>| v.unwrap_or(Scalar::Null);
        vec![
            ("grid_i", int(u64::from(i))),
            ("grid_j", int(u64::from(j))),
            ("m", Scalar::Float(w.m)),
            ("a", Scalar::Float(w.a)),
            ("sigma0", Scalar::Float(w.sigma0)),
            ("seed", int(self.seed)),
            ("initial_survival", Scalar::Float(st.initial_survival)),
            ("factor", Scalar::Float(st.factor)),
            ("tolerance", Scalar::Float(st.tolerance)),
            ("max_passes", int(u64::from(st.max_passes))),
            ("snapshot_every", int(u64::from(st.snapshot_every))),
            ("sampler", Scalar::Str(sampler.into())),
            ("strength", Scalar::Str(strength.into())),
            ("stepping", Scalar::Str(stepping.into())),
            (
                "boundary",
                Scalar::Str(self.sample.boundary().name().into()),
            ),
            ("rng_seed", Scalar::Str(seed_hex)),
            ("rng_stream", int(self.rng.get_stream())),
            ("rng_word_pos", Scalar::Int(self.rng.get_word_pos() as i128)),
            ("quenched_seed_key", opt(q.map(|q| int(q.seed_key())))),
            ("quenched_stress", opt(q.map(|q| Scalar::Float(q.stress)))),
            ("record", Scalar::Bool(r.is_some())),
            ("record_width", int(r.map_or(0, |r| r.width() as u64))),
            (
                "stopped_by",
                Scalar::Str(r.and_then(|r| r.stopped_by).map_or("", |s| s.name()).into()),
            ),
            ("capped_at", opt(r.and_then(|r| r.capped_at).map(int))),
            // whether the record keeps its replay marks (version 5 does; a record restored
            // from a version-4 file and saved again has none, and says so here)
            (
                "record_marks",
                opt(r.map(|r| Scalar::Bool(r.marks.is_some()))),
            ),
            // the dimension: layers of a block of cubes, 0 for the plane grid
            ("grid_k", int(u64::from(self.tree().layers()))),
        ]
    }

    fn mode_quenched(&self) -> Option<&Quenched> {
        match &self.mode {
            Mode::Events(q) | Mode::Batches(q) => Some(q),
            _ => None,
        }
    }

    /// Length of saved array `name`.
    pub fn state_len(&self, name: &str) -> Result<usize> {
        let tree = self.tree();
        let rows = self.record.as_ref().map_or(0, Record::len);
        let marks = self.record.as_ref().and_then(|r| r.marks.as_ref());
        Ok(match name {
            "grid_flags" => tree.initial_elements() as usize,
            "voids" => tree.voids().len(),
            "materials" if self.materials.is_uniform() => 0,
            "materials" => 3 * self.materials.len(),
            "material_map" if self.materials.is_uniform() => 0,
            "material_map" => tree.initial_count() as usize,
            "split_sequence" => tree.n_splits(),
            "class_lists" => match &self.mode {
                Mode::Classes(b) => 4 * b.n_lists(),
                _ => 0,
            },
            "class_entries" => match &self.mode {
                Mode::Classes(b) => b.n_entries() as usize,
                _ => 0,
            },
            "history_initial_counts" => self.record.as_ref().map_or(0, |r| r.initial_counts.len()),
            "history_row_width" => rows,
            "history_word_pos" => marks.map_or(0, |m| m.word_pos.len()),
            "history_event_stress" => marks.map_or(0, |m| m.event_stress.len()),
            "class_passes" => match &self.mode {
                Mode::Classes(b) => b.pass_log().len(),
                _ => 0,
            },
            "history_splits" => self.record.as_ref().map_or(0, |r| rows * r.width()),
            "history_stress"
            | "history_n_triangles"
            | "history_passes"
            | "history_hit_max_passes"
            | "history_complete" => rows,
            other => return Err(unknown(other)),
        })
    }

    /// Elements `start..stop` of saved array `name`, in a new buffer.
    pub fn state_chunk(&self, name: &str, start: usize, stop: usize) -> Result<ArrayBuf> {
        let len = self.state_len(name)?;
        if start > stop || stop > len {
            return Err(Error::IndexOutOfRange {
                index: stop as u64,
                len: len as u64,
            });
        }
        let n = stop - start;
        let tree = self.tree();
        let slice = |v: &[u64]| ArrayBuf::U64(v[start..stop].to_vec());
        let record = self.record.as_ref();
        Ok(match name {
            "grid_flags" => {
                ArrayBuf::U8((start..stop).map(|e| grid_flag(tree, e as u32)).collect())
            }
            "voids" => ArrayBuf::U32(tree.voids()[start..stop].iter().map(|v| v.0).collect()),
            "materials" => {
                let flat = self
                    .materials
                    .list()
                    .iter()
                    .flat_map(|w| [w.m, w.a, w.sigma0]);
                ArrayBuf::F64(flat.skip(start).take(n).collect())
            }
            "material_map" => {
                let positions = tree.initial_positions()?;
                ArrayBuf::U8(
                    positions[start..stop]
                        .iter()
                        .map(|&t| tree.material(t))
                        .collect(),
                )
            }
            "split_sequence" => {
                let mut out = zeroed(n)?;
                tree.split_sequence_into(start, &mut out);
                ArrayBuf::U32(out)
            }
            "class_lists" => match &self.mode {
                Mode::Classes(b) => slice(&b.export_classes().concat()),
                _ => ArrayBuf::U64(Vec::new()),
            },
            "class_entries" => {
                let mut out = zeroed(n)?;
                if let Mode::Classes(b) = &self.mode {
                    b.export_entries(start as u64, &mut out);
                }
                ArrayBuf::U32(out)
            }
            "class_passes" => match &self.mode {
                Mode::Classes(b) => slice(b.pass_log()),
                _ => ArrayBuf::U64(Vec::new()),
            },
            _ => {
                let Some(r) = record else {
                    return Ok(empty_of(name));
                };
                match name {
                    "history_initial_counts" => slice(&r.initial_counts),
                    "history_stress" => ArrayBuf::F64(r.stress[start..stop].to_vec()),
                    "history_n_triangles" => slice(&r.n_triangles),
                    "history_passes" => slice(&r.passes),
                    "history_hit_max_passes" => {
                        ArrayBuf::U8(r.hit_max_passes[start..stop].to_vec())
                    }
                    "history_complete" => ArrayBuf::U8(r.complete[start..stop].to_vec()),
                    "history_row_width" => {
                        ArrayBuf::U64((start..stop).map(|k| r.row(k).len() as u64).collect())
                    }
                    "history_word_pos" => slice(r.marks.as_ref().map_or(&[][..], |m| &m.word_pos)),
                    "history_event_stress" => {
                        let e = r.marks.as_ref().map_or(&[][..], |m| &m.event_stress);
                        ArrayBuf::F64(e[start..stop].to_vec())
                    }
                    _ => ArrayBuf::U64(r.splits_range(r.width(), start, stop)?),
                }
            }
        })
    }

    /// Rebuild an engine from a saved state (see the module doc). Every failure is an
    /// [`Error::InvalidState`] naming the field at fault, or a parameter error naming the
    /// parameter; nothing is allocated in proportion to a size that the arrays do not back.
    pub fn from_state(
        scalars: &BTreeMap<String, Scalar>,
        arrays: &BTreeMap<&str, ArrayIn<'_>>,
    ) -> Result<Engine> {
        let mut config = config_from(scalars).map_err(as_state)?;
        (config.materials, config.material_map) = saved_materials(
            array_f64(arrays, "materials")?,
            array_u8(arrays, "material_map")?,
        )?;
        let get = |name: &'static str| {
            scalars
                .get(name)
                .ok_or_else(|| Error::state(name, "missing"))
        };
        let int = |name: &'static str| match get(name)? {
            Scalar::Int(v) => Ok(*v),
            other => Err(Error::state(
                name,
                format!("an integer expected, got {other:?}"),
            )),
        };
        let string = |name: &'static str| match get(name)? {
            Scalar::Str(v) => Ok(v.clone()),
            other => Err(Error::state(
                name,
                format!("a string expected, got {other:?}"),
            )),
        };
        let small = |name: &'static str, lo: i128, hi: i128| {
            let v = int(name)?;
            if (lo..=hi).contains(&v) {
                Ok(v as i64)
            } else {
                Err(Error::state(name, format!("{v} is outside [{lo}, {hi}]")))
            }
        };
        small("grid_i", 1, 4096)?;
        small("grid_j", 1, 4096)?;
        let (materials, map, stepping, seed) = check_config(&config).map_err(as_state)?;
        let (i, j, layers) = crate::engine::check_grid(&config).map_err(as_state)?;
        let positions = crate::grid::initial_count(i, j, layers);
        if !config.material_map.is_empty() && config.material_map.len() as u64 != positions {
            return Err(Error::state(
                "material_map",
                format!(
                    "{} entries for the {positions} initial triangles of a {i} x {j} grid",
                    config.material_map.len()
                ),
            ));
        }
        let grid_flags = array_u8(arrays, "grid_flags")?;
        let minimum = 2 * positions - 1;
        if (grid_flags.len() as u64) < minimum {
            return Err(Error::state(
                "grid_flags",
                format!(
                    "{} values for a {i} x {j} grid, which has at least {minimum} elements",
                    grid_flags.len()
                ),
            ));
        }
        let splits = array_u32(arrays, "split_sequence")?;
        let boundary = Boundary::parse(&config.boundary).map_err(as_state)?;
        let voids = array_u32(arrays, "voids")?;
        if voids.len() as u64 >= positions {
            return Err(Error::state(
                "voids",
                format!("{} voids on a grid of {positions} elements", voids.len()),
            ));
        }
        let tracking = materials.keeps_coordination();
        let scene = crate::tree::Scene {
            grid: (i, j),
            layers,
            voids,
            materials: &map,
        };
        let sample =
            Sample::from_split_sequence(&scene, splits, boundary, tracking).map_err(as_state)?;
        let tree = sample.tree();
        if grid_flags.len() != tree.initial_elements() as usize
            || (0..grid_flags.len()).any(|e| grid_flags[e] != grid_flag(tree, e as u32))
        {
            return Err(Error::state(
                "grid_flags",
                "the initial grid differs from this grid's derivation",
            ));
        }
        let mode = restore_mode(&config, &sample, &materials, scalars, arrays).map_err(as_state)?;
        let rng = restore_rng(
            &string("rng_seed")?,
            int("rng_stream")?,
            int("rng_word_pos")?,
        )?;
        let mut engine = Engine {
            sample,
            materials,
            rng,
            mode,
            stepping,
            seed,
            record: None,
            damaged: false,
        };
        let record = match get("record")? {
            Scalar::Bool(true) => {
                let first = engine.initial_stress()?;
                let width = small("record_width", 0, 1 << 16)? as usize;
                let capped_at = match get("capped_at")? {
                    Scalar::Null => None,
                    Scalar::Int(v) if *v >= 0 && *v <= i128::from(u32::MAX) => Some(*v as u64),
                    other => return Err(Error::state("capped_at", format!("{other:?}"))),
                };
                let stopped_by = StopReason::parse(&string("stopped_by")?)
                    .map_err(|e| Error::state("stopped_by", e.to_string()))?;
                let initial = array_u64(arrays, "history_initial_counts")?;
                let mut initial_counts = Vec::new();
                try_grow(&mut initial_counts, initial.len())?;
                initial_counts.extend_from_slice(initial);
                Some(Record::restore(
                    first,
                    stepping.factor,
                    initial_counts,
                    RowsIn {
                        stress: array_f64(arrays, "history_stress")?,
                        n_triangles: array_u64(arrays, "history_n_triangles")?,
                        passes: array_u64(arrays, "history_passes")?,
                        hit_max_passes: array_u8(arrays, "history_hit_max_passes")?,
                        complete: array_u8(arrays, "history_complete")?,
                        splits: array_u64(arrays, "history_splits")?,
                        row_width: array_u64(arrays, "history_row_width")?,
                        word_pos: array_u64(arrays, "history_word_pos")?,
                        event_stress: array_f64(arrays, "history_event_stress")?,
                    },
                    width,
                    stopped_by,
                    capped_at,
                    &engine.tree().counts_by_order(),
                )?)
            }
            Scalar::Bool(false) => {
                for (name, _) in ARRAYS.iter().filter(|(n, _)| n.starts_with("history_")) {
                    if arrays.get(name).is_some_and(|a| !a.is_empty()) {
                        return Err(Error::state(name, "rows without a record"));
                    }
                }
                None
            }
            other => {
                return Err(Error::state(
                    "record",
                    format!("a boolean expected, got {other:?}"),
                ))
            }
        };
        if let Some(r) = record.as_ref() {
            check_stopping(r, scalars.get("record_marks"))?;
        }
        engine.record = record;
        check_parts_agree(&mut engine, splits)?;
        Ok(engine)
    }
}

/// The checks that tie a restored engine's parts to one another, each a state no run could
/// have left refused by the field it names: the generator is its seed's, the record's passes
/// are the formulation's and its rows' splits are the split sequence's, and quenched
/// strengths agree with the record (see [`check_quenched`]).
fn check_parts_agree(engine: &mut Engine, splits: &[u32]) -> Result<()> {
    let fresh = ChaCha8Rng::seed_from_u64(engine.seed);
    if engine.rng.get_seed() != fresh.get_seed() {
        return Err(Error::state(
            "rng_seed",
            format!("not the generator of seed {}", engine.seed),
        ));
    }
    if engine.rng.get_stream() != 0 {
        return Err(Error::state(
            "rng_stream",
            format!("{}: the passes draw from stream 0", engine.rng.get_stream()),
        ));
    }
    let counting = match &engine.mode {
        Mode::Paper(_) | Mode::Classes(_) => PassCounting::EveryPass,
        Mode::Batches(_) => PassCounting::SplittingPasses,
        Mode::Events(_) => PassCounting::NoPasses,
    };
    if let Some(q) = engine.mode_quenched() {
        if engine.rng.get_word_pos() != 0 {
            return Err(Error::state(
                "rng_word_pos",
                format!(
                    "{}: quenched strengths draw nothing from the generator of the passes",
                    engine.rng.get_word_pos()
                ),
            ));
        }
        if q.seed_key() != Quenched::seed_key_for(engine.seed) {
            return Err(Error::state(
                "quenched_seed_key",
                format!("not the key of the strengths of seed {}", engine.seed),
            ));
        }
    }
    let Some(record) = engine.record.as_ref() else {
        return Ok(());
    };
    record.check_passes(engine.stepping.max_passes, counting)?;
    let rows = check_split_rows(record, engine.sample.tree(), splits)?;
    let Engine {
        sample,
        materials,
        mode,
        ..
    } = engine;
    match mode {
        Mode::Events(q) => check_quenched(q, sample.tree(), materials, record, &rows, true)?,
        Mode::Batches(q) => check_quenched(q, sample.tree(), materials, record, &rows, false)?,
        _ => (),
    }
    check_marks(engine)
}

/// The cap and the stopping of a restored record against each other and its rows, each a
/// state no run leaves: a run the memory cap stopped (`stopped_by = max_triangles`) says where
/// (`capped_at`), at its last row (which the cap cut short) or just after it (the cap refused
/// the next pass): a cap is that of the last call, so no complete row follows it. A record
/// that says it keeps no replay marks (`record_marks = false`) holds none.
fn check_stopping(record: &Record, marks_said: Option<&Scalar>) -> Result<()> {
    let n = record.len() as u64;
    if record.stopped_by == Some(StopReason::MaxTriangles) {
        let Some(c) = record.capped_at else {
            return Err(Error::state(
                "capped_at",
                "null on a run the memory cap stopped (stopped_by = max_triangles)",
            ));
        };
        let cut_short = c + 1 == n && record.complete[c as usize] == 0;
        if c != n && !cut_short {
            return Err(Error::state(
                "capped_at",
                format!(
                    "{c} with {} rows after it, on a run the memory cap stopped: the cap is at \
                     the last row ({}, cut short) or just after it ({n})",
                    n - c.min(n),
                    n.saturating_sub(1)
                ),
            ));
        }
    }
    // (a record that says it has marks and has none is refused by the file's reader, which
    // knows the file's version: `_store._check_version_fields`)
    match (marks_said, record.marks.is_some()) {
        (Some(Scalar::Bool(false)), true) => Err(Error::state(
            "record_marks",
            "false, but the record holds replay marks",
        )),
        (None | Some(Scalar::Bool(_) | Scalar::Null), _) => Ok(()),
        (Some(other), _) => Err(Error::state(
            "record_marks",
            format!("a boolean expected, got {other:?}"),
        )),
    }
}

/// The marks of a record ([`crate::record::Marks`]) against the live state: the generator
/// never goes back, and stands at the last mark unless the memory cap stopped the run (a pass
/// it refused may have drawn after the last row); the event stresses are kept exactly for
/// quenched strengths and end at the events' stress.
fn check_marks(engine: &Engine) -> Result<()> {
    let Some(record) = engine.record.as_ref() else {
        return Ok(());
    };
    let Some(marks) = record.marks.as_ref() else {
        return Ok(());
    };
    let now = u64::try_from(engine.rng.get_word_pos()).unwrap_or(u64::MAX);
    if marks.word_pos.windows(2).any(|w| w[1] < w[0]) || marks.word_pos.last() > Some(&now) {
        return Err(Error::state(
            "history_word_pos",
            format!("not increasing up to the generator's position {now}"),
        ));
    }
    let last = marks.word_pos.last().copied().unwrap_or(0);
    if record.capped_at.is_none() && last != now {
        // A continuation from here would draw other numbers than the run did.
        return Err(Error::state(
            "rng_word_pos",
            format!(
                "{now}, past the record's last mark {last}, on a run no memory cap stopped \
                 (nothing draws after the last increment)"
            ),
        ));
    }
    match (engine.mode_quenched(), marks.event_stress.last()) {
        (None, None) => Ok(()),
        (Some(q), Some(&e)) if e == q.stress => Ok(()),
        (q, e) => Err(Error::state(
            "history_event_stress",
            format!(
                "ends at {e:?}, the events' stress is {:?}",
                q.map(|q| q.stress)
            ),
        )),
    }
}

/// Each row's splits per size order must be those of its stretch of the split sequence (the
/// record's splits are the sequence's last ones, in order; those before it were made by hand
/// before the compression). Returns where the record's splits start in the sequence, and
/// where each row's stretch ends.
fn check_split_rows(record: &Record, tree: &Tree, splits: &[u32]) -> Result<(usize, Vec<usize>)> {
    let bad = |why: String| Err(Error::state("history_splits", why));
    let width = record.width();
    let mut ends = Vec::new();
    try_grow(&mut ends, record.len())?;
    let mut total = 0usize;
    for k in 0..record.len() {
        let n = record.row(k).iter().try_fold(0usize, |a, &b| {
            usize::try_from(b).ok().and_then(|b| a.checked_add(b))
        });
        match n.and_then(|n| total.checked_add(n)) {
            Some(t) if t <= splits.len() => total = t,
            _ => {
                return bad(format!(
                    "the rows split more than the {} splits",
                    splits.len()
                ))
            }
        }
        ends.push(total);
    }
    let before = splits.len() - total;
    let mut counts: Vec<u64> = Vec::new();
    try_grow(&mut counts, width)?;
    counts.resize(width, 0);
    let mut from = before;
    for (k, end) in ends.iter_mut().enumerate() {
        *end += before;
        counts.fill(0);
        for s in from..*end {
            let r = tree.split_size_order(s);
            match usize::try_from(r).ok().filter(|&r| r < width) {
                Some(r) => counts[r] += 1,
                None => return bad(format!("row {k} splits a triangle of size order {r}")),
            }
        }
        let row = record.row(k);
        if counts[..row.len()] != *row || counts[row.len()..].iter().any(|&c| c != 0) {
            return bad(format!(
                "row {k}'s splits per size order are not those of its increment in the \
                 split sequence (splits {from}..{end})"
            ));
        }
        from = *end;
    }
    Ok((before, ends))
}

/// Quenched strengths against the record: the stress reached by the events lies within the
/// last increment that split (the increments' formulation: exactly its stress); after an
/// increment that ran to its end every in-sample triangle breaks above its stress (or it
/// would have broken in it); and every triangle split in an increment had a σ_c the stress
/// reached (its σ_c at C = 3 at most the increment's stress). A file of another material, key
/// or event stress, which would continue below its own last stress, fails one of these.
fn check_quenched(
    q: &mut Quenched,
    tree: &Tree,
    materials: &crate::material::Materials,
    record: &Record,
    (before, ends): &(usize, Vec<usize>),
    continuous: bool,
) -> Result<()> {
    let stepped = record.stepped_to()?;
    let n = record.len();
    let split_in = |k: usize| ends[k] > if k == 0 { *before } else { ends[k - 1] };
    let last_split = (0..n).rev().find(|&k| split_in(k));
    if let Some(k) = last_split {
        let complete = |j: usize| record.complete[j] == 1;
        let (low, high) = if !continuous {
            // a pass that split something raised the event stress to its increment's
            (record.stress[k], record.stress[k])
        } else if !complete(k) {
            // a row stopped by the memory cap is recorded at its last event
            (record.stress[k], record.stress[k])
        } else if k == 0 {
            (0.0, stepped[k])
        } else if complete(k - 1) {
            // everything at or below the increment before broke in it
            (stepped[k - 1], stepped[k])
        } else {
            (record.stress[k - 1], stepped[k])
        };
        if !(low..=high).contains(&q.stress) {
            return Err(Error::state(
                "quenched_stress",
                format!(
                    "{:e}, outside [{low:e}, {high:e}] where increment {k}, the last that split, \
                     leaves it",
                    q.stress
                ),
            ));
        }
    }
    let bad = |why: String| Err(Error::state("critical stresses", why));
    if let Some(k) = n.checked_sub(1) {
        let ran_to_its_end = record.complete[k] == 1 && record.hit_max_passes[k] == 0;
        if ran_to_its_end {
            let limit = libm::log(stepped[k]);
            if let Some((t, log_sigma)) = q.weakest(tree, materials)? {
                if log_sigma <= limit {
                    return bad(format!(
                        "in-sample triangle {t} breaks at σ_c = {:e}, at or below the stress \
                         {:e} of the last increment, which it survived: the materials (m, a, \
                         sigma0), the strengths or the record are not this sample's",
                        libm::exp(log_sigma),
                        stepped[k]
                    ));
                }
            }
        }
    }
    q.split_strengths(tree, materials, |s, t, lower| {
        if s < *before {
            return Ok(()); // split by hand, before the record
        }
        let k = ends.partition_point(|&e| e <= s);
        if lower > libm::log(stepped[k]) {
            return bad(format!(
                "triangle {t}, split in increment {k} at a stress of {:e}, could not break \
                 below {:e}: the materials (m, a, sigma0), the strengths or the record are \
                 not this sample's",
                stepped[k],
                libm::exp(lower)
            ));
        }
        Ok(())
    })
}

impl ArrayIn<'_> {
    pub fn len(&self) -> usize {
        match self {
            ArrayIn::U8(a) => a.len(),
            ArrayIn::U32(a) => a.len(),
            ArrayIn::U64(a) => a.len(),
            ArrayIn::F64(a) => a.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The parameters of a new engine, by the names of [`Engine::state_scalars`] (a missing
/// `stepping`, or a null one, is the formulation's default). Not range-checked: that is
/// [`Engine::new`]'s work.
pub fn config_from(scalars: &BTreeMap<String, Scalar>) -> Result<Config> {
    let get = |name: &'static str| {
        scalars
            .get(name)
            .ok_or_else(|| Error::parameter(name, "given", "nothing"))
    };
    let wrong =
        |name: &'static str, what: &str, v: &Scalar| Error::parameter(name, what, format!("{v:?}"));
    let int = |name: &'static str| match get(name)? {
        Scalar::Int(v) => {
            i64::try_from(*v).map_err(|_| wrong(name, "a 64-bit integer", &Scalar::Int(*v)))
        }
        v => Err(wrong(name, "an integer", v)),
    };
    let float = |name: &'static str| match get(name)? {
        Scalar::Float(v) => Ok(*v),
        Scalar::Int(v) => Ok(*v as f64),
        v => Err(wrong(name, "a real number", v)),
    };
    let string = |name: &'static str| match get(name)? {
        Scalar::Str(v) => Ok(v.clone()),
        v => Err(wrong(name, "a string", v)),
    };
    Ok(Config {
        grid: (int("grid_i")?, int("grid_j")?),
        // a state saved before the third dimension has no grid_k: the plane
        layers: match scalars.get("grid_k") {
            None | Some(Scalar::Null) => 0,
            Some(_) => int("grid_k")?,
        },
        m: float("m")?,
        a: float("a")?,
        sigma0: float("sigma0")?,
        seed: match get("seed")? {
            Scalar::Int(v) => *v,
            v => return Err(wrong("seed", "an integer", v)),
        },
        initial_survival: float("initial_survival")?,
        factor: float("factor")?,
        tolerance: float("tolerance")?,
        max_passes: int("max_passes")?,
        snapshot_every: int("snapshot_every")?,
        sampler: string("sampler")?,
        strength: string("strength")?,
        stepping: match scalars.get("stepping") {
            None | Some(Scalar::Null) => None,
            Some(_) => Some(string("stepping")?),
        },
        boundary: string("boundary")?,
        // (arrays of the state, not scalars: read by `Engine::from_state`)
        voids: Vec::new(),
        materials: Vec::new(),
        material_map: Vec::new(),
    })
}

/// The sets and the map of a saved state's materials (both empty for one material):
/// `materials` holds 3 values per material, `material_map` one index per initial triangle. The
/// sets are checked by [`check_config`] like new ones; the map's length against the grid.
fn saved_materials(materials: &[f64], map: &[u8]) -> Result<(Vec<[f64; 3]>, Vec<u8>)> {
    if materials.is_empty() && map.is_empty() {
        return Ok((Vec::new(), Vec::new()));
    }
    if materials.is_empty() || map.is_empty() {
        return Err(Error::state(
            "material_map",
            "materials without a map, or a map without materials",
        ));
    }
    let n = materials.len() / 3;
    if materials.len() % 3 != 0 || n > crate::material::MAX_MATERIALS {
        return Err(Error::state(
            "materials",
            format!(
                "{} values: 3 per material, 1 to {} materials",
                materials.len(),
                crate::material::MAX_MATERIALS
            ),
        ));
    }
    if let Some(k) = map.iter().find(|&&k| usize::from(k) >= n) {
        return Err(Error::state("material_map", format!("material {k} of {n}")));
    }
    let mut sets = Vec::new();
    try_grow(&mut sets, n)?;
    sets.extend(materials.chunks_exact(3).map(|m| [m[0], m[1], m[2]]));
    let mut out = Vec::new();
    try_grow(&mut out, map.len())?;
    out.extend_from_slice(map);
    Ok((sets, out))
}

/// A parameter out of range in a saved state is a fault of the state, named by the parameter.
fn as_state(e: Error) -> Error {
    match e {
        Error::InvalidParameter { name, allowed, got } => {
            Error::state(name, format!("must be {allowed}, got {got}"))
        }
        other => other,
    }
}

/// F of initial element `e` as the grid derivation left it.
fn grid_flag(tree: &Tree, e: u32) -> u8 {
    let f = tree.flag(e);
    if f == SPLIT && tree.child0(e) >= tree.initial_elements() {
        IN_SAMPLE
    } else {
        f
    }
}

fn zeroed<T: Copy + Default>(n: usize) -> Result<Vec<T>> {
    let mut v = Vec::new();
    try_grow(&mut v, n)?;
    v.resize(n, T::default());
    Ok(v)
}

fn unknown(name: &str) -> Error {
    Error::state(
        "arrays",
        format!("{name:?} is not an array of the saved state"),
    )
}

fn empty_of(name: &str) -> ArrayBuf {
    match ARRAYS.iter().find(|(n, _)| *n == name).map(|(_, d)| *d) {
        Some(Dtype::U8) => ArrayBuf::U8(Vec::new()),
        Some(Dtype::U32) => ArrayBuf::U32(Vec::new()),
        Some(Dtype::F64) => ArrayBuf::F64(Vec::new()),
        _ => ArrayBuf::U64(Vec::new()),
    }
}

macro_rules! typed_array {
    ($fn:ident, $variant:ident, $t:ty) => {
        fn $fn<'a>(arrays: &BTreeMap<&str, ArrayIn<'a>>, name: &'static str) -> Result<&'a [$t]> {
            match arrays.get(name) {
                None => Ok(&[]),
                Some(ArrayIn::$variant(a)) => Ok(a),
                Some(_) => Err(Error::state(name, "wrong element type")),
            }
        }
    };
}
typed_array!(array_u8, U8, u8);
typed_array!(array_u32, U32, u32);
typed_array!(array_u64, U64, u64);
typed_array!(array_f64, F64, f64);

fn restore_mode(
    config: &Config,
    sample: &Sample,
    materials: &crate::material::Materials,
    scalars: &BTreeMap<String, Scalar>,
    arrays: &BTreeMap<&str, ArrayIn<'_>>,
) -> Result<Mode> {
    let tree = sample.tree();
    let lists = array_u64(arrays, "class_lists")?;
    let entries = array_u32(arrays, "class_entries")?;
    let quenched = (
        scalars.get("quenched_seed_key"),
        scalars.get("quenched_stress"),
    );
    let names = (
        config.sampler.as_str(),
        config.strength.as_str(),
        config.stepping.as_deref().unwrap_or(""),
    );
    let is_classes = names == ("classes", "paper", "increments");
    if !is_classes && (!lists.is_empty() || !entries.is_empty()) {
        return Err(Error::state(
            "class_lists",
            "lists for a sampler that keeps none",
        ));
    }
    let is_quenched = config.strength == "quenched";
    if !is_quenched && !matches!(quenched, (Some(Scalar::Null), Some(Scalar::Null))) {
        return Err(Error::state(
            "quenched_seed_key",
            "thresholds for a sample with the paper's strengths",
        ));
    }
    let restored = |materials| -> Result<Quenched> {
        let key = match quenched.0 {
            Some(Scalar::Int(k)) if (0..=i128::from(u64::MAX)).contains(k) => *k as u64,
            other => return Err(Error::state("quenched_seed_key", format!("{other:?}"))),
        };
        let stress = match quenched.1 {
            Some(Scalar::Float(s)) if s.is_finite() && (0.0..=1e300).contains(s) => *s,
            other => return Err(Error::state("quenched_stress", format!("{other:?}"))),
        };
        Quenched::restore(tree, materials, key, stress)
    };
    Ok(match names {
        ("paper", "paper", "increments") => Mode::Paper(LeafList::default()),
        ("classes", "paper", "increments") => {
            if lists.len() % 4 != 0 {
                return Err(Error::state("class_lists", "not a whole number of classes"));
            }
            let classes: Vec<[u64; 4]> = lists
                .chunks_exact(4)
                .map(|c| [c[0], c[1], c[2], c[3]])
                .collect();
            let log = array_u64(arrays, "class_passes")?;
            // (a file of version 5 keeps the log with its marks; an older one has neither)
            let kept = !array_u64(arrays, "history_word_pos")?.is_empty()
                || scalars.get("record") != Some(&Scalar::Bool(true));
            Mode::Classes(ClassBuckets::import(tree, &classes, entries, kept.then_some(log))?)
        }
        ("paper", "quenched", "continuous") => Mode::Events(restored(materials)?),
        ("paper", "quenched", "increments") => Mode::Batches(restored(materials)?),
        (sampler, strength, stepping) => {
            return Err(Error::state(
                "sampler",
                format!("no formulation is sampler={sampler:?}, strength={strength:?}, stepping={stepping:?}"),
            ))
        }
    })
}

fn restore_rng(seed_hex: &str, stream: i128, word_pos: i128) -> Result<ChaCha8Rng> {
    let bad = |why: &str| Error::state("rng_seed", why.to_string());
    if seed_hex.len() != 64 || !seed_hex.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(bad("not 64 hexadecimal digits"));
    }
    let mut seed = [0u8; 32];
    for (k, byte) in seed.iter_mut().enumerate() {
        *byte = u8::from_str_radix(&seed_hex[2 * k..2 * k + 2], 16)
            .map_err(|_| bad("not hexadecimal"))?;
    }
    let stream =
        u64::try_from(stream).map_err(|_| Error::state("rng_stream", format!("{stream}")))?;
    // The generator's position is a 68-bit word counter.
    if !(0..1i128 << 68).contains(&word_pos) {
        return Err(Error::state(
            "rng_word_pos",
            format!("{word_pos} is outside [0, 2^68)"),
        ));
    }
    let mut rng = ChaCha8Rng::from_seed(seed);
    rng.set_stream(stream);
    rng.set_word_pos(word_pos as u128);
    Ok(rng)
}
