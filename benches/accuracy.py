"""Speed against accuracy, measured: the paper's scene under every setting of the tolerance,
the stress factor, the sampler and the formulation, over many seeds, and the model at the
extremes of m and a.

    python benches/accuracy.py --seeds 10 --out docs         # the full study (about 15 min)
    python benches/accuracy.py --extremes-only --out docs    # only the extremes table
    python benches/accuracy.py --quick --out /tmp/acc        # a few minutes

Writes ``accuracy.md`` (tables and findings), ``accuracy.json`` and ``accuracy.png``
(deviation against cost) in ``--out`` (default ``accuracy-out``: docs/ only when asked), and
prints the tables. ``--extremes-only`` re-runs the table of the model at its extremes and
replaces that section of an existing ``accuracy.md`` (and its key in ``accuracy.json``),
leaving the rest as it was.

Reference of each row: for quenched strengths the exact event-driven run with the same seed
(and so the same thresholds); for the paper's formulation, which has no exact limit, its own
finest setting (tolerance 0.001 at factor 1.001, same sampler), compared through seed
averages since the random streams differ from setting to setting. Deviations are of the seed
averages over a common stress grid; the spread beside each is the seed-to-seed standard
deviation, and the noise of a difference of two averages of n seeds is about
spread · sqrt(2/n).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from fractalcrush import Sample

GRID_POINTS = 60


@dataclass
class Setting:
    label: str
    group: str
    kw: dict
    reference: str  # "events" or "paper-finest-<sampler>"
    runs: list = field(default_factory=list)


def settings(quick: bool) -> list[Setting]:
    tols = [0.1, 0.05, 0.02, 0.01, 0.005, 0.001, 0.0]
    factors = [1.1, 1.03, 1.01, 1.003, 1.001]
    if quick:
        tols = [0.1, 0.02, 0.001, 0.0]
        factors = [1.1, 1.01, 1.001]
    out = []
    for sampler in ("paper", "classes"):
        ref = f"paper-finest-{sampler}"
        for tol in tols:
            out.append(
                Setting(
                    f"paper strengths, {sampler} sampler, tolerance {tol:g}, factor 1.01",
                    "tolerance",
                    {"sampler": sampler, "tolerance": tol, "factor": 1.01, "max_passes": 50},
                    ref,
                )
            )
        for f in factors:
            if f == 1.01:
                continue
            out.append(
                Setting(
                    f"paper strengths, {sampler} sampler, tolerance 0.02, factor {f:g}",
                    "factor",
                    {"sampler": sampler, "tolerance": 0.02, "factor": f, "max_passes": 50},
                    ref,
                )
            )
        out.append(
            Setting(
                f"paper strengths, {sampler} sampler, tolerance 0.001, factor 1.001 (finest)",
                "finest",
                {"sampler": sampler, "tolerance": 0.001, "factor": 1.001, "max_passes": 50},
                ref,
            )
        )
    for f in factors:
        out.append(
            Setting(
                f"quenched strengths, increments, factor {f:g}",
                "quenched",
                {
                    "strength": "quenched",
                    "stepping": "increments",
                    "factor": f,
                    "max_passes": 10_000,
                },
                "events",
            )
        )
    out.append(
        Setting(
            "quenched strengths, continuous (exact, event-driven)",
            "events",
            {"strength": "quenched", "stepping": "continuous", "factor": 1.01},
            "events",
        )
    )
    return out


def run_one(kw: dict, seed: int, until: int, grid) -> dict:
    s = Sample(grid=grid, seed=seed, **kw)
    t0 = time.perf_counter()
    h = s.compress(until_triangles=until)
    dt = time.perf_counter() - t0
    try:
        dim = h.fractal_dimension().dimension
    except ValueError:
        dim = float("nan")
    return {
        "seconds": dt,
        "stress": h.stress,
        "n": h.n_triangles.astype(float),
        "e": h.void_ratio(),
        "uc": h.uniformity_coefficient(),
        "D": dim,
        "passes": int(h.passes.sum()),
        "fractures": int(h.splits.sum()),
        "capped_increments": int(h.hit_max_passes.sum()),
        "increments": len(h),
    }


def on_grid(run: dict, grid: np.ndarray) -> dict[str, np.ndarray]:
    x = np.log(run["stress"])
    return {
        "n": np.interp(np.log(grid), x, np.log(run["n"])),
        "e": np.interp(np.log(grid), x, run["e"]),
        "uc": np.interp(np.log(grid), x, run["uc"]),
    }


def summarise(st: Setting, ref: Setting, grid: np.ndarray) -> dict:
    mine = [on_grid(r, grid) for r in st.runs]
    theirs = [on_grid(r, grid) for r in ref.runs]
    row = {
        "label": st.label,
        "group": st.group,
        "seconds": statistics.median(r["seconds"] for r in st.runs),
        "passes": statistics.mean(r["passes"] for r in st.runs),
        "fractures": statistics.mean(r["fractures"] for r in st.runs),
        "capped": sum(r["capped_increments"] for r in st.runs),
        "increments": statistics.mean(r["increments"] for r in st.runs),
    }
    d_mine = np.array([r["D"] for r in st.runs])
    d_ref = np.array([r["D"] for r in ref.runs])
    if st.reference == "events":
        # same seeds, same thresholds: compare realisation by realisation
        row["D_dev"] = float(np.mean(np.abs(d_mine - d_ref)))
        for q in ("n", "e", "uc"):
            diffs = np.array([np.abs(a[q] - b[q]) for a, b in zip(mine, theirs, strict=False)])
            row[f"{q}_max"] = float(diffs.max(axis=1).mean())
            row[f"{q}_mean"] = float(diffs.mean())
    else:
        row["D_dev"] = float(abs(d_mine.mean() - d_ref.mean()))
        for q in ("n", "e", "uc"):
            a = np.mean([m[q] for m in mine], axis=0)
            b = np.mean([t[q] for t in theirs], axis=0)
            row[f"{q}_max"] = float(np.max(np.abs(a - b)))
            row[f"{q}_mean"] = float(np.mean(np.abs(a - b)))
    row["D_sd"] = float(np.std(d_ref, ddof=1)) if len(d_ref) > 1 else 0.0
    for q in ("n", "e", "uc"):
        row[f"{q}_sd"] = (
            float(np.mean(np.std([t[q] for t in theirs], axis=0, ddof=1)))
            if len(theirs) > 1
            else 0.0
        )
    row["D"] = float(d_mine.mean())
    return row


#: Why a fit is no fractal dimension, in the words of `FractalFit.reason`, for the tally.
WHY_NOT = {"outside (0, 2]": "D > 2", "below": "R² < 0.97", "fewer than": "< 5 orders"}


def extremes(seeds: int, until: int) -> list[dict]:
    rows = []
    for strength in ("paper", "quenched"):
        for m in (0.5, 1.0, 5.0, 20.0, 100.0):
            for a in (0.0, 1.0, 4.0, 10.0, 40.0):
                finals, dims, ucs, stops, finite = [], [], [], set(), True
                why: dict[str, int] = {}
                for seed in range(seeds):
                    s = Sample(grid=(3, 3), m=m, a=a, seed=seed, strength=strength)
                    try:
                        h = s.compress(until_triangles=until, max_triangles=4 * until)
                        stops.add(h.stopped_by)
                    except OverflowError:
                        stops.add("stress beyond 1e300")
                        h = s.history
                    for arr in (h.stress, h._void_ratio(5e-4, 0.7), h.uniformity_coefficient()):
                        finite &= bool(np.all(np.isfinite(arr)))
                    finals.append(s.n_in_sample)
                    fit = h.fractal_dimension()
                    if fit.is_fractal:
                        dims.append(fit.dimension)
                    for text, short in WHY_NOT.items():
                        if text in fit.reason:
                            why[short] = why.get(short, 0) + 1
                    ucs.append(h.uniformity_coefficient()[-1] if len(h) else 1.0)
                rows.append(
                    {
                        "strength": strength,
                        "m": m,
                        "a": a,
                        "n": statistics.mean(finals),
                        # the mean over the seeds whose fit is a fractal dimension (NaN: none)
                        "D": statistics.mean(dims) if dims else float("nan"),
                        "fractal_seeds": len(dims),
                        "why_not": why,
                        "uc": statistics.mean(ucs),
                        "stops": ",".join(sorted(stops)),
                        "finite": finite,
                    }
                )
    return rows


def table(rows: list[dict]) -> str:
    head = (
        "| setting | wall s (median) | passes | fractures | increments at pass cap "
        "| D (mean) | ΔD (sd) | ln n: max / mean Δ (sd) | e: max / mean Δ (sd) "
        "| U_c: max / mean Δ (sd) |\n|---|---|---|---|---|---|---|---|---|---|\n"
    )
    body = ""
    for r in rows:
        body += (
            f"| {r['label']} | {r['seconds']:.3f} | {r['passes']:.0f} | {r['fractures']:.0f}"
            f" | {r['capped']} | {r['D']:.3f} | {r['D_dev']:.3f} ({r['D_sd']:.3f}) "
            f"| {r['n_max']:.3f} / {r['n_mean']:.3f} ({r['n_sd']:.3f}) "
            f"| {r['e_max']:.3f} / {r['e_mean']:.3f} ({r['e_sd']:.3f}) "
            f"| {r['uc_max']:.2f} / {r['uc_mean']:.2f} ({r['uc_sd']:.2f}) |\n"
        )
    return head + body


def figure(rows: list[dict], path: str, seeds: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig, ax = plt.subplots(figsize=(8, 5.5))
    markers = {"tolerance": "o", "factor": "s", "quenched": "^"}
    for r in rows:
        if r["group"] not in markers:
            continue  # the references themselves (zero deviation)
        colour = (
            "C0" if "paper sampler" in r["label"] else ("C1" if "classes" in r["label"] else "C2")
        )
        ax.scatter(r["seconds"], r["n_mean"], marker=markers[r["group"]], c=colour, s=40)
    for r in rows:
        if r["group"] in ("finest", "events"):
            ax.axvline(r["seconds"], ls="--", lw=0.8, c="grey")
            ax.annotate(
                r["label"].split(",")[0] + (" finest" if r["group"] == "finest" else " events"),
                (r["seconds"], 0.98),
                xycoords=("data", "axes fraction"),
                rotation=90,
                va="top",
                ha="right",
                fontsize=7,
                color="grey",
            )
    noise = np.median([r["n_sd"] for r in rows]) * math.sqrt(2 / seeds)
    ax.axhline(noise, ls=":", c="k")
    ax.annotate(
        "noise of a difference of seed averages",
        (ax.get_xlim()[0], noise),
        xytext=(4, 3),
        textcoords="offset points",
        fontsize=8,
    )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time of one compression (s, median over seeds); dashed: references")
    ax.set_ylabel("mean |Δ ln n(σ)| from the reference")
    ax.set_title("Cost against deviation of the compression curve, one point per setting")
    handles = [
        Line2D([], [], ls="", marker=mk, c="k", label=f"varying {g}") for g, mk in markers.items()
    ]
    handles += [
        Line2D([], [], ls="", marker="o", c=c, label=lbl)
        for c, lbl in [("C0", "paper sampler"), ("C1", "class sampler"), ("C2", "quenched")]
    ]
    ax.legend(handles=handles, fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--quick", action="store_true", help="2 seeds, fewer settings, a small scene")
    p.add_argument("--out", default="accuracy-out", help="folder of the outputs (docs: the docs)")
    p.add_argument("--until-triangles", type=int, default=None)
    p.add_argument(
        "--extremes-only",
        action="store_true",
        help="re-run only the model at its extremes, replacing that section of --out's files",
    )
    args = p.parse_args()
    seeds = 2 if args.quick else args.seeds
    until = args.until_triangles or (8000 if args.quick else 130_000)
    grid = (5, 5)
    os.makedirs(args.out, exist_ok=True)
    if args.extremes_only:
        rerun_extremes(args.out, seeds, 2000 if args.quick else 5000)
        return
    all_settings = settings(args.quick)
    t_start = time.perf_counter()
    for st in all_settings:
        st.runs = [run_one(st.kw, seed, until, grid) for seed in range(seeds)]
        print(
            f"  {st.label}: {statistics.median(r['seconds'] for r in st.runs):.3f} s",
            file=sys.stderr,
            flush=True,
        )
    refs = {"events": next(s for s in all_settings if s.group == "events")}
    for sampler in ("paper", "classes"):
        refs[f"paper-finest-{sampler}"] = next(
            s for s in all_settings if s.group == "finest" and f"{sampler} sampler" in s.label
        )
    rows = []
    for st in all_settings:
        ref = refs[st.reference]
        top = min(min(r["stress"][-1] for r in st.runs), min(r["stress"][-1] for r in ref.runs))
        bottom = max(max(r["stress"][0] for r in st.runs), max(r["stress"][0] for r in ref.runs))
        grid_s = np.exp(np.linspace(np.log(bottom), np.log(top), GRID_POINTS))
        rows.append(summarise(st, ref, grid_s))
    drift = refinement_drift(all_settings)
    ext = extremes(seeds, 2000 if args.quick else 5000)
    md = render(rows, ext, seeds, until, time.perf_counter() - t_start, args.quick, drift, args.out)
    with open(os.path.join(args.out, "accuracy.md"), "w") as fh:
        fh.write(md)
    with open(os.path.join(args.out, "accuracy.json"), "w") as fh:
        json.dump(
            {"rows": rows, "extremes": ext, "seeds": seeds, "until": until, "drift": drift},
            fh,
            indent=1,
        )
    figure(rows, os.path.join(args.out, "accuracy.png"), seeds)
    print(md)


QUANTITIES = {
    "D": "fractal dimension D at the end",
    "n": "triangle count ln n(σ)",
    "e": "void ratio e(σ)",
    "uc": "uniformity coefficient U_c(σ)",
}


def within_noise(r: dict, seeds: int, q: str) -> bool:
    k = math.sqrt(2 / seeds)
    if q == "D":
        return r["D_dev"] <= k * r["D_sd"]
    return r[f"{q}_mean"] <= k * r[f"{q}_sd"]


def refinement_drift(all_settings: list[Setting]) -> list[dict]:
    """Mean |Δ ln n(σ)| between seed averages of successive refinements of the stress factor
    (tolerance 0.02), with the noise of such a difference: does the paper's formulation
    settle as the step is refined?"""
    out = []
    for sampler in ("paper", "classes"):
        chain = [
            s
            for s in all_settings
            if s.group in ("factor", "tolerance")
            and f"{sampler} sampler" in s.label
            and "tolerance 0.02," in s.label
        ]
        chain.sort(key=lambda s: -s.kw["factor"])
        for a, b in zip(chain, chain[1:], strict=False):
            top = min(min(r["stress"][-1] for r in a.runs), min(r["stress"][-1] for r in b.runs))
            bottom = max(max(r["stress"][0] for r in a.runs), max(r["stress"][0] for r in b.runs))
            grid = np.exp(np.linspace(np.log(bottom), np.log(top), GRID_POINTS))
            ga = [on_grid(r, grid)["n"] for r in a.runs]
            gb = [on_grid(r, grid)["n"] for r in b.runs]
            diff = float(np.mean(np.abs(np.mean(ga, axis=0) - np.mean(gb, axis=0))))
            sd = float(np.mean(np.std(gb, axis=0, ddof=1))) if len(gb) > 1 else 0.0
            out.append(
                {
                    "sampler": sampler,
                    "from": a.kw["factor"],
                    "to": b.kw["factor"],
                    "mean_dln_n": diff,
                    "noise": sd * math.sqrt(2 / len(gb)),
                }
            )
    return out


EXTREMES_HEADING = "## The model at its extremes\n"


def rerun_extremes(out: str, seeds: int, until: int) -> None:
    """Re-run the extremes table alone and put it in place of the old one in ``out``."""
    md_path, json_path = os.path.join(out, "accuracy.md"), os.path.join(out, "accuracy.json")
    with open(md_path) as fh:
        md = fh.read()
    if EXTREMES_HEADING not in md:
        sys.exit(f"{md_path} has no section {EXTREMES_HEADING.strip()!r} to replace")
    t0 = time.perf_counter()
    ext = extremes(seeds, until)
    seconds = time.perf_counter() - t0
    cmd = f"python benches/accuracy.py --extremes-only --seeds {seeds} --out {out}"
    section = render_extremes(ext, seeds, until, f" Re-run alone by `{cmd}` in {seconds:.0f} s.")
    md = md[: md.index(EXTREMES_HEADING)] + section
    with open(md_path, "w") as fh:
        fh.write(md)
    with open(json_path) as fh:
        data = json.load(fh)
    data["extremes"] = ext
    with open(json_path, "w") as fh:
        json.dump(data, fh, indent=1)
    print(section)


def render_extremes(ext: list[dict], seeds: int, until: int, note: str = "") -> str:
    out = [EXTREMES_HEADING]
    out.append(
        f"A 3 × 3 grid compressed until {until} triangles (cap 4 × that), seeds 0–{seeds - 1}: "
        "mean final triangle count; the fractal dimension D, averaged over the seeds whose fit "
        "is one (`FractalFit.is_fractal`: D in (0, 2], R² ≥ 0.97, at least 5 populated size "
        "orders; docs/model.md), how many seeds that is and, for the others, why not; mean "
        "U_c; how the runs stopped; and whether every recorded stress, void ratio (eq. (10), "
        f"default K) and U_c is finite.{note}\n"
    )
    out.append(
        "| strength | m | a | triangles | D | fractal seeds | why not (seeds) | U_c "
        "| stopped by | all finite |"
    )
    out.append("|---|---|---|---|---|---|---|---|---|---|")
    for r in ext:
        d = "no fractal range" if math.isnan(r["D"]) else f"{r['D']:.3f}"
        why = ", ".join(f"{k} ({v})" for k, v in r.get("why_not", {}).items()) or "–"
        out.append(
            f"| {r['strength']} | {r['m']:g} | {r['a']:g} | {r['n']:.0f} | {d} "
            f"| {r.get('fractal_seeds', '?')}/{seeds} | {why} | {r['uc']:.2f} | {r['stops']} "
            f"| {'yes' if r['finite'] else 'NO'} |"
        )
    none = [r for r in ext if r.get("fractal_seeds") == 0]
    if none:
        where = sorted({r["a"] for r in none})
        text = (
            f"\n{len(none)} of {len(ext)} settings give no fractal range in any seed "
            f"(a = {', '.join(f'{a:g}' for a in where)})."
        )
        if max(where) <= 1:
            text += (
                " Without, or with little, co-ordination effect the sample crushes towards a "
                "uniform fine array (the discussion's finding for a = 0), whose cumulative "
                "count is curved and steeper than d^−2: the slope there is not a fractal "
                "dimension."
            )
        out.append(text)
    return "\n".join(out) + "\n"


def render(rows, ext, seeds, until, seconds, quick, drift, where="docs") -> str:
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from scaling import machine

    cmd = "python benches/accuracy.py" + (" --quick" if quick else f" --seeds {seeds}")
    cmd += f" --out {where}"
    out = [
        "# Speed against accuracy\n",
        f"Produced by `{cmd}` in {seconds / 60:.1f} min on {machine()}.\n",
        f"Scene: the paper's (5 × 5 grid, m = 5, a = 4), each run compressed until {until} "
        f"triangles, seeds 0–{seeds - 1} for every setting. Columns: median wall time of one "
        "compression; mean passes and fractures per run; increments that hit the pass cap "
        "(50 passes; the lowest tolerances reach it) summed over seeds; the fractal dimension D "
        "at the end (mean) and its deviation from the reference; and for the triangle count "
        "(as ln n), the void ratio e and the uniformity coefficient U_c as functions of stress, "
        "the maximum and the mean absolute deviation from the reference over a common stress "
        "grid. In brackets: the seed-to-seed standard deviation of the reference; a difference "
        f"of two averages over {seeds} seeds has noise about that times "
        f"{math.sqrt(2 / seeds):.2f}.\n",
        "References: quenched rows are compared seed by seed with the exact event-driven run "
        "(same thresholds); the paper's rows with the seed average of the paper's own finest "
        "setting (tolerance 0.001, factor 1.001, same sampler), since that formulation has no "
        "exact limit.\n",
        table(rows),
        "\n![deviation against cost](accuracy.png)\n",
        "## Which settings are indistinguishable from their reference\n",
        "A setting is within the noise on a quantity when its mean deviation from the "
        f"reference is below the noise of a difference of two {seeds}-seed averages "
        f"(the bracketed spread × {math.sqrt(2 / seeds):.2f}).\n",
    ]
    compared = [r for r in rows if r["group"] not in ("events", "finest")]
    for q, name in QUANTITIES.items():
        good = [r for r in compared if within_noise(r, seeds, q)]
        bad = [r for r in compared if not within_noise(r, seeds, q)]
        out.append(f"**{name}**: within the noise for {len(good)} of {len(compared)} settings.\n")
        if bad and good:
            shorter = bad if len(bad) <= len(good) else good
            word = "Above the noise" if shorter is bad else "Within the noise"
            out.append(f"{word}: " + "; ".join(r["label"] for r in shorter) + ".\n")
    out.append("## Does the paper's formulation converge?\n")
    out.append(
        "Mean |Δ ln n(σ)| between the seed averages of successive refinements of the "
        "stress factor, tolerance 0.02, with the noise of that difference:\n"
    )
    out.append("| sampler | factor | refined to | mean Δ ln n | noise |")
    out.append("|---|---|---|---|---|")
    for d in drift:
        out.append(
            f"| {d['sampler']} | {d['from']:g} | {d['to']:g} | {d['mean_dln_n']:.3f} "
            f"| {d['noise']:.3f} |"
        )
    settled = all(d["mean_dln_n"] <= d["noise"] for d in drift[-2:]) if drift else True
    d_agrees = all(within_noise(r, seeds, "D") for r in compared if r["group"] != "quenched")
    if not settled:
        d_text = (
            "the fractal dimension agrees within the noise across every setting"
            if d_agrees
            else "the fractal dimension moves far less than the curves do"
        )
        out.append(
            "\nIt does not converge. Every refinement of the stress step moves the compression "
            "curve n(σ) (and with it e(σ) and U_c(σ)) by more than the noise, with no sign of "
            "settling: each increment is at least one fresh trial of every triangle, so a finer "
            "step means more trials per unit of log stress and more breakage at any given "
            "stress. The same holds for the tolerance: lowering it adds passes, and passes at "
            "one stress never run dry (tolerance 0 runs into the cap on passes). What the "
            "paper's formulation fixes is the distribution of sizes at a given number of "
            f"triangles — {d_text} — not the stress at which that number is reached.\n"
        )
    else:
        out.append("\nThe last refinements differ by less than the noise.\n")
    q_rows = [r for r in rows if r["group"] == "quenched"]
    if q_rows:
        fine = min(q_rows, key=lambda r: float(r["label"].rsplit(" ", 1)[1]))
        if within_noise(fine, seeds, "n"):
            verdict = "within the noise."
        else:
            verdict = (
                "above the noise: they settle, as the factor is refined, onto a limit of "
                "their own. At a given stress a cascade is resolved in synchronous rounds, and "
                "triangles that a neighbour's split would have protected break in the same "
                "round (docs/model.md)."
            )
        out.append(
            "With quenched strengths the exact event-driven run is the reference, seed by seed. "
            "At the finest factor the paper-style increments with the same thresholds still "
            f"differ from it by a mean |Δ ln n| of {fine['n_mean']:.3f} and |Δe| of "
            f"{fine['e_mean']:.3f}, {verdict}\n"
        )
    best_d = [r for r in compared if within_noise(r, seeds, "D")]
    if best_d:
        cheapest = min(best_d, key=lambda r: r["seconds"])
        out.append(
            f"For the fractal dimension alone the cheapest setting within the noise is "
            f"**{cheapest['label']}** ({cheapest['seconds']:.3f} s).\n"
        )
    out.append("\n" + render_extremes(ext, seeds, 2000 if quick else 5000))
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    main()
