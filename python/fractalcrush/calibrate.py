"""Calibration of the model against a measured one-dimensional compression: which m, a, σ0, K
and e0 reproduce an oedometer test (void ratio against stress, and a grading after it).

>>> import numpy as np
>>> from fractalcrush import calibrate
>>> stress = np.geomspace(200.0, 700.0, 8)          # kPa, say
>>> e = 0.7 - 0.2 * np.log(stress / 200.0) / np.log(3.5)
>>> cal = calibrate(stress, e, m=[3, 5], a=[2], seeds=range(2), workers=1,
...                 until_triangles=3000)
>>> cal.m in (3, 5)
True

Only m and a (and the scene) need simulations. The model's history in σ/σ0 does not depend on
σ0 (eq. (1): the survival probability is a function of σ/σ0), so σ0 only shifts a curve along
log σ; eq. (10), ``e = e0 − Σ (K / σ) Σ_r B_r (d_r / d0) / V_s``, is linear in e0 and in K for a
given history; and the grading is a function of the history alone. So each (m, a) of a grid is
simulated once per seed (through `fractalcrush.sweep`), and then, per (m, a):

- the work term ``W(x) = Σ_{σ_i/σ0 ≤ x} (1 / x_i) Σ_r B_r (d_r / d0) / V_s`` of every seed is
  read from the sweep's curves (``e = e0 − (K/σ0) W(σ/σ0)``), and averaged over the seeds;
- σ0 is found by a one-dimensional search in log σ (a scan, then Brent's bounded method), and
  for each σ0 tried e0 and K by linear least squares (K ≥ 0);
- the misfit is ``χ² = Σ_j (e_j − ē_j)² / s_e² + Σ_k (P_k − P̄_k)² / s_P²`` over the measured
  void ratios and the measured percentages finer by mass (at the last measured stress), ē and
  P̄ the seed means. ``s_e`` and ``s_P`` are the data's noise (`noise`, or estimated: the
  grid's best least-squares fit of each alone, but never below the seed spread there, since
  the data stray from the seed mean at least as one realization of the model does; see
  `calibrate`). The grading's weight relative to the curve is therefore ``s_e² / s_P²`` (void
  ratio² per percent²), reported as `Calibration.grading_weight`.

A parameter's interval (`Calibration.interval`) holds every grid value of m, a and every σ0 of
the scan whose misfit is within ``Δχ² = χ²_1(level)`` (3.84 at 95 %) of the best: the values
the data do not tell apart from the best, given the noise and the seed spread. When more than
one (m, a) is within it, the data do not separate them (`Calibration.separated` is False, and
`Calibration.report` says so).
"""

from __future__ import annotations

import contextlib
import inspect
import json
import math
import os
import statistics
import tempfile
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .history import DEFAULT_E0, default_k

__all__ = ["Calibration", "CalibrationWarning", "MIN_POINTS", "calibrate"]

#: Fewest measured (stress, void ratio) points: three parameters (σ0, K, e0) are fitted to
#: them, and the residual noise needs at least two degrees of freedom.
MIN_POINTS = 5
#: Fewest points of a grading (size, percent finer).
MIN_GRADING_POINTS = 2
#: Default grid of the Weibull modulus m and of the size exponent a of eq. (1).
DEFAULT_M = (3.0, 5.0, 7.0, 9.0, 11.0)
DEFAULT_A = (0.0, 1.0, 2.0, 3.0, 4.0)
#: Triangles each run reaches when the scene gives no stopping rule.
DEFAULT_TRIANGLES = 60_000
#: Values of log σ0 scanned per (m, a) before Brent's method refines the best one.
SCAN_POINTS = 160
#: Lower bounds of the residual noise (void ratio; percentage points): a fit that passes through
#: every point does not make the noise zero.
MIN_NOISE = (1e-4, 0.05)
#: Arguments of the scene that the calibration sets itself.
_OWN = ("m", "a", "seed", "sigma0")
_FORMAT = "fractalcrush.calibration"
_VERSION = 1


class CalibrationWarning(UserWarning):
    """A calibration whose result is limited by its grid or its runs: the best fit sits on the
    edge of the grid, or at the lowest σ0 the runs reach."""


def _scipy_optimize():
    try:
        from scipy import optimize
    except ImportError:  # pragma: no cover - the extra is installed wherever tests run
        raise ImportError(
            "fractalcrush.calibrate needs scipy: pip install 'fractalcrush[calibrate]'"
        ) from None
    return optimize


def _delta_chi2(level: float, df: int = 1) -> float:
    """``χ²_df`` quantile at `level` (df 1: the square of a normal quantile; df 2: closed form)."""
    if df == 1:
        return statistics.NormalDist().inv_cdf(0.5 + level / 2.0) ** 2
    return -2.0 * math.log1p(-level)


