//! The sample as it was after any increment of its compression, brought back from the split
//! sequence rather than by running the compression again.
//!
//! The tree is its split sequence ([`crate::state`]): the elements split, in the order they
//! split, and row `k` of the record says how many splits increment `k` made, so the tree
//! after increment `k` is a prefix of the sequence. What the prefix cannot give back is kept
//! per increment in the record's [`Marks`]: the generator's word position (the paper's pass
//! draws one or two words per triangle, a number no prefix tells) and, for quenched
//! strengths, the stress the events had reached. The class sampler's lists are the one
//! sampler state that depends on the order of its random picks: its log
//! ([`crate::classes::ClassBuckets`]) holds, per pass, the triangles the pass selected and
//! where the generator stood once it had drawn the binomial counts, so a replayed pass reads
//! its counts from the split sequence, sets the generator there and makes the same picks
//! (one draw per pick) without evaluating eq. (1) or drawing a binomial.
//!
//! The rest is rebuilt as a load rebuilds it: the paper's pass keeps only a cache of class
//! codes, and the quenched queue is remade from the tree when it is next used. A replayed
//! sample is therefore equal, array for array and in every saved scalar, to one whose
//! compression was stopped after `k` increments (`increments = k`), and continues exactly as
//! it would.
//!
//! Cost: one split per split of the prefix (the search that keeps the co-ordination numbers,
//! as in the run), plus, for the class sampler, one draw per pick; nothing per triangle per
//! pass. A [`Replay`] advances one engine from increment to increment, so a sequence of
//! increments costs what the last one does.

use crate::classes::pick_and_split;
use crate::engine::{Config, Engine, Mode};
use crate::error::{try_grow, Error, Result};
use crate::record::{Mark, Marks, Record, Row, StopReason};
use crate::state::{config_from, ArrayBuf, Scalar};

impl Engine {
    /// The part of the state after an increment that the split sequence cannot give back.
    pub(crate) fn mark(&self) -> Mark {
        Mark {
            word_pos: u64::try_from(self.rng.get_word_pos()).unwrap_or(u64::MAX),
            event_stress: self.event_stress(),
        }
    }

    /// Where each increment's splits end in the split sequence: entry 0 where the record
    /// starts (the splits made before the compression, by `split` or a pass of one's own),
    /// entry `k` after increment `k`; one entry (all the splits) before any compression.
    /// Increment `k` appended elements `initial + 2 e[k−1]` to `initial + 2 e[k] − 1`.
    pub fn increment_ends(&self) -> Vec<u64> {
        let n = self.tree().n_splits() as u64;
        let Some(record) = self.record.as_ref() else {
            return vec![n];
        };
        let made: Vec<u64> = (0..record.len())
            .map(|k| record.row(k).iter().sum::<u64>())
            .collect();
        let total: u64 = made.iter().sum();
        let mut ends = vec![n.saturating_sub(total)];
        for m in made {
            ends.push(ends[ends.len() - 1] + m);
        }
        ends
    }

    /// A new engine exactly as this one was after increment `k` of its compression (`k` in
    /// `[0, increments]`; 0 is the sample when the compression started, the initial grid
    /// unless it was split by hand first; `increments` is this engine itself). Its arrays,
    /// generator, sampler lists and record (the rows before `k`, stopped by `increments`,
    /// or by the memory cap if increment `k` was the one it cut short) are those of a run of
    /// the same parameters stopped after `k` increments, and it continues as that run would.
    /// Costs one split per split of the prefix (see the module).
    ///
    /// An [`Error::InvalidParameter`] naming `k` for a `k` out of range, or one that this
    /// sample cannot give exactly: a record restored from a file of version 4 or older (no
    /// marks), or the class sampler's lists after splits made by hand before its
    /// compression.
    pub fn at_increment(&self, k: i64) -> Result<Engine> {
        let len = self.record.as_ref().map_or(0, Record::len);
        if !(0..=len as i64).contains(&k) {
            return Err(Error::parameter(
                "k",
                format!("an increment in [0, {len}] (the increments applied)"),
                k,
            ));
        }
        if k as usize == len {
            return Ok(self.clone());
        }
        let (mut replay, mut engine) = Replay::start(self, Some(k as usize))?;
        replay.advance(&mut engine, k)?;
        Ok(engine)
    }
}

