//! The compression: stress increments applied one after another until a stopping rule holds
//! (the paragraph after eq. (10)), every rule defined here once, for `Sample.compress` and
//! the command line alike.
//!
//! A run is started by [`Engine::start_compression`] (the record begun, the arrays reserved,
//! the rules checked against the sample) and advanced by [`Engine::advance`], one increment
//! per call, so that a caller (the Python binding) can do something of its own between two
//! increments: call a callback, check for signals. [`Engine::compress_until`] runs it in one
//! call. The rules, in the order they are looked at before each increment: `increments`,
//! `until_triangles`, `until_stress`, `until_void_ratio`; the memory cap `max_triangles`
//! stops the run inside an increment.

use crate::engine::{integer, Engine, Mode, MAX_STEPS_TO_PROGRESS, MAX_TRIANGLES};
use crate::error::{Error, Result};
use crate::record::{Marks, Record, Row, StopReason};
use crate::weibull::check_stress;

/// Eq. (10)'s rule: stop after the increment at which the void ratio, with `k` and `e0`,
/// falls to `target` or below.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VoidRatioRule {
    pub target: f64,
    /// `K` of eq. (10) (stress unit).
    pub k: f64,
    /// The void ratio before any crushing, without the explicit voids.
    pub e0: f64,
}

/// The stopping rules of one compression.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stop {
    /// Stop after the increment at which the sample reaches this many triangles.
    pub until_triangles: Option<u64>,
    /// Stop before the first increment whose stress would exceed this.
    pub until_stress: Option<f64>,
    /// Stop after this many increments (of this compression).
    pub increments: Option<u64>,
    /// Stop after the increment at which eq. (10)'s void ratio reaches the target.
    pub until_void_ratio: Option<VoidRatioRule>,
    /// Memory cap: a pass (or event) that would bring the sample above it is not applied.
    pub max_triangles: u64,
}

impl Stop {
    /// The rules without one on the void ratio (see [`Stop::with_void_ratio`]).
    pub fn new(
        until_triangles: Option<i64>,
        until_stress: Option<f64>,
        increments: Option<i64>,
        max_triangles: Option<i64>,
    ) -> Result<Stop> {
        Stop::with_void_ratio(
            until_triangles,
            until_stress,
            increments,
            None,
            max_triangles,
        )
    }

    /// Check the rules (at least one must be given); `until_void_ratio` is `(target, K, e0)`.
    /// `max_triangles` defaults to `max(2 · until_triangles, 10^6)`, or 10^7 without
    /// `until_triangles`.
    pub fn with_void_ratio(
        until_triangles: Option<i64>,
        until_stress: Option<f64>,
        increments: Option<i64>,
        until_void_ratio: Option<(f64, f64, f64)>,
        max_triangles: Option<i64>,
    ) -> Result<Stop> {
        let none = until_triangles.is_none() && until_stress.is_none() && increments.is_none();
        if none && until_void_ratio.is_none() {
            return Err(Error::parameter(
                "a stopping rule",
                "given: until_triangles, until_stress, increments or until_void_ratio",
                "none",
            ));
        }
        let until_triangles = until_triangles
            .map(|k| integer("until_triangles", k, 1, MAX_TRIANGLES))
            .transpose()?;
        if let Some(s) = until_stress {
            check_stress("until_stress", s)?;
        }
        let increments = increments
            .map(|k| integer("increments", k, 0, i64::MAX as u64))
            .transpose()?;
        let until_void_ratio = until_void_ratio
            .map(|(target, k, e0)| {
                if !target.is_finite() {
                    return Err(Error::parameter(
                        "until_void_ratio",
                        "a finite number",
                        target,
                    ));
                }
                check_eq10(k, e0)?;
                Ok(VoidRatioRule { target, k, e0 })
            })
            .transpose()?;
        let max_triangles = match max_triangles {
            Some(k) => integer("max_triangles", k, 1, MAX_TRIANGLES)?,
            None => until_triangles
                .map_or(10_000_000, |k| (2 * k).max(1_000_000))
                .min(MAX_TRIANGLES),
        };
        Ok(Stop {
            until_triangles,
            until_stress,
            increments,
            until_void_ratio,
            max_triangles,
        })
    }
}