# -- checking the data ------------------------------------------------------------------------
def _points(stress, void_ratio) -> tuple[np.ndarray, np.ndarray]:
    try:
        s = np.asarray(stress, dtype=float).ravel()
        e = np.asarray(void_ratio, dtype=float).ravel()
    except (TypeError, ValueError):
        raise TypeError("stress and void_ratio must be sequences of numbers") from None
    if len(s) != len(e):
        raise ValueError(f"stress has {len(s)} values and void_ratio {len(e)}: give one each")
    if len(s) < MIN_POINTS:
        raise ValueError(
            f"stress and void_ratio have {len(s)} points, too few: a calibration needs at "
            f"least {MIN_POINTS} (σ0, K and e0 are fitted to them)"
        )
    if not np.all(np.isfinite(s)) or not np.all(s > 0):
        bad = int(np.flatnonzero(~(np.isfinite(s) & (s > 0)))[0])
        raise ValueError(f"stress must be finite and > 0, got {s[bad]!r} at point {bad}")
    if not np.all(np.isfinite(e)):
        bad = int(np.flatnonzero(~np.isfinite(e))[0])
        raise ValueError(f"void_ratio must be finite, got {e[bad]!r} at point {bad}")
    if len(np.unique(s)) < 3:
        raise ValueError("stress must hold at least 3 different values (a curve, not a point)")
    order = np.argsort(s, kind="stable")
    return s[order], e[order]


def _grading(grading, d0) -> tuple[np.ndarray, np.ndarray] | None:
    if grading is None:
        return None
    if d0 is None:
        raise ValueError(
            "grading sizes need d0 (the initial grain size, in the sizes' unit): pass d0=..."
        )
    try:
        d0 = float(d0)
    except (TypeError, ValueError):
        raise TypeError(f"d0 must be a number, got {d0!r}") from None
    if not (math.isfinite(d0) and d0 > 0):
        raise ValueError(f"d0 (the initial grain size) must be finite and > 0, got {d0!r}")
    try:
        sizes, finer = grading
        d = np.asarray(sizes, dtype=float).ravel()
        p = np.asarray(finer, dtype=float).ravel()
    except (TypeError, ValueError):
        raise TypeError(
            "grading must be (sizes, percent_finer): two sequences of numbers"
        ) from None
    if len(d) != len(p):
        raise ValueError(f"grading has {len(d)} sizes and {len(p)} percentages: give one each")
    if len(d) < MIN_GRADING_POINTS:
        raise ValueError(
            f"grading has {len(d)} points, too few: give at least {MIN_GRADING_POINTS}"
        )
    if not np.all(np.isfinite(d) & (d > 0)):
        raise ValueError("grading sizes must be finite and > 0")
    if not np.all(np.isfinite(p) & (p >= 0) & (p <= 100)):
        raise ValueError("grading percent_finer must be finite and in [0, 100]")
    order = np.argsort(d, kind="stable")
    return d[order] / d0, p[order]


def _grid_values(name: str, values) -> list[float]:
    if isinstance(values, (int, float)):
        values = [values]
    try:
        out = sorted({float(v) for v in values})
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a list of numbers, got {values!r}") from None
    if not out:
        raise ValueError(f"{name} must hold at least one value")
    if name == "m" and not all(math.isfinite(v) and v > 0 for v in out):
        raise ValueError(f"m (the Weibull modulus) must be finite and > 0, got {out}")
    if name == "a" and not all(math.isfinite(v) for v in out):
        raise ValueError(f"a (the size exponent of eq. (1)) must be finite, got {out}")
    return out


# -- the model's curves -----------------------------------------------------------------------
@dataclass
class _Run:
    """One seed of one (m, a): stresses ``x_i`` (unit σ0), work term ``W_i`` and mass per size
    order after each increment (for the grading)."""

    x: np.ndarray
    work: np.ndarray
    mass: np.ndarray  # (n, R): mass fraction per size order after each increment

    def work_at(self, x: np.ndarray) -> np.ndarray:
        """``W(x)``: the state after the last increment at or below ``x`` (the sample does not
        change between increments), 0 before the first one."""
        i = np.searchsorted(self.x, x, side="right") - 1
        return np.where(i >= 0, self.work[np.maximum(i, 0)], 0.0)

    def mass_at(self, x: float) -> np.ndarray:
        """Mass fraction per size order after the last increment at or below ``x`` (the first
        increment's before it: a grading is measured after crushing)."""
        i = max(int(np.searchsorted(self.x, x, side="right")) - 1, 0)
        return self.mass[i]

    def finer_at(self, x: float, rel_sizes: np.ndarray, dimension: int) -> np.ndarray:
        """Percent finer by mass at sizes ``rel_sizes`` (unit d0) at stress ``x`` (`mass_at`),
        linear in log d between size orders."""
        return _percent_finer(self.mass_at(x), rel_sizes, dimension)


