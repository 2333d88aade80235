//! The record of a compression: one row per stress increment, holding only what the run
//! decided (the stress, the passes, the splits per size order `B_r` of eq. (9)). Every derived
//! quantity (counts, particle-size distributions, void ratio of eq. (10), U_c, D) is computed
//! from it by the Python `History`, so it can be recomputed for other parameters without
//! re-running.

use crate::error::{push_grow, try_grow, Error, Result};

/// Why a compression returned (the `History.stopped_by` strings).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    UntilTriangles,
    UntilStress,
    Increments,
    MaxTriangles,
    /// Set by the caller (a Ctrl-C between increments).
    Interrupted,
    /// Eq. (10)'s void ratio reached its target ([`crate::compression::VoidRatio`]).
    UntilVoidRatio,
}

impl StopReason {
    pub const ALL: [StopReason; 6] = [
        StopReason::UntilTriangles,
        StopReason::UntilStress,
        StopReason::Increments,
        StopReason::MaxTriangles,
        StopReason::Interrupted,
        StopReason::UntilVoidRatio,
    ];

    pub fn name(self) -> &'static str {
        match self {
            StopReason::UntilTriangles => "until_triangles",
            StopReason::UntilStress => "until_stress",
            StopReason::Increments => "increments",
            StopReason::MaxTriangles => "max_triangles",
            StopReason::Interrupted => "interrupted",
            StopReason::UntilVoidRatio => "until_void_ratio",
        }
    }

    /// The reason named `name`; "" is none.
    pub fn parse(name: &str) -> Result<Option<StopReason>> {
        if name.is_empty() {
            return Ok(None);
        }
        StopReason::ALL
            .into_iter()
            .find(|r| r.name() == name)
            .map(Some)
            .ok_or_else(|| {
                let names: Vec<_> = StopReason::ALL.iter().map(|r| r.name()).collect();
                Error::parameter("stopped_by", format!("one of {names:?} or \"\""), name)
            })
    }
}

/// Per-increment rows of a compression.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// σ_1, the stress of the first increment.
    pub first_stress: f64,
    factor: f64,
    /// σ of the next increment on the grid σ_1 · factor^k, formed by repeated multiplication as
    /// the paper's σ ← 1.01 σ, so that a run in pieces and a run in one call agree to the bit.
    next_stress: f64,
    /// Increments that reached their grid stress (a capped one did not).
    grid_steps: u64,
    /// Triangles per size order when the record started.
    pub initial_counts: Vec<u64>,
    pub stress: Vec<f64>,
    pub n_triangles: Vec<u64>,
    pub passes: Vec<u64>,
    pub hit_max_passes: Vec<u8>,
    /// 1 for an increment that reached its grid stress, 0 for one stopped by the memory cap.
    pub complete: Vec<u8>,
    /// Splits per size order of every row, concatenated; row k is `splits[ends[k-1]..ends[k]]`.
    splits: Vec<u64>,
    ends: Vec<u64>,
    pub stopped_by: Option<StopReason>,
    /// Rows recorded when the memory cap stopped the run (the partial row, if any, is this
    /// one), if it did.
    pub capped_at: Option<u64>,
    /// What the run's state was at the start and after each row beyond the split sequence
    /// ([`crate::replay`]); `None` for a record restored from a file that kept none
    /// (version 4 and before).
    pub marks: Option<Marks>,
}

/// The part of the live state after each increment that the split sequence cannot give back
/// ([`crate::replay`]): entry 0 is at the start of the record, entry `k` after row `k − 1`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Marks {
    /// The generator's word position (ChaCha8, 32-bit words drawn from stream 0).
    pub word_pos: Vec<u64>,
    /// Quenched strengths: the stress the events had reached (stress unit); empty for the
    /// paper's strengths.
    pub event_stress: Vec<f64>,
}

/// One row's [`Marks`], as [`Record::push`] takes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mark {
    /// The generator's word position, saturated at `u64::MAX` (2^64 words: no run gets near).
    pub word_pos: u64,
    pub event_stress: Option<f64>,
}

impl Marks {
    /// The marks of a record that starts at `mark`.
    pub fn start(mark: Mark) -> Marks {
        let mut m = Marks::default();
        m.word_pos.push(mark.word_pos);
        m.event_stress.extend(mark.event_stress);
        m
    }
}

/// One row, as [`Record::push`] takes it.
pub struct Row<'a> {
    pub stress: f64,
    pub n_triangles: u64,
    pub passes: u64,
    pub splits: &'a [u64],
    pub hit_max_passes: bool,
    pub complete: bool,
    /// The state after the row (see [`Marks`]).
    pub mark: Mark,
}