/// A cursor that advances one engine (made by [`Replay::start`]) through the increments of
/// another's compression, from what it copied of it: the split sequence and the record.
#[derive(Debug, Clone)]
pub struct Replay {
    splits: Vec<u32>,
    record: Record,
    /// Where each row's splits end in `splits` (entry 0: where the record starts).
    ends: Vec<usize>,
    /// The class sampler's log of the record's passes (two words per pass).
    log: Vec<u64>,
    /// The source's generator position and stopping when it was copied (the state after its
    /// last increment may have drawn more: a pass the memory cap refused).
    last: (u128, Option<StopReason>, Option<u64>),
    /// Increments replayed into the engine, and the class passes read.
    at: usize,
    log_at: usize,
}

impl Replay {
    /// A cursor over `source`'s increments and the engine at increment 0 (a clone of the
    /// source when it has no record). `wanted` is the last increment the caller will ask
    /// for, if it knows (only that prefix of the split sequence is copied, and the error for
    /// a sample that cannot give it names it); `None`: any.
    pub fn start(source: &Engine, wanted: Option<usize>) -> Result<(Replay, Engine)> {
        if source.damaged {
            return Err(Error::Damaged);
        }
        let Some(record) = source.record.as_ref() else {
            let replay = Replay {
                splits: Vec::new(),
                record: Record::new(0.0, 1.0, Vec::new()),
                ends: vec![source.tree().n_splits()],
                log: Vec::new(),
                last: (0, None, None),
                at: 0,
                log_at: 0,
            };
            return Ok((replay, source.clone()));
        };
        let len = record.len();
        let ends: Vec<usize> = source
            .increment_ends()
            .iter()
            .map(|&e| e as usize)
            .collect();
        let before = ends[0];
        let cannot = |why: &str| {
            Error::parameter(
                "k",
                format!("{len} (the current state) only: {why}"),
                wanted.map_or_else(|| "an earlier increment".into(), |k| k.to_string()),
            )
        };
        let Some(marks) = record.marks.as_ref() else {
            return Err(cannot(
                "this sample's record was restored from a file of version 4 or older, which \
                 kept no generator position per increment",
            ));
        };
        let classes = matches!(source.mode, Mode::Classes(_));
        if classes && before > 0 {
            return Err(cannot(
                "the class sampler's lists are not kept for splits made before the \
                 compression (by split() or fracture_pass())",
            ));
        }
        let log = match &source.mode {
            Mode::Classes(b) => {
                let Some(log) = b.log.as_deref() else {
                    return Err(cannot(
                        "this sample's class sampler was restored from a file of version 4 or \
                         older, which kept no log of its passes",
                    ));
                };
                // The record's passes are the log's last ones (a pass of one's own before
                // the compression that split nothing comes first).
                let passes: u64 = record.passes.iter().sum();
                let words = usize::try_from(passes.saturating_mul(2)).unwrap_or(usize::MAX);
                if words > log.len() {
                    return Err(Error::state(
                        "class_passes",
                        format!("{} passes logged, the record made {passes}", log.len() / 2),
                    ));
                }
                log[log.len() - words..].to_vec()
            }
            _ => Vec::new(),
        };
        // (only the prefix that will be replayed: the cost is the prefix's)
        let keep = wanted.map_or(source.tree().n_splits(), |k| ends[k.min(len)]);
        let mut splits = Vec::new();
        try_grow(&mut splits, keep)?;
        splits.resize(keep, 0);
        source.tree().split_sequence_into(0, &mut splits);

        let mut engine = Engine::new(&config_of(source)?)?;
        for &t in &splits[..before] {
            engine.sample.split(t)?;
        }
        let mut started = Record::new(
            record.first_stress,
            record.factor(),
            record.initial_counts.clone(),
        );
        let mark = Mark {
            word_pos: marks.word_pos[0],
            event_stress: marks.event_stress.first().copied(),
        };
        started.marks = Some(Marks::start(mark));
        started.stopped_by = Some(StopReason::Increments);
        engine.record = Some(started);
        set_mark(&mut engine, mark)?;
        let replay = Replay {
            splits,
            record: record.clone(),
            ends,
            log,
            last: (
                source.rng.get_word_pos(),
                record.stopped_by,
                record.capped_at,
            ),
            at: 0,
            log_at: 0,
        };
        Ok((replay, engine))
    }