/// Check eq. (10)'s `K` (stress unit) and `e0`, as `History.void_ratio` does.
pub fn check_eq10(k: f64, e0: f64) -> Result<()> {
    if !(k.is_finite() && k > 0.0) {
        return Err(Error::parameter(
            "k (K of eq. (10))",
            "a finite number > 0",
            k,
        ));
    }
    if !(e0.is_finite() && e0 >= 0.0) {
        let allowed = "a finite number >= 0 (a void ratio)";
        return Err(Error::parameter("e0", allowed, e0));
    }
    Ok(())
}

/// What one call of [`Engine::compress_until`] (or [`Engine::advance`]) did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Compressed {
    /// Increments recorded (a capped partial one included).
    pub increments: u64,
    /// The rule that ended the compression, or `None` when it goes on.
    pub stopped_by: Option<StopReason>,
}

/// Eq. (10) along the record, computed with the float operations of `History.void_ratio`,
/// in its order, so that the rule stops at the increment where that curve crosses:
/// `e_k = e_start − (Σ_{j ≤ k} K S_j / σ_j) / V_s`, with `S_j = Σ_r B_r dS_r` summed over
/// `r` from 0 (`dS_r` the new surface of a split of order r relative to order 0: `d_r / d0`
/// in the plane, the new face's area in 3-D), `V_s` the solids' volume in units of the
/// paper's sample and `e_start = e0 + f / (1 − f)` for a fraction `f` of explicit voids.
#[derive(Debug, Clone, PartialEq)]
pub struct VoidRatio {
    rule: VoidRatioRule,
    start: f64,
    solid_volume: f64,
    dimension: u8,
    d0: f64,
    /// `dS_r` for the orders met so far.
    new_surface: Vec<f64>,
    /// `Σ K S_j / σ_j` over the rows so far.
    removed: f64,
}

/// `History.NEW_FACE_AREA_3D`: the new face of a split of a tetrahedron of order r mod 3.
const NEW_FACE_AREA_3D: [f64; 3] = [1.0, 0.5, 0.5 / std::f64::consts::SQRT_2];

impl VoidRatio {
    fn of(engine: &Engine, rule: VoidRatioRule) -> VoidRatio {
        let tree = engine.tree();
        let (i, j) = tree.grid();
        let f = tree.voids().len() as f64 / tree.initial_count() as f64;
        let solid_volume = if tree.dimension() == 3 {
            // (math.prod(grid) / 125 * (1 - f))
            let cubes = f64::from(i) * f64::from(j) * f64::from(tree.layers());
            cubes / 125.0 * (1.0 - f)
        } else {
            // (round(d0 ** -2) / 25 * (1 - f))
            libm::pow(tree.d0(), -2.0).round() / 25.0 * (1.0 - f)
        };
        let mut out = VoidRatio {
            rule,
            start: rule.e0 + f / (1.0 - f),
            solid_volume,
            dimension: tree.dimension(),
            d0: tree.d0(),
            new_surface: Vec::new(),
            removed: 0.0,
        };
        if let Some(record) = engine.record() {
            for k in 0..record.len() {
                out.add(record.row(k), record.stress[k]);
            }
        }
        out
    }

    /// `dS_r`, as `History.new_surface` computes it.
    fn surface_of(&self, r: usize) -> f64 {
        if self.dimension == 3 {
            NEW_FACE_AREA_3D[r % 3] * (-2.0 * (r / 3) as f64).exp2()
        } else {
            // (sizes / d0, sizes = d0 · 2^(−r/2))
            self.d0 * (-(r as f64) / 2.0).exp2() / self.d0
        }
    }

    fn add(&mut self, splits: &[u64], stress: f64) {
        while self.new_surface.len() < splits.len() {
            let r = self.new_surface.len();
            self.new_surface.push(self.surface_of(r));
        }
        let mut surface = 0.0;
        for (&b, &ds) in splits.iter().zip(&self.new_surface) {
            surface += b as f64 * ds;
        }
        self.removed += self.rule.k * surface / stress;
    }

