"""The `Sample` object: the paper's arrays (owned by the Rust engine), stress stepping and the
record of a compression.

Every parameter is checked once, by the engine, whose messages name the parameter and its
range; this module checks only that each value has the right type (a real number is an int,
a float or a numpy real, never a string or a bool)."""

from __future__ import annotations

import contextlib
import math
import numbers
import os
import signal
import threading
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import NamedTuple

import numpy as np

from . import _core, _store
from ._core import SampleBusyError
from .history import DEFAULT_E0, History, default_k

__all__ = ["PRESETS", "CapacityWarning", "PassResult", "Sample", "SampleBusyError", "StopReason"]


class CapacityWarning(UserWarning):
    """A compression stopped at its memory cap (`max_triangles`) with the sample intact."""


def _real(name: str, value: object) -> float:
    """`value` as a float if it is a real number (int, float, numpy real), not a bool."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    return float(value)


def _integer(name: str, value: object, bits: int = 63) -> int:
    """`value` as an int if it is an integer (int, numpy integer) of at most `bits` bits and a
    sign, not a bool."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__} {value!r}")
    v = int(value)
    if not -(2**bits) <= v < 2**bits:
        raise ValueError(f"{name} must be an integer in [-2^{bits}, 2^{bits}), got {v}")
    return v


