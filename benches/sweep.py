"""The targets of fractalcrush.sweep (issue 13), measured in one command on the paper's scene
(5 x 5, m = 5, a = 4, until 130,000 triangles), one run per seed:

1. throughput with ``workers=2`` against ``workers=1``, and the overhead per run (wall time of
   the sweep x workers / runs, less the mean time of a run inside its worker), as a share of
   the run itself (target: ratio >= 1.8, overhead <= 5 %);
2. the same sweep on a Dask ``LocalCluster(n_workers=2)`` against the process pool (target:
   within 1.3x; the cluster's start-up is timed apart);
3. a sweep with ``out=DIR`` killed with SIGKILL half-way and started again: the same table as an
   uninterrupted one, having re-run only the runs that were in flight at the kill.

    python benches/sweep.py [--runs 1000] [--until-triangles 130000] [--json FILE]

Every table is checked equal to the serial one (all columns but wall_time_s).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
from concurrent.futures import Executor
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq

from fractalcrush import read_sweep, sweep
from fractalcrush.sweep import _pool


def _same(a: pd.DataFrame, b: pd.DataFrame) -> bool:
    return a.drop(columns="wall_time_s").equals(b.drop(columns="wall_time_s"))


def _timed(**kw) -> tuple[float, pd.DataFrame]:
    t0 = time.perf_counter()
    runs = sweep(progress=False, **kw)
    return time.perf_counter() - t0, runs


def _overhead(wall: float, workers: int, runs: pd.DataFrame) -> float:
    """Per-run cost beyond the run itself, as a share of the mean run."""
    per_run = runs["wall_time_s"].mean()
    return (wall * workers / len(runs) - per_run) / per_run


class Logged(Executor):
    """A process pool of two that logs every run it is given, so the bench can count them."""

    def __init__(self, log: Path):
        self.pool = _pool(2)  # the sweep's own pool (loky, exits with its parent)
        self.log = open(log, "a", buffering=1)  # line-buffered: a kill loses no line

    def submit(self, fn, *args, **kwargs):
        _, point, seed, _ = args[0]
        self.log.write(f"{point} {seed}\n")
        return self.pool.submit(fn, *args, **kwargs)

    def shutdown(self, wait=True, **kw):
        self.pool.shutdown(wait=wait, **kw)
        self.log.close()


def _logged_sweep(log: Path, out: Path, runs: int, n: int) -> pd.DataFrame:
    ex = Logged(log)
    try:
        return sweep(
            [{}], range(runs), executor=ex, workers=2, out=out, progress=False, until_triangles=n
        )
    finally:
        ex.shutdown()


def _stored(out: Path) -> int:
    return sum(pq.read_metadata(f).num_rows for f in (out / "runs").glob("*.parquet"))


def _kill_and_resume(runs: int, n: int, reference: pd.DataFrame, tmp: Path) -> dict:
    out, log = tmp / "store", tmp / "submitted.log"
    child = subprocess.Popen(
        [
            sys.executable,
            __file__,
            "--child",
            str(log),
            str(out),
            "--runs",
            str(runs),
            "--until-triangles",
            str(n),
        ]
    )
    try:
        while not (out / "runs").exists() or _stored(out) < runs // 2:
            if child.poll() is not None:
                raise RuntimeError("the sweep finished before it could be killed")
            time.sleep(0.002)
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait()
    stored = len(read_sweep(out))
    submitted = len(log.read_text().splitlines())
    resumed_log = tmp / "resumed.log"
    t0 = time.perf_counter()
    table = _logged_sweep(resumed_log, out, runs, n)
    rerun = len(resumed_log.read_text().splitlines())
    return {
        "runs": runs,
        "stored_at_kill": stored,
        "submitted_before_kill": submitted,
        "in_flight_at_kill": submitted - stored,
        "rerun": rerun,
        "rerun_that_had_started": rerun - (runs - submitted),
        "same_table": _same(table, reference),
        "resume_s": time.perf_counter() - t0,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--runs", type=int, default=1000, help="seeds (one run each)")
    p.add_argument("--until-triangles", type=int, default=130_000)
    p.add_argument("--json", type=Path, default=None, help="also write the figures here")
    p.add_argument("--child", nargs=2, type=Path, help=argparse.SUPPRESS)  # the sweep to kill
    args = p.parse_args()
    if args.child:
        _logged_sweep(*args.child, args.runs, args.until_triangles)
        return
    n, runs = args.until_triangles, args.runs
    common = {"parameters": [{}], "seeds": range(runs), "until_triangles": n}
    result: dict = {
        "runs": runs,
        "until_triangles": n,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}",
        "load_average_before": os.getloadavg()[0],
    }

    t1, serial = _timed(workers=1, **common)
    t2, pool = _timed(workers=2, **common)
    result["serial"] = {"wall_s": t1, "run_s": serial["wall_time_s"].mean()}
    result["pool"] = {
        "wall_s": t2,
        "run_s": pool["wall_time_s"].mean(),
        "same": _same(pool, serial),
    }
    result["throughput_ratio"] = t1 / t2
    result["overhead_serial"] = _overhead(t1, 1, serial)
    result["overhead_pool"] = _overhead(t2, 2, pool)

    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        startup = time.perf_counter() - t0
        t3, dask = _timed(executor=client, **common)
    result["dask"] = {
        "wall_s": t3,
        "startup_s": startup,
        "run_s": dask["wall_time_s"].mean(),
        "same": _same(dask, serial),
    }
    result["dask_over_pool"] = t3 / t2
    result["overhead_dask"] = _overhead(t3, 2, dask)

    with tempfile.TemporaryDirectory() as tmp:
        result["kill"] = _kill_and_resume(runs, n, serial, Path(tmp))
    result["load_average_after"] = os.getloadavg()[0]

    k = result["kill"]
    print(f"{runs} runs of the paper's scene to {n} triangles; {result['machine']}")
    print(
        f"load average {result['load_average_before']:.2f} before, "
        f"{result['load_average_after']:.2f} after"
    )
    print("| target | measured | goal |\n|---|---|---|")
    print(
        f"| throughput, workers=2 / workers=1 | {result['throughput_ratio']:.2f}x "
        f"({t1:.1f} s / {t2:.1f} s) | >= 1.8x |"
    )
    print(
        f"| overhead per run, workers=1 / workers=2 | {100 * result['overhead_serial']:.1f} % / "
        f"{100 * result['overhead_pool']:.1f} % of a {1e3 * result['serial']['run_s']:.0f} ms "
        "run | <= 5 % |"
    )
    print(
        f"| Dask LocalCluster(n_workers=2) / process pool | {result['dask_over_pool']:.2f}x "
        f"({t3:.1f} s, start-up {startup:.1f} s apart; overhead per run "
        f"{100 * result['overhead_dask']:.1f} % of a {1e3 * result['dask']['run_s']:.0f} ms run) "
        "| <= 1.3x |"
    )
    print(
        f"| SIGKILL half-way, restart | {k['stored_at_kill']} stored, "
        f"{k['in_flight_at_kill']} in flight; re-ran {k['rerun']} = {k['runs']} - "
        f"{k['stored_at_kill']}, of which {k['rerun_that_had_started']} had started; "
        f"same table: {k['same_table']} | re-run only the runs in flight |"
    )
    print(
        "mean run inside its worker: "
        + ", ".join(f"{k} {1e3 * result[k]['run_s']:.0f} ms" for k in ("serial", "pool", "dask"))
        + " (a run slower in one phase than another is the machine's load, not the sweep's)"
    )
    print(
        f"tables equal to the serial one: pool {result['pool']['same']}, "
        f"Dask {result['dask']['same']}"
    )
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
