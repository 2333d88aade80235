//! What a pass, an increment or a run of events did: plain records shared by the samplers and
//! the engine (`B_r` of eq. (9) per size order).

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

impl PassOutcome {
    /// One more split, of a triangle of size order `r`.
    pub fn count(&mut self, r: i64) {
        let r = r.max(0) as usize;
        if self.splits.len() <= r {
            self.splits.resize(r + 1, 0);
        }
        self.splits[r] += 1;
        self.fractured += 1;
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
