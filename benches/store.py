"""Saving and loading at scale, and hostile files: the targets of issue 10, printed.

    python benches/store.py                  # 2·10^6 and 10^7 triangles, quenched 265k, hostile
    python benches/store.py --sizes 2e6 --repeats 3
    python benches/store.py --cores --sizes 1e7,1e8 --repeats 3 --samples DIR

`--cores` (issue 20): what a second core buys a load and what it does not buy a run. For each
size one class-sampler sample (seed 0, the paper's scene) is compressed (its wall and
processor time: the compression runs on one core) and saved, or taken from `--samples DIR`
if it is there (a 10^8 sample takes minutes to make and 0.9 GB to keep); then it is loaded in
fresh processes, alternately with every core and with ``RAYON_NUM_THREADS=1``, `--repeats`
times each: the load's wall and processor time (all threads), its peak resident memory and
the load average of the machine before and after, since on a shared machine wall times say
as much about the others as about this.

Each measurement runs in a fresh process. Peak memory is the process's high-water mark
(VmHWM) reset just before the operation (Linux `clear_refs`), minus its resident size then;
"the sample's own" is what the engine holds (`Sample.heap_bytes`: the arrays and the sampler's
lists, by capacity). Times are medians over `--repeats` processes; the load's CPU time (of
both threads that recompute the co-ordination numbers) is given beside its wall time, since
on a shared machine the wall time depends on what else runs.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap

PROBE = textwrap.dedent(
    """
    import json, os, sys, time
    def status(key):
        for line in open("/proc/self/status"):
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024
    def reset_peak():
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    def cpu():
        import resource
        r = resource.getrusage(resource.RUSAGE_SELF)
        return r.ru_utime + r.ru_stime
    import fractalcrush as fc
    from fractalcrush import Sample
    """
)


def run(body: str, env: dict | None = None) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", PROBE + textwrap.dedent(body)],
        capture_output=True,
        text=True,
        check=True,
        env=None if env is None else {**os.environ, **env},
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def build(path: str, n: int, kind: str) -> dict:
    kw = {"strength": "quenched"} if kind == "quenched" else {"sampler": kind}
    return run(
        f"""
        s = Sample(seed=0, **{kw!r})
        s.compress(until_triangles={n})
        s.save({path!r})  # warm the page cache and the code once
        before = status("VmRSS"); reset_peak()
        t0 = time.perf_counter(); s.save({path!r}); dt = time.perf_counter() - t0
        print(json.dumps({{"n": s.n_in_sample, "heap": s.heap_bytes, "save_s": dt,
                           "save_peak": status("VmHWM") - before,
                           "file": os.path.getsize({path!r})}}))
        """
    )


def load(path: str) -> dict:
    return run(
        f"""
        before = status("VmRSS"); reset_peak()
        c0 = cpu(); t0 = time.perf_counter(); s = Sample.load({path!r})
        dt, dc = time.perf_counter() - t0, cpu() - c0
        print(json.dumps({{"load_s": dt, "load_cpu": dc, "load_peak": status("VmHWM") - before,
                           "heap": s.heap_bytes}}))
        """
    )


def compress_once(path: str, n: int) -> dict:
    """The paper's scene with the class sampler compressed to `n` triangles and saved."""
    return run(
        f"""
        s = Sample(grid=(5, 5), m=5, a=4, seed=0, sampler="classes")
        c0 = cpu(); t0 = time.perf_counter(); s.compress(until_triangles={n})
        dt, dc = time.perf_counter() - t0, cpu() - c0
        t1 = time.perf_counter(); s.save({path!r}); save_s = time.perf_counter() - t1
        print(json.dumps({{"n": s.n_in_sample, "s": dt, "cpu": dc, "save_s": save_s}}))
        """
    )


def timed_load(path: str, threads: int | None) -> dict:
    """One load in a fresh process: wall, processor time, peak RSS, load average around."""
    env = None if threads is None else {"RAYON_NUM_THREADS": str(threads)}
    before = os.getloadavg()[0]
    r = run(
        f"""
        c0 = cpu(); t0 = time.perf_counter(); s = Sample.load({path!r})
        dt, dc = time.perf_counter() - t0, cpu() - c0
        print(json.dumps({{"s": dt, "cpu": dc, "rss": status("VmHWM"), "n": s.n_in_sample}}))
        """,
        env,
    )
    return {**r, "loadavg": (before, os.getloadavg()[0])}