    /// The void ratio after the last row.
    pub fn value(&self) -> f64 {
        self.start - self.removed / self.solid_volume
    }

    fn reached(&self) -> bool {
        self.value() <= self.rule.target
    }
}

/// A compression in progress: its rules and what it has done.
#[derive(Debug, Clone, PartialEq)]
pub struct Compression {
    pub stop: Stop,
    /// Increments recorded by this compression.
    pub done: u64,
    void_ratio: Option<VoidRatio>,
}

impl Engine {
    /// Start a compression under `stop`: the record begins with the first compression (later
    /// ones continue it, the stress grid and the generator where they stopped, so that a run
    /// in pieces is bit-identical to one in a single call); the arrays are reserved for
    /// `until_triangles`; a target stress the factor cannot reach is refused. Nothing is
    /// drawn.
    pub fn start_compression(&mut self, stop: Stop) -> Result<Compression> {
        if self.damaged {
            return Err(Error::Damaged);
        }
        if self.record.is_none() {
            let first = self.initial_stress()?;
            let counts = self.sample.tree().counts_by_order();
            let mut record = Record::new(first, self.stepping.factor, counts);
            record.marks = Some(Marks::start(self.mark()));
            self.record = Some(record);
        }
        if let Some(k) = stop.until_triangles {
            if k > self.sample.tree().n_in_sample() {
                // Allocate N(k) elements at once rather than growing (paper: the storage for
                // k triangles is known in advance); the last increment's overshoot grows.
                self.sample.reserve_for(k.min(stop.max_triangles))?;
            }
        }
        self.check_reachable(&stop)?;
        let void_ratio = stop.until_void_ratio.map(|rule| VoidRatio::of(self, rule));
        Ok(Compression {
            stop,
            done: 0,
            void_ratio,
        })
    }

    /// The rule that holds before the next increment, if one does (recorded as what stopped
    /// the compression).
    fn rule_met(&mut self, run: &Compression) -> Result<Option<StopReason>> {
        let stop = &run.stop;
        let tree = self.sample.tree();
        let reason = if stop.increments.is_some_and(|k| run.done >= k) {
            Some(StopReason::Increments)
        } else if stop
            .until_triangles
            .is_some_and(|k| tree.n_in_sample() >= k)
        {
            Some(StopReason::UntilTriangles)
        } else if stop
            .until_stress
            .is_some_and(|s| self.next_stress().is_ok_and(|n| n > s))
        {
            Some(StopReason::UntilStress)
        } else if run.void_ratio.as_ref().is_some_and(VoidRatio::reached) {
            Some(StopReason::UntilVoidRatio)
        } else {
            None
        };
        if let (Some(r), Some(record)) = (reason, self.record.as_mut()) {
            record.stopped_by = Some(r);
        }
        Ok(reason)
    }

    /// One step of `run`: the rule that holds now (no increment made), or one recorded
    /// increment (stopped by the memory cap or not).
    pub fn advance(&mut self, run: &mut Compression) -> Result<Compressed> {
        if let Some(reason) = self.rule_met(run)? {
            return Ok(Compressed {
                increments: 0,
                stopped_by: Some(reason),
            });
        }
        self.one_increment(run)
    }