    /// Increments replayed so far.
    pub fn at(&self) -> usize {
        self.at
    }

    /// Increments the source had.
    pub fn len(&self) -> usize {
        self.record.len()
    }

    pub fn is_empty(&self) -> bool {
        self.record.is_empty()
    }

    /// Bring `engine` (this cursor's, at increment [`Replay::at`] and unchanged since) to
    /// increment `k` (at least where it is, at most the source's increments).
    pub fn advance(&mut self, engine: &mut Engine, k: i64) -> Result<()> {
        let len = self.record.len();
        if !(self.at as i64..=len as i64).contains(&k) {
            return Err(Error::parameter(
                "increments",
                format!(
                    "an increment in [{}, {len}] (ascending, at most the increments applied)",
                    self.at
                ),
                k,
            ));
        }
        let rows = engine.record.as_ref().map_or(0, Record::len);
        if rows != self.at || engine.tree().n_splits() != self.ends[self.at] || engine.damaged {
            return Err(Error::WrongState {
                why: "the replayed sample was changed since its last increment (compressed or \
                      split): replay from a copy (Sample.at_increment) to change one"
                    .into(),
            });
        }
        let k = k as usize;
        let (now, then) = (self.ends[self.at], self.ends[k]);
        if !matches!(engine.mode, Mode::Classes(_)) && then - now > then / 2 {
            // Most of the prefix is still to come: the tree in one go, as a load rebuilds it
            // (appended, then its co-ordination numbers found by one walk on every core),
            // costs less than split by split. The class sampler's lists need each split.
            rebuild_tree(engine, &self.splits[..then])?;
        }
        while self.at < k {
            self.increment(engine)?;
        }
        self.stop(engine)
    }

    /// Replay the next increment.
    fn increment(&mut self, engine: &mut Engine) -> Result<()> {
        let j = self.at;
        let (from, to) = (self.ends[j], self.ends[j + 1]);
        if matches!(engine.mode, Mode::Classes(_)) {
            let mut s = from;
            for _ in 0..self.record.passes[j] {
                s = self.class_pass(engine, s)?;
            }
            if s != to {
                return Err(Error::state(
                    "class_passes",
                    format!(
                        "the passes of increment {j} split {} of its {}",
                        s - from,
                        to - from
                    ),
                ));
            }
        } else if engine.tree().n_splits() < to {
            for &t in &self.splits[from..to] {
                engine.sample.split(t)?;
            }
        }
        let marks = self.record.marks.as_ref().expect("checked at the start");
        let mark = Mark {
            word_pos: marks.word_pos[j + 1],
            event_stress: marks.event_stress.get(j + 1).copied(),
        };
        let done = u64::try_from(engine.rng.get_word_pos()).unwrap_or(u64::MAX);
        let complete = self.record.complete[j] == 1;
        // (the mark may be further on: a pass the memory cap refused right after drew too)
        if matches!(engine.mode, Mode::Classes(_)) && done > mark.word_pos {
            return Err(Error::state(
                "class_passes",
                format!(
                    "the passes of increment {j} end at word {done} of the generator, the \
                     record at {}",
                    mark.word_pos
                ),
            ));
        }
        set_mark(engine, mark)?;
        let r = &self.record;
        let row = Row {
            stress: r.stress[j],
            n_triangles: r.n_triangles[j],
            passes: r.passes[j],
            splits: r.row(j),
            hit_max_passes: r.hit_max_passes[j] == 1,
            complete,
            mark,
        };
        engine.record.as_mut().expect("started").push(row)?;
        self.at += 1;
        Ok(())
    }

