"""fractalcrush.calibrate: recovery of known parameters from synthetic data made by the model at
other seeds, the curve-alone degeneracy, the inner fits against brute force, the command line's
bad inputs and its agreement with the library."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pandas as pd
import pytest

from fractalcrush import Calibration, History, Sample, calibrate, sweep
from fractalcrush.calibrate import (
    CalibrationWarning,
    _Cell,
    _linear_fit,
    _percent_finer,
    _Run,
    _runs_from_curves,
)
from fractalcrush.cli import main
from fractalcrush.history import DEFAULT_E0, DEFAULT_K
from fractalcrush.sweep import read_sweep

#: The truth of the synthetic test, inside the grid below (the first one tried).
TRUTH = {"m": 5.0, "a": 2.0, "sigma0": 2000.0, "k": 0.8, "e0": 0.75}
GRID_M, GRID_A = [3.0, 5.0, 7.0], [1.0, 2.0, 3.0]
TRIANGLES = 60_000
D0 = 2.0  # mm, say: the grading's sizes are in this unit


def synthetic(m, a, sigma0, k, e0, *, seed=1000, n=15, noise_e=0.003, noise_p=1.0, rng=0):
    """15 points of an e–log σ curve made by the model at `seed` (not one of the calibration's
    seeds) with Gaussian noise `noise_e` on e, and its grading at the last point (12 sieves
    from d0 down by factors √2) with noise `noise_p` percentage points."""
    rng = np.random.default_rng(rng)
    h = Sample(m=m, a=a, seed=seed).compress(until_triangles=TRIANGLES)
    x = np.geomspace(h.stress[0] * 1.2, h.stress[-1] * 0.9, n)
    e_model = h.void_ratio(k=k / sigma0, e0=e0)
    i = np.searchsorted(h.stress, x, side="right") - 1  # the state at stress x
    e = np.where(i >= 0, e_model[np.maximum(i, 0)], e0) + rng.normal(0.0, noise_e, n)
    d, p = h.percent_smaller_by_mass(int(i[-1]))
    sizes = d[:12] / h.d0
    finer = np.interp(np.log(sizes), np.log(d[::-1] / h.d0), p[::-1])
    finer = np.clip(finer + rng.normal(0.0, noise_p, len(sizes)), 0.0, 100.0)
    return x * sigma0, e, (sizes * D0, finer)


@pytest.fixture(scope="module")
def data():
    return synthetic(**TRUTH)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """One sweep store for the module: every calibration on the same grid reads it."""
    return tmp_path_factory.mktemp("calibrate") / "runs"


@pytest.fixture(scope="module")
def both(data, store):
    s, e, g = data
    return calibrate(s, e, grading=g, d0=D0, m=GRID_M, a=GRID_A, workers=1, out=store)


# -- the "Done when" of issue 29 ---------------------------------------------------------------
def test_recovers_known_parameters_from_curve_and_grading(both):
    step = GRID_M[1] - GRID_M[0]
    assert abs(both.m - TRUTH["m"]) <= step
    assert abs(both.sigma0 / TRUTH["sigma0"] - 1) < 0.15
    assert abs(both.k / TRUTH["k"] - 1) < 0.25
    assert abs(both.e0 - TRUTH["e0"]) < 0.02
    lo, hi = both.interval("m")
    assert lo <= TRUTH["m"] <= hi
    lo, hi = both.interval("a")
    assert lo <= TRUTH["a"] <= hi
    assert both.interval("sigma0")[0] <= both.sigma0 <= both.interval("sigma0")[1]
    # the grading separates what the curve alone does not (next test)
    assert both.separated
    assert "the data separate (m, a)" in both.report()


def test_curve_alone_does_not_separate_m_and_a(data, store):
    s, e, _ = data
    with warnings.catch_warnings():
        # the best of the curve alone may sit on the grid's edge (m = 7): said, not an error
        warnings.simplefilter("ignore", CalibrationWarning)
        cal = calibrate(s, e, m=GRID_M, a=GRID_A, workers=1, out=store)
    assert not cal.separated
    lo, hi = cal.interval("m")
    assert lo <= TRUTH["m"] <= hi and lo < hi
    cells = {(r.m, r.a) for r in cal.consistent.itertuples()}
    assert (TRUTH["m"], TRUTH["a"]) in cells and len(cells) >= 2
    assert "do not separate m and a" in cal.report()
    assert cal.grading_weight == 0.0


def test_table_has_one_row_per_cell_and_the_best_is_its_minimum(both):
    t = both.table
    assert len(t) == len(GRID_M) * len(GRID_A)
    assert sorted(zip(t["m"], t["a"], strict=True)) == [(m, a) for m in GRID_M for a in GRID_A]
    best = t.loc[t["chi2"].idxmin()]
    assert (best["m"], best["a"]) == (both.m, both.a)
    np.testing.assert_allclose(
        [best["sigma0"], best["k"], best["e0"]], [both.sigma0, both.k, both.e0]
    )
    assert (t["delta_chi2"] >= 0).all() and t["delta_chi2"].min() == 0


def test_predict_follows_the_data_within_the_noise(both, data):
    s, e, g = data
    pred = both.predict(s)
    assert pred.shape == s.shape
    # the fit's residual: the data's noise (0.003) and the seed spread, not more
    assert np.sqrt(np.mean((pred - e) ** 2)) < 3 * both.noise[0]
    assert np.isnan(both.predict([both.stress[-1] * 100.0]))[0]  # beyond every run
    finer = both.predict_grading(g[0]).mean(axis=0)
    assert np.sqrt(np.mean((finer - g[1]) ** 2)) < 3 * both.noise[1]


def test_save_and_load_round_trip(both, tmp_path):
    path = tmp_path / "calibration.json"
    both.save(path)
    back = Calibration.load(path)
    for name in ("m", "a", "sigma0", "k", "e0", "level", "grading_weight", "separated"):
        assert getattr(back, name) == getattr(both, name), name
    for name in ("m", "a", "sigma0", "k", "e0"):
        assert back.interval(name) == both.interval(name)
    pd.testing.assert_frame_equal(back.table, both.table, check_dtype=False)
    np.testing.assert_array_equal(back.predict(both.stress), both.predict(both.stress))
    assert json.loads(path.read_text())["best"]["m"] == both.m
    (tmp_path / "other.json").write_text('{"format": "something else"}')
    with pytest.raises(ValueError, match="not a calibration"):
        Calibration.load(tmp_path / "other.json")


def test_plot_draws_three_panels(both):
    fig = both.plot()
    assert len(fig.axes) == 4  # three panels and the misfit map's colour bar
    assert fig.axes[0].get_xscale() == "log"


# -- the inner fits against brute force ---------------------------------------------------------
def test_linear_fit_is_the_least_squares_minimum():
    rng = np.random.default_rng(3)
    work = np.sort(rng.uniform(0, 800, 15))
    e = 0.72 - 4e-4 * work + rng.normal(0, 0.003, 15)
    e0, kappa = _linear_fit(e, work)
    grid_e0 = np.linspace(0.6, 0.8, 801)
    grid_k = np.linspace(2e-4, 6e-4, 801)
    sse = ((e[None, None, :] - grid_e0[:, None, None] + grid_k[None, :, None] * work) ** 2).sum(-1)
    i, j = np.unravel_index(np.argmin(sse), sse.shape)
    assert abs(e0 - grid_e0[i]) <= 2 * (grid_e0[1] - grid_e0[0])
    assert abs(kappa - grid_k[j]) <= 2 * (grid_k[1] - grid_k[0])
    assert np.sum((e - e0 + kappa * work) ** 2) <= sse.min() + 1e-15
    # K of eq. (10) cannot be negative: a rising curve gets κ = 0 and e0 its mean
    assert _linear_fit(work * 1e-4, work) == (pytest.approx(np.mean(work * 1e-4)), 0.0)


def _runs(m, a, seeds, triangles=20_000):
    """`_Run`s straight from each History (eq. (10)'s work term by its own formula)."""
    out = []
    for seed in seeds:
        h = Sample(m=m, a=a, seed=seed).compress(until_triangles=triangles)
        work = np.cumsum(h.splits @ h.new_surface / h.stress) / h.solid_volume
        mass = h.counts()[1:] * np.exp2(-h.size_orders)
        out.append(_Run(np.asarray(h.stress), work, mass / mass.sum(axis=1, keepdims=True)))
    return out


def test_sigma0_search_finds_the_brute_force_minimum():
    s, e, g = synthetic(5.0, 2.0, 2000.0, 0.8, 0.75, seed=7)
    cell = _Cell(_runs(5.0, 2.0, range(2)), s, e, (g[0] / D0, g[1]), 2, (0.01, 2.0))
    best, _ = cell.fit()
    lo, hi = cell.bounds
    brute = [cell.evaluate(float(v)) for v in np.linspace(lo, hi, 4000)]
    chi2 = np.array([b["chi2"] for b in brute])
    assert best["chi2"] <= chi2.min() * (1 + 1e-9)
    k = int(np.argmin(chi2))
    assert abs(math.log(best["sigma0"] / brute[k]["sigma0"])) < 0.02


def test_work_term_from_the_sweep_curves_is_eq_10_of_the_history(tmp_path):
    """The sweep keeps e at the default K; eq. (10) is linear in K, so W = (e0 − e) / K."""
    runs, curves = (
        sweep(
            {"m": [5.0], "a": [2.0]},
            seeds=[0],
            workers=1,
            until_triangles=5000,
            out=tmp_path,
            curves=True,
        ),
        None,
    )
    runs, curves = read_sweep(tmp_path, curves=True)
    got = _runs_from_curves(curves, runs, [(5.0, 2.0)], [0], DEFAULT_E0, DEFAULT_K)[0][0]
    want = _runs(5.0, 2.0, [0], triangles=5000)[0]
    np.testing.assert_array_equal(got.x, want.x)
    np.testing.assert_allclose(got.work, want.work, rtol=1e-9)
    np.testing.assert_allclose(got.mass, want.mass, rtol=0, atol=1e-15)


def test_percent_finer_is_the_historys_at_each_size_order():
    h: History = Sample(m=5.0, a=2.0, seed=3).compress(until_triangles=5000)
    d, p = h.percent_smaller_by_mass()
    mass = h.counts(-1) * np.exp2(-h.size_orders)
    np.testing.assert_allclose(_percent_finer(mass / mass.sum(), d / h.d0, 2), p)


# -- the library's bad input ----------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"stress": [1, 2, 3, 4]}, "too few"),
        ({"stress": [1, 2, -3, 4, 5]}, "stress must be finite and > 0"),
        ({"void_ratio": [0.7, np.nan, 0.6, 0.5, 0.4]}, "void_ratio must be finite"),
        ({"grading": ([1.0, 0.5], [100.0, 40.0])}, "d0"),
        ({"grading": ([1.0, 0.5], [100.0, 140.0]), "d0": 1.0}, r"\[0, 100\]"),
        ({"m": [-1.0]}, "m .the Weibull modulus. must be finite and > 0"),
        ({"level": 1.5}, r"level must be a number in \(0, 1\)"),
        ({"sigma0": 2.0}, "sigma0 cannot be given"),
        ({"use": "grading"}, "needs a grading"),
    ],
)
def test_bad_input_is_named_before_any_run(kwargs, match):
    args = {"stress": [1.0, 2.0, 3.0, 4.0, 5.0], "void_ratio": [0.7, 0.69, 0.67, 0.6, 0.5]}
    args.update(kwargs)
    stress, void_ratio = args.pop("stress"), args.pop("void_ratio")
    if len(void_ratio) != len(stress):
        void_ratio = void_ratio[: len(stress)]
    with pytest.raises(ValueError, match=match):
        calibrate(stress, void_ratio, **args)


