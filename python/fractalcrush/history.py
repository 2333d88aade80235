"""The record of a compression and the quantities derived from it.

Only what the simulation decides is stored: the stress of each increment, its passes and its
splits per size order (``B_r`` of eq. (9)). Everything else (counts per size order, particle-size
distributions, void ratio, uniformity coefficient, fractal dimension) is computed from that, so
it can be recomputed for other parameters (say another ``K``) without re-running.
"""

from __future__ import annotations

import io
import json
import math
import os
import warnings
import zipfile
from dataclasses import dataclass, field
from typing import IO

import numpy as np

from ._files import FileInputError, read_bytes

__all__ = [
    "DEFAULT_K",
    "DEFAULT_K_3D",
    "DEFAULT_E0",
    "PAPER_SOLID_VOLUME",
    "PAPER_SOLID_VOLUME_3D",
    "FRACTAL_MAX_DIMENSION",
    "FRACTAL_MIN_ORDERS",
    "FRACTAL_MIN_R2",
    "FractalFit",
    "History",
    "ModelWarning",
]

#: Default ``e0`` of eq. (10): the paper's arbitrary initial void ratio.
DEFAULT_E0 = 0.7
#: Default ``K`` of eq. (10) (stress unit): chosen so that the paper's scene (5 × 5, m = 5,
#: a = 4, to about 130,000 triangles) ends at a void ratio of about 0.3, near the bottom of the
#: range of crushed sands; see ``docs/model.md``.
DEFAULT_K = 5e-4
#: Default ``K`` of eq. (10) for a block of tetrahedra: the plane's grains (the same Γ, μ and
#: ``d0``) have a tenth of the plane's ``K`` there, ``K = √2 Γ / (250 (1 − μ) d0)`` against
#: ``√2 Γ / (25 (1 − μ) d0)`` (docs/model.md, "Eq. (8) in three dimensions").
DEFAULT_K_3D = DEFAULT_K / 10


def default_k(dimension: int) -> float:
    """The default ``K`` of eq. (10) (stress unit) for a sample of this dimension: `DEFAULT_K`
    for triangles, `DEFAULT_K_3D` for tetrahedra, the same grains in both."""
    return DEFAULT_K_3D if dimension == 3 else DEFAULT_K


#: The volume of solids ``V_s`` of eq. (8) that eq. (10) counts new surface against, in units
#: of ``d0²``: that of the paper's sample, 5 × 5 squares of side ``d0``. A sample's own
#: ``V_s`` is counted in units of it (`History.solid_volume`), so that the same grains give
#: the same void ratio in every box, and `K` keeps the value and the meaning it has for the
#: paper's scene (docs/model.md).
PAPER_SOLID_VOLUME = 25
#: The same in three dimensions, in units of ``h³`` (``h`` the side of the initial grid's
#: cubes): a block of 5 × 5 × 5 cubes, the 3-D counterpart of the paper's sample
#: (docs/model.md, "Eq. (8) in three dimensions").
PAPER_SOLID_VOLUME_3D = 125

#: Area of the new face a split of a tetrahedron of size order r creates, relative to that of
#: size order 0, for r = 0, 1, 2 (then each three orders divide it by 4). A Kuhn tetrahedron of
#: a cube of side h, ``[0, h e_a, h (e_a + e_b), h (e_a + e_b + e_c)]``, is cut through the
#: midpoint of its diagonal ``x0–x3`` by the triangle ``x1 x2 z``, of area ``√2 h² / 4``; its
#: children (tag 2) by ``x1 z w`` (``w`` the middle of ``x0–x2``), ``√2 h² / 8``; theirs (tag
#: 1) by a right isosceles triangle of legs ``h / 2``, ``h² / 8``; and three bisections give
#: Kuhn tetrahedra of half the side (tests/test_history3.py measures each on exact vertices).
NEW_FACE_AREA_3D = (1.0, 0.5, 0.5 / math.sqrt(2.0))

#: A fit is a fractal dimension only if ``0 < D <= FRACTAL_MAX_DIMENSION``: the particles of a
#: planar sample fill at most its area, so a power law ``N(≥ d) ∝ d^−D`` steeper than ``d^−2``
#: cannot hold over a range of sizes that reaches zero (docs/model.md).
FRACTAL_MAX_DIMENSION = 2.0
#: ... and only if its R² is at least this. A cumulative count is smooth and monotone, so even a
#: curved ``log N`` gives R² of 0.8–0.95 (a = 0 and a = 1 give those); the paper's scene gives
#: 0.987 or more from 500 triangles on (docs/model.md).
FRACTAL_MIN_R2 = 0.97
#: ... and only if at least this many size orders of the fit hold a triangle: 5 orders span a
#: factor 4 in size, and leave 3 degrees of freedom to a straight line.
FRACTAL_MIN_ORDERS = 5


class ModelWarning(UserWarning):
    """The model has been driven past where it means anything (e.g. eq. (10) giving a negative
    void ratio); the numbers are still returned, and the warning says from where."""