    /// One pass of the class sampler from its log: the pass's selected triangles are the
    /// next stretch of the split sequence from `s`, its counts per class theirs at the
    /// start of the pass. Returns where the pass's splits end.
    fn class_pass(&mut self, engine: &mut Engine, s: usize) -> Result<usize> {
        let bad = |why: String| Error::state("class_passes", why);
        let (Some(&total), Some(&drawn_at)) =
            (self.log.get(self.log_at), self.log.get(self.log_at + 1))
        else {
            return Err(bad("fewer passes logged than recorded".into()));
        };
        self.log_at += 2;
        let total = usize::try_from(total).unwrap_or(usize::MAX);
        if total > self.splits.len() - s || drawn_at == u64::MAX {
            return Err(bad(format!(
                "a pass selecting {total} triangles from split {s} of {}",
                self.splits.len()
            )));
        }
        let run = &self.splits[s..s + total];
        let Mode::Classes(buckets) = &mut engine.mode else {
            unreachable!("a class sampler's replay")
        };
        let tree = engine.sample.tree();
        // The selected triangles split in increasing index order, each in the sample at the
        // start of the pass (none made by it): then each class's count is at most its live
        // members, and the picks end.
        let first_new = tree.len();
        let ordered = run.windows(2).all(|w| w[0] < w[1]);
        if !ordered
            || run
                .iter()
                .any(|&t| t as usize >= first_new || tree.flag(t) != crate::tree::IN_SAMPLE)
        {
            return Err(bad(format!(
                "splits {s}..{} are not one pass's selection",
                s + total
            )));
        }
        let counts = buckets.counts_of(tree, run)?;
        engine.rng.set_word_pos(u128::from(drawn_at));
        let outcome = crate::outcome::PassOutcome {
            candidates: tree.n_in_sample(),
            ..Default::default()
        };
        pick_and_split(
            &mut engine.sample,
            buckets,
            &mut engine.rng,
            &counts,
            outcome,
        )?;
        if let Some(log) = buckets.log.as_mut() {
            crate::error::push_grow(log, total as u64, 64)?;
            crate::error::push_grow(log, drawn_at, 64)?;
        }
        let tree = engine.sample.tree();
        let initial = tree.initial_elements() as usize;
        let picked = (0..total).all(|x| tree.parent((initial + 2 * (s + x)) as u32) == run[x]);
        if !picked {
            return Err(bad(format!(
                "the picks of the pass at splits {s}..{} are not the split sequence's",
                s + total
            )));
        }
        Ok(s + total)
    }

    /// The stopping of the engine at its increment: the source's own at its end (and the
    /// generator where the source's is); before it, that of a run stopped there by
    /// `increments`, or by the memory cap if it cut the last increment short.
    fn stop(&self, engine: &mut Engine) -> Result<()> {
        let k = self.at;
        let record = engine.record.as_mut().expect("started");
        if k == self.record.len() {
            (record.stopped_by, record.capped_at) = (self.last.1, self.last.2);
            engine.rng.set_word_pos(self.last.0);
            return Ok(());
        }
        // The last cap within the first k increments, as the record shows it: one that made
        // no row right after them (the record's last cap, at k, with row k a later call's),
        // else the record's last before them or the last row a cap cut short.
        let r = &self.record;
        let no_row = r.capped_at == Some(k as u64) && r.complete[k] == 1;
        let capped = if no_row {
            Some(k as u64)
        } else {
            r.capped_at
                .filter(|&c| c < k as u64)
                .or_else(|| (0..k).rev().find(|&j| r.complete[j] == 0).map(|j| j as u64))
        };
        let cut_short = k > 0 && capped == Some(k as u64 - 1) && r.complete[k - 1] == 0;
        record.capped_at = capped;
        record.stopped_by = Some(if no_row || cut_short {
            StopReason::MaxTriangles
        } else {
            StopReason::Increments
        });
        Ok(())
    }
}

