"""fractalcrush.sweep: runs equal to runs made one by one, every executor agreeing, the store's
resume and refusal rules, failures as rows, summaries and the command line."""

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from concurrent.futures import Executor, Future

import mpmath
import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import fractalcrush as fc
from fractalcrush import Sample, SweepDefinitionError, read_sweep, summarize_sweep, sweep
from fractalcrush.cli import main
from fractalcrush.sweep import QUANTITIES, t_quantile

PARAMS = {"a": [0.0, 4.0], "strength": ["paper", "quenched"]}
SEEDS = [0, 1, 2]
FIXED = {"until_triangles": 3000}


class CountingExecutor(Executor):
    """Runs each task at once in this process and remembers which (point, seed) it was given."""

    def __init__(self):
        self.runs = []

    def submit(self, fn, *args, **kwargs):
        task = args[0]
        self.runs.append((task[1], task[2]))
        f = Future()
        f.set_result(fn(*args, **kwargs))
        return f


def _same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    """Equal to the bit, but for the wall time of each run."""
    pd.testing.assert_frame_equal(
        a.drop(columns="wall_time_s").reset_index(drop=True),
        b.drop(columns="wall_time_s").reset_index(drop=True),
        check_exact=True,
    )


@pytest.fixture(scope="module")
def serial():
    return sweep(PARAMS, SEEDS, workers=1, **FIXED)


def test_small_sweep_equals_runs_made_one_by_one(serial):
    assert len(serial) == 2 * 2 * len(SEEDS)
    assert list(serial[["a", "strength", "seed"]].itertuples(index=False, name=None)) == [
        (a, st, s) for a in PARAMS["a"] for st in PARAMS["strength"] for s in SEEDS
    ]
    assert (serial["until_triangles"] == 3000).all()
    for row in serial.itertuples():
        h = Sample(a=row.a, strength=row.strength, seed=row.seed).compress(until_triangles=3000)
        fit = h.fractal_dimension()
        assert row.n_triangles == h.n_triangles[-1]
        assert row.stress == h.stress[-1]
        assert row.increments == len(h)
        assert row.passes == h.passes.sum()
        assert row.fit_slope == fit.dimension and row.fit_r2 == fit.r2
        assert (row.is_fractal, row.fit_reason) == (fit.is_fractal, fit.reason)
        if fit.is_fractal:
            assert row.fractal_dimension == fit.dimension
        else:  # no number where there is no fractal dimension (issue 12)
            assert math.isnan(row.fractal_dimension)
        assert row.fit_points == fit.points
        assert row.uniformity_coefficient == h.uniformity_coefficient()[-1]
        assert row.void_ratio == h.void_ratio()[-1]
        assert row.intact_initial == h.counts(-1)[0]
        assert row.stopped_by == h.stopped_by == "until_triangles"
        assert pd.isna(row.error) and row.wall_time_s > 0
    # a = 0 leaves no initial triangle and no fractal range; a = 4 keeps some and has one
    assert (serial.loc[serial.a == 0, "intact_initial"] == 0).all()
    assert not serial.loc[serial.a == 0, "is_fractal"].any()
    assert serial.loc[serial.a == 4, "is_fractal"].all()


def test_pool_dask_and_serial_agree(serial, tmp_path):
    from distributed import Client, LocalCluster

    _same(serial, sweep(PARAMS, SEEDS, workers=2, **FIXED))
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        _same(serial, sweep(PARAMS, SEEDS, executor=client, **FIXED))
        # the command line on the same cluster, by its scheduler's address
        study = tmp_path / "study.toml"
        study.write_text(
            "seeds = [0, 1, 2]\nuntil_triangles = 3000\n[parameters]\na = [0.0, 4.0]\n"
            'strength = ["paper", "quenched"]\n'
        )
        out = tmp_path / "out"
        argv = ["sweep", str(study), "--out", str(out), "--quiet", "--no-figure"]
        assert main([*argv, "--scheduler", cluster.scheduler_address]) == 0
        _same(serial, read_sweep(out))
    # a list of dicts runs exactly those points, in that order
    points = [{"a": 4.0, "strength": "quenched"}, {"a": 0.0, "strength": "paper"}]
    picked = sweep(points, SEEDS, executor=CountingExecutor(), **FIXED)
    _same(
        picked.drop(columns="point"),
        pd.concat([serial.iloc[9:12], serial.iloc[0:3]]).drop(columns="point"),
    )