    fn one_increment(&mut self, run: &mut Compression) -> Result<Compressed> {
        let stop = run.stop;
        let sigma = self.next_stress()?;
        if sigma > crate::weibull::SIGMA_RANGE.1 || !sigma.is_finite() {
            return Err(Error::StressOverflow {
                why: format!(
                    "the next stress, {sigma:e}, is beyond 1e300: nothing fractures at any \
                     stress this sample can be given"
                ),
            });
        }
        let out = self.guard(|e| e.increment_unchecked(sigma, stop.max_triangles))?;
        let n = self.sample.tree().n_in_sample();
        let continuous = matches!(self.mode, Mode::Events(_));
        let event_stress = self.event_stress().unwrap_or(sigma);
        let mark = self.mark();
        let record = self.record.as_mut().expect("started by start_compression");
        let mut made = 0;
        let mut stopped_by = None;
        if out.capped {
            let reached = stop.until_triangles.is_some_and(|k| n >= k);
            record.capped_at = (!reached).then_some(record.len() as u64);
            if out.fractured > 0 {
                // The passes (or events) before the one that would exceed the cap were
                // applied: recorded at the increment's stress (or the last event's) as an
                // increment that did not finish; a later call resumes it at that stress.
                record.push(Row {
                    stress: if continuous { event_stress } else { sigma },
                    n_triangles: n,
                    passes: u64::from(out.passes),
                    splits: &out.splits,
                    hit_max_passes: out.hit_max_passes,
                    complete: false,
                    mark,
                })?;
                made = 1;
            } else {
                record.redrew_after_last(mark);
            }
            // (continuous stepping with max_triangles = until_triangles stops at exactly
            // that many triangles: the target, not the cap)
            let reason = if reached {
                StopReason::UntilTriangles
            } else {
                StopReason::MaxTriangles
            };
            record.stopped_by = Some(reason);
            stopped_by = Some(reason);
        } else {
            record.push(Row {
                stress: sigma,
                n_triangles: n,
                passes: u64::from(out.passes),
                splits: &out.splits,
                hit_max_passes: out.hit_max_passes,
                complete: true,
                mark,
            })?;
            made = 1;
        }
        if made == 1 {
            let k = record.len() - 1;
            if let Some(v) = run.void_ratio.as_mut() {
                v.add(record.row(k), record.stress[k]);
            }
        }
        run.done += made;
        if stopped_by.is_none() && out.fractured == 0 && self.mode.quenched().is_some() {
            self.check_next_event(&stop, run.done)?;
        }
        Ok(Compressed {
            increments: made,
            stopped_by,
        })
    }

    /// Set what ended the last compression when the caller ended it (a Ctrl-C).
    pub fn set_stopped_by(&mut self, reason: Option<StopReason>) {
        if let Some(r) = self.record.as_mut() {
            r.stopped_by = reason;
        }
    }

    /// A compression under `stop` in one call ([`Engine::start_compression`], then
    /// [`Engine::advance`] until a rule holds), or until `budget` increments were made (then
    /// `stopped_by` is `None`).
    pub fn compress_until(&mut self, stop: &Stop, budget: u64) -> Result<Compressed> {
        let mut run = self.start_compression(*stop)?;
        loop {
            if let Some(reason) = self.rule_met(&run)? {
                return Ok(Compressed {
                    increments: run.done,
                    stopped_by: Some(reason),
                });
            }
            if run.done >= budget {
                return Ok(Compressed {
                    increments: run.done,
                    stopped_by: None,
                });
            }
            let step = self.one_increment(&mut run)?;
            if step.stopped_by.is_some() {
                return Ok(Compressed {
                    increments: run.done,
                    stopped_by: step.stopped_by,
                });
            }
        }
    }

    /// A target stress the factor cannot reach in a bounded number of increments, when no
    /// other rule will stop the run first, is refused before anything is done.
    fn check_reachable(&self, stop: &Stop) -> Result<()> {
        let (Some(target), None, None, None) = (
            stop.until_stress,
            stop.until_triangles,
            stop.increments,
            stop.until_void_ratio,
        ) else {
            return Ok(());
        };
        let sigma = self.next_stress()?;
        let steps = libm::log(target / sigma) / libm::log(self.stepping.factor);
        if steps > MAX_STEPS_TO_PROGRESS {
            return Err(Error::NoProgress {
                why: format!(
                    "until_stress={target:e} is {steps:.3e} increments of factor {} away from \
                     the next stress {sigma:e}: more than {MAX_STEPS_TO_PROGRESS:e}; raise \
                     factor",
                    self.stepping.factor
                ),
            });
        }
        Ok(())
    }

