"""What the data identify: which of m and a a compression curve alone, a grading alone and both
pin down over the grid, and whether the model's normal compression line is linear in e–log σ
once a fractal forms (McDowell & Bolton 1998), with its slope against m.

    python benches/calibrate_identify.py [--out docs] [--workers 2]

Writes OUT/calibrate-identify.png and OUT/calibrate-identify.json, and prints the tables of
docs/calibrate-identify.md. Synthetic data as in tests/test_calibrate.py: the model at a truth
(m, a), σ0 = 2000, K = 0.8, e0 = 0.75, data seeds 1000-1002 (not the calibration's 0-3), noise
0.003 on e and 1 % on the grading.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np

import fractalcrush as fc
from fractalcrush.calibrate import CalibrationWarning, _fit, _runs_from_curves

M = [3.0, 5.0, 7.0, 9.0, 11.0]
A = [0.0, 1.0, 2.0, 3.0, 4.0]
TRUTHS = [(3.0, 1.0), (5.0, 2.0), (5.0, 3.0), (7.0, 1.0), (7.0, 3.0), (9.0, 3.0)]
DATA_SEEDS = [1000, 1001, 1002]
TRIANGLES = 60_000
SEEDS = range(4)


def synthetic(m, a, seed, sigma0=2000.0, k=0.8, e0=0.75):
    rng = np.random.default_rng(seed)
    h = fc.Sample(m=m, a=a, seed=seed).compress(until_triangles=TRIANGLES)
    x = np.geomspace(h.stress[0] * 1.2, h.stress[-1] * 0.9, 15)
    i = np.searchsorted(h.stress, x, side="right") - 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fc.ModelWarning)  # e < 0 far out: still the model's
        e = h.void_ratio(k=k / sigma0, e0=e0)[i] + rng.normal(0.0, 0.003, len(x))
    d, p = h.percent_smaller_by_mass(int(i[-1]))
    sizes = d[:12] / h.d0
    finer = np.interp(np.log(sizes), np.log(d[::-1] / h.d0), p[::-1])
    return x * sigma0, e, (sizes, np.clip(finer + rng.normal(0.0, 1.0, 12), 0, 100))


def identification(per_cell, cells) -> list[dict]:
    rows = []
    for m, a in TRUTHS:
        for seed in DATA_SEEDS:
            s, e, g = synthetic(m, a, seed)
            for use in ("curve", "grading", "both"):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", CalibrationWarning)
                    cal = _fit(s, e, g, 1.0, cells, per_cell, 2, 0.95, None, use, {}, SEEDS)
                ok = cal.consistent
                rows.append(
                    {
                        "truth_m": m,
                        "truth_a": a,
                        "data_seed": seed,
                        "use": use,
                        "m": cal.m,
                        "a": cal.a,
                        "m_interval": cal.interval("m"),
                        "a_interval": cal.interval("a"),
                        "cells_within": len(ok),
                        "m_values_within": int(ok["m"].nunique()),
                        "a_values_within": int(ok["a"].nunique()),
                        "truth_within": bool(((ok["m"] == m) & (ok["a"] == a)).any()),
                        "sigma0_error": cal.sigma0 / 2000.0 - 1,
                        "k_error": cal.k / 0.8 - 1,
                        "e0_error": cal.e0 - 0.75,
                    }
                )
    return rows


def compression_lines(workers: int) -> dict:
    """Per (m, a) of a = 3 and a = 4 (a = 2 forms no fractal range by 6·10^4 triangles): e
    at the default K against log10 σ from the increment where a fractal range forms (and
    holds) to the end, each seed; the line's slope (the compression index C_c = −de/dlog10 σ),
    R², the largest departure from it and the quadratic term of a parabola."""
    out = {}
    for a in (3.0, 4.0):
        for m in M:
            seeds = []
            for seed in SEEDS:
                h = fc.Sample(m=m, a=a, seed=seed).compress(until_triangles=TRIANGLES)
                with warnings.catch_warnings():
                    # e < 0 at the default K for large m: the line's shape does not depend
                    # on K (e0 − e ∝ K), so the line is measured all the same
                    warnings.simplefilter("ignore", fc.ModelWarning)
                    e = h.void_ratio()
                step = max(len(h) // 60, 1)
                checked = list(range(0, len(h), step))
                fractal = [h.fractal_dimension(i).is_fractal for i in checked]
                onset = None
                for j in range(len(checked)):
                    if all(fractal[j:]):
                        onset = checked[j]
                        break
                if onset is None or len(h) - onset < 10:
                    seeds.append({"onset": None})
                    continue
                x, y = np.log10(h.stress[onset:]), e[onset:]
                slope, icpt = np.polyfit(x, y, 1)
                resid = y - (slope * x + icpt)
                r2 = 1 - resid @ resid / np.sum((y - y.mean()) ** 2)
                quad = np.polyfit(x, y, 2)
                seeds.append(
                    {
                        "onset": int(onset),
                        "onset_stress": float(h.stress[onset]),
                        "end_stress": float(h.stress[-1]),
                        "e_onset": float(e[onset]),
                        "cc": float(-slope),
                        "r2": float(r2),
                        "max_departure": float(np.abs(resid).max()),
                        "curvature": float(quad[0]),
                        "stress": h.stress.tolist(),
                        "e": e.tolist(),
                    }
                )
            out[f"{m:g},{a:g}"] = seeds
    return out


def figure(rows, lines, path: Path) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 4.2), layout="constrained")
    ax_l, ax_c, ax_i = fig.subplots(1, 3)
    for n, m in enumerate(M):
        runs = [r for r in lines[f"{m:g},4"] if r["onset"] is not None]
        for k, r in enumerate(runs[:1]):
            s, e = np.asarray(r["stress"]), np.asarray(r["e"])
            ax_l.plot(s, e, color=f"C{n}", lw=1, label=f"m = {m:g}" if k == 0 else None)
            x = np.log10(s[r["onset"] :])
            fit = np.polyfit(x, e[r["onset"] :], 1)
            ax_l.plot(10**x, np.polyval(fit, x), "--", color="k", lw=0.7)
            ax_l.plot(s[r["onset"]], e[r["onset"]], "o", color=f"C{n}", ms=4)
    ax_l.set_xscale("log")
    ax_l.set_xlabel("σ / σ0")
    ax_l.set_ylabel("void ratio e (K = 5·10⁻⁴ σ0)")
    ax_l.set_title("(a) a = 4, seed 0: ● fractal from here; -- line fit", fontsize=9)
    ax_l.legend(fontsize=8)
    for a, marker in ((3.0, "s"), (4.0, "o")):
        mean, sd = [], []
        for m in M:
            cc = [r["cc"] for r in lines[f"{m:g},{a:g}"] if r["onset"] is not None]
            mean.append(np.mean(cc) if cc else np.nan)
            sd.append(np.std(cc, ddof=1) if len(cc) > 1 else np.nan)
        ax_c.errorbar(M, mean, yerr=sd, marker=marker, capsize=3, label=f"a = {a:g}")
    ax_c.set_xlabel("m")
    ax_c.set_ylabel("C_c = −de / dlog10 σ past the fractal onset")
    ax_c.set_title("(b) slope of the compression line (mean ± sd of 4 seeds)", fontsize=9)
    ax_c.legend(fontsize=8)
    uses = ("curve", "grading", "both")
    for k, (name, key) in enumerate((("m", "m_values_within"), ("a", "a_values_within"))):
        values = [np.mean([r[key] for r in rows if r["use"] == u]) for u in uses]
        ax_i.bar(np.arange(3) + 0.38 * k - 0.19, values, 0.36, label=f"values of {name}")
    cover = [np.mean([r["truth_within"] for r in rows if r["use"] == u]) for u in uses]
    for j, c in enumerate(cover):
        ax_i.text(j, 0.1, f"truth within:\n{100 * c:.0f} %", ha="center", fontsize=8, color="w")
    ax_i.set_xticks(range(3), ["curve alone", "grading alone", "both"])
    ax_i.set_ylabel("grid values within the noise (95 %), mean")
    ax_i.set_title(f"(c) {len(TRUTHS)} truths x {len(DATA_SEEDS)} data seeds", fontsize=9)
    ax_i.legend(fontsize=8)
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs"))
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    cells = [(m, a) for m in M for a in A]
    with tempfile.TemporaryDirectory() as tmp:
        fc.sweep(
            [{"m": m, "a": a} for m, a in cells],
            SEEDS,
            workers=args.workers,
            out=tmp,
            curves=True,
            progress=False,
            until_triangles=TRIANGLES,
        )
        runs, curves = fc.read_sweep(tmp, curves=True)
    per_cell = _runs_from_curves(curves, runs, cells, list(SEEDS), 0.7, 5e-4)
    rows = identification(per_cell, cells)
    lines = compression_lines(args.workers)
    figure(rows, lines, args.out / "calibrate-identify.png")
    summary = {
        "rows": rows,
        "lines": {
            k: [{kk: vv for kk, vv in r.items() if kk not in ("stress", "e")} for r in v]
            for k, v in lines.items()
        },
        "load_average": os.getloadavg(),
    }
    (args.out / "calibrate-identify.json").write_text(json.dumps(summary, indent=1) + "\n")
    print("| data | grid values of m within | of a | cells within | truth within | m exact |")
    print("| --- | --- | --- | --- | --- | --- |")
    for use in ("curve", "grading", "both"):
        sel = [r for r in rows if r["use"] == use]
        print(
            f"| {use} | {np.mean([r['m_values_within'] for r in sel]):.2f} | "
            f"{np.mean([r['a_values_within'] for r in sel]):.2f} | "
            f"{np.mean([r['cells_within'] for r in sel]):.2f} | "
            f"{sum(r['truth_within'] for r in sel)}/{len(sel)} | "
            f"{sum(r['m'] == r['truth_m'] for r in sel)}/{len(sel)} |"
        )
    sel = [r for r in rows if r["use"] == "both"]
    done = [
        abs(r["m"] - r["truth_m"]) <= 2
        and abs(r["sigma0_error"]) < 0.15
        and abs(r["k_error"]) < 0.25
        and abs(r["e0_error"]) < 0.02
        for r in sel
    ]
    print(f"\nboth: issue 29's tolerances met in {sum(done)}/{len(sel)}")
    for r in sel:
        print(
            f"  truth ({r['truth_m']:g}, {r['truth_a']:g}) seed {r['data_seed']}: best "
            f"({r['m']:g}, {r['a']:g}), σ0 {100 * r['sigma0_error']:+.1f} %, K "
            f"{100 * r['k_error']:+.1f} %, e0 {r['e0_error']:+.3f}"
        )
    print(
        "\n| m | a | C_c (mean ± sd) | R² (min) | largest departure (max) | curvature "
        "(mean) | onset σ/σ0 |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for key, seeds in lines.items():
        ok = [r for r in seeds if r["onset"] is not None]
        if not ok:
            print(f"| {key.replace(',', ' | ')} | no fractal range | | | |")
            continue
        cc = [r["cc"] for r in ok]
        print(
            f"| {key.replace(',', ' | ')} | {np.mean(cc):.3f} ± {np.std(cc, ddof=1):.3f} | "
            f"{min(r['r2'] for r in ok):.4f} | {max(r['max_departure'] for r in ok):.4f} | "
            f"{np.mean([r['curvature'] for r in ok]):+.3f} | "
            f"{np.mean([r['onset_stress'] for r in ok]):.3g} ({len(ok)}/{len(seeds)} seeds) |"
        )


if __name__ == "__main__":
    main()