def _positions(name: str, value: object) -> list[int]:
    """A sequence of integer positions (not a string, not a single number)."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise TypeError(f"{name} must be a sequence of integers, got {type(value).__name__}")
    return [_integer(name, v) for v in value]


def _material_values(name: str, value: object) -> float | np.ndarray:
    """A parameter of eq. (1): a real number, a sequence of one per initial triangle (1-d), or
    one per square (2-d, shape ``(i, j)``), as floats."""
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
        return float(value)
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise TypeError(
            f"{name} must be a real number, or a sequence with one per initial triangle, or an "
            f"i x j array with one per square, got {type(value).__name__} {value!r}"
        )
    if not isinstance(value, np.ndarray) and any(
        isinstance(x, (bool, np.bool_)) for x in np.asarray(value, dtype=object).ravel()
    ):
        raise TypeError(f"{name} must hold real numbers, not bools")
    try:
        arr = np.asarray(value)
    except ValueError:
        raise ValueError(
            f"{name} must be a real number, a 1-d sequence or a 2-d i x j array, got a ragged "
            "sequence"
        ) from None
    real = np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)
    if arr.ndim == 0 and real:
        return float(arr)  # a numpy scalar array
    if arr.ndim not in (1, 2) or arr.size == 0:
        raise ValueError(
            f"{name} must be a real number, a 1-d sequence (one per initial triangle) or a 2-d "
            f"i x j array (one per square), got an array of shape {arr.shape}"
        )
    if not real:  # (numpy's bool is neither)
        raise TypeError(f"{name} must hold real numbers, got {arr.dtype} values")
    return arr.astype(np.float64)


def _squares(i: int, j: int) -> np.ndarray:
    """``(column, row)`` of the square holding each initial triangle, by position (the order
    of `Sample.leaves` on a new sample): from the exact vertices of a new grid."""
    probe = Sample(grid=(i, j), a=0.0)  # (a = 0: no co-ordination is computed)
    positions = probe._engine.array("initial_positions").astype(np.int64)
    centre = probe.vertices(positions).mean(axis=1)
    return np.floor(centre / probe.d0).astype(np.int64)


def _materials(grid: tuple[int, ...], **values: float | np.ndarray) -> dict:
    """When any of `values` is not a single number: the distinct ``(m, a, sigma0)`` sets
    (``materials``) and the set of each initial triangle (``material_map``, one byte each), as
    the engine takes them; else nothing (the scalars). A 2-d map gives both triangles of a
    square its value. The engine checks each set and orders them by first appearance."""
    if all(isinstance(v, float) for v in values.values()):
        return {}
    i, j = grid[:2]
    n = _initial_count(grid)
    squares = None
    columns = []
    for name, v in values.items():
        if isinstance(v, float):
            columns.append(v)  # the same for every triangle
        elif v.ndim == 1:
            if len(v) != n:
                raise ValueError(
                    f"{name} must have one value per initial triangle: {n} for a {i} x {j} "
                    f"grid (in the order of leaves() on a new sample), got {len(v)}"
                )
            columns.append(v)
        elif len(grid) == 3:
            raise ValueError(
                f"{name} must be a real number or one value per initial tetrahedron ({n}, in "
                f"the order of leaves() on a new sample), got an array of shape {v.shape}"
            )
        else:
            if v.shape != (i, j):
                raise ValueError(
                    f"{name}: a map of one value per square must have shape (i, j) = "
                    f"({i}, {j}) (column from the left, row from the base), got {v.shape}"
                )
            if squares is None:
                squares = _squares(i, j)
            columns.append(v[squares[:, 0], squares[:, 1]])
    # Distinct sets by one integer per triangle (each column's rank), which sorts far faster
    # than rows of three floats.
    code = np.zeros(n, dtype=np.int64)
    for column in columns:
        if not isinstance(column, float):
            values_k, rank = np.unique(column, return_inverse=True)
            code = code * len(values_k) + rank.reshape(-1)
    _, first, inverse = np.unique(code, return_index=True, return_inverse=True)
    sets = np.column_stack(
        [np.full(len(first), c) if isinstance(c, float) else c[first] for c in columns]
    )
    if len(sets) > 256:
        raise ValueError(
            f"m, a, sigma0 must have at most 256 distinct (m, a, sigma0) sets, got {len(sets)}"
        )
    return {
        "materials": [tuple(float(x) for x in row) for row in sets],
        "material_map": inverse.reshape(-1).astype(np.uint8).tobytes(),
    }


def _initial_count(grid: tuple[int, ...]) -> int:
    """Initial elements of a new grid: ``2 i j`` triangles, or ``6 i j k`` tetrahedra."""
    if len(grid) == 3:
        return 6 * grid[0] * grid[1] * grid[2]
    return 2 * grid[0] * grid[1]


def _grid(grid: object) -> tuple[int, ...]:
    """``(i, j)`` for the plane or ``(i, j, k)`` for a block of cubes, as integers."""
    try:
        sides = tuple(grid)  # type: ignore[call-overload]
    except TypeError:
        sides = ()
    if len(sides) == 2:
        return (_integer("grid columns i", sides[0]), _integer("grid rows j", sides[1]))
    if len(sides) == 3:
        return tuple(_integer("grid", v) for v in sides)
    raise TypeError(
        f"grid must be a pair of integers (i, j), or a triple (i, j, k) for a block of cubes, "
        f"got {grid!r}"
    )


def _optional(check, name: str, value: object):
    return None if value is None else check(name, value)


def _index(name: str, value: object) -> int:
    v = _integer(name, value)
    if v < 0:
        raise IndexError(f"element {v} does not exist (indices start at 0)")
    return v


def _text(name: str, value: object) -> str:
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a string, got {type(value).__name__} {value!r}")
    return value


def _indices(value: object) -> np.ndarray:
    """A one-dimensional array of integer indices (a scalar is one index)."""
    a = np.asarray(value)
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim != 1 or not (a.size == 0 or np.issubdtype(a.dtype, np.integer)):
        raise TypeError(
            f"indices must be a one-dimensional sequence of integers, got an array of shape "
            f"{a.shape} and type {a.dtype}"
        )
    if a.size and a.min() < 0:
        raise IndexError(f"element {int(a.min())} does not exist (indices start at 0)")
    return np.ascontiguousarray(a, dtype=np.int64)


def _picture_region(pixels, extent) -> tuple[int, int, tuple[float, ...] | None]:
    """``(width, height, extent)`` of `Sample.raster` and `Sample.edge_coverage`, checked."""
    try:
        width, height = (_integer("pixels", v) for v in pixels)
    except (TypeError, ValueError):
        raise ValueError(f"pixels must be (width, height), got {pixels!r}") from None
    window = None
    if extent is not None:
        try:
            window = tuple(_real("extent", v) for v in extent)
        except TypeError:
            raise ValueError(f"extent must be (x0, x1, y0, y1), got {extent!r}") from None
        if len(window) != 4:
            raise ValueError(f"extent must be (x0, x1, y0, y1), got {extent!r}")
    for name, v in (("width", width), ("height", height)):
        if not 1 <= v <= 8192:
            raise ValueError(f"pixels: {name} must be in [1, 8192], got {v}")
    return width, height, window


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


#: Largest sample: element indices are 32-bit, and N(k) = 2(k + z) − 1 elements hold k triangles.
MAX_TRIANGLES = _core.MAX_TRIANGLES

# The paper's procedure, the base of the presets below.
_PAPER = {
    "sampler": "paper",
    "strength": "paper",
    "tolerance": 0.02,
    "factor": 1.01,
    "initial_survival": 0.98,
}
#: Named settings. ``"paper-1997"`` is the paper's procedure exactly (and the defaults of
#: `Sample`); ``"recommended"`` is what the speed/accuracy study (docs/accuracy.md) recommends
#: for the paper's formulation: the class sampler, which has the paper's distribution at a
#: fraction of the cost, with the paper's tolerance and stress factor (finer steps do not
#: converge, they change the model's answer); ``"quenched"`` is the exact event-driven
#: formulation with strengths drawn once.
PRESETS: dict[str, dict] = {
    "paper-1997": _PAPER,
    "recommended": {**_PAPER, "sampler": "classes"},
    "quenched": {"sampler": "paper", "strength": "quenched", "stepping": "continuous"},
}


class Material(NamedTuple):
    """The parameters of eq. (1) of one material."""

    m: float
    a: float
    sigma0: float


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
    UNTIL_VOID_RATIO = "until_void_ratio"


class Sample:
    """A crushable granular sample: an ``i × j`` grid of squares, each cut into two
    right-angled isosceles triangles, represented by the paper's chronological arrays.

    Parameters
    ----------
    grid : (int, int)
        ``(i, j)``: squares along x and along y, each in [1, 4096]. The grid has unit area, so
        the initial triangles have equal sides ``d0 = 1 / sqrt(i j)``.

        ``(i, j, k)``: the model in three dimensions, a block of ``i × j × k`` unit cubes
        (each side in [1, 256]), each cut into the six Kuhn tetrahedra along its main
        diagonal, split by newest-vertex (Maubach) bisection: a tetrahedron ``[x0, x1, x2,
        x3]`` with tag ``t`` splits at the midpoint ``z`` of ``x0–xt`` into ``[x0, …, z, …,
        x3]`` (``z`` at position ``t``) and ``[x1, …, xt, z, …, x3]``, both tagged ``t − 1`` (3
        after 1). The unit of length is the cube's side (``d0 = 1``; the block's volume is
        ``i j k``), size order ``r`` counts bisections below the initial tetrahedra
        (``V/V0 = 2^−r``, ``d = d0 · 2^(−r/3)``), the co-ordination counts the tetrahedra
        sharing a piece of face of positive area plus one per face on a side of the block
        (walls; across the sides when periodic, once per contact), and eq. (1) becomes ``Ps =
        exp(−(V/V0)(σ/σ0)^m / (C − 3)^a)``: ``C − 3 = 1`` at the least co-ordination 4, as
        ``C − 2`` is in the plane. `initial_survival` is then that of an initial tetrahedron
        (``V = V0``, ``C = 4``); ``1 − 1/(6 i j k)`` makes one expected to break. Materials are
        a number or one value per initial tetrahedron. See docs/model.md, "Three
        dimensions".
    m : float, sequence or array
        Weibull modulus of eq. (1), in (0, 1000]. Like `a` and `sigma0` it may differ between
        initial triangles (the discussion's mélange; their descendants inherit it): a
        sequence of ``2 i j`` values, one per initial triangle in the order of `leaves` on a new
        sample, or an ``(i, j)`` array with one per square, ``m[x, y]`` for the square ``x``-th
        from the left and ``y``-th from the base, given to both its triangles. At most 256
        distinct ``(m, a, sigma0)`` sets (`materials`); a uniform sequence is the scalar's
        run bit for bit. The first stress is then that of the weakest initial triangle.
    a : float, sequence or array
        Co-ordination exponent ``a`` (α of eq. (5)), in [0, 100]: the induced tensile stress is
        ``σ / (C − 2)^a``.
    seed : int
        Seed of the engine's random number generator, in [0, 2^64 − 1] (ChaCha8 from the
        ``rand_chacha`` crate, expanded from this 64-bit value by
        ``SeedableRng::seed_from_u64``). The same seed gives
        bit-identical results on every machine.
    sigma0 : float, sequence or array
        Tensile strength ``σ0`` of the initial triangles (stress unit), in [1e-300, 1e300];
        the paper sets it to 1.
    initial_survival : float
        Survival probability of an initial triangle (``d = d0``, ``C = 3``) at the first stress,
        in (0, 1): ``σ_1 = σ0 (ln(1 / Ps))^(1/m)`` (paper: 0.98, so σ_1 = 0.458228 for m = 5).
        The paper chose 0.98 so that one of its 50 triangles would be expected to break; for
        another grid ``1 − 1/(2 i j)`` keeps that meaning (the default stays 0.98 for every
        grid).
    factor : float
        Stress ratio between increments, ``σ ← factor · σ`` (paper: 1.01), in (1, 100].
    tolerance : float
        Passes at one stress repeat until fewer than ``tolerance × (triangles in the sample)``
        fracture in a pass (paper: 0.02); 0 means until a pass with no fracture. In [0, 1].
    max_passes : int
        Cap on passes per increment, in [1, 2^32 − 1]; increments that hit it are flagged in
        the history.
    snapshot_every : int
        Increments between particle-size snapshots of the history, in [1, 2^32 − 1] (paper:
        35, a stress ratio of about sqrt(2)).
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
    boundary : {"walls", "periodic"}
        ``"walls"`` (the paper's): the triangles beyond the top and right sides are neighbours
        and an edge on the base or left side counts one, so every side adds one to the
        co-ordination of the triangles along it. ``"periodic"``: the wrap-around the paper's
        discussion proposes, a torus on which the triangles along a side touch those along
        the opposite one and no side adds anything; ``coordination`` then counts contacts (a
        neighbour met across two edges, which only happens on the smallest grids, counts
        twice). Every grid from 1 × 1 works.
    voids : sequence of int
        Positions, in the order of `leaves` on a new sample, of initial triangles that are
        voids (the discussion's third scene): a void never breaks and touches nothing (it
        adds to no one's co-ordination, and has none), is drawn filled in Figure 12, and its
        area enters the void ratio (`History.void_ratio`). A triangle left with fewer than
        three contacts beside voids is loaded in eq. (1) as one with C = 3.
    dimension : int or None
        2 or 3, the length of `grid` (checked when given, so that ``Sample(**parameters())``
        rebuilds a sample); None: from `grid`.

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
        m: float | Sequence[float] | np.ndarray = 5.0,
        a: float | Sequence[float] | np.ndarray = 4.0,
        seed: int = 0,
        *,
        sigma0: float | Sequence[float] | np.ndarray = 1.0,
        initial_survival: float = 0.98,
        factor: float = 1.01,
        tolerance: float = 0.02,
        max_passes: int = 10_000,
        snapshot_every: int = 35,
        sampler: str = "paper",
        strength: str = "paper",
        stepping: str | None = None,
        boundary: str = "walls",
        voids: Sequence[int] = (),
        dimension: int | None = None,
    ) -> None:
        sides = _grid(grid)
        i, j = sides[:2]
        if dimension is not None and dimension != len(sides):
            raise ValueError(
                f"dimension must be {len(sides)} for grid={sides!r} (2 for (i, j), 3 for "
                f"(i, j, k)), or None, got {dimension!r}"
            )
        values = {k: _material_values(k, v) for k, v in (("m", m), ("a", a), ("sigma0", sigma0))}
        materials = {}
        top = 4096 if len(sides) == 2 else 256
        if all(1 <= v <= top for v in sides):  # (the engine names a bad grid)
            materials = _materials(sides, **values)
        layers = {"grid_k": sides[2]} if len(sides) == 3 else {}
        # (with per-triangle values the engine reads those, not the scalars; the paper's stand
        # in, so that a bad grid is named as such)
        paper = {"m": 5.0, "a": 4.0, "sigma0": 1.0}
        first = {k: v if isinstance(v, float) else paper[k] for k, v in values.items()}
        engine = _core.Engine(
            {
                "grid_i": i,
                "grid_j": j,
                **layers,
                **first,
                "seed": _integer("seed", seed, bits=64),
                "initial_survival": _real("initial_survival", initial_survival),
                "factor": _real("factor", factor),
                "tolerance": _real("tolerance", tolerance),
                "max_passes": _integer("max_passes", max_passes),
                "snapshot_every": _integer("snapshot_every", snapshot_every),
                "sampler": _text("sampler", sampler),
                "strength": _text("strength", strength),
                "stepping": _optional(_text, "stepping", stepping),
                "boundary": _text("boundary", boundary),
                "voids": _positions("voids", voids),
                **materials,
            }
        )
        self._attach(engine)

    def _attach(self, engine: _core.Engine) -> None:
        self._engine = engine
        #: The parameters never change: read them once.
        self._params = engine.state_scalars()
        voids, flat, chosen = (
            engine.state_chunk(name, 0, engine.state_len(name))
            for name in ("voids", "materials", "material_map")
        )
        self._voids = tuple(int(v) for v in voids)
        self._geometry = engine.grid_geometry()
        self._material_list = tuple(
            Material(*(float(x) for x in flat[k : k + 3])) for k in range(0, len(flat), 3)
        ) or (Material(self._params["m"], self._params["a"], self._params["sigma0"]),)
        self._material_map = _read_only(chosen)
        self._history_cache: tuple[tuple, History] | None = None

    @classmethod
    def _wrap(cls, engine: _core.Engine) -> Sample:
        self = cls.__new__(cls)
        self._attach(engine)
        return self

    @classmethod
    def from_preset(cls, name: str, **overrides) -> Sample:
        """A sample with the settings of preset `name` (see `PRESETS`: ``"paper-1997"``,
        ``"recommended"``, ``"quenched"``), any of which `overrides` may replace."""
        if name not in PRESETS:
            raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {name!r}")
        return cls(**{**PRESETS[name], **overrides})

    # -- parameters -------------------------------------------------------------------------
    @property
    def grid(self) -> tuple[int, ...]:
        """``(i, j)``: squares along x and y; or ``(i, j, k)``: cubes along x, y and z."""
        k = self._params.get("grid_k", 0)
        ij = (self._params["grid_i"], self._params["grid_j"])
        return (*ij, k) if k else ij

    @property
    def dimension(self) -> int:
        """2 for the paper's grid of triangles, 3 for a block of Kuhn tetrahedra."""
        return 3 if self._params.get("grid_k", 0) else 2

    @property
    def m(self) -> float | np.ndarray:
        """Weibull modulus of eq. (1): a number, or with several materials one per initial
        triangle by position (the order of `leaves` on a new sample; a map given per square
        comes back in this form)."""
        return self._per_position(0)

    @property
    def a(self) -> float | np.ndarray:
        """Co-ordination exponent of eq. (1) (a number, or one per initial triangle)."""
        return self._per_position(1)

    @property
    def sigma0(self) -> float | np.ndarray:
        """Tensile strength of the initial triangles (stress unit; a number, or one per
        initial triangle)."""
        return self._per_position(2)

    def _model_repr(self) -> str:
        if len(self._material_list) == 1:
            return f"m={self.m:g}, a={self.a:g}"
        mats = self._material_list
        shown = mats if len(mats) <= 4 else mats[:3]  # (a map may hold hundreds)
        sets = "; ".join(f"m={x.m:g}, a={x.a:g}, sigma0={x.sigma0:g}" for x in shown)
        more = f"; and {len(mats) - len(shown)} more" if len(shown) < len(mats) else ""
        return f"{len(mats)} materials ({sets}{more})"

    def _per_position(self, k: int) -> float | np.ndarray:
        if len(self._material_list) == 1:
            return self._material_list[0][k]
        values = np.array([mat[k] for mat in self._material_list])
        return _read_only(values[self._material_map])

    @property
    def materials(self) -> tuple[Material, ...]:
        """The distinct ``(m, a, sigma0)`` of the sample, in order of first appearance among
        the initial triangles (one for the paper's scene)."""
        return self._material_list

    @property
    def material_map(self) -> np.ndarray:
        """Index in `materials` of each initial triangle, by position (uint8)."""
        if len(self._material_list) == 1:
            return _read_only(np.zeros(_initial_count(self.grid), dtype=np.uint8))
        return self._material_map

    @property
    def material(self) -> np.ndarray:
        """Index in `materials` of every element (inherited from its initial triangle;
        uint8, a read-only copy)."""
        return _read_only(self._engine.array("materials"))

    @property
    def seed(self) -> int:
        """The seed of the generator (ChaCha8) and of quenched strengths: it fixes every draw."""
        return self._params["seed"]

    @property
    def strength(self) -> str:
        """``"paper"`` (a fresh trial every pass) or ``"quenched"`` (strengths drawn once)."""
        return self._params["strength"]

    @property
    def stepping(self) -> str:
        """``"increments"`` (passes at stresses σ_1 · factor^k) or ``"continuous"``
        (event-driven, quenched strengths only)."""
        return self._params["stepping"]

    @property
    def sampler(self) -> str:
        """``"paper"`` or ``"classes"`` (see the class docstring)."""
        return self._params["sampler"]

    @property
    def boundary(self) -> str:
        """``"walls"`` (the paper's sides) or ``"periodic"`` (wrap-around, a torus)."""
        return self._params["boundary"]

    @property
    def voids(self) -> tuple[int, ...]:
        """Positions (in the order of `leaves` on a new sample) of the initial triangles that
        are voids, increasing."""
        return self._voids

    def void_elements(self) -> np.ndarray:
        """Element indices of the voids (uint32, a new array)."""
        return self._engine.array("void_elements")

    @property
    def void_area(self) -> float:
        """Fraction of the grid's area that is explicit voids (each initial triangle is
        ``1 / (2 i j)`` of it; in 3-D, the block's volume, ``1 / (6 i j k)`` per initial
        tetrahedron)."""
        return len(self._voids) / _initial_count(self.grid)

    @property
    def factor(self) -> float:
        """Stress ratio between increments."""
        return self._params["factor"]

    @property
    def tolerance(self) -> float:
        """Fraction of the triangles below which a pass ends an increment."""
        return self._params["tolerance"]

    @property
    def initial_survival(self) -> float:
        """Survival probability of an initial triangle at the first stress."""
        return self._params["initial_survival"]

    @property
    def max_passes(self) -> int:
        """Cap on passes per increment."""
        return self._params["max_passes"]

    @property
    def snapshot_every(self) -> int:
        """Increments between particle-size snapshots."""
        return self._params["snapshot_every"]

    def parameters(self) -> dict[str, object]:
        """Every model and stepping parameter, as a plain dict."""
        names = ["m", "a", "seed", "sigma0", "initial_survival", "factor", "tolerance"]
        names += ["max_passes", "snapshot_every", "sampler", "strength", "stepping", "boundary"]
        plain = {k: getattr(self, k) for k in names}
        for k in ("m", "a", "sigma0"):  # one per initial triangle with several materials
            if isinstance(plain[k], np.ndarray):
                plain[k] = [float(x) for x in plain[k]]
        return {
            "grid": list(self.grid),
            "dimension": self.dimension,
            **plain,
            "voids": list(self.voids),
        }

    def threshold(self, i: int) -> float:
        """Quenched strengths: the threshold ``x*`` of element ``i`` (the same for the life of
        the triangle; its children have their own)."""
        return self._engine.strength_of(_index("i", i))[0]

    def critical_stress(self, i: int) -> float:
        """Quenched strengths: ``σ_c = σ0 (x* (C−2)^a / (d/d0)²)^(1/m)`` of in-sample triangle
        ``i`` at its current co-ordination, with its own material's m, a, σ0 (in 3-D
        ``σ0 (x* (C−3)^a / (V/V0))^(1/m)``)."""
        sigma_c = self._engine.strength_of(_index("i", i))[1]
        if sigma_c is None:
            raise _core.NotInSampleError(f"element {i} is not an in-sample triangle")
        return sigma_c

    # -- the arrays -------------------------------------------------------------------------
    @property
    def parents(self) -> np.ndarray:
        """``P[]``: parent of each element (uint32, creation order). A read-only copy (O(N))."""
        return _read_only(self._engine.array("parents"))

    @property
    def children0(self) -> np.ndarray:
        """``C0[]``: child with last digit 0, 0 for a leaf (uint32). A read-only copy."""
        return _read_only(self._engine.array("children0"))

    @property
    def children1(self) -> np.ndarray:
        """``C1[]``: child with last digit 1, 0 for a leaf (uint32). A read-only copy."""
        return _read_only(self._engine.array("children1"))

    @property
    def digits(self) -> np.ndarray:
        """``Z[]``: last digit of each element's binary string (uint8). A read-only copy."""
        return _read_only(self._engine.array("digits"))

    @property
    def flags(self) -> np.ndarray:
        """``F[]``: SPLIT = 0, IN_SAMPLE = 1, BOUNDARY = 2, DISCARDED = 3 (uint8). A read-only
        copy."""
        return _read_only(self._engine.array("flags"))

    @property
    def coordination(self) -> np.ndarray:
        """Co-ordination number C of each element (uint32): current for in-sample triangles,
        0 for the others. A read-only copy. With ``a = 0`` the engine keeps none (eq. (1) does
        not read it), and each call computes them by one walk down the tree."""
        return _read_only(self._engine.array("coordination"))

    @property
    def size_orders(self) -> np.ndarray:
        """Size order r of each element: splits since the initial grid (int32, negative for the
        grid's ancestors). A read-only copy."""
        return _read_only(self._engine.array("size_orders"))

    @property
    def n_elements(self) -> int:
        """Number of elements in the arrays, ``N(k) = 2 (k + z) − 1``."""
        return self._engine.sizes()[1]

    @property
    def n_in_sample(self) -> int:
        """``k``: triangles in the sample."""
        return self._engine.sizes()[0]

    @property
    def heap_bytes(self) -> int:
        """Bytes held by the engine's arrays and its sampler's lists (capacity)."""
        return self._engine.sizes()[2]

    @property
    def n(self) -> int:
        """``n`` of the paper: the smallest with ``i + j <= 2^n``; the grid takes 2n passes."""
        return self._geometry[0]

    @property
    def z(self) -> int:
        """``z`` of the paper: un-split triangles outside the sample (28 for 5 × 5)."""
        return self._geometry[1]

    @property
    def master_height(self) -> float:
        """``h = 2^n / sqrt(i j)``: equal side of the master triangle (3.2 for 5 × 5)."""
        return self._geometry[2]

    @property
    def d0(self) -> float:
        """Equal side of the initial triangles, ``1 / sqrt(i j)`` (length unit: the grid has unit
        area)."""
        return self._geometry[3]

    def elements_for(self, k: int) -> int:
        """``N(k) = 2 (k + z) − 1``: array elements needed for ``k`` triangles in the sample."""
        return self._engine.elements_for(_integer("k", k))

    def reserve(self, k: int) -> None:
        """Allocate the arrays for ``k`` triangles in the sample at once (``N(k)`` elements)."""
        self._engine.reserve_for(_integer("k", k))

    def leaves(self) -> np.ndarray:
        """Indices of the in-sample triangles, in creation order (uint32, a new array)."""
        return self._engine.array("leaves")

    # -- one triangle -----------------------------------------------------------------------
    def split(self, i: int) -> tuple[int, int]:
        """Fracture in-sample triangle ``i``; returns its children (digit 0, digit 1). The
        children's co-ordination numbers come from the search, and the one triangle on ``i``'s
        hypotenuse that is at least as large gains one (paper, "Calculating the
        probabilities").

        Only before the first `compress`: the history records every split from then on, and
        a split outside the stress stepping would make it disagree with the sample."""
        return self._engine.split(_index("i", i))

    def neighbours(self, i: int) -> list[int]:
        """In-sample and BOUNDARY triangles sharing a piece of edge with in-sample triangle
        ``i``, found by the paper's search (Stages 1-3). ``coordination[i]`` is their number
        plus one if ``i`` has an edge on the base or left side of the sample (see
        `on_base_or_left`). With ``boundary="periodic"``: the in-sample triangles it touches,
        across the sides too, once per contact (one met across two edges is listed twice);
        ``coordination[i]`` is their number."""
        return self._engine.neighbours(_index("i", i))[0]

    def affected(self, i: int) -> list[int]:
        """The in-sample elements whose co-ordination number rises by one when in-sample leaf
        ``i`` splits, found before it does: in the plane the paper's affected triangle (none
        or one: the triangle across ``i``'s hypotenuse at least as large as ``i``); in three
        dimensions the tetrahedra across the two faces the split halves that are at least as
        large as ``i`` (none, one or two, the same one twice where both faces meet it across a
        periodic side)."""
        return self._engine.affected_elements(_index("i", i))

    def search_coordination(self, indices: Sequence[int] | np.ndarray) -> np.ndarray:
        """Co-ordination numbers of in-sample triangles `indices` (a one-dimensional sequence
        of integers), recomputed by the paper's search (Stages 1-3) rather than read from the
        stored `coordination` (which the split keeps current; the two always agree). uint32
        array, one per index."""
        return self._engine.search_coordination(_indices(indices))

    def on_base_or_left(self, i: int) -> bool:
        """Whether in-sample triangle ``i`` has an edge on the base or left side (condition
        (14)); that side counts as one neighbour. Always False with ``boundary="periodic"``,
        where no side counts."""
        return self._engine.neighbours(_index("i", i))[1]

    def binary_string(self, i: int) -> str:
        """Binary string of element ``i``, the master's "0" first."""
        return self._engine.element(_index("i", i))[0]

    def depth(self, i: int) -> int:
        """Number of digits of element ``i``'s string (the master has 1)."""
        return len(self.binary_string(i))

    def size_order(self, i: int) -> int:
        """Size order ``r`` of element ``i``: splits since the initial grid."""
        return self._engine.element(_index("i", i))[1]

    def size(self, i: int) -> float:
        """Equal side ``d = d0 · 2^(−r/2)`` of element ``i`` (length unit: unit grid area)."""
        return self._engine.element(_index("i", i))[2]

    def orientation(self, i: int) -> int:
        """Orientation of element ``i``: +135° rotations from the master, mod 8 (Figure 11)."""
        return self._engine.element(_index("i", i))[3]

    def vertices(self, indices: Sequence[int] | np.ndarray | None = None) -> np.ndarray:
        """Vertices, shape ``(k, 3, 2)``: the right angle, then the 45° vertex clockwise from
        it, then the anticlockwise one, by the paper's recursion from ``P`` and ``Z`` in exact
        integer arithmetic (section "Orientation and position"). ``indices=None`` means every
        in-sample triangle, in the order of `leaves`. The grid's bottom-left corner is the
        origin.

        In 3-D (``grid=(i, j, k)``): shape ``(k, 4, 3)``, the vertices ``[x0, x1, x2, x3]`` of
        each tetrahedron in the order of the bisection rule (a tetrahedron with tag ``t``
        splits at the midpoint of ``x0–xt``), followed down its string from the master's in
        exact integer arithmetic: exact dyadic numbers. The unit of length is the side of a
        cube of the block (the block is ``[0, i] × [0, j] × [0, k]``, its corner at the
        origin)."""
        if indices is None:
            idx = self.leaves().astype(np.int64)
        else:
            idx = _indices(indices)
        return self._engine.vertices(idx)

    def initial_triangles(self) -> np.ndarray:
        """Indices of the triangles of the initial grid (size order 0; those split since
        included), in index order (uint32, a new array)."""
        return self._engine.array("initial_triangles")

    def raster(
        self,
        color_by: str = "size",
        pixels: tuple[int, int] = (1024, 1024),
        extent: tuple[float, float, float, float] | None = None,
    ) -> np.ndarray:
        """The sample as a picture, drawn by the engine without the GIL: an int32 array of
        shape ``(height, width)`` (``pixels = (width, height)``, each in [1, 8192]), row 0 at
        the bottom, holding for each pixel the size order ``r`` (``color_by="size"``) or the
        co-ordination ``C`` (``"coordination"``) of the in-sample triangle containing the
        pixel's centre, or −1 where no in-sample triangle lies. A triangle containing no pixel
        centre goes to the pixel holding its centroid, and where triangles compete for a pixel
        the finest order wins (then the larger ``C``), so a region crushed below the pixel
        size shows its finest order. `extent` = ``(x0, x1, y0, y1)`` (unit: grid of unit
        area; default the whole sample, ``[0, i d0] × [0, j d0]``). Cost: one step per
        element in the region plus one test per pixel centre near each triangle, no Python
        object per triangle; a new array of ``4 · width · height`` bytes (and twice that
        while drawing)."""
        if color_by not in ("size", "coordination"):
            raise ValueError(f"color_by must be 'size' or 'coordination', got {color_by!r}")
        width, height, window = _picture_region(pixels, extent)
        values, _ = self._engine.raster(color_by, width, height, window)
        return _read_only(values)

    def edge_coverage(
        self,
        line_width: float,
        pixels: tuple[int, int] = (1024, 1024),
        extent: tuple[float, float, float, float] | None = None,
    ) -> np.ndarray:
        """The ink of the triangles' edges as the engine draws it, without the GIL: a float32
        array of shape ``(height, width)`` (`pixels` and `extent` as `raster`'s), row 0 at the
        bottom, holding for each pixel the area of it (in pixels, so 1 is the whole pixel)
        covered by strokes `line_width` pixels wide (in (0, 4]) along the three edges of every
        in-sample triangle: each triangle's outline, so an edge two triangles share is drawn
        twice. Summed, not clamped at 1. A stroke covers, in each pixel its centre line
        crosses, its width times the length of line inside the pixel (the exact area for
        strokes much thinner than a pixel). `plot.figure12` draws a PNG of the sample's
        triangles from it (see `plot.PICTURE_LINE_LIMIT`). Cost: one step per element in the
        region plus one per pixel each edge crosses; a new array of ``4 · width · height``
        bytes."""
        width, height, window = _picture_region(pixels, extent)
        lw = _real("line_width", line_width)
        if not 0.0 < lw <= 4.0:
            raise ValueError(f"line_width must be in (0, 4] (pixels), got {line_width!r}")
        values, _ = self._engine.edge_coverage(width, height, window, lw)
        return _read_only(values)

    # -- eq. (1) ----------------------------------------------------------------------------
    def survival_probability(self, r: int, c: int, stress: float, material: int = 0) -> float:
        """``Ps = exp(−(d/d0)² (σ/σ0)^m / (C−2)^a)`` (eq. (1)) for size order ``r`` (so
        ``(d/d0)² = 2^−r``), co-ordination ``c ≥ 3`` and macroscopic stress ``σ``, with the
        parameters of `materials` [``material``]."""
        return math.exp(self.log_survival_probability(r, c, stress, material))

    def log_survival_probability(self, r: int, c: int, stress: float, material: int = 0) -> float:
        """``ln Ps`` of eq. (1), computed in log space (may be ``-inf`` when Ps underflows)."""
        return self._eq1(r, c, stress, material)[0]

    def fracture_probability(self, r: int, c: int, stress: float, material: int = 0) -> float:
        """``1 − Ps`` of eq. (1), via ``expm1``: accurate down to the smallest doubles."""
        return self._eq1(r, c, stress, material)[1]

    def _eq1(self, r: int, c: int, stress: float, material: int) -> tuple[float, float]:
        k = _integer("material", material)
        if not 0 <= k < len(self._material_list):
            raise ValueError(
                f"material must be an index in [0, {len(self._material_list)}), got {k}"
            )
        return self._engine.survival(_integer("r", r), _integer("c", c), _real("stress", stress), k)

    def initial_stress(self) -> float:
        """First stress of a compression: the weakest initial triangle (``d = d0``, ``C = 3``)
        survives it with probability `initial_survival`: ``σ0 (ln(1/Ps))^(1/m)`` (stress unit),
        the least over the materials of the initial triangles that are not voids."""
        return self._engine.initial_stress()

    def fracture_pass(self, stress: float, max_triangles: int = MAX_TRIANGLES) -> PassResult:
        """One pass at `stress` outside the stress stepping (not recorded in the history):
        every triangle fractures with probability ``1 − Ps`` of eq. (1), the selected ones
        splitting at the end of the pass. If they would bring the sample above
        `max_triangles`, nothing splits and ``capped`` is true. Only before the first
        `compress`, and with ``strength="paper"``."""
        cand, splits, fractured, capped = self._engine.fracture_pass(
            _real("stress", stress), _integer("max_triangles", max_triangles)
        )
        return PassResult(cand, np.asarray(splits, dtype=np.int64), fractured, capped)

    def counts_by_order(self) -> np.ndarray:
        """Triangles in the sample per size order r (index r)."""
        return self._engine.array("counts_by_order")

    # -- compression ------------------------------------------------------------------------
    @property
    def history(self) -> History:
        """The record of every increment applied so far (an empty history before any).

        Built from the engine's record when it changed, and kept: reading it again costs
        nothing. While another thread compresses this sample, the last history built is
        returned (consistent, possibly a few increments behind)."""
        try:
            return self._history()
        except SampleBusyError:
            if self._history_cache is not None:
                return self._history_cache[1]
            raise

    def _history(self) -> History:
        cached = self._history_cache
        # One call of the engine: the record as one state, or None if it did not change.
        got = self._engine.record_columns(None if cached is None else cached[0])
        if got is None:
            assert cached is not None
            return cached[1]
        key, stress, n_triangles, passes, splits, hit_max_passes, initial = got
        h = History(
            stress=stress,
            n_triangles=n_triangles.astype(np.int64),
            passes=passes.astype(np.int64),
            splits=splits.astype(np.int64),
            hit_max_passes=hit_max_passes.astype(bool),
            initial_counts=initial.astype(np.int64),
            d0=self.d0,
            snapshot_every=self.snapshot_every,
            stopped_by=key[2],
            parameters=self.parameters(),
            void_area=self.void_area,
        )
        self._history_cache = (key, h)
        return h

    @property
    def n_increments(self) -> int:
        """Increments applied so far (``len(self.history)``, without building the history)."""
        return self._engine.progress()[2]

    @property
    def stress(self) -> float | None:
        """Stress of the last increment applied (stress unit), None before any."""
        h = self.history
        return float(h.stress[-1]) if len(h) else None

    @property
    def next_stress(self) -> float:
        """The stress of the next increment: ``σ_1 · factor^k`` after ``k`` complete
        increments (stress unit)."""
        return self._engine.progress()[0]

    @property
    def event_stress(self) -> float | None:
        """Quenched strengths: the stress reached by the events so far (the largest ``σ_c``
        split; 0 before any). None for the paper's strengths."""
        return self._engine.progress()[1]

    def next_critical_stress(self) -> float:
        """Quenched strengths: ``σ_c`` of the weakest in-sample triangle (the next event)."""
        return self._engine.next_critical_stress()

    def compress(
        self,
        until_triangles: int | None = None,
        until_stress: float | None = None,
        increments: int | None = None,
        *,
        until_void_ratio: float | None = None,
        k: float | None = None,
        e0: float = DEFAULT_E0,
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
            Apply this many more increments, counted from this call (`n_increments` counts
            them from the sample's first; ``fractalcrush run --increments`` counts from the
            run's start, so that a resume goes on to the same total).
        until_void_ratio : float, optional
            Stop after the increment at which the void ratio of eq. (10), ``e = e0 − Σ (K /
            σ) Σ_r B_r (d_r / d0) / V_s`` (computed by the engine with the float operations of
            `History.void_ratio`, so it stops where that curve crosses), falls to this value
            or below (with `k` and `e0`; e.g. 0 to stop where the work
            equation leaves its range). A finite number.
        k, e0 : float
            ``K`` (stress unit, finite and > 0; None: the dimension's default, `default_k`)
            and ``e0`` (finite) of eq. (10), for `until_void_ratio` only.
        max_triangles : int, optional
            Memory cap: a pass whose fractures would bring the sample above it is not applied;
            the sample stays intact and ``history.stopped_by == "max_triangles"``. Defaults to
            ``max(2 · until_triangles, 10^6)``, or 10^7 without `until_triangles`.
        progress : bool
            Show a progress bar (tqdm) with stress, triangles and rate.
        callback : callable, optional
            Called with the sample after every increment, the last included, once it is
            recorded (for checkpoints or progress of one's own). Ctrl-C is held while it runs.
            It may read and save the sample; calling `compress` (or `split`, `reserve`,
            `fracture_pass`) from it is a `SampleBusyError` (a RuntimeError).

        Returns
        -------
        History
            The whole record so far (all calls), with ``stopped_by`` saying which rule ended
            this call. A Ctrl-C or a SIGTERM (in the main thread) at any moment of the call,
            in its last increment too, ends it after the increment in progress (and its
            callback), with ``stopped_by == "interrupted"`` and the record consistent, by
            KeyboardInterrupt.

        Raises
        ------
        ValueError
            An argument out of range (named, with its range, before anything is done), or a
            run that cannot progress (a `factor` so close to 1 that the target stress or the
            next event is more than 10^7 increments away).
        TypeError
            An argument of the wrong type (a bool or a float as a count, say).
        OverflowError
            The run would need a stress beyond 1e300.
        CapacityError
            The memory (or the 32-bit indices) cannot hold the sample.
        SampleBusyError
            Another thread is compressing, saving or pickling this sample, or this is called
            from its own callback. While an increment runs, every other call raises
            `SampleBusyError` (`history` returns the last one built); between two, while the
            callbacks run, any thread may read or save the sample, none may change it.
        """
        until_triangles = _optional(_integer, "until_triangles", until_triangles)
        increments = _optional(_integer, "increments", increments)
        rules = {
            "until_triangles": until_triangles,
            "until_stress": _optional(_real, "until_stress", until_stress),
            "increments": increments,
            "until_void_ratio": _optional(_real, "until_void_ratio", until_void_ratio),
            "k": _real("k", default_k(self.dimension) if k is None else k),
            "e0": _real("e0", e0),
            "max_triangles": _optional(_integer, "max_triangles", max_triangles),
        }
        if not isinstance(progress, (bool, np.bool_)):
            raise TypeError(f"progress must be True or False, got {progress!r}")
        if callback is not None and not callable(callback):
            raise TypeError(f"callback must be callable or None, got {callback!r}")
        # (the engine checks every rule's range before it does anything, and runs the
        # compression: this is the Python side of what it calls between two increments)
        bar = None
        if progress:
            from tqdm.auto import tqdm

            if until_triangles is not None:
                bar = tqdm(total=until_triangles, unit="tri", unit_scale=True, desc="compressing")
            else:
                bar = tqdm(total=increments, unit="incr", desc="compressing")
        with _signals_held() as signalled:

            def between() -> None:
                if callback is not None:
                    callback(self)
                if bar is not None:
                    n = self.n_in_sample
                    bar.update(n - bar.n if until_triangles is not None else 1)
                    bar.set_postfix(stress=f"{self.next_stress:.4g}", triangles=n)
                if signalled:  # (a SIGINT or SIGTERM during the increment or its callbacks)
                    raise KeyboardInterrupt

            try:
                _, stopped = self._engine.compress(**rules, between=between)
            finally:
                if bar is not None:
                    bar.close()
        if signalled:  # (after the last increment's callbacks, or before any increment)
            self._engine.set_stopped_by(StopReason.INTERRUPTED)
            raise KeyboardInterrupt
        if stopped == StopReason.MAX_TRIANGLES:
            warnings.warn(
                CapacityWarning(
                    f"stopped at the memory cap: {self.n_in_sample} triangles, and the next "
                    f"{'event' if self.stepping == 'continuous' else 'pass'} would exceed "
                    f"max_triangles; the sample and its history are intact (raise "
                    "max_triangles to go on)"
                ),
                stacklevel=2,
            )
        return self._history()

    # -- going back: the sample after any increment -----------------------------------------
    def at_increment(self, k: int) -> Sample:
        """A new sample exactly as this one was after increment `k` of its compression.

        ``k = 0`` is the sample when the compression started (the initial grid, unless it was
        split by hand first) and ``k = n_increments`` this sample itself (a copy). The new
        sample's arrays (`parents`, `children0`/`children1`, `digits`, `flags`,
        `coordination`, `material`, `size_orders`, `leaves`), its generator, its sampler's
        lists and its history (the first `k` rows, ``stopped_by == "increments"``, or
        ``"max_triangles"`` if the memory cap cut increment `k` short or refused the pass after
        it) are those of a run with the same parameters stopped by
        ``compress(increments=k)``, and a compression continued from it is bit-identical to
        the one this sample made. It works on a loaded sample, in every formulation and
        scene.

        It is rebuilt from the split sequence (the tree after increment `k` is its prefix; the
        history says how many splits each increment made) and, per increment, what the prefix
        cannot give back (the generator's position, the events' stress, the class sampler's
        picks; kept since state version 5): no pass is run again, no eq. (1) evaluated. Cost:
        one split per split of the prefix (for the class sampler also one draw per pick), a
        quarter of what the compression to `k` took with the paper's sampler or quenched
        strengths and about as much with the class sampler (docs/howto/replay.md gives
        figures), and the memory of the new sample.

        Raises
        ------
        ValueError
            `k` outside ``[0, n_increments]``; or ``k < n_increments`` (``k = 0``
            included) where this sample cannot give it exactly, said in the message: its
            history was loaded from a file of version 4 or older (which kept no generator
            position per increment, not even the one the compression started from: draws
            made before it, by `fracture_pass`, leave no trace there), or the class sampler's
            sample was split by hand before its compression.
        SampleFileError
            The kept marks disagree with the split sequence (a damaged state).
        """
        k = _integer("k", k)
        return Sample._wrap(self._engine.at_increment(k))

    def replay(self, increments: Iterable[int]) -> Iterator[Sample]:
        """The sample after each of `increments` (ascending, repeats allowed, each in
        ``[0, n_increments]``), as `at_increment` gives it, for frames of a movie.

        One new `Sample` is made and advanced IN PLACE from increment to increment: every item
        yielded is that same object, valid until the next step (take ``s.at_increment(k)`` of
        it, or pickle it, to keep one). So the whole sequence costs what `at_increment` of the
        last increment does, not the sum over the increments. This sample is read once, at
        the first step (it may change afterwards); the replayed one must not be changed during the
        iteration (compressing or splitting it ends the replay with a RuntimeError).

        Raises
        ------
        ValueError
            An increment out of range or out of order (named, with the range), or one this
            sample cannot give exactly (see `at_increment`).
        """
        cursor, engine = self._engine.replay()
        sample = Sample._wrap(engine)
        for k in increments:
            cursor.advance(engine, _integer("increments", k))
            yield sample

    def increment_elements(self) -> np.ndarray:
        """Where each increment's pairs of children sit in the arrays: an int64 array ``e`` of
        ``n_increments + 1`` element counts, ``e[0]`` when the compression started and ``e[k]``
        after increment ``k``, so that increment ``k`` appended elements ``e[k-1]`` to
        ``e[k] - 1`` (its ``(e[k] - e[k-1]) / 2`` splits, ``history.splits[k-1].sum()``). The
        tree after increment ``k`` is the elements below ``e[k]`` (`at_increment`). A new
        array."""
        ends = self._engine.increment_ends().astype(np.int64)
        return self.n_elements - 2 * (int(ends[-1]) - ends)

    # -- keeping and resuming ---------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Save the whole state (parameters, generator position, split sequence, sampler lists,
        history) to `path`: a versioned file with a SHA-256 checksum, streamed from the engine
        to a temporary file and renamed, so a crash during a save leaves any previous file
        intact and no second copy of the sample is made. `Sample.load` restores it and a
        compression continued from it is bit-identical to one never interrupted."""
        _store.save(path, self._engine)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Sample:
        """Load a sample written by `save`. Loading is validation: a truncated, corrupted,
        foreign or inconsistent file raises `fractalcrush.SampleFileError` (a ValueError)
        naming what is wrong, and nothing is built; every derived quantity is recomputed."""
        return cls._wrap(_store.load(path))

    def __getstate__(self) -> dict:
        """The whole state, taken in one call of the engine that nothing can change meanwhile,
        so that it is one state (`SampleBusyError` while an increment of a compression
        runs)."""
        return _store.state_of(self._engine)

    def __setstate__(self, state: dict) -> None:
        engine = _store.engine_from(state)
        if getattr(self, "_engine", None) is None:  # (unpickling: a new object)
            self._attach(engine)
            return
        self._engine.assign(engine)  # (refused while any call uses the sample)
        self._attach(self._engine)

    def __repr__(self) -> str:
        grid = "x".join(str(v) for v in self.grid)
        grains = "tetrahedra" if self.dimension == 3 else "triangles"
        n = self.n_increments
        state = f", {n} increments to stress {self.stress:.4g}" if n else ""
        # What sets this sample apart from the paper's (only what differs is named, so the
        # paper's scene reads as before).
        kinds = []
        if self.strength == "quenched":
            kinds.append(f"quenched strengths ({self.stepping} stepping)")
        if self.sampler != "paper":
            kinds.append(f"{self.sampler} sampler")
        if self.boundary != "walls":
            kinds.append(f"{self.boundary} boundary")
        if self.voids:
            kinds.append(f"{len(self.voids)} void{'s' if len(self.voids) > 1 else ''}")
        kind = "".join(f", {k}" for k in kinds)
        return (
            f"<fractalcrush.Sample {grid} grid, {self.n_in_sample} {grains} in the sample "
            f"({self.n_elements} elements), {self._model_repr()}{kind}, seed={self.seed}{state}>"
        )

    # -- VTK files (the fractalcrush[vtk] extra) --------------------------------------------
    def to_vtk(self, path: str | os.PathLike) -> None:
        """Write the grains in the sample to `path`, a binary ``.vtu`` (VTK's unstructured
        grid, for ParaView): one triangle (a tetrahedron in 3-D) per grain, its points in the
        units of the figures (the grid of unit area; in 3-D the side of a cube), with cell
        data ``size_order``, ``coordination``, ``material``, ``increment`` and field data
        the parameters, ``stress`` (stress unit) and ``TimeValue`` (σ/σ0). Voids and
        discarded elements are not cells. See `fractalcrush.export`; needs meshio."""
        from . import export

        export.write_vtu(self, path)

    def to_meshio(self):
        """The grid `to_vtk` writes, as a new `meshio.Mesh` (``mesh.write("crush.xdmf")``
        and every format meshio knows; lengths in the units of the figures)."""
        from . import export

        return export.to_meshio(self)


@contextlib.contextmanager
def _signals_held(signals=(signal.SIGINT, signal.SIGTERM)) -> Iterator[list]:
    """In the main thread, `signals` (SIGINT and SIGTERM) only noted (in the list yielded) for
    the length of the block, so that a Ctrl-C or a polite kill never cuts an increment or its
    callbacks short: the compression stops after the increment in progress. Elsewhere signals
    are not delivered, and the list stays empty."""
    signalled: list = []
    if threading.current_thread() is not threading.main_thread():
        yield signalled
        return

    def handler(signum, frame):  # noqa: ARG001
        signalled.append(signum)

    previous = {sig: signal.signal(sig, handler) for sig in signals}
    try:
        yield signalled
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
