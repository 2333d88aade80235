"""What `Sample.at_increment` and `Sample.replay` cost, against the compression they bring back.

    python benches/replay.py                                  # 10^6 triangles, classes + events
    python benches/replay.py --triangles 1e5 --kinds paper classes events batches

For each formulation: one run to `--triangles`; then, for k at 10 %, 50 % and 100 % of its
increments, `at_increment(k)` against a fresh run stopped there (`compress(increments=k)`),
each timed as wall and CPU seconds of this process (the engine runs in this thread); then
`replay` through `--frames` increments spaced evenly (the frames of a movie), whose total is
to be compared with one `at_increment` of the last. k is also taken where the sample first
held 10 and 50 % of its triangles. `at_increment(n)` is a copy of the sample; `replay` to n
replays every split. Each figure is the median of `--repeats`.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time

from fractalcrush import Sample

KINDS = {
    "paper": {},
    "classes": {"sampler": "classes"},
    "events": {"strength": "quenched"},
    "batches": {"strength": "quenched", "stepping": "increments"},
}


def cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def timed(f, repeats: int) -> tuple[float, float, object]:
    """(median wall s, median CPU s, the last result) of `repeats` calls of f."""
    walls, cpus, out = [], [], None
    for _ in range(repeats):
        out = None  # (free the last result first)
        w, c = time.perf_counter(), cpu()
        out = f()
        walls.append(time.perf_counter() - w)
        cpus.append(cpu() - c)
    return statistics.median(walls), statistics.median(cpus), out


def bench(kind: str, triangles: int, frames: int, repeats: int) -> None:
    kw = KINDS[kind]

    def fresh(k=None):
        s = Sample(seed=0, **kw)
        if k is None:
            s.compress(until_triangles=triangles)
        else:
            s.compress(increments=k)
        return s

    wall, c, s = timed(fresh, 1)
    n = s.n_increments
    print(
        f"\n{kind}: {s.n_in_sample:,} triangles, {n} increments; "
        f"compress {wall:.2f} s ({c:.2f} CPU)"
    )
    print(
        f"  {'k':>6} {'triangles':>11} {'at_increment(k) s':>18} {'compress(increments=k) s':>25}"
    )
    # k at 10, 50, 100 % of the increments, and where the sample first held 10 and 50 % of its
    # triangles (the sample grows about exponentially with the increments)
    held = s.history.n_triangles
    ks = [round(f * n) for f in (0.1, 0.5, 1.0)]
    ks += [int((held >= f * s.n_in_sample).argmax()) + 1 for f in (0.1, 0.5)]
    for k in sorted(set(ks)):
        aw, ac, a = timed(lambda k=k: s.at_increment(k), repeats)
        tri = a.n_in_sample
        del a
        cw, cc, _ = timed(lambda k=k: fresh(k), 1)
        print(f"  {k:>6} {tri:>11,} {aw:>9.3f} ({ac:.3f} CPU) {cw:>14.3f} ({cc:.3f} CPU)")
    ks = [round(i * n / (frames - 1)) for i in range(frames)]
    rw, rc, _ = timed(lambda: [r.n_in_sample for r in s.replay(ks)], repeats)
    print(
        f"  replay through {frames} increments to {n}: {rw:.3f} s ({rc:.3f} CPU), "
        f"{1e3 * rw / frames:.1f} ms a frame"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--triangles", type=float, default=1e6)
    p.add_argument("--kinds", nargs="+", choices=sorted(KINDS), default=["classes", "events"])
    p.add_argument("--frames", type=int, default=100)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    for kind in args.kinds:
        bench(kind, int(args.triangles), args.frames, args.repeats)


if __name__ == "__main__":
    main()