    /// With quenched strengths nothing breaks between events: an increment that split nothing
    /// checks that the next event is reachable, unless another rule stops the run first.
    fn check_next_event(&mut self, stop: &Stop, done: u64) -> Result<()> {
        let next = self.next_critical_stress()?;
        if next > crate::weibull::SIGMA_RANGE.1 {
            return Err(Error::StressOverflow {
                why: format!(
                    "the weakest triangle breaks at a stress of {next:e}, beyond 1e300: no \
                     triangle of this sample ever breaks"
                ),
            });
        }
        let sigma = self.next_stress()?;
        let steps = libm::log(next / sigma) / libm::log(self.stepping.factor);
        let before_stress = stop.until_stress.is_some_and(|s| s < next);
        let before_count = stop.increments.is_some_and(|k| (k - done) as f64 <= steps);
        if steps > MAX_STEPS_TO_PROGRESS && !before_stress && !before_count {
            return Err(Error::NoProgress {
                why: format!(
                    "the next triangle breaks at a stress of {next:e}, {steps:.3e} increments \
                     of factor {} away: more than {MAX_STEPS_TO_PROGRESS:e}; raise factor",
                    self.stepping.factor
                ),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::Config;

    fn engine(seed: i128) -> Engine {
        Engine::new(&Config {
            seed,
            ..Config::default()
        })
        .unwrap()
    }

    #[test]
    fn a_compression_advanced_step_by_step_is_the_one_in_one_call() {
        let stop = Stop::new(Some(6000), None, None, None).unwrap();
        let mut whole = engine(3);
        let out = whole.compress_until(&stop, u64::MAX).unwrap();
        let mut steps = engine(3);
        let mut run = steps.start_compression(stop).unwrap();
        let mut calls = 0;
        let reason = loop {
            calls += 1;
            let step = steps.advance(&mut run).unwrap();
            if let Some(r) = step.stopped_by {
                break r;
            }
        };
        assert_eq!(reason, StopReason::UntilTriangles);
        assert_eq!(Some(reason), out.stopped_by);
        assert_eq!(run.done, out.increments);
        assert_eq!(calls, out.increments + 1); // (the last call only finds the rule met)
        assert_eq!(steps.record(), whole.record());
        assert_eq!(steps.rng(), whole.rng());
    }

    #[test]
    fn the_void_ratio_rule_stops_at_the_first_row_at_or_below_its_target() {
        let rule = |target| Some((target, 2e-3, 0.7));
        let mut reference = engine(5);
        let stop = Stop::new(None, None, Some(40), None).unwrap();
        reference.compress_until(&stop, u64::MAX).unwrap();
        let record = reference.record().unwrap();
        let mut curve = VoidRatio::of(
            &engine(5),
            VoidRatioRule {
                target: 0.0,
                k: 2e-3,
                e0: 0.7,
            },
        );
        let mut values = Vec::new();
        for k in 0..record.len() {
            curve.add(record.row(k), record.stress[k]);
            values.push(curve.value());
        }
        assert!(values[39] < values[0] && values[0] <= 0.7);
        for j in [2, 20, 35] {
            let first = values.iter().position(|&e| e <= values[j]).unwrap();
            let mut e = engine(5);
            let stop = Stop::with_void_ratio(None, None, None, rule(values[j]), None).unwrap();
            let out = e.compress_until(&stop, u64::MAX).unwrap();
            assert_eq!(out.stopped_by, Some(StopReason::UntilVoidRatio));
            assert_eq!(out.increments as usize, first + 1);
        }
    }

    #[test]
    fn no_rule_names_every_rule_and_a_bad_k_is_refused() {
        let e = Stop::new(None, None, None, None).unwrap_err().to_string();
        assert!(e.contains("until_triangles, until_stress, increments or until_void_ratio"));
        let bad = Stop::with_void_ratio(None, None, None, Some((0.5, 0.0, 0.7)), None);
        assert!(bad
            .unwrap_err()
            .to_string()
            .starts_with("k (K of eq. (10)) must be"));
        let nan = Stop::with_void_ratio(None, None, None, Some((f64::NAN, 1e-3, 0.7)), None);
        assert!(nan
            .unwrap_err()
            .to_string()
            .starts_with("until_void_ratio must be"));
    }
}