impl Record {
    pub fn new(first_stress: f64, factor: f64, initial_counts: Vec<u64>) -> Record {
        Record {
            first_stress,
            factor,
            next_stress: first_stress,
            grid_steps: 0,
            initial_counts,
            stress: Vec::new(),
            n_triangles: Vec::new(),
            passes: Vec::new(),
            hit_max_passes: Vec::new(),
            complete: Vec::new(),
            splits: Vec::new(),
            ends: Vec::new(),
            stopped_by: None,
            capped_at: None,
            marks: None,
        }
    }

    pub fn len(&self) -> usize {
        self.stress.len()
    }
    pub fn is_empty(&self) -> bool {
        self.stress.is_empty()
    }
    pub fn grid_steps(&self) -> u64 {
        self.grid_steps
    }

    /// The stress of the next increment on the grid.
    pub fn next_stress(&self) -> f64 {
        self.next_stress
    }

    /// Append a row; a complete one moves the grid on by one step.
    pub fn push(&mut self, row: Row<'_>) -> Result<()> {
        push_grow(&mut self.stress, row.stress, 64)?;
        push_grow(&mut self.n_triangles, row.n_triangles, 64)?;
        push_grow(&mut self.passes, row.passes, 64)?;
        push_grow(&mut self.hit_max_passes, u8::from(row.hit_max_passes), 64)?;
        push_grow(&mut self.complete, u8::from(row.complete), 64)?;
        if self.splits.capacity() - self.splits.len() < row.splits.len() {
            let extra = (self.splits.len() / 8).max(row.splits.len() + 256);
            try_grow(&mut self.splits, extra)?;
        }
        self.splits.extend_from_slice(row.splits);
        push_grow(&mut self.ends, self.splits.len() as u64, 64)?;
        if let Some(marks) = self.marks.as_mut() {
            push_grow(&mut marks.word_pos, row.mark.word_pos, 64)?;
            if let (Some(e), false) = (row.mark.event_stress, marks.event_stress.is_empty()) {
                push_grow(&mut marks.event_stress, e, 64)?;
            }
        }
        if row.complete {
            self.grid_steps += 1;
            self.next_stress *= self.factor;
        }
        Ok(())
    }

    /// Width of the rectangular splits table: the widest row or the initial counts.
    pub fn width(&self) -> usize {
        let mut start = 0u64;
        let mut width = self.initial_counts.len();
        for &end in &self.ends {
            width = width.max((end - start) as usize);
            start = end;
        }
        width.max(1)
    }

    /// Values `start..stop` of the splits as a rectangular table, row-major, `width`
    /// columns (zeros past a row's end): only the rows that the range touches are read.
    pub fn splits_range(&self, width: usize, start: usize, stop: usize) -> Result<Vec<u64>> {
        let mut out = Vec::new();
        try_grow(&mut out, stop - start)?;
        out.resize(stop - start, 0);
        let mut row = start / width;
        while row * width < stop {
            let from = if row == 0 {
                0
            } else {
                self.ends[row - 1] as usize
            };
            let values = &self.splits[from..self.ends[row] as usize];
            for (col, &v) in values.iter().enumerate() {
                let at = row * width + col;
                if (start..stop).contains(&at) {
                    out[at - start] = v;
                }
            }
            row += 1;
        }
        Ok(out)
    }

