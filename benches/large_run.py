"""Large runs end to end: `fractalcrush run` (figures included) against the compression alone,
and a save and a load of the sample, each in a fresh process under ``/usr/bin/time -v``.

    python benches/large_run.py --sizes 3e6,1e7 --samplers classes,paper,quenched
    python benches/large_run.py --sizes 1e8 --samplers classes

For each size and formulation it prints one row: the compression's wall time inside the run
(``run.json`` ``timings``), the run's whole wall time and peak resident memory, the same
compression alone in a process of its own (`Sample.compress`, nothing else), and the ratios
(issue 11's targets: both at most 1.3), then the stages of the run after the compression
(checkpoint, history, figures). The compression-alone process then saves the sample and a
third process loads it, so that the peak memory of a save and of a load can be set against
the compression's and the sample's own bytes (`Sample.heap_bytes`): a save that copied the
sample, or a load that held the file and the arrays, would show here. Nothing is written
outside a temporary folder unless ``--keep DIR`` is given (the run's folder is kept there,
e.g. to look at its figures).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ALONE = r"""
import json, resource, sys, time
from fractalcrush import Sample
n, kind, path = int(sys.argv[1]), sys.argv[2], sys.argv[3]
kw = {"strength": "quenched"} if kind == "quenched" else {"sampler": kind}
s = Sample(**kw)
t0 = time.perf_counter()
s.compress(until_triangles=n)
dt = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
t1 = time.perf_counter()
s.save(path)
save_s = time.perf_counter() - t1
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(json.dumps({"seconds": dt, "peak": peak, "save_s": save_s, "peak_after_save": after,
                  "heap_bytes": s.heap_bytes, "triangles": s.n_in_sample}))
"""

LOAD = r"""
import json, resource, sys, time
from fractalcrush import Sample
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
t0 = time.perf_counter()
s = Sample.load(sys.argv[1])
dt = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(json.dumps({"seconds": dt, "peak": peak, "base": base, "heap_bytes": s.heap_bytes}))
"""


def timed(cmd: list[str]) -> tuple[subprocess.CompletedProcess, float, int]:
    """Run under /usr/bin/time -v: (the process, wall s, peak RSS bytes)."""
    r = subprocess.run(["/usr/bin/time", "-v", *cmd], capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
    wall = re.search(r"Elapsed \(wall clock\) time.*: (?:(\d+):)?(\d+):([\d.]+)", r.stderr)
    h, m, s = wall.groups()
    seconds = int(h or 0) * 3600 + int(m) * 60 + float(s)
    rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", r.stderr).group(1))
    return r, seconds, rss * 1024


def run_args(n: int, kind: str, out: Path) -> list[str]:
    args = ["run", "--out", str(out), "--until-triangles", str(n), "--quiet"]
    if kind == "quenched":
        return [*args, "--strength", "quenched"]
    return [*args, "--sampler", kind]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--sizes", default="3e6", help="comma-separated triangle counts")
    p.add_argument("--samplers", default="classes", help="classes, paper and/or quenched")
    p.add_argument("--keep", type=Path, default=None, help="keep the run folders here")
    args = p.parse_args()
    with open("/proc/loadavg") as fh:
        print(f"load average at the start: {fh.read().split()[:3]}\n")
    rows, stages, stores = [], [], []
    for n in (int(float(v)) for v in args.sizes.split(",")):
        for kind in args.samplers.split(","):
            work = Path(tempfile.mkdtemp(prefix="fc-large-"))
            try:
                out = work / "run"
                cli = [sys.executable, "-m", "fractalcrush", *run_args(n, kind, out)]
                _, whole, peak = timed(cli)
                meta = json.loads((out / "run.json").read_text())
                t = meta["timings"]
                fcs = work / "alone.fcs"
                r, _, alone_peak = timed([sys.executable, "-c", ALONE, str(n), kind, str(fcs)])
                alone = json.loads(r.stdout)
                r, _, load_peak = timed([sys.executable, "-c", LOAD, str(fcs)])
                load = json.loads(r.stdout)
                size = fcs.stat().st_size
                if args.keep is not None:
                    args.keep.mkdir(parents=True, exist_ok=True)
                    shutil.copytree(out, args.keep / f"{kind}-{n:.0e}", dirs_exist_ok=True)
            finally:
                shutil.rmtree(work, ignore_errors=True)
            tri = meta["final"]["n_triangles"]
            comp = t["compression_s"]
            rows.append(
                f"| {kind} | {tri:.3g} | {comp:.3g} | {whole:.3g} | {whole / comp:.2f} "
                f"| {peak / 1e6:,.0f} | {alone['seconds']:.3g} | {alone['peak'] / 1e6:,.0f} "
                f"| {peak / alone['peak']:.2f} | {peak / tri:.1f} |"
            )
            stages.append(
                f"| {kind} | {tri:.3g} | {t['checkpoint_s']:.2f} | {t['history_s']:.2f} "
                f"| {t['figures_s']:.2f} | {whole - sum(t.values()):.1f} |"
            )
            stores.append(
                f"| {kind} | {tri:.3g} | {size / 1e6:,.0f} | {alone['heap_bytes'] / 1e6:,.0f} "
                f"| {alone['save_s']:.2f} | {alone['peak_after_save'] / alone['peak']:.3f} "
                f"| {load['seconds']:.2f} | {(load_peak - load['base']) / 1e6:,.0f} "
                f"| {(load_peak - load['base']) / load['heap_bytes']:.2f} |"
            )
            print(rows[-1], flush=True)
    print(
        "\n| formulation | triangles | compression s (in the run) | whole run s | ratio "
        "| peak MB of the run | compression alone s | its peak MB | ratio | run bytes/triangle |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    print(
        "\n| formulation | triangles | checkpoint s | history s | figures s "
        "| start-up and the rest s |"
    )
    print("|---|---|---|---|---|---|")
    print("\n".join(stages))
    print(
        "\n| formulation | triangles | file MB | sample MB (heap_bytes) | save s "
        "| peak after save / before | load s | load peak MB above interpreter "
        "| / sample |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    print("\n".join(stores))
    with open("/proc/loadavg") as fh:
        print(f"\nload average at the end: {fh.read().split()[:3]}")


if __name__ == "__main__":
    main()