def test_resume_runs_only_what_is_missing(tmp_path, serial):
    out = tmp_path / "store"
    ex = CountingExecutor()
    first = sweep(PARAMS, SEEDS, executor=ex, out=out, **FIXED)
    assert len(ex.runs) == 12
    _same(serial, first)
    _same(first, read_sweep(out))
    # complete: nothing is run again
    again = CountingExecutor()
    pd.testing.assert_frame_equal(sweep(PARAMS, SEEDS, executor=again, out=out, **FIXED), first)
    assert again.runs == []
    # lose three runs (as a kill would) and leave a half-written batch behind
    files = list((out / "runs").glob("*.parquet"))
    assert len(files) == 1
    table = pq.read_table(files[0])
    lost = [(1, 2), (2, 0), (3, 1)]
    keep = [
        (p, s) not in lost
        for p, s in zip(table["point"].to_pylist(), table["seed"].to_pylist(), strict=False)
    ]
    # (with its metadata, the sweep's identity and the new row count, as the store writes a
    # batch: a batch without them is damaged, and all its runs would run again; see
    # test_sweep_store.py)
    kept = table.filter(keep)
    rows = {b"fractalcrush.rows": str(kept.num_rows).encode()}
    pq.write_table(kept.replace_schema_metadata({**kept.schema.metadata, **rows}), files[0])
    (out / "runs" / ".00000000000000000000-dead.parquet.tmp").write_bytes(b"PAR1 half")
    resumed = CountingExecutor()
    _same(serial, sweep(PARAMS, SEEDS, executor=resumed, out=out, **FIXED))
    assert sorted(resumed.runs) == lost
    assert not list((out / "runs").glob(".*.tmp"))


def test_a_different_definition_is_refused(tmp_path):
    out = tmp_path / "store"
    sweep({"a": [4.0]}, [0, 1], workers=1, out=out, until_triangles=500)
    before = sorted(p.name for p in (out / "runs").iterdir())
    for params, seeds, fixed in [
        ({"a": [4.0]}, [0, 1, 2], {"until_triangles": 500}),
        ({"a": [4.0]}, [0, 1], {"until_triangles": 600}),
        ({"a": [4.0, 0.0]}, [0, 1], {"until_triangles": 500}),
        ({"m": [5.0]}, [0, 1], {"until_triangles": 500}),
    ]:
        with pytest.raises(SweepDefinitionError, match="another sweep"):
            sweep(params, seeds, workers=1, out=out, **fixed)
    assert sorted(p.name for p in (out / "runs").iterdir()) == before
    assert issubclass(SweepDefinitionError, ValueError)


def test_killed_sweep_resumes_with_the_same_table(tmp_path):
    """SIGKILL a sweep once some batches are stored; the restart runs exactly the runs not
    stored and ends with the table of an uninterrupted sweep."""
    out = tmp_path / "store"
    params, seeds, fixed = {"a": [2.0, 4.0]}, list(range(12)), {"until_triangles": 100_000}
    code = textwrap.dedent(
        f"""
        import fractalcrush
        fractalcrush.sweep({params!r}, {seeds!r}, workers=1, out={str(out)!r}, **{fixed!r})
        """
    )
    child = subprocess.Popen([sys.executable, "-c", code])
    try:
        deadline = time.monotonic() + 300  # a guard against a hang, not a timing test
        while len(list((out / "runs").glob("*.parquet"))) < 3:
            assert child.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.005)
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait()
    assert child.returncode == -signal.SIGKILL
    stored = read_sweep(out)
    assert 3 <= len(stored) < 24
    ex = CountingExecutor()
    resumed = sweep(params, seeds, executor=ex, out=out, **fixed)
    done = set(zip(stored["point"], stored["seed"], strict=False))
    assert sorted(ex.runs) == sorted({(p, s) for p in (0, 1) for s in seeds} - done)
    _same(resumed, sweep(params, seeds, workers=1, **fixed))