def cores(sizes: list[int], repeats: int, folder: str) -> None:
    print("| stage | triangles | wall s | processor s | processor / wall | load average |")
    print("|---|---|---|---|---|---|")
    paths = {}
    for n in sizes:
        paths[n] = os.path.join(folder, f"classes-seed0-{n}.fcs")
        if os.path.exists(paths[n]):
            continue
        before = os.getloadavg()[0]
        c = compress_once(paths[n], n)
        print(
            f"| compression (one core) | {c['n']:,} | {c['s']:.3g} | {c['cpu']:.3g} | "
            f"{c['cpu'] / c['s']:.2f} | {before:.1f}-{os.getloadavg()[0]:.1f} |",
            flush=True,
        )
    print(
        "\n| triangles | threads | load s, each run | median s | processor s, median | "
        "processor / wall | peak RSS MB | load average |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for n in sizes:
        runs: dict[str, list[dict]] = {"all": [], "1": []}
        for _ in range(repeats):
            for label, threads in (("all", None), ("1", 1)):
                runs[label].append(timed_load(paths[n], threads))
        for label, rs in runs.items():
            wall = statistics.median(r["s"] for r in rs)
            proc = statistics.median(r["cpu"] for r in rs)
            each = ", ".join(f"{r['s']:.3g}" for r in rs)
            avg = [v for r in rs for v in r["loadavg"]]
            print(
                f"| {rs[0]['n']:,} | {'every core' if label == 'all' else 1} | {each} | "
                f"{wall:.3g} | {proc:.3g} | {proc / wall:.2f} | "
                f"{max(r['rss'] for r in rs) / 2**20:,.0f} | {min(avg):.1f}-{max(avg):.1f} |",
                flush=True,
            )


def scale(n: int, kind: str, repeats: int, folder: str) -> None:
    path = os.path.join(folder, f"{kind}-{n}.fcs")
    saves, loads = [], []
    for _ in range(repeats):
        saves.append(build(path, n, kind))
        loads.append(load(path))
    b, lo = saves[0], loads[0]
    save_s = statistics.median(r["save_s"] for r in saves)
    load_s = statistics.median(r["load_s"] for r in loads)
    load_cpu = statistics.median(r["load_cpu"] for r in loads)
    heap = lo["heap"]
    print(
        f"| {kind} | {b['n']:.3g} | {save_s:.3f} | {load_s:.3f} ({load_cpu:.3f}) | "
        f"{save_s + load_s:.3f} | "
        f"{heap / 2**20:.0f} | {b['save_peak'] / heap:.2f} | "
        f"{max(r['load_peak'] for r in loads) / heap:.2f} | {b['file'] / b['n']:.1f} |",
        flush=True,
    )


HOSTILE = {
    "grid 4096 x 4096 in a small file": "s['scalars'].update(grid_i=4096, grid_j=4096)",
    "record width 10^12": "s['scalars']['record_width'] = 10**12",
    "capped_at 10^12": "s['scalars']['capped_at'] = 10**12",
    "max_passes 10^12": "s['scalars']['max_passes'] = 10**12",
    "history initial counts widened": (
        "s['arrays']['history_initial_counts'] = np.concatenate("
        "[s['arrays']['history_initial_counts'], np.ones(10**6, np.uint64)])"
    ),
    "a live class entry repeated 20 times": (
        "e = s['arrays']['class_entries']; s['arrays']['class_entries'] = "
        "np.concatenate([e, np.full(20, e[-1], np.uint32)]); "
        "s['arrays']['class_lists'][-1] += 20"
    ),
    "class sizes claim 2^40 entries": "s['arrays']['class_lists'][3] = 2**40",
    "split sequence: a split of a split element": (
        "q = s['arrays']['split_sequence']; q[-1] = q[0]"
    ),
    "m = NaN": "s['scalars']['m'] = float('nan')",
    "quenched state on a paper sample": "s['scalars']['quenched_seed_key'] = 5",
    "rng word position 2^100": "s['scalars']['rng_word_pos'] = 2**100",
}


def hostile(folder: str) -> None:
    source = os.path.join(folder, "source.fcs")
    run(
        f"""
        s = Sample(seed=4, sampler="classes"); s.compress(until_triangles=20000)
        s.save({source!r}); print("{{}}")
        """
    )
    for label, edit in HOSTILE.items():
        path = os.path.join(folder, "hostile.fcs")
        r = run(
            f"""
            import numpy as np
            from fractalcrush import _store
            s = _store.state_of(Sample.load({source!r})._engine)
            {edit}
            _store.write_state({path!r}, s)
            before = status("VmRSS"); reset_peak()
            t0 = time.perf_counter()
            try:
                Sample.load({path!r}); what = "LOADED"
            except Exception as e:
                what = type(e).__name__ + ": " + str(e)[:70]
            print(json.dumps({{"s": time.perf_counter() - t0,
                               "mb": (status("VmHWM") - before) / 2**20, "what": what}}))
            """
        )
        print(f"| {label} | {r['s']:.3f} | {r['mb']:.1f} | {r['what']} |", flush=True)
    for label, target in [("/dev/zero", "/dev/zero"), ("a FIFO", "FIFO")]:
        r = run(
            f"""
            path = {target!r}
            if path == "FIFO":
                path = os.path.join({folder!r}, "fifo"); os.mkfifo(path)
            before = status("VmRSS"); reset_peak(); t0 = time.perf_counter()
            try:
                Sample.load(path); what = "LOADED"
            except Exception as e:
                what = type(e).__name__ + ": " + str(e)[:70]
            print(json.dumps({{"s": time.perf_counter() - t0,
                               "mb": (status("VmHWM") - before) / 2**20, "what": what}}))
            """
        )
        print(f"| {label} | {r['s']:.3f} | {r['mb']:.1f} | {r['what']} |", flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="2e6,1e7", help="triangles, comma-separated")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--no-hostile", action="store_true")
    p.add_argument("--cores", action="store_true", help="loads on every core and on one")
    p.add_argument("--samples", help="with --cores: folder of the samples, kept (made if absent)")
    args = p.parse_args()
    if args.cores:
        sizes = [int(float(v)) for v in args.sizes.split(",")]
        if args.samples:
            os.makedirs(args.samples, exist_ok=True)
            cores(sizes, args.repeats, args.samples)
        else:
            with tempfile.TemporaryDirectory() as folder:
                cores(sizes, args.repeats, folder)
        return
    with tempfile.TemporaryDirectory() as folder:
        print(
            "| sampler | triangles | save s | load s (CPU s) | save + load s | sample MB | "
            "save peak / sample | load peak / sample | file B/triangle |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        for n in (int(float(v)) for v in args.sizes.split(",")):
            scale(n, "classes", args.repeats if n <= 2_000_000 else 1, folder)
        scale(265_000, "quenched", args.repeats, folder)
        if not args.no_hostile:
            print("\n| hostile file (valid checksum) | seconds | peak MB | raised |")
            print("|---|---|---|---|")
            hostile(folder)


if __name__ == "__main__":
    main()