@dataclass(frozen=True)
class FractalFit:
    """Least-squares fit of ``log N(≥ d) = c − D log d`` over the size orders ``r_min … r_max``
    (sizes ``d_max = d0 2^(−r_min/2)`` down to ``d_min``; ``2^(−r/3)`` in 3-D). ``dimension``
    is ``D``; ``r2`` the coefficient of determination; ``points`` the number of size orders in
    the fit, of which ``populated`` hold at least one triangle.

    ``is_fractal`` says whether the fit is a fractal dimension at all: False when D falls
    outside ``(0, FRACTAL_MAX_DIMENSION]``, R² is below `FRACTAL_MIN_R2`, or fewer than
    `FRACTAL_MIN_ORDERS` size orders are populated in the range; ``reason`` then says which
    (``""`` when it is fractal). With fewer than two size orders there is no line at all and
    ``dimension``, ``intercept`` and ``r2`` are NaN.

    ``embedding`` is the dimension of the space the grains fill (2: triangles in the plane,
    the bound `FRACTAL_MAX_DIMENSION`; 3: tetrahedra, bound 3 by the same argument), and
    ``grains`` what the reason calls the grains counted (default: triangles in 2-D, tetrahedra
    in 3-D)."""

    dimension: float
    intercept: float
    r_min: int
    r_max: int
    d_min: float
    d_max: float
    points: int
    r2: float
    populated: int = -1
    embedding: int = 2
    grains: str = ""
    is_fractal: bool = field(init=False)
    reason: str = field(init=False)

    def __post_init__(self) -> None:
        if self.populated < 0:
            object.__setattr__(self, "populated", self.points)
        why = []
        bound = FRACTAL_MAX_DIMENSION if self.embedding == 2 else float(self.embedding)
        grains = self.grains or ("triangles" if self.embedding == 2 else "tetrahedra")
        if self.populated < FRACTAL_MIN_ORDERS:
            word = "order holds" if self.populated == 1 else "orders hold"
            why.append(
                f"{self.populated} size {word} {grains} in the fit, fewer than {FRACTAL_MIN_ORDERS}"
            )
        if math.isfinite(self.dimension) and not 0.0 < self.dimension <= bound:
            why.append(f"the slope gives D = {self.dimension:.3g}, outside (0, {bound:g}]")
        if math.isfinite(self.r2) and self.r2 < FRACTAL_MIN_R2:
            why.append(f"R² = {self.r2:.3f}, below {FRACTAL_MIN_R2:g}")
        object.__setattr__(self, "reason", "; ".join(why))
        object.__setattr__(self, "is_fractal", not why)

    def __str__(self) -> str:
        where = f"size orders {self.r_min}..{self.r_max}"
        if not self.is_fractal:
            return f"no fractal range ({self.reason}; fit over {where})"
        return (
            f"D = {self.dimension:.3f} (fit over {where}, "
            f"d = {self.d_min:.3g}..{self.d_max:.3g}, {self.points} points, R² = {self.r2:.4f})"
        )