def test_failing_points_are_rows():
    runs = sweep(
        {"m": [5.0, 1000.0, -1.0]}, [0, 1], workers=1, until_triangles=2000, max_triangles=3000
    )
    ok, capped, bad = (runs[runs.m == m] for m in (5.0, 1000.0, -1.0))
    assert (ok["stopped_by"] == "until_triangles").all() and ok["error"].isna().all()
    # m = 1000: the first increments break nearly everything, and the next pass would go
    # past the memory cap; the sample stops intact, below it
    assert (capped["stopped_by"] == "max_triangles").all()
    assert (capped["n_triangles"] < 3000).all()
    assert capped["warnings"].str.contains("CapacityWarning").all()
    assert (bad["stopped_by"] == "error").all()
    assert bad["error"].str.startswith("ValueError: m must be").all()
    assert bad["n_triangles"].isna().all() and bad["fractal_dimension"].isna().all()
    summary = summarize_sweep(runs)
    assert list(summary["n_failed"]) == [0, 0, 2]
    assert math.isnan(summary["fractal_dimension_mean"].iloc[2])


def test_arguments_are_checked_before_anything_runs(tmp_path):
    with pytest.raises(ValueError, match="neither a Sample nor"):
        sweep({"alpha": [1.0]}, [0], until_triangles=100)
    with pytest.raises(ValueError, match="seeds"):
        sweep({"seed": [1]}, [0], until_triangles=100)
    with pytest.raises(ValueError, match="stopping rule"):
        sweep({"a": [1.0]}, [0])
    with pytest.raises(ValueError, match="not allowed"):
        sweep({"callback": [None]}, [0], until_triangles=100)
    with pytest.raises(ValueError, match="both swept and fixed"):
        sweep({"a": [1.0]}, [0], a=2.0, until_triangles=100)
    with pytest.raises(ValueError, match="repeat"):
        sweep({"a": [1.0]}, [0, 0], until_triangles=100)
    with pytest.raises(ValueError, match="needs out"):
        sweep({"a": [1.0]}, [0], until_triangles=100, curves=True)
    with pytest.raises(TypeError, match="list of values"):
        sweep({"a": 1.0}, [0], until_triangles=100)
    assert not list(tmp_path.iterdir())


def test_curves_in_long_format(tmp_path):
    out = tmp_path / "store"
    runs = sweep(
        {"grid": [[3, 3], [2, 5]], "increments": [40]}, [4, 5], workers=1, out=out, curves=True
    )
    assert list(runs["grid"]) == ["3x3", "3x3", "2x5", "2x5"]
    assert (runs["increments_arg"] == 40).all() and (runs["increments"] == 40).all()
    again, curves = read_sweep(out, curves=True)
    pd.testing.assert_frame_equal(runs, again)
    assert len(curves) == runs["increments"].sum()
    for row in runs.itertuples():
        c = curves[(curves.point == row.point) & (curves.seed == row.seed)]
        h = Sample(grid=(3, 3) if row.grid == "3x3" else (2, 5), seed=row.seed).compress(
            increments=40
        )
        np.testing.assert_array_equal(c["increment"], np.arange(1, 41))
        np.testing.assert_array_equal(c["stress"], h.stress)
        np.testing.assert_array_equal(c["n_triangles"], h.n_triangles)
        np.testing.assert_array_equal(c["void_ratio"], h.void_ratio())
        np.testing.assert_array_equal(c["uniformity_coefficient"], h.uniformity_coefficient())