# -- the command line ---------------------------------------------------------------------------
@pytest.fixture
def files(tmp_path, data):
    s, e, g = data
    pd.DataFrame({"stress": s, "void_ratio": e}).to_csv(tmp_path / "data.csv", index=False)
    pd.DataFrame({"size": g[0], "percent_finer": g[1]}).to_csv(
        tmp_path / "grading.csv", index=False
    )
    return tmp_path


def _write(path, text):
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(
    ("make", "extra", "match"),
    [
        (lambda d: str(d / "missing.csv"), [], "no such file"),
        (
            lambda d: _write(d / "x.csv", "stress,e\n1,0.7\n2,0.6\n"),
            [],
            "lacks the column void_ratio",
        ),
        (
            lambda d: _write(
                d / "x.csv",
                "stress,void_ratio\n"
                + "".join(f"{s},{0.7 - 0.01 * i}\n" for i, s in enumerate([1, 2, -3, 4, 5])),
            ),
            [],
            "stress must be finite and > 0",
        ),
        (
            lambda d: _write(d / "x.csv", "stress,void_ratio\n1,0.7\n2,\n3,0.6\n4,0.5\n5,0.4\n"),
            [],
            "not a finite number",
        ),
        (lambda d: _write(d / "x.csv", "stress,void_ratio\n1,0.7\n2,0.6\n3,0.5\n"), [], "too few"),
        (lambda d: str(d / "data.csv"), ["--grading", "GRADING"], "--grading needs --d0"),
        (lambda d: str(d / "data.csv"), ["--m", "3,five"], "--m must be comma-separated"),
        (lambda d: str(d / "data.csv"), ["--seeds", "0"], "--seeds must be >= 1"),
        (lambda d: str(d / "data.csv"), ["--executor", "threads"], "--executor must be"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2_before_anything(files, capsys, make, extra, match):
    path = make(files)
    extra = [str(files / "grading.csv") if v == "GRADING" else v for v in extra]
    out = files / "out"
    assert main(["calibrate", path, "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match in err, err
    assert not out.exists()


def test_cli_gives_the_librarys_result(files, both, capsys):
    out = files / "out"
    argv = [
        "calibrate",
        str(files / "data.csv"),
        "--grading",
        str(files / "grading.csv"),
        "--d0",
        str(D0),
        "--m",
        "3,5,7",
        "--a",
        "1,2,3",
        "--seeds",
        "4",
        "--executor",
        "serial",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(argv) == 0
    back = Calibration.load(out / "calibration.json")
    assert (back.m, back.a) == (both.m, both.a)
    # the CSV round trip of the data (shortest repr) leaves the same floats
    np.testing.assert_allclose(
        [back.sigma0, back.k, back.e0], [both.sigma0, both.k, both.e0], rtol=1e-9
    )
    assert back.interval("m") == both.interval("m")
    assert (out / "calibration.png").stat().st_size > 10_000
    assert len(pd.read_csv(out / "calibration.csv")) == 9