def _percent_finer(mass: np.ndarray, rel_sizes: np.ndarray, dimension: int) -> np.ndarray:
    """Percent by mass no larger than each of `rel_sizes` (unit d0), from the mass per size order
    (``d_r = 2^(−r/dimension)``), linear in log d between orders as `History.dxx` reads it."""
    r = np.arange(len(mass))
    logd = -r[::-1] * math.log(2.0) / dimension  # ascending sizes
    finer = 100.0 * np.cumsum(mass[::-1]) / mass.sum()
    return np.interp(np.log(rel_sizes), logd, finer, left=0.0, right=100.0)


def _runs_from_curves(curves, runs, cells, seeds, e_start: float, k_default: float):
    """`_Run`s per cell from the sweep's curves: eq. (10) at the default K gives the work term,
    ``W = (e_start − e) / K``, whatever K the fit then uses."""
    out: dict[int, list[_Run]] = {}
    failed = runs[runs["stopped_by"] == "error"]
    if len(failed):
        first = failed.iloc[0]
        raise RuntimeError(
            f"the run m={first['m']}, a={first['a']}, seed={first['seed']} failed: {first['error']}"
        )
    for point, group in curves.groupby("point", sort=True):
        seeds_runs = []
        for _, one in group.groupby("seed", sort=True):
            one = one.sort_values("increment")
            counts = np.vstack(one["counts"].to_numpy()).astype(float)
            mass = counts * np.exp2(-np.arange(counts.shape[1]))
            seeds_runs.append(
                _Run(
                    x=one["stress"].to_numpy(dtype=float),
                    work=(e_start - one["void_ratio"].to_numpy(dtype=float)) / k_default,
                    mass=mass / mass.sum(axis=1, keepdims=True),
                )
            )
        out[int(point)] = seeds_runs
    missing = [cells[p] for p in range(len(cells)) if p not in out]
    if missing:
        raise RuntimeError(f"the sweep returned no curve for (m, a) = {missing}")
    return out


# -- the fit of one (m, a) --------------------------------------------------------------------
def _linear_fit(e: np.ndarray, work: np.ndarray) -> tuple[float, float]:
    """``(e0, κ)`` minimising ``Σ (e_j − e0 + κ W_j)²`` with ``κ = K/σ0 ≥ 0`` (eq. (10) is
    linear in both)."""
    w_mean, e_mean = work.mean(), e.mean()
    dw = work - w_mean
    ss = float(dw @ dw)
    kappa = -float(dw @ (e - e_mean)) / ss if ss > 0 else 0.0
    kappa = max(kappa, 0.0)
    return e_mean + kappa * w_mean, kappa


def _variance(each: np.ndarray) -> np.ndarray:
    """Variance over seeds (rows), 0 with one seed."""
    return each.var(axis=0, ddof=1) if len(each) > 1 else np.zeros(each.shape[1])