@pytest.mark.parametrize("nu", [1, 2, 3, 4, 9, 19, 30])
def test_t_quantile_against_mpmath(nu):
    def two_sided(t):
        return 1 - mpmath.betainc(nu / 2, 0.5, 0, nu / (nu + t * t), regularized=True)

    for p in (0.5, 0.9, 0.95, 0.99):
        with mpmath.workdps(50):
            lo, hi = mpmath.mpf(0), mpmath.mpf(1000)
            for _ in range(80):  # bisection on the 50-digit CDF, to 1e-21
                mid = (lo + hi) / 2
                lo, hi = (mid, hi) if two_sided(mid) < p else (lo, mid)
            exact = (lo + hi) / 2
        assert t_quantile(p, nu) == pytest.approx(float(exact), rel=1e-10)


def test_summary_mean_and_interval():
    runs = sweep({"a": [4.0]}, range(5), workers=1, until_triangles=1000)
    s = summarize_sweep(runs)
    d = runs["fractal_dimension"].to_numpy(float)
    half = 2.7764451051977987 * d.std(ddof=1) / math.sqrt(5)  # t(0.975, 4)
    assert list(s["a"]) == [4.0] and s["n_runs"].iloc[0] == 5
    assert s["fractal_dimension_mean"].iloc[0] == pytest.approx(d.mean(), rel=1e-12)
    assert s["fractal_dimension_lo"].iloc[0] == pytest.approx(d.mean() - half, rel=1e-9)
    assert s["fractal_dimension_hi"].iloc[0] == pytest.approx(d.mean() + half, rel=1e-9)


def test_cli_sweep(tmp_path):
    study = tmp_path / "study.toml"
    study.write_text(
        "seeds = 3\nuntil_triangles = 1500\n\n[parameters]\na = [0.0, 4.0]\nm = [2.0, 5.0]\n"
    )
    out = tmp_path / "out"
    assert main(["sweep", str(study), "--workers", "1", "--out", str(out), "--quiet"]) == 0
    runs = read_sweep(out)
    assert len(runs) == 12 and sorted(set(runs["seed"])) == [0, 1, 2]
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary[["a", "m"]].itertuples(index=False, name=None)) == [
        (0.0, 2.0),
        (0.0, 5.0),
        (4.0, 2.0),
        (4.0, 5.0),
    ]
    for q in ("fractal_dimension", "uniformity_coefficient", "stress", "void_ratio"):
        s = summary[np.isfinite(summary[f"{q}_mean"])]
        assert (s[f"{q}_lo"] <= s[f"{q}_mean"]).all() and (s[f"{q}_mean"] <= s[f"{q}_hi"]).all()
    # a = 0 has no fractal range: no D, and the runs say why; a = 4 has one in every seed
    assert summary["fractal_dimension_mean"][summary.a == 0].isna().all()
    assert (summary["is_fractal"][summary.a == 4] == 1).all()
    assert runs["fit_reason"][runs.a == 0].str.contains("outside|below|populated").all()
    assert (out / "figure_sweep.png").stat().st_size > 10_000
    # the same study again runs nothing; another one into the folder is refused
    assert main(["sweep", str(study), "--workers", "1", "--out", str(out), "--quiet"]) == 0
    study.write_text("seeds = [0]\nuntil_triangles = 1500\n[parameters]\na = [1.0]\n")
    assert main(["sweep", str(study), "--out", str(out), "--quiet"]) == 2
    assert fc.sweep is sweep


BENCHES = os.path.join(os.path.dirname(__file__), "..", "benches")