@dataclass
class History:
    """Per-increment record of a compression (increments in order; row ``k`` is the state
    after increment ``k``).

    Attributes
    ----------
    stress : ndarray of float64, (n,)
        Macroscopic stress σ of each increment (stress unit of σ0).
    n_triangles : ndarray of int64, (n,)
        Triangles in the sample after each increment.
    passes : ndarray of int64, (n,)
        Passes made at each increment.
    splits : ndarray of int64, (n, R)
        ``B_r``: triangles of size order r that split during each increment.
    hit_max_passes : ndarray of bool, (n,)
        Increments stopped by the cap on passes rather than by the tolerance.
    initial_counts : ndarray of int64, (R,)
        Triangles per size order before the first increment.
    d0 : float
        Size of the initial triangles (length unit: the grid has unit area); of a block of
        tetrahedra, the side of its cubes, 1.
    snapshot_every : int
        Increments between particle-size snapshots (paper: 35).
    stopped_by : str
        What ended the last `Sample.compress` call.
    parameters : dict
        The sample's model and stepping parameters.
    void_area : float
        Fraction of the grid's area that is explicit voids (`Sample.voids`), in [0, 1).

    A history is written by `save` (``history.npz`` of ``fractalcrush run``) and read back,
    every field equal and of the same dtype, by `History.load`. ``History(**np.load(path))``
    does not work: the file also holds derived quantities (the void ratio, snapshots) that
    are not fields, and its scalars are 0-d arrays; `History.load` is the way back.
    """

    stress: np.ndarray
    n_triangles: np.ndarray
    passes: np.ndarray
    splits: np.ndarray
    hit_max_passes: np.ndarray
    initial_counts: np.ndarray
    d0: float
    snapshot_every: int = 35
    stopped_by: str = ""
    parameters: dict = field(default_factory=dict)
    void_area: float = 0.0

    def __post_init__(self) -> None:
        n = len(self.stress)
        self.splits = np.asarray(self.splits, dtype=np.int64).reshape(n, -1 if n else 0)
        # One more order than any split reached, for the children of the smallest splits.
        width = max(self.splits.shape[1], len(self.initial_counts)) + 1
        self.splits = _pad(self.splits, width)
        self.initial_counts = _pad(self.initial_counts.reshape(1, -1), width)[0]
        for name in ("stress", "n_triangles", "passes", "splits", "hit_max_passes"):
            getattr(self, name).flags.writeable = False

    def __len__(self) -> int:
        return len(self.stress)

    def __repr__(self) -> str:
        if not len(self):
            return "<fractalcrush.History: no increments>"
        return (
            f"<fractalcrush.History: {len(self)} increments, stress {self.stress[0]:.4g} to "
            f"{self.stress[-1]:.4g}, {self.n_triangles[-1]} "
            f"{'tetrahedra' if self.dimension == 3 else 'triangles'}, {self.passes.sum()} "
            f"passes, stopped by {self.stopped_by or '-'}>"
        )

    # -- keeping ------------------------------------------------------------------------------
    def save(
        self, path: str | os.PathLike | IO[bytes], *, k: float = DEFAULT_K, e0: float = DEFAULT_E0
    ) -> None:
        """Write the history to `path` (a file name, taken as given: no ``.npz`` is appended;
        or a binary file) as a compressed NumPy archive, the ``history.npz`` of ``fractalcrush
        run`` (keys listed in docs/outputs.md). Every field is stored (`parameters` as JSON
        text), and, for a reader without fractalcrush, the snapshots, the void ratio of eq.
        (10) for `k` and `e0` and the uniformity coefficient; `load` reads the fields back
        and recomputes the rest."""
        n = len(self)
        arrays = {
            "format": np.array(_NPZ_FORMAT),
            "version": np.array(_NPZ_VERSION),
            "stress": self.stress,
            "n_triangles": self.n_triangles,
            "passes": self.passes,
            "splits": self.splits,
            "hit_max_passes": self.hit_max_passes,
            "initial_counts": self.initial_counts,
            "d0": np.array(self.d0),
            "snapshot_every": np.array(self.snapshot_every),
            "stopped_by": np.array(self.stopped_by),
            "parameters": np.array(json.dumps(self.parameters)),
            "void_area": np.array(self.void_area),
            "snapshot_increments": self.snapshot_increments,
            "snapshots": self.snapshots,
            "void_ratio": self._void_ratio(k, e0),
            "uniformity_coefficient": self.uniformity_coefficient() if n else np.zeros(0),
            "k": np.array(k),
            "e0": np.array(e0),
        }
        if isinstance(path, (str, os.PathLike)):
            with open(path, "wb") as fh:
                np.savez_compressed(fh, **arrays)
        else:
            np.savez_compressed(path, **arrays)

    @classmethod
    def load(cls, path: str | os.PathLike | IO[bytes]) -> History:
        """Read a history written by `save` (or by ``fractalcrush run``: ``DIR/history.npz``).
        Every field comes back equal to the saved one, arrays with their dtype; a file of an
        older version (without `parameters`, `stopped_by`, `snapshot_every` or `void_area`)
        gets their defaults.

        Loading is validation, as `Sample.load` checks its record: the file is read by the
        package's guarded reader (a regular file of at most `MAX_ARCHIVE_BYTES`), each
        member's shape and size are checked from its header before it is decompressed (no
        member larger than its shape, none larger than `MAX_ARCHIVE_RATIO` times the
        archive), and the record must be one a compression writes: stress finite, positive
        and non-decreasing, counts >= 0, `hit_max_passes` booleans, a known `stopped_by`,
        `snapshot_every` >= 1, `parameters` a mapping. Anything else (a truncated archive, a
        sample file, a single array) is a ValueError naming the file and the field."""
        # (a path is named whole; a file object by its name, if it has one)
        named = isinstance(path, (str, os.PathLike))
        name = os.fspath(path) if named else getattr(path, "name", "the history file")
        arrays = _read_archive(path, name)
        return cls._checked(arrays, name)

    @classmethod
    def _checked(cls, a: dict, name) -> History:
        """The history of the archive's arrays `a`, every field checked (see `load`)."""
        version = _scalar(a, "version", int, 0)
        kind = _scalar(a, "format", str, _NPZ_FORMAT)
        if kind != _NPZ_FORMAT:
            raise ValueError(f"{name} is a {kind!r} archive, not a history")
        if version > _NPZ_VERSION:
            raise ValueError(
                f"{name} is a history of format version {version}; this fractalcrush "
                f"reads up to {_NPZ_VERSION} (upgrade it)"
            )
        # (each member's dtype kind and shape were checked from its header, `_read_archive`)
        stress, splits = a["stress"].astype(np.float64, copy=False), a["splits"]
        if stress.size and not (
            np.all(np.isfinite(stress)) and stress[0] > 0 and np.all(np.diff(stress) >= 0)
        ):
            raise ValueError(
                f"{name}: stress must be finite, > 0 and non-decreasing from one increment to "
                "the next (a compression never unloads)"
            )
        counts = {}
        for key in ("n_triangles", "passes", "splits", "initial_counts"):
            v = a[key]
            if v.size and v.min() < 0:
                raise ValueError(f"{name}: {key} must be >= 0 (counts), got {v.min()}")
            counts[key] = v.astype(np.int64)
        hit = a["hit_max_passes"]
        d0 = float(a["d0"].item())
        if not (math.isfinite(d0) and d0 > 0):
            raise ValueError(f"{name}: d0 must be a finite size > 0, got {d0!r}")
        every = _scalar(a, "snapshot_every", int, 35)
        if every < 1:
            raise ValueError(f"{name}: snapshot_every must be an integer >= 1, got {every}")
        stopped_by = _scalar(a, "stopped_by", str, "")
        if stopped_by not in STOPPED_BY:
            raise ValueError(
                f"{name}: stopped_by is {stopped_by!r}, not one of "
                f"{', '.join(repr(w) for w in STOPPED_BY)}"
            )
        text = _scalar(a, "parameters", str, "{}")
        try:
            parameters = json.loads(text)
        except (ValueError, RecursionError):
            raise ValueError(f"{name}: parameters is not JSON text") from None
        if not isinstance(parameters, dict):
            raise ValueError(
                f"{name}: parameters must be a mapping (JSON object), "
                f"got {type(parameters).__name__}"
            )
        void_area = _scalar(a, "void_area", float, 0.0)
        if not (math.isfinite(void_area) and 0 <= void_area < 1):
            raise ValueError(f"{name}: void_area must be a fraction in [0, 1), got {void_area!r}")
        if splits.shape[1] < 1:
            raise ValueError(f"{name}: splits has no size order (shape {splits.shape})")
        # `__post_init__` pads one order beyond the finest split; the saved arrays have it,
        # so it is taken off here to be put back (the same width, not one more per round).
        return cls(
            stress=stress,
            n_triangles=counts["n_triangles"],
            passes=counts["passes"],
            splits=counts["splits"][:, :-1],
            hit_max_passes=hit,
            initial_counts=counts["initial_counts"][:-1],
            d0=d0,
            snapshot_every=every,
            stopped_by=stopped_by,
            parameters=parameters,
            void_area=void_area,
        )

    # -- sizes and counts -------------------------------------------------------------------
    @property
    def dimension(self) -> int:
        """2 for a sample of triangles, 3 for one of tetrahedra (``parameters["dimension"]``;
        2 when the parameters do not say, as in a history written before 3-D)."""
        return int(self.parameters.get("dimension", 2))

    @property
    def size_orders(self) -> np.ndarray:
        """``r = 0, 1, …``: the columns of `splits` and `counts`."""
        return np.arange(self.splits.shape[1])

    @property
    def sizes(self) -> np.ndarray:
        """``d_r = d0 · 2^(−r/2)`` for every size order (length unit); in 3-D ``d0 ·
        2^(−r/3)``: each split halves the volume, so ``d`` is the size of a grain of that
        volume, ``d ∝ V^(1/3)``."""
        return self.d0 * np.exp2(-self.size_orders / float(self.dimension))

    def counts(self, increment: int | None = None) -> np.ndarray:
        """Triangles per size order after `increment` (negative counts from the end, and -1 of a
        history with no increment is the initial sample; ``None``: every state, shape
        ``(n + 1, R)`` with row 0 the initial sample). A split of order r
        removes one triangle of order r and adds two of order r + 1. Computed once from
        `splits` and kept (read-only)."""
        states, n = self._states(), len(self)
        if increment is None:
            return states
        if n == 0 and increment == -1:
            return states[0]  # the latest state of a history with no increment: the initial one
        if not -n <= increment < n:
            raise IndexError(f"increment {increment} out of range for a history of {n} increments")
        return states[increment % n + 1]

    def _states(self) -> np.ndarray:
        cached = self.__dict__.get("_states_cache")
        if cached is None:
            cum = np.cumsum(self.splits, axis=0)
            gained = np.zeros_like(cum)
            gained[:, 1:] = 2 * cum[:, :-1]
            cached = np.vstack([self.initial_counts, self.initial_counts - cum + gained])
            cached.flags.writeable = False
            self.__dict__["_states_cache"] = cached
        return cached

    @property
    def snapshot_increments(self) -> np.ndarray:
        """Increments at which the particle-size distribution is drawn: every
        `snapshot_every` (0-based indices ``snapshot_every − 1, 2 snapshot_every − 1, …``) and
        the last."""
        n = len(self)
        idx = list(range(self.snapshot_every - 1, n, self.snapshot_every))
        if n and (not idx or idx[-1] != n - 1):
            idx.append(n - 1)
        return np.asarray(idx, dtype=np.int64)

    @property
    def snapshots(self) -> np.ndarray:
        """Counts per size order at each of `snapshot_increments`, shape ``(s, R)``."""
        return self.counts()[self.snapshot_increments + 1]

    # -- particle-size distributions --------------------------------------------------------
    def percent_larger_by_number(self, increment: int = -1) -> tuple[np.ndarray, np.ndarray]:
        """``(d, P)``: percentage by number of particles at least as large as ``d_r``, for each
        size order r (Figure 13(a)). Sizes are discrete, so the paper's "larger than d" is
        read as "at least as large as d_r": a class counts at its own size, and the curve
        never passes through 0 % (where a log plot could not show it)."""
        c = self.counts(increment).astype(float)
        return self.sizes, 100.0 * np.cumsum(c) / c.sum()

    def number_larger(self, increment: int = -1) -> tuple[np.ndarray, np.ndarray]:
        """``(d, N)``: number of particles at least as large as ``d_r`` (Figure 13(c))."""
        c = self.counts(increment)
        return self.sizes, np.cumsum(c)

    def percent_smaller_by_mass(self, increment: int = -1) -> tuple[np.ndarray, np.ndarray]:
        """``(d, P)``: percentage by mass (mass ∝ d², the area of a triangle; in 3-D ∝ d³, the
        volume of a tetrahedron) of particles no larger than ``d_r`` — the fraction passing a
        sieve of aperture ``d_r`` (Figure 13(d))."""
        c = self.counts(increment).astype(float)
        mass = c * self.sizes**self.dimension
        finer = np.cumsum(mass[::-1])[::-1]
        return self.sizes, 100.0 * finer / mass.sum()

    def dxx(
        self, percent: float, increment: int | None = None, *, initial: bool = False
    ) -> np.ndarray | float:
        """Size ``d_xx`` than which ``percent`` % by mass is finer, interpolated linearly in
        ``log d`` between size orders (``d60``, ``d10``: percent = 60, 10). When the finest
        class alone holds more than ``percent`` %, its size is returned. ``increment=None``
        gives the value after every increment, preceded by that of the initial sample if
        ``initial``."""
        if not 0.0 < percent < 100.0:
            raise ValueError(f"percent must be in (0, 100), got {percent!r}")
        if increment is None:
            states = self._states() if initial else self._states()[1:]
        else:
            states = self.counts(increment)[None, :]
        if len(states) == 0:
            return np.zeros(0)
        d = self.sizes
        mass = states * d**self.dimension
        # percentage finer than or equal to d_r, each row ascending in size from the finest
        finer = 100.0 * np.cumsum(mass[:, ::-1], axis=1) / mass.sum(axis=1, keepdims=True)
        logd = np.log(d[::-1])
        present = states[:, ::-1] > 0
        out = np.empty(len(states))
        for k in range(len(states)):
            p, x = finer[k][present[k]], logd[present[k]]
            if p[0] >= percent:
                out[k] = x[0]
                continue
            j = int(np.searchsorted(p, percent))  # p[j-1] < percent <= p[j]
            t = (percent - p[j - 1]) / (p[j] - p[j - 1])
            out[k] = x[j - 1] + t * (x[j] - x[j - 1])
        out = np.exp(out)
        return out if increment is None else float(out[0])

    def uniformity_coefficient(self, *, initial: bool = False) -> np.ndarray:
        """``U_c = d60 / d10`` by mass after every increment (Figure 13(f)); ``initial``: the
        initial sample's first."""
        return self.dxx(60.0, initial=initial) / self.dxx(10.0, initial=initial)

    def d10_ratio(self, *, initial: bool = False) -> np.ndarray:
        """``d10 / d0`` after every increment (Figure 13(g) plots its log2); ``initial``: the
        initial sample's first."""
        return self.dxx(10.0, initial=initial) / self.d0

    # -- void ratio (eq. (10)) --------------------------------------------------------------
    def void_ratio(
        self, k: float | None = None, e0: float = DEFAULT_E0, *, initial: bool = False
    ) -> np.ndarray:
        """Void ratio after every increment by the work equation, eqs. (8)–(10):
        ``e ← e − (K / σ) Σ_r B_r (d_r / d0) / V_s`` per increment, from ``e0``. ``K`` has the
        unit of stress; sizes are relative to ``d0``, and so is the volume of solids ``V_s``
        of eq. (8) (`solid_volume`: the solids' area in units of the paper's sample, 5 × 5
        squares of side ``d0``; 1 for the paper's scene, which eq. (10) gives exactly). The
        new surface of eq. (8) is per volume of solids, so the same grains give the same
        void ratio in a box of any size. The model predicts changes only: ``e0`` is
        arbitrary (paper: 0.7). ``initial=True`` puts ``e0``, the initial state, first
        (``n + 1`` values, aligned with the rows of `counts`). In 3-D ``d_r / d0`` is the area
        of the new face (`new_surface`) and ``V_s`` the solids' volume in units of 5 × 5 × 5
        cubes (`solid_volume`).

        With explicit voids (a fraction ``f`` of the grid's area, `void_area`) the void ratio
        is the implicit voids of eq. (10) plus the explicit ones, ``f / (1 − f)``, both per
        volume of solids: ``e = e0 + f / (1 − f) − Σ (K / σ) Σ_r B_r (d_r / d0) / V_s``. No
        sub-triangle falls into a void (the paper's algorithms cannot move grains), so the
        explicit part stays ``f / (1 − f)``.

        Eq. (10) knows no end: crushed far enough (or with a large ``K``) it drives ``e`` below
        0, where a void ratio means nothing. The values are still returned, with a
        `ModelWarning` saying at which increment and stress (`void_ratio_exhausted`).

        ``k=None`` is the dimension's default (`default_k`: 5·10⁻⁴ σ0 for triangles, a tenth
        of it for tetrahedra, the same grains)."""
        k = default_k(self.dimension) if k is None else k
        e = self._void_ratio(k, e0)
        end = _first_negative(e)
        if end is not None:
            warnings.warn(
                ModelWarning(
                    f"eq. (10) drives the void ratio below 0 at increment {end + 1}, stress "
                    f"{self.stress[end]:.6g} (e = {e[end]:.4g}, K = {k:g}, e0 = {e0:g}): the "
                    "work equation has reached its end, and the void ratios beyond mean nothing"
                ),
                stacklevel=2,
            )
        return np.concatenate([[self._void_start(e0)], e]) if initial else e

    def void_ratio_exhausted(self, k: float | None = None, e0: float = DEFAULT_E0) -> int | None:
        """Index of the first increment after which eq. (10) gives ``e < 0`` for this ``K`` and
        ``e0`` (its stress is ``stress[i]``), or None if it never does. Warns of nothing.
        ``k=None`` is the dimension's default (`default_k`)."""
        k = default_k(self.dimension) if k is None else k
        return _first_negative(self._void_ratio(k, e0))

    def _void_ratio(self, k: float, e0: float) -> np.ndarray:
        if isinstance(k, bool) or not isinstance(k, (int, float, np.integer, np.floating)):
            raise TypeError(f"k (K of eq. (10)) must be a real number, got {k!r}")
        if isinstance(e0, bool) or not isinstance(e0, (int, float, np.integer, np.floating)):
            raise TypeError(f"e0 must be a real number, got {e0!r}")
        if not (math.isfinite(k) and k >= 0):
            raise ValueError(f"k (K of eq. (10)) must be a finite number >= 0, got {k!r}")
        if not (math.isfinite(e0) and e0 >= 0):
            raise ValueError(f"e0 must be a finite number >= 0 (a void ratio), got {e0!r}")
        # Σ_r B_r dS_r summed over r in order (a matrix product's order is the BLAS's), as the
        # engine's until_void_ratio rule sums it: the rule stops where this curve crosses.
        surface = np.zeros(len(self))
        for r, ds in enumerate(self.new_surface):
            surface += self.splits[:, r] * ds
        return self._void_start(e0) - np.cumsum(k * surface / self.stress) / self.solid_volume

    @property
    def new_surface(self) -> np.ndarray:
        """New surface ``dS`` of eq. (8) one split of each size order creates, relative to a
        split of order 0: ``d_r / d0`` in 2-D (a crack of length ``d_r / √2``); in 3-D the
        area of the new face, which depends on ``r mod 3`` (`NEW_FACE_AREA_3D`: 1, 1/2,
        1/(2√2), then divided by 4 each three orders)."""
        if self.dimension == 2:
            return self.sizes / self.d0
        r = self.size_orders
        return np.asarray(NEW_FACE_AREA_3D)[r % 3] * np.exp2(-2.0 * (r // 3))

    @property
    def solid_volume(self) -> float:
        """``V_s`` of eq. (8), the volume (in the plane, the area) of the solids, in units of
        that of the paper's sample, `PAPER_SOLID_VOLUME` = 25 ``d0²``: ``i j (1 − f) / 25``
        for an ``i × j`` grid with a fraction ``f`` of it void (the grid has unit area, so it
        holds ``1 / d0² = i j`` squares of side ``d0``). Exactly 1 for the paper's scene.

        In 3-D, in units of `PAPER_SOLID_VOLUME_3D` = 125 cubes of the initial grid: ``i j k
        (1 − f) / 125`` for an ``i × j × k`` grid (``parameters["grid"]``)."""
        if self.dimension == 3:
            cubes = math.prod(int(n) for n in self.parameters["grid"])
            return cubes / PAPER_SOLID_VOLUME_3D * (1.0 - self.void_area)
        squares = round(self.d0**-2)
        return squares / PAPER_SOLID_VOLUME * (1.0 - self.void_area)

    def _void_start(self, e0: float) -> float:
        """The void ratio before any crushing: ``e0`` plus the explicit voids per solid area."""
        return float(e0) + self.void_area / (1.0 - self.void_area)

    # -- fractal dimension ------------------------------------------------------------------
    def fractal_dimension(
        self, increment: int = -1, fit: tuple[int, int] | None = None
    ) -> FractalFit:
        """Fractal dimension ``D``: minus the slope of ``log N(≥ d)`` against ``log d``
        (Figure 13(b), (c)), fitted by least squares over the size orders ``fit = (r_min,
        r_max)`` inclusive. By default the fit spans every order from the largest populated
        one to the order of ``d10``: finer than that the classes are still filling, and their
        counts fall away from the power law.

        A fit is always returned, but it is a fractal dimension only if
        ``FractalFit.is_fractal``: D in (0, 2], R² of at least `FRACTAL_MIN_R2`, at least
        `FRACTAL_MIN_ORDERS` populated size orders; otherwise ``FractalFit.reason`` says why.
        A `fit` reaching outside the populated size orders (from the largest to the smallest
        order holding a triangle) is a ValueError naming them. ``increment=-1`` of a history
        with no increment is the initial sample."""
        counts = self.counts(increment)
        d, n = self.number_larger(increment)
        present = np.nonzero(counts)[0]
        lo, hi = int(present[0]), int(present[-1])
        if fit is None:
            r10 = int(np.argmin(np.abs(d - self.dxx(10.0, increment))))
            r_min, r_max = lo, min(max(r10, lo + 1), hi)
        else:
            try:
                r_min, r_max = (int(fit[0]), int(fit[1]))
            except (TypeError, ValueError, IndexError):
                raise TypeError(f"fit must be (r_min, r_max), two integers, got {fit!r}") from None
            if not 0 <= r_min < r_max:
                raise ValueError(f"fit must be (r_min, r_max) with 0 <= r_min < r_max, got {fit!r}")
            if r_min < lo or r_max > hi:
                raise ValueError(
                    f"fit {fit!r} reaches outside the populated size orders {lo}..{hi} "
                    "(from the largest to the smallest holding a triangle): fit within them"
                )
        sel = np.arange(r_min, max(r_min, min(r_max, len(d) - 1)) + 1)
        sel = sel[n[sel] > 0]
        populated = int(np.count_nonzero(counts[sel]))
        if populated < 2:
            # one size order: no line to fit, and nothing to call a dimension
            slope = intercept = r2 = math.nan
            r_last = min(r_max, len(d) - 1)
        else:
            x, y = np.log(d[sel]), np.log(n[sel].astype(float))
            slope, intercept = np.polyfit(x, y, 1)
            resid = y - (slope * x + intercept)
            ss = float(np.sum((y - y.mean()) ** 2))
            r2 = 1.0 - float(np.sum(resid**2)) / ss if ss > 0 else 1.0
            r_min, r_max = int(sel[0]), int(sel[-1])
            r_last = r_max
        return FractalFit(
            dimension=float(-slope),
            intercept=float(intercept),
            r_min=r_min,
            r_max=r_max,
            d_min=float(d[r_last]),
            d_max=float(d[r_min]),
            points=len(sel),
            r2=r2,
            populated=populated,
            embedding=self.dimension,
        )


#: What `History.save` writes: its ``format`` key and version (1: the fields of `History`
#: beside the derived keys; a file without them is version 0, the record alone).
_NPZ_FORMAT = "fractalcrush.history"
_NPZ_VERSION = 1
_NPZ_REQUIRED = (
    "stress",
    "n_triangles",
    "passes",
    "splits",
    "hit_max_passes",
    "initial_counts",
    "d0",
)


#: What ``stopped_by`` may say: what ended the last `Sample.compress` call (the strings of
#: `fractalcrush.StopReason`), or nothing before any.
STOPPED_BY = (
    "",
    "until_triangles",
    "until_stress",
    "increments",
    "max_triangles",
    "interrupted",
    "until_void_ratio",
)
#: The largest ``history.npz`` read: a record of a million increments over 64 size orders is
#: about 0.5 GB unpacked, and a fraction of that packed.
MAX_ARCHIVE_BYTES = 1 << 30
#: No member unpacks to more than this many times the archive's bytes (plus a megabyte):
#: a record's columns (a stress that grows, counts of many sizes) pack by a factor of a few
#: (tests/test_robustness.py measures one); deflate's limit is about 1000, which only a
#: crafted archive (a "zip bomb") reaches.
MAX_ARCHIVE_RATIO = 64
#: The first bytes of a sample file (`Sample.save`), recognised to say so in one line.
_SAMPLE_MAGIC = b"FRACTALCRUSH SAMPLE\n"
#: The dtype kinds each member may have (anything else, an object array first of all, is
#: refused from its header, before it is read).
_KINDS = {
    "stress": ("f", "floating point"),
    "n_triangles": ("iu", "integers"),
    "passes": ("iu", "integers"),
    "splits": ("iu", "integers"),
    "hit_max_passes": ("b", "booleans"),
    "initial_counts": ("iu", "integers"),
    "d0": ("fiu", "a number"),
    "snapshot_every": ("iu", "an integer"),
    "stopped_by": ("U", "text"),
    "parameters": ("U", "text (JSON)"),
    "void_area": ("fiu", "a number"),
    "format": ("U", "text"),
    "version": ("iu", "an integer"),
}


def _read_archive(path, name) -> dict[str, np.ndarray]:
    """The members of the history archive `path` (a file name or a binary file), each checked
    from its ``.npy`` header (dtype, shape, the size it unpacks to) before it is decompressed,
    and the record's shapes against each other; raises ValueError naming `name`."""
    if isinstance(path, (str, os.PathLike)):
        try:
            data = read_bytes(
                path, "the history", limit=MAX_ARCHIVE_BYTES, expect="a history archive (.npz)"
            )
        except FileInputError as e:
            raise ValueError(str(e)) from None
    else:
        data = path.read(MAX_ARCHIVE_BYTES + 1)
        if len(data) > MAX_ARCHIVE_BYTES:
            raise ValueError(f"{name} is over {MAX_ARCHIVE_BYTES:,} bytes: not a history")
    if data.startswith(_SAMPLE_MAGIC):
        raise ValueError(
            f"{name} is a sample file (.fcs), not a history archive (.npz): read it with "
            "Sample.load, whose .history is its record"
        )
    if data.startswith(b"\x93NUMPY"):
        raise ValueError(f"{name} is a single NumPy array, not the archive of a history")
    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
        infos = {i.filename.removesuffix(".npy"): i for i in archive.infolist()}
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError) as e:
        raise ValueError(
            f"{name} is not a NumPy archive (.npz) of a history (truncated or damaged: {e})"
        ) from None
    missing = [key for key in _NPZ_REQUIRED if key not in infos]
    if missing:
        raise ValueError(
            f"{name} lacks {', '.join(missing)}: not a history written by History.save"
        )
    bound = MAX_ARCHIVE_RATIO * len(data) + (1 << 20)
    headers = {}
    try:
        for key, info in infos.items():
            with archive.open(info) as fh:
                version = np.lib.format.read_magic(fh)
                read_header = {
                    (1, 0): np.lib.format.read_array_header_1_0,
                    (2, 0): np.lib.format.read_array_header_2_0,
                }.get(version)
                if read_header is None:
                    raise ValueError(f"{name}: {key} is a .npy of version {version}")
                shape, _, dtype = read_header(fh)
                start = fh.tell()
            kinds = _KINDS.get(key)
            if dtype.hasobject or (kinds is not None and dtype.kind not in kinds[0]):
                said = kinds[1] if kinds is not None else "numbers"
                raise ValueError(f"{name}: {key} must be {said}, got dtype {dtype}")
            size = math.prod(shape) * dtype.itemsize
            if info.file_size != start + size or info.file_size > bound:
                raise ValueError(
                    f"{name}: {key} unpacks to {info.file_size:,} bytes, which its shape "
                    f"{shape} and the archive's {len(data):,} bytes do not allow"
                )
            headers[key] = shape
        _check_shapes(headers, name)
        arrays = {}
        for key, info in infos.items():
            with archive.open(info) as fh:
                arrays[key] = np.lib.format.read_array(fh, allow_pickle=False)
    except (zipfile.BadZipFile, OSError, EOFError, NotImplementedError) as e:
        raise ValueError(f"{name}: the archive is truncated or damaged ({e})") from None
    except ValueError as e:
        if str(e).startswith(str(name)):
            raise
        raise ValueError(f"{name}: the archive is truncated or damaged ({e})") from None
    return arrays


def _check_shapes(shapes: dict[str, tuple], name) -> None:
    """The record's shapes against each other: one row per increment in every column, the
    splits' width that of the initial counts, the scalars 0-dimensional."""
    n = shapes["stress"][0] if len(shapes["stress"]) == 1 else -1
    if n < 0:
        raise ValueError(f"{name}: stress has shape {shapes['stress']}, not one row per increment")
    for key in ("n_triangles", "passes", "hit_max_passes"):
        if shapes[key] != (n,):
            raise ValueError(f"{name}: {key} has shape {shapes[key]}, stress has {n} rows")
    splits, initial = shapes["splits"], shapes["initial_counts"]
    if len(splits) != 2 or splits[0] != n or initial != (splits[1],):
        raise ValueError(
            f"{name}: splits of shape {splits} and initial_counts of shape "
            f"{initial} do not make a record of {n} increments"
        )
    for key in (
        "d0",
        "snapshot_every",
        "stopped_by",
        "parameters",
        "void_area",
        "version",
        "format",
    ):
        if key in shapes and shapes[key] != ():
            raise ValueError(f"{name}: {key} must be a single value, got shape {shapes[key]}")


def _scalar(a: dict, key: str, kind: type, default):
    """The 0-d member `key` of the archive (its kind and shape checked by `_read_archive`) as
    a `kind`, or `default` when absent (an older file)."""
    return kind(a[key].item()) if key in a else default


def eq10_fields(derived, where) -> dict:
    """K and e0 of eq. (10) as a run's record holds them (``run.json``'s ``derived``, read from
    `where`): a mapping of ``k`` and ``e0``, each a finite number >= 0 where given (an empty
    mapping when there is none). Anything else is a ValueError naming the file and the
    field."""
    if derived is None:
        return {}
    if not isinstance(derived, dict):
        raise ValueError(f"{where}: derived must be a mapping of k and e0, got {derived!r}")
    out = {}
    for key in ("k", "e0"):
        if key not in derived:
            continue
        v = derived[key]
        if (
            isinstance(v, bool)
            or not isinstance(v, (int, float))
            or not (math.isfinite(v) and v >= 0)
        ):
            raise ValueError(f"{where}: derived.{key} must be a finite number >= 0, got {v!r}")
        out[key] = float(v)
    return out


def _first_negative(e: np.ndarray) -> int | None:
    below = np.flatnonzero(e < 0.0)
    return int(below[0]) if len(below) else None


def _pad(a: np.ndarray, width: int) -> np.ndarray:
    out = np.zeros((a.shape[0], width), dtype=np.int64)
    out[:, : a.shape[1]] = a
    return out


def check_increments(increments, n: int):
    """`increments` as states of a compression of `n` increments (``k``: the state after
    ``k`` of them, 0 the grid before any), checked: ascending integers in ``[0, n]``, at least
    one; an int64 array. What a movie's frames and an export's time steps are chosen by."""
    import numpy as np

    given = list(increments)
    incs = np.asarray(given)
    if (
        incs.ndim != 1
        or not len(incs)
        or not np.issubdtype(incs.dtype, np.integer)
        or incs.min() < 0
        or incs.max() > n
        or np.any(np.diff(incs) <= 0)
    ):
        raise ValueError(
            f"increments must be ascending integers in [0, {n}] (the states after them), "
            f"got {given!r}"
        )
    return incs.astype(np.int64)