/// Give `engine` the tree of `splits` (its sampler's caches are rebuilt from the tree when
/// next used, as after a load).
fn rebuild_tree(engine: &mut Engine, splits: &[u32]) -> Result<()> {
    let tree = engine.tree();
    let voids: Vec<u32> = tree.voids().iter().map(|v| v.0).collect();
    let n = engine.state_len("material_map")?;
    let ArrayBuf::U8(map) = engine.state_chunk("material_map", 0, n)? else {
        unreachable!("material_map is a byte array")
    };
    let scene = crate::tree::Scene {
        grid: tree.grid(),
        layers: tree.layers(),
        voids: &voids,
        materials: &map,
    };
    let (boundary, tracking) = (engine.sample.boundary(), engine.sample.tracking());
    engine.sample = crate::split::Sample::from_split_sequence(&scene, splits, boundary, tracking)?;
    Ok(())
}

/// Set the generator and the events' stress of `mark`.
fn set_mark(engine: &mut Engine, mark: Mark) -> Result<()> {
    if mark.word_pos == u64::MAX {
        return Err(Error::state(
            "history_word_pos",
            "a generator position beyond 2^64 words",
        ));
    }
    engine.rng.set_word_pos(u128::from(mark.word_pos));
    if let (Mode::Events(q) | Mode::Batches(q), Some(e)) = (&mut engine.mode, mark.event_stress) {
        q.stress = e;
    }
    Ok(())
}

/// The parameters `source` was made with, as [`Engine::new`] takes them.
fn config_of(source: &Engine) -> Result<Config> {
    let scalars = source
        .state_scalars()
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect::<std::collections::BTreeMap<String, Scalar>>();
    let mut config = config_from(&scalars)?;
    config.voids = source
        .tree()
        .voids()
        .iter()
        .map(|v| i64::from(v.0))
        .collect();
    if !source.materials.is_uniform() {
        config.materials = source
            .materials
            .list()
            .iter()
            .map(|w| [w.m, w.a, w.sigma0])
            .collect();
        let n = source.state_len("material_map")?;
        if let ArrayBuf::U8(map) = source.state_chunk("material_map", 0, n)? {
            config.material_map = map;
        }
    }
    Ok(config)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compression::Stop;
    use crate::state::ARRAYS;

    /// Every scalar and array of the saved state.
    fn state(e: &Engine) -> (Vec<(&'static str, Scalar)>, Vec<ArrayBuf>) {
        let arrays = ARRAYS
            .iter()
            .map(|(name, _)| e.state_chunk(name, 0, e.state_len(name).unwrap()).unwrap())
            .collect();
        (e.state_scalars(), arrays)
    }

    fn run(config: &Config, increments: i64) -> Engine {
        let mut e = Engine::new(config).unwrap();
        let stop = Stop::new(None, None, Some(increments), None).unwrap();
        e.compress_until(&stop, u64::MAX).unwrap();
        e
    }

    #[test]
    fn every_formulation_comes_back_as_the_run_stopped_there_and_goes_on_as_it_did() {
        for (sampler, strength, stepping) in [
            ("paper", "paper", None),
            ("classes", "paper", None),
            ("paper", "quenched", Some("continuous")),
            ("paper", "quenched", Some("increments")),
        ] {
            let config = Config {
                sampler: sampler.into(),
                strength: strength.into(),
                stepping: stepping.map(Into::into),
                seed: 11,
                ..Config::default()
            };
            let whole = run(&config, 120);
            let mut back = whole.at_increment(60).unwrap();
            assert_eq!(
                state(&back),
                state(&run(&config, 60)),
                "{sampler} {strength}"
            );
            let stop = Stop::new(None, None, Some(60), None).unwrap();
            back.compress_until(&stop, u64::MAX).unwrap();
            assert_eq!(state(&back), state(&whole), "{sampler} {strength}");
            // one cursor through several increments, the same states
            let (mut cursor, mut e) = Replay::start(&whole, None).unwrap();
            for k in [0, 1, 30, 119, 120] {
                cursor.advance(&mut e, k).unwrap();
                assert_eq!(state(&e), state(&whole.at_increment(k).unwrap()), "{k}");
            }
            assert!(cursor.advance(&mut e, 3).is_err());
        }
    }
}