    /// Rebuild a record from its saved parts, checking every row against the others and
    /// against the grid of stresses: triangle counts that follow from the splits, counts per
    /// size order that never go negative, complete rows at exactly their grid stress, stresses
    /// that never decrease. `final_counts` (the sample's own) must be where the rows lead.
    #[allow(clippy::too_many_arguments)]
    pub fn restore(
        first_stress: f64,
        factor: f64,
        initial_counts: Vec<u64>,
        rows: RowsIn<'_>,
        width: usize,
        stopped_by: Option<StopReason>,
        capped_at: Option<u64>,
        final_counts: &[u64],
    ) -> Result<Record> {
        let bad = |field: &'static str, why: String| Error::state(field, why);
        let n = rows.stress.len();
        for (name, len) in [
            ("history_n_triangles", rows.n_triangles.len()),
            ("history_passes", rows.passes.len()),
            ("history_hit_max_passes", rows.hit_max_passes.len()),
            ("history_complete", rows.complete.len()),
        ] {
            if len != n {
                return Err(bad(name, format!("{len} rows, the stresses {n}")));
            }
        }
        if width == 0
            || width < initial_counts.len()
            || Some(rows.splits.len()) != n.checked_mul(width)
        {
            return Err(bad(
                "history_splits",
                format!("{} values for {n} rows of width {width}", rows.splits.len()),
            ));
        }
        if capped_at.is_some_and(|c| c > n as u64) {
            return Err(bad("capped_at", format!("row {capped_at:?} of {n}")));
        }
        check_replay_rows(&rows, n, width, initial_counts.len())?;
        let mut counts: Vec<u64> = Vec::new();
        try_grow(&mut counts, width + 1)?;
        counts.extend_from_slice(&initial_counts);
        counts.resize(width + 1, 0);
        let mut n_triangles = counts.iter().try_fold(0u64, |a, &c| a.checked_add(c));
        let mut record = Record::new(first_stress, factor, initial_counts);
        let mut last_stress = 0.0f64;
        for k in 0..n {
            let row = &rows.splits[k * width..(k + 1) * width];
            for (r, &b) in row.iter().enumerate() {
                // A split of order r takes one triangle of order r and gives two of r + 1.
                counts[r] = counts[r].checked_sub(b).ok_or_else(|| {
                    bad(
                        "history_splits",
                        format!("row {k} splits more than there are"),
                    )
                })?;
                counts[r + 1] = counts[r + 1].saturating_add(b.saturating_mul(2));
                n_triangles = n_triangles.and_then(|t| t.checked_add(b));
            }
            if n_triangles != Some(rows.n_triangles[k]) {
                return Err(bad(
                    "history_n_triangles",
                    format!("row {k} does not follow from the splits"),
                ));
            }
            let (stress, complete) = (rows.stress[k], rows.complete[k]);
            if complete > 1 || rows.hit_max_passes[k] > 1 {
                return Err(bad(
                    "history_complete",
                    format!("row {k} is not a 0/1 flag"),
                ));
            }
            let grid = record.next_stress;
            let ok = stress.is_finite()
                && stress >= last_stress
                && if complete == 1 {
                    stress == grid
                } else {
                    stress <= grid && stress > 0.0
                };
            if !ok {
                return Err(bad(
                    "history_stress",
                    format!("row {k} ({stress}) is not on the stress grid (next {grid})"),
                ));
            }
            last_stress = stress;
            // Rows keep their own widths where the file has them (version 5), else the saved
            // width, so the record's width (and the history's shape) is the same as it was.
            let own = rows.row_width.get(k).map_or(width, |&w| w as usize);
            record.push(Row {
                stress,
                n_triangles: rows.n_triangles[k],
                passes: rows.passes[k],
                splits: &row[..own],
                hit_max_passes: rows.hit_max_passes[k] == 1,
                complete: complete == 1,
                mark: Mark {
                    word_pos: 0,
                    event_stress: None,
                },
            })?;
        }
        let end = counts.iter().rposition(|&c| c != 0).map_or(0, |r| r + 1);
        if counts[..end] != *final_counts {
            return Err(bad(
                "history_splits",
                "the rows do not lead to the saved sample's triangles".into(),
            ));
        }
        record.stopped_by = stopped_by;
        record.capped_at = capped_at;
        if !rows.word_pos.is_empty() {
            let mut marks = Marks::default();
            try_grow(&mut marks.word_pos, rows.word_pos.len())?;
            marks.word_pos.extend_from_slice(rows.word_pos);
            try_grow(&mut marks.event_stress, rows.event_stress.len())?;
            marks.event_stress.extend_from_slice(rows.event_stress);
            record.marks = Some(marks);
        }
        Ok(record)
    }

    /// A pass the memory cap refused drew from the generator after the last row without
    /// making one: the state after the last row ([`Marks`]) is now after those draws, as a
    /// run with the same cap stopped there has it.
    pub fn redrew_after_last(&mut self, mark: Mark) {
        if let Some(w) = self.marks.as_mut().and_then(|m| m.word_pos.last_mut()) {
            *w = mark.word_pos;
        }
    }

    /// The stress factor of the grid.
    pub fn factor(&self) -> f64 {
        self.factor
    }
}

/// The saved arrays of version 5 that [`crate::replay`] reads: each row's own width (the
/// splits table pads to the widest), and the marks of [`Marks`]. Each is absent (empty), or
/// one per row (widths) or one more than the rows (marks).
fn check_replay_rows(rows: &RowsIn<'_>, n: usize, width: usize, initial: usize) -> Result<()> {
    let bad = |field: &'static str, why: String| Err(Error::state(field, why));
    if !rows.row_width.is_empty() {
        if rows.row_width.len() != n {
            return bad(
                "history_row_width",
                format!("{} widths for {n} rows", rows.row_width.len()),
            );
        }
        let mut widest = initial.max(1);
        for (k, &w) in rows.row_width.iter().enumerate() {
            let row = &rows.splits[k * width..(k + 1) * width];
            let used = row.iter().rposition(|&b| b != 0).map_or(0, |r| r + 1);
            if w > width as u64 || (w as usize) < used {
                return bad(
                    "history_row_width",
                    format!("row {k}: width {w}, its splits use {used} of {width} columns"),
                );
            }
            widest = widest.max(w as usize);
        }
        if widest != width {
            return bad(
                "history_row_width",
                format!("the widest row is {widest} columns, the table {width}"),
            );
        }
    }
    let marks = [
        ("history_word_pos", rows.word_pos.len()),
        ("history_event_stress", rows.event_stress.len()),
    ];
    for (name, len) in marks {
        if len != 0 && len != n + 1 {
            return bad(
                name,
                format!("{len} values for {n} rows (one more expected)"),
            );
        }
    }
    if rows.word_pos.is_empty() && !rows.event_stress.is_empty() {
        return bad(
            "history_event_stress",
            "event stresses without generator positions".into(),
        );
    }
    if let Some(k) = rows
        .event_stress
        .windows(2)
        .position(|w| !(w[0] >= 0.0 && w[1] >= w[0] && w[1] <= 1e300))
    {
        return bad(
            "history_event_stress",
            format!("entry {} decreases or is out of [0, 1e300]", k + 1),
        );
    }
    Ok(())
}

