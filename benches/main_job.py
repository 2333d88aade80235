"""What a person waits for: the main job, ``python -m fractalcrush run`` on the paper's scene with
its default figures, timed in fresh processes (imports, compression, outputs and figures, as a
user meets them), the package as it is now beside the package of an earlier commit.

    python benches/main_job.py [--runs 5] [--before REF|none] [-- RUN OPTIONS]
    python benches/main_job.py --steps [--runs 5]

``--before REF`` (default: the last commit before the figures were drawn plainly) exports that
commit's ``python/fractalcrush`` with ``git archive`` into a temporary folder and runs it on the
installed compiled engine (``_core``), so both sides share one engine and differ only in their
Python (drawing, imports, outputs); ``--before none`` times the current package alone. The two
are run alternately, so that a machine loaded by other work slows both alike.

Prints, for each side, the median over the runs of the wall time and the CPU time (user +
system: on a loaded machine the wall time counts waits for a core) of the whole process, and of
each stage that ``run.json`` records (``timings``: compression, checkpoint, history,
figures), with the range; then the ratio of the medians.

``--steps`` times instead, in one fresh process and in processor time (which a machine loaded
by other work inflates less than the wall time), each step of the main job as the command
line does it, one after another in one process, medians (range) of ``--runs``: importing
matplotlib, the compression, Figure 12 and Figure 13 (drawn and saved as PNG).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import fractalcrush

#: The last commit whose command line drew its figures with a thread, forked copies and a PNG
#: writer of its own (Figure 13 in two halves stitched together); from the next the figures are
#: drawn plainly, one after another in one process.
DEFAULT_BEFORE = "14655d1"

ROOT = Path(__file__).resolve().parent.parent


def export(ref: str, into: Path) -> Path:
    """``python/fractalcrush`` of commit `ref`, beside a link to the installed engine."""
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", ref, "python/fractalcrush"],
        check=True,
        capture_output=True,
    ).stdout
    into.mkdir(parents=True)
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    package = into / "python" / "fractalcrush"
    engine = next(Path(fractalcrush.__file__).parent.glob("_core*.so"), None)
    if engine is None:
        raise SystemExit("the installed fractalcrush has no compiled _core*.so to share")
    for old in package.glob("_core*.so"):
        old.unlink()
    os.symlink(engine, package / engine.name)
    return into / "python"


def one_run(path: Path | None, out: Path, options: list[str]) -> dict:
    env = dict(os.environ)
    if path is not None:
        env["PYTHONPATH"] = str(path) + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, "-m", "fractalcrush", "run", "--out", str(out), "--force", "--quiet"]
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([*cmd, *options], check=True, env=env, cwd=out.parent)
    wall = time.perf_counter() - start
    now = resource.getrusage(resource.RUSAGE_CHILDREN)
    # CPU time of the process (user + system): on a machine loaded by other work the wall
    # time counts the waits for a core, this does not
    cpu = (now.ru_utime - used.ru_utime) + (now.ru_stime - used.ru_stime)
    timings = json.loads((out / "run.json").read_text()).get("timings", {})
    return {"wall_s": wall, "cpu_s": cpu, **timings}


def describe(label: str, runs: list[dict]) -> str:
    keys = ["wall_s", *[k for k in runs[0] if k != "wall_s"]]
    cells = []
    for k in keys:
        v = [r[k] for r in runs]
        cells.append(f"{k} {statistics.median(v):.3f} ({min(v):.3f}-{max(v):.3f})")
    return f"{label:>7}: " + ", ".join(cells)


_STEPS = """
import json, statistics, sys, time, tempfile
from pathlib import Path

runs = int(sys.argv[1])
clock = time.process_time
t = clock()
import matplotlib.figure, matplotlib.backends.backend_agg
imported = clock() - t
from fractalcrush import Sample
from fractalcrush.cli.figures import _write_figures
from fractalcrush.cli._common import DEFAULT_UNTIL_TRIANGLES

out = Path(tempfile.mkdtemp())
steps = {k: [] for k in ("compression", "figure12", "figure13")}
for _ in range(runs):
    s = Sample(seed=0)
    t = clock()
    h = s.compress(until_triangles=DEFAULT_UNTIL_TRIANGLES)
    steps["compression"].append(clock() - t)
    for name in ("12", "13"):
        t = clock()
        _write_figures(s, h, out, {"names": (name,), "format": "png", "dpi": None}, 5e-4, 0.7)
        steps[f"figure{name}"].append(clock() - t)
print(json.dumps({"import_matplotlib": [imported], **steps}))
"""


def steps(runs: int) -> None:
    """Each step of the main job in processor time, in one fresh process (``--steps``)."""
    r = subprocess.run(
        [sys.executable, "-c", _STEPS, str(runs)], check=True, capture_output=True, text=True
    )
    print(f"the main job's steps in one process, processor time s, median of {runs} (range):")
    for k, v in json.loads(r.stdout).items():
        print(f"  {k:>16}: {statistics.median(v):.3f} ({min(v):.3f}-{max(v):.3f})")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--runs", type=int, default=5, help="fresh processes per side")
    p.add_argument("--before", default=DEFAULT_BEFORE, help="commit to compare with, or none")
    p.add_argument("--steps", action="store_true", help="time each step in one process")
    p.add_argument("options", nargs="*", help="options of `fractalcrush run` (after --)")
    args = p.parse_args()
    if args.runs < 1:
        p.error("--runs must be at least 1")
    if args.steps:
        return steps(args.runs)
    work = Path(tempfile.mkdtemp(prefix="fractalcrush-main-job-"))
    try:
        sides: dict[str, Path | None] = {"now": None}
        if args.before != "none":
            sides = {"before": export(args.before, work / "before"), **sides}
        results: dict[str, list[dict]] = {k: [] for k in sides}
        for _ in range(args.runs):
            for label, path in sides.items():  # alternated: the load falls on both alike
                results[label].append(one_run(path, work / f"out-{label}", args.options))
        print(
            f"python -m fractalcrush run {' '.join(args.options)} (the paper's scene unless "
            f"the options say otherwise), median of {args.runs} fresh processes (range):"
        )
        for label, runs in results.items():
            print(describe(label, runs))
        if "before" in results:
            ratio = {
                k: statistics.median(r[k] for r in results["before"])
                / max(statistics.median(r[k] for r in results["now"]), 1e-9)
                for k in ("wall_s", "cpu_s", "figures_s")
            }
            print(
                f"  ratio: wall {ratio['wall_s']:.2f}x, cpu {ratio['cpu_s']:.2f}x, figures "
                f"{ratio['figures_s']:.2f}x (before {args.before} / now)"
            )
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