@dataclass
class _Cell:
    """Everything the fit of one (m, a) needs, and its evaluation at one σ0."""

    runs: list[_Run]
    stress: np.ndarray
    e: np.ndarray
    grading: tuple[np.ndarray, np.ndarray] | None
    dimension: int
    noise: tuple[float, float]
    use_curve: bool = True
    use_grading: bool = True

    @property
    def bounds(self) -> tuple[float, float]:
        """log σ0 range: the runs reach the largest stress at the lowest σ0 (each seed's last
        increment), and at the highest no point crushes anything yet (the first increment)."""
        reach = min(float(r.x[-1]) for r in self.runs)
        first = min(float(r.x[0]) for r in self.runs)
        lo = math.log(self.stress[-1] / reach)
        hi = max(math.log(self.stress[-1] / first), lo + 1e-9)
        return lo, hi

    def evaluate(self, log_sigma0: float) -> dict:
        sigma0 = math.exp(log_sigma0)
        x = self.stress / sigma0
        works = np.array([r.work_at(x) for r in self.runs])
        work = works.mean(axis=0)
        e0, kappa = _linear_fit(self.e, work)
        s_e, s_p = self.noise
        # A realization of the model strays from the seed mean by the seed spread, and the
        # mean is uncertain by spread / n_seeds: the noise is at least that (`_estimate_noise`)
        spread = 1.0 + 1.0 / len(self.runs)
        var_e = kappa**2 * _variance(works) * spread
        resid_e = self.e - (e0 - kappa * work)
        chi2_e = float(resid_e @ resid_e) / s_e**2
        chi2_p = 0.0
        resid_p = var_p = np.zeros(0)
        if self.grading is not None:
            sizes, finer = self.grading
            each = np.array([r.finer_at(x[-1], sizes, self.dimension) for r in self.runs])
            var_p = _variance(each) * spread
            resid_p = finer - each.mean(axis=0)
            chi2_p = float(resid_p @ resid_p) / s_p**2
        chi2 = (chi2_e if self.use_curve else 0.0) + (chi2_p if self.use_grading else 0.0)
        # (e0, κ) at this σ0 move the curve's misfit by δᵀ XᵀX δ / s_e²: the half-widths of
        # their range per unit of Δχ² left (for the intervals)
        design = np.column_stack([np.ones_like(work), -work])
        gram = design.T @ design
        inv = np.linalg.pinv(gram) * s_e**2 if self.use_curve else np.full((2, 2), np.inf)
        return {
            "sigma0": sigma0,
            "kappa": kappa,
            "e0": e0,
            "chi2": chi2,
            "chi2_curve": chi2_e,
            "chi2_grading": chi2_p,
            "sse_curve": float(resid_e @ resid_e),
            "sse_grading": float(resid_p @ resid_p),
            "spread_e0": float(inv[0, 0]),
            "spread_kappa": float(inv[1, 1]),
            "resid_curve": resid_e,
            "var_curve": var_e,
            "resid_grading": resid_p,
            "var_grading": var_p,
        }

    def fit(self) -> tuple[dict, list[dict]]:
        """The best σ0 (scan of `SCAN_POINTS` values of log σ0, then Brent's bounded method
        between the best one's neighbours) and the scan itself (the profile over σ0)."""
        lo, hi = self.bounds
        grid = np.linspace(lo, hi, SCAN_POINTS)
        scan = [self.evaluate(float(g)) for g in grid]
        k = int(np.argmin([s["chi2"] for s in scan]))
        a, b = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
        best = scan[k]
        if b > a:
            res = _scipy_optimize().minimize_scalar(
                lambda g: self.evaluate(g)["chi2"],
                bounds=(a, b),
                method="bounded",
                options={"xatol": 1e-5},
            )
            refined = self.evaluate(float(res.x))
            if refined["chi2"] <= best["chi2"]:
                best = refined
        best["at_lowest_sigma0"] = bool(math.log(best["sigma0"]) - lo < 0.5 * (grid[1] - grid[0]))
        return best, scan


