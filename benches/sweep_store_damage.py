"""Single-bit flips and truncations of a sweep store's batch, and what a reader gets back.

    python benches/sweep_store_damage.py [--flips 96]

Makes a small store (points a = 0, 4; seeds 0, 1; 300 triangles), then for each of `--flips`
positions spread evenly over the batch file flips one bit and reads the store back with
`read_sweep`; counts the reads that are the clean table ("harmless"), that raise ("raised":
the store blocked), that say the batch is damaged and skip it ("found"), and that return other
numbers without a word ("wrong"). Then the same for truncations at 20 lengths. Issue 19 saw
7-14 wrong of ~90 flips before batches were signed. ``--flips 7200`` flips a bit in about every
byte of the batch (docs/guide.md gives what it found).
"""

from __future__ import annotations

import argparse
import tempfile
import warnings
from pathlib import Path

import pandas as pd

from fractalcrush import read_sweep, sweep


def classify(out: Path, clean: pd.DataFrame) -> str:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            got = read_sweep(out)
        except Exception:  # noqa: BLE001 (whatever a damaged file raises)
            return "raised"
    if any(w.category.__name__ == "SweepStoreWarning" for w in caught):
        return "found"
    same = got.drop(columns="wall_time_s").equals(clean.drop(columns="wall_time_s"))
    return "harmless" if same else "wrong"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--flips", type=int, default=96)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "store"
        clean = sweep({"a": [0.0, 4.0]}, [0, 1], workers=1, out=out, until_triangles=300)
        (batch,) = (out / "runs").glob("*.parquet")
        good = batch.read_bytes()
        for label, variants in [
            (
                "flips",
                [
                    bytes(good[:p]) + bytes([good[p] ^ (1 << (i % 8))]) + bytes(good[p + 1 :])
                    for i, p in enumerate((i * len(good)) // args.flips for i in range(args.flips))
                ],
            ),
            ("truncations", [good[: (i * len(good)) // 20] for i in range(20)]),
        ]:
            counts: dict[str, int] = {}
            for data in variants:
                batch.write_bytes(data)
                kind = classify(out, clean)
                counts[kind] = counts.get(kind, 0) + 1
            batch.write_bytes(good)
            print(f"{label} of a {len(good)}-byte batch ({len(variants)}): {counts}")


if __name__ == "__main__":
    main()
