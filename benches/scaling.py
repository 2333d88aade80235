"""Wall time, splits per second and memory of the compression against sample size, for both
samplers and for the pure-Python reference (`benches/reference.py`) where it can finish; then
the engine's splits per second beside the neighbour-pointer yardstick's.

    python benches/scaling.py [--sizes 1.3e5,1e6,1e7] [--repeats 3] [--reference-max 1.3e5]
    python benches/scaling.py --comparison [--sizes 1e5,1e6,1e7] [--repeats 3]

The comparison (also printed after the first table unless `--no-comparison`) sets, at each N,
the class sampler's whole compression (splits per second of the thread's processor time,
`time.thread_time`, so that other work on a shared machine does not count) beside two rates
of `cargo bench --bench splits -- --rates`: the engine's `Sample::split` and the yardstick of
`benches/common/pointers.rs` (the same tree with an equal-or-larger neighbour pointer across
each edge, what an engineer would write instead of the paper's search), on the same sequence
of uniformly random leaf splits, alternated. The yardstick is Rust and stays out of the
package: the bench binary is the one place both are built with the same compiler and flags.

Each run is a fresh process (the paper's 5 x 5 scene, m = 5, a = 4, compressed until the
sample holds N triangles) so that its peak resident memory is its own. Prints a Markdown table
with the median wall time of `Sample.compress` over the repeats (seeds 0, 1, ...), splits per
second, the paper's search over 10^5 random in-sample triangles afterwards (queries per second),
and bytes per in-sample triangle at peak RSS, whole process and above the interpreter's own
footprint (measured before the sample grows).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))

ONE_RUN = r"""
import json, resource, sys, time
from fractalcrush import Sample
n, sampler, seed, strength = int(sys.argv[1]), sys.argv[2], int(sys.argv[3]), sys.argv[4]
kw = {} if strength == "paper" else {"strength": strength}
s = Sample(seed=seed, sampler=sampler, **kw)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
t0, c0 = time.perf_counter(), time.thread_time()
h = s.compress(until_triangles=n, max_triangles=4 * n)
dt, cpu = time.perf_counter() - t0, time.thread_time() - c0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
import numpy as np
leaves = s.leaves()
pick = np.random.default_rng(seed).choice(leaves, size=min(100_000, len(leaves)), replace=False)
t1 = time.perf_counter()
c = s.search_coordination(pick)
qdt = time.perf_counter() - t1
assert (c == s.coordination[pick]).all()
print(json.dumps({"seconds": dt, "cpu_seconds": cpu, "queries_per_s": len(pick) / qdt,
                  "triangles": s.n_in_sample, "splits": s.n_in_sample - 50,
                  "peak": peak, "base": base, "increments": len(h),
                  "passes": int(h.passes.sum())}))