# -- the result -------------------------------------------------------------------------------
@dataclass
class Calibration:
    """The result of `calibrate`: the best (m, a, σ0, K, e0), the table of every (m, a) of the
    grid, the intervals, and the model's curves at the best fit (per seed) for `predict` and
    `plot`. σ0 and K are in the data's stress unit; e0 is a void ratio.

    Attributes
    ----------
    m, a : float
        Best Weibull modulus and size exponent of eq. (1), values of the grid.
    sigma0, k, e0 : float
        Best σ0 of eq. (1) and K of eq. (10) (stress unit of the data), e0 of eq. (10).
    table : pandas.DataFrame
        One row per (m, a): ``m, a, sigma0, k, e0, chi2`` (the misfit), ``chi2_curve``,
        ``chi2_grading``, ``rms_curve`` (void ratio), ``rms_grading`` (percentage points),
        ``delta_chi2`` (above the best), ``consistent`` (within the noise at `level`) and
        ``at_lowest_sigma0`` (the fit wanted a σ0 below what the runs reach).
    level : float
        Confidence level of the intervals.
    noise : (float, float)
        Residual noise of the data used in the misfit: void ratio, percentage points.
    grading_weight : float
        Weight of a grading residual (percent²) relative to a void-ratio one in the misfit,
        ``s_e² / s_P²`` (0 without a grading).
    """

    m: float
    a: float
    sigma0: float
    k: float
    e0: float
    table: object
    level: float
    noise: tuple[float, float]
    grading_weight: float
    stress: np.ndarray
    void_ratio: np.ndarray
    grading: tuple[np.ndarray, np.ndarray] | None
    d0: float | None
    dimension: int
    intervals: dict
    curves: list[dict] = field(default_factory=list)
    settings: dict = field(default_factory=dict)

    @property
    def separated(self) -> bool:
        """True when a single (m, a) of the grid fits within the noise: the data tell it apart
        from every other one."""
        return int(self.table["consistent"].sum()) == 1

    @property
    def consistent(self):
        """The rows of `table` within the noise at `level` (best first)."""
        return self.table[self.table["consistent"]].sort_values("chi2")

    def interval(self, name: str) -> tuple[float, float]:
        """``(low, high)``: the range of `name` (``"m"``, ``"a"``, ``"sigma0"``, ``"k"``,
        ``"e0"``) over the fits within ``Δχ² = χ²_1(level)`` of the best: grid values of m and
        a, and for σ0, K and e0 every σ0 of the scans (with its best K and e0)."""
        if name not in self.intervals:
            raise ValueError(
                f"name must be one of {', '.join(repr(k) for k in self.intervals)}, got {name!r}"
            )
        lo, hi = self.intervals[name]
        return float(lo), float(hi)

    def report(self) -> str:
        """A few lines: the best fit, the intervals, and whether the data separate m and a."""
        pct = f"{100 * self.level:g} %"
        lines = [
            f"best: m = {self.m:g}, a = {self.a:g}, σ0 = {self.sigma0:.4g}, K = {self.k:.4g}, "
            f"e0 = {self.e0:.4f}",
            f"within the noise at {pct} (Δχ² ≤ {_delta_chi2(self.level):.2f}):",
        ]
        for name in ("m", "a", "sigma0", "k", "e0"):
            lo, hi = self.interval(name)
            lines.append(f"  {name}: {lo:.4g} .. {hi:.4g}")
        cells = ", ".join(f"({r.m:g}, {r.a:g})" for r in self.consistent.itertuples())
        if self.separated:
            lines.append(f"the data separate (m, a): only {cells} fits within the noise")
        else:
            lines.append(f"the data do not separate m and a: {cells} fit within the noise")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return (
            f"<fractalcrush.Calibration: m = {self.m:g}, a = {self.a:g}, sigma0 = "
            f"{self.sigma0:.4g}, k = {self.k:.4g}, e0 = {self.e0:.4f}, "
            f"{'separated' if self.separated else 'not separated'}>"
        )

    # -- the model at the best fit ------------------------------------------------------------
    def predict(self, stress, *, seeds: bool = False) -> np.ndarray:
        """Void ratio of the best fit at `stress` (the data's unit), eq. (10) with the best K
        and e0 on the seed-mean work term; ``seeds=True``: one row per seed. NaN beyond the
        stress every seed's run reached."""
        s = np.asarray(stress, dtype=float)
        if not np.all(np.isfinite(s) & (s > 0)):
            raise ValueError("stress must be finite and > 0")
        x = np.ravel(s) / self.sigma0
        kappa = self.k / self.sigma0
        each = []
        for c in self.curves:
            run = _Run(np.asarray(c["x"]), np.asarray(c["work"]), np.zeros((1, 1)))
            e = self.e0 - kappa * run.work_at(x)
            e[x > run.x[-1]] = np.nan
            each.append(e)
        out = np.array(each)
        if seeds:
            return out.reshape((len(each),) + s.shape)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # NaN beyond the runs
            return np.mean(out, axis=0).reshape(s.shape)

    def predict_grading(self, sizes) -> np.ndarray:
        """Percent finer by mass at `sizes` (the unit of `d0`; unit d0 = 1 without `d0`) at the
        last measured stress, one row per seed."""
        d = np.asarray(sizes, dtype=float).ravel() / (self.d0 or 1.0)
        if not np.all(np.isfinite(d) & (d > 0)):
            raise ValueError("sizes must be finite and > 0")
        return np.array(
            [_percent_finer(np.asarray(c["final_mass"]), d, self.dimension) for c in self.curves]
        )

    def plot(self, **kwargs):
        """The data beside the model's band over seeds, e–log σ and the grading, and the misfit
        map over (m, a): a matplotlib Figure (`fractalcrush.plot.figure_calibration`,
        which takes the same keywords)."""
        from .plot.calibration import figure_calibration

        return figure_calibration(self, **kwargs)

    # -- keeping ------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """Everything as plain JSON-able values (what `save` writes)."""
        return {
            "format": _FORMAT,
            "version": _VERSION,
            "best": {"m": self.m, "a": self.a, "sigma0": self.sigma0, "k": self.k, "e0": self.e0},
            "intervals": {k: list(v) for k, v in self.intervals.items()},
            "separated": self.separated,
            "level": self.level,
            "noise": list(self.noise),
            "grading_weight": self.grading_weight,
            "data": {
                "stress": self.stress.tolist(),
                "void_ratio": self.void_ratio.tolist(),
                "grading": None
                if self.grading is None
                else [self.grading[0].tolist(), self.grading[1].tolist()],
                "d0": self.d0,
            },
            "dimension": self.dimension,
            "grid": json.loads(self.table.to_json(orient="records")),
            "curves": [{k: np.asarray(v).tolist() for k, v in c.items()} for c in self.curves],
            "settings": self.settings,
        }

    def save(self, path: str | os.PathLike) -> None:
        """Write the calibration as JSON (``calibration.json`` of ``fractalcrush calibrate``)."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=1, allow_nan=True) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike) -> Calibration:
        """Read a calibration written by `save`; a file that is not one is a ValueError."""
        import pandas as pd

        try:
            d = json.loads(Path(path).read_text())
        except json.JSONDecodeError as err:
            raise ValueError(f"{path} is not JSON: {err}") from None
        if not isinstance(d, dict) or d.get("format") != _FORMAT:
            raise ValueError(f"{path} is not a calibration written by Calibration.save")
        if int(d.get("version", 0)) > _VERSION:
            raise ValueError(
                f"{path} is a calibration of format version {d['version']}; this fractalcrush "
                f"reads up to {_VERSION} (upgrade it)"
            )
        data = d["data"]
        grading = data["grading"]
        return cls(
            table=pd.DataFrame.from_records(d["grid"]),
            level=float(d["level"]),
            noise=(float(d["noise"][0]), float(d["noise"][1])),
            grading_weight=float(d["grading_weight"]),
            stress=np.asarray(data["stress"], dtype=float),
            void_ratio=np.asarray(data["void_ratio"], dtype=float),
            grading=None
            if grading is None
            else (np.asarray(grading[0], dtype=float), np.asarray(grading[1], dtype=float)),
            d0=data["d0"],
            dimension=int(d["dimension"]),
            intervals={k: tuple(v) for k, v in d["intervals"].items()},
            curves=[{k: np.asarray(v) for k, v in c.items()} for c in d["curves"]],
            settings=d.get("settings", {}),
            **{k: float(v) for k, v in d["best"].items()},
        )


# -- the calibration --------------------------------------------------------------------------
def _estimate_noise(cells: list[_Cell]) -> tuple[float, float]:
    """The data's residual noise, one value for the curve and one for the grading: at the
    grid's best fit of the curve alone (least squares), ``s_e² = SSE / (n − 3)`` (σ0, K and e0
    fitted), but at least the seed spread there, ``mean_j var_seeds(e_j) (1 + 1/n_seeds)``
    (a realization of the model strays from the seed mean that much, and the mean is uncertain
    by a further 1/n_seeds of it); likewise ``s_P`` at the best fit of the grading alone
    (``n − 1``: σ0 fitted). Each at least `MIN_NOISE`."""
    best_curve = best_grading = None
    for c in cells:
        c.noise = (1.0, 1.0)
        c.use_curve, c.use_grading = True, False
        fit = c.fit()[0]
        if best_curve is None or fit["sse_curve"] < best_curve["sse_curve"]:
            best_curve = fit
        if c.grading is not None:
            c.use_curve, c.use_grading = False, True
            fit = c.fit()[0]
            if best_grading is None or fit["sse_grading"] < best_grading["sse_grading"]:
                best_grading = fit
    n = len(cells[0].e)
    s_e = _noise_for(best_curve["sse_curve"], best_curve["var_curve"], n - 3, MIN_NOISE[0])
    s_p = MIN_NOISE[1]
    if best_grading is not None:
        n_p = len(best_grading["resid_grading"])
        s_p = _noise_for(
            best_grading["sse_grading"], best_grading["var_grading"], n_p - 1, MIN_NOISE[1]
        )
    return s_e, s_p


def _noise_for(sse: float, var: np.ndarray, dof: int, floor: float) -> float:
    """``max(sqrt(sse / dof), sqrt(mean(var)), floor)``."""
    return max(math.sqrt(sse / max(dof, 1)), math.sqrt(float(np.mean(var))), floor)


def _scene(scene: dict) -> dict:
    own = [k for k in _OWN if k in scene]
    if own:
        raise ValueError(
            f"{', '.join(own)} cannot be given to calibrate: m and a are its grid (m=, a=), the "
            "seeds its seeds=, and σ0 is fitted (the runs use σ0 = 1)"
        )
    if not any(k in scene for k in ("until_triangles", "until_stress", "increments")):
        scene = {**scene, "until_triangles": DEFAULT_TRIANGLES}
    return scene


def calibrate(
    stress,
    void_ratio,
    *,
    grading=None,
    d0: float | None = None,
    m: Iterable[float] = DEFAULT_M,
    a: Iterable[float] = DEFAULT_A,
    seeds: Iterable[int] = range(4),
    executor=None,
    workers: int | None = None,
    out: str | os.PathLike | None = None,
    level: float = 0.95,
    noise: tuple[float, float] | None = None,
    use: str = "both",
    progress: bool | None = None,
    **scene,
) -> Calibration:
    """Fit m, a, σ0, K and e0 of the model to a measured compression.

    Parameters
    ----------
    stress, void_ratio : sequences of float
        The measured points (at least `MIN_POINTS`): stress σ in any unit (> 0), void ratio e.
    grading : (sizes, percent_finer), optional
        The grading by mass at the last (largest) measured stress: sizes in the unit of `d0`,
        percentages finer in [0, 100].
    d0 : float
        The initial grain size (the model's ``d0``), in the unit of the grading's sizes; needed
        with a grading.
    m, a : lists of float
        The grid of the Weibull modulus and of the size exponent of eq. (1)
        (default `DEFAULT_M` × `DEFAULT_A`, 25 points).
    seeds : iterable of int
        The seeds of every (m, a); the model's band and the seed spread come from them.
    executor, workers, out, progress
        As `fractalcrush.sweep`: a process pool of `workers` (default: every core), any
        `concurrent.futures.Executor` or a Dask client; ``out=DIR`` keeps the runs in a sweep
        store (resumable: a second call runs only what is missing).
    level : float
        Confidence level of the intervals, in (0, 1).
    noise : (float, float), optional
        The data's residual noise, void ratio and percentage points finer. Default: estimated
        from the grid's best fit of the curve alone (``SSE / (n − 3)``) and of the grading
        alone (``SSE / (n − 1)``), each at least the seed spread there (``mean var_seeds ·
        (1 + 1/n_seeds)``) and `MIN_NOISE`.
    use : {"both", "curve", "grading"}
        Which data the misfit counts (with "grading" the curve still fits K and e0).
    **scene
        What `Sample` and `Sample.compress` take (grid, boundary, sampler, until_triangles…),
        but m, a, seed and sigma0. Without a stopping rule each run goes to
        `DEFAULT_TRIANGLES` triangles.

    Returns
    -------
    Calibration

    Raises
    ------
    ValueError, TypeError
        Bad data or arguments (named, with the allowed range), before any run.
    RuntimeError
        A run failed (its error is named).
    """
    s, e = _points(stress, void_ratio)
    g = _grading(grading, d0)
    m_values, a_values = _grid_values("m", m), _grid_values("a", a)
    seeds = [int(v) for v in seeds]
    if not seeds:
        raise ValueError("seeds must hold at least one seed")
    if isinstance(level, bool) or not (isinstance(level, (int, float)) and 0 < level < 1):
        raise ValueError(f"level must be a number in (0, 1), got {level!r}")
    if use not in ("both", "curve", "grading"):
        raise ValueError(f"use must be 'both', 'curve' or 'grading', got {use!r}")
    if use == "grading" and g is None:
        raise ValueError("use='grading' needs a grading")
    if noise is not None:
        try:
            noise = (float(noise[0]), float(noise[1]))
        except (TypeError, ValueError, IndexError):
            raise TypeError(f"noise must be (void ratio, percent), got {noise!r}") from None
        if not all(math.isfinite(v) and v > 0 for v in noise):
            raise ValueError(f"noise must be two finite numbers > 0, got {noise!r}")
    scene = _scene(scene)
    _scipy_optimize()  # a missing extra is said before any run

    from .sample import Sample
    from .sweep import read_sweep, sweep

    # The scene's sample, unrun: its dimension and explicit voids fix eq. (10)'s start and K.
    sample_args = set(inspect.signature(Sample.__init__).parameters) - {"self"}
    reference = Sample(**{k: v for k, v in scene.items() if k in sample_args})
    dimension = reference.dimension
    e_start = DEFAULT_E0 + reference.void_area / (1.0 - reference.void_area)

    cells = [(mm, aa) for mm in m_values for aa in a_values]
    parameters = [{"m": mm, "a": aa} for mm, aa in cells]
    with contextlib.ExitStack() as stack:
        # The sweep keeps its curves in a store: the caller's (resumable) or a passing one.
        store = out
        if store is None:
            store = stack.enter_context(tempfile.TemporaryDirectory(prefix="fractalcrush-cal-"))
        sweep(
            parameters,
            seeds,
            executor=executor,
            workers=workers,
            out=store,
            curves=True,
            progress=progress,
            **scene,
        )
        runs, curves = read_sweep(store, curves=True)
    per_cell = _runs_from_curves(curves, runs, cells, seeds, e_start, default_k(dimension))
    return _fit(s, e, g, d0, cells, per_cell, dimension, level, noise, use, scene, seeds)


def _fit(s, e, g, d0, cells, per_cell, dimension, level, noise, use, scene, seeds) -> Calibration:
    """The fits of every (m, a) on the runs' curves, and the result (no simulation)."""
    import pandas as pd

    fits = [_Cell(per_cell[p], s, e, g, dimension, noise or (1.0, 1.0)) for p in range(len(cells))]
    if noise is None:
        noise = _estimate_noise(fits)
    for c in fits:
        c.noise = noise
        c.use_curve = use in ("both", "curve")
        c.use_grading = use in ("both", "grading") and g is not None
    results = [c.fit() for c in fits]
    chi2 = np.array([best["chi2"] for best, _ in results])
    j = int(np.argmin(chi2))
    threshold = _delta_chi2(level)
    rows = []
    for (mm, aa), (best, _) in zip(cells, results, strict=True):
        rows.append(
            {
                "m": mm,
                "a": aa,
                "sigma0": best["sigma0"],
                "k": best["kappa"] * best["sigma0"],
                "e0": best["e0"],
                "chi2": best["chi2"],
                "chi2_curve": best["chi2_curve"],
                "chi2_grading": best["chi2_grading"],
                "rms_curve": math.sqrt(best["sse_curve"] / len(e)),
                "rms_grading": math.sqrt(best["sse_grading"] / len(g[0])) if g else math.nan,
                "delta_chi2": best["chi2"] - chi2[j],
                "consistent": bool(best["chi2"] - chi2[j] <= threshold),
                "at_lowest_sigma0": best["at_lowest_sigma0"],
            }
        )
    table = pd.DataFrame(rows)
    intervals = {}
    ok = table[table["consistent"]]
    intervals["m"] = (ok["m"].min(), ok["m"].max())
    intervals["a"] = (ok["a"].min(), ok["a"].max())
    within = [
        p
        for (_, scan), keep in zip(results, table["consistent"], strict=True)
        if keep
        for p in scan
        if p["chi2"] - chi2[j] <= threshold
    ] + [results[j][0]]
    lows: dict[str, list[float]] = {"sigma0": [], "k": [], "e0": []}
    highs: dict[str, list[float]] = {"sigma0": [], "k": [], "e0": []}
    for p in within:
        left = threshold - (p["chi2"] - chi2[j])  # the Δχ² that e0 and K may still take
        half_e0 = math.sqrt(left * p["spread_e0"])
        half_k = math.sqrt(left * p["spread_kappa"]) * p["sigma0"]
        k = p["kappa"] * p["sigma0"]
        lows["sigma0"].append(p["sigma0"])
        highs["sigma0"].append(p["sigma0"])
        lows["k"].append(max(k - half_k, 0.0))
        highs["k"].append(k + half_k)
        lows["e0"].append(p["e0"] - half_e0)
        highs["e0"].append(p["e0"] + half_e0)
    for name in lows:
        intervals[name] = (min(lows[name]), max(highs[name]))
    best = results[j][0]
    sigma0 = best["sigma0"]
    curves = []
    if g is not None:
        x_last = s[-1] / sigma0
    for r in per_cell[j]:
        c = {"x": r.x, "work": r.work}
        if g is not None:
            t = np.interp(math.log(x_last), np.log(r.x), np.arange(len(r.x)))
            i = int(math.floor(t))
            k2 = min(i + 1, len(r.x) - 1)
            c["final_mass"] = r.mass[i] + (t - i) * (r.mass[k2] - r.mass[i])
        else:
            c["final_mass"] = r.mass[-1]
        curves.append(c)
    cal = Calibration(
        m=cells[j][0],
        a=cells[j][1],
        sigma0=sigma0,
        k=best["kappa"] * sigma0,
        e0=best["e0"],
        table=table,
        level=float(level),
        noise=noise,
        grading_weight=(noise[0] / noise[1]) ** 2 if g is not None and use != "curve" else 0.0,
        stress=s,
        void_ratio=e,
        grading=None if g is None else (g[0] * float(d0), g[1]),
        d0=None if d0 is None else float(d0),
        dimension=dimension,
        intervals=intervals,
        curves=curves,
        settings={"scene": scene, "seeds": list(seeds), "use": use},
    )
    _warn_limits(cal, table.iloc[j])
    return cal


def _warn_limits(cal: Calibration, row) -> None:
    if row["at_lowest_sigma0"]:
        warnings.warn(
            CalibrationWarning(
                f"the best fit of (m, a) = ({cal.m:g}, {cal.a:g}) sits at the lowest σ0 the "
                f"runs reach ({cal.sigma0:.4g}): the data's last stress {cal.stress[-1]:.4g} "
                "is where the runs end; run them further (a larger until_triangles)"
            ),
            stacklevel=4,
        )
    edges = []
    for name in ("m", "a"):
        values = sorted(cal.table[name].unique())
        if len(values) > 1 and getattr(cal, name) in (values[0], values[-1]):
            edges.append(f"{name} = {getattr(cal, name):g}")
    if edges:
        warnings.warn(
            CalibrationWarning(
                f"the best fit sits on the edge of the grid ({', '.join(edges)}): the truth may "
                "lie beyond it; widen the grid"
            ),
            stacklevel=4,
        )
