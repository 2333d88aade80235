"""The `Sample` object: the paper's arrays (owned by the Rust engine), stress stepping and the
record of a compression."""

from __future__ import annotations

import contextlib
import math
import os
import signal
import threading
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import _core, _store
from .history import History, _Recorder

__all__ = ["PRESETS", "CapacityWarning", "PassResult", "Sample", "StopReason"]


class CapacityWarning(UserWarning):
    """A compression stopped at its memory cap (`max_triangles`) with the sample intact."""


def _check_real(name: str, value: object, lo: float, hi: float, *, lo_open: bool = False) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a real number, got {value!r}") from None
    ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi
    if not ok:
        left = "(" if lo_open else "["
        raise ValueError(f"{name} must be a finite number in {left}{lo:g}, {hi:g}], got {value!r}")
    return v


def _check_int(name: str, value: object, lo: int, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    v = int(value)
    if v < lo or (hi is not None and v > hi):
        rng = f"[{lo}, {hi}]" if hi is not None else f">= {lo}"
        raise ValueError(f"{name} must be an integer {rng}, got {v}")
    return v


def _check_class(r: object, c: object, stress: object) -> tuple[int, int, float]:
    return (
        _check_int("r", r, -(2**62), 2**62),
        _check_int("c", c, 3, 2**32 - 1),
        _check_real("stress", stress, 1e-300, 1e300),
    )


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


#: Largest sample: element indices are 32-bit, and N(k) = 2(k + z) − 1 elements hold k triangles.
MAX_TRIANGLES = 2**31 - 1

#: Named settings. ``"paper-1997"`` is the paper's procedure exactly (and the defaults of
#: `Sample`); ``"recommended"`` is what the speed/accuracy study (docs/accuracy.md) recommends
#: for the paper's formulation: the class sampler, which has the paper's distribution at a
#: fraction of the cost, with the paper's tolerance and stress factor (finer steps do not
#: converge, they change the model's answer); ``"quenched"`` is the exact event-driven
#: formulation with strengths drawn once.
PRESETS: dict[str, dict] = {
    "paper-1997": {
        "sampler": "paper",
        "strength": "paper",
        "tolerance": 0.02,
        "factor": 1.01,
        "initial_survival": 0.98,
    },
    "recommended": {
        "sampler": "classes",
        "strength": "paper",
        "tolerance": 0.02,
        "factor": 1.01,
        "initial_survival": 0.98,
    },
    "quenched": {"sampler": "paper", "strength": "quenched", "stepping": "continuous"},
}


class PassResult(NamedTuple):
    """What `Sample.fracture_pass` did."""

    candidates: int
    """Triangles in the sample at the start of the pass."""
    splits: np.ndarray
    """Splits per size order r."""
    fractured: int
    capped: bool


class StopReason:
    """Why `Sample.compress` returned (the `History.stopped_by` strings)."""

    UNTIL_TRIANGLES = "until_triangles"
    UNTIL_STRESS = "until_stress"
    INCREMENTS = "increments"
    MAX_TRIANGLES = "max_triangles"
    INTERRUPTED = "interrupted"


@dataclass(frozen=True)
class _Stepping:
    initial_survival: float
    factor: float
    tolerance: float
    max_passes: int
    snapshot_every: int


class Sample:
    """A crushable granular sample: an ``i × j`` grid of squares, each cut into two
    right-angled isosceles triangles, represented by the paper's chronological arrays.

    Parameters
    ----------
    grid : (int, int)
        ``(i, j)``: squares along x and along y, each in [1, 4096]. The grid has unit area, so
        the initial triangles have equal sides ``d0 = 1 / sqrt(i j)``.
    m : float
        Weibull modulus of eq. (1), in (0, 1000].
    a : float
        Co-ordination exponent ``a`` (α of eq. (5)), in [0, 100]: the induced tensile stress is
        ``σ / (C − 2)^a``.
    seed : int
        Seed of the engine's random number generator (ChaCha8 from the ``rand_chacha`` crate,
        expanded from this 64-bit value by ``SeedableRng::seed_from_u64``). The same seed gives
        bit-identical results on every machine.
    sigma0 : float
        Tensile strength ``σ0`` of the initial triangles (stress unit), in [1e-300, 1e300];
        the paper sets it to 1.
    initial_survival : float
        Survival probability of an initial triangle (``d = d0``, ``C = 3``) at the first stress:
        ``σ_1 = σ0 (ln(1 / Ps))^(1/m)`` (paper: 0.98, so σ_1 = 0.458228 for m = 5). The paper
        chose 0.98 so that one of its 50 triangles would be expected to break; for another grid
        ``1 − 1/(2 i j)`` keeps that meaning (the default stays 0.98 for every grid).
    factor : float
        Stress ratio between increments, ``σ ← factor · σ`` (paper: 1.01), in (1, 100].
    tolerance : float
        Passes at one stress repeat until fewer than ``tolerance × (triangles in the sample)``
        fracture in a pass (paper: 0.02); 0 means until a pass with no fracture. In [0, 1].
    max_passes : int
        Cap on passes per increment; increments that hit it are flagged in the history.
    snapshot_every : int
        Increments between particle-size snapshots of the history (paper: 35, a stress ratio
        of about sqrt(2)).
    sampler : {"paper", "classes"}
        How a pass selects the triangles that fracture. ``"paper"``: one uniform draw per
        triangle per pass, selected if ``u > Ps`` (the paper's procedure). ``"classes"``: one
        Binomial(n, 1 − Ps) draw per class of triangles sharing a size order and
        co-ordination, then that many members chosen uniformly — the same distribution at a
        cost proportional to the fractures. The two consume random numbers differently, so a
        seed gives different (equally distributed) runs.
    strength : {"paper", "quenched"}
        ``"paper"``: every pass is a fresh trial with the full survival probability, as in the
        paper. ``"quenched"``: each triangle draws its strength once, a threshold
        ``x* = −ln u`` (u uniform in (0, 1]), and breaks when the exponent of eq. (1) reaches
        it, i.e. at the critical stress ``σ_c = σ0 (x* (C−2)^a / (d/d0)²)^(1/m)``. The
        threshold is a function of the seed and of the triangle's binary string.
    stepping : {"increments", "continuous"}
        With quenched strengths, ``"continuous"`` (the default) is the exact event-driven
        compression: triangles break one at a time in increasing ``σ_c``, the stress rising
        continuously; the stress grid (`factor`) only says when the history is recorded.
        ``"increments"`` steps the stress by `factor` and makes passes in the paper's manner
        (all triangles past their threshold selected at the start of a pass, split at its
        end) until none is past it. The paper's strengths only have ``"increments"``.

    Examples
    --------
    >>> s = Sample(grid=(5, 5), m=5.0, a=4.0, seed=0)
    >>> h = s.compress(until_triangles=2000)
    >>> s.n_in_sample >= 2000
    True
    """

    def __init__(
        self,
        grid: Sequence[int] = (5, 5),
        m: float = 5.0,
        a: float = 4.0,
        seed: int = 0,
        *,
        sigma0: float = 1.0,
        initial_survival: float = 0.98,
        factor: float = 1.01,
        tolerance: float = 0.02,
        max_passes: int = 10_000,
        snapshot_every: int = 35,
        sampler: str = "paper",
        strength: str = "paper",
        stepping: str | None = None,
    ) -> None:
        try:
            i, j = grid
        except (TypeError, ValueError):
            raise TypeError(f"grid must be a pair of integers (i, j), got {grid!r}") from None
        i = _check_int("grid columns i", i, 1, _core.MAX_GRID_SIDE)
        j = _check_int("grid rows j", j, 1, _core.MAX_GRID_SIDE)
        m = _check_real("m", m, 0.0, 1000.0, lo_open=True)
        a = _check_real("a", a, 0.0, 100.0)
        sigma0 = _check_real("sigma0", sigma0, 1e-300, 1e300)
        seed = _check_int("seed", seed, 0, 2**64 - 1)
        self._stepping = _Stepping(
            initial_survival=_check_real(
                "initial_survival", initial_survival, 0.0, 1.0, lo_open=True
            ),
            factor=_check_real("factor", factor, 1.0, 100.0, lo_open=True),
            tolerance=_check_real("tolerance", tolerance, 0.0, 1.0),
            max_passes=_check_int("max_passes", max_passes, 1, 2**32 - 1),
            snapshot_every=_check_int("snapshot_every", snapshot_every, 1),
        )
        if initial_survival >= 1.0:
            raise ValueError(f"initial_survival must be in (0, 1), got {initial_survival!r}")
        if sampler not in ("paper", "classes"):
            raise ValueError(f"sampler must be 'paper' or 'classes', got {sampler!r}")
        if strength not in ("paper", "quenched"):
            raise ValueError(f"strength must be 'paper' or 'quenched', got {strength!r}")
        if stepping is None:
            stepping = "continuous" if strength == "quenched" else "increments"
        if stepping not in ("increments", "continuous"):
            raise ValueError(f"stepping must be 'increments' or 'continuous', got {stepping!r}")
        if strength == "quenched" and sampler != "paper":
            raise ValueError(
                "sampler applies to strength='paper' only: quenched strengths need no draws "
                "per pass"
            )
        if stepping == "continuous" and strength == "paper":
            raise ValueError(
                "stepping='continuous' needs strength='quenched': with the paper's strengths "
                "every pass is a fresh trial and there is no event to step to"
            )
        self._engine = _core.Engine(i, j, m, a, sigma0, seed, sampler, strength, stepping)
        self._seed = seed
        self._recorder: _Recorder | None = None

    @classmethod
    def from_preset(cls, name: str, **overrides) -> Sample:
        """A sample with the settings of preset `name` (see `PRESETS`: ``"paper-1997"``,
        ``"recommended"``, ``"quenched"``), any of which `overrides` may replace."""
        if name not in PRESETS:
            raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {name!r}")
        return cls(**{**PRESETS[name], **overrides})

    # -- parameters -------------------------------------------------------------------------
    @property
    def grid(self) -> tuple[int, int]:
        """``(i, j)``: squares along x and y."""
        return self._engine.grid

    @property
    def m(self) -> float:
        """Weibull modulus of eq. (1)."""
        return self._engine.m

    @property
    def a(self) -> float:
        """Co-ordination exponent of eq. (1)."""
        return self._engine.a

    @property
    def sigma0(self) -> float:
        """Tensile strength of the initial triangles (stress unit)."""
        return self._engine.sigma0

    @property
    def seed(self) -> int:
        return self._seed

    @property
    def strength(self) -> str:
        """``"paper"`` (a fresh trial every pass) or ``"quenched"`` (strengths drawn once)."""
        return self._engine.strength

    @property
    def stepping(self) -> str:
        """``"increments"`` (passes at stresses σ_1 · factor^k) or ``"continuous"``
        (event-driven, quenched strengths only)."""
        return self._engine.stepping

    def threshold(self, i: int) -> float:
        """Quenched strengths: the threshold ``x*`` of element ``i`` (the same for the life of
        the triangle; its children have their own)."""
        return self._engine.threshold(_check_int("i", i, -(2**63), 2**63 - 1))

    def critical_stress(self, i: int) -> float:
        """Quenched strengths: ``σ_c = σ0 (x* (C−2)^a / (d/d0)²)^(1/m)`` of in-sample triangle
        ``i`` at its current co-ordination (stress unit of σ0)."""
        return self._engine.critical_stress(_check_int("i", i, -(2**63), 2**63 - 1))

    @property
    def sampler(self) -> str:
        """``"paper"`` or ``"classes"`` (see the class docstring)."""
        return self._engine.sampler

    @property
    def factor(self) -> float:
        return self._stepping.factor

    @property
    def tolerance(self) -> float:
        return self._stepping.tolerance

    @property
    def initial_survival(self) -> float:
        return self._stepping.initial_survival

    @property
    def max_passes(self) -> int:
        return self._stepping.max_passes

    @property
    def snapshot_every(self) -> int:
        return self._stepping.snapshot_every

    # -- the arrays -------------------------------------------------------------------------
    @property
    def parents(self) -> np.ndarray:
        """``P[]``: parent of each element (uint32, creation order). A read-only copy (O(N))."""
        return _read_only(self._engine.parents())

    @property
    def children0(self) -> np.ndarray:
        """``C0[]``: child with last digit 0, 0 for a leaf (uint32). A read-only copy."""
        return _read_only(self._engine.children0())

    @property
    def children1(self) -> np.ndarray:
        """``C1[]``: child with last digit 1, 0 for a leaf (uint32). A read-only copy."""
        return _read_only(self._engine.children1())

    @property
    def digits(self) -> np.ndarray:
        """``Z[]``: last digit of each element's binary string (uint8). A read-only copy."""
        return _read_only(self._engine.digits())

    @property
    def flags(self) -> np.ndarray:
        """``F[]``: SPLIT = 0, IN_SAMPLE = 1, BOUNDARY = 2, DISCARDED = 3 (uint8). A read-only
        copy."""
        return _read_only(self._engine.flags())

    @property
    def coordination(self) -> np.ndarray:
        """Co-ordination number C of each element (uint32): current for in-sample triangles,
        0 for the others. A read-only copy."""
        return _read_only(self._engine.coordination())

    @property
    def size_orders(self) -> np.ndarray:
        """Size order r of each element: splits since the initial grid (int32, negative for the
        grid's ancestors). A read-only copy."""
        return _read_only(self._engine.size_orders())

    @property
    def n_elements(self) -> int:
        """Number of elements in the arrays, ``N(k) = 2 (k + z) − 1``."""
        return self._engine.n_elements

    @property
    def n_in_sample(self) -> int:
        """``k``: triangles in the sample."""
        return self._engine.n_in_sample

    @property
    def z(self) -> int:
        """``z`` of the paper: un-split triangles outside the sample (28 for 5 × 5)."""
        return self._engine.z

    @property
    def master_height(self) -> float:
        """``h = 2^n / sqrt(i j)``: equal side of the master triangle (3.2 for 5 × 5)."""
        return self._engine.master_height

    @property
    def d0(self) -> float:
        """Equal side of the initial triangles, ``1 / sqrt(i j)`` (length unit: the grid has unit
        area)."""
        return self._engine.d0

    def elements_for(self, k: int) -> int:
        """``N(k) = 2 (k + z) − 1``: array elements needed for ``k`` triangles in the sample."""
        return self._engine.elements_for(_check_int("k", k, 1, 2**32))

    def reserve(self, k: int) -> None:
        """Allocate the arrays for ``k`` triangles in the sample at once (``N(k)`` elements)."""
        self._engine.reserve_for(_check_int("k", k, 1, 2**32))

    def leaves(self) -> np.ndarray:
        """Indices of the in-sample triangles, in creation order (uint32, a new array)."""
        return self._engine.leaves()

    # -- one triangle -----------------------------------------------------------------------
    def split(self, i: int) -> tuple[int, int]:
        """Fracture in-sample triangle ``i``; returns its children (digit 0, digit 1). The
        children's co-ordination numbers come from the search, and the one triangle on ``i``'s
        hypotenuse that is at least as large gains one (paper, "Calculating the
        probabilities").

        Only before the first `compress`: the history records every split from then on, and
        a split outside the stress stepping would make it disagree with the sample."""
        if self._recorder is not None and self._recorder.n_increments:
            raise RuntimeError(
                "split() after compress() would put the sample out of step with its history; "
                "split before compressing, or start a new Sample"
            )
        children = self._engine.split(_check_int("i", i, -(2**63), 2**63 - 1))
        self._recorder = None  # an empty record: remade from the current counts when needed
        return children

    def neighbours(self, i: int) -> list[int]:
        """In-sample and BOUNDARY triangles sharing a piece of edge with in-sample triangle
        ``i``, found by the paper's search (Stages 1-3). ``coordination[i]`` is their number
        plus one if ``i`` has an edge on the base or left side of the sample (see
        `on_base_or_left`)."""
        return self._engine.neighbours(_check_int("i", i, -(2**63), 2**63 - 1))[0]

    def search_coordination(self, indices: Sequence[int] | np.ndarray) -> np.ndarray:
        """Co-ordination numbers of in-sample triangles `indices`, recomputed by the paper's
        search (Stages 1-3) rather than read from the stored `coordination` (which the split
        keeps current; the two always agree). uint32 array, one per index."""
        idx = np.ascontiguousarray(np.asarray(indices).reshape(-1), dtype=np.int64)
        return self._engine.search_coordination_many(idx)

    def on_base_or_left(self, i: int) -> bool:
        """Whether in-sample triangle ``i`` has an edge on the base or left side (condition
        (14)); that side counts as one neighbour."""
        return self._engine.neighbours(_check_int("i", i, -(2**63), 2**63 - 1))[1]

    def binary_string(self, i: int) -> str:
        """Binary string of element ``i``, the master's "0" first."""
        return self._engine.binary_string(_check_int("i", i, -(2**63), 2**63 - 1))

    def depth(self, i: int) -> int:
        """Number of digits of element ``i``'s string (the master has 1)."""
        return self._engine.depth(_check_int("i", i, -(2**63), 2**63 - 1))

    def size_order(self, i: int) -> int:
        """Size order ``r`` of element ``i``: splits since the initial grid."""
        return self._engine.size_order(_check_int("i", i, -(2**63), 2**63 - 1))

    def size(self, i: int) -> float:
        """Equal side ``d = d0 · 2^(−r/2)`` of element ``i`` (length unit: unit grid area)."""
        return self._engine.size(_check_int("i", i, -(2**63), 2**63 - 1))

    def vertices(self, indices: Sequence[int] | np.ndarray | None = None) -> np.ndarray:
        """Vertices, shape ``(k, 3, 2)``: the right angle, then the 45° vertex clockwise from
        it, then the anticlockwise one, by the paper's recursion from ``P`` and ``Z`` in exact
        integer arithmetic (section "Orientation and position"). ``indices=None`` means every
        in-sample triangle, in the order of `leaves`. The grid's bottom-left corner is the
        origin."""
        if indices is None:
            idx = self._engine.leaves().astype(np.int64)
        else:
            idx = np.asarray(indices)
            if idx.ndim == 0:
                idx = idx.reshape(1)
            if idx.ndim != 1 or not (idx.size == 0 or np.issubdtype(idx.dtype, np.integer)):
                raise TypeError("indices must be a 1-d sequence of integers")
            idx = idx.astype(np.int64)
        return self._engine.vertices(np.ascontiguousarray(idx))

    # -- eq. (1) ----------------------------------------------------------------------------
    def survival_probability(self, r: int, c: int, stress: float) -> float:
        """``Ps = exp(−(d/d0)² (σ/σ0)^m / (C−2)^a)`` (eq. (1)) for size order ``r`` (so
        ``(d/d0)² = 2^−r``), co-ordination ``c ≥ 3`` and macroscopic stress ``σ``."""
        return math.exp(self.log_survival_probability(r, c, stress))

    def log_survival_probability(self, r: int, c: int, stress: float) -> float:
        """``ln Ps`` of eq. (1), computed in log space (may be ``-inf`` when Ps underflows)."""
        stress = _check_real("stress", stress, 1e-300, 1e300)
        return self._engine.log_survival(
            _check_int("r", r, -(2**62)), _check_int("c", c, 3, 2**32 - 1), stress
        )

    def fracture_probability(self, r: int, c: int, stress: float) -> float:
        """``1 − Ps`` of eq. (1), via ``expm1``: accurate down to the smallest doubles."""
        stress = _check_real("stress", stress, 1e-300, 1e300)
        return self._engine.fracture_probability(
            _check_int("r", r, -(2**62)), _check_int("c", c, 3, 2**32 - 1), stress
        )

    def initial_stress(self) -> float:
        """First stress of a compression: an initial triangle (``d = d0``, ``C = 3``) survives
        it with probability `initial_survival`: ``σ0 (ln(1/Ps))^(1/m)``."""
        try:
            return self._engine.initial_stress(self._stepping.initial_survival)
        except ValueError:
            raise ValueError(
                "the first stress σ0 (ln(1/initial_survival))^(1/m) is outside [1e-300, 1e300] "
                f"for m={self.m!r}, sigma0={self.sigma0!r}, "
                f"initial_survival={self.initial_survival!r}: raise m, or move sigma0 or "
                "initial_survival"
            ) from None

    def fracture_pass(self, stress: float, max_triangles: int = 2**31 - 1) -> PassResult:
        """One pass at `stress` outside the stress stepping (not recorded in the history):
        every triangle fractures with probability ``1 − Ps`` of eq. (1), the selected ones
        splitting at the end of the pass. If they would bring the sample above
        `max_triangles`, nothing splits and ``capped`` is true."""
        if self._recorder is not None and self._recorder.n_increments:
            raise RuntimeError(
                "fracture_pass() after compress() would put the sample out of step with its "
                "history; use it before compressing, or start a new Sample"
            )
        if self.strength != "paper":
            raise ValueError("fracture_pass needs strength='paper' (a trial with Ps of eq. (1))")
        stress = _check_real("stress", stress, 1e-300, 1e300)
        max_triangles = _check_int("max_triangles", max_triangles, 1, 2**32 - 1)
        cand, splits, fractured, capped = self._engine.one_pass(stress, max_triangles)
        self._recorder = None
        return PassResult(cand, np.asarray(splits, dtype=np.int64), fractured, capped)

    def counts_by_order(self) -> np.ndarray:
        """Triangles in the sample per size order r (index r)."""
        return self._engine.counts_by_order()

    # -- compression ------------------------------------------------------------------------
    @property
    def history(self) -> History:
        """The record of every increment applied so far (an empty history before any)."""
        if self._recorder is None:
            return self._new_recorder().history()
        return self._recorder.history()

    def _new_recorder(self) -> _Recorder:
        return _Recorder(
            d0=self.d0,
            initial_counts=self.counts_by_order(),
            first_stress=self.initial_stress(),
            factor=self.factor,
            snapshot_every=self.snapshot_every,
            parameters=self.parameters(),
        )

    def _get_recorder(self) -> _Recorder:
        if self._recorder is None:
            self._recorder = self._new_recorder()
        return self._recorder

    def parameters(self) -> dict[str, object]:
        """Every model and stepping parameter, as a plain dict."""
        return {
            "grid": list(self.grid),
            "m": self.m,
            "a": self.a,
            "seed": self.seed,
            "sigma0": self.sigma0,
            "initial_survival": self.initial_survival,
            "factor": self.factor,
            "tolerance": self.tolerance,
            "max_passes": self.max_passes,
            "snapshot_every": self.snapshot_every,
            "sampler": self.sampler,
            "strength": self.strength,
            "stepping": self.stepping,
        }

    @property
    def n_increments(self) -> int:
        """Increments applied so far (``len(self.history)``, without building the history)."""
        return 0 if self._recorder is None else self._recorder.n_increments

    @property
    def stress(self) -> float | None:
        """Stress of the last increment applied (stress unit), None before any."""
        rec = self._recorder
        return rec.stress[-1] if rec is not None and rec.n_increments else None

    @property
    def next_stress(self) -> float:
        """The stress of the next increment: ``σ_1 · factor^k`` after ``k`` increments."""
        rec = self._recorder or self._new_recorder()
        return rec.stress_of(rec.grid_steps)

    def compress(
        self,
        until_triangles: int | None = None,
        until_stress: float | None = None,
        increments: int | None = None,
        *,
        max_triangles: int | None = None,
        progress: bool = False,
        callback: Callable[[Sample], object] | None = None,
    ) -> History:
        """Apply stress increments (paper: σ ← 1.01 σ, passes until fewer than 2 % of the
        triangles fracture) until one of the stopping rules holds; continue from where the last
        call stopped.

        Parameters
        ----------
        until_triangles : int, optional
            Stop after the increment at which the sample reaches this many triangles.
        until_stress : float, optional
            Stop before the first increment whose stress would exceed this (stress unit).
        increments : int, optional
            Apply this many increments (counted from this call).
        max_triangles : int, optional
            Memory cap: a pass whose fractures would bring the sample above it is not applied;
            the sample stays intact and ``history.stopped_by == "max_triangles"``. Defaults to
            ``max(2 · until_triangles, 10^6)``, or 10^7 without `until_triangles`.
        progress : bool
            Show a progress bar (tqdm) with stress, triangles and rate.
        callback : callable, optional
            Called with the sample after every increment, once it is recorded (for
            checkpoints or progress of one's own). Ctrl-C is held while it runs.

        Returns
        -------
        History
            The whole record so far (all calls), with ``stopped_by`` saying which rule ended
            this call. A Ctrl-C ends the call after the increment in progress, with
            ``stopped_by == "interrupted"`` and the record consistent, then re-raises.
        """
        if until_triangles is None and until_stress is None and increments is None:
            raise ValueError("compress needs until_triangles, until_stress or increments")
        if until_triangles is not None:
            until_triangles = _check_int("until_triangles", until_triangles, 1, MAX_TRIANGLES)
        if until_stress is not None:
            until_stress = _check_real("until_stress", until_stress, 1e-300, 1e300)
        if increments is not None:
            increments = _check_int("increments", increments, 0)
        if max_triangles is None:
            max_triangles = min(
                max(2 * until_triangles, 10**6) if until_triangles is not None else 10**7,
                MAX_TRIANGLES,
            )
        max_triangles = _check_int("max_triangles", max_triangles, 1, MAX_TRIANGLES)
        rec = self._get_recorder()
        st = self._stepping
        if until_triangles is not None and until_triangles > self.n_in_sample:
            # Allocate N(k) elements at once rather than growing (paper: the storage for k
            # triangles is known in advance); the last increment's overshoot grows by 1/8.
            self._engine.reserve_for(min(until_triangles, max_triangles))
        done = 0
        bar = _progress_bar(progress, until_triangles, increments)
        stopped_by = StopReason.INCREMENTS
        try:
            with _deferred_interrupt() as interrupted:
                while True:
                    if increments is not None and done >= increments:
                        stopped_by = StopReason.INCREMENTS
                        break
                    if until_triangles is not None and self.n_in_sample >= until_triangles:
                        stopped_by = StopReason.UNTIL_TRIANGLES
                        break
                    sigma = rec.stress_of(rec.grid_steps)
                    if until_stress is not None and sigma > until_stress:
                        stopped_by = StopReason.UNTIL_STRESS
                        break
                    if interrupted():
                        stopped_by = StopReason.INTERRUPTED
                        break
                    if not math.isfinite(sigma) or sigma > 1e300:
                        raise OverflowError(
                            f"the next stress, {sigma:g}, is beyond 1e300: nothing fractures "
                            "at any stress this sample can be given"
                        )
                    passes, splits, fractured, hit_cap, capped = self._engine.increment(
                        sigma, st.tolerance, st.max_passes, max_triangles
                    )
                    if capped:
                        reached = until_triangles is not None and (
                            self.n_in_sample >= until_triangles
                        )
                        # (continuous stepping with max_triangles = until_triangles stops at
                        # exactly that many triangles: the target, not the cap)
                        stopped_by = (
                            StopReason.UNTIL_TRIANGLES if reached else StopReason.MAX_TRIANGLES
                        )
                        rec.capped_at = None if reached else rec.n_increments
                        if fractured:
                            # The passes (or, stepping continuously, the events) before the
                            # one that would exceed the cap were applied: they are recorded,
                            # at the increment's stress (or the last event's), as an increment
                            # that did not finish; a later call resumes it at the same stress.
                            rec.append(
                                self._engine.event_stress
                                if self.stepping == "continuous"
                                else sigma,
                                self.n_in_sample,
                                passes,
                                splits,
                                hit_cap,
                                complete=False,
                            )
                        break
                    rec.append(sigma, self.n_in_sample, passes, splits, hit_cap)
                    done += 1
                    if fractured == 0 and self.stepping == "continuous":
                        nxt = self._engine.next_critical_stress()
                        if nxt > 1e300:
                            raise OverflowError(
                                f"the weakest triangle breaks at a stress of {nxt:g}, beyond "
                                "1e300: no triangle of this sample ever breaks"
                            )
                    if callback is not None:
                        callback(self)
                    if bar is not None:
                        bar.update(self.n_in_sample - bar.n if until_triangles is not None else 1)
                        bar.set_postfix(stress=f"{sigma:.4g}", triangles=self.n_in_sample)
        finally:
            if bar is not None:
                bar.close()
        rec.stopped_by = stopped_by
        if stopped_by == StopReason.MAX_TRIANGLES:
            warnings.warn(
                CapacityWarning(
                    f"stopped at the memory cap: {self.n_in_sample} triangles, and the next "
                    f"{'event' if self.stepping == 'continuous' else 'pass'} would exceed "
                    f"max_triangles={max_triangles}; the sample and its history are intact "
                    "(raise max_triangles to go on)"
                ),
                stacklevel=2,
            )
        if stopped_by == StopReason.INTERRUPTED:
            raise KeyboardInterrupt
        return rec.history()

    # -- keeping and resuming ---------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Save the whole state (arrays, parameters, generator position, history) to `path`:
        a versioned file with a SHA-256 checksum, written to a temporary file and renamed, so a
        crash during a save leaves any previous file intact. `Sample.load` restores it and a
        compression continued from it is bit-identical to one never interrupted."""
        header, arrays = self._state()
        _store.write(path, header, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Sample:
        """Load a sample written by `save`. A truncated, corrupted or foreign file raises
        `fractalcrush.SampleFileError` (a ValueError) and nothing is built."""
        header, arrays = _store.read(path)
        if header.get("format") != "fractalcrush.sample":
            raise _store.SampleFileError(f"{os.fspath(path)!r} is not a fractalcrush sample")
        try:
            return cls._from_state(header, arrays)
        except (KeyError, TypeError) as e:
            raise _store.SampleFileError(f"{os.fspath(path)!r}: missing or bad field {e}") from None

    def __getstate__(self) -> dict:
        header, arrays = self._state()
        return {"header": header, "arrays": arrays}

    def __setstate__(self, state: dict) -> None:
        other = self._from_state(state["header"], state["arrays"])
        self.__dict__.update(other.__dict__)

    def _state(self) -> tuple[dict, dict[str, np.ndarray]]:
        from . import __version__

        grid, weibull, (seed_bytes, stream, word_pos), p, c0, c1, z, f, c = self._engine.get_state()
        arrays = {
            "parents": p,
            "children0": c0,
            "children1": c1,
            "digits": z,
            "flags": f,
            "coordination": c,
        }
        header = {
            "format": "fractalcrush.sample",
            "package_version": __version__,
            "grid": list(grid),
            "weibull": list(weibull),
            "rng": {"seed": bytes(seed_bytes).hex(), "stream": stream, "word_pos": word_pos},
            "seed": self._seed,
            "stepping": self._stepping.__dict__,
            "recorder": None,
        }
        header["quenched"] = self._engine.quenched_state()
        lists = self._engine.sampler_state()
        if lists is not None:
            arrays["class_keys"] = np.array([(r, c, live) for r, c, live, _ in lists], np.uint64)
            arrays["class_sizes"] = np.array([len(e) for *_, e in lists], np.uint64)
            arrays["class_entries"] = np.array([t for *_, e in lists for t in e], dtype=np.uint32)
        rec = self._recorder
        if rec is not None:
            h = rec.history()
            header["recorder"] = {
                "first_stress": rec.first_stress,
                "factor": rec.factor,
                "snapshot_every": rec.snapshot_every,
                "stopped_by": rec.stopped_by,
                "capped_at": rec.capped_at,
                "grid_steps": rec.grid_steps,
                "d0": rec.d0,
                "parameters": rec.parameters,
            }
            arrays.update(
                {
                    "history_stress": h.stress,
                    "history_n_triangles": h.n_triangles,
                    "history_passes": h.passes,
                    "history_splits": rec.raw_splits(),
                    "history_hit_max_passes": h.hit_max_passes,
                    "history_initial_counts": rec.initial_counts,
                }
            )
        return header, arrays

    @classmethod
    def _from_state(cls, header: dict, arrays: dict[str, np.ndarray]) -> Sample:
        rng = header["rng"]
        engine = _core.Engine.from_state(
            tuple(header["grid"]),
            tuple(header["weibull"]),
            (bytes.fromhex(rng["seed"]), int(rng["stream"]), int(rng["word_pos"])),
            *(
                np.ascontiguousarray(arrays[k], dtype=dt)
                for k, dt in [
                    ("parents", np.uint32),
                    ("children0", np.uint32),
                    ("children1", np.uint32),
                    ("digits", np.uint8),
                    ("flags", np.uint8),
                    ("coordination", np.uint32),
                ]
            ),
        )
        q = header.get("quenched")
        engine.set_quenched_state(None if q is None else (int(q[0]), float(q[1]), bool(q[2])))
        if "class_keys" in arrays:
            keys, sizes = arrays["class_keys"], arrays["class_sizes"].astype(np.int64)
            ends = np.cumsum(sizes)
            entries = arrays["class_entries"]
            lists = [
                (int(r), int(c), int(live), entries[end - size : end].tolist())
                for (r, c, live), size, end in zip(keys, sizes, ends)
            ]
            engine.set_sampler_state(lists)
        self = cls.__new__(cls)
        self._engine = engine
        self._seed = int(header["seed"])
        self._stepping = _Stepping(**header["stepping"])
        self._recorder = None
        meta = header["recorder"]
        if meta is not None:
            rec = _Recorder(
                d0=meta["d0"],
                initial_counts=arrays["history_initial_counts"],
                first_stress=meta["first_stress"],
                factor=meta["factor"],
                snapshot_every=meta["snapshot_every"],
                parameters=meta["parameters"],
            )
            n_rows = len(arrays["history_stress"])
            for k in range(n_rows):
                rec.append(
                    float(arrays["history_stress"][k]),
                    int(arrays["history_n_triangles"][k]),
                    int(arrays["history_passes"][k]),
                    arrays["history_splits"][k],
                    bool(arrays["history_hit_max_passes"][k]),
                )
            rec.stopped_by = meta["stopped_by"]
            rec.capped_at = meta["capped_at"]
            rec.grid_steps = int(meta["grid_steps"])
            if rec.history().n_triangles[-1:].tolist() not in ([], [engine.n_in_sample]):
                raise _store.SampleFileError("the history does not end at the saved sample")
            self._recorder = rec
        return self

    def __repr__(self) -> str:
        i, j = self.grid
        rec = self._recorder
        state = (
            f", {rec.n_increments} increments to stress {rec.stress[-1]:.4g}"
            if rec is not None and rec.n_increments
            else ""
        )
        return (
            f"<fractalcrush.Sample {i}x{j} grid, {self.n_in_sample} triangles in the sample "
            f"({self.n_elements} elements), m={self.m:g}, a={self.a:g}, seed={self.seed}{state}>"
        )


def _progress_bar(show: bool, until_triangles: int | None, increments: int | None):
    if not show:
        return None
    from tqdm.auto import tqdm

    if until_triangles is not None:
        return tqdm(total=until_triangles, unit="tri", unit_scale=True, desc="compressing")
    return tqdm(total=increments, unit="incr", desc="compressing")


@contextlib.contextmanager
def _deferred_interrupt() -> Iterator:
    """Hold SIGINT and SIGTERM while an increment and its record are applied, so that a Ctrl-C
    or a polite kill never leaves the sample one increment ahead of its history; the caller
    polls the flag between increments."""
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return
    flag = {"hit": False}

    def handler(signum, frame):  # noqa: ARG001
        flag["hit"] = True

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield lambda: flag["hit"]
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