"""


def one(n: int, sampler: str, seed: int, strength: str = "paper") -> dict:
    out = subprocess.run(
        [sys.executable, "-c", ONE_RUN, str(n), sampler, str(seed), strength],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout)


def reference(n: int, seed: int) -> dict:
    out = subprocess.run(
        [
            sys.executable,
            os.path.join(HERE, "reference.py"),
            "--until-triangles",
            str(n),
            "--seed",
            str(seed),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    r = json.loads(out.stdout)
    return {
        "seconds": r["seconds"],
        "triangles": r["n_triangles"],
        "splits": r["n_triangles"] - 50,
        "peak": None,
        "base": None,
    }


def pointer_rates(sizes: list[int], repeats: int) -> list[dict]:
    """The engine's and the yardstick's random-leaf splits per second, by the bench binary."""
    root = os.path.dirname(HERE)
    out = subprocess.run(
        ["cargo", "bench", "--quiet", "--bench", "splits", "--", "--rates"]
        + [",".join(str(n) for n in sizes), "--repeats", str(repeats)],
        cwd=root,
        capture_output=True,
        text=True,
        check=True,
    )
    return [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]


def comparison(sizes: list[int], repeats: int, done: dict[int, list[dict]] | None = None) -> None:
    """Print the engine beside the neighbour-pointer yardstick at each size (`done`: class
    sampler runs already made, by size)."""
    print(
        "\n| N | class sampler, whole compression, splits/s | engine random-leaf splits/s "
        "| neighbour pointers splits/s | pointers / compression | pointers / engine splits "
        "| engine B/triangle (arrays) | pointers B/triangle |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for n, r in zip(sizes, pointer_rates(sizes, repeats), strict=True):
        runs = (done or {}).get(n) or [one(n, "classes", s) for s in range(repeats)]
        comp = statistics.median(x["splits"] / x["cpu_seconds"] for x in runs)
        ptr, eng = r["pointers_splits_per_s"], r["engine_splits_per_s"]
        print(
            f"| {n:.3g} | {comp:.3g} | {eng:.3g} | {ptr:.3g} | {ptr / comp:.2f} "
            f"| {r['ratio_median']:.2f} | {r['engine_bytes_per_triangle']:.1f} "
            f"| {r['pointers_bytes_per_triangle']:.1f} |",
            flush=True,
        )


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--sizes", default="1.3e5,1e6,1e7", help="comma-separated triangle counts")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--samplers", default="paper,classes")
    p.add_argument("--strengths", default="paper", help="paper and/or quenched")
    p.add_argument(
        "--reference-max",
        type=float,
        default=1.3e5,
        help="largest N for the pure-Python reference (0: skip it)",
    )
    p.add_argument("--comparison", action="store_true", help="only the engine beside the yardstick")
    p.add_argument("--no-comparison", action="store_true", help="skip the yardstick")
    args = p.parse_args()
    sizes = [int(float(v)) for v in args.sizes.split(",")]
    print(f"Machine: {machine()}\n")
    if args.comparison:
        comparison(sizes, args.repeats)
        return
    print(
        "| run | N | triangles | wall s (median) | splits/s | co-ordination queries/s "
        "| bytes/triangle (peak RSS) | above interpreter |"
    )
    print("|---|---|---|---|---|---|---|---|")
    medians: dict[tuple[str, int], float] = {}
    classes: dict[int, list[dict]] = {}
    for n in sizes:
        rows = []
        if n <= args.reference_max:
            rows.append(("pure-Python reference", [reference(n, s) for s in range(args.repeats)]))
        for strength in args.strengths.split(","):
            if strength == "quenched":  # no sampler: the exact event-driven run
                label = "quenched strengths, event-driven"
                rows.append((label, [one(n, "paper", s, strength) for s in range(args.repeats)]))
                continue
            for sampler in args.samplers.split(","):
                label = f"{strength} strengths, {sampler} sampler"
                rows.append((label, [one(n, sampler, s, strength) for s in range(args.repeats)]))
        for label, runs in rows:
            if label == "paper strengths, classes sampler":
                classes[n] = runs
            wall = statistics.median(r["seconds"] for r in runs)
            medians[(label, n)] = wall
            splits = statistics.median(r["splits"] for r in runs)
            tri = statistics.median(r["triangles"] for r in runs)
            if runs[0]["peak"] is not None:
                bpt = statistics.median(r["peak"] / r["triangles"] for r in runs)
                above = statistics.median((r["peak"] - r["base"]) / r["triangles"] for r in runs)
                mem = f"{bpt:.1f} | {above:.1f}"
            else:
                mem = "- | -"
            if runs[0].get("queries_per_s") is None:
                q = "-"
            else:
                q = f"{statistics.median(r['queries_per_s'] for r in runs):.3g}"
            print(
                f"| {label} | {n:.3g} | {tri:.0f} | {wall:.3f} | {splits / wall:.3g} | {q} "
                f"| {mem} |",
                flush=True,
            )
    ref = [(n, w) for (lbl, n), w in medians.items() if lbl == "pure-Python reference"]
    for n, w in ref:
        for (lbl, m), w2 in medians.items():
            if m == n and lbl != "pure-Python reference":
                print(
                    f"\nspeed-up over the pure-Python reference at N = {n:.3g}, {lbl}: "
                    f"{w / w2:.0f}x",
                    end="",
                )
    print()
    if not args.no_comparison:
        comparison(sizes, args.repeats, classes)


if __name__ == "__main__":
    main()