def test_studies_quick_writes_its_page_elsewhere_than_docs(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            os.path.join(BENCHES, "studies.py"),
            "--quick",
            "--out",
            str(tmp_path / "out"),
            "--store",
            str(tmp_path / "store"),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    md = (tmp_path / "out" / "studies.md").read_text()
    for heading in ("## What holds of the paper's discussion", "## Where the fit has no fractal"):
        assert heading in md
    assert "**The effect of m.**" in md and "studies.png" in md
    summary = pd.read_csv(tmp_path / "out" / "studies_summary.csv")
    assert len(summary) == 7 * 3 * 2 and (summary["n_runs"] == 3).all()
    assert (tmp_path / "out" / "studies.png").stat().st_size > 10_000
    assert len(read_sweep(tmp_path / "store")) == 7 * 3 * 2 * 3
    docs = os.path.join(BENCHES, "..", "docs")
    r = subprocess.run(
        [sys.executable, os.path.join(BENCHES, "studies.py"), "--quick", "--out", docs],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "elsewhere" in r.stderr


def test_sweep_bench_small_runs_and_reports(tmp_path):
    out = tmp_path / "bench.json"
    r = subprocess.run(
        [
            sys.executable,
            os.path.join(BENCHES, "sweep.py"),
            "--runs",
            "40",
            "--until-triangles",
            "50000",
            "--json",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    assert res["pool"]["same"] and res["dask"]["same"]
    k = res["kill"]
    assert k["same_table"]
    assert 20 <= k["stored_at_kill"] < 40
    # the restart ran what was not stored, and of what had been started only what was in flight
    assert k["rerun"] == 40 - k["stored_at_kill"]
    assert k["rerun_that_had_started"] == k["in_flight_at_kill"] <= 4
    for key in ("throughput_ratio", "overhead_serial", "overhead_pool", "dask_over_pool"):
        assert math.isfinite(res[key])
    assert "| throughput, workers=2 / workers=1 |" in r.stdout


def test_a_material_map_beside_a_number_is_swept_as_json_text():
    """A per-square map of m (a mélange) and a plain m in one sweep: the column is text, each
    cell the JSON of the value given, and each run is the run of that value."""
    checker = (np.indices((5, 5)).sum(axis=0) % 2).astype(bool)
    melange = np.where(checker, 10.0, 5.0).tolist()
    runs = sweep({"m": [5.0, melange]}, seeds=[0], workers=1, until_triangles=1500)
    assert list(runs["m"]) == ["5.0", json.dumps(melange)]
    for value, row in zip([5.0, melange], runs.itertuples(), strict=True):
        h = Sample(m=np.asarray(value), seed=0).compress(until_triangles=1500)
        assert row.n_triangles == h.n_triangles[-1] and row.stress == h.stress[-1]


def test_the_interval_of_r2_stays_where_r2_can_be():
    """The issue: summary.csv reported fit_r2_hi = 1.0135. R² of each fit is at most 1, but
    mean + t·s/sqrt(n) over few seeds (t = 12.7 for two) is not; the interval is cut to the
    range the quantity takes: R² in [0, 1], U_c = d60/d10 >= 1."""
    runs = pd.DataFrame(
        {
            "point": [0, 0],
            "a": [4.0, 4.0],
            "seed": [0, 1],
            "stopped_by": ["max_triangles"] * 2,
            "is_fractal": [True, True],
            **{q: [1.0, 2.0] for q in QUANTITIES},
            "fit_r2": [0.999, 0.95],
            "uniformity_coefficient": [1.01, 3.0],
        }
    )
    s = summarize_sweep(runs, ["a"]).iloc[0]
    assert s["fit_r2_mean"] == pytest.approx(0.9745) and s["fit_r2_hi"] == 1.0
    assert 0.0 <= s["fit_r2_lo"] < s["fit_r2_mean"]
    assert s["uniformity_coefficient_lo"] == 1.0
    assert s["stress_lo"] < 1.0 < s["stress_hi"]  # (an unbounded quantity keeps its t interval)
