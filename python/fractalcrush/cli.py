"""Command line: ``fractalcrush run`` (the paper's scene by default)."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fractalcrush", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scene (default: the paper's 5 x 5, m = 5, a = 4)")
    run.add_argument("--until-triangles", type=int, default=130_000)
    run.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    from .sample import Sample

    s = Sample(seed=args.seed)
    h = s.compress(until_triangles=args.until_triangles, progress=sys.stderr.isatty())
    print(s)
    print(h)
    print(h.fractal_dimension())
    return 0