/// How a formulation counts the passes of an increment, for [`Record::check_passes`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PassCounting {
    /// The paper's strengths: every pass counts, the last (which ends the increment) perhaps
    /// splitting nothing, every other splitting at least one triangle.
    EveryPass,
    /// Quenched strengths in passes: only the passes that split something count.
    SplittingPasses,
    /// Event-driven: no passes.
    NoPasses,
}

impl Record {
    /// Splits per size order of row `k` (as long as the row was when recorded).
    pub fn row(&self, k: usize) -> &[u64] {
        let from = if k == 0 { 0 } else { self.ends[k - 1] as usize };
        &self.splits[from..self.ends[k] as usize]
    }

    /// The stress each row's increment stepped to: its grid stress `σ_1 · factor^j` (a row
    /// stopped by the memory cap may hold a lower one, the last event's).
    pub fn stepped_to(&self) -> Result<Vec<f64>> {
        let mut out = Vec::new();
        try_grow(&mut out, self.len())?;
        let mut grid = self.first_stress;
        for &complete in &self.complete {
            out.push(grid);
            if complete == 1 {
                grid *= self.factor;
            }
        }
        Ok(out)
    }

    /// Check every row's passes as the formulation makes them: at most `max_passes`, the cap
    /// flagged only where it was reached (and never on a row the memory cap stopped), and as
    /// many as the splits allow (`counting`). A saved record that breaks one is refused.
    pub fn check_passes(&self, max_passes: u32, counting: PassCounting) -> Result<()> {
        let bad = |field: &'static str, why: String| Err(Error::state(field, why));
        for k in 0..self.len() {
            let (passes, hit) = (self.passes[k], self.hit_max_passes[k] == 1);
            let splits = self.row(k).iter().fold(0u64, |a, &b| a.saturating_add(b));
            let complete = self.complete[k] == 1;
            if passes > u64::from(max_passes) {
                return bad(
                    "history_passes",
                    format!("row {k} made {passes} passes, more than max_passes = {max_passes}"),
                );
            }
            if hit && (passes != u64::from(max_passes) || !complete) {
                return bad(
                    "history_hit_max_passes",
                    format!(
                        "row {k} is flagged as stopped by max_passes = {max_passes} after \
                         {passes} passes{}",
                        if complete {
                            ""
                        } else {
                            " and by the memory cap"
                        }
                    ),
                );
            }
            let allowed = match counting {
                // (every pass but the increment's last splits something, and one stopped
                // by a cap was not its last)
                PassCounting::EveryPass if complete && !hit => 1..=splits.saturating_add(1),
                PassCounting::EveryPass => 1..=splits,
                PassCounting::SplittingPasses => u64::from(splits > 0)..=splits,
                PassCounting::NoPasses => 0..=0,
            };
            if !allowed.contains(&passes) || (hit && counting == PassCounting::NoPasses) {
                return bad(
                    "history_passes",
                    format!(
                        "row {k} made {passes} passes for {splits} splits, which this \
                         formulation cannot ({}..={} passes)",
                        allowed.start(),
                        allowed.end()
                    ),
                );
            }
        }
        Ok(())
    }
}

/// The saved per-row arrays of a record.
pub struct RowsIn<'a> {
    pub stress: &'a [f64],
    pub n_triangles: &'a [u64],
    pub passes: &'a [u64],
    pub hit_max_passes: &'a [u8],
    pub complete: &'a [u8],
    /// `rows × width`, row-major.
    pub splits: &'a [u64],
    /// Each row's own width (empty: every row the table's width).
    pub row_width: &'a [u64],
    /// [`Marks::word_pos`] and [`Marks::event_stress`] (empty: no marks).
    pub word_pos: &'a [u64],
    pub event_stress: &'a [f64],
}
